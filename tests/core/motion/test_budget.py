"""Smoothing and timing read the job's clock (``app.core.clock``, issue 15): once the budget
is spent they stop with ``TimeBudgetSpent``, and ``plan_motion`` answers ``not_reached`` with
reason ``time_budget`` (the planner's own outcome) instead of a motion finished late."""

from __future__ import annotations

import numpy as np
import pytest

from app.core import clock
from app.core.motion import pipeline, timing
from app.core.motion.pipeline import MotionOptions, plan_motion, time_path
from app.core.motion.timing import TimeBudgetSpent, smooth_path, time_parameterize
from app.core.planning.planner import plan
from app.core.result import Reason, Status
from app.core.scenarios import paper_table6


@pytest.fixture(scope="module")
def table6(robot):
    sc = paper_table6()
    return sc, plan(robot, sc.scene, sc.start, sc.goal, validate=False)


def _spent_after(monkeypatch, calls: int):
    """The clock reads ``calls`` times with time left, then spent."""
    left = {"n": 0}

    def fake_left():
        left["n"] += 1
        return 1.0 if left["n"] <= calls else -1e-3

    monkeypatch.setattr(timing.clock, "left", fake_left)
    return left


def test_outside_a_job_nothing_is_refused(robot, table6):
    sc, res = table6
    traj, _, _ = time_path(robot, sc.scene, res.waypoints, MotionOptions())
    assert traj.duration > 0.0


def test_a_spent_budget_stops_smoothing_and_timing(robot, table6):
    sc, res = table6
    with clock.job(0.0):
        with pytest.raises(TimeBudgetSpent) as err:
            smooth_path(robot, sc.scene, res.waypoints, budget=True)
        assert err.value.reason == "time_budget"
        with pytest.raises(TimeBudgetSpent):
            time_parameterize(robot, res.waypoints, scene=sc.scene, budget=True)
        # without budget=True (a caller such as the approach's own timing) it runs to the end
        assert time_parameterize(robot, res.waypoints, scene=sc.scene).duration > 0.0


@pytest.mark.parametrize("calls", [1, 2, 3, 4])
def test_a_budget_spent_during_the_timing_stops_it(robot, table6, monkeypatch, calls):
    """Spent at the 1st to 4th reading (smoothing, then the stages of the timing)."""
    sc, res = table6
    reads = _spent_after(monkeypatch, calls)
    with pytest.raises(TimeBudgetSpent):
        time_path(robot, sc.scene, res.waypoints, MotionOptions())
    assert reads["n"] == calls + 1  # nothing ran after the first spent reading


def test_plan_motion_answers_time_budget(robot, table6, monkeypatch):
    """The planner reached within its budget, the timing after it did not: not_reached with
    reason time_budget and no waypoints (never a late motion)."""
    sc, res = table6
    monkeypatch.setattr(pipeline, "plan", lambda *args, **kwargs: res)
    with clock.job(0.0):
        motion = plan_motion(robot, sc.scene, sc.start, goal=sc.goal)
    assert motion.result.status == Status.NOT_REACHED
    assert motion.result.reason == Reason.TIME_BUDGET
    assert motion.trajectory is None and len(motion.result.waypoints) == 0
    # with time left the same request is answered with its motion
    with clock.job(60.0):
        motion = plan_motion(robot, sc.scene, sc.start, goal=sc.goal)
    assert motion.reached and motion.trajectory is not None
    np.testing.assert_allclose(motion.trajectory.waypoints[-1], sc.goal, atol=1e-9)


def test_a_cancelled_job_is_not_timed(robot, table6):
    sc, res = table6
    with clock.job(60.0, cancelled=lambda: True):
        with pytest.raises(clock.Cancelled):
            time_path(robot, sc.scene, res.waypoints, MotionOptions())
