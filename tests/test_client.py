"""The client against a stand-in server (httpx.MockTransport): parsing, errors, 503 retries."""

from __future__ import annotations

import asyncio
import copy
import threading
import time

import httpx
import pytest

import app.client as client_module
from app.client import AsyncPlannerClient, PlannerClient, PlannerError
from app.models import PlanRequest
from app.models.examples import PAPER_TABLE6_EXAMPLE

PLAN = {
    "status": "reached", "reason": None, "moveit_error_code": 1, "planner": "iapf", "seed": 0,
    "start": [0.0] * 6, "goal": [1.0] * 6, "waypoints": [[0.0] * 6, [1.0] * 6],
    "trajectory": {"joint_names": [f"joint{i}" for i in range(1, 7)], "points": [
        {"positions": [0.0] * 6, "velocities": [0.0] * 6, "accelerations": [0.0] * 6,
         "time_from_start": 0.0},
        {"positions": [1.0] * 6, "velocities": [0.0] * 6, "accelerations": [0.0] * 6,
         "time_from_start": 1.5}]},
    "metrics": {
        "duration_s": 1.5, "path_length_rad": 2.4, "min_clearance_m": 0.03,
        "clearance_m": {"scene": 0.03, "environment": None, "self": 0.05},
        "peak_velocity_ratio": 0.9, "peak_acceleration_ratio": 1.0, "goal_error_deg": 0.0,
        "planning_time_ms": 1.0, "worker_time_ms": 1.2, "a_field_from_a_newer_service": 1,
    },
}
BUSY = {"detail": [{"loc": [], "msg": "busy", "type": "queue_full", "reason": "queue_full",
                    "moveit_error_code": -30}], "reason": "queue_full", "moveit_error_code": -30}
REFUSED = {"detail": [{"loc": ["body", "start"], "msg": "touches", "type": "start_in_collision",
                       "reason": "start_in_collision", "moveit_error_code": -10}],
           "reason": "start_in_collision", "moveit_error_code": -10}


class Server:
    """Answers with the given (status, body, headers) in turn and records the requests."""

    def __init__(self, *answers):
        self.answers = list(answers)
        self.requests: list[httpx.Request] = []

    def __call__(self, request: httpx.Request) -> httpx.Response:
        self.requests.append(request)
        status, body, headers = self.answers.pop(0)
        return httpx.Response(status, json=body, headers=headers)


@pytest.fixture
def waits(monkeypatch):
    """The waits of this thread's client, recorded instead of slept. ``time.sleep`` and
    ``asyncio.sleep`` are the process's own: a service another test left running in a thread
    (xdist's order) sleeps for real, or its loop spun and filled the list."""
    slept: list[float] = []
    here = threading.get_ident()
    real_sleep, real_async_sleep = time.sleep, asyncio.sleep

    def fake_sleep(seconds):
        if threading.get_ident() != here:
            return real_sleep(seconds)
        slept.append(seconds)

    async def fake_async_sleep(seconds, *args, **kwargs):
        if threading.get_ident() != here:
            return await real_async_sleep(seconds, *args, **kwargs)
        slept.append(seconds)

    monkeypatch.setattr(client_module.time, "sleep", fake_sleep)
    monkeypatch.setattr(client_module.asyncio, "sleep", fake_async_sleep)
    return slept


def sync_client(server: Server, **options) -> PlannerClient:
    return PlannerClient("http://planner", transport=httpx.MockTransport(server), **options)


def test_plan_returns_the_typed_response_and_tolerates_new_fields():
    server = Server((200, PLAN, {}))
    with sync_client(server) as client:
        plan = client.plan(PAPER_TABLE6_EXAMPLE)
    assert plan.status == "reached" and plan.metrics.duration_s == 1.5
    assert plan.trajectory.points[-1].time_from_start == 1.5  # the typed trajectory
    assert server.requests[0].url.path == "/v1/plan"
    assert "authorization" not in server.requests[0].headers


def test_an_api_key_is_sent_as_a_bearer_token():
    server = Server((200, PLAN, {}))
    with sync_client(server, api_key="s3cret") as client:
        client.plan(PAPER_TABLE6_EXAMPLE)
    assert server.requests[0].headers["authorization"] == "Bearer s3cret"


