"""The pool's pipes under both event loops uvicorn may pick: messages far larger than a socket
buffer, both ways. uvloop (picked when installed, as with ``uvicorn[standard]``) makes a watched
socket non-blocking; the pool's blocking reads then broke on the dense trajectories of a
``motion.sample_dt`` reply (~700 kB): the worker was buried as dead and the request got 500."""

from __future__ import annotations

import asyncio

import pytest
import uvloop  # in the test extra: this regression must run, not skip

from app.api.pool import WorkerPool
from tests.reliability import hooks


@pytest.mark.parametrize("loop_factory", [pytest.param(asyncio.new_event_loop, id="asyncio"),
                                          pytest.param(uvloop.new_event_loop, id="uvloop")])
def test_messages_larger_than_the_socket_buffer(loop_factory):
    async def scenario():
        pool = WorkerPool(1, 0, warmup=False)
        await pool.start(timeout_s=120)
        try:
            pid = pool.worker_pids()
            for size in (10, 1_000_000, 8_000_000, 10):
                assert len(await pool.run(hooks.big_reply, size, timeout_s=30)) == size
                assert await pool.run(hooks.length_of, b"a" * size, timeout_s=30) == size
            assert pool.worker_pids() == pid and pool.stats().restarts == 0
        finally:
            await pool.close()

    with asyncio.Runner(loop_factory=loop_factory) as runner:
        runner.run(scenario())
