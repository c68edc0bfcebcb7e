"""The error contract under inputs a fuzzer or a careless client sends (issue 15, items 5, 8,
9, 10): strict types whatever the media type's case, JSON keys given twice, refusals that
amplify a body, messages in the unit of their field, the right reason for each setting. Over
HTTP against the session's real server, inputs of our own.
"""

from __future__ import annotations

import copy
import json

import httpx
import pytest

from app.models.examples import CYCLE_EXAMPLE
from tests.reliability.conftest import AUTH

JSON_TYPES = ["application/json", "Application/JSON", "APPLICATION/JSON; charset=UTF-8",
              "application/json;charset=utf-8", "application/problem+json",
              "Application/Vnd.Citrus+JSON"]


def _post(server, path: str, content: bytes, content_type: str = "application/json",
          **headers) -> httpx.Response:
    return httpx.post(f"{server.url}{path}", content=content, timeout=30,
                      headers={**AUTH, "Content-Type": content_type, **headers})


@pytest.mark.parametrize("content_type", JSON_TYPES)
@pytest.mark.parametrize("path", ["/plan", "/plan/cycle"])
def test_no_media_type_coerces_booleans_or_strings_into_joint_angles(server, path, content_type):
    """Media types are case-insensitive (RFC 9110 §8.3.1): under every spelling FastAPI parses
    the body as JSON, and the strict models must refuse ``"true"``, ``false`` and ``"0.5"`` as
    angles (the route's strict pass once ran only for a lower-case ``json``)."""
    start = [0.0, "true", False, "0.5", 0.0, 0.0]
    body = {"start": start, "goal": [0.0] * 6} if path == "/plan" else \
        {**copy.deepcopy(CYCLE_EXAMPLE), "start": start}
    response = _post(server, path, json.dumps(body).encode(), content_type)
    assert response.status_code == 422, response.text
    types = {(tuple(d["loc"]), d["type"]) for d in response.json()["detail"]}
    for i in (1, 2, 3):
        assert (("body", "start", i), "float_type") in types, types


@pytest.mark.parametrize("raw, loc", [
    (b'{"start": [0, 0, 0, 0, 0, 0], "goal": [0, 0, 0, 0, 0, 0], "start": [1, 1, 1, 1, 1, 1]}',
     ["body", "start"]),
    (b'{"start": [0, 0, 0, 0, 0, 0], "goal": [0, 0, 0, 0, 0, 0], "scene": {"spheres": ['
     b'{"center": [0.5, 0, 0.5], "radius": 0.1}, '
     b'{"center": [0.5, 0, 0.9], "radius": 0.05, "radius": 0.3}]}}',
     ["body", "scene", "spheres", 1, "radius"]),
    (b'{"start": [0, 0, 0, 0, 0, 0], "goal": [0, 0, 0, 0, 0, 0], '
     b'"planner": {"seed": 1, "Seed": 2, "seed": 3}}', ["body", "planner", "seed"]),
])
def test_a_key_given_twice_is_refused_naming_it(server, raw, loc):
    """``json.loads`` keeps the last of two equal keys; the service refuses the body instead
    of guessing which was meant (a different start or radius plans a different motion)."""
    rid = "dup-key-" + "-".join(map(str, loc[1:]))
    response = _post(server, "/plan", raw, "Application/JSON", **{"X-Request-ID": rid})
    assert response.status_code == 422, response.text
    body = response.json()
    (item,) = body["detail"]
    assert (item["loc"], item["type"], body["reason"]) == (loc, "duplicate_key", "invalid_request")
    assert repr(loc[-1]) in item["msg"]
    (line,) = server.lines_for(rid)
    assert (line["status"], line["reason"]) == (422, "invalid_request")


def test_equal_keys_in_different_objects_are_not_duplicates(server, paper):
    paper["scene"]["spheres"] = [{"center": [0.4, 0.1, 0.3], "radius": 0.12},
                                 {"center": [0.4, -0.1, 0.3], "radius": 0.12}]
    response = _post(server, "/plan", json.dumps(paper).encode())
    assert response.status_code == 200, response.text


def test_a_body_of_many_bad_values_gets_a_bounded_refusal(server):
    """A 100 kB body with a bad value in each of 8000 places was a 422 of 8000 items (issue
    15: 26 000 items, 3.85 MB from 254 kB); the first 20 are listed and ``omitted`` counts
    the rest."""
    spheres = [{"center": ["x", "y", "z"], "radius": "r"} for _ in range(2000)]
    raw = json.dumps({"start": [0.0] * 6, "goal": [0.0] * 6,
                      "scene": {"spheres": spheres}}).encode()
    response = _post(server, "/plan", raw)
    assert response.status_code == 422
    body = response.json()
    assert len(body["detail"]) == 20 and body["omitted"] == 4 * 2000 - 20
    assert len(response.content) < 10_000 < len(raw)
    assert body["detail"][0]["loc"] == ["body", "scene", "spheres", 0, "center", 0]


