"""The request path's overhead (issue 14): no dependency makes a thread hop, the app installs
no dependency override, and the worker's validated, serialised answer is the one the route
would have built from the plain answer."""

from __future__ import annotations

import inspect
import math

import numpy as np
import pytest

from app.api import convert
from app.api.main import create_app
from app.api import routes
from app.api.routes import API_PREFIX
from tests.api import hooks
from tests.api.conftest import TEST_SETTINGS

TIMES = ("planning_time_ms", "worker_time_ms")
"""The figures of an answer that differ from run to run."""


def _calls(dependant):
    for sub in dependant.dependencies:
        yield sub.call
        yield from _calls(sub)


@pytest.mark.parametrize("route", routes.router.routes + routes.health_router.routes,
                         ids=lambda r: r.path)
def test_every_dependency_of_the_planning_routes_is_async(route):
    """FastAPI runs a plain ``def`` dependency in its thread pool: a thread hop per request."""
    calls = list(_calls(route.dependant))
    assert calls, "the route's dependencies were not found"
    sync = [c.__name__ for c in calls if not inspect.iscoroutinefunction(c)]
    assert sync == []


def test_the_app_keeps_its_settings_without_a_dependency_override():
    """While ``dependency_overrides`` is not empty FastAPI rebuilds every dependency of a route
    from its signature on every request."""
    app = create_app(TEST_SETTINGS)
    assert app.dependency_overrides == {}
    assert app.state.settings is TEST_SETTINGS


def _without_times(body: dict) -> dict:
    body = dict(body, metrics={k: v for k, v in body["metrics"].items() if k not in TIMES})
    return body


@pytest.mark.parametrize("diagnostics", [False, True])
def test_the_workers_answer_is_the_one_the_route_builds_from_the_plain_answer(
        client, use_job, paper, diagnostics):
    if diagnostics:
        paper["diagnostics"] = True
    served = client.post(f"{API_PREFIX}/plan", json=paper)
    use_job(hooks.plain_plan_job)
    plain = client.post(f"{API_PREFIX}/plan", json=paper)
    assert served.status_code == plain.status_code == 200
    a, b = served.json(), plain.json()
    assert all(a["metrics"][k] > 0 for k in TIMES)
    if diagnostics:
        assert a["diagnostics"] is not None and b["diagnostics"] is not None
        # the stage times differ run to run; which figures are given does not
        assert a["diagnostics"].keys() == b["diagnostics"].keys()
        a.pop("diagnostics"), b.pop("diagnostics")
    else:
        assert a["diagnostics"] is None and b["diagnostics"] is None
    assert _without_times(a) == _without_times(b)
    assert served.headers["content-type"] == plain.headers["content-type"] == "application/json"


def test_the_worker_time_covers_the_job():
    """``worker_time_ms`` of the worker's answer: at least the core's planning time."""
    from app.api.jobs import job_from_request
    from app.api.worker import plan_answer
    from app.models import PlanRequest
    from app.models.examples import PAPER_TABLE6_EXAMPLE
    import json

    answer = plan_answer(job_from_request(PlanRequest.model_validate(PAPER_TABLE6_EXAMPLE),
                                          TEST_SETTINGS))
    body = json.loads(answer.content)
    assert body["diagnostics"] is None  # not asked for: left out of the bytes...
    assert answer.summary.diagnostics.loop_time_ms > 0  # ...but there for the metrics
    m = body["metrics"]
    assert m["worker_time_ms"] == answer.summary.metrics.worker_time_ms
    assert m["worker_time_ms"] >= m["planning_time_ms"] > 0
    assert (answer.summary.status, answer.summary.reason) == (body["status"], body["reason"])


def test_the_answer_is_exactly_its_validated_response():
    """The worker writes the answer's JSON from plain types, unvalidated (``plan_answer``):
    the bytes must be exactly a ``PlanResponse``, every field there, none added, each of its
    type, on every kind of answer: a goal, a fruit (approach and retreat), diagnostics and
    samples asked for, and one that is not reached."""
    import copy
    import json

    from app.api.jobs import job_from_request
    from app.api.worker import plan_answer
    from app.models import PlanRequest, PlanResponse
    from app.models.examples import PAPER_TABLE6_EXAMPLE, SMALL_TREE_EXAMPLE

    with_diagnostics = copy.deepcopy(PAPER_TABLE6_EXAMPLE)
    with_diagnostics["diagnostics"] = True
    sampled = copy.deepcopy(SMALL_TREE_EXAMPLE)
    sampled["motion"] = {"sample_dt": 0.05}
    short = copy.deepcopy(PAPER_TABLE6_EXAMPLE)
    short["planner"] = {"time_budget_ms": 0.5}  # spent before the field is through
    statuses = set()
    for payload in (PAPER_TABLE6_EXAMPLE, with_diagnostics, SMALL_TREE_EXAMPLE, sampled, short):
        request = PlanRequest.model_validate(payload)
        body = json.loads(plan_answer(job_from_request(request, TEST_SETTINGS)).content)
        assert body == PlanResponse.model_validate(body).model_dump(mode="json")
        assert (body["diagnostics"] is not None) == request.wants_diagnostics
        statuses.add(body["status"])
    assert statuses == {"reached", "not_reached"}


def _reference_json_safe(value):
    """The element-wise walk (the definition)."""
    if isinstance(value, dict):
        return {k: _reference_json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_reference_json_safe(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _random_value(rng, depth=0):
    atoms = [lambda: float(rng.normal()), lambda: math.inf, lambda: -math.inf,
             lambda: math.nan, lambda: 1e308, lambda: -1e308, lambda: int(rng.integers(-5, 5)),
             lambda: bool(rng.integers(2)), lambda: None, lambda: "x", lambda: np.float64(0.5),
             lambda: 5e-324]
    kind = rng.integers(4) if depth < 4 else 0
    if kind == 0:
        return atoms[rng.integers(len(atoms))]()
    n = int(rng.integers(0, 7))
    if kind == 1:  # a list of floats, sometimes with one odd element
        items = [float(x) for x in rng.normal(size=n)]
        if n and rng.random() < 0.5:
            items[rng.integers(n)] = atoms[rng.integers(len(atoms))]()
        return items if rng.random() < 0.8 else tuple(items)
    if kind == 2:
        return [_random_value(rng, depth + 1) for _ in range(n)]
    return {f"k{i}": _random_value(rng, depth + 1) for i in range(n)}


def test_json_safe_matches_the_element_wise_walk():
    rng = np.random.default_rng(14)
    for _ in range(3000):
        value = _random_value(rng)
        got, want = convert.json_safe(value), _reference_json_safe(value)
        assert got == want and type(got) is type(want), value
    assert convert.json_safe([1e308, 1e308, math.inf]) == [1e308, 1e308, None]  # overflow
    assert convert.json_safe([math.inf, -math.inf]) == [None, None]
    assert convert.json_safe((1.0, 2.0)) == [1.0, 2.0]


def test_arrays_checked_finite_once_are_what_the_walk_gives():
    # _plain marks a finite 2-d array's rows for json_safe to pass over; a non-finite one is
    # walked (None for inf and NaN), and what comes out is plain lists either way
    for a in (np.array([[1.0, 2.0], [3.0, 4.0]]), np.array([[1.0, math.inf], [math.nan, 4.0]]),
              np.zeros((0, 6)), np.arange(6.0)):
        got = convert.json_safe({"w": convert._plain(a)})
        want = _reference_json_safe({"w": a.tolist()})
        assert got == want and type(got["w"]) is list
        assert all(type(row) is list for row in got["w"] if isinstance(row, list))
