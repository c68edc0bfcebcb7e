"""What a controller runs, checked from the answer alone: the returned points interpolated the
way ROS's joint_trajectory_controller does it (a quintic per interval, solved here from the
six end conditions, independently of app.core.motion.quintic), every millisecond, against the
limits and coal."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from app.api import convert
from app.core.collision.validate import CollisionChecker
from app.core.collision.world import collision_model
from app.core.model.robot import load_robot
from app.models import moveit
from app.models.examples import CYCLE_EXAMPLE
from tests.api.conftest import assert_trajectory

DT = 1e-3


def controller_samples(traj: dict, dt: float = DT):
    """``(t, q, qd, qdd)`` of the quintic through each two points, every ``dt`` seconds: the
    6x6 linear system of positions, velocities and accelerations at both ends, per joint."""
    pts = traj["points"]
    t = np.array([p["time_from_start"] for p in pts])
    P = np.array([p["positions"] for p in pts])
    V = np.array([p["velocities"] for p in pts])
    A = np.array([p["accelerations"] for p in pts])
    ts, qs, qds, qdds = [], [], [], []
    for i in range(len(t) - 1):
        h = t[i + 1] - t[i]
        M = np.array([[1, 0, 0, 0, 0, 0], [0, 1, 0, 0, 0, 0], [0, 0, 2, 0, 0, 0],
                      [1, h, h**2, h**3, h**4, h**5],
                      [0, 1, 2 * h, 3 * h**2, 4 * h**3, 5 * h**4],
                      [0, 0, 2, 6 * h, 12 * h**2, 20 * h**3]])
        rhs = np.stack([P[i], V[i], A[i], P[i + 1], V[i + 1], A[i + 1]])
        c = np.linalg.solve(M, rhs)  # (6 coefficients, 6 joints)
        tau = np.arange(0.0, h, dt)[:, None]
        powers = tau ** np.arange(6)
        ts.append(t[i] + tau[:, 0])
        qs.append(powers @ c)
        qds.append((powers[:, :5] * np.arange(1, 6)) @ c[1:])
        qdds.append((powers[:, :4] * np.array([2, 6, 12, 20])) @ c[2:])
    return (np.concatenate(ts + [t[-1:]]), np.vstack(qs + [P[-1:]]),
            np.vstack(qds + [V[-1:]]), np.vstack(qdds + [A[-1:]]))


def within_limits(robot, traj: dict, velocity_scale: float = 1.0, acceleration_scale: float = 1.0):
    _, q, qd, qdd = controller_samples(traj)
    assert np.all(q >= robot.lower - 1e-9) and np.all(q <= robot.upper + 1e-9)
    assert np.all(np.abs(qd) <= velocity_scale * robot.velocity_limit * 1.001)
    assert np.all(np.abs(qdd) <= acceleration_scale * robot.acceleration_limit * 1.001)
    return q


@pytest.fixture(scope="module")
def robot():
    return load_robot()


def test_the_paper_plan_as_a_controller_runs_it(client, robot, paper):
    body = client.post("/v1/plan", json=paper).json()
    traj = body["trajectory"]
    assert_trajectory(traj, start=body["start"], end=body["goal"])
    q = within_limits(robot, traj)
    # dense coal: the whole robot (scene, its surroundings, its own links) at every millisecond
    scene = convert.scene(convert_spec(paper))
    coal = CollisionChecker(robot, collision_model(robot, scene, robot.environment, influence=0.1))
    clearances = np.array([coal.clearance(x) for x in q])
    assert clearances.min() > 0.0
    # and the answer's figure is what was measured where the motion was certified
    assert body["metrics"]["min_clearance_m"] == pytest.approx(clearances.min(), abs=2e-3)


def test_slower_scales_are_kept_between_the_points(client, robot, paper):
    paper["motion"] = {"velocity_scale": 0.5, "acceleration_scale": 0.3}
    body = client.post("/v1/plan", json=paper).json()
    within_limits(robot, body["trajectory"], 0.5, 0.3)


def test_a_fruit_plan_and_its_retreat_as_a_controller_runs_them(client, robot, tree):
    body = client.post("/v1/plan", json=tree).json()
    traj, retreat = body["trajectory"], body["retreat"]
    q = within_limits(robot, traj)
    within_limits(robot, retreat)
    np.testing.assert_allclose(q[0], tree["start"], atol=0)  # exactly the request's start
    fruit = np.array(tree["fruit"]["position"])
    np.testing.assert_allclose(robot.tool_pose(q[-1]).translation, fruit, atol=1e-3)
    # the transfer is free of everything; on the straight part only the fruit (not in the
    # scene) meets the gripper, so the whole trajectory is free of the scene and the world
    scene = convert.scene(convert_spec(tree))
    coal = CollisionChecker(robot, collision_model(robot, scene, robot.environment, influence=0.1))
    assert min(coal.clearance(x) for x in q[::5]) > 0.0
    # the retreat carries the fruit: checked with it held
    held = CollisionChecker(robot, collision_model(robot, scene, robot.environment, influence=0.1,
                                                   held_radius=tree["fruit"]["radius"]))
    _, qr, _, _ = controller_samples(retreat)
    assert min(held.clearance(x) for x in qr[::5]) > 0.0
    np.testing.assert_allclose(qr[0], q[-1], atol=1e-9)


def test_every_cycle_motion_is_executable_in_order(client, robot):
    body = client.post("/v1/plan/cycle", json=copy.deepcopy(CYCLE_EXAMPLE)).json()
    previous = np.array(CYCLE_EXAMPLE["start"])
    for fruit in body["fruits"]:
        for step in fruit["steps"]:
            if step["type"] != "motion":
                continue
            assert_trajectory(step["trajectory"])
            q = within_limits(robot, step["trajectory"])
            np.testing.assert_allclose(q[0], previous, atol=1e-9)
            previous = q[-1]


def test_the_unversioned_path_answers_exactly_as_v1(client, paper):
    a = client.post("/v1/plan", json=paper).json()
    b = client.post("/plan", json=paper).json()
    for body in (a, b):
        body["metrics"].pop("worker_time_ms")
        body["metrics"].pop("planning_time_ms")
    assert a == b
    spec = client.get("/openapi.json").json()
    assert spec["paths"]["/plan"]["post"].get("deprecated") is True
    assert spec["paths"]["/plan/cycle"]["post"].get("deprecated") is True
    assert not spec["paths"]["/v1/plan"]["post"].get("deprecated", False)
    assert "/health" in spec["paths"] and "/v1/health" not in spec["paths"]


def test_every_reason_has_a_moveit_code():
    from typing import get_args

    from app.models.errors import ErrorResponse
    from app.models.plan import Reason

    outcomes = set(get_args(Reason))
    described = ErrorResponse.model_fields["reason"].description
    refusals = {w.strip(" ,.") for w in described.split(":", 1)[1].split()}
    for reason in outcomes | refusals | {"motion_too_slow", "response_too_large"}:
        assert reason in moveit.BY_REASON, reason
    assert moveit.code_for(None) == 1
    assert moveit.code_for("joint_limits", ["body", "start", 2]) == moveit.START_STATE_INVALID
    assert moveit.code_for("non_finite", ["body", "goal", 0]) == moveit.GOAL_STATE_INVALID
    assert moveit.code_for("wrong_shape", ["body", "scene"]) == moveit.INVALID_ROBOT_STATE
    assert set(moveit.BY_REASON.values()) <= set(moveit.NAMES)


def test_refusals_carry_the_moveit_code_per_item(client, paper):
    paper["start"] = [0.0, 0.0, 9.0, 0.0, 0.0, 0.0]
    response = client.post("/v1/plan", json=paper)
    body = response.json()
    assert response.status_code == 422 and body["reason"] == "joint_limits"
    assert body["moveit_error_code"] == -26  # START_STATE_INVALID
    assert all("moveit_error_code" in item for item in body["detail"])


def convert_spec(request: dict):
    from app.models.plan import SceneSpec

    return SceneSpec.model_validate(request.get("scene", {}))


def test_the_openapi_examples_are_real_answers(client):
    """Each documented example validates as its response model and says what it is: a reached
    plan has no reason and code 1, a not_reached one a reason, its code and no motion figures;
    the stored file is what the service answers now (``--check`` plans them again)."""
    import subprocess
    import sys

    from app.api import openapi_examples
    from app.models import ErrorResponse, PlanResponse
    from app.models.cycle import CycleResponse

    spec = client.get("/openapi.json").json()
    ok = spec["paths"]["/v1/plan"]["post"]["responses"]
    plans = ok["200"]["content"]["application/json"]["examples"]
    assert set(plans) == {"paper_table6", "small_tree", "not_reached"}
    for name, example in plans.items():
        body = PlanResponse.model_validate(example["value"])
        assert body.moveit_error_code == moveit.code_for(body.reason)
        assert (body.status == "reached") == (body.reason is None) == (body.trajectory is not None)
    assert plans["not_reached"]["value"]["metrics"]["duration_s"] is None
    assert plans["small_tree"]["value"]["retreat"] is not None
    errors = ok["422"]["content"]["application/json"]["examples"]
    for example in errors.values():
        err = ErrorResponse.model_validate(example["value"])
        assert err.moveit_error_code == moveit.code_for(err.reason, err.detail[0].loc)
    cycle = spec["paths"]["/v1/plan/cycle"]["post"]["responses"]["200"]
    CycleResponse.model_validate(
        cycle["content"]["application/json"]["examples"]["citrus_tree"]["value"])
    check = subprocess.run([sys.executable, "-m", "app.api.openapi_examples", "--check"],
                           capture_output=True, text=True)
    assert check.returncode == 0, check.stdout + check.stderr
    assert openapi_examples.EXAMPLES_FILE.exists()
