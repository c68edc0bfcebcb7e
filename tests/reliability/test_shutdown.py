"""Shutdown keeps the error contract (issue 15, item 6): after SIGTERM the requests waiting in
the queue get the JSON 503 ``unavailable`` with ``Retry-After`` at once, new ones are refused
at once, and a request still planning when the graceful window ends gets the same JSON 503,
not uvicorn's text/plain 500. A real `citrus-planner serve` of its own (one worker, a 1.5 s
window), stopped by the test.
"""

from __future__ import annotations

import signal
import threading
import time

import httpx
import pytest

from tests.api.conftest import wait_until
from tests.reliability.live import serve_process
from tests.reliability.scenes import dense_request

GRACE_S = 1.5


@pytest.fixture
def stoppable(tmp_path):
    env = {"CITRUS_SHUTDOWN_GRACE_S": str(GRACE_S), "CITRUS_MAX_TIME_BUDGET_MS": "10000",
           "CITRUS_TIMEOUT_MARGIN_MS": "2000", "CITRUS_ACCESS_LOG": "true"}
    with serve_process(tmp_path / "server.log", workers=1, queue_size=2, env=env) as live:
        yield live


def _send(url: str, body: dict, out: dict, key: str) -> None:
    t0 = time.monotonic()
    try:
        response = httpx.post(f"{url}/plan", json=body, timeout=60)
        out[key] = (response, time.monotonic())
    except httpx.HTTPError as exc:
        out[key] = (exc, time.monotonic())
    out[key + "_sent"] = t0


def test_sigterm_refuses_queued_and_new_work_at_once_and_cut_off_work_gets_json(stoppable, paper):
    url = stoppable.url
    long = dense_request(2000, open_line=False, time_budget_ms=8000.0)
    out: dict = {}
    planning = threading.Thread(target=_send, args=(url, long, out, "planning"), daemon=True)
    planning.start()
    wait_until(lambda: httpx.get(f"{url}/health", timeout=5).json()["workers_busy"] == 1, 30,
               "the long plan to start")
    queued = threading.Thread(target=_send, args=(url, paper, out, "queued"), daemon=True)
    queued.start()
    wait_until(lambda: httpx.get(f"{url}/health", timeout=5).json()["queue_depth"] == 1, 30,
               "the second request to queue")
    t_signal = time.monotonic()
    stoppable.proc.send_signal(signal.SIGTERM)
    queued.join(30)
    planning.join(30)

    response, at = out["queued"]
    assert isinstance(response, httpx.Response), response
    assert response.status_code == 503 and response.json()["reason"] == "unavailable"
    assert response.headers["Retry-After"] == "1"
    assert at - t_signal < 0.5, f"the queued request waited {at - t_signal:.2f} s"

    response, at = out["planning"]
    assert isinstance(response, httpx.Response), response
    assert response.headers["content-type"] == "application/json", response.text
    assert response.status_code == 503 and response.json()["reason"] == "unavailable"
    assert response.headers["Retry-After"] == "1"
    assert GRACE_S - 0.3 < at - t_signal < GRACE_S + 2.0

    try:
        late = httpx.post(f"{url}/plan", json=paper, timeout=5)
        assert late.status_code == 503 and late.json()["reason"] == "unavailable"
    except httpx.ConnectError:
        pass  # the listening socket is closed: refused at once too
    # uvicorn re-raises the signal it caught once it has shut down: -SIGTERM, or 0
    assert stoppable.proc.wait(30) in (0, -signal.SIGTERM)
    log = stoppable.log()
    assert '"event":"stopped"' in log
    assert "Exception in ASGI application" not in log
    lines = [r for r in stoppable.access_lines() if r["path"] == "/plan"]
    assert sorted((r["status"], r.get("reason")) for r in lines)[-2:] == \
        [(503, "unavailable"), (503, "unavailable")]
