"""The one place where the service's schemas meet the core: requests in, responses out.

``app.models`` holds the wire types (pydantic, plain JSON); ``app.core`` its own (frozen
dataclasses, numpy). This module maps a validated request onto the core's types (``scene``,
``fruit``, ``planner_settings``, ``motion_options``), runs the core's entry point for it
(``plan_request``, ``plan_cycle_request``), and turns the result back into the response's
plain JSON types (``plan_response``, ``cycle_response``).

Everything that plans a request goes through here: the worker processes, ``citrus-planner
plan`` without ``--url``, the paper's reproduction (``app.repro.cycle``) and
``bench/bench_cycle.py``. It loads the numerical core, so the web process never imports it
(the routes hand a validated request to ``app.api.jobs``).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from app.core.collision.environment import Environment
from app.core.collision.scene import Scene
from app.core.cycle import CycleResult, plan_cycle
from app.core.defaults import CLAMP_TOL
from app.core.errors import PlannerInputError, SettingsError, ShapeError
from app.core.fruit import Fruit, as_fruit
from app.core.model.robot import RobotModel
from app.core.motion.pipeline import Motion, MotionOptions, plan_motion
from app.core.settings import PlannerSettings, apf_defaults, iapf_defaults, with_overrides
from app.models.cycle import CycleRequest
from app.models.plan import (
    Fruit as FruitSpec,
    MotionSpec,
    PlannerOptions,
    PlanRequest,
    SceneSpec,
    Segment,
)

# -- requests onto the core's types -------------------------------------------------------------


def _segment_row(seg: Segment) -> list[float]:
    return [*seg.start, *seg.end, seg.radius]


def scene(spec: SceneSpec) -> Scene:
    """The request's obstacles as a ``Scene`` (spheres first, then segments, in their order;
    boxes apart). A primitive the core refuses is named from the request's root
    (``scene.boxes[0].quaternion``)."""
    try:
        return Scene.from_primitives([[*s.center, s.radius] for s in spec.spheres],
                                     [_segment_row(g) for g in spec.segments],
                                     [(b.center, b.half_extents, b.quaternion) for b in spec.boxes])
    except PlannerInputError as exc:
        if exc.field and not exc.field.startswith("scene"):
            raise type(exc)(exc.message, field=f"scene.{exc.field}") from None
        raise


def environment(robot: RobotModel, entries) -> Environment:
    """The robot's surroundings with a request's ``environment`` entries merged by name; an
    ``exempt`` that names no capsule of the robot is refused (field ``environment[i].exempt``)."""
    if entries is None:
        return robot.environment
    for i, entry in enumerate(entries):
        unknown = sorted(set(entry.exempt or ()) - set(robot.capsule_names))
        if unknown:
            raise ShapeError(f"{unknown[0]!r} is no link capsule of {robot.name}"
                             f" ({', '.join(robot.capsule_names)})",
                             field=f"environment[{i}].exempt")
    return robot.environment.merge([e.model_dump(exclude_none=True) for e in entries])


def fruit(spec: FruitSpec, index: int | None = None) -> Fruit:
    """The request's fruit as the core's ``Fruit`` (``index``: its place in ``fruits``)."""
    return as_fruit({
        "position": spec.position,
        "approach": spec.approach,
        "radius": spec.radius,
        "approach_distance": spec.approach_distance,
        "stem": None if spec.stem is None else _segment_row(spec.stem),
    }, index)


def planner_settings(opts: PlannerOptions, time_budget_s: float | None = None) -> PlannerSettings:
    """The method's defaults with the request's ``planner`` overrides applied.

    ``time_budget_s``: the budget of each plan, seconds (the service's, after its default and
    cap); None: the request's ``time_budget_ms``, else the method's default. Raises
    ``SettingsError`` naming the field for a value the core refuses.
    """
    base = apf_defaults() if opts.method == "apf" else iapf_defaults()
    loop: dict = {}
    if opts.max_iterations is not None:
        loop["max_iterations"] = opts.max_iterations
    if opts.goal_tolerance_deg is not None:
        loop["goal_tolerance"] = math.radians(opts.goal_tolerance_deg)
    if opts.max_step is not None:
        loop["max_step"] = opts.max_step
    if opts.safety_margin is not None:
        loop["safety_margin"] = opts.safety_margin
    if opts.exact_finish is not None:
        loop["exact_finish"] = opts.exact_finish
    if opts.seed is not None:
        loop["seed"] = opts.seed
    groups: dict = {}
    if time_budget_s is None and opts.time_budget_ms is not None:
        time_budget_s = opts.time_budget_ms / 1000.0
    if time_budget_s is not None:
        groups["time_budget_s"] = time_budget_s
    if opts.fallback is not None:
        groups["fallback"] = opts.fallback
    if loop:
        groups["loop"] = loop
    if opts.d_0 is not None:
        groups[opts.method] = {"d_0": opts.d_0}
    return with_overrides(base, **groups)


def motion_options(spec: MotionSpec) -> MotionOptions:
    """The core's ``MotionOptions`` from a request's ``motion`` block (a fruit carries its own
    approach distance)."""
    return MotionOptions(
        velocity_scale=spec.velocity_scale,
        acceleration_scale=spec.acceleration_scale,
        smooth=spec.smooth,
        timing=spec.timing,
    )


# -- running them -------------------------------------------------------------------------------


def plan_request(robot: RobotModel, request: PlanRequest, *, time_budget_s: float | None = None,
                 clamp_tol: float = CLAMP_TOL) -> Motion:
    """``plan_motion`` with everything ``request`` says (``time_budget_s`` as in
    ``planner_settings``). Raises the core's ``PlannerInputError`` subclasses."""
    sc = scene(request.scene)
    start = robot.check_configuration(request.start, "start", clamp_tol=clamp_tol)
    settings = planner_settings(request.planner, time_budget_s)  # refused before any IK
    env = environment(robot, request.environment)
    target = None if request.fruit is None else fruit(request.fruit)
    return plan_motion(robot, sc, start, goal=request.goal, fruit=target, settings=settings,
                       options=motion_options(request.motion), clamp_tol=clamp_tol,
                       seed=request.planner.seed or 0, environment=env)


