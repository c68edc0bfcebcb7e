"""POST /plan through the ASGI app: the examples, fruit requests, options, clamping."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.core.model.robot import load_robot
from app.models import PlanResponse
from tests.api.conftest import assert_path, assert_trajectory

EXECUTED_METRICS = {"duration_s", "path_length_rad", "min_clearance_m", "clearance_m",
                    "peak_velocity_ratio", "peak_acceleration_ratio", "goal_error_deg",
                    "planning_time_ms", "worker_time_ms"}


def test_paper_scene_reaches_with_iapf(client, paper):
    response = client.post("/plan", json=paper)
    assert response.status_code == 200, response.text
    body = response.json()
    PlanResponse.model_validate(body)
    assert_path(body, start=paper["start"], goal=paper["goal"])
    assert body["planner"].startswith("iapf") and body["seed"] == 0
    assert "method" not in body and body["diagnostics"] is None and body["retreat"] is None
    metrics = body["metrics"]
    assert set(metrics) == EXECUTED_METRICS
    assert metrics["min_clearance_m"] > 0.0
    assert metrics["peak_velocity_ratio"] <= 1.0 + 1e-9
    assert metrics["peak_acceleration_ratio"] <= 1.0 + 1e-9
    assert 0 < metrics["planning_time_ms"] <= metrics["worker_time_ms"]
    # the executed length: at least the straight line from start to goal
    assert metrics["path_length_rad"] >= np.linalg.norm(
        np.subtract(paper["goal"], paper["start"])) - 1e-9


def test_diagnostics_only_on_request(client, paper):
    paper["diagnostics"] = True
    body = client.post("/v1/plan", json=paper).json()
    diag = body["diagnostics"]
    assert list(diag["stages"])[0] == "iapf" and diag["iterations"] > 0
    assert diag["timing"]["points"] == len(body["trajectory"]["points"])
    assert len(diag["field_joint_error_deg"]) == 6


def test_paper_scene_with_classic_apf(client, paper):
    paper["planner"] = {"method": "apf"}
    paper["diagnostics"] = True
    body = client.post("/plan", json=paper).json()
    assert body["planner"] == "apf"
    assert body["diagnostics"]["lmt_escapes"] == 0
    if body["status"] == "reached":
        assert_path(body, start=paper["start"], goal=paper["goal"])


def test_fruit_on_the_small_tree(client, tree):
    response = client.post("/plan", json=tree)
    assert response.status_code == 200, response.text
    body = response.json()
    assert_path(body, start=tree["start"])
    robot = load_robot()
    fruit = np.array(tree["fruit"]["position"])
    # one trajectory from the start through the pre-grasp pose straight to the grasp: the tool
    # ends on the fruit
    approach = body["approach"]
    last = body["trajectory"]["points"][-1]["positions"]
    np.testing.assert_allclose(last, body["goal"], atol=1e-9)
    np.testing.assert_allclose(robot.tool_pose(np.array(last)).translation, fruit, atol=1e-3)
    np.testing.assert_allclose(robot.tool_pose(np.array(body["goal"])).translation, fruit,
                               atol=1e-6)
    # at rest at the pre-grasp pose, at the time the response names
    times = [p["time_from_start"] for p in body["trajectory"]["points"]]
    at = times.index(approach["pregrasp_time_s"])
    point = body["trajectory"]["points"][at]
    np.testing.assert_allclose(point["positions"], approach["q_pregrasp"], atol=1e-9)
    assert point["velocities"] == [0.0] * 6
    pre = robot.tool_pose(np.array(approach["q_pregrasp"])).translation
    np.testing.assert_allclose(pre, fruit - 0.08 * np.array(approach["direction"]), atol=1e-6)
    assert approach["line_deviation_m"] <= 0.002
    # the retreat: from the grasp back out to the pre-grasp pose, its own clock
    retreat = body["retreat"]
    assert_trajectory(retreat, start=last, end=approach["q_pregrasp"])
    assert body["metrics"]["peak_acceleration_ratio"] <= 1.0 + 1e-9


def test_fruit_diagnostics_name_the_ik_solutions(client, tree):
    tree["diagnostics"] = True
    body = client.post("/v1/plan", json=tree).json()
    picking = body["diagnostics"]["picking"]
    assert picking["solutions"] == len(picking["configurations"]) == 8
    assert 0 < picking["collision_free"] <= picking["solutions"]
    assert picking["fruit_radius"] == tree["fruit"]["radius"]
    np.testing.assert_allclose(body["goal"], picking["configurations"][picking["chosen"]])


def test_fruit_without_an_approach_line_plans_to_the_grasp(client, tree):
    tree["fruit"]["approach_distance"] = 0.0
    body = client.post("/plan", json=tree).json()
    assert_path(body, start=tree["start"])
    assert body["approach"] is None and body["retreat"] is None
    tool = load_robot().tool_pose(np.array(body["goal"])).translation
    np.testing.assert_allclose(tool, tree["fruit"]["position"], atol=1e-6)


def test_fruit_with_an_approach_direction(client, tree):
    tree["fruit"]["approach"] = [1.0, 0.0, 0.0]
    body = client.post("/plan", json=tree).json()
    assert_path(body, start=tree["start"])
    assert body["approach"]["requested_direction"] == [1.0, 0.0, 0.0]


def test_empty_scene_has_no_scene_clearance_figure(client, paper):
    """Without a scene the robot's own world is still checked: its figures are there, the
    scene's is null (JSON has no infinity)."""
    paper["scene"] = {"spheres": [], "segments": []}
    body = client.post("/plan", json=paper).json()
    assert_path(body, start=paper["start"], goal=paper["goal"])
    kinds = body["metrics"]["clearance_m"]
    assert kinds["scene"] is None
    assert kinds["environment"] > 0.0 and kinds["self"] > 0.0
    assert body["metrics"]["min_clearance_m"] == min(kinds["environment"], kinds["self"])


