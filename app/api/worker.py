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

from app.api import convert
from app.api.jobs import CycleJob, PlanJob
from app.core.collision.scene import Scene
from app.core.fruit import Fruit
from app.core.model.ik import picking_configuration
from app.core.model.robot import load_robot
from app.core.motion.pipeline import plan_motion
from app.core.planning.planner import plan
from app.core.scenarios import paper_table6
from app.core.settings import apf_defaults, iapf_defaults


_WARMUP_FRUIT = (0.5, 0.02, 0.4)
"""A fruit the EC63 reaches horizontally (IK warm-up, in an empty scene)."""


def initialize(robot_name: str, *, warmup: bool = True) -> dict:
    """Load the robot and (``warmup``) plan the paper's example and one fruit once.

    The compiled kernels load (or, on a fresh machine, compile: ~8 s) on their first call;
    doing it here means no request pays for it. Returns what the worker reports as ready.
    """
    t0 = time.perf_counter()
    robot = load_robot(robot_name)
    if warmup:
        case = paper_table6()
        result = plan(robot, case.scene, case.start, case.goal, iapf_defaults())
        if not result.reached:
            raise RuntimeError(f"warm-up plan of {case.name} did not reach: {result.reason}")
        plan(robot, case.scene, case.start, case.goal, apf_defaults())
        picking_configuration(robot, Scene.empty(), _WARMUP_FRUIT, start=case.start)
        # the approach line, the smoothing and TOPP-RA: their first call costs ~0.5 s
        plan_motion(robot, Scene.empty(), case.start, fruit=Fruit(_WARMUP_FRUIT))
    return {
        "pid": os.getpid(),
        "robot": robot.name,
        "nq": robot.nq,
        "joint_names": list(robot.joint_names),
        "warmup_ms": (time.perf_counter() - t0) * 1e3,
    }


def plan_job(job: PlanJob) -> dict:
    """Plan one ``/plan`` job; returns the ``PlanResponse`` as plain JSON types.

    Raises the core's ``PlannerInputError`` subclasses for bad input (the service maps them
    to 422). The time budget covers IK and the planning loop together.
    """
    t0 = time.perf_counter()
    robot = load_robot(job.robot)
    motion = convert.plan_request(robot, job.request, time_budget_s=job.time_budget_s,
                                  clamp_tol=job.clamp_tol, max_motion_s=job.max_motion_s)
    out = convert.plan_response(robot, motion, job.request, max_samples=job.max_samples,
                                max_bytes=job.max_response_bytes)
    out["metrics"]["worker_time_ms"] = (time.perf_counter() - t0) * 1e3
    return out


def cycle_job(job: CycleJob) -> dict:
    """Plan one ``/plan/cycle`` job; returns the ``CycleResponse`` as plain JSON types."""
    t0 = time.perf_counter()
    robot = load_robot(job.robot)
    res = convert.plan_cycle_request(robot, job.request, time_budget_s=job.time_budget_s,
                                     clamp_tol=job.clamp_tol, max_motion_s=job.max_motion_s)
    out = convert.cycle_response(robot, res, job.request, max_samples=job.max_samples,
                                 max_bytes=job.max_response_bytes)
    out["worker_time_ms"] = (time.perf_counter() - t0) * 1e3
    return out
