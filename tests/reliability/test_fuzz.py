"""Schema fuzzing: schemathesis generates requests from the service's own OpenAPI document,
valid ones and invalid ones, and sends them to the real server over loopback. Every answer
must be documented (status code, headers, body schema), never a 5xx, come within the time
limit, and a protected operation must refuse a request without the API key.

The schema is built in this process from the same settings as the server (schemathesis's
fixture-based loader does not work with this pytest) and a test checks that the server
serves exactly that document. Bounds: ``max_examples`` per operation and a wall-clock budget,
shared by the operations (each gets an equal part of what is left when it starts); both scale
with ``RELIABILITY_SCALE``. An operation whose
share runs out is reported as skipped, with the number of requests it sent: a short run is
visible, never counted as a pass. In CI
(``CI`` set) the examples are derandomised, so a red run is a change, not luck; elsewhere
every run explores new ones. What the fuzzer found is kept below as plain regression tests.
"""

from __future__ import annotations

import copy
import os
import time
from collections import Counter

import httpx
import pytest
import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.config import SchemathesisConfig
from schemathesis.specs.openapi.checks import positive_data_acceptance

from app.api.main import create_app
from app.api.settings import ServiceSettings
from app.models.examples import PAPER_TABLE6_EXAMPLE
from tests.reliability.conftest import AUTH, SCALE, SERVER_ENV, scaled

RESPONSE_TIMEOUT_S = 15.0
WALL_BUDGET_S = 40.0 * SCALE

SERVER_SETTINGS = ServiceSettings.model_validate(
    {name.removeprefix("CITRUS_").lower(): value for name, value in SERVER_ENV.items()}
)
OPENAPI = create_app(SERVER_SETTINGS).openapi()

# An invalid body refused as too large (413, before parsing) is refused all the same.
CONFIG = SchemathesisConfig.from_dict({"checks": {"negative_data_rejection": {
    "expected-statuses": [400, 401, 403, 404, 405, 406, 409, 413, 415, 422, 428, 429, "5XX"]}}})

schema = schemathesis.openapi.from_dict(OPENAPI, config=CONFIG)

_outcomes: Counter = Counter()
_deadlines: dict[str, float] = {}
_first: list[float] = []
_sent: Counter = Counter()
OPERATIONS = [(path, method) for path, ops in OPENAPI["paths"].items() for method in ops]


def _deadline(name: str) -> float:
    """When ``name`` must stop: it gets an equal share of what is left of the budget among
    the operations not started yet (a quick operation leaves its share to the others)."""
    if name not in _deadlines:
        now = time.monotonic()
        if not _first:
            _first.append(now)
        left = _first[0] + WALL_BUDGET_S - now
        _deadlines[name] = now + max(left, 0.0) / max(len(OPERATIONS) - len(_deadlines), 1)
    return _deadlines[name]


@pytest.fixture(scope="module", autouse=True)
def _report():
    yield
    total = sum(_outcomes.values())
    print(f"\nfuzz: {total} requests in {time.monotonic() - _first[0]:.1f} s" if _first else "")
    for (path, status, what), n in sorted(_outcomes.items()):
        print(f"  {path:8} {status} {what:24} {n}")


def test_the_server_serves_the_fuzzed_document(server):
    assert httpx.get(f"{server.url}/openapi.json").json() == OPENAPI
    operations = {(p, m) for p, ops in OPENAPI["paths"].items() for m in ops}
    assert {("/plan", "post"), ("/health", "get")} <= operations  # all of them are fuzzed


