"""End-to-end benchmark of the planning service over loopback (issue 14, issue 4 before it).

Starts ``citrus-planner serve`` (one uvicorn process, ``--workers`` planning processes, 2 by
default) on a free 127.0.0.1 port, or uses ``--url``, and prints, with the commit and the load:

1. **sequential rows** (one client, one keep-alive connection, one request in flight, the
   default timed motion): p50 / p99 / max of the round trip (request sent to the last byte of
   the answer read; the client's JSON parse is outside it) and the service's own split, p50 of
   ``metrics.planning_time_ms`` (the core's planning), ``metrics.worker_time_ms`` (the whole job
   in its worker: conversion, IK, planning, smoothing, timing, the answer's JSON) and the rest
   (round trip less worker time, per request: HTTP, parsing and validation of the request, the
   pipe to the worker and back, the client's send and read). Rows:

   - ``paper``: ``examples/paper_table6.json`` (Table 6, explicit goal);
   - ``small tree``: ``examples/small_tree.json`` (a fruit: IK, approach line, retreat);
   - ``hard canopies``: bench_hard.py's scenes, ``random_canopy(seed, n_spheres=40,
     n_segments=12)`` for seeds ``0..--hard-scenes-1`` (the straight joint line blocked; about
     half need the RRT-Connect fallback), each sent ``--hard-reps`` times, scene after scene;

2. **throughput**: ``--clients`` (4) client processes, each sequential on its own connection,
   against the ``--workers`` (2) workers, the paper scene: plans per second over the wall time;

3. **big scenes** (issue 14 item 4): ``--big-reps`` requests each of the 2000-sphere scene of
   ``tests.reliability.scenes.dense_request`` (its generator ``dense_spheres``: seed 15, radii
   2-5 cm, centres uniform within 0.8 m of the base, each clear of the arm by 1 cm at the
   start and the goal), with ``planner.time_budget_ms`` = ``BIG_BUDGET_MS``: "open" keeps the
   straight joint line clear too (the field reaches, then smoothing and timing on all 2000
   spheres), "closed" does not (the search runs until the budget is spent); the target is the
   job's ``worker_time_ms`` within the budget;

4. **cold start**: the first paper request after ``/readyz`` turns 200, against the steady
   p50 of the paper row (``--cold-starts`` fresh services: the first is the one measured
   above, the others are started after it).

``--baseline DIR`` starts a second service from another checkout (``git worktree add`` or a
clone of the commit to compare with; its numba cache is compiled on its first start) and
sends every request to both, alternating which goes first, so the two are measured in one
window under the same load; each row then prints both and the ratio.

Targets (issue 14, 2-core machine, 2 workers): paper p50 <= 5 ms and p99 <= 10 ms, small tree
p50 <= 12 ms, hard canopies p50 <= 10 ms and p99 <= 60 ms, >= 250 plans/s with 4 clients, the
cold first request within 2x the steady p50. The clients run on the same cores as the
service, so the figures include their CPU; the machine is shared: read the load printed.

    .venv/bin/python bench/bench_service.py [--requests 300] [--hard-scenes 50] [--url URL]
"""

from __future__ import annotations

import argparse
import http.client
import json
import multiprocessing
import os
import platform
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import urlsplit

ROOT = Path(__file__).resolve().parents[1]

TARGETS = {
    "paper": (5.0, 10.0),
    "small tree": (12.0, None),
    "hard canopies": (10.0, 60.0),
}
"""Row -> (p50, p99) targets, ms (issue 14)."""
TARGET_RATE = 250.0
BIG_BUDGET_MS = 500.0
"""``planner.time_budget_ms`` of the big-scene requests (the reliability suite's)."""
TARGET_COLD_RATIO = 2.0
PLAN_PATH = "/v1/plan"


# -- the scenes -----------------------------------------------------------------------------------


def example(name: str) -> bytes:
    """The request body of ``examples/<name>.json``."""
    return json.dumps(json.loads((ROOT / "examples" / f"{name}.json").read_text())).encode()


