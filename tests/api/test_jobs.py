"""The job layer: what a route hands to the pool, its timeouts, the service's limits, and the
web process staying free of the numerical core."""

from __future__ import annotations

import ast
import copy
import math
import pickle
import subprocess
import sys

import pytest

from app.api.jobs import cycle_job_from_request, job_from_request
from app.api.settings import ServiceSettings
from app.core.errors import SettingsError, ShapeError
from app.core.settings import LoopSettings, iapf_defaults
from app.models import PlannerOptions, PlanRequest
from app.models.cycle import CycleRequest
from app.models.examples import CYCLE_EXAMPLE, PAPER_TABLE6_EXAMPLE, SMALL_TREE_EXAMPLE
from app.models.plan import Fruit

SETTINGS = ServiceSettings(time_budget_ms=400.0, max_time_budget_ms=2000.0,
                           timeout_margin_ms=1500.0, queue_timeout_ms=3000.0,
                           cycle_fruit_extra_ms=700.0, max_fruits=4)


def _cycle(n: int, budget_ms: float | None = None) -> CycleRequest:
    body = copy.deepcopy(CYCLE_EXAMPLE)
    body["fruits"] = (body["fruits"] * n)[:n]
    if budget_ms is not None:
        body["planner"] = {"time_budget_ms": budget_ms}
    return CycleRequest.model_validate(body)


def test_a_plans_hard_timeout_is_its_budget_plus_the_margin():
    job = job_from_request(PlanRequest.model_validate(PAPER_TABLE6_EXAMPLE), SETTINGS)
    assert job.time_budget_s == pytest.approx(0.4)  # the service's default budget
    assert job.timeout_s == pytest.approx(0.4 + 1.5)
    assert job.queue_timeout_s == pytest.approx(3.0)


def test_a_cycles_hard_timeout_follows_from_its_total_budget():
    """Issue 15: it was 3 x fruits x the motion budget (up to 10 minutes); now the cycle's
    total budget (the request's, else the service's default), the extra of the fruit in
    progress when it runs out, and the margin, whatever the number of fruits."""
    one, three = (cycle_job_from_request(_cycle(n, 300.0), SETTINGS) for n in (1, 3))
    for job in (one, three):
        assert job.time_budget_s == pytest.approx(0.3)  # per motion
        assert job.cycle_budget_s == pytest.approx(SETTINGS.cycle_time_budget_ms / 1000.0)
        assert job.timeout_s == pytest.approx(job.cycle_budget_s + 0.7 + 1.5)
    body = _cycle(3, 300.0).model_dump(exclude_none=True)
    asked = cycle_job_from_request(
        CycleRequest.model_validate({**body, "total_time_budget_ms": 2500.0}), SETTINGS)
    assert asked.cycle_budget_s == pytest.approx(2.5)
    assert asked.timeout_s == pytest.approx(2.5 + 0.7 + 1.5)


def test_a_cycle_budget_past_the_services_cap_is_refused_in_ms():
    body = {**_cycle(1).model_dump(exclude_none=True),
            "total_time_budget_ms": SETTINGS.max_cycle_time_budget_ms + 1}
    with pytest.raises(SettingsError) as exc:
        cycle_job_from_request(CycleRequest.model_validate(body), SETTINGS)
    assert exc.value.field == "total_time_budget_ms"
    assert f"at most {SETTINGS.max_cycle_time_budget_ms:g} ms" in exc.value.message


def test_a_budget_past_the_services_cap_is_refused_before_the_pool():
    body = {**PAPER_TABLE6_EXAMPLE, "planner": {"time_budget_ms": 2500.0}}
    with pytest.raises(SettingsError) as exc:
        job_from_request(PlanRequest.model_validate(body), SETTINGS)
    assert exc.value.field == "time_budget_ms"


def test_more_fruits_than_the_service_allows_are_refused_naming_fruits():
    cycle_job_from_request(_cycle(4), SETTINGS)
    with pytest.raises(ShapeError) as exc:
        cycle_job_from_request(_cycle(5), SETTINGS)
    assert exc.value.field == "fruits"


