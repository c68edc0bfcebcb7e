"""The OpenAPI document's response examples: real answers of the service, stored as data.

    python -m app.api.openapi_examples          # plan them again and rewrite the file
    python -m app.api.openapi_examples --check  # exit 1 when the stored ones are stale

Each example is what the worker answers for one of the ready requests (``app.models.examples``)
or a refusal the service gives for a small variation of it, planned in this process the way a
worker plans it. Trajectories are abridged to their first three and last two points (a real
one has a point every 13 ms or less), and so are ``waypoints``: the example's ``summary`` says
so. The web process only reads the stored file (``EXAMPLES_FILE``), never the numerical core.
"""

from __future__ import annotations

import copy
import json
import math
import sys
from pathlib import Path

EXAMPLES_FILE = Path(__file__).resolve().parent / "static" / "examples" / "responses.json"
"""Where the examples live (package data)."""

_VOLATILE = ("_time_ms",)  # wall times differ from run to run


def load() -> dict:
    """The stored examples: ``{"plan": {name: example}, "cycle": {...}, "errors": {...}}``,
    each example ``{"summary": ..., "value": ...}`` as OpenAPI wants it."""
    return json.loads(EXAMPLES_FILE.read_text(encoding="utf-8"))


def restore_nulls(schema: dict) -> None:
    """Put the stored examples back into a generated OpenAPI document as they are: FastAPI
    writes the document with ``exclude_none``, which drops every ``null`` of an example (a
    reached plan's ``reason``, an unmeasured figure) and so would show answers the service never
    gives."""
    stored = load()
    for path, item in schema.get("paths", {}).items():
        op = item.get("post")
        if op is None or not path.endswith(("/plan", "/plan/cycle")):
            continue
        kind = "cycle" if path.endswith("/cycle") else "plan"
        for status, examples in (("200", stored[kind]), ("422", stored["errors"])):
            content = op.get("responses", {}).get(status, {}).get("content", {})
            if "application/json" in content:
                content["application/json"]["examples"] = examples


def _abridge(body):
    if isinstance(body, dict):
        out = {}
        for k, v in body.items():
            if k == "points" and isinstance(v, list) and len(v) > 5:
                out[k] = v[:3] + v[-2:]
            elif k == "waypoints" and isinstance(v, list) and len(v) > 5:
                out[k] = v[:3] + v[-2:]
            else:
                out[k] = _abridge(v)
        return out
    if isinstance(body, list):
        return [_abridge(v) for v in body]
    if isinstance(body, float):
        return round(body, 6)
    return body


def generate() -> dict:
    """Plan every example now (the numerical core: call it in a worker-like process)."""
    from pydantic import ValidationError

    from app.api.errors import core_error_body, validation_error_body
    from app.api.jobs import cycle_job_from_request, job_from_request
    from app.api.settings import ServiceSettings
    from app.api.worker import cycle_job, plan_job
    from app.core.errors import PlannerInputError
    from app.models import PlanRequest
    from app.models.cycle import CycleRequest
    from app.models.examples import CYCLE_EXAMPLE, PAPER_TABLE6_EXAMPLE, SMALL_TREE_EXAMPLE

    settings = ServiceSettings()

    def plan(body: dict) -> dict:
        request = PlanRequest.model_validate(body)
        out = plan_job(job_from_request(request, settings))
        if not request.wants_diagnostics:
            out["diagnostics"] = None
        return out

    def refused(body: dict) -> dict:
        try:
            request = PlanRequest.model_validate(body)
        except ValidationError as exc:
            return validation_error_body(exc, prefix=("body",))
        try:
            plan_job(job_from_request(request, settings))
        except PlannerInputError as exc:
            return core_error_body(exc)
        raise AssertionError(f"{body} was not refused")

    abridged = " (trajectory points and waypoints abridged to the first three and last two)"
    short = copy.deepcopy(PAPER_TABLE6_EXAMPLE)
    short["planner"] = {"max_iterations": 10, "fallback": False}
    limits = copy.deepcopy(PAPER_TABLE6_EXAMPLE)
    limits["start"] = [0.0, 0.0, 9.0, 0.0, 0.0, 0.0]
    blocked = copy.deepcopy(PAPER_TABLE6_EXAMPLE)
    blocked["scene"]["spheres"].append({"center": [0.5, -0.13, 0.05], "radius": 0.05})  # on the
    # gripper at the start (all zeros: the tool at (0.526, -0.136, 0.042) m)
    cycle_request = CycleRequest.model_validate(CYCLE_EXAMPLE)
    cycle = cycle_job(cycle_job_from_request(cycle_request, settings))
    return {
        "plan": {
            "paper_table6": {"summary": "Reached: the paper's EC63M scene" + abridged,
                             "value": _abridge(plan(PAPER_TABLE6_EXAMPLE))},
            "small_tree": {"summary": "Reached: a fruit, its straight approach and the retreat"
                           + abridged, "value": _abridge(plan(SMALL_TREE_EXAMPLE))},
            "not_reached": {"summary": "Not reached: the field alone, stopped after 10 "
                            "iterations (a 200: an outcome, not an error)",
                            "value": _abridge(plan(short))},
        },
        "cycle": {
            "citrus_tree": {"summary": "The example tree's three fruits, every step in order"
                            + abridged, "value": _abridge(cycle)},
        },
        "errors": {
            "joint_limits": {"summary": "A start outside a joint limit",
                             "value": refused(limits)},
            "start_in_collision": {"summary": "A start that touches the scene",
                                   "value": refused(blocked)},
        },
    }


def _stable(body):
    if isinstance(body, dict):
        return {k: _stable(v) for k, v in body.items() if not k.endswith(_VOLATILE)}
    if isinstance(body, list):
        return [_stable(v) for v in body]
    if isinstance(body, float):
        return round(body, 3) if math.isfinite(body) else body
    return body


def main(argv: list[str]) -> int:
    fresh = generate()
    if "--check" in argv:
        stale = _stable(fresh) != _stable(load())
        print("stale: run python -m app.api.openapi_examples" if stale else "up to date")
        return int(stale)
    EXAMPLES_FILE.write_text(json.dumps(fresh, indent=1) + "\n", encoding="utf-8")
    print(f"wrote {EXAMPLES_FILE}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