def test_a_few_bad_values_are_all_listed_without_a_count(server):
    response = _post(server, "/plan", b'{"start": [0, 0, "a", 0, 0, 0], "goal": [0, 0, 0, 0]}')
    body = response.json()
    assert response.status_code == 422 and len(body["detail"]) == 2 and "omitted" not in body


@pytest.mark.parametrize("planner, loc, unit", [
    ({"time_budget_ms": 5e-324}, ["body", "planner", "time_budget_ms"], " ms"),
    ({"goal_tolerance_deg": 5e-324}, ["body", "planner", "goal_tolerance_deg"], " deg"),
    ({"time_budget_ms": 499.0, "max_step": 0.05}, None, None),
])
def test_refusals_speak_in_the_unit_of_their_field(server, paper, planner, loc, unit):
    """A value the schema accepts but the core cannot use (it is 0 once converted to seconds
    or radians) is refused in the request's unit, not the core's."""
    paper["planner"] = planner
    response = _post(server, "/plan", json.dumps(paper).encode())
    if loc is None:
        assert response.status_code == 200
        return
    assert response.status_code == 422, response.text
    (item,) = response.json()["detail"]
    assert item["loc"] == loc and item["reason"] == "invalid_settings"
    assert item["msg"].count(unit) == 2, item["msg"]  # the bounds and the value


def test_a_budget_over_the_services_cap_is_refused_in_ms(server, paper):
    paper["planner"] = {"time_budget_ms": 750.0}
    response = _post(server, "/plan", json.dumps(paper).encode())
    (item,) = response.json()["detail"]
    assert response.status_code == 422 and item["loc"] == ["body", "planner", "time_budget_ms"]
    assert item["msg"] == "must be at most 500 ms on this service, got 750 ms"


@pytest.mark.parametrize("motion", [{"velocity_scale": 2.0}, {"acceleration_scale": 0.0},
                                    {"sample_dt": 0.0001}])
def test_out_of_range_motion_options_are_invalid_settings(server, paper, motion):
    paper["motion"] = motion
    response = _post(server, "/plan", json.dumps(paper).encode())
    assert response.status_code == 422
    body = response.json()
    assert body["reason"] == "invalid_settings", body
    assert body["detail"][0]["loc"][:2] == ["body", "motion"]


def test_presets_get_the_clamp_tolerance_and_their_refusal_says_so(server):
    """A preset a hair outside a limit (encoder noise, under CITRUS_CLAMP_TOL_RAD) is clamped
    like a start; one beyond it is refused with the tolerance in the message."""
    from app.core.model.robot import load_robot

    upper = float(load_robot().upper[1])
    body = copy.deepcopy(CYCLE_EXAMPLE)
    body["fruits"] = body["fruits"][:1]
    body["presets"] = {"initial": [0.0, upper + 5e-7, 0.0, 0.0, 0.0, 0.0]}
    response = _post(server, "/plan/cycle", json.dumps(body).encode())
    assert response.status_code != 422 or response.json()["reason"] != "joint_limits", response.text
    body["presets"]["initial"][1] = upper + 1e-3
    response = _post(server, "/plan/cycle", json.dumps(body).encode())
    assert response.status_code == 422
    (item,) = response.json()["detail"]
    assert item["reason"] == "joint_limits" and item["loc"] == ["body", "presets", "initial", 1]
    assert "1e-06 rad is clamped" in item["msg"], item["msg"]


def test_a_cycle_budget_over_the_cap_is_refused_at_once(server):
    body = {**copy.deepcopy(CYCLE_EXAMPLE), "total_time_budget_ms": 1e6}
    response = _post(server, "/plan/cycle", json.dumps(body).encode())
    assert response.status_code == 422  # the schema's bound (600 s)
    body["total_time_budget_ms"] = 45_000.0  # over the service's cap (30 s)
    response = _post(server, "/plan/cycle", json.dumps(body).encode())
    assert response.status_code == 422
    (item,) = response.json()["detail"]
    assert (item["loc"], item["reason"]) == (["body", "total_time_budget_ms"], "invalid_settings")
    assert "at most 30000 ms" in item["msg"]
    assert server.lines_for(response.headers["X-Request-ID"])[0].get("worker_time_ms") is None
