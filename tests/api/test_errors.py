"""Every invalid request: 422 (413 for the body size) with the field and a reason code."""

from __future__ import annotations

import json

import pytest

from app.models import ErrorResponse
from tests.api.conftest import TEST_SETTINGS


def post_raw(client, text: str):
    return client.post("/plan", content=text.encode(), headers={"content-type": "application/json"})


def refused(response, status: int, reason: str, loc: list | None = None) -> dict:
    assert response.status_code == status, response.text
    body = response.json()
    ErrorResponse.model_validate(body)
    assert body["reason"] == reason, body
    assert body["detail"][0]["reason"] == reason
    if loc is not None:
        assert body["detail"][0]["loc"] == loc, body
    return body


# -- caught by the schema ------------------------------------------------------------------


@pytest.mark.parametrize(
    "literal, where, loc",
    [
        ("NaN", "start", ["body", "start", 5]),
        ("Infinity", "center", ["body", "scene", "spheres", 0, "center", 0]),
        ("-Infinity", "goal", ["body", "goal", 5]),
        ("1e999", "radius", ["body", "scene", "spheres", 0, "radius"]),
    ],
)
def test_non_finite_numbers(client, paper, literal, where, loc):
    if where == "start":
        paper["start"][5] = "__X__"
    elif where == "goal":
        paper["goal"][5] = "__X__"
    elif where == "center":
        paper["scene"]["spheres"][0]["center"][0] = "__X__"
    else:
        paper["scene"]["spheres"][0]["radius"] = "__X__"
    text = json.dumps(paper).replace('"__X__"', literal)
    refused(post_raw(client, text), 422, "non_finite", loc)


@pytest.mark.parametrize(
    "mutate, loc",
    [
        (lambda r: r.update(start=[0.0] * 5), ["body", "start"]),
        (lambda r: r.update(goal=[0.0] * 7), ["body", "goal"]),
        (lambda r: r["scene"]["spheres"][1].update(center=[0.4, 0.1]), ["body", "scene", "spheres", 1, "center"]),
        (lambda r: r.pop("goal") and r.update(fruit={"position": [0.5, 0.0, 0.4, 1.0]}),
         ["body", "fruit", "position"]),
    ],
)
def test_wrong_lengths(client, paper, mutate, loc):
    mutate(paper)
    refused(client.post("/plan", json=paper), 422, "wrong_shape", loc)


@pytest.mark.parametrize("radius", [0.0, -0.1])
def test_zero_or_negative_sphere_radius(client, paper, radius):
    paper["scene"]["spheres"][2]["radius"] = radius
    refused(client.post("/plan", json=paper), 422, "invalid_geometry",
            ["body", "scene", "spheres", 2, "radius"])


def test_negative_segment_radius(client, paper):
    paper["scene"]["segments"] = [{"start": [0.5, 0.3, 0.2], "end": [0.6, 0.3, 0.2], "radius": -0.01}]
    refused(client.post("/plan", json=paper), 422, "invalid_geometry",
            ["body", "scene", "segments", 0, "radius"])


def test_coordinate_beyond_the_documented_bound(client, paper):
    paper["scene"]["spheres"][0]["center"] = [400.0, 100.0, 300.0]  # millimetres by mistake
    refused(client.post("/plan", json=paper), 422, "invalid_geometry")


def test_more_primitives_than_the_maximum(client, paper):
    far = {"center": [5.0, 5.0, 5.0], "radius": 0.01}
    seg = {"start": [5.0, 5.0, 5.0], "end": [5.1, 5.0, 5.0], "radius": 0.01}
    paper["scene"] = {"spheres": [far] * 1500, "segments": [seg] * 501}
    body = refused(client.post("/plan", json=paper), 422, "invalid_geometry", ["body", "scene"])
    assert body["detail"][0]["type"] == "too_many_primitives"
    paper["scene"] = {"spheres": [far] * 2001}
    body = refused(client.post("/plan", json=paper), 422, "invalid_geometry",
                   ["body", "scene", "spheres"])
    assert body["detail"][0]["type"] == "too_long"


def test_at_most_the_maximum_is_accepted(client, paper):
    far = {"center": [5.0, 5.0, 5.0], "radius": 0.01}
    paper["scene"]["spheres"] += [far] * (2000 - len(paper["scene"]["spheres"]))
    assert client.post("/plan", json=paper).json()["status"] == "reached"