def scenario_request(case) -> dict:
    """A core ``Scenario`` (explicit start and goal) as a ``/plan`` request body."""
    scene = case.scene
    return {
        "start": case.start.tolist(),
        "goal": case.goal.tolist(),
        "scene": {
            "spheres": [{"center": s[:3].tolist(), "radius": float(s[3])}
                        for s in scene.spheres()],
            "segments": [{"start": g[0:3].tolist(), "end": g[3:6].tolist(),
                          "radius": float(g[6])} for g in scene.segments()],
        },
    }


def hard_scenes(n: int, first_seed: int = 0) -> list:
    """bench_hard.py's hard canopies: ``random_canopy(seed, n_spheres=40, n_segments=12)``."""
    sys.path.insert(0, str(ROOT))
    from app.core.scenarios import random_canopy

    return [random_canopy(seed, n_spheres=40, n_segments=12)
            for seed in range(first_seed, first_seed + n)]


# -- the service ----------------------------------------------------------------------------------


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass
class Service:
    """A ``citrus-planner serve`` this benchmark started (or one at ``--url``)."""

    url: str
    proc: subprocess.Popen | None = None
    ready_s: float = float("nan")
    """Seconds from the process start to ``/readyz`` 200."""

    def stop(self) -> None:
        if self.proc is None:
            return
        self.proc.terminate()
        try:
            self.proc.wait(15)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


def start_service(workers: int, root: Path = ROOT, timeout_s: float = 600.0) -> Service:
    """``python -m app serve`` from ``root`` (its own ``app`` package first on the path), on a
    free port; returns once ``/readyz`` says 200 (every worker warm)."""
    port = free_port()
    env = dict(os.environ, CITRUS_ACCESS_LOG="false", CITRUS_QUEUE_SIZE="64",
               PYTHONPATH=str(root))
    t0 = time.monotonic()
    proc = subprocess.Popen(
        [sys.executable, "-m", "app", "serve", "--host", "127.0.0.1", "--port", str(port),
         "--workers", str(workers)],
        cwd=root, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
    )
    service = Service(f"http://127.0.0.1:{port}", proc)
    deadline = t0 + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise SystemExit(f"server exited: {proc.stderr.read().decode()[-2000:]}")
        try:
            status, _ = Client(service.url).get("/readyz")
            if status == 200:
                service.ready_s = time.monotonic() - t0
                return service
        except OSError:
            pass
        time.sleep(0.02)
    service.stop()
    raise SystemExit(f"server did not become ready within {timeout_s:g} s")


class Client:
    """One keep-alive HTTP/1.1 connection (``http.client``: the lightest client at hand, so
    the figures hold as little of the client's own CPU as possible)."""

    def __init__(self, url: str) -> None:
        parts = urlsplit(url)
        self.conn = http.client.HTTPConnection(parts.hostname, parts.port, timeout=60.0)

    def get(self, path: str) -> tuple[int, bytes]:
        self.conn.request("GET", path)
        response = self.conn.getresponse()
        return response.status, response.read()

    def post(self, path: str, body: bytes) -> tuple[int, bytes, float]:
        """(status, body, ms from the send to the last byte read). A connection the server
        closed while it idled (uvicorn's keep-alive timeout, 5 s: bench_ompl's dense check of
        OMPL's path can take that long) is opened again and the request sent once more (a
        plan is safe to resend); the time is the second attempt's."""
        for attempt in (0, 1):
            t0 = time.perf_counter()
            try:
                self.conn.request("POST", path, body, {"Content-Type": "application/json"})
                response = self.conn.getresponse()
                data = response.read()
            except (BrokenPipeError, ConnectionResetError, http.client.RemoteDisconnected):
                self.conn.close()
                if attempt:
                    raise
                continue
            return response.status, data, (time.perf_counter() - t0) * 1e3
        raise AssertionError("unreachable")

    def close(self) -> None:
        self.conn.close()


