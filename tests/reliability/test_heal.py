"""A pool that heals and work that stops when nobody waits (issue 15, items 3, 7, 10): a
replacement worker that cannot even be created (EMFILE from ``Pipe()``) is retried until it
is, and the pool is ``ok`` again; a client that leaves cancels its job in the worker within
milliseconds; a request received in full is never cut by the read timeout; a 500's access
line has its reason; identical log lines are held back.

The app runs under uvicorn in a thread of this process (real planner, two workers) with the
connection handling of ``citrus-planner serve``.
"""

from __future__ import annotations

import errno
import json
import logging
import os
import signal
import socket
import time
from collections.abc import Iterator
from dataclasses import dataclass
from urllib.parse import urlsplit

import httpx
import pytest

from app.api.deps import get_plan_job
from app.api.logs import ACCESS_LOGGER
from app.api.main import create_app
from app.api.settings import ServiceSettings
from tests.api.conftest import wait_until
from tests.reliability.live import raw_post, serve_in_thread
from tests.reliability.scenes import dense_request

# alone on the machine (`make test`'s second run): a freed worker and a retried replacement are
# timed
pytestmark = pytest.mark.serial

SETTINGS = ServiceSettings(
    workers=2, queue_size=2, time_budget_ms=1000.0, max_time_budget_ms=10_000.0,
    timeout_margin_ms=2000.0, queue_timeout_ms=20_000.0, retry_after_s=1, access_log=True,
    request_read_timeout_s=1.0,
)


class _Records(logging.Handler):
    def __init__(self) -> None:
        super().__init__()
        self.records: list[logging.LogRecord] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.records.append(record)

    def access(self, request_id: str) -> list[dict]:
        return [dict(r.fields) for r in self.records
                if r.name == ACCESS_LOGGER and r.fields.get("request_id") == request_id]


@dataclass
class Live:
    url: str
    app: object
    log: _Records

    @property
    def pool(self):
        return self.app.state.pool

    def health(self) -> dict:
        return httpx.get(f"{self.url}/health", timeout=10).json()


@pytest.fixture(scope="module")
def live() -> Iterator[Live]:
    records = _Records()
    loggers = [logging.getLogger(n) for n in (ACCESS_LOGGER, "citrus_planner.pool")]
    for lg in loggers:
        lg.addHandler(records)
    logging.getLogger("citrus_planner.pool").setLevel(logging.INFO)
    app = create_app(SETTINGS)
    try:
        with serve_in_thread(app, SETTINGS) as url:
            yield Live(url, app, records)
    finally:
        for lg in loggers:
            lg.removeHandler(records)


@pytest.fixture(scope="module")
def closed() -> dict:
    """2000 spheres round the straight line: the field stops, RRT-Connect searches until the
    budget is spent."""
    return dense_request(2000, open_line=False)


def _wait_idle(pool, timeout_s: float) -> float:
    t0 = time.monotonic()
    wait_until(lambda: not pool.busy_pids(), timeout_s, "the worker to be free")
    return time.monotonic() - t0


def test_a_client_that_leaves_frees_its_worker_within_milliseconds(live, closed):
    """Before: the worker planned for nobody until the budget (here 8 s) was spent."""
    before = live.health()["worker_restarts"]
    body = {**closed, "planner": {**closed["planner"], "time_budget_ms": 8000.0}}
    url = urlsplit(live.url)
    sock = socket.create_connection((url.hostname, url.port))
    sock.sendall(raw_post("/plan", json.dumps(body).encode(), url.hostname,
                          {"X-Request-ID": "leaves-while-planning"}))
    wait_until(lambda: live.pool.busy_pids(), 30, "the job to start")
    time.sleep(0.5)  # well into the search
    t0 = time.monotonic()
    sock.close()
    freed_s = _wait_idle(live.pool, 10.0)
    took_ms = (time.monotonic() - t0) * 1e3
    print(f"\nworker free {took_ms:.1f} ms after the client closed (budget 8000 ms)")
    assert freed_s < 0.5
    wait_until(lambda: live.log.access("leaves-while-planning"), 5, "its log line")
    (line,) = live.log.access("leaves-while-planning")
    assert (line["status"], line["reason"]) == (499, "client_disconnected")
    assert live.health()["worker_restarts"] == before, "the job was cancelled, not killed"
    assert live.pool.stats().in_flight == 0  # its admission slot came back with the worker
    assert httpx.post(f"{live.url}/plan", json=dense_request(10), timeout=30).status_code == 200


