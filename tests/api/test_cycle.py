"""``POST /plan/cycle`` through the ASGI app: the example tree's three fruits, skips, errors."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from app.api.settings import ServiceSettings
from app.core.model.robot import load_robot
from app.models.examples import CYCLE_EXAMPLE
from tests.api.conftest import assert_trajectory


@pytest.fixture
def cycle() -> dict:
    return copy.deepcopy(CYCLE_EXAMPLE)


def test_the_example_tree_cycle_picks_every_fruit(client, cycle):
    cycle["mode"] = "paper"
    response = client.post("/v1/plan/cycle", json=cycle)
    assert response.status_code == 200, response.text
    body = response.json()
    assert body["picked"] == [0, 1, 2] and body["skipped"] == []
    robot = load_robot()
    previous = np.array(cycle["start"])
    for fruit in body["fruits"]:
        assert fruit["status"] == "picked" and fruit["moveit_error_code"] == 1
        steps = [s.get("kind", s.get("action")) for s in fruit["steps"]]
        # execution order, the gripper's actions between the motions
        assert steps == ["picking", "close", "retreat", "releasing", "open", "initialization"]
        approach = fruit["approach"]
        target = np.array(cycle["fruits"][fruit["index"]]["position"])
        motions = [s for s in fruit["steps"] if s["type"] == "motion"]
        picking = motions[0]
        # the picking trajectory runs on into the fruit: the tool ends on it
        last = picking["trajectory"]["points"][-1]["positions"]
        np.testing.assert_allclose(robot.tool_pose(np.array(last)).translation, target, atol=1e-3)
        for m in motions:
            assert m["status"] == "reached" and m["moveit_error_code"] == 1
            points = m["trajectory"]["points"]
            assert_trajectory(m["trajectory"], end=m["waypoints"][-1])
            # continuous, motion to motion
            np.testing.assert_allclose(points[0]["positions"], previous, atol=1e-9)
            assert m["metrics"]["duration_s"] == points[-1]["time_from_start"] > 0
            previous = np.array(points[-1]["positions"])
        np.testing.assert_allclose(motions[1]["start"], picking["goal"])  # retreat from the grasp
        np.testing.assert_allclose(motions[2]["start"], approach["q_pregrasp"])
    np.testing.assert_allclose(body["end"], body["presets"]["initial"])
    assert body["motion_time_s"] == pytest.approx(sum(f["motion_time_s"] for f in body["fruits"]))
    executed = sum(s["metrics"]["duration_s"] for f in body["fruits"] for s in f["steps"]
                   if s["type"] == "motion")
    assert body["motion_time_s"] == pytest.approx(executed)
    assert body["motion_time_s"] > 1.0  # seconds of arm motion against milliseconds of planning


def test_an_unreachable_fruit_is_skipped_and_the_others_are_picked(client, cycle):
    cycle["fruits"].insert(1, {"position": [1.6, 0.0, 0.6]})
    body = client.post("/plan/cycle", json=cycle).json()
    assert body["skipped"] == [1] and body["picked"] == [0, 2, 3]
    skipped = next(f for f in body["fruits"] if f["index"] == 1)
    assert skipped["reason"] == "fruit_unreachable" and skipped["steps"] == []
    assert skipped["moveit_error_code"] == -31  # NO_IK_SOLUTION


def test_the_shortest_order_and_preset_overrides(client, cycle):
    cycle["order"] = "shortest"
    release = [2.6, -1.346, 0.534, -0.759, 1.571, 1.271]
    cycle["presets"] = {"release": release}
    body = client.post("/plan/cycle", json=cycle).json()
    assert body["order_mode"] == "shortest" and sorted(body["order"]) == [0, 1, 2]
    assert body["presets"]["release"] == release
    for fruit in body["fruits"]:
        releasing = next(s for s in fruit["steps"] if s.get("kind") == "releasing")
        np.testing.assert_allclose(releasing["goal"], release)


@pytest.mark.parametrize("change, reason", [
    (lambda c: c.update(fruits=[]), "wrong_shape"),
    (lambda c: c["scene"]["spheres"][0].update(radius=-0.01), "invalid_geometry"),
    (lambda c: c.update(start=[0.0] * 5), "wrong_shape"),
    (lambda c: c.update(order="random"), "invalid_request"),
    (lambda c: c.update(mode="fast"), "invalid_request"),
    (lambda c: c.update(presets={"waiting": [0.0] * 6}), "invalid_request"),
    (lambda c: c.update(presets={"initial": [0, 0, 9.0, 0, 0, 0]}), "joint_limits"),
])
def test_bad_cycle_requests_are_422_with_a_reason(client, cycle, change, reason):
    change(cycle)
    response = client.post("/plan/cycle", json=cycle)
    assert response.status_code == 422, response.text
    assert response.json()["reason"] == reason


@pytest.mark.parametrize("field, value", [("mode", "fast"), ("order", "quickest")])
def test_a_mode_or_order_not_understood_is_a_422_naming_the_field(client, cycle, field, value):
    cycle[field] = value
    response = client.post("/plan/cycle", json=cycle)
    assert response.status_code == 422, response.text
    assert [field] in [d["loc"][1:] for d in response.json()["detail"]]


def test_the_direct_cycle_returns_once_and_reports_the_floor(client, cycle):
    """The default cycle: after each release the arm goes to the next fruit; only the last
    fruit picked ends with the return to the waiting pose. Motions are continuous, the answer
    gives the joint limits' floor beside the executed seconds, and fruits per hour."""
    body = client.post("/v1/plan/cycle", json=cycle).json()
    assert body["mode"] == "direct" and body["picked"] == [0, 1, 2]
    previous = np.array(cycle["start"])
    for k, fruit in enumerate(body["fruits"]):
        steps = [s.get("kind", s.get("action")) for s in fruit["steps"]]
        tail = ["initialization"] if k == 2 else []
        assert steps == ["picking", "close", "retreat", "releasing", "open", *tail]
        for m in (s for s in fruit["steps"] if s["type"] == "motion"):
            assert_trajectory(m["trajectory"], end=m["waypoints"][-1])
            np.testing.assert_allclose(m["trajectory"]["points"][0]["positions"], previous,
                                       atol=1e-9)
            previous = np.array(m["trajectory"]["points"][-1]["positions"])
        assert fruit["release"] == fruit["steps"][3]["goal"]
        assert 0.0 < fruit["lower_bound_s"] <= fruit["motion_time_s"]
    np.testing.assert_allclose(body["end"], body["waiting"]["configuration"])
    assert body["waiting"]["source"] == "preset"
    assert body["waiting"]["configuration"] == body["presets"]["initial"]
    assert 0.0 < body["lower_bound_s"] <= body["motion_time_s"]
    assert body["seconds_per_fruit"] == pytest.approx(body["motion_time_s"] / 3)
    assert body["lower_bound_per_fruit_s"] == pytest.approx(body["lower_bound_s"] / 3)
    assert body["fruits_per_hour"] == pytest.approx(3600.0 * 3 / body["motion_time_s"])


def test_more_fruits_than_the_service_allows_is_a_422_naming_fruits(client, cycle):
    limit = ServiceSettings().max_fruits
    cycle["fruits"] = (cycle["fruits"] * limit)[: limit + 1]
    response = client.post("/plan/cycle", json=cycle)
    assert response.status_code == 422, response.text
    body = response.json()
    assert body["reason"] == "wrong_shape" and body["detail"][0]["loc"] == ["body", "fruits"]