def test_both_fruit_and_goal(client, paper):
    paper["fruit"] = {"position": [0.5, 0.02, 0.4]}
    body = refused(client.post("/plan", json=paper), 422, "invalid_request", ["body"])
    assert body["detail"][0]["type"] == "fruit_or_goal"


def test_neither_fruit_nor_goal(client, paper):
    del paper["goal"]
    body = refused(client.post("/plan", json=paper), 422, "invalid_request", ["body"])
    assert body["detail"][0]["type"] == "fruit_or_goal"


def test_unknown_field_is_refused(client, paper):
    paper["scene"]["spheres"][0]["raduis"] = 0.1
    body = refused(client.post("/plan", json=paper), 422, "invalid_request")
    assert body["detail"][0]["type"] == "extra_forbidden"


def test_malformed_json(client):
    body = refused(post_raw(client, '{"start": [0, 0'), 422, "invalid_request")
    assert body["detail"][0]["type"] == "json_invalid"


def test_zero_approach(client, tree):
    tree["fruit"]["approach"] = [0.0, 0.0, 0.0]
    refused(client.post("/plan", json=tree), 422, "invalid_geometry", ["body", "fruit"])


@pytest.mark.parametrize(
    "options, loc",
    [
        ({"max_step": 0.5}, ["body", "planner", "max_step"]),
        ({"method": "rrt"}, ["body", "planner", "method"]),
        ({"time_budget_ms": 0}, ["body", "planner", "time_budget_ms"]),
    ],
)
def test_planner_options_out_of_bounds(client, paper, options, loc):
    paper["planner"] = options
    reason = "invalid_request" if "method" in options else "invalid_settings"
    refused(client.post("/plan", json=paper), 422, reason, loc)


def test_time_budget_over_the_service_cap(client, paper):
    paper["planner"] = {"time_budget_ms": TEST_SETTINGS.max_time_budget_ms * 2}
    refused(client.post("/plan", json=paper), 422, "invalid_settings",
            ["body", "planner", "time_budget_ms"])


# -- caught by the core (in the worker) ----------------------------------------------------


def test_joint_outside_limits(client, paper):
    paper["goal"][2] = 3.0  # the elbow's limit is 2.827 rad
    refused(client.post("/plan", json=paper), 422, "joint_limits", ["body", "goal", 2])


def test_start_in_collision(client, paper):
    paper["scene"]["spheres"].append({"center": [0.526, -0.1355, 0.042], "radius": 0.05})
    refused(client.post("/plan", json=paper), 422, "start_in_collision", ["body", "start"])


def test_goal_in_collision(client, paper):
    paper["scene"]["spheres"].append({"center": [0.253, 0.167, 0.453], "radius": 0.05})
    refused(client.post("/plan", json=paper), 422, "goal_in_collision", ["body", "goal"])


def test_unreachable_fruit(client, tree):
    tree["fruit"]["position"] = [2.0, 0.0, 0.5]
    body = refused(client.post("/plan", json=tree), 422, "fruit_unreachable",
                   ["body", "fruit", "position"])
    assert "reach" in body["detail"][0]["msg"]


def test_fruit_reachable_only_in_collision(client, tree):
    tree["scene"]["spheres"].append({"center": [0.36, 0.02, 0.40], "radius": 0.06})
    refused(client.post("/plan", json=tree), 422, "goal_in_collision", ["body", "fruit", "position"])


# -- the body size limit --------------------------------------------------------------------


def test_body_over_the_size_limit(client, paper):
    padding = " " * (TEST_SETTINGS.max_body_bytes + 1)
    text = json.dumps(paper)[:-1] + padding + "}"
    body = refused(post_raw(client, text), 413, "body_too_large", ["body"])
    assert str(TEST_SETTINGS.max_body_bytes) in body["detail"][0]["msg"]


def test_chunked_body_over_the_size_limit(client):
    chunk = b" " * 65536

    def stream():
        for _ in range(TEST_SETTINGS.max_body_bytes // len(chunk) + 2):
            yield chunk

    response = client.post("/plan", content=stream(), headers={"content-type": "application/json"})
    refused(response, 413, "body_too_large")


def test_unknown_route_has_the_same_error_shape(client):
    refused(client.get("/nope"), 404, "not_found")
    refused(client.get("/plan"), 405, "method_not_allowed")
