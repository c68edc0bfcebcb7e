"""GET /health, the OpenAPI document and the schemas' agreement with the core."""

from __future__ import annotations

import dataclasses
import json
import typing
from pathlib import Path

import app
from app.core import result
from app.core.collision import scene
from app.core.model import ik
from app.core.model.robot import load_robot
from app.models import PlanMetrics, PlanRequest, PlanResponse, common, plan
from app.models.examples import PAPER_TABLE6_EXAMPLE, SMALL_TREE_EXAMPLE

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def test_health_reports_a_warm_pool(client):
    response = client.get("/health")
    assert response.status_code == 200
    body = response.json()
    assert body["status"] == "ok"
    assert body["version"] == app.__version__
    assert body["robot"] == "ec63m" and body["robot_loaded"] is True
    assert body["workers"] == body["workers_alive"] == 1
    assert body["queue_depth"] == 0 and body["in_flight"] == 0 and body["capacity"] == 1


def test_docs_and_openapi_show_a_working_example(client):
    assert client.get("/docs").status_code == 200
    spec = client.get("/openapi.json").json()
    schema = spec["components"]["schemas"]["PlanRequest"]
    assert schema["examples"][0] == json.loads(json.dumps(PAPER_TABLE6_EXAMPLE))
    assert schema["additionalProperties"] is False
    examples = spec["paths"]["/plan"]["post"]["requestBody"]["content"]["application/json"]["examples"]
    assert set(examples) == {"paper_table6", "small_tree"}
    for item in examples.values():
        PlanRequest.model_validate(item["value"])
    start = spec["components"]["schemas"]["PlanRequest"]["properties"]["start"]
    assert start["minItems"] == start["maxItems"] == 6


def test_example_files_are_the_documented_examples():
    assert json.loads((EXAMPLES / "paper_table6.json").read_text()) == json.loads(
        json.dumps(PAPER_TABLE6_EXAMPLE))
    assert json.loads((EXAMPLES / "small_tree.json").read_text()) == json.loads(
        json.dumps(SMALL_TREE_EXAMPLE))


def test_schema_bounds_agree_with_the_core():
    assert plan.MAX_PRIMITIVES == scene.MAX_PRIMITIVES
    assert common.MAX_COORDINATE == scene.MAX_COORDINATE
    assert plan.DEFAULT_FRUIT_RADIUS == ik.DEFAULT_FRUIT_RADIUS
    assert common.NQ == load_robot().nq
    reasons = set(typing.get_args(typing.get_args(PlanResponse.model_fields["reason"].annotation)[0]))
    assert reasons == {r.value for r in result.Reason}
    # the response's metrics are the executed motion's (SERVICE_METRICS); the core's own
    # figures of the planner are the diagnostics', none of them lost on the way
    assert set(PlanMetrics.model_fields) == set(plan.SERVICE_METRICS)
    core_metrics = {f.name for f in dataclasses.fields(result.PlanMetrics)}
    said = set(plan.PlanDiagnostics.model_fields) | set(PlanMetrics.model_fields)
    derived = {"joint_error_deg", "total_error_deg", "field_total_error_deg"}  # goal_error_deg
    assert core_metrics - said == derived
