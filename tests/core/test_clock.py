"""The job's clock (``app.core.clock``): a deadline ``plan`` never plans past, and a
cancellation the compiled loops see where they read the time (issue 15)."""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

from app.core import clock
from app.core.collision.scene import Scene
from app.core.planning.planner import plan
from app.core.settings import iapf_defaults, with_overrides


def test_outside_a_job_there_is_no_deadline_and_no_cancellation():
    assert clock.left() == math.inf and not clock.is_cancelled()
    assert abs(clock.now() - time.perf_counter()) < 0.1
    clock.check()


def test_nested_jobs_keep_the_nearer_deadline_and_the_outer_cancellation():
    flag = [False]
    with clock.job(0.5, cancelled=lambda: flag[0]):
        with clock.job(10.0):
            assert 0.4 < clock.left() <= 0.5
            flag[0] = True
            assert clock.now() == math.inf and clock.left() == -math.inf
            with pytest.raises(clock.Cancelled):
                clock.check()
    assert clock.left() == math.inf


def _boxed_in() -> tuple[Scene, np.ndarray, np.ndarray]:
    """A goal inside a shell of spheres: the field stops, RRT-Connect searches to the end."""
    goal = np.array([np.pi / 3, -np.pi / 2, np.pi / 3, 0.0, 0.0, 0.0])
    from tests.reliability.scenes import dense_spheres

    spheres = dense_spheres(600, seed=3)
    rows = [[*s["center"], s["radius"]] for s in spheres]
    return Scene.from_primitives(rows), np.zeros(6), goal


@pytest.mark.serial  # the stop is timed: alone on the machine (`make test`'s second run)
def test_plan_stops_at_the_jobs_deadline_whatever_its_own_budget(robot):
    scene, start, goal = _boxed_in()
    settings = with_overrides(iapf_defaults(), time_budget_s=5.0)
    plan(robot, Scene.empty(), start, goal)  # the kernels load outside the timing
    t0 = time.perf_counter()
    with clock.job(0.25):
        result = plan(robot, scene, start, goal, settings)
    took = time.perf_counter() - t0
    if result.reached:
        pytest.skip("this scene was solved inside the deadline")
    assert result.reason.value == "time_budget" and took < 0.6


def test_a_cancelled_plan_raises_within_milliseconds(robot):
    scene, start, goal = _boxed_in()
    settings = with_overrides(iapf_defaults(), time_budget_s=5.0)
    flag = {"set": False, "at": 0.0}

    def later() -> None:
        time.sleep(0.3)
        flag["at"] = time.perf_counter()
        flag["set"] = True

    threading.Thread(target=later, daemon=True).start()
    with pytest.raises(clock.Cancelled):
        with clock.job(cancelled=lambda: flag["set"]):
            plan(robot, scene, start, goal, settings)
    assert time.perf_counter() - flag["at"] < 0.1
