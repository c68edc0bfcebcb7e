"""POST /plan through the ASGI app: the examples, fruit requests, options, clamping."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.core.model.robot import load_robot
from app.models import PlanResponse
from tests.api.conftest import assert_path

ISSUE_METRICS = {"iterations", "planning_time_ms", "joint_error_deg", "total_error_deg",
                 "min_clearance_m", "path_length_rad", "lmt_escapes"}


def test_paper_scene_reaches_with_iapf(client, paper):
    response = client.post("/plan", json=paper)
    assert response.status_code == 200, response.text
    body = response.json()
    PlanResponse.model_validate(body)
    assert_path(body, start=paper["start"], goal=paper["goal"])
    assert body["method"] == "iapf" and body["seed"] == 0 and body["picking"] is None
    metrics = body["metrics"]
    assert ISSUE_METRICS <= set(metrics)
    assert len(metrics["joint_error_deg"]) == 6
    assert metrics["min_clearance_m"] > 0.0
    assert 0 < metrics["planning_time_ms"] <= metrics["worker_time_ms"]


def test_paper_scene_with_classic_apf(client, paper):
    paper["planner"] = {"method": "apf"}
    body = client.post("/plan", json=paper).json()
    assert body["method"] == "apf"
    assert body["metrics"]["lmt_escapes"] == 0
    if body["status"] == "reached":
        assert_path(body, start=paper["start"], goal=paper["goal"])


def test_fruit_on_the_small_tree(client, tree):
    response = client.post("/plan", json=tree)
    assert response.status_code == 200, response.text
    body = response.json()
    assert_path(body, start=tree["start"])
    picking = body["picking"]
    assert picking["solutions"] == len(picking["configurations"]) == 8
    assert 0 < picking["collision_free"] <= picking["solutions"]
    assert picking["fruit_radius"] == tree["fruit"]["radius"]
    # the waypoints end at the pre-grasp pose; the straight approach goes on into the fruit
    approach = body["approach"]
    np.testing.assert_allclose(body["goal"], approach["q_pregrasp"])
    np.testing.assert_allclose(approach["q_grasp"], picking["configurations"][picking["chosen"]])
    np.testing.assert_allclose(approach["approach"]["waypoints"][0], body["goal"])
    robot = load_robot()
    fruit = np.array(tree["fruit"]["position"])
    at_fruit = robot.tool_pose(np.array(approach["q_grasp"])).translation
    np.testing.assert_allclose(at_fruit, fruit, atol=1e-6)
    back = robot.tool_pose(np.array(body["goal"])).translation
    np.testing.assert_allclose(back, fruit - 0.08 * np.array(approach["direction"]), atol=1e-6)
    assert approach["line_deviation_m"] <= 0.002
    assert approach["retreat"]["waypoints"][-1] == approach["approach"]["waypoints"][0]
    # and the motion is timed, at rest, one time per waypoint
    assert len(body["times"]) == len(body["waypoints"]) and body["times"][0] == 0.0
    assert body["metrics"]["motion_duration_s"] == pytest.approx(body["times"][-1])
    assert body["trajectory"]["peak_acceleration_ratio"] <= 1.0 + 1e-9


def test_fruit_without_an_approach_line_plans_to_the_grasp(client, tree):
    tree["fruit"]["approach_distance"] = 0.0
    body = client.post("/plan", json=tree).json()
    assert_path(body, start=tree["start"])
    assert body["approach"] is None
    picking = body["picking"]
    np.testing.assert_allclose(body["goal"], picking["configurations"][picking["chosen"]])
    tool = load_robot().tool_pose(np.array(body["goal"])).translation
    np.testing.assert_allclose(tool, tree["fruit"]["position"], atol=1e-6)


def test_fruit_with_an_approach_direction(client, tree):
    tree["fruit"]["approach"] = [1.0, 0.0, 0.0]
    body = client.post("/plan", json=tree).json()
    assert_path(body, start=tree["start"])
    assert body["picking"]["solutions"] >= 1


def test_empty_scene_has_no_scene_clearance_figure(client, paper):
    """Without a scene the robot's own world is still checked: its figures are there, the
    scene's is null (JSON has no infinity)."""
    paper["scene"] = {"spheres": [], "segments": []}
    body = client.post("/plan", json=paper).json()
    assert_path(body, start=paper["start"], goal=paper["goal"])
    kinds = body["metrics"]["clearance_m"]
    assert kinds["scene"] is None
    assert kinds["environment"] > 0.0 and kinds["self"] > 0.0
    assert body["metrics"]["min_clearance_m"] == pytest.approx(
        min(kinds["environment"], kinds["self"]), abs=2e-3)


def test_iteration_limit_is_a_normal_outcome(client, paper):
    paper["planner"] = {"max_iterations": 10, "fallback": False}
    body = client.post("/plan", json=paper).json()
    assert (body["status"], body["reason"]) == ("not_reached", "iteration_limit")
    assert body["waypoints"] == [] and body["metrics"]["iterations"] == 10
    assert body["planner"] == "iapf" and list(body["stages"]) == ["iapf"]


def test_the_fallback_takes_over_where_the_field_stops(client, paper):
    paper["planner"] = {"max_iterations": 10}  # the field gives up after 10 iterations
    body = client.post("/plan", json=paper).json()
    assert body["status"] == "reached", body
    assert body["planner"] == "iapf+rrt_connect"
    assert body["stages"]["iapf"]["reason"] == "iteration_limit"
    assert body["stages"]["rrt_connect"]["status"] == "reached"
    assert body["waypoints"][0] == paper["start"]
    assert body["waypoints"][-1] == pytest.approx(paper["goal"], abs=1e-12)


def test_time_budget_is_passed_to_the_core(client, paper):
    # steps so small that 5 ms cannot reach the goal, even on an idle machine
    paper["planner"] = {"max_step": 0.0001, "max_iterations": 100_000, "time_budget_ms": 5,
                        "fallback": False}
    body = client.post("/plan", json=paper).json()
    assert (body["status"], body["reason"]) == ("not_reached", "time_budget")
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