@schema.parametrize()
@settings(max_examples=scaled(150), deadline=None, derandomize=bool(os.environ.get("CI")),
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
def test_every_documented_operation(case, server):
    name = f"{case.operation.method.upper()} {case.operation.path}"
    if time.monotonic() > _deadline(name):
        pytest.skip(f"{name}: its share of the {WALL_BUDGET_S:.0f} s fuzzing budget is spent "
                    f"after {_sent[name]} requests (RELIABILITY_SCALE raises it)")
    _sent[name] += 1
    response = case.call_and_validate(
        base_url=server.url,
        headers=AUTH,
        timeout=RESPONSE_TIMEOUT_S,
        # A request valid by the schema may still be refused with a 422: the schema cannot
        # say where the joint limits are, what touches the scene, or what the arm can reach.
        excluded_checks=[positive_data_acceptance],
    )
    assert response.status_code < 500, response.text
    # /metrics answers Prometheus' text format; everything else JSON
    json_body = "json" in response.headers.get("content-type", "")
    body = response.json() if json_body else {}
    what = body.get("status", "ok") if response.status_code == 200 else body.get("reason")
    _outcomes[(case.operation.path, response.status_code, str(what))] += 1


# -- what the fuzzer found ------------------------------------------------------------------------


def _paper(**changes) -> dict:
    body = copy.deepcopy(PAPER_TABLE6_EXAMPLE)
    body.update(changes)
    return body


def _raw(server, content: bytes) -> httpx.Response:
    return httpx.post(f"{server.url}/plan", content=content, timeout=30,
                      headers={**AUTH, "Content-Type": "application/json"})


@pytest.mark.parametrize("body, loc, type_", [
    # pydantic's lax mode took false for 0 rad and "0.5" for 0.5 (strict_plan_body)
    (_paper(goal=[False, 0, 0, 0, 0, 0]), ["body", "goal", 0], "float_type"),
    (_paper(start=["0.5", 0, 0, 0, 0, 0]), ["body", "start", 0], "float_type"),
    (_paper(planner={"exact_finish": "true"}), ["body", "planner", "exact_finish"], "bool_type"),
    (_paper(planner={"max_iterations": 10.0}), ["body", "planner", "max_iterations"], "int_type"),
])
def test_no_type_is_coerced(server, body, loc, type_):
    response = httpx.post(f"{server.url}/plan", json=body, headers=AUTH, timeout=30)
    assert response.status_code == 422, response.text
    item = response.json()["detail"][0]
    assert (item["loc"], item["type"], item["reason"]) == (loc, type_, "invalid_request")


@pytest.mark.parametrize("content", [
    b"E\t\xffb",                                     # not UTF-8 (was an undocumented 400)
    b"[" * 100_000 + b"]" * 100_000,                  # nested past the recursion limit
    b'{"start": [' + b"9" * 5000 + b', 0, 0, 0, 0, 0]}',  # an integer of 5000 digits
])
def test_unparsable_bodies_are_malformed_json(server, content):
    response = _raw(server, content)
    assert response.status_code == 422, response.text
    item = response.json()["detail"][0]
    assert (item["type"], item["reason"]) == ("json_invalid", "invalid_request")


def test_dense_samples_are_bounded(server):
    # acceleration_scale 5e-324 made the motion last 1e161 s: sampling it was a 500, and
    # 1e-6 would have asked for 1.7 million samples (hundreds of MB of JSON); both now take
    # longer than a motion may (motion_too_slow), and a slow but allowed motion sampled too
    # finely is refused on sample_dt
    for scale in (5e-324, 1e-6):
        body = _paper(motion={"acceleration_scale": scale, "sample_dt": 0.001})
        response = httpx.post(f"{server.url}/v1/plan", json=body, headers=AUTH, timeout=30)
        assert response.status_code == 422, response.text
        item = response.json()["detail"][0]
        assert (item["loc"], item["reason"]) == (["body", "motion", "acceleration_scale"],
                                                 "motion_too_slow")
        assert response.json()["moveit_error_code"] == -2
    body = _paper(motion={"acceleration_scale": 0.01, "velocity_scale": 0.05,
                          "sample_dt": 0.001})
    response = httpx.post(f"{server.url}/v1/plan", json=body, headers=AUTH, timeout=30)
    assert response.status_code == 422, response.text
    item = response.json()["detail"][0]
    assert (item["loc"], item["reason"]) == (["body", "motion", "sample_dt"], "invalid_settings")


def test_a_tiny_motion_is_timed(server):
    # a motion of 0.01 rad or less had an infinite duration (one TOPP-RA grid interval, at rest
    # at both of its ends), which failed the response's own schema: a 500
    body = {"start": [0.0] * 6, "goal": [0.0, 0.0, 0.0, 0.01, 0.0, 0.0]}
    response = httpx.post(f"{server.url}/plan", json=body, headers=AUTH, timeout=30)
    assert response.status_code == 200, response.text
    assert response.json()["metrics"]["duration_s"] < 1.0


def test_a_tiny_approach_is_timed(server):
    # found by a release run: approach and retreat moves of 1e-38 m had infinite times (500)
    from app.models.examples import CYCLE_EXAMPLE

    body = copy.deepcopy(CYCLE_EXAMPLE)
    for fruit in body["fruits"]:
        fruit["approach_distance"] = 1e-38
    response = httpx.post(f"{server.url}/plan/cycle", json=body, headers=AUTH, timeout=60)
    assert response.status_code == 200, response.text
