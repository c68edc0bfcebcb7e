"""The worker pool under stress: a full queue, a killed worker, a hard timeout, a bug."""

from __future__ import annotations

import asyncio
import os
import signal
import threading

import pytest

from app.api.pool import PoolBusy, PoolUnavailable, QueueTimeout, WorkerPool
from tests.api import hooks
from tests.api.conftest import assert_path, wait_until


def post_in_background(client, body: dict) -> tuple[threading.Thread, dict]:
    out: dict = {}

    def send() -> None:
        out["response"] = client.post("/plan", json=body)

    thread = threading.Thread(target=send, daemon=True)
    thread.start()
    return thread, out


def test_full_queue_gets_503_with_retry_after(client, pool, use_job, paper):
    assert pool.capacity == 1  # one worker, queue_size 0
    use_job(hooks.slow_plan_job)
    thread, first = post_in_background(client, paper)
    wait_until(lambda: pool.stats().in_flight == 1, what="the first request to be admitted")
    health = client.get("/health").json()
    assert health["in_flight"] == 1 and health["capacity"] == 1

    second = client.post("/plan", json=paper)
    assert second.status_code == 503
    assert second.headers["Retry-After"] == "1"
    assert second.json()["reason"] == "queue_full"

    thread.join(30)
    assert first["response"].status_code == 200
    assert_path(first["response"].json(), start=paper["start"], goal=paper["goal"])
    assert pool.stats().in_flight == 0


def test_killed_worker_fails_only_its_request_and_is_replaced(client, pool, use_job, paper):
    restarts = pool.stats().restarts
    use_job(hooks.hanging_job)
    thread, first = post_in_background(client, paper)
    wait_until(lambda: pool.busy_pids(), what="a worker to take the request")
    (pid,) = pool.busy_pids()
    os.kill(pid, signal.SIGKILL)
    thread.join(30)
    response = first["response"]
    assert response.status_code == 500
    body = response.json()
    assert body["reason"] == "worker_died"
    assert str(pid) in body["detail"][0]["msg"]

    client.app.dependency_overrides.clear()
    after = client.post("/plan", json=paper)  # waits for the replacement to warm up
    assert after.status_code == 200, after.text
    assert_path(after.json(), start=paper["start"], goal=paper["goal"])
    stats = pool.stats()
    assert stats.restarts == restarts + 1 and stats.alive == 1
    assert pid not in pool.worker_pids()
    health = client.get("/health").json()
    assert health["status"] == "ok" and health["worker_restarts"] == restarts + 1


def test_job_past_the_hard_timeout_gets_504_and_a_fresh_worker(client, pool, use_job, paper):
    restarts = pool.stats().restarts
    use_job(hooks.hanging_job)
    paper["planner"] = {"time_budget_ms": 100}  # hard timeout: 0.1 s + the 1 s margin
    response = client.post("/plan", json=paper)
    assert response.status_code == 504
    assert response.json()["reason"] == "worker_timeout"

    client.app.dependency_overrides.clear()
    paper["planner"] = {}
    after = client.post("/plan", json=paper)
    assert after.status_code == 200, after.text
    assert pool.stats().restarts == restarts + 1


def test_unexpected_error_in_the_worker_is_a_500(client, pool, use_job, paper):
    pids = pool.worker_pids()
    use_job(hooks.failing_job)
    response = client.post("/plan", json=paper)
    assert response.status_code == 500
    body = response.json()
    assert body["reason"] == "internal_error"
    assert "RuntimeError" in body["detail"][0]["msg"]
    assert "simulated" not in body["detail"][0]["msg"]  # no internals leak to the client
    assert pool.worker_pids() == pids  # the worker survives its job's exception


def test_pool_admission_queue_timeout_and_shutdown():
    """The pool by itself: one worker and one queue slot (no warm-up, to stay quick)."""

    async def scenario():
        pool = WorkerPool(1, 1, warmup=False, retry_after_s=3)
        await pool.start(timeout_s=120)
        try:
            running = asyncio.create_task(pool.run(hooks.sleep_and_return, 0.5, timeout_s=10))
            while not pool.busy_pids():
                await asyncio.sleep(0.01)
            waiting = asyncio.create_task(
                pool.run(hooks.sleep_and_return, 0.0, timeout_s=10, queue_timeout_s=0.2))
            await asyncio.sleep(0.05)
            assert pool.stats().waiting == 1 and pool.stats().in_flight == 2
            with pytest.raises(PoolBusy) as busy:  # capacity 2 is taken: refused at once
                await pool.run(hooks.sleep_and_return, 0.0, timeout_s=10)
            assert busy.value.retry_after_s == 3 and not isinstance(busy.value, QueueTimeout)
            with pytest.raises(QueueTimeout):
                await waiting
            assert await running == 0.5
            assert await pool.run(hooks.sleep_and_return, 0.0, timeout_s=10) == 0.0
        finally:
            await pool.close()
        with pytest.raises(PoolUnavailable):
            await pool.run(hooks.sleep_and_return, 0.0, timeout_s=10)
        assert pool.worker_pids() == []

    asyncio.run(scenario())