def test_a_request_received_in_full_is_not_cut_by_the_read_timeout(live, closed):
    body = {**closed, "planner": {**closed["planner"], "time_budget_ms": 2500.0}}
    t0 = time.monotonic()
    response = httpx.post(f"{live.url}/plan", json=body, timeout=30)
    assert response.status_code == 200, response.text[:300]
    assert response.json()["reason"] == "time_budget"
    assert time.monotonic() - t0 > SETTINGS.request_read_timeout_s + 1.0


class _FailingPipes:
    """The pool's multiprocessing context with ``Pipe()`` raising EMFILE ``failures`` times."""

    def __init__(self, ctx, failures: int) -> None:
        self._ctx = ctx
        self.failures = failures

    def Pipe(self, *args, **kwargs):  # noqa: N802 (multiprocessing's name)
        if self.failures > 0:
            self.failures -= 1
            raise OSError(errno.EMFILE, os.strerror(errno.EMFILE))
        return self._ctx.Pipe(*args, **kwargs)

    def __getattr__(self, name):
        return getattr(self._ctx, name)


def test_a_replacement_that_cannot_be_created_is_retried_until_the_pool_is_ok(live, paper):
    """Issue 15: with the descriptors exhausted, ``Pipe()`` raised EMFILE, the task replacing
    the dead worker ended, and the pool said ``degraded`` for good. Now the creation is
    retried with a back-off and the pool is ``ok`` once it succeeds."""
    pool = live.pool
    before = live.health()
    assert before["status"] == "ok"
    ctx = pool._ctx
    pool._ctx = _FailingPipes(ctx, failures=4)
    try:
        victim = pool.worker_pids()[0]
        t0 = time.monotonic()
        os.kill(victim, signal.SIGKILL)
        wait_until(lambda: live.health()["status"] == "degraded", 10, "degraded")
        # meanwhile the other worker serves
        assert httpx.post(f"{live.url}/plan", json=paper, timeout=30).status_code == 200
        wait_until(lambda: pool._ctx.failures == 0, 20, "four failed attempts")
        wait_until(lambda: live.health()["status"] == "ok", 60, "ok again")
        healed_s = time.monotonic() - t0
    finally:
        pool._ctx = ctx
    after = live.health()
    print(f"\nEMFILE x4 on respawn: ok again {healed_s:.1f} s after the kill")
    assert after["workers_alive"] == SETTINGS.workers
    assert after["worker_restarts"] == before["worker_restarts"] + 1
    assert victim not in pool.worker_pids()
    failed = [r for r in live.log.records if getattr(r, "fields", {}).get("event") == "respawn_failed"]
    assert len(failed) == 4
    assert all("Too many open files" in r.getMessage() for r in failed)


def test_a_500s_access_line_has_its_reason(live, paper):
    """An error no handler expected is answered by the outermost handler, after the access
    line was written: the line had no reason."""

    def broken():
        raise RuntimeError("a bug in a dependency")

    live.app.dependency_overrides[get_plan_job] = broken
    try:
        response = httpx.post(f"{live.url}/plan", json=paper, timeout=30,
                              headers={"X-Request-ID": "a-bug"})
    finally:
        live.app.dependency_overrides.pop(get_plan_job, None)
    assert response.status_code == 500 and response.json()["reason"] == "internal_error"
    wait_until(lambda: live.log.access("a-bug"), 5, "its log line")
    (line,) = live.log.access("a-bug")
    assert (line["status"], line["reason"]) == (500, "internal_error")


def test_identical_log_lines_are_held_back_and_counted():
    """Issue 15: the accept loop wrote the same EMFILE traceback 190 000 times (77 MB)."""
    from app.api.logs import RepeatFilter

    records = _Records()
    now = [0.0]  # the filter's clock, so a slow machine cannot close the window mid-flood
    records.addFilter(RepeatFilter(window_s=0.2, clock=lambda: now[0]))
    log = logging.getLogger("tests.repeat")
    log.propagate = False
    log.addHandler(records)
    try:
        exc = (OSError, OSError(errno.EMFILE, "Too many open files"), None)
        for _ in range(10_000):
            log.error("socket.accept() out of system resource", exc_info=exc)
            now[0] += 1e-6
        log.error("a different line")
        now[0] += 0.25
        log.error("socket.accept() out of system resource", exc_info=exc)
    finally:
        log.removeHandler(records)
    messages = [r.getMessage() for r in records.records]
    assert len(messages) == 3, messages
    assert records.records[2].fields["repeated"] == 9_999
    assert "9999 identical lines" in messages[2]
