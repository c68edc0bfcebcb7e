"""End-to-end benchmark of the planning service over loopback.

Starts ``citrus-planner serve`` (one uvicorn process, ``--workers`` planning processes) on a
free 127.0.0.1 port, or uses ``--url``, then sends ``--requests`` plan requests per scenario
from ``--concurrency`` asyncio clients (default 2) (one httpx connection each: a bounded loop, never more
than ``--concurrency`` requests in flight) and prints, per scenario:

- end-to-end latency p50 / p99 / max (client send to parsed response), milliseconds;
- throughput, plans per second over the scenario's wall time;
- the same for the paper scene with 1, 2 and 4 clients (latency grows with queueing once the
  clients outnumber the workers; throughput saturates);
- the core's own ``planning_time_ms`` and the worker's ``worker_time_ms`` (p50), so the
  service's overhead (HTTP, validation, IPC) reads as the difference.

Scenarios: ``paper`` (Table 6, explicit goal), ``canopy`` (``app.core.scenarios.random_canopy``:
60 spheres + 20 branch segments in front of the arm, the first seed from ``--canopy-seed`` that
IAPF reaches, explicit goal) and ``tree`` (``examples/small_tree.json``: a fruit, so IK too).
Targets (issue 4, 2-core machine): paper p50 <= 10 ms and >= 100 plans/s. The benchmark's
client runs on the same cores as the service, so the figures include its CPU.

    .venv/bin/python bench/bench_service.py [--requests 1000] [--concurrency 4] [--url URL]
"""

from __future__ import annotations

import argparse
import asyncio
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from app.models.examples import PAPER_TABLE6_EXAMPLE, SMALL_TREE_EXAMPLE  # noqa: E402

TARGET_P50_MS = 10.0
TARGET_RATE = 100.0


def canopy_request(first_seed: int) -> tuple[dict, int]:
    """A random canopy (60 spheres + 20 segments) as a request, from the first seed IAPF reaches."""
    from app.core.planning.planner import plan
    from app.core.model.robot import load_robot
    from app.core.scenarios import random_canopy

    robot = load_robot()
    for seed in range(first_seed, first_seed + 50):
        case = random_canopy(seed, 60, 20)
        if plan(robot, case.scene, case.start, case.goal).reached:
            break
    else:
        raise SystemExit("no canopy seed in 50 that IAPF reaches")
    spheres = [{"center": s[:3].tolist(), "radius": float(s[3])} for s in case.scene.spheres()]
    segments = [
        {"start": g[0:3].tolist(), "end": g[3:6].tolist(), "radius": float(g[6])}
        for g in case.scene.segments()
    ]
    return {
        "start": case.start.tolist(),
        "goal": case.goal.tolist(),
        "scene": {"spheres": spheres, "segments": segments},
    }, seed


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_server(workers: int) -> tuple[subprocess.Popen, str]:
    port = free_port()
    exe = Path(sys.executable).with_name("citrus-planner")
    env = dict(os.environ, CITRUS_ACCESS_LOG="false", CITRUS_QUEUE_SIZE="64")
    proc = subprocess.Popen(
        [str(exe), "serve", "--host", "127.0.0.1", "--port", str(port), "--workers", str(workers)],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
    )
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise SystemExit(f"server exited: {proc.stderr.read().decode()[-2000:]}")
        try:
            if httpx.get(f"{url}/health", timeout=1.0).status_code == 200:
                return proc, url
        except httpx.HTTPError:
            pass
        time.sleep(0.1)
    proc.kill()
    raise SystemExit("server did not become healthy within 120 s")


async def run_scenario(url: str, body: dict, n: int, concurrency: int) -> dict:
    latencies: list[float] = []
    core: list[float] = []
    worker: list[float] = []
    failures: dict[str, int] = {}
    reached = 0
    remaining = n

    async def client() -> None:
        nonlocal remaining, reached
        async with httpx.AsyncClient(base_url=url, timeout=30.0) as http:
            while remaining > 0:
                remaining -= 1
                t0 = time.perf_counter()
                response = await http.post("/plan", json=body)
                data = response.json()
                latencies.append((time.perf_counter() - t0) * 1e3)
                if response.status_code != 200:
                    key = f"{response.status_code} {data.get('reason')}"
                    failures[key] = failures.get(key, 0) + 1
                    continue
                reached += data["status"] == "reached"
                core.append(data["metrics"]["planning_time_ms"])
                worker.append(data["metrics"]["worker_time_ms"])

    t0 = time.perf_counter()
    await asyncio.gather(*(client() for _ in range(concurrency)))
    wall = time.perf_counter() - t0
    return {
        "n": n, "wall_s": wall, "rate": n / wall, "latencies": latencies, "core": core,
        "worker": worker, "failures": failures, "reached": reached,
    }


