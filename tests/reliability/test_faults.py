"""Faults under load: a worker killed in the middle of a plan, a plan past its time budget and
one past its hard timeout, a client that disconnects while its request plans or waits.

The app runs under uvicorn in a thread of this process (two workers, queue of two), so the
workers can run ``hooks.faulty_plan_job``: the real planner, except for requests whose seed
asks for a hang or a delay. Throughout each test a background client sends ordinary plans
one after another and another polls ``/health``: every ordinary request must get its plan,
and every ``/health`` answer must agree with itself (``ok`` exactly when every worker is
alive, ``degraded`` while one is being replaced).
"""

from __future__ import annotations

import json
import logging
import os
import signal
import socket
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import httpx
import pytest

from app.api.logs import ACCESS_LOGGER
from app.api.main import create_app
from app.api.deps import get_plan_job
from app.api.settings import ServiceSettings
from app.models.examples import PAPER_TABLE6_EXAMPLE
from tests.api.conftest import assert_path, wait_until
from tests.reliability import hooks
from tests.reliability.live import serve_in_thread

# alone on the machine (`make test`'s second run): budgets and hard timeouts are asserted in
# wall-clock time
pytestmark = pytest.mark.serial

WORKERS, QUEUE_SIZE = 2, 2
SETTINGS = ServiceSettings(
    workers=WORKERS, queue_size=QUEUE_SIZE, time_budget_ms=1000.0, timeout_margin_ms=1000.0,
    queue_timeout_ms=20_000.0, retry_after_s=1, access_log=True,
)
MAX_LOAD_REQUESTS = 5000


class _Records(logging.Handler):
    def __init__(self) -> None:
        super().__init__()
        self.lines: list[dict] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.lines.append(dict(record.fields))


@dataclass
class Faulty:
    url: str
    app: object
    marks: Path
    log: _Records

    @property
    def pool(self):
        return self.app.state.pool

    def health(self) -> dict:
        return httpx.get(f"{self.url}/health", timeout=10).json()

    def marked(self, seed: int) -> list[int]:
        return [int(p.name.split("-")[1]) for p in self.marks.glob(f"{seed}-*")]

    def wait_marked(self, seed: int, count: int = 1) -> list[int]:
        wait_until(lambda: len(self.marked(seed)) >= count, 20, f"{count} job(s) of seed {seed}")
        return self.marked(seed)

    def line(self, request_id: str) -> dict | None:
        return next((r for r in self.log.lines if r["request_id"] == request_id), None)


@pytest.fixture(scope="module")
def faulty(tmp_path_factory) -> Iterator[Faulty]:
    marks = tmp_path_factory.mktemp("marks")
    previous = os.environ.get(hooks.MARK_DIR_ENV)
    os.environ[hooks.MARK_DIR_ENV] = str(marks)  # the workers inherit it when spawned
    records = _Records()
    logging.getLogger(ACCESS_LOGGER).addHandler(records)
    app = create_app(SETTINGS)
    app.dependency_overrides[get_plan_job] = lambda: hooks.faulty_plan_job
    try:
        with serve_in_thread(app) as url:
            yield Faulty(url, app, marks, records)
    finally:
        logging.getLogger(ACCESS_LOGGER).removeHandler(records)
        if previous is None:
            os.environ.pop(hooks.MARK_DIR_ENV, None)
        else:
            os.environ[hooks.MARK_DIR_ENV] = previous


def plan_body(seed: int = 0, **planner) -> dict:
    body = json.loads(json.dumps(PAPER_TABLE6_EXAMPLE))
    body["planner"] = {"seed": seed, **planner}
    return body


@dataclass
class Background:
    """Ordinary plans one after another, and /health polled every 20 ms, until stopped."""

    url: str
    answers: list[httpx.Response] = field(default_factory=list)
    health: list[dict] = field(default_factory=list)
    _stop: threading.Event = field(default_factory=threading.Event)
    _threads: list[threading.Thread] = field(default_factory=list)

    def __enter__(self) -> "Background":
        for target in (self._load, self._watch):
            thread = threading.Thread(target=target, daemon=True)
            thread.start()
            self._threads.append(thread)
        wait_until(lambda: self.answers and self.health, 30, "the background load to start")
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        for thread in self._threads:
            thread.join(60)

    def _load(self) -> None:
        with httpx.Client(base_url=self.url, timeout=30) as client:
            while not self._stop.is_set() and len(self.answers) < MAX_LOAD_REQUESTS:
                self.answers.append(client.post("/plan", json=plan_body()))

    def _watch(self) -> None:
        with httpx.Client(base_url=self.url, timeout=10) as client:
            while not self._stop.is_set() and len(self.health) < 10 * MAX_LOAD_REQUESTS:
                self.health.append(client.get("/health").json())
                time.sleep(0.02)

    def check(self) -> None:
        """Every ordinary request was planned; every health answer was self-consistent."""
        assert self.answers
        for response in self.answers:
            assert response.status_code == 200, response.text
            assert_path(response.json(), goal=PAPER_TABLE6_EXAMPLE["goal"])
        for h in self.health:
            assert_consistent(h)

    def statuses(self) -> list[str]:
        return [h["status"] for h in self.health]


