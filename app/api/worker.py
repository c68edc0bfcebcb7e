"""What a worker process runs: load the robot once, warm the kernels, plan jobs.

Everything numeric of a request happens here, in a worker process (or in-process for
``citrus-planner plan`` without ``--url``): the job's validated request mapped onto the core
and its result back into plain JSON types, both by ``app.api.convert``.

This module imports ``app.api.jobs`` for the job types; ``jobs`` never imports it back (the
pool runs ``app.api.tasks``, which imports this module in the worker only).
"""

from __future__ import annotations

import os
import time
from types import SimpleNamespace

import numpy as np
import pydantic_core

from app.api import convert
from app.api.jobs import Answer, CycleJob, PlanJob
from app.core import clock
from app.core.collision.scene import Scene
from app.core.fruit import Fruit
from app.core.model.ik import picking_configuration
from app.core.model.robot import load_robot
from app.core.motion.pipeline import MotionOptions, plan_motion, time_path
from app.core.planning.planner import plan
from app.core.scenarios import paper_table6
from app.core.settings import apf_defaults, iapf_defaults
from app.core.defaults import CLAMP_TOL
from app.models import PlanRequest
from app.models.cycle import CycleRequest, CycleResponse
from app.models.examples import CYCLE_EXAMPLE, PAPER_TABLE6_EXAMPLE, SMALL_TREE_EXAMPLE


_WARMUP_FRUIT = (0.5, 0.02, 0.4)
"""A fruit the EC63 reaches horizontally (IK warm-up, in an empty scene)."""


def warm_motion(robot_name: str) -> None:
    """Call the motion's kernels once: a timed motion (the smoothing, TOPP-RA, the quintic's
    kernel and coal checks) in an empty scene, and a fruit's IK.

    On a fresh machine numba compiles them into its cache (about a third of the whole
    compile), in this process's one thread. ``initialize(motion_first=True)`` starts with
    them, so that of two processes warming up side by side (the pool's workers, the test
    suite and its helper) one compiles the planner's kernels while the other compiles these,
    and each then loads the other's half from the cache: measured 200 s alone, 130 s side by
    side. Where both compile the same kernel at once, nothing breaks: one more compile."""
    robot = load_robot(robot_name)
    case = paper_table6()
    path = np.array([case.start, 0.5 * (case.start + case.goal), case.goal])
    time_path(robot, Scene.empty(), path, MotionOptions())
    picking_configuration(robot, Scene.empty(), _WARMUP_FRUIT, start=case.start)


def initialize(robot_name: str, *, warmup: bool = True, motion_first: bool = False) -> dict:
    """Load the robot and (``warmup``) plan the paper's example and one fruit once, then the
    service's two examples (``examples/``) and its cycle example as requests; with
    ``motion_first``, ``warm_motion`` before all of it (a second worker's order on a fresh
    machine).

    The compiled kernels load (or, on a fresh machine, compile: minutes) on their first call;
    doing it here means no request pays for it. Returns what the worker reports as ready.
    """
    t0 = time.perf_counter()
    robot = load_robot(robot_name)
    if warmup:
        _warm.add(robot_name)
        if motion_first:
            warm_motion(robot_name)
        case = paper_table6()
        result = plan(robot, case.scene, case.start, case.goal, iapf_defaults())
        if not result.reached:
            raise RuntimeError(f"warm-up plan of {case.name} did not reach: {result.reason}")
        plan(robot, case.scene, case.start, case.goal, apf_defaults())
        if not motion_first:  # else warm_motion did
            picking_configuration(robot, Scene.empty(), _WARMUP_FRUIT, start=case.start)
        # the approach line, the smoothing and TOPP-RA: their first call costs ~0.5 s
        plan_motion(robot, Scene.empty(), case.start, fruit=Fruit(_WARMUP_FRUIT))
        # a request's whole path once, as the service runs it (issue 14: the first request
        # after ready paid for what only a request reaches): the conversion of a scene, the
        # timed motion among obstacles, a fruit's IK and approach, the answer's validation
        # and JSON
        for example in (PAPER_TABLE6_EXAMPLE, SMALL_TREE_EXAMPLE):
            plan_answer(PlanJob(robot=robot_name, request=PlanRequest.model_validate(example),
                                time_budget_s=10.0, clamp_tol=CLAMP_TOL, max_samples=10_000,
                                timeout_s=60.0, queue_timeout_s=1.0))
        # and a cycle's (issue 19): the release poses over the box (IK of the candidates per
        # fruit radius, cached), the waiting pose, the order by cost and the floors compile
        # or fill their caches on a cycle's first call, seconds on a fresh machine, which a
        # first cycle request would otherwise pay inside its budget
        cycle_answer(CycleJob(robot=robot_name, request=CycleRequest.model_validate(CYCLE_EXAMPLE),
                              time_budget_s=10.0, cycle_budget_s=60.0, clamp_tol=CLAMP_TOL,
                              max_samples=10_000, timeout_s=120.0, queue_timeout_s=1.0))
    return {
        "pid": os.getpid(),
        "robot": robot.name,
        "nq": robot.nq,
        "joint_names": list(robot.joint_names),
        "warmup_ms": (time.perf_counter() - t0) * 1e3,
    }