@dataclass
class Samples:
    """The measured requests of one row against one service."""

    latency: list[float] = field(default_factory=list)
    planning: list[float] = field(default_factory=list)
    worker: list[float] = field(default_factory=list)
    rest: list[float] = field(default_factory=list)
    outcomes: dict[str, int] = field(default_factory=dict)

    def add(self, status: int, data: bytes, ms: float) -> None:
        body = json.loads(data)
        self.latency.append(ms)
        if status != 200:
            key = f"{status} {body.get('reason')}"
        else:
            m = body["metrics"]
            self.planning.append(m["planning_time_ms"])
            self.worker.append(m["worker_time_ms"])
            self.rest.append(ms - m["worker_time_ms"])
            key = body["planner"] if body["status"] == "reached" else body["reason"]
        self.outcomes[key] = self.outcomes.get(key, 0) + 1


def pct(values: list[float], q: float) -> float:
    """The ``q``-th percentile (nearest rank on the sorted values), nan when empty."""
    if not values:
        return float("nan")
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(q / 100 * (len(ordered) - 1))))]


def sequential(clients: list[Client], bodies: list[bytes], reps: int, warmup: int
               ) -> list[Samples]:
    """Every body ``reps`` times in turn, one request in flight; with several services each
    request goes to every one, the order rotating, so they share the same moments of load."""
    out = [Samples() for _ in clients]
    for i in range(warmup):
        for c in clients:
            c.post(PLAN_PATH, bodies[i % len(bodies)])
    k = 0
    for _ in range(reps):
        for body in bodies:
            order = list(range(len(clients)))
            order = order[k % len(order):] + order[:k % len(order)]
            k += 1
            for j in order:
                out[j].add(*clients[j].post(PLAN_PATH, body))
    return out


def _throughput_client(url: str, body: bytes, n: int, start: float, queue) -> None:
    client = Client(url)
    client.post(PLAN_PATH, body)  # the connection is open before the clock starts
    while time.time() < start:
        time.sleep(0.0005)
    ok = 0
    latencies = []
    for _ in range(n):
        status, data, ms = client.post(PLAN_PATH, body)
        latencies.append(ms)
        ok += status == 200 and b'"status":"reached"' in data
    queue.put((time.time(), ok, latencies))
    client.close()