def plan_cycle_request(robot: RobotModel, request: CycleRequest, *,
                       options: MotionOptions | None = None, time_budget_s: float | None = None,
                       clamp_tol: float = CLAMP_TOL) -> CycleResult:
    """``plan_cycle`` with everything ``request`` says: start, tree, fruits (with their stems
    and approach distances), order, presets, the fruit rule, the ``planner`` options (applied
    to every motion; ``time_budget_s`` as in ``planner_settings``, per motion) and the
    ``motion`` block (``options`` replaces it, e.g. for a benchmark without timing)."""
    presets = None if request.presets is None else {
        k: v for k, v in request.presets.model_dump().items() if v is not None} or None
    return plan_cycle(
        robot, scene(request.scene), request.start,
        [fruit(f, i) for i, f in enumerate(request.fruits)],
        settings=planner_settings(request.planner, time_budget_s),
        presets=presets, order=request.order, fruit_obstacles=request.fruit_obstacles,
        clamp_tol=clamp_tol, options=options or motion_options(request.motion),
        environment=environment(robot, request.environment),
    )


def load_cycle_request(path: Path | str) -> CycleRequest:
    """The ``CycleRequest`` in the JSON file at ``path`` (e.g.
    ``examples/citrus_tree_cycle.json``). Raises ``OSError`` or pydantic's
    ``ValidationError`` (which names every bad field)."""
    return CycleRequest.model_validate_json(Path(path).read_text(encoding="utf-8"))


# -- results as the responses' plain JSON types --------------------------------------------------


def plan_response(motion: Motion, request: PlanRequest, *, max_samples: int) -> dict:
    """The ``PlanResponse`` of a planned request, as plain JSON types (``metrics`` without the
    worker's own time, which its caller adds)."""
    result, traj, spec = motion.result, motion.trajectory, request.motion
    metrics = dataclasses.asdict(result.metrics)
    waypoints = result.waypoints if traj is None else np.asarray(traj.waypoints)
    metrics["path_length_rad"] = float(np.linalg.norm(np.diff(waypoints, axis=0), axis=1).sum()) \
        if len(waypoints) > 1 else 0.0
    metrics["motion_duration_s"] = None if traj is None else float(traj.duration)
    metrics["smoothing_time_ms"] = motion.smoothing_time_ms
    metrics["timing_time_ms"] = motion.timing_time_ms
    metrics["clearance_m"] = motion.clearance_by_kind
    radius = request.fruit.radius if request.fruit is not None else None
    return json_safe({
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
        "trajectory": None if traj is None else trajectory_info(traj, spec, max_samples),
        "approach": None if motion.approach is None else approach_info(motion.approach),
        "metrics": metrics,
        "picking": picking_info(motion, radius),
    })


