"""Schema fuzzing: schemathesis generates requests from the service's own OpenAPI document,
valid ones and invalid ones, and sends them to the real server over loopback. Every answer
must be documented (status code, headers, body schema), never a 5xx, come within the time
limit, and a protected operation must refuse a request without the API key.

The schema is built in this process from the same settings as the server (schemathesis's
fixture-based loader does not work with this pytest) and a test checks that the server
serves exactly that document. Bounds: ``max_examples`` per operation and a wall-clock budget
past which the remaining examples send nothing; both scale with ``RELIABILITY_SCALE``.
"""

from __future__ import annotations

import time
from collections import Counter

import httpx
import pytest
import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.specs.openapi.checks import positive_data_acceptance

from app.api.main import create_app
from app.api.settings import ServiceSettings
from tests.reliability.conftest import AUTH, SCALE, SERVER_ENV, scaled

RESPONSE_TIMEOUT_S = 15.0
WALL_BUDGET_S = 40.0 * SCALE

SERVER_SETTINGS = ServiceSettings.model_validate(
    {name.removeprefix("CITRUS_").lower(): value for name, value in SERVER_ENV.items()}
)
OPENAPI = create_app(SERVER_SETTINGS).openapi()

schema = schemathesis.openapi.from_dict(OPENAPI)

_outcomes: Counter = Counter()
_started: list[float] = []


@pytest.fixture(scope="module", autouse=True)
def _report():
    yield
    total = sum(_outcomes.values())
    print(f"\nfuzz: {total} requests in {time.monotonic() - _started[0]:.1f} s" if _started else "")
    for (path, status, what), n in sorted(_outcomes.items()):
        print(f"  {path:8} {status} {what:24} {n}")


def test_the_server_serves_the_fuzzed_document(server):
    assert httpx.get(f"{server.url}/openapi.json").json() == OPENAPI
    operations = {(p, m) for p, ops in OPENAPI["paths"].items() for m in ops}
    assert {("/plan", "post"), ("/health", "get")} <= operations  # all of them are fuzzed


@schema.parametrize()
@settings(max_examples=scaled(150), deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
def test_every_documented_operation(case, server):
    if not _started:
        _started.append(time.monotonic())
    if time.monotonic() - _started[0] > WALL_BUDGET_S:
        return  # the wall-clock budget is spent: the remaining examples send nothing
    response = case.call_and_validate(
        base_url=server.url,
        headers=AUTH,
        timeout=RESPONSE_TIMEOUT_S,
        # A request valid by the schema may still be refused with a 422: the schema cannot
        # say where the joint limits are, what touches the scene, or what the arm can reach.
        excluded_checks=[positive_data_acceptance],
    )
    assert response.status_code < 500, response.text
    body = response.json()
    what = body.get("status") if response.status_code == 200 else body.get("reason")
    _outcomes[(case.operation.path, response.status_code, str(what))] += 1