def pct(values: list[float], q: float) -> float:
    if not values:
        return float("nan")
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(q / 100 * (len(ordered) - 1))))]


def row(name: str, r: dict) -> str:
    lat = r["latencies"]
    return (f"{name:<18}{pct(lat, 50):8.2f}{pct(lat, 99):8.2f}{max(lat):8.2f}{r['rate']:9.1f}"
            f"{pct(r['core'], 50):10.2f}{pct(r['worker'], 50):11.2f}"
            f"{r['reached']:>5}/{r['n']:<4} {r['failures'] or ''}")


def git_commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                             text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "app", "bench"], cwd=ROOT,
                               capture_output=True, text=True).stdout.strip()
        return out + ("+dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--url", default=None, help="benchmark a running service instead")
    ap.add_argument("--workers", type=int, default=2, help="pool size of the started service")
    ap.add_argument("--requests", type=int, default=1000, help="requests per scenario")
    ap.add_argument("--concurrency", type=int, default=2,
                    help="concurrent clients (default 2: one request per worker in flight)")
    ap.add_argument("--warmup", type=int, default=50, help="unmeasured requests per scenario")
    ap.add_argument("--canopy-seed", type=int, default=0, help="first canopy seed to try")
    args = ap.parse_args()

    canopy, seed = canopy_request(args.canopy_seed)
    # issue 4's target was set for the validated waypoints; issue 7 then added the timed
    # motion (smoothing + TOPP-RA, ~5-10 ms a plan): measure both, side by side
    untimed = {**PAPER_TABLE6_EXAMPLE, "motion": {"timing": False}}
    scenarios = {
        "paper": PAPER_TABLE6_EXAMPLE,
        "paper, untimed": untimed,
        f"canopy(seed={seed})": canopy,
        "tree(fruit)": SMALL_TREE_EXAMPLE,
    }
    proc = None
    url = args.url
    if url is None:
        proc, url = start_server(args.workers)
    try:
        health = httpx.get(f"{url}/health", timeout=5.0).json()
        print(f"citrus-planner {health['version']} at commit {git_commit()}; {url}; "
              f"{health['workers']} workers, capacity {health['capacity']}; "
              f"{os.cpu_count()} CPUs; {args.requests} requests x {args.concurrency} clients")
        header = (f"{'scenario':<18}{'p50 ms':>8}{'p99 ms':>8}{'max ms':>8}{'plans/s':>9}"
                  f"{'core p50':>10}{'worker p50':>11}{'reached':>9}  failures")
        print(header)
        results = {}
        for name, body in scenarios.items():
            asyncio.run(run_scenario(url, body, args.warmup, args.concurrency))
            results[name] = asyncio.run(run_scenario(url, body, args.requests, args.concurrency))
            print(row(name, results[name]))
        print(f"paper scene by number of concurrent clients ({args.requests} requests each):")
        for clients in sorted({1, 2, 4} - {args.concurrency}):
            r = asyncio.run(run_scenario(url, PAPER_TABLE6_EXAMPLE, args.requests, clients))
            print(row(f"paper, {clients} client{'s' if clients > 1 else ''}", r))
        verdicts = []
        for name in ("paper", "paper, untimed"):
            r = results[name]
            p50, rate = pct(r["latencies"], 50), r["rate"]
            ok = p50 <= TARGET_P50_MS and rate >= TARGET_RATE
            verdicts.append(ok)
            print(f"target ({name}, {args.concurrency} clients): p50 {p50:.2f} ms <= "
                  f"{TARGET_P50_MS:g} and {rate:.0f} plans/s >= {TARGET_RATE:.0f}:"
                  f" {'met' if ok else 'NOT met'}")
        return 0 if all(verdicts) else 1
    finally:
        if proc is not None:
            proc.terminate()
            try:
                proc.wait(15)
            except subprocess.TimeoutExpired:
                proc.kill()


if __name__ == "__main__":
    sys.exit(main())