def cycle_response(res: CycleResult, request: CycleRequest, *, max_samples: int) -> dict:
    """The ``CycleResponse`` of a planned cycle, as plain JSON types (without the worker's own
    time, which its caller adds)."""
    spec = request.motion
    return json_safe({
        "order": list(res.order),
        "order_mode": res.order_mode,
        "picked": list(res.picked),
        "skipped": list(res.skipped),
        "start": res.start.tolist(),
        "end": np.asarray(res.end).tolist(),
        "presets": {"initial": res.presets.initial.tolist(), "release": res.presets.release.tolist()},
        "fruits": [_fruit_out(f, spec, max_samples) for f in res.fruits],
        "planning_time_ms": res.planning_time_ms,
        "ik_time_ms": res.ik_time_ms,
        "wall_time_ms": res.wall_time_ms,
        "motion_time_s": res.motion_time_s,
    })


def _fruit_out(f, spec: MotionSpec, max_samples: int) -> dict:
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
        "motions": [_motion_out(m, spec, max_samples) for m in f.motions],
        "planning_time_ms": f.planning_time_ms,
        "ik_time_ms": f.ik_time_ms,
        "motion_time_s": f.motion_time_s,
    }


def _motion_out(m, spec: MotionSpec, max_samples: int) -> dict:
    r, traj = m.result, m.trajectory
    waypoints = r.waypoints if traj is None else np.asarray(traj.waypoints)
    metrics = dataclasses.asdict(r.metrics)
    metrics["motion_duration_s"] = None if traj is None else float(traj.duration)
    metrics["clearance_m"] = None if traj is None else traj.clearance_by_kind
    return {
        "kind": m.kind.value,
        "status": r.status.value,
        "reason": r.reason.value if r.reason is not None else None,
        "planner": r.planner,
        "start": r.start.tolist(),
        "goal": r.goal.tolist(),
        "waypoints": waypoints.tolist(),
        "times": None if traj is None else np.asarray(traj.times).tolist(),
        "trajectory": None if traj is None else trajectory_info(traj, spec, max_samples),
        "stages": r.stages,
        "metrics": metrics,
    }


@dataclasses.dataclass(frozen=True)
class _PickingView:
    """What ``picking_info`` reads, for a fruit of the cycle."""

    picking: object
    approach: object
    ik_time_ms: float


def trajectory_info(traj, spec: MotionSpec, max_samples: int) -> dict:
    """``TrajectoryInfo`` of a timed motion; derivatives and samples when ``spec`` asks.

    Raises ``SettingsError`` (field ``motion.sample_dt``) when the samples would be more than
    ``max_samples`` (the service's ``max_samples``).
    """
    out = {
        "duration_s": float(traj.duration),
        "method": traj.method,
        "time_scale": float(traj.time_scale),
        "peak_velocity_ratio": float(traj.peak_velocity_ratio),
        "peak_acceleration_ratio": float(traj.peak_acceleration_ratio),
        "velocity_limit": np.asarray(traj.velocity_limit).tolist(),
        "acceleration_limit": np.asarray(traj.acceleration_limit).tolist(),
    }
    if spec.include_derivatives:
        _, qd, qdd = traj.sample(np.asarray(traj.times))
        out["velocities"], out["accelerations"] = qd.tolist(), qdd.tolist()
    if spec.sample_dt:
        count = float(traj.duration) / spec.sample_dt
        if not count <= max_samples:  # also NaN: a tiny scale makes the motion last for ever
            raise SettingsError(
                f"{float(traj.duration):.3g} s sampled every {spec.sample_dt:g} s would be "
                f"{count:.3g} samples; at most {max_samples} per response (raise sample_dt or "
                "the velocity and acceleration scales)",
                field="motion.sample_dt",
            )
        t, q, qd, qdd = traj.sample_dense(spec.sample_dt)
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


def json_safe(value):
    """``value`` with every non-finite float replaced by None (JSON has no infinity: a
    clearance is infinite when no obstacle is within the arm's reach)."""
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