def throughput(url: str, body: bytes, n: int, clients: int) -> tuple[float, int, list[float]]:
    """(plans/s, reached, latencies): ``clients`` processes, ``n`` requests in all."""
    ctx = multiprocessing.get_context("fork")
    queue = ctx.Queue()
    start = time.time() + 0.5
    per = [n // clients + (i < n % clients) for i in range(clients)]
    procs = [ctx.Process(target=_throughput_client, args=(url, body, k, start, queue))
             for k in per]
    for p in procs:
        p.start()
    results = [queue.get() for _ in procs]
    for p in procs:
        p.join()
    end = max(r[0] for r in results)
    return n / (end - start), sum(r[1] for r in results), [x for r in results for x in r[2]]


def cold_request(service: Service, body: bytes) -> tuple[float, float]:
    """(round trip, worker_time_ms) of the first plan request a fresh service answers after
    ``/readyz`` said 200, ms."""
    client = Client(service.url)
    status, data, ms = client.post(PLAN_PATH, body)
    client.close()
    if status != 200:
        raise SystemExit(f"cold request failed: {status} {data[:300]!r}")
    return ms, json.loads(data)["metrics"]["worker_time_ms"]


# -- reporting ------------------------------------------------------------------------------------


def git_commit(root: Path = ROOT) -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root,
                             capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "app", "bench"], cwd=root,
                               capture_output=True, text=True).stdout.strip()
        return out + ("+dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def load() -> str:
    return f"load {os.getloadavg()[0]:.2f}"


def verdict(ok: bool) -> str:
    return "met" if ok else "NOT met"


def print_row(name: str, label: str, s: Samples) -> None:
    print(f"  {name:<15}{label:<9}{pct(s.latency, 50):8.2f}{pct(s.latency, 99):8.2f}"
          f"{max(s.latency):8.1f}{pct(s.planning, 50):10.2f}{pct(s.worker, 50):9.2f}"
          f"{pct(s.rest, 50):8.2f}{pct(s.rest, 99):8.2f}  "
          + ", ".join(f"{k} {v}" for k, v in sorted(s.outcomes.items())))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--url", default=None, help="benchmark a running service instead")
    ap.add_argument("--baseline", type=Path, default=None,
                    help="a second checkout to start and measure side by side")
    ap.add_argument("--workers", type=int, default=2, help="pool size of the started service")
    ap.add_argument("--requests", type=int, default=300,
                    help="sequential requests for the paper and small-tree rows")
    ap.add_argument("--hard-scenes", type=int, default=50, help="hard canopies (seeds 0..N-1)")
    ap.add_argument("--hard-reps", type=int, default=2, help="requests per hard canopy")
    ap.add_argument("--warmup", type=int, default=20, help="unmeasured requests per row")
    ap.add_argument("--clients", type=int, default=4, help="client processes for throughput")
    ap.add_argument("--throughput-requests", type=int, default=1000)
    ap.add_argument("--big-reps", type=int, default=3,
                    help="requests per 2000-sphere scene, open and closed (0: none)")
    ap.add_argument("--cold-starts", type=int, default=3,
                    help="fresh services whose first request is timed (0: none)")
    args = ap.parse_args()

    print(f"citrus-planner service benchmark (issue 14) at commit {git_commit()}"
          + (f", baseline {args.baseline} at {git_commit(args.baseline)}" if args.baseline
             else ""))
    print(f"{platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}, "
          f"{load()}")
    t = time.perf_counter()
    hard = [json.dumps(scenario_request(c)).encode() for c in hard_scenes(args.hard_scenes)]
    print(f"{len(hard)} hard canopies random_canopy(seed, 40, 12), seeds 0-{len(hard) - 1}, "
          f"built in {time.perf_counter() - t:.1f} s")
    rows = {"paper": [example("paper_table6")], "small tree": [example("small_tree")],
            "hard canopies": hard}
    paper = rows["paper"][0]

    roots = [("new", ROOT)] + ([("baseline", args.baseline.resolve())] if args.baseline else [])
    services: list[Service] = []
    cold: dict[str, list[tuple[float, float]]] = {label: [] for label, _ in roots}
    try:
        if args.url is not None:
            services = [Service(args.url)]
            roots = [("url", ROOT)]
            cold = {}
        else:
            for label, root in roots:
                services.append(start_service(args.workers, root))
            # the first request after ready, before anything else touches the services
            for (label, _), service in zip(roots, services):
                cold[label].append(cold_request(service, paper))
        labels = [label for label, _ in roots]
        for (label, _), service in zip(roots, services):
            _, health = Client(service.url).get("/health")
            h = json.loads(health)
            print(f"{label}: {service.url}, citrus-planner {h['version']}, {h['workers']} workers"
                  + (f", ready {service.ready_s:.1f} s after start" if service.proc else ""))

        clients = [Client(s.url) for s in services]
        print(f"\nsequential, one client, default timed motion ({load()}); ms; rest = round "
              "trip - worker_time_ms (HTTP, validation, IPC, client)")
        print(f"  {'row':<15}{'':<9}{'p50':>8}{'p99':>8}{'max':>8}{'planning':>10}"
              f"{'worker':>9}{'rest':>8}{'rest99':>8}  outcomes")
        results: dict[str, list[Samples]] = {}
        for name, bodies in rows.items():
            reps = args.hard_reps if name == "hard canopies" else args.requests
            warm = min(args.warmup, len(bodies) * reps)
            results[name] = sequential(clients, bodies, reps, warm)
            for label, s in zip(labels, results[name]):
                print_row(name, label, s)
            if len(labels) == 2:
                a, b = results[name]
                print(f"  {'':<15}{'new/base':<9}{pct(a.latency, 50) / pct(b.latency, 50):8.2f}"
                      f"{pct(a.latency, 99) / pct(b.latency, 99):8.2f}{'':8}"
                      f"{'':10}{pct(a.worker, 50) / pct(b.worker, 50):9.2f}"
                      f"{pct(a.rest, 50) / pct(b.rest, 50):8.2f}")
        big: dict[str, list[Samples]] = {}
        if args.big_reps > 0:
            sys.path.insert(0, str(ROOT))
            from tests.reliability.scenes import dense_request

            print(f"\nbig scenes: 2000 spheres (tests.reliability.scenes.dense_spheres, seed "
                  f"15, radii 2-5 cm within 0.8 m of the base), planner.time_budget_ms "
                  f"{BIG_BUDGET_MS:g}, {args.big_reps} requests each ({load()})")
            for kind in ("open", "closed"):
                body = json.dumps(dense_request(2000, open_line=kind == "open",
                                                time_budget_ms=BIG_BUDGET_MS)).encode()
                big[kind] = sequential(clients, [body], args.big_reps, 1)
                for label, s in zip(labels, big[kind]):
                    print_row(f"2000 {kind}", label, s)
        for c in clients:
            c.close()

        print(f"\nthroughput, paper scene, {args.clients} client processes, "
              f"{args.throughput_requests} requests ({load()})")
        rates = {}
        for label, service in zip(labels, services):
            rate, ok, lat = throughput(service.url, paper, args.throughput_requests, args.clients)
            rates[label] = rate
            print(f"  {label:<9}{rate:8.1f} plans/s, {ok}/{args.throughput_requests} reached, "
                  f"latency p50 {pct(lat, 50):.2f} ms, p99 {pct(lat, 99):.2f} ms")

        if args.url is None and args.cold_starts > 1:
            for s in services:
                s.stop()
            services = []
            for _ in range(args.cold_starts - 1):
                fresh = [start_service(args.workers, root) for _, root in roots]
                for (label, _), service in zip(roots, fresh):
                    cold[label].append(cold_request(service, paper))
                for service in fresh:
                    service.stop()
        steady = {label: pct(s.latency, 50) for label, s in zip(labels, results["paper"])}
        if cold:
            print(f"\ncold start: the first paper request after /readyz 200 ({load()})")
            for label, s in zip(labels, results["paper"]):
                firsts = [ms for ms, _ in cold[label]]
                print(f"  {label:<9}first requests " + ", ".join(
                    f"{ms:.1f} (worker {w:.1f})" for ms, w in cold[label])
                    + f" ms; median {pct(firsts, 50):.1f} ms = "
                    f"{pct(firsts, 50) / steady[label]:.2f} x the steady p50 {steady[label]:.2f}"
                    f" ms (worker {pct(s.worker, 50):.2f})")

        print(f"\ntargets (issue 14; {labels[0]}; {load()}):")
        ok_all = True
        ours = {name: r[0] for name, r in results.items()}
        for name, (p50_t, p99_t) in TARGETS.items():
            s = ours[name]
            ok = pct(s.latency, 50) <= p50_t and (p99_t is None or pct(s.latency, 99) <= p99_t)
            ok_all &= ok
            print(f"  {name}: p50 {pct(s.latency, 50):.2f} ms <= {p50_t:g}"
                  + (f", p99 {pct(s.latency, 99):.2f} ms <= {p99_t:g}" if p99_t else "")
                  + f": {verdict(ok)}")
        for kind, r in big.items():
            worst = max(r[0].worker, default=float("nan"))
            ok = len(r[0].worker) == len(r[0].latency) and worst <= BIG_BUDGET_MS
            ok_all &= ok
            print(f"  2000 spheres, {kind}: worker time max {worst:.0f} ms <= the budget "
                  f"{BIG_BUDGET_MS:g} ms ({', '.join(f'{k} {v}' for k, v in r[0].outcomes.items())})"
                  f": {verdict(ok)}")
        rate = rates[labels[0]]
        ok_all &= rate >= TARGET_RATE
        print(f"  throughput: {rate:.0f} plans/s >= {TARGET_RATE:g}: {verdict(rate >= TARGET_RATE)}")
        if cold:
            ratio = pct([ms for ms, _ in cold[labels[0]]], 50) / steady[labels[0]]
            ok_all &= ratio <= TARGET_COLD_RATIO
            print(f"  cold start: {ratio:.2f} x the steady p50 <= {TARGET_COLD_RATIO:g}: "
                  f"{verdict(ratio <= TARGET_COLD_RATIO)}")
        return 0 if ok_all else 1
    finally:
        for s in services:
            s.stop()


if __name__ == "__main__":
    sys.exit(main())