def _summary(statuses: list[str]) -> str:
    return ", ".join(f"{s} x{statuses.count(s)}" for s in ("ok", "degraded", "unavailable")
                     if s in statuses)


def assert_consistent(h: dict) -> None:
    alive, workers = h["workers_alive"], h["workers"]
    expected = "ok" if alive == workers else ("unavailable" if alive == 0 else "degraded")
    assert h["status"] == expected, h
    assert 0 <= h["workers_busy"] <= alive <= workers, h
    assert 0 <= h["queue_depth"] <= h["in_flight"] <= h["capacity"], h
    assert h["robot_loaded"] == (alive > 0), h


def post_in_thread(url: str, body: dict, request_id: str) -> tuple[threading.Thread, dict]:
    out: dict = {}

    def send() -> None:
        t0 = time.monotonic()
        out["response"] = httpx.post(f"{url}/plan", json=body, timeout=60,
                                     headers={"X-Request-ID": request_id})
        out["at"] = time.monotonic()
        out["took"] = out["at"] - t0

    thread = threading.Thread(target=send, daemon=True)
    thread.start()
    return thread, out


def heal(faulty: Faulty, restarts: int) -> None:
    wait_until(lambda: (lambda h: h["status"] == "ok" and h["worker_restarts"] == restarts)(
        faulty.health()), 60, "the pool to replace its worker")


def test_worker_killed_mid_plan(faulty):
    restarts = faulty.health()["worker_restarts"]
    with Background(faulty.url) as load:
        thread, out = post_in_thread(faulty.url, plan_body(hooks.HANG_SEED), "killed-mid-plan")
        (pid,) = faulty.wait_marked(hooks.HANG_SEED)
        assert pid in faulty.pool.busy_pids()
        killed_at = time.monotonic()
        os.kill(pid, signal.SIGKILL)
        thread.join(30)
        response = out["response"]
        assert response.status_code == 500 and response.json()["reason"] == "worker_died"
        assert str(pid) in response.json()["detail"][0]["msg"]
        assert out["at"] - killed_at < 2.0  # answered as soon as the pipe broke
        heal(faulty, restarts + 1)
        healed_at = time.monotonic()
        served_during = len(load.answers)
        time.sleep(0.3)
    load.check()
    print(f"\nfaults killed: answered {1e3 * (out['at'] - killed_at):.0f} ms after the kill, "
          f"healed after {healed_at - killed_at:.2f} s; {len(load.answers)} other plans all "
          f"served; /health {_summary(load.statuses())}")
    assert len(load.answers) > served_during  # and after
    assert "degraded" in load.statuses() and load.statuses()[-1] == "ok"
    assert pid not in faulty.pool.worker_pids()
    line = faulty.line("killed-mid-plan")
    assert line["status"] == 500 and line["reason"] == "worker_died"


def test_plan_past_its_budget_and_job_past_its_hard_timeout(faulty):
    restarts = faulty.health()["worker_restarts"]
    with Background(faulty.url) as load:
        # the core's budget: a normal answer, on time
        # (steps of 1 urad: 5 ms goes neither to the goal nor as far as where the field would
        # stall; no fallback to finish for it)
        spent = httpx.post(f"{faulty.url}/plan", timeout=30, json=plan_body(
            max_step=1e-6, max_iterations=100_000, time_budget_ms=5, fallback=False))
        assert spent.status_code == 200
        body = spent.json()
        assert (body["status"], body["reason"]) == ("not_reached", "time_budget")
        assert body["metrics"]["worker_time_ms"] < 5 + 100
        # a wedged job: 504 at budget + margin, its worker killed and replaced
        thread, out = post_in_thread(
            faulty.url, plan_body(hooks.HANG_SEED, time_budget_ms=200), "past-hard-timeout")
        thread.join(30)
        response = out["response"]
        assert response.status_code == 504 and response.json()["reason"] == "worker_timeout"
        assert 1.2 <= out["took"] < 1.2 + 2.0  # 0.2 s budget + 1 s margin
        heal(faulty, restarts + 1)
        time.sleep(0.3)
    load.check()
    print(f"\nfaults budget: 5 ms budget spent, answered in worker "
          f"{body['metrics']['worker_time_ms']:.1f} ms; hard timeout 504 after {out['took']:.2f} s; "
          f"{len(load.answers)} other plans all served; /health {_summary(load.statuses())}")
    assert "degraded" in load.statuses() and load.statuses()[-1] == "ok"
    assert faulty.line("past-hard-timeout")["status"] == 504


