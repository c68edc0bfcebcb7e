"""``POST /v1/fk``, ``/v1/ik``, ``/v1/check`` over HTTP (the session's app and its worker pool;
one test on a real ``citrus-planner serve``): the shapes, the 422s naming the field, FK against
Pinocchio on the URDF, every IK branch reaching its target, a known contact, and the OpenAPI
examples being what the service answers."""

from __future__ import annotations

import httpx
import numpy as np
import pinocchio as pin
import pytest

from app.api.inspect_jobs import check_job_from_request, fk_job_from_request
from app.api.settings import ServiceSettings
from app.core.defaults import ROBOTS_DIR
from app.models.inspect import CheckRequest, FKRequest
from app.models.inspect_examples import (
    CHECK_EXAMPLE,
    CHECK_RESPONSE_EXAMPLE,
    FK_EXAMPLE,
    FK_RESPONSE_EXAMPLE,
    IK_EXAMPLE,
    IK_RESPONSE_EXAMPLE,
)
from tests.api.test_server import server  # noqa: F401  (the real-server fixture)

URDF = ROBOTS_DIR / "ec63m.urdf"
NO_SURROUNDINGS = [{"name": n, "enabled": False} for n in (
    "mounting_plane", "vehicle_deck", "control_cabinet", "storage_box_front",
    "storage_box_back", "storage_box_left", "storage_box_right")]
OUT = [-0.367, -1.572, 1.221, 0.351, -1.978, -1.571]
"""The arm reaching out horizontally, the tool at about (0.5, 0.02, 0.4) m."""


@pytest.fixture(scope="module")
def pinocchio_urdf():
    model = pin.buildModelFromUrdf(str(URDF))
    return model, model.createData()


def rotation(quaternion) -> np.ndarray:
    x, y, z, w = quaternion
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def assert_pinocchio(body: dict, qs, pinocchio_urdf) -> None:
    model, data = pinocchio_urdf
    assert len(body["poses"]) == len(qs)
    for q, pose in zip(qs, body["poses"]):
        pin.framesForwardKinematics(model, data, np.asarray(q, dtype=float))
        for name, got in [("tool", pose["tool"])] + [(f["name"], f) for f in pose["links"]]:
            M = data.oMf[model.getFrameId(name)]
            np.testing.assert_allclose(got["position"], M.translation, atol=1e-9)
            np.testing.assert_allclose(rotation(got["quaternion"]), M.rotation, atol=1e-9)


def assert_close(got, want, path="") -> None:
    """Two JSON values equal, floats within 1e-6 (the examples are rounded to that)."""
    if isinstance(want, dict):
        assert set(got) == set(want), path
        for k in want:
            assert_close(got[k], want[k], f"{path}.{k}")
    elif isinstance(want, list):
        assert len(got) == len(want), path
        for i, (g, w) in enumerate(zip(got, want)):
            assert_close(g, w, f"{path}[{i}]")
    elif isinstance(want, float):
        assert got == pytest.approx(want, abs=2e-6), path
    else:
        assert got == want, path


def without_nulls(value):
    if isinstance(value, dict):
        return {k: without_nulls(v) for k, v in value.items() if v is not None}
    if isinstance(value, list):
        return [without_nulls(v) for v in value]
    return value


def refused(response, loc: list, reason: str) -> dict:
    assert response.status_code == 422, response.text
    body = response.json()
    assert body["reason"] == reason, body
    assert body["detail"][0]["loc"] == loc, body
    return body


# -- /v1/fk ------------------------------------------------------------------------------------


def test_fk_equals_pinocchio_on_the_urdf(client, pinocchio_urdf):
    qs = np.random.default_rng(7).uniform(-3.0, 3.0, size=(25, 6)).tolist()
    r = client.post("/v1/fk", json={"configurations": qs})
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["joint_names"] == [f"joint{i}" for i in range(1, 7)]
    assert body["tool_frame"] == "tool"
    assert_pinocchio(body, qs, pinocchio_urdf)
    pose = body["poses"][0]
    assert [f["name"] for f in pose["links"]] == ["base_link", *(f"link{i}" for i in range(1, 7)),
                                                 "tool"]
    assert [c["name"] for c in pose["capsules"]] == [
        "base_column", "upper_arm", "forearm", "elbow_offset", "wrist1", "wrist2", "gripper"]
    assert set(pose["capsules"][0]) == {"name", "link", "a", "b", "radius"}


def test_fk_of_one_configuration_is_its_example(client):
    r = client.post("/v1/fk", json=FK_EXAMPLE)
    assert r.status_code == 200
    assert_close(r.json(), FK_RESPONSE_EXAMPLE)