def test_iteration_limit_is_a_normal_outcome(client, paper):
    paper["planner"] = {"max_iterations": 10, "fallback": False}
    paper["diagnostics"] = True
    body = client.post("/plan", json=paper).json()
    assert (body["status"], body["reason"]) == ("not_reached", "iteration_limit")
    assert body["moveit_error_code"] == -1  # PLANNING_FAILED
    assert body["waypoints"] == [] and body["trajectory"] is None
    assert body["diagnostics"]["iterations"] == 10
    assert body["planner"] == "iapf" and list(body["diagnostics"]["stages"]) == ["iapf"]
    # nothing is executed: no motion figure, not a cap standing in for one
    metrics = body["metrics"]
    assert all(metrics[k] is None for k in ("duration_s", "path_length_rad", "min_clearance_m",
                                            "clearance_m", "goal_error_deg"))


def test_the_fallback_takes_over_where_the_field_stops(client, paper):
    paper["planner"] = {"max_iterations": 10}  # the field gives up after 10 iterations
    paper["diagnostics"] = True
    body = client.post("/plan", json=paper).json()
    assert body["status"] == "reached", body
    assert body["planner"] == "iapf+rrt_connect"
    assert body["diagnostics"]["stages"]["iapf"]["reason"] == "iteration_limit"
    assert body["diagnostics"]["stages"]["rrt_connect"]["status"] == "reached"
    assert body["waypoints"][0] == paper["start"]
    assert body["waypoints"][-1] == pytest.approx(paper["goal"], abs=1e-12)


def test_time_budget_is_passed_to_the_core(client, paper):
    # steps so small that 5 ms cannot reach the goal, nor travel far enough to stall where
    # the field stops (at 1e-4 rad a step, a loop of 1.5 us an iteration got there and said
    # local_minimum), even on an idle machine
    paper["planner"] = {"max_step": 1e-6, "max_iterations": 100_000, "time_budget_ms": 5,
                        "fallback": False}
    body = client.post("/plan", json=paper).json()
    assert (body["status"], body["reason"]) == ("not_reached", "time_budget")
    assert body["moveit_error_code"] == -6  # TIMED_OUT
    assert body["metrics"]["worker_time_ms"] < 500


def test_seed_and_options_are_echoed(client, paper):
    paper["planner"] = {"seed": 7, "goal_tolerance_deg": 0.5, "d_0": 0.1, "exact_finish": False,
                        "safety_margin": 0.004}
    body = client.post("/plan", json=paper).json()
    assert body["seed"] == 7
    assert_path(body, start=paper["start"], tolerance_deg=0.5)


@pytest.mark.parametrize("excess", [1e-7, 1e-6])
def test_start_past_a_limit_by_encoder_noise_is_clamped(client, excess):
    robot = load_robot()
    # the base joint at its limit (the elbow's folds the gripper into the base column)
    upper = float(robot.upper[0])
    request = {"start": [upper + excess, -math.pi / 2, 1.0, 0.0, 0.0, 0.0],
               "goal": [upper - 1.0, -math.pi / 2, 1.0, 0.0, 0.0, 0.0]}
    response = client.post("/plan", json=request)
    assert response.status_code == 200, response.text
    body = response.json()
    assert body["start"][0] == upper
    assert_path(body, goal=request["goal"])
    assert body["waypoints"][0][0] == upper


def test_start_past_a_limit_by_more_is_refused(client):
    robot = load_robot()
    request = {"start": [0.0, -math.pi / 2, float(robot.upper[2]) + 1e-5, 0.0, 0.0, 0.0],
               "goal": [0.0, -math.pi / 2, 2.0, 0.0, 0.0, 0.0]}
    response = client.post("/plan", json=request)
    assert response.status_code == 422
    assert response.json()["reason"] == "joint_limits"
    assert response.json()["detail"][0]["loc"] == ["body", "start", 2]
