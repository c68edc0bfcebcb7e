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
from app.core.model.ik import picking_configuration
from app.core.motion.approach import DEFAULT_APPROACH_DISTANCE
from app.core.cycle import Fruit, plan_cycle
from app.core.errors import SettingsError
from app.core.motion.pipeline import FruitTarget, MotionOptions, plan_motion
from app.core.planning.planner import plan
from app.core.model.robot import load_robot
from app.core.scenarios import paper_table6
from app.core.collision.scene import Scene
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
        # the approach line, the smoothing and TOPP-RA: their first call costs ~0.5 s
        plan_motion(robot, Scene.empty(), case.start, fruit=FruitTarget(np.array(_WARMUP_FRUIT)))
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
    segments = list(job.segments)
    fruit = None
    if job.fruit is not None and job.fruit.stem is not None:
        segments.append(job.fruit.stem)  # a branch like any other, but it may touch the gripper
    scene = Scene.from_primitives(job.spheres, segments)
    start = robot.check_configuration(job.start, "start", clamp_tol=job.clamp_tol)
    settings = planner_settings(job, job.time_budget_s)  # bad settings refused before any IK
    spec = job.motion
    options = motion_options(spec, job.fruit.approach_distance if job.fruit is not None else 0.0)
    if job.fruit is not None:
        stem = (len(scene) - 1,) if job.fruit.stem is not None else ()
        fruit = FruitTarget(np.asarray(job.fruit.position, dtype=float),
                            None if job.fruit.approach is None else np.asarray(job.fruit.approach),
                            job.fruit.radius, stem)
    motion = plan_motion(robot, scene, start, goal=job.goal, fruit=fruit, settings=settings,
                         options=options, clamp_tol=job.clamp_tol, seed=job.seed or 0)
    result = motion.result
    metrics = dataclasses.asdict(result.metrics)
    traj = motion.trajectory
    waypoints = result.waypoints if traj is None else np.asarray(traj.waypoints)
    metrics["path_length_rad"] = float(np.linalg.norm(np.diff(waypoints, axis=0), axis=1).sum()) \
        if len(waypoints) > 1 else 0.0
    metrics["motion_duration_s"] = None if traj is None else float(traj.duration)
    metrics["smoothing_time_ms"] = motion.smoothing_time_ms
    metrics["timing_time_ms"] = motion.timing_time_ms
    metrics["worker_time_ms"] = (time.perf_counter() - t0) * 1e3
    return _json_safe({
        "status": result.status.value,
        "reason": result.reason.value if result.reason is not None else None,
        "method": result.method,
        "planner": result.planner,
        "stages": result.stages,
        "seed": int(result.seed),
        "start": result.start.tolist(),
        "goal": result.goal.tolist(),
        "waypoints": waypoints.tolist(),
        "times": None if traj is None else np.asarray(traj.times).tolist(),
        "trajectory": None if traj is None else trajectory_info(traj, spec),
        "approach": None if motion.approach is None else approach_info(motion.approach),
        "metrics": metrics,
        "picking": picking_info(motion, job.fruit.radius if job.fruit is not None else None),
    })


def cycle_job(job) -> dict:
    """Plan one ``/plan/cycle`` job; returns the ``CycleResponse`` as plain JSON types."""
    t0 = time.perf_counter()
    robot = load_robot(job.robot)
    scene = Scene.from_primitives(job.spheres, job.segments)
    settings = planner_settings(job, job.time_budget_s)
    spec = job.motion
    options = motion_options(spec)
    fruits = [Fruit(np.asarray(f.position, dtype=float),
                    None if f.approach is None else np.asarray(f.approach, dtype=float),
                    f.radius, f.approach_distance) for f in job.fruits]
    res = plan_cycle(robot, scene, job.start, fruits, settings=settings,
                     presets=job.presets or None, order=job.order,
                     fruit_obstacles=job.fruit_obstacles, clamp_tol=job.clamp_tol,
                     options=options)
    out = {
        "order": list(res.order),
        "order_mode": res.order_mode,
        "picked": list(res.picked),
        "skipped": list(res.skipped),
        "start": res.start.tolist(),
        "end": np.asarray(res.end).tolist(),
        "presets": {"initial": res.presets.initial.tolist(), "release": res.presets.release.tolist()},
        "fruits": [_fruit_out(f, spec) for f in res.fruits],
        "planning_time_ms": res.planning_time_ms,
        "ik_time_ms": res.ik_time_ms,
        "wall_time_ms": res.wall_time_ms,
        "motion_time_s": res.motion_time_s,
        "worker_time_ms": (time.perf_counter() - t0) * 1e3,
    }
    return _json_safe(out)


def _fruit_out(f, spec: dict) -> dict:
    picking = None
    if f.picking is not None or f.approach is not None:
        picking = picking_info(_PickingView(f.picking, f.approach, f.ik_time_ms), f.fruit.radius)
    return {
        "index": f.index,
        "status": f.status.value,
        "reason": f.reason,
        "message": f.message,
        "failed_motion": None if f.failed_motion is None else f.failed_motion.value,
        "start": np.asarray(f.start).tolist(),
        "picking": picking,
        "approach": None if f.approach is None else approach_info(f.approach),
        "motions": [_motion_out(m, spec) for m in f.motions],
        "planning_time_ms": f.planning_time_ms,
        "ik_time_ms": f.ik_time_ms,
        "motion_time_s": f.motion_time_s,
    }


