"""The client as its own distribution (clients/python): what it depends on, that its schemas
are the service's, its retries, and that it plans against the real server."""

from __future__ import annotations

import copy
import importlib.metadata
import json
import subprocess
import sys
from pathlib import Path

import httpx
import pytest

from app.models.examples import PAPER_TABLE6_EXAMPLE
from tests.reliability.live import free_port

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "clients" / "python"))
import sync_models  # noqa: E402  (clients/python/sync_models.py)

from citrus_planner_client import AsyncPlannerClient, PlannerClient, PlannerError  # noqa: E402


def test_the_distribution_needs_only_httpx_and_pydantic():
    requires = importlib.metadata.requires("citrus-planner-client") or []
    names = {r.split(";")[0].split(">")[0].split("=")[0].split("<")[0].strip().lower()
             for r in requires}
    assert names == {"httpx", "pydantic"}


def test_importing_it_loads_nothing_of_the_service():
    probe = ("import sys, citrus_planner_client, citrus_planner_client.models.cycle; "
             "heavy = ('app', 'numpy', 'numba', 'pinocchio', 'coal', 'matplotlib', 'fastapi'); "
             "print(sorted({m.split('.')[0] for m in sys.modules} & set(heavy)))")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         check=True, cwd="/")
    assert json.loads(out.stdout.replace("'", '"')) == []


def test_its_schemas_are_the_services():
    assert sync_models.stale() == [], "run clients/python/sync_models.py"


def test_app_client_is_the_same_client():
    import app.client

    assert app.client.PlannerClient is PlannerClient
    assert app.client.PlannerError is PlannerError


class Counting(httpx.BaseTransport):
    """A real transport that counts the attempts."""

    def __init__(self) -> None:
        self.inner = httpx.HTTPTransport()
        self.attempts = 0

    def handle_request(self, request: httpx.Request) -> httpx.Response:
        self.attempts += 1
        return self.inner.handle_request(request)


def test_a_refused_connection_is_retried_then_reported():
    transport = Counting()
    url = f"http://127.0.0.1:{free_port()}"  # nobody listens there
    with PlannerClient(url, transport=transport, max_retries=2, backoff_s=0.001) as client:
        with pytest.raises(PlannerError) as caught:
            client.plan(PAPER_TABLE6_EXAMPLE)
    assert caught.value.reason == "connection_error" and caught.value.status_code is None
    assert transport.attempts == 3


def test_no_retry_begins_past_the_deadline():
    transport = Counting()
    url = f"http://127.0.0.1:{free_port()}"
    with PlannerClient(url, transport=transport, max_retries=5, backoff_s=0.5,
                       deadline_s=0.1) as client:
        with pytest.raises(PlannerError):
            client.plan(PAPER_TABLE6_EXAMPLE)
    assert transport.attempts == 1


def answers(*replies):
    replies = list(replies)
    seen = []

    def handler(request):
        seen.append(request)
        status, body = replies.pop(0)
        return httpx.Response(status, json=body) if body is not None else httpx.Response(status)

    return handler, seen


def test_a_gateways_502_is_retried_but_the_services_504_is_not(live):
    plan = httpx.post(f"{live.url}/plan", json=PAPER_TABLE6_EXAMPLE, timeout=30).json()
    handler, seen = answers((502, None), (200, plan))
    with PlannerClient("http://planner", transport=httpx.MockTransport(handler),
                       backoff_s=0.001) as client:
        assert client.plan(PAPER_TABLE6_EXAMPLE).status == "reached"
    assert len(seen) == 2
    timeout = {"detail": [{"loc": [], "msg": "slow", "type": "worker_timeout",
                           "reason": "worker_timeout"}], "reason": "worker_timeout"}
    handler, seen = answers((504, timeout))
    with PlannerClient("http://planner", transport=httpx.MockTransport(handler)) as client:
        with pytest.raises(PlannerError) as caught:
            client.plan(PAPER_TABLE6_EXAMPLE)
    assert caught.value.reason == "worker_timeout" and len(seen) == 1


def test_it_plans_and_refuses_against_the_real_server(live):
    with PlannerClient(live.url) as client:
        plan = client.plan(PAPER_TABLE6_EXAMPLE)
        assert plan.status == "reached" and len(plan.waypoints) >= 2
        assert client.health().status == "ok"
        bad = copy.deepcopy(PAPER_TABLE6_EXAMPLE)
        bad["start"] = bad["start"][:5]
        with pytest.raises(PlannerError) as caught:
            client.plan(bad)
    assert caught.value.status_code == 422 and caught.value.reason == "wrong_shape"
    assert caught.value.detail[0]["loc"] == ["body", "start"]


def test_the_async_client_plans_against_the_real_server(live):
    import asyncio

    async def scenario():
        async with AsyncPlannerClient(live.url) as client:
            return await client.plan(PAPER_TABLE6_EXAMPLE)

    assert asyncio.run(scenario()).status == "reached"