def test_a_request_model_is_sent_without_nulls():
    server = Server((200, PLAN, {}))
    with sync_client(server) as client:
        client.plan(PlanRequest.model_validate(PAPER_TABLE6_EXAMPLE))
    sent = server.requests[0].read().decode()
    assert "null" not in sent and '"goal"' in sent and '"fruit"' not in sent


def test_503_is_retried_after_retry_after(waits):
    server = Server((503, BUSY, {"Retry-After": "1"}), (503, BUSY, {"Retry-After": "0"}),
                    (200, PLAN, {}))
    with sync_client(server) as client:
        assert client.plan(PAPER_TABLE6_EXAMPLE).status == "reached"
    assert waits == [1.0, 0.0] and len(server.requests) == 3


def test_retries_are_bounded_in_number_and_wait(waits):
    server = Server(*[(503, BUSY, {"Retry-After": "120"})] * 3)
    with sync_client(server, max_retries=2, max_retry_wait_s=0.5) as client:
        with pytest.raises(PlannerError) as caught:
            client.plan(PAPER_TABLE6_EXAMPLE)
    assert caught.value.status_code == 503 and caught.value.reason == "queue_full"
    assert caught.value.retry_after_s == 120.0
    assert waits == [0.5, 0.5] and len(server.requests) == 3


def test_503_without_retry_after_backs_off(waits):
    server = Server((503, BUSY, {}), (503, BUSY, {}), (200, PLAN, {}))
    with sync_client(server, backoff_s=0.01) as client:
        client.plan(PAPER_TABLE6_EXAMPLE)
    assert waits == [0.01, 0.02]


def test_refusals_raise_with_the_reason_and_are_not_retried(waits):
    server = Server((422, REFUSED, {}))
    with sync_client(server) as client:
        with pytest.raises(PlannerError) as caught:
            client.plan(PAPER_TABLE6_EXAMPLE)
    error = caught.value
    assert (error.status_code, error.reason) == (422, "start_in_collision")
    assert error.moveit_error_code == -10
    assert error.detail[0]["loc"] == ["body", "start"]
    assert "body.start: touches" in str(error)
    assert waits == [] and len(server.requests) == 1


def test_a_non_json_error_still_raises_planner_error():
    def handler(request):
        return httpx.Response(502, text="bad gateway")

    with PlannerClient("http://planner", transport=httpx.MockTransport(handler)) as client:
        with pytest.raises(PlannerError) as caught:
            client.plan(PAPER_TABLE6_EXAMPLE)
    assert (caught.value.status_code, caught.value.reason) == (502, "http_error")


@pytest.mark.parametrize("exc, reason", [(httpx.ConnectError("refused"), "connection_error"),
                                         (httpx.ReadTimeout("slow"), "timeout")])
def test_transport_failures_raise_planner_error(exc, reason):
    def handler(request):
        raise exc

    with PlannerClient("http://planner", transport=httpx.MockTransport(handler)) as client:
        with pytest.raises(PlannerError) as caught:
            client.plan(PAPER_TABLE6_EXAMPLE)
    assert caught.value.status_code is None and caught.value.reason == reason


def test_health_returns_503_bodies_instead_of_raising():
    health = {"status": "unavailable", "version": "0.1.0", "robot": "ec63m", "robot_loaded": False,
              "workers": 2, "workers_alive": 0, "workers_busy": 0, "queue_depth": 0, "in_flight": 0,
              "capacity": 10, "worker_restarts": 3}
    with sync_client(Server((503, health, {}))) as client:
        assert client.health().status == "unavailable"


def test_async_client_retries_and_raises_like_the_sync_one(waits):
    server = Server((503, BUSY, {"Retry-After": "1"}), (200, PLAN, {}), (422, REFUSED, {}))

    async def scenario():
        async with AsyncPlannerClient("http://planner", transport=httpx.MockTransport(server)) as c:
            plan = await c.plan(copy.deepcopy(PAPER_TABLE6_EXAMPLE))
            with pytest.raises(PlannerError) as caught:
                await c.plan(PAPER_TABLE6_EXAMPLE)
            return plan, caught.value

    plan, error = asyncio.run(scenario())
    assert plan.status == "reached" and waits == [1.0]
    assert (error.status_code, error.reason) == (422, "start_in_collision")