def test_a_job_survives_the_trip_to_a_worker():
    job = cycle_job_from_request(_cycle(2, 300.0), SETTINGS)
    back = pickle.loads(pickle.dumps(job))
    assert back == job and back.request.fruits[1].position == job.request.fruits[1].position


@pytest.mark.parametrize("body", [PAPER_TABLE6_EXAMPLE, SMALL_TREE_EXAMPLE, {
    **SMALL_TREE_EXAMPLE,
    "scene": {**SMALL_TREE_EXAMPLE["scene"], "boxes": [
        {"center": [0.5, 0.2, 0.1], "half_extents": [0.1, 0.1, 0.1],
         "quaternion": [0.0, 0.0, 0.3826834, 0.9238795]}]},
    "environment": [{"name": "camera_mast", "type": "capsule", "a": [-0.25, 0.4, 0.0],
                     "b": [-0.25, 0.4, 0.9], "radius": 0.03},
                    {"name": "control_cabinet", "enabled": False}],
    "planner": {"method": "apf", "seed": 7, "time_budget_ms": 250.0, "fallback": False},
    "diagnostics": True,
    "motion": {"velocity_scale": 0.5, "timing": True, "sample_dt": 0.01},
}], ids=["paper", "small_tree", "everything"])
def test_a_plan_job_crosses_as_plain_types_and_arrives_the_same(body):
    """The request's models are not pickled one by one (``_Job.__reduce__``): only the job's
    and the request's classes are named in the bytes, and the worker's copy equals the web
    process's, value for value."""
    job = job_from_request(PlanRequest.model_validate(copy.deepcopy(body)), SETTINGS)
    data = pickle.dumps(job, protocol=pickle.HIGHEST_PROTOCOL)
    for nested in (b"SceneSpec", b"Sphere", b"Segment", b"Fruit", b"PlannerOptions",
                   b"MotionSpec", b"EnvironmentEntry", b"Box"):
        assert nested not in data
    back = pickle.loads(data)
    assert type(back) is type(job) and back == job
    assert back.request.model_dump() == job.request.model_dump()
    assert back.request.model_dump_json() == job.request.model_dump_json()


def test_the_web_process_imports_neither_the_worker_nor_the_numerics():
    """``app.api.main`` and the job layer stay light: the worker (and numpy, numba,
    Pinocchio) load only in the worker processes; ``jobs`` does not import ``worker`` even
    lazily (the cycle issue 11 removed)."""
    code = (
        "import sys, app.api.main, app.api.jobs, app.api.tasks\n"
        "heavy = [m for m in ('app.api.worker', 'app.api.convert', 'numpy', 'numba', 'pinocchio')"
        " if m in sys.modules]\n"
        "assert not heavy, heavy\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)
    tree = ast.parse(open(sys.modules["app.api.jobs"].__file__, encoding="utf-8").read())
    imported = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    imported |= {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    assert not {"app.api.worker", "app.api.tasks", "app.api.convert"} & imported


def test_schema_descriptions_state_the_cores_defaults():
    """The descriptions are built from ``app.core.defaults``, which the core's settings use:
    each states the default the planner actually applies."""
    loop, fields = LoopSettings(), PlannerOptions.model_fields
    assert f"(default {loop.max_iterations})" in fields["max_iterations"].description
    assert f"(default {loop.max_step:g})" in fields["max_step"].description
    assert f"(default {math.degrees(loop.goal_tolerance):g})" in \
        fields["goal_tolerance_deg"].description
    assert f"(default {loop.safety_margin:g})" in fields["safety_margin"].description
    assert f"(default {iapf_defaults().iapf.d_0:g})" in fields["d_0"].description
    assert f"(default {loop.seed})" in fields["seed"].description
    from app.core.motion.pipeline import MotionOptions
    assert Fruit.model_fields["approach_distance"].default == MotionOptions().approach_distance