@pytest.mark.parametrize("body, loc, reason", [
    ({"configuration": [0.0] * 6, "configurations": [[0.0] * 6]}, ["body"], "invalid_request"),
    ({}, ["body"], "invalid_request"),
    ({"configuration": [0.0] * 5}, ["body", "configuration"], "wrong_shape"),
    ({"configurations": [[0.0] * 6, [0.0] * 7]}, ["body", "configurations", 1], "wrong_shape"),
    ({"configurations": []}, ["body", "configurations"], "wrong_shape"),
    ({"configuration": [0.0, 0.0, "1", 0.0, 0.0, 0.0]}, ["body", "configuration", 2],
     "invalid_request"),
    ({"configuration": [0.0] * 6, "frames": True}, ["body", "frames"], "invalid_request"),
])
def test_fk_refuses_bad_input_naming_the_field(client, body, loc, reason):
    out = refused(client.post("/v1/fk", json=body), loc, reason)
    if loc == ["body"] and body:
        assert "'configuration' and 'configurations'" in out["detail"][0]["msg"]


def test_fk_refuses_more_configurations_than_allowed(client):
    r = client.post("/v1/fk", json={"configurations": [[0, 0, 0, 0, 0, 0]] * 2001})
    refused(r, ["body", "configurations"], "wrong_shape")


# -- /v1/ik ------------------------------------------------------------------------------------


def test_ik_returns_every_branch_each_reaching_the_fruit(client, pinocchio_urdf):
    r = client.post("/v1/ik", json=IK_EXAMPLE)
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["reachable"] and body["reason"] is None and body["moveit_error_code"] == 1
    solutions = body["solutions"]
    assert len(solutions) == 8 and all(s["within_limits"] for s in solutions)
    model, data = pinocchio_urdf
    target = pin.SE3(rotation(body["target"]["quaternion"]), np.array(body["target"]["position"]))
    np.testing.assert_allclose(target.translation, IK_EXAMPLE["fruit"]["position"], atol=1e-12)
    for s in solutions:
        pin.framesForwardKinematics(model, data, np.array(s["configuration"]))
        M = data.oMf[model.getFrameId("tool")]
        assert np.linalg.norm(M.translation - target.translation) < 1e-6
        assert np.linalg.norm(pin.log3(target.rotation.T @ M.rotation)) < 1e-6
        assert s["collision_free"] == s["valid"] == (s["min_clearance_m"] > 0.0)
        assert set(s["links"]) == {"base_column", "upper_arm", "forearm", "elbow_offset",
                                   "wrist1", "wrist2", "gripper"}
    assert any(not s["collision_free"] for s in solutions)  # the sphere touches some
    # the documented example is two of these, as answered
    for example in IK_RESPONSE_EXAMPLE["solutions"]:
        match = [s for s in solutions
                 if np.allclose(s["configuration"], example["configuration"], atol=2e-6)]
        assert len(match) == 1
        assert_close(match[0], example)
    assert_close({k: v for k, v in body.items() if k != "solutions"},
                 {k: v for k, v in IK_RESPONSE_EXAMPLE.items() if k != "solutions"})


def test_ik_of_a_tool_pose_and_of_an_unreachable_one(client, pinocchio_urdf):
    fk = client.post("/v1/fk", json={"configuration": OUT}).json()["poses"][0]["tool"]
    r = client.post("/v1/ik", json={"tool_pose": fk, "start": OUT})
    assert r.status_code == 200, r.text
    np.testing.assert_allclose(r.json()["solutions"][0]["configuration"], OUT, atol=1e-9)
    far = client.post("/v1/ik", json={"tool_pose": {**fk, "position": [3.0, 0.0, 0.4]}}).json()
    assert far["reachable"] is False and far["solutions"] == []
    assert far["reason"] == "no_ik_solution" and far["moveit_error_code"] == -31
    assert "reach" in far["message"]