def _send_raw(url: str, body: dict, request_id: str) -> socket.socket:
    host, port = url.removeprefix("http://").split(":")
    data = json.dumps(body).encode()
    sock = socket.create_connection((host, int(port)), timeout=30)
    sock.sendall(
        f"POST /plan HTTP/1.1\r\nHost: {host}\r\nContent-Type: application/json\r\n"
        f"X-Request-ID: {request_id}\r\nContent-Length: {len(data)}\r\n\r\n".encode() + data)
    return sock


def _read_status(sock: socket.socket) -> int:
    head = b""
    while b"\r\n" not in head:
        chunk = sock.recv(4096)
        assert chunk, "the server closed the connection"
        head += chunk
    return int(head.split()[1])


def test_client_disconnects_while_planning(faulty):
    restarts = faulty.health()["worker_restarts"]
    before = len(faulty.marked(hooks.SLOW_SEED))
    with Background(faulty.url) as load:
        sock = _send_raw(faulty.url, plan_body(hooks.SLOW_SEED), "gone-while-planning")
        (pid,) = set(faulty.wait_marked(hooks.SLOW_SEED, before + 1)[before:])
        sock.close()
        closed = time.monotonic()
        # logged at once as 499, long before the job could have finished
        wait_until(lambda: faulty.line("gone-while-planning") is not None, 5, "the log line")
        logged_after = time.monotonic() - closed
        assert logged_after < hooks.SLOW_S / 2
        line = faulty.line("gone-while-planning")
        assert line["status"] == 499 and line["reason"] == "client_disconnected"
        # the job cannot be interrupted without killing its worker: it keeps the worker and
        # its admission slot until it ends (and /health says so), then the worker serves again
        assert pid in faulty.pool.busy_pids()
        assert faulty.health()["in_flight"] >= 1
    wait_until(lambda: faulty.health()["in_flight"] == 0, hooks.SLOW_S + 5,
               "the abandoned job to end")
    load.check()
    assert set(load.statuses()) == {"ok"}
    assert faulty.health()["worker_restarts"] == restarts and pid in faulty.pool.worker_pids()
    print(f"\nfaults disconnect: logged 499 {1e3 * logged_after:.0f} ms after the close; "
          f"{len(load.answers)} other plans all served; /health {_summary(load.statuses())}")


def test_client_disconnects_while_queued(faulty):
    before = len(faulty.marked(hooks.SLOW_SEED))
    # both workers busy with slow jobs, one more request waiting in the queue
    held = [_send_raw(faulty.url, plan_body(hooks.SLOW_SEED), f"held-{i}") for i in range(2)]
    faulty.wait_marked(hooks.SLOW_SEED, before + 2)
    queued = _send_raw(faulty.url, plan_body(hooks.SLOW_SEED), "gone-while-queued")
    wait_until(lambda: faulty.health()["queue_depth"] == 1, 5, "the third request to queue")
    queued.close()
    closed = time.monotonic()
    # its place is given back at once, long before a worker is free
    wait_until(lambda: faulty.health()["in_flight"] == 2 and faulty.health()["queue_depth"] == 0,
               hooks.SLOW_S / 2, "the queued request to be withdrawn")
    print(f"\nfaults queued disconnect: place given back {1e3 * (time.monotonic() - closed):.0f} ms "
          "after the close")
    assert [_read_status(s) for s in held] == [200, 200]
    for s in held:
        s.close()
    time.sleep(0.2)
    assert len(faulty.marked(hooks.SLOW_SEED)) == before + 2  # the withdrawn job never ran
    line = faulty.line("gone-while-queued")
    assert line["status"] == 499 and line["reason"] == "client_disconnected"
    health = faulty.health()
    assert health["status"] == "ok" and health["in_flight"] == 0
    ok = httpx.post(f"{faulty.url}/plan", json=plan_body(), timeout=30)
    assert ok.status_code == 200