_warm: set[str] = set()
"""Robots this process has warmed up (``initialize``)."""


def _ready(robot_name: str) -> None:
    """Warm up once per process before a job's clock starts, so a budget never pays for
    loading kernels (a worker did it at start; ``citrus-planner plan`` in-process does it
    here, on its first job)."""
    if robot_name not in _warm:
        initialize(robot_name)


def plan_job(job: PlanJob) -> dict:
    """Plan one ``/plan`` job; returns the ``PlanResponse`` as plain JSON types.

    Raises the core's ``PlannerInputError`` subclasses for bad input (the service maps them
    to 422). The time budget is the job's from here (``app.core.clock``): the scene's
    conversion, IK and the planning loop all spend it, and planning stops where it ends.
    """
    _ready(job.robot)
    t0 = time.perf_counter()
    out = _plan_out(job)
    out["metrics"]["worker_time_ms"] = (time.perf_counter() - t0) * 1e3
    return out


def plan_answer(job: PlanJob) -> Answer:
    """``plan_job`` as the service sends it: serialised here, in the worker
    (``app.api.jobs.Answer`` says why), and with ``diagnostics`` only when asked for.

    The JSON is written from the plain types ``_plan_out`` builds, by pydantic's serialiser
    (``pydantic_core.to_json``: the same writer ``model_dump_json`` uses), not validated into
    a ``PlanResponse`` first: that validation built ~700 objects for a timed motion's points
    and cost ~1 ms of the paper scene's ~20, for an answer whose every field our own code
    writes. That the bytes are exactly a ``PlanResponse`` (nothing left out, added or of
    another type) is what ``tests/api/test_request_path.py`` checks on every kind of answer,
    and the contract suite on the served ones. ``worker_time_ms`` is the whole job up to the
    bytes less their writing (~0.4 ms for the paper scene)."""
    _ready(job.robot)
    t0 = time.perf_counter()
    out = _plan_out(job)
    worker_ms = (time.perf_counter() - t0) * 1e3
    out["metrics"]["worker_time_ms"] = worker_ms
    d = out.get("diagnostics")
    summary = SimpleNamespace(
        status=out["status"], reason=out["reason"],
        metrics=SimpleNamespace(planning_time_ms=out["metrics"]["planning_time_ms"],
                                worker_time_ms=worker_ms),
        # every stage time the metrics may read, also when the answer leaves them out
        diagnostics=None if d is None else SimpleNamespace(**{
            k: v for k, v in d.items() if isinstance(v, (int, float)) and not isinstance(v, bool)}),
    )
    if not job.request.wants_diagnostics:
        out = {**out, "diagnostics": None}
    return Answer(pydantic_core.to_json(out, inf_nan_mode="null"), summary)


def _plan_out(job: PlanJob) -> dict:
    """The job planned, its ``PlanResponse`` as plain JSON types without ``worker_time_ms``."""
    with clock.job(job.time_budget_s):
        robot = load_robot(job.robot)
        motion = convert.plan_request(robot, job.request, time_budget_s=job.time_budget_s,
                                      clamp_tol=job.clamp_tol, max_motion_s=job.max_motion_s)
    clock.check()  # a job cancelled meanwhile is not serialised for nobody
    return convert.plan_response(robot, motion, job.request, max_samples=job.max_samples,
                                 max_bytes=job.max_response_bytes)


def cycle_job(job: CycleJob) -> dict:
    """Plan one ``/plan/cycle`` job; returns the ``CycleResponse`` as plain JSON types.

    Each motion has ``job.time_budget_s``; the whole cycle has ``job.cycle_budget_s`` from
    here (``app.core.clock``): once it is spent, the motions left answer ``time_budget`` and
    the fruits left are skipped.
    """
    _ready(job.robot)
    t0 = time.perf_counter()
    out = _cycle_out(job)
    out["worker_time_ms"] = (time.perf_counter() - t0) * 1e3
    return out


def cycle_answer(job: CycleJob) -> Answer:
    """``cycle_job`` validated as a ``CycleResponse`` and serialised (as ``plan_answer``)."""
    _ready(job.robot)
    t0 = time.perf_counter()
    out = _cycle_out(job)
    out["worker_time_ms"] = 0.0  # a required field: the real figure is set once validated
    response = CycleResponse.model_validate(out)
    response.worker_time_ms = (time.perf_counter() - t0) * 1e3
    summary = SimpleNamespace(
        picked=list(response.picked), skipped=list(response.skipped),
        planning_time_ms=response.planning_time_ms, ik_time_ms=response.ik_time_ms,
        worker_time_ms=response.worker_time_ms)
    return Answer(response.model_dump_json().encode(), summary)


def _cycle_out(job: CycleJob) -> dict:
    """The cycle planned, its ``CycleResponse`` as plain JSON types without ``worker_time_ms``."""
    with clock.job(job.cycle_budget_s):
        robot = load_robot(job.robot)
        res = convert.plan_cycle_request(robot, job.request, time_budget_s=job.time_budget_s,
                                         clamp_tol=job.clamp_tol, max_motion_s=job.max_motion_s)
    clock.check()
    return convert.cycle_response(robot, res, job.request, max_samples=job.max_samples,
                                  max_bytes=job.max_response_bytes)
