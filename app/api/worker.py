"""What a worker process runs: load the robot once, warm the kernels, plan jobs.

Everything numeric of a request happens here, in a worker process (or in-process for
``citrus-planner plan`` without ``--url``): the scene compiled from the job's rows, the
picking configuration by IK, the plan, and the result turned into plain JSON types.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time

import numpy as np

from app.api.jobs import PlanJob
from app.core.ik import picking_configuration
from app.core.planner import plan
from app.core.robot import load_robot
from app.core.scenarios import paper_table6
from app.core.scene import Scene
from app.core.settings import PlannerSettings, apf_defaults, iapf_defaults, with_overrides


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
    return {
        "pid": os.getpid(),
        "robot": robot.name,
        "nq": robot.nq,
        "joint_names": list(robot.joint_names),
        "warmup_ms": (time.perf_counter() - t0) * 1e3,
    }


def planner_settings(job: PlanJob, time_budget_s: float) -> PlannerSettings:
    """The core's settings for a job: the method's defaults with the job's overrides."""
    base = apf_defaults() if job.method == "apf" else iapf_defaults()
    groups: dict = {"time_budget_s": time_budget_s, **job.top}
    if job.loop:
        groups["loop"] = job.loop
    if job.field_overrides:
        groups[job.method] = job.field_overrides
    return with_overrides(base, **groups)


def plan_job(job: PlanJob) -> dict:
    """Plan one job; returns the ``PlanResponse`` as plain JSON types.

    Raises the core's ``PlannerInputError`` subclasses for bad input (the service maps them
    to 422). The time budget covers IK and the planning loop together.
    """
    t0 = time.perf_counter()
    robot = load_robot(job.robot)
    scene = Scene.from_primitives(job.spheres, job.segments)
    start = robot.check_configuration(job.start, "start", clamp_tol=job.clamp_tol)
    planner_settings(job, job.time_budget_s)  # refuse bad settings before any IK work
    picking = None
    if job.fruit is not None:
        t_ik = time.perf_counter()
        solution = picking_configuration(
            robot,
            scene,
            job.fruit.position,
            job.fruit.approach,
            start=start,
            fruit_radius=job.fruit.radius,
            seed=job.seed or 0,
        )
        goal = solution.goal
        picking = {
            "chosen": int(solution.chosen),
            "solutions": int(len(solution.configurations)),
            "collision_free": int(np.count_nonzero(solution.collision_free)),
            "configurations": solution.configurations.tolist(),
            "fruit_radius": float(job.fruit.radius),
            "ik_time_ms": (time.perf_counter() - t_ik) * 1e3,
        }
    else:
        goal = job.goal
    remaining = max(job.time_budget_s - (time.perf_counter() - t0), 1e-3)
    result = plan(robot, scene, start, goal, planner_settings(job, remaining),
                  clamp_tol=job.clamp_tol)
    metrics = _json_safe(dataclasses.asdict(result.metrics))
    metrics["worker_time_ms"] = (time.perf_counter() - t0) * 1e3
    return {
        "status": result.status.value,
        "reason": result.reason.value if result.reason is not None else None,
        "method": result.method,
        "planner": result.planner,
        "stages": _json_safe(result.stages),
        "seed": int(result.seed),
        "start": result.start.tolist(),
        "goal": result.goal.tolist(),
        "waypoints": result.waypoints.tolist(),
        "metrics": metrics,
        "picking": picking,
    }


def _json_safe(value):
    """``value`` with every non-finite float replaced by None (JSON has no infinity: a
    clearance is infinite when no obstacle is within the arm's reach)."""
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
