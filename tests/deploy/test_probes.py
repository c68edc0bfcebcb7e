"""/livez, /readyz, HEAD /health, the socket open during warm-up, and start-up and shutdown in
the log's JSON: over real HTTP on loopback."""

from __future__ import annotations

import asyncio
import json
import os
import signal
import socket
import subprocess
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import httpx
import pytest
import uvicorn

import app.api.main as main_module
from app.api.settings import ServiceSettings
from app.models.examples import PAPER_TABLE6_EXAMPLE
from tests.api.conftest import wait_until
from tests.reliability.live import free_port, wait_healthy


def test_a_warm_server_is_alive_and_ready(live):
    for path in ("/livez", "/readyz"):
        response = httpx.get(f"{live.url}{path}")
        assert response.status_code == 200, path
        assert response.json()["workers_alive"] == response.json()["workers"] == 1
    assert httpx.get(f"{live.url}/livez").json()["status"] == "alive"
    assert httpx.get(f"{live.url}/readyz").json()["status"] == "ready"


@pytest.mark.parametrize("path", ["/health", "/livez", "/readyz"])
def test_head_answers_like_get_without_a_body(live, path):
    response = httpx.head(f"{live.url}{path}")
    assert response.status_code == 200 and response.content == b""


@contextmanager
def uvicorn_thread(app) -> Iterator[str]:
    """``app`` under uvicorn in a thread, on a socket bound here; yields the URL as soon as the
    server answers anything at all (unlike tests.reliability.live, which waits for ready)."""
    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    url = f"http://127.0.0.1:{sock.getsockname()[1]}"
    server = uvicorn.Server(uvicorn.Config(app, log_level="warning", lifespan="on"))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    try:
        def answers() -> bool:
            try:
                httpx.get(f"{url}/livez", timeout=1.0)
                return True
            except httpx.HTTPError:
                return False

        wait_until(answers, timeout_s=60.0, what="the server to answer")
        yield url
    finally:
        server.should_exit = True
        thread.join(30)
        sock.close()


def test_the_socket_is_open_and_not_ready_while_the_workers_warm_up(monkeypatch):
    gate = threading.Event()
    original = main_module.start_pool

    async def held_start(app, pool, timeout_s):
        while not gate.is_set():  # warm-up held here until the test has looked
            await asyncio.sleep(0.01)
        await original(app, pool, timeout_s)

    monkeypatch.setattr(main_module, "start_pool", held_start)
    app = main_module.create_app(ServiceSettings(workers=1, queue_size=0, access_log=False))
    with uvicorn_thread(app) as url:
        ready = httpx.get(f"{url}/readyz")
        assert (ready.status_code, ready.json()["status"]) == (503, "starting")
        assert httpx.get(f"{url}/livez").status_code == 200  # slow is not dead
        assert httpx.get(f"{url}/health").status_code == 503  # /health's contract holds
        assert httpx.head(f"{url}/health").status_code == 503
        plan = httpx.post(f"{url}/plan", json=PAPER_TABLE6_EXAMPLE)
        assert plan.status_code == 503 and plan.json()["reason"] == "unavailable"
        assert plan.headers["Retry-After"] == "1"
        gate.set()
        wait_until(lambda: httpx.get(f"{url}/readyz").status_code == 200, timeout_s=300.0,
                   what="/readyz after the warm-up")
        assert httpx.get(f"{url}/health").json()["status"] == "ok"
        assert httpx.post(f"{url}/plan", json=PAPER_TABLE6_EXAMPLE,
                          timeout=30).json()["status"] == "reached"


def serve(tmp_path: Path, env: dict[str, str]) -> tuple[subprocess.Popen, str, Path]:
    port = free_port()
    log = tmp_path / "serve.log"
    full_env = {k: v for k, v in os.environ.items() if not k.startswith("CITRUS_")}
    full_env.update(env, CITRUS_PORT=str(port), CITRUS_WORKERS="1")
    with open(log, "w") as out:
        proc = subprocess.Popen([sys.executable, "-m", "app", "serve"], env=full_env,
                                stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
    return proc, f"http://127.0.0.1:{port}", log


def events(log: Path) -> list[str]:
    lines = [json.loads(line) for line in log.read_text().splitlines() if line.strip()]
    return [line["event"] for line in lines if "event" in line]


def test_start_up_and_shutdown_are_logged_as_json_lines(tmp_path):
    proc, url, log = serve(tmp_path, {})
    try:
        wait_healthy(url, alive=lambda: proc.poll() is None)
        proc.send_signal(signal.SIGTERM)
        # uvicorn re-raises the signal once it has shut down cleanly
        assert proc.wait(60) in (0, -signal.SIGTERM)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
    text = log.read_text()
    for line in text.splitlines():  # uvicorn's own lines included: one JSON object each
        if line.strip():
            json.loads(line)
    assert events(log) == ["starting", "warmup_start", "ready", "stopping", "stopped"], text
    assert "compiling kernels..." in text


def test_a_pool_that_cannot_start_stops_the_service(tmp_path):
    # no worker loads the robot within 10 ms: the start fails, and serve exits with 1
    proc, url, log = serve(tmp_path, {"CITRUS_STARTUP_TIMEOUT_S": "0.01"})
    try:
        assert proc.wait(120) == 1
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
    assert "warmup_failed" in events(log), log.read_text()
