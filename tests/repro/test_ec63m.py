"""Section 4.4 on the service's defaults: both paths validate collision-free; IAPF needs fewer
iterations than APF, and the ratio is printed beside the paper's 43 %."""

from __future__ import annotations

import numpy as np
import pytest

from app.core.result import Status
from app.core.model.robot import load_robot
from app.core.settings import Method
from app.repro import ec63m


@pytest.fixture(scope="module")
def robot():
    return load_robot()


@pytest.fixture(scope="module")
def runs():
    return ec63m.run_both(repeats=1)


def _check_validated(res, robot):
    assert res.status == Status.REACHED, res.reason
    assert res.planner == res.method  # the field alone: no RRT fallback stage
    wp = res.waypoints
    np.testing.assert_array_equal(wp[0], res.start)
    np.testing.assert_array_equal(wp[-1], res.goal)
    assert np.all(wp >= robot.lower) and np.all(wp <= robot.upper)
    assert res.metrics.min_clearance_m > 0.0


def test_iapf_path_validates_collision_free(runs, robot):
    _check_validated(runs[Method.IAPF].result, robot)


def test_apf_path_validates_collision_free(runs, robot):
    _check_validated(runs[Method.APF].result, robot)


def test_traced_clearance_never_negative(runs):
    for run in runs.values():
        assert np.nanmin(run.result.trace["link_clearance"]) > 0.0


def test_iteration_ratio_is_printed_beside_the_papers(runs, capsys):
    ratio = ec63m.iteration_ratio(runs)
    apf, iapf = runs[Method.APF].iteration_count, runs[Method.IAPF].iteration_count
    with capsys.disabled():
        print(
            f"\nEC63M iterations IAPF/APF: {iapf}/{apf} = {ratio:.0%}"
            f" (paper 238/549 = {ec63m.PAPER_ITERATION_RATIO:.0%})"
        )
    # the paper's finding, which the ratio exists to show: IAPF needs fewer iterations
    assert ratio == iapf / apf and iapf < apf