def _motion_out(m, spec: dict) -> dict:
    r, traj = m.result, m.trajectory
    waypoints = r.waypoints if traj is None else np.asarray(traj.waypoints)
    metrics = dataclasses.asdict(r.metrics)
    metrics["motion_duration_s"] = None if traj is None else float(traj.duration)
    return {
        "kind": m.kind.value,
        "status": r.status.value,
        "reason": r.reason.value if r.reason is not None else None,
        "planner": r.planner,
        "start": r.start.tolist(),
        "goal": r.goal.tolist(),
        "waypoints": waypoints.tolist(),
        "times": None if traj is None else np.asarray(traj.times).tolist(),
        "trajectory": None if traj is None else trajectory_info(traj, spec),
        "stages": r.stages,
        "metrics": metrics,
    }


@dataclasses.dataclass(frozen=True)
class _PickingView:
    """What ``picking_info`` reads, for a fruit of the cycle."""

    picking: object
    approach: object
    ik_time_ms: float


MAX_SAMPLES = 20_000
"""Most dense samples (``motion.sample_dt``) one response carries: 20 s of motion at 1 ms,
~8 MB of JSON. Found by the schema fuzzer: ``acceleration_scale`` 5e-324 made the motion last
1e161 s and the sampling fail (500); 1e-6 would have asked for hundreds of MB."""


def motion_options(spec: dict, approach_distance: float = DEFAULT_APPROACH_DISTANCE) -> MotionOptions:
    """The core's ``MotionOptions`` from a request's ``motion`` block."""
    return MotionOptions(
        velocity_scale=spec.get("velocity_scale", 1.0),
        acceleration_scale=spec.get("acceleration_scale", 1.0),
        smooth=spec.get("smooth", True),
        timing=spec.get("timing", True),
        approach_distance=approach_distance,
    )


def trajectory_info(traj, spec: dict) -> dict:
    """``TrajectoryInfo`` of a timed motion; derivatives and samples when asked for."""
    out = {
        "duration_s": float(traj.duration),
        "method": traj.method,
        "time_scale": float(traj.time_scale),
        "peak_velocity_ratio": float(traj.peak_velocity_ratio),
        "peak_acceleration_ratio": float(traj.peak_acceleration_ratio),
        "velocity_limit": np.asarray(traj.velocity_limit).tolist(),
        "acceleration_limit": np.asarray(traj.acceleration_limit).tolist(),
    }
    if spec.get("include_derivatives"):
        _, qd, qdd = traj.sample(np.asarray(traj.times))
        out["velocities"], out["accelerations"] = qd.tolist(), qdd.tolist()
    if spec.get("sample_dt"):
        count = float(traj.duration) / spec["sample_dt"]
        if not count <= MAX_SAMPLES:  # also NaN: a tiny scale makes the motion last for ever
            raise SettingsError(
                f"{float(traj.duration):.3g} s sampled every {spec['sample_dt']:g} s would be "
                f"{count:.3g} samples; at most {MAX_SAMPLES} per response (raise sample_dt or "
                "the velocity and acceleration scales)",
                field="motion.sample_dt",
            )
        t, q, qd, qdd = traj.sample_dense(spec["sample_dt"])
        out["samples"] = {"t": t.tolist(), "q": q.tolist(), "qd": qd.tolist(), "qdd": qdd.tolist()}
    return out


def _timed(traj) -> dict:
    return {"waypoints": np.asarray(traj.waypoints).tolist(),
            "times": np.asarray(traj.times).tolist(), "duration_s": float(traj.duration)}


def approach_info(ap) -> dict:
    """``ApproachInfo`` of an approach plan."""
    return {
        "direction": np.asarray(ap.direction).tolist(),
        "requested_direction": np.asarray(ap.requested_direction).tolist(),
        "distance_m": float(ap.distance),
        "q_pregrasp": np.asarray(ap.q_pregrasp).tolist(),
        "q_grasp": np.asarray(ap.q_grasp).tolist(),
        "approach": _timed(ap.approach),
        "retreat": _timed(ap.retreat),
        "line_deviation_m": float(ap.line_deviation),
        "min_clearance_m": float(ap.min_clearance),
        "candidates_tried": int(ap.candidates_tried),
    }


def picking_info(motion, fruit_radius: float | None) -> dict | None:
    """``PickingInfo``: which IK solution was planned to and how many there were."""
    if motion.picking is not None:
        sol = motion.picking
        return {
            "chosen": int(sol.chosen),
            "solutions": int(len(sol.configurations)),
            "collision_free": int(np.count_nonzero(sol.collision_free)),
            "configurations": sol.configurations.tolist(),
            "fruit_radius": float(fruit_radius),
            "ik_time_ms": motion.ik_time_ms,
        }
    if motion.approach is not None:
        ap = motion.approach
        return {
            "chosen": int(ap.branch),
            "solutions": int(len(ap.configurations)),
            "collision_free": int(ap.collision_free),
            "configurations": np.asarray(ap.configurations).tolist(),
            "fruit_radius": float(fruit_radius),
            "ik_time_ms": motion.ik_time_ms,
        }
    return None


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