@pytest.mark.parametrize("body, loc, reason", [
    ({"fruit": {"position": [0.5, 0.0, 0.4]},
      "tool_pose": {"position": [0.5, 0.0, 0.4], "quaternion": [0, 0, 0, 1]}},
     ["body"], "invalid_request"),
    ({"tool_pose": {"position": [0.5, 0.0, 0.4], "quaternion": [0.0, 0.8, 0.0, 0.7]}},
     ["body", "tool_pose", "quaternion"], "invalid_geometry"),
    ({"tool_pose": {"position": [0.5, 0.0, 0.4], "quaternion": [0, 0, 1]}},
     ["body", "tool_pose", "quaternion"], "wrong_shape"),
    ({"fruit": {"position": [0.5, 0.0, 0.4]}, "start": [0.0, 0.0, 3.0, 0.0, 0.0, 0.0]},
     ["body", "start", 2], "joint_limits"),
    ({"fruit": {"position": [0.5, 0.0, 0.4], "radius": -0.01}},
     ["body", "fruit", "radius"], "invalid_geometry"),
    ({"fruit": {"position": [0.5, 0.0, 0.4]},
      "scene": {"spheres": [{"center": [0.5, 0.0, 0.4], "radius": 0.0}]}},
     ["body", "scene", "spheres", 0, "radius"], "invalid_geometry"),
])
def test_ik_refuses_bad_input_naming_the_field(client, body, loc, reason):
    out = refused(client.post("/v1/ik", json=body), loc, reason)
    if loc == ["body"]:
        assert "'fruit' and 'tool_pose'" in out["detail"][0]["msg"]


# -- /v1/check ---------------------------------------------------------------------------------


def test_check_flags_a_sphere_placed_on_a_link(client):
    pose = client.post("/v1/fk", json={"configuration": OUT}).json()["poses"][0]
    forearm = next(c for c in pose["capsules"] if c["name"] == "forearm")
    centre = (0.5 * (np.array(forearm["a"]) + forearm["b"])).tolist()
    body = {"configuration": OUT, "scene": {"spheres": [{"center": centre, "radius": 0.01}]}}
    r = client.post("/v1/check", json=body)
    assert r.status_code == 200, r.text
    out = r.json()
    assert out["valid"] is False and out["reason"] == "in_collision"
    assert out["moveit_error_code"] == -2
    contact = out["contact"]
    assert (contact["link"], contact["body"], contact["kind"]) == ("forearm", "scene.spheres[0]",
                                                                   "scene")
    assert contact["configuration_index"] == 0 and contact["segment"] is None
    assert contact["distance_m"] == pytest.approx(-(forearm["radius"] + 0.01), abs=1e-9)
    assert "forearm touches scene.spheres[0]" in out["message"]
    state = out["states"][0]
    assert state["links"]["forearm"] == pytest.approx(contact["distance_m"], abs=1e-12)
    assert set(state) == {"valid", "clearance_m", "min_clearance_m", "links", "closest"}
    # free without it, and a kind with nothing near is null
    free = client.post("/v1/check", json={"configuration": OUT}).json()
    assert free["valid"] is True and free["reason"] is None and free["moveit_error_code"] == 1
    assert free["contact"] is None and free["message"] is None
    assert free["clearance_m"]["scene"] is None and free["clearance_m"]["self"] > 0.0
    bare = client.post("/v1/check", json={"configuration": OUT, "environment": NO_SURROUNDINGS})
    assert bare.json()["clearance_m"]["environment"] is None


def test_check_of_the_example_path_is_its_documented_answer(client):
    r = client.post("/v1/check", json=CHECK_EXAMPLE)
    assert r.status_code == 200, r.text
    out = r.json()
    assert_close(out, CHECK_RESPONSE_EXAMPLE)
    assert out["contact"]["segment"] == 0 and 0.0 < out["contact"]["t"] < 1.0
    assert len(out["states"]) == 2


def test_a_path_through_a_sphere_is_invalid_at_the_right_segment(client):
    path = (np.array(OUT) + np.outer([0.0, 0.4, 0.8, 1.2], [1, 0, 0, 0, 0, 0])).tolist()
    middle = (0.5 * (np.array(path[1]) + path[2])).tolist()
    tool = client.post("/v1/fk", json={"configuration": middle}).json()["poses"][0]["tool"]
    scene = {"spheres": [{"center": tool["position"], "radius": 0.02}]}
    out = client.post("/v1/check", json={"path": path, "scene": scene}).json()
    assert out["valid"] is False and out["reason"] == "in_collision"
    assert out["contact"]["segment"] == 1 and out["contact"]["configuration_index"] is None
    assert all(s["valid"] for s in out["states"])
    start = client.post("/v1/check", json={"path": [middle, path[3]], "scene": scene}).json()
    assert start["reason"] == "start_state_in_collision" and start["moveit_error_code"] == -10
    assert client.post("/v1/check", json={"path": path}).json()["valid"] is True


