"""The fleet without Docker: two `citrus-planner serve` replicas on loopback ports behind
Debian's nginx, configured from the project's own template (deploy/nginx/nginx.conf.template).
600 plans go through it from a few concurrent clients; one replica is killed (SIGKILL) a third
of the way in. Every plan must come back reached: what nginx cannot re-send (a POST already
sent to the dead replica: 502) the client re-sends (citrus_planner_client retries 502, 503 and
connection failures). Both replicas must have served.

Skipped, saying why, only when no nginx binary exists (.ci/run installs Debian's nginx).
``BALANCING_REPORT=path`` writes the figures as JSON (docs/deployment.md quotes them).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import threading
import time
from collections import Counter
from contextlib import ExitStack
from pathlib import Path
from string import Template

import httpx
import pytest

from citrus_planner_client import PlannerClient, PlannerError
from app.models.examples import PAPER_TABLE6_EXAMPLE
from tests.api.conftest import wait_until
from tests.reliability.live import free_port, serve_process

ROOT = Path(__file__).resolve().parents[2]
TEMPLATE = ROOT / "deploy" / "nginx" / "nginx.conf.template"
NGINX = shutil.which("nginx") or next(
    (p for p in ("/usr/sbin/nginx", "/usr/local/sbin/nginx") if os.access(p, os.X_OK)), None)

REQUESTS = 600
CLIENTS = 4
KILL_AFTER = REQUESTS // 3
JOIN_TIMEOUT_S = 600.0

pytestmark = pytest.mark.skipif(
    NGINX is None, reason="no nginx binary: install Debian's nginx (apt-get install nginx; "
    ".ci/run does it) to run the balancing test")


def render(listen: str, upstreams: list[str], run_dir: Path, access_log: Path) -> str:
    """The template with the values envsubst would put in (only these four names)."""
    servers = "\n".join(f"        server {u} max_fails=1 fail_timeout=10s;" for u in upstreams)
    return Template(TEMPLATE.read_text()).safe_substitute(
        LISTEN=listen, UPSTREAM_SERVERS=servers, RUN_DIR=str(run_dir),
        ACCESS_LOG=str(access_log))


class CountingTransport(httpx.HTTPTransport):
    """Counts every attempt the client makes (first tries and retries)."""

    def __init__(self) -> None:
        super().__init__()
        self.attempts = 0
        self._lock = threading.Lock()

    def handle_request(self, request: httpx.Request) -> httpx.Response:
        with self._lock:
            self.attempts += 1
        return super().handle_request(request)


def test_two_replicas_behind_nginx_lose_no_request_when_one_dies(tmp_path):
    with ExitStack() as stack:
        replicas = [stack.enter_context(serve_process(tmp_path / f"replica{i}.log", workers=1,
                                                      queue_size=4))
                    for i in range(2)]
        addresses = [r.url.removeprefix("http://") for r in replicas]
        port = free_port()
        run_dir = tmp_path / "nginx"
        run_dir.mkdir()
        access_log = run_dir / "access.log"
        conf = run_dir / "nginx.conf"
        conf.write_text(render(f"127.0.0.1:{port}", addresses, run_dir, access_log))
        directives = f"daemon off; pid {run_dir}/nginx.pid;"
        check = subprocess.run([NGINX, "-t", "-p", str(run_dir), "-c", str(conf), "-g",
                                directives], capture_output=True, text=True)
        assert check.returncode == 0, check.stderr
        with open(run_dir / "stderr.log", "w") as err:
            nginx = subprocess.Popen([NGINX, "-p", str(run_dir), "-c", str(conf), "-g",
                                      directives], stdout=err, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL)
        stack.callback(_stop, nginx)
        url = f"http://127.0.0.1:{port}"

        def through_nginx_ready() -> bool:
            try:
                return httpx.get(f"{url}/readyz", timeout=2.0).status_code == 200
            except httpx.HTTPError:
                return False

        wait_until(through_nginx_ready, timeout_s=30.0, what="nginx to answer")

        transport = CountingTransport()
        client = stack.enter_context(PlannerClient(
            url, transport=transport, max_retries=6, backoff_s=0.05, deadline_s=60.0))
        done = Counter()
        failures: list[str] = []
        latencies: list[float] = []
        lock = threading.Lock()
        next_index = iter(range(REQUESTS))
        killed = threading.Event()
        victim = replicas[1]

        def run() -> None:
            while True:
                with lock:
                    index = next(next_index, None)
                if index is None:
                    return
                t0 = time.perf_counter()
                try:
                    plan = client.plan(PAPER_TABLE6_EXAMPLE)
                    outcome = plan.status
                except PlannerError as exc:
                    outcome = "error"
                    with lock:
                        failures.append(repr(exc))
                with lock:
                    done[outcome] += 1
                    latencies.append(time.perf_counter() - t0)
                    finished = sum(done.values())
                if finished == KILL_AFTER and not killed.is_set():
                    killed.set()
                    victim.proc.send_signal(signal.SIGKILL)  # mid-run, requests in flight

        threads = [threading.Thread(target=run, daemon=True) for _ in range(CLIENTS)]
        t0 = time.perf_counter()
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join(JOIN_TIMEOUT_S)
        wall_s = time.perf_counter() - t0
        assert not any(t.is_alive() for t in threads), "the clients did not finish"

        assert killed.is_set() and victim.proc.wait(30) == -signal.SIGKILL
        assert failures == [] and done == {"reached": REQUESTS}, (failures[:5], done)

        lines = [json.loads(line) for line in access_log.read_text().splitlines()]
        plans = [line for line in lines if line["uri"] == "/v1/plan"]
        served = Counter()
        for line in plans:
            if line["status"] == 200:  # the replica that answered is the last one tried
                served[line["upstream"].split(", ")[-1]] += 1
        assert served[addresses[0]] > 0 and served[addresses[1]] > 0, served
        assert sum(served.values()) == REQUESTS  # one answered attempt per plan
        survivor_metrics = httpx.get(f"{replicas[0].url}/metrics").text
        assert 'citrus_planner_plans_total{reason="",route="/plan",status="reached"}' in \
            survivor_metrics

    report = {
        "requests": REQUESTS, "clients": CLIENTS, "killed_after": KILL_AFTER,
        "reached": done["reached"], "attempts": transport.attempts,
        "client_retries": transport.attempts - REQUESTS,
        "nginx_statuses": dict(Counter(line["status"] for line in plans)),
        "served_by_replica": {("killed" if a == addresses[1] else "survivor"): served[a]
                              for a in addresses},
        "wall_s": round(wall_s, 2),
        "p50_ms": round(sorted(latencies)[len(latencies) // 2] * 1e3, 1),
        "max_ms": round(max(latencies) * 1e3, 1),
    }
    print("\nbalancing:", json.dumps(report))
    if os.environ.get("BALANCING_REPORT"):
        Path(os.environ["BALANCING_REPORT"]).write_text(json.dumps(report, indent=2) + "\n")


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGQUIT)  # nginx's graceful stop
        try:
            proc.wait(15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(10)
