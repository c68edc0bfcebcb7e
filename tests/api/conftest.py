"""One app with its worker pool for all API tests (one worker, no queue: cheap on 2 cores and
makes "queue full" deterministic: a second request while one is planning gets 503)."""

from __future__ import annotations

import copy
import time
import warnings
from collections.abc import Callable, Iterator

import numpy as np
import pytest

with warnings.catch_warnings():
    warnings.filterwarnings("ignore", message=".*httpx2")  # Starlette's notice; httpx works
    from fastapi.testclient import TestClient

from app.api.main import create_app
from app.api.deps import get_plan_job
from app.api.settings import ServiceSettings
from app.models.examples import PAPER_TABLE6_EXAMPLE, SMALL_TREE_EXAMPLE

TEST_SETTINGS = ServiceSettings(
    workers=1,
    queue_size=0,
    time_budget_ms=1000.0,
    max_time_budget_ms=10_000.0,
    timeout_margin_ms=1000.0,
    queue_timeout_ms=20_000.0,
    retry_after_s=1,
    max_body_bytes=262_144,
)


@pytest.fixture(scope="session")
def client() -> Iterator[TestClient]:
    """The ASGI app with its lifespan running (the pool is up and warm)."""
    with TestClient(create_app(TEST_SETTINGS)) as test_client:
        # the pool warms up behind an open socket (app.api.lifecycle): wait as a balancer would
        wait_until(lambda: test_client.get("/readyz").status_code == 200, timeout_s=300.0,
                   what="/readyz")
        yield test_client


@pytest.fixture
def pool(client):
    return client.app.state.pool


@pytest.fixture
def use_job(client) -> Iterator[Callable[[Callable], None]]:
    """``use_job(fn)``: the workers run ``fn`` instead of the planner until the test ends."""

    def install(fn: Callable) -> None:
        client.app.dependency_overrides[get_plan_job] = lambda: fn

    yield install
    client.app.dependency_overrides.pop(get_plan_job, None)


@pytest.fixture
def paper() -> dict:
    return copy.deepcopy(PAPER_TABLE6_EXAMPLE)


@pytest.fixture
def tree() -> dict:
    return copy.deepcopy(SMALL_TREE_EXAMPLE)


def wait_until(predicate: Callable[[], bool], timeout_s: float = 30.0, what: str = "") -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what or predicate}")
        time.sleep(0.01)


def assert_trajectory(traj: dict, start=None, end=None) -> None:
    """A JointTrajectory as a controller needs it: six named joints, points strictly
    increasing in time from 0, at rest (zero velocity and acceleration) at both ends,
    starting exactly at ``start`` and ending at ``end`` when given."""
    assert len(traj["joint_names"]) == 6 and len(set(traj["joint_names"])) == 6
    points = traj["points"]
    assert len(points) >= 2
    times = np.array([p["time_from_start"] for p in points])
    assert times[0] == 0.0 and np.all(np.diff(times) > 0.0)
    for key in ("positions", "velocities", "accelerations"):
        assert all(len(p[key]) == 6 for p in points)
    for p in (points[0], points[-1]):
        assert p["velocities"] == [0.0] * 6 and p["accelerations"] == [0.0] * 6
    if start is not None:
        assert points[0]["positions"] == list(start)
    if end is not None:
        np.testing.assert_allclose(points[-1]["positions"], end, atol=1e-9)


def assert_path(body: dict, start=None, goal=None, tolerance_deg: float = 1.0) -> None:
    """A reached plan's waypoints and trajectory run from its start to its goal (exactly when
    the last move was certified straight onto it, else within the goal tolerance), and those
    echo the request's start and goal."""
    assert body["status"] == "reached", body
    assert body["reason"] is None and body["moveit_error_code"] == 1
    waypoints = np.array(body["waypoints"])
    assert waypoints.ndim == 2 and waypoints.shape[1] == 6 and len(waypoints) >= 2
    np.testing.assert_allclose(waypoints[0], body["start"], atol=1e-12)
    error = body["metrics"]["goal_error_deg"]
    assert error <= tolerance_deg + 1e-9
    np.testing.assert_allclose(np.degrees(np.linalg.norm(waypoints[-1] - body["goal"])), error,
                               atol=1e-9)
    if body["trajectory"] is not None:
        assert_trajectory(body["trajectory"], start=body["start"], end=waypoints[-1])
        assert body["metrics"]["duration_s"] == \
            body["trajectory"]["points"][-1]["time_from_start"]
    if start is not None:
        np.testing.assert_allclose(body["start"], start, atol=1e-6)
    if goal is not None:
        np.testing.assert_allclose(body["goal"], goal, atol=1e-9)