def test_check_with_a_margin_and_a_held_fruit(client):
    tool = client.post("/v1/fk", json={"configuration": OUT}).json()["poses"][0]["tool"]
    z = rotation(tool["quaternion"])[:, 2]
    ahead = (np.array(tool["position"]) + 0.07 * z).tolist()
    body = {"configuration": OUT, "scene": {"spheres": [{"center": ahead, "radius": 0.035}]}}
    assert client.post("/v1/check", json=body).json()["valid"] is True
    held = client.post("/v1/check", json={**body, "held_fruit_radius": 0.04}).json()
    assert held["valid"] is False and held["contact"]["link"] == "held_fruit"
    assert "held_fruit" in held["states"][0]["links"]
    margin = client.post("/v1/check", json={**body, "safety_margin": 0.04}).json()
    assert margin["valid"] is False and margin["contact"]["link"] == "gripper"


@pytest.mark.parametrize("body, loc, reason", [
    ({"configuration": [0.0] * 6, "path": [[0.0] * 6] * 2}, ["body"], "invalid_request"),
    ({"configuration": [0.0, 0.0, 3.0, 0.0, 0.0, 0.0]}, ["body", "configuration", 2],
     "joint_limits"),
    ({"path": [[0.0] * 6]}, ["body", "path"], "wrong_shape"),
    ({"path": [[0.0] * 6, [0.0, 0.0, -3.0, 0.0, 0.0, 0.0]]}, ["body", "path", 1, 2],
     "joint_limits"),
    ({"configuration": [0.0] * 6, "safety_margin": 0.5}, ["body", "safety_margin"],
     "invalid_request"),
    ({"configuration": [0.0] * 6, "held_fruit_radius": 0.0}, ["body", "held_fruit_radius"],
     "invalid_request"),
    ({"configuration": [0.0] * 6, "environment": [{"name": "x", "type": "box",
                                                   "center": [1, 0, 0]}]},
     ["body", "environment", 0, "half_extents"], "wrong_shape"),
])
def test_check_refuses_bad_input_naming_the_field(client, body, loc, reason):
    out = refused(client.post("/v1/check", json=body), loc, reason)
    if loc == ["body"]:
        assert "'configuration' and 'path'" in out["detail"][0]["msg"]


# -- the service around them ---------------------------------------------------------------------


def test_the_routes_are_under_v1_with_their_examples(client):
    doc = client.get("/openapi.json").json()
    for path, request, answer in (("/v1/fk", FK_EXAMPLE, FK_RESPONSE_EXAMPLE),
                                  ("/v1/ik", IK_EXAMPLE, IK_RESPONSE_EXAMPLE),
                                  ("/v1/check", CHECK_EXAMPLE, CHECK_RESPONSE_EXAMPLE)):
        op = doc["paths"][path]["post"]
        examples = op["requestBody"]["content"]["application/json"]["examples"]
        assert [e["value"] for e in examples.values()] == [request]
        # FastAPI writes the document without nulls (exclude_none): the example less those
        assert op["responses"]["200"]["content"]["application/json"]["example"] == \
            without_nulls(answer)
        assert {"422", "503"} <= set(op["responses"])
    assert "/fk" not in doc["paths"]


def test_a_jobs_hard_timeout_grows_with_its_size():
    settings = ServiceSettings(max_time_budget_ms=2000.0, timeout_margin_ms=1000.0)
    one = fk_job_from_request(FKRequest.model_validate(FK_EXAMPLE), settings)
    assert one.timeout_s == pytest.approx(3.005)
    path = check_job_from_request(CheckRequest.model_validate({"path": [[0.0] * 6] * 1000}),
                                  settings)
    assert path.timeout_s == pytest.approx(3.0 + 5.0)
    dense = CheckRequest.model_validate({**CHECK_EXAMPLE, "scene": {
        "spheres": [{"center": [0.4, 0.1, 0.3], "radius": 0.1}] * 1000}})
    assert check_job_from_request(dense, settings).timeout_s == pytest.approx(
        3.0 + 2 * 0.005 + 1000 * 0.005 + 2 * 1000 * 1e-5)


def test_a_real_server_answers_fk_as_pinocchio_does(server, pinocchio_urdf):  # noqa: F811
    _, url = server
    qs = [OUT, [0.0] * 6]
    r = httpx.post(f"{url}/v1/fk", json={"configurations": qs}, timeout=30)
    assert r.status_code == 200, r.text
    assert_pinocchio(r.json(), qs, pinocchio_urdf)
    bad = httpx.post(f"{url}/v1/check", json={"configuration": [0.0] * 6, "oops": 1}, timeout=30)
    refused(bad, ["body", "oops"], "invalid_request")
    assert httpx.post(f"{url}/v1/check", json=CHECK_EXAMPLE, timeout=30).json()["reason"] == \
        "in_collision"
