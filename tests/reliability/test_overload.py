"""Overload: more concurrent requests than workers plus queue can hold, against the real
server (two workers, queue of two: capacity 4). The excess is shed at once (503 queue_full
with Retry-After), everything admitted gets a correct plan, memory stays flat, and the
service is healthy afterwards.

Two floods, each from 48 keep-alive connections (twelve times the capacity):
- bursts: all 48 requests written at once, answers awaited, again (``BURSTS`` times);
- sustained: each connection sends again as soon as it has its answer, pausing
  ``PAUSE_AFTER_503_S`` after a 503 (a client that retries ten times sooner than Retry-After
  says, but not in a hot loop), for ``SUSTAINED_S`` seconds; before it, the same with only as
  many connections as the capacity, for the throughput without overload.
The client is a minimal raw-socket HTTP/1.1 one, so that it takes as little as possible of the
two cores it shares with the service. Figures are printed (``-s``): docs/reliability.md.
"""

from __future__ import annotations

import asyncio
import json
import time

import httpx
import numpy as np
import pytest

from tests.api.conftest import assert_path
from tests.reliability.conftest import AUTH, QUEUE_SIZE, SCALE, WORKERS, scaled
from tests.reliability.live import RawConnection, raw_post

# alone on the machine (`make test`'s second run): the flood fills both cores; what it serves
# must answer within its budget
pytestmark = pytest.mark.serial

CONNECTIONS = 48
BURSTS = scaled(60)
SUSTAINED_S = 3.0 * SCALE
PAUSE_AFTER_503_S = 0.1
MAX_REQUESTS = scaled(20_000)
SHED_P99_LIMIT_S = 0.5  # "at once", with room for a loaded CI machine (measured: ~15 ms)
RSS_GROWTH_LIMIT = 48 * 2**20

Reply = tuple[int, float, dict, bytes, int]  # status, latency s, request, body, Retry-After


def _raw_requests(url: str, bodies: list[dict]) -> tuple[str, int, list[bytes]]:
    host, port = url.removeprefix("http://").split(":")
    raws = [raw_post("/plan", json.dumps(b).encode(), f"{host}:{port}", AUTH) for b in bodies]
    return host, int(port), raws


async def _send(conn: RawConnection, raw: bytes, body: dict, replies: list[Reply]) -> int:
    t0 = time.perf_counter()
    status, headers, content = await conn.request(raw)
    replies.append((status, time.perf_counter() - t0, body, content,
                    int(headers.get("retry-after", -1))))
    return status


async def bursts(url: str, bodies: list[dict], count: int) -> list[Reply]:
    host, port, raws = _raw_requests(url, bodies)
    conns = [RawConnection(host, port) for _ in bodies]
    replies: list[Reply] = []
    try:
        for _ in range(count):
            await asyncio.gather(*(_send(c, r, b, replies) for c, r, b in zip(conns, raws, bodies)))
    finally:
        for conn in conns:
            await conn.close()
    return replies


async def sustained(url: str, bodies: list[dict], duration_s: float, max_requests: int) -> list[Reply]:
    host, port, raws = _raw_requests(url, bodies)
    replies: list[Reply] = []
    stop_at = time.perf_counter() + duration_s

    async def client(raw: bytes, body: dict) -> None:
        conn = RawConnection(host, port)
        try:
            while time.perf_counter() < stop_at and len(replies) < max_requests:
                if await _send(conn, raw, body, replies) == 503:
                    await asyncio.sleep(PAUSE_AFTER_503_S)
        finally:
            await conn.close()

    await asyncio.gather(*(client(r, b) for r, b in zip(raws, bodies)))
    return replies


def check_and_summarise(name: str, replies: list[Reply], wall_s: float) -> dict:
    """Every reply is a correct plan or a prompt, well-formed 503; returns the figures."""
    served, shed = [], []
    for status, latency, body, content, retry in replies:
        answer = json.loads(content)
        if status == 200:
            assert_path(answer, start=body["start"], goal=body.get("goal"))
            if "fruit" in body:
                assert answer["retreat"] is not None  # the fruit's way back out
            served.append(latency)
        else:
            assert status == 503 and answer["reason"] == "queue_full" and retry == 1, answer
            shed.append(latency)
    served_ms, shed_ms = np.array(served) * 1e3, np.array(shed) * 1e3
    figures = {
        "flood": name, "sent": len(replies), "served": len(served), "shed": len(shed),
        "wall_s": round(wall_s, 2), "served_per_s": round(len(served) / wall_s, 1),
        "served_p50_ms": round(float(np.percentile(served_ms, 50)), 1),
        "served_p99_ms": round(float(np.percentile(served_ms, 99)), 1),
        "shed_p50_ms": round(float(np.percentile(shed_ms, 50)), 1),
        "shed_p99_ms": round(float(np.percentile(shed_ms, 99)), 1),
    }
    print(f"\noverload {json.dumps(figures)}")
    assert len(served) > 0 and len(shed) > 0
    assert figures["shed_p99_ms"] < SHED_P99_LIMIT_S * 1e3
    return figures


