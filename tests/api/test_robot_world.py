"""The robot's own world over HTTP: boxes in the scene, environment entries merged by name,
clearance per kind, and every bad box or entry a 422 naming its field."""

from __future__ import annotations

import pytest

from tests.api.test_errors import refused


def test_a_crate_in_the_scene_is_avoided_and_reported_per_kind(client, paper):
    paper["scene"]["boxes"] = [{"center": [0.3, -0.45, 0.25], "half_extents": [0.1, 0.1, 0.1],
                                "quaternion": [0.0, 0.0, 0.3826834, 0.9238795]}]
    body = client.post("/plan", json=paper).json()
    assert body["status"] == "reached", body
    kinds = body["metrics"]["clearance_m"]
    assert set(kinds) == {"scene", "environment", "self"}
    assert all(v is None or v > 0.0 for v in kinds.values())


def test_a_start_inside_a_requested_box_names_it(client, paper):
    paper["environment"] = [{"name": "workbench", "type": "box", "center": [0.4, 0.0, 0.1],
                             "half_extents": [0.3, 0.3, 0.05]}]
    body = refused(client.post("/plan", json=paper), 422, "start_in_collision", ["body", "start"])
    assert "workbench" in body["detail"][0]["msg"]


def test_the_plane_goes_only_when_asked_and_then_the_field_takes_its_old_route(client, paper):
    with_plane = client.post("/plan", json=paper).json()
    paper["environment"] = [{"name": "mounting_plane", "enabled": False},
                            {"name": "vehicle_deck", "enabled": False}]
    paper["diagnostics"] = True
    without = client.post("/plan", json=paper).json()
    assert with_plane["status"] == without["status"] == "reached"
    assert with_plane["planner"] == "iapf+rrt_connect"  # the field's route under the plane is gone
    assert without["planner"] == "iapf" and without["diagnostics"]["iterations"] == 245


@pytest.mark.parametrize(
    "patch, loc, reason",
    [
        ({"scene": {"boxes": [{"center": [0, 0, 1], "half_extents": [0.1, 0.0, 0.1]}]}},
         ["body", "scene", "boxes", 0, "half_extents", 1], "out_of_range"),
        ({"scene": {"boxes": [{"center": [0, 0, 1], "half_extents": [0.1, 0.1, 0.1],
                               "quaternion": [0, 0, 0, 2]}]}},
         ["body", "scene", "boxes", 0, "quaternion"], None),
        ({"environment": [{"name": "crate", "type": "box", "center": [0, 0, 1],
                           "half_extents": [0.1, 0.1, 0.1], "quaternion": [0.1, 0, 0, 1]}]},
         ["body", "environment", 0, "quaternion"], None),
        ({"environment": [{"name": "crate"}]}, ["body", "environment", 0], None),
        ({"environment": [{"name": "mast", "type": "capsule", "a": [0, 0, 0], "b": [0, 0, 1],
                           "radius": 0.02, "exempt": ["no_such_link"]}]}, None, None),
    ],
)
def test_bad_boxes_and_entries_are_422_naming_the_field(client, paper, patch, loc, reason):
    for key, value in patch.items():
        if key == "scene":
            paper["scene"].update(value)
        else:
            paper[key] = value
    response = client.post("/plan", json=paper)
    assert response.status_code == 422, response.text
    detail = response.json()["detail"][0]
    if loc is not None:
        assert detail["loc"][:len(loc)] == loc, detail
    if reason is not None:
        assert response.json()["reason"] in (reason, "invalid_geometry", "invalid_request"), detail
