"""The real thing: `citrus-planner serve` in its own process on a free loopback port,
planned over HTTP with the client (sync and async) and with `citrus-planner plan --url`."""

from __future__ import annotations

import asyncio
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from app.cli import main
from app.client import AsyncPlannerClient, PlannerClient, PlannerError
from tests.api.conftest import assert_path

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
STARTUP_TIMEOUT_S = 120.0


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def worker_pids(pid: int) -> set[int]:
    """The server's spawned worker processes (not multiprocessing's resource tracker)."""
    found: set[int] = set()
    for task in Path(f"/proc/{pid}/task").glob("*"):
        text = (task / "children").read_text() if (task / "children").exists() else ""
        for child in map(int, text.split()):
            cmdline = Path(f"/proc/{child}/cmdline")
            if cmdline.exists() and b"spawn_main" in cmdline.read_bytes():
                found.add(child)
    return found


@pytest.fixture(scope="module")
def server():
    port = free_port()
    exe = Path(sys.executable).with_name("citrus-planner")
    env = dict(os.environ, CITRUS_ACCESS_LOG="false")
    proc = subprocess.Popen(
        [str(exe), "serve", "--host", "127.0.0.1", "--port", str(port), "--workers", "2"],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + STARTUP_TIMEOUT_S
    try:
        while True:
            if proc.poll() is not None:
                pytest.fail(f"the server exited with {proc.returncode}:\n{proc.stdout.read()}")
            try:
                if httpx.get(f"{url}/health", timeout=1.0).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            if time.monotonic() > deadline:
                pytest.fail(f"/health not ready within {STARTUP_TIMEOUT_S} s")
            time.sleep(0.1)
        yield proc, url
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)


def test_real_server_plans_over_http(server, capsys):
    proc, url = server
    workers = worker_pids(proc.pid)
    if any(Path(f"/proc/{proc.pid}/task").glob("*/children")):  # kernel with CONFIG_PROC_CHILDREN
        assert len(workers) == 2
    paper = json.loads((EXAMPLES / "paper_table6.json").read_text())
    tree = json.loads((EXAMPLES / "small_tree.json").read_text())

    with PlannerClient(url, timeout=30.0) as client:
        health = client.health()
        assert health.status == "ok" and health.workers == health.workers_alive == 2
        plan = client.plan(paper)
        assert_path(plan.model_dump(), start=paper["start"], goal=paper["goal"])
        with pytest.raises(PlannerError) as refused:
            client.plan({"start": [0.0] * 6})
        assert refused.value.status_code == 422 and refused.value.reason == "invalid_request"

    async def plan_async():
        async with AsyncPlannerClient(url) as client:
            return await asyncio.gather(client.plan(tree), client.plan(paper))

    fruit_plan, paper_plan = asyncio.run(plan_async())
    assert_path(fruit_plan.model_dump(), start=tree["start"])
    assert fruit_plan.retreat is not None and fruit_plan.approach.distance_m == 0.08
    assert_path(paper_plan.model_dump(), goal=paper["goal"])

    capsys.readouterr()
    assert main(["plan", str(EXAMPLES / "small_tree.json"), "--url", url]) == 0
    assert_path(json.loads(capsys.readouterr().out), start=tree["start"])

    # the picking cycle on the example tree, end to end through the real server
    tree_cycle = json.loads((EXAMPLES / "citrus_tree_cycle.json").read_text())
    with PlannerClient(url, timeout=60.0) as client:
        cycle = client.plan_cycle(tree_cycle)
    assert cycle.picked == [0, 1, 2] and cycle.skipped == []
    assert all(s.status == "reached" for f in cycle.fruits for s in f.steps if s.type == "motion")
    assert main(["plan", str(EXAMPLES / "citrus_tree_cycle.json"), "--url", url, "--compact"]) == 0
    assert json.loads(capsys.readouterr().out)["picked"] == [0, 1, 2]

    # a clean stop: SIGTERM ends uvicorn, the lifespan stops the pool, no worker is left
    # (uvicorn re-raises the signal after its graceful shutdown, hence -SIGTERM)
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(30) in (0, -signal.SIGTERM)
    log = proc.stdout.read()
    assert "Application shutdown complete" in log, log
    assert "died" not in log, log
    for pid in workers:  # the pool joined them before the lifespan returned
        assert not Path(f"/proc/{pid}").exists(), f"worker {pid} outlived the server"