def server_side(server, since: int) -> dict:
    """Durations the service itself logged (request in to response out) for /plan."""
    lines = [r for r in server.access_lines()[since:] if r["path"] == "/plan"]
    out = {}
    for status in (200, 503):
        d = np.array([r["duration_ms"] for r in lines if r["status"] == status])
        if len(d):
            out[status] = {"n": len(d), "p50_ms": round(float(np.percentile(d, 50)), 2),
                           "p99_ms": round(float(np.percentile(d, 99)), 2)}
    return out


FLOOD_BUDGET_MS = 500.0
"""Each flood request's ``planner.time_budget_ms``: the test service's cap, not its 300 ms
default (kept low for the fuzzers). The plans take ~30 ms alone and a few times that in the
flood; a stall of the shared machine once pushed one small tree past 300 ms (350 ms in its
worker, every other answer within 190 ms), a ``time_budget`` that says nothing of shedding."""


def test_flood_sheds_the_excess_and_serves_the_rest(server, paper, tree):
    for body in (paper, tree):
        body["planner"] = {**body.get("planner", {}), "time_budget_ms": FLOOD_BUDGET_MS}
    bodies = [paper if i % 2 else tree for i in range(CONNECTIONS)]
    health = httpx.get(f"{server.url}/health").json()
    assert health["capacity"] == WORKERS + QUEUE_SIZE
    restarts = health["worker_restarts"]

    asyncio.run(bursts(server.url, bodies, 3))  # warm up, then measure
    rss_before = server.rss()
    logged = len(server.access_lines())

    t0 = time.perf_counter()
    burst = asyncio.run(bursts(server.url, bodies, BURSTS))
    burst_figures = check_and_summarise("bursts", burst, time.perf_counter() - t0)
    # at least the capacity is served from every burst, however the requests interleave
    assert burst_figures["served"] >= BURSTS * (WORKERS + QUEUE_SIZE)
    print(f"overload server-side bursts {json.dumps(server_side(server, logged))}")

    capacity = WORKERS + QUEUE_SIZE
    t0 = time.perf_counter()
    base = asyncio.run(sustained(server.url, bodies[:capacity], 1.0, MAX_REQUESTS))
    wall = time.perf_counter() - t0
    print(f"overload baseline {capacity} connections: {len(base)} requests, "
          f"{sum(r[0] == 200 for r in base) / wall:.1f} served/s")

    logged = len(server.access_lines())
    t0 = time.perf_counter()
    steady = asyncio.run(sustained(server.url, bodies, SUSTAINED_S, MAX_REQUESTS))
    check_and_summarise("sustained", steady, time.perf_counter() - t0)
    print(f"overload server-side sustained {json.dumps(server_side(server, logged))}")

    rss_after = server.rss()
    mb = {k: round(v / 2**20, 1) for k, v in rss_before.items()}
    print(f"overload rss_mb before {json.dumps(mb)} total {sum(rss_before.values()) / 2**20:.1f}")
    mb = {k: round(v / 2**20, 1) for k, v in rss_after.items()}
    print(f"overload rss_mb after  {json.dumps(mb)} total {sum(rss_after.values()) / 2**20:.1f}")
    assert set(rss_after) == set(rss_before)  # the same processes: no worker was replaced
    assert sum(rss_after.values()) - sum(rss_before.values()) < RSS_GROWTH_LIMIT

    health = httpx.get(f"{server.url}/health").json()
    assert health["status"] == "ok" and health["workers_alive"] == WORKERS
    assert health["in_flight"] == 0 and health["queue_depth"] == 0
    assert health["worker_restarts"] == restarts
    after = httpx.post(f"{server.url}/plan", json=paper, headers=AUTH, timeout=10)
    assert after.status_code == 200
    assert_path(after.json(), start=paper["start"], goal=paper["goal"])
