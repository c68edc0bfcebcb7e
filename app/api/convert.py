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
from app.core.collision.certify import BOX_CAP as NEAR_M
from app.core.collision.scene import Scene
from app.core.cycle import CycleResult, plan_cycle
from app.core.defaults import CLAMP_TOL
from app.core.errors import PlannerInputError, ResponseTooLargeError, SettingsError, ShapeError
from app.core.fruit import Fruit, as_fruit
from app.core.model.robot import RobotModel
from app.core.motion.pipeline import Motion, MotionOptions, plan_motion
from app.core.motion.timing import merge_kinds
from app.core.settings import PlannerSettings, apf_defaults, iapf_defaults, with_overrides
from app.models import moveit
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


def motion_options(spec: MotionSpec, max_motion_s: float | None = None) -> MotionOptions:
    """The core's ``MotionOptions`` from a request's ``motion`` block (a fruit carries its own
    approach distance); ``max_motion_s``: the service's cap on a motion's duration."""
    extra = {} if max_motion_s is None else {"max_duration_s": max_motion_s}
    return MotionOptions(
        velocity_scale=spec.velocity_scale,
        acceleration_scale=spec.acceleration_scale,
        smooth=spec.smooth,
        timing=spec.timing,
        **extra,
    )


# -- running them -------------------------------------------------------------------------------


def plan_request(robot: RobotModel, request: PlanRequest, *, time_budget_s: float | None = None,
                 clamp_tol: float = CLAMP_TOL, max_motion_s: float | None = None) -> Motion:
    """``plan_motion`` with everything ``request`` says (``time_budget_s`` as in
    ``planner_settings``). Raises the core's ``PlannerInputError`` subclasses."""
    sc = scene(request.scene)
    start = robot.check_configuration(request.start, "start", clamp_tol=clamp_tol)
    settings = planner_settings(request.planner, time_budget_s)  # refused before any IK
    env = environment(robot, request.environment)
    target = None if request.fruit is None else fruit(request.fruit)
    return plan_motion(robot, sc, start, goal=request.goal, fruit=target, settings=settings,
                       options=motion_options(request.motion, max_motion_s), clamp_tol=clamp_tol,
                       seed=request.planner.seed or 0, environment=env)


def plan_cycle_request(robot: RobotModel, request: CycleRequest, *,
                       options: MotionOptions | None = None, time_budget_s: float | None = None,
                       clamp_tol: float = CLAMP_TOL,
                       max_motion_s: float | None = None) -> CycleResult:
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
        presets=presets, order=request.order, mode=request.mode,
        fruit_obstacles=request.fruit_obstacles,
        clamp_tol=clamp_tol, options=options or motion_options(request.motion, max_motion_s),
        environment=environment(robot, request.environment),
    )


def load_cycle_request(path: Path | str) -> CycleRequest:
    """The ``CycleRequest`` in the JSON file at ``path`` (e.g.
    ``examples/citrus_tree_cycle.json``). Raises ``OSError`` or pydantic's
    ``ValidationError`` (which names every bad field)."""
    return CycleRequest.model_validate_json(Path(path).read_text(encoding="utf-8"))


# -- results as the responses' plain JSON types --------------------------------------------------


def joint_trajectory(robot: RobotModel, executed) -> dict:
    """A ``JointTrajectory`` of an executed motion (``motion.quintic.Quintic``): the
    controller's joint names and every point with its positions, velocities, accelerations
    and time from start."""
    points = [{"positions": q, "velocities": v, "accelerations": a, "time_from_start": t}
              for q, v, a, t in zip(executed.q.tolist(), executed.qd.tolist(),
                                    executed.qdd.tolist(), executed.t.tolist())]
    finite = all(np.isfinite(a).all() for a in (executed.q, executed.qd, executed.qdd, executed.t))
    return {
        "joint_names": list(robot.controller_joint_names),
        "points": _Checked(points) if finite else points,
    }


class _Checked(list):
    """A list ``json_safe`` passes over: built from arrays whose every number numpy found
    finite, so the walk over its elements (most of an answer's) would change nothing."""


def _plain(array) -> list:
    """``array.tolist()``, marked ``_Checked`` when every number in it is finite (one numpy
    check instead of ``json_safe``'s walk over its rows)."""
    a = np.asarray(array)
    out = a.tolist()
    if a.ndim < 2 or not (a.dtype.kind in "fiu" and np.isfinite(a).all()):
        return out
    return _Checked(out)


def _near(kinds: dict | None) -> dict | None:
    """Clearance per kind with what is not near as None: the kernel measures boxes exactly only
    within ``NEAR_M`` (``collision.certify.BOX_CAP``), so a larger figure would be a cap."""
    if kinds is None:
        return None
    return {k: (v if v < NEAR_M else None) for k, v in kinds.items()}


def _kinds_min(kinds: dict | None) -> float | None:
    values = [v for v in (kinds or {}).values() if v is not None]
    return min(values) if values else None


def executed_metrics(robot: RobotModel, result, executed, path: np.ndarray, goal: np.ndarray,
                     kinds: dict | None, vlim, alim) -> dict:
    """``PlanMetrics`` of what is executed: the quintic ``executed`` when timed, else the
    straight moves through ``path``; every motion figure null when nothing is executed."""
    out = {"duration_s": None, "path_length_rad": None, "min_clearance_m": None,
           "clearance_m": None, "peak_velocity_ratio": None, "peak_acceleration_ratio": None,
           "goal_error_deg": None,
           "planning_time_ms": float(result.metrics.planning_time_ms) if result else 0.0}
    if executed is not None:
        out["duration_s"] = executed.duration
        out["path_length_rad"] = executed.path_length()
        out["peak_velocity_ratio"], out["peak_acceleration_ratio"] = \
            executed.peak_ratios(vlim, alim)
        end = executed.q[-1]
    elif len(path):
        out["path_length_rad"] = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
        end = path[-1]
    else:
        return out
    out["goal_error_deg"] = math.degrees(float(np.linalg.norm(end - goal)))
    out["clearance_m"] = _near(kinds)
    out["min_clearance_m"] = _kinds_min(out["clearance_m"])
    return out


def _diagnostics(result, *, ik_ms: float, smoothing_ms: float, timing_ms: float, traj,
                 picking: dict | None, spec: MotionSpec, max_samples: int, executed,
                 with_samples: bool = True) -> dict:
    m = result.metrics
    out = {
        "stages": result.stages,
        "iterations": m.iterations,
        "lmt_escapes": m.lmt_escapes,
        "loop_time_ms": m.loop_time_ms,
        "validation_time_ms": m.validation_time_ms,
        "checked_configurations": m.checked_configurations,
        "field_joint_error_deg": list(m.field_joint_error_deg),
        "exact_finish": m.exact_finish,
        "ik_time_ms": ik_ms,
        "smoothing_time_ms": smoothing_ms,
        "timing_time_ms": timing_ms,
        "picking": picking,
        "timing": None,
        "samples": None,
    }
    if traj is not None:
        out["timing"] = {
            "method": traj.method, "time_scale": float(traj.time_scale),
            "points": int(len(executed.t)),
            "velocity_limit": np.asarray(traj.velocity_limit).tolist(),
            "acceleration_limit": np.asarray(traj.acceleration_limit).tolist(),
        }
        if spec.sample_dt and with_samples:
            out["samples"] = samples(executed, spec.sample_dt, max_samples)
    return out


def samples(executed, dt: float, max_samples: int) -> dict:
    """The executed motion every ``dt`` seconds; ``SettingsError`` (field
    ``motion.sample_dt``) when that is more than ``max_samples`` samples."""
    count = float(executed.duration) / dt
    if not count <= max_samples:
        raise SettingsError(
            f"{float(executed.duration):.3g} s sampled every {dt:g} s would be {count:.3g} "
            f"samples; at most {max_samples} per response (raise sample_dt or the velocity and "
            "acceleration scales)", field="motion.sample_dt")
    t, q, qd, qdd = executed.sample_dense(dt)
    return {"t": t.tolist(), "q": _plain(q), "qd": _plain(qd), "qdd": _plain(qdd)}


POINT_BYTES = 480
"""JSON bytes of one trajectory point or dense sample (18-19 numbers), a bound measured
on real answers (~450); a waypoint is ~130."""


def check_size(points: int, samples: int, waypoints: int, limit: int | None, *,
               many: str | None = None) -> None:
    """Refuse (``ResponseTooLargeError``) an answer whose estimate exceeds ``limit`` bytes,
    before it is built: naming ``motion.sample_dt`` when the samples make it large, else the
    scales (a slow motion has many points) or ``many`` (e.g. ``fruits``)."""
    if limit is None:
        return
    estimate = POINT_BYTES * (points + samples) + 130 * waypoints + 4096
    if estimate <= limit:
        return
    if samples >= points:
        field, hint = "motion.sample_dt", "raise sample_dt"
    elif many is not None:
        field, hint = many, f"send fewer {many.split('.')[-1]}"
    else:
        field, hint = "motion.velocity_scale", "raise the velocity and acceleration scales"
    raise ResponseTooLargeError(
        f"the answer would be about {estimate / 2**20:.1f} MiB ({points} trajectory points, "
        f"{samples} samples), more than the service's {limit / 2**20:.1f} MiB ({hint})",
        field=field)


def _sample_count(duration: float, dt: float | None) -> int:
    return 0 if not dt else int(min(duration / dt, 1e12)) + 1


def plan_response(robot: RobotModel, motion: Motion, request: PlanRequest, *,
                  max_samples: int, max_bytes: int | None = None) -> dict:
    """The ``PlanResponse`` of a planned request, as plain JSON types (``metrics`` without the
    worker's own time, which its caller adds). ``diagnostics`` is always filled in: the
    service's metrics read its stage times; the route drops it unless the request asked."""
    result, traj, spec = motion.result, motion.trajectory, request.motion
    executed, retreat = motion.executed, motion.retreat
    path = motion.path
    n_points = sum(len(q.t) for q in (executed, retreat) if q is not None)
    check_size(n_points, 0 if executed is None or not request.wants_diagnostics else
               _sample_count(executed.duration, spec.sample_dt), len(path), max_bytes)
    goal = motion.approach.q_grasp if motion.approach is not None else result.goal
    reason = result.reason.value if result.reason is not None else None
    vlim, alim = _limits_of(robot, spec)
    radius = request.fruit.radius if request.fruit is not None else None
    out = {
        "status": result.status.value,
        "reason": reason,
        "moveit_error_code": moveit.code_for(reason),
        "planner": result.planner,
        "seed": int(result.seed),
        "start": result.start.tolist(),
        "goal": np.asarray(goal).tolist(),
        "waypoints": _plain(path),
        "trajectory": None if executed is None else joint_trajectory(robot, executed),
        "retreat": None if retreat is None else joint_trajectory(robot, retreat),
        "approach": None if motion.approach is None else approach_info(
            motion.approach, None if traj is None else float(traj.executed.duration)),
        "metrics": executed_metrics(robot, result, executed, path, np.asarray(goal),
                                    motion.clearance_by_kind, vlim, alim),
        "diagnostics": _diagnostics(
            result, ik_ms=motion.ik_time_ms, smoothing_ms=motion.smoothing_time_ms,
            timing_ms=motion.timing_time_ms, traj=traj, picking=picking_info(motion, radius),
            spec=spec, max_samples=max_samples, executed=executed,
            with_samples=request.wants_diagnostics),
    }
    return json_safe(out)


def _limits_of(robot: RobotModel, spec: MotionSpec):
    return (spec.velocity_scale * np.asarray(robot.velocity_limit),
            spec.acceleration_scale * np.asarray(robot.acceleration_limit))


def cycle_response(robot: RobotModel, res: CycleResult, request: CycleRequest, *,
                   max_samples: int, max_bytes: int | None = None) -> dict:
    """The ``CycleResponse`` of a planned cycle, as plain JSON types (without the worker's own
    time, which its caller adds). Refused before it is built when larger than ``max_bytes``."""
    points = samples = waypoints = 0
    for f in res.fruits:
        trajs = [m.trajectory for m in f.motions if m.trajectory is not None]
        if f.approach is not None:
            trajs += [f.approach.approach, f.approach.retreat]
        points += sum(len(t.executed.t) for t in trajs)
        waypoints += sum(len(t.waypoints) for t in trajs)
        if request.diagnostics:
            samples += sum(_sample_count(t.duration, request.motion.sample_dt) for t in trajs)
    check_size(points, samples, waypoints, max_bytes, many="fruits")
    return json_safe({
        "order": list(res.order),
        "order_mode": res.order_mode,
        "picked": list(res.picked),
        "skipped": list(res.skipped),
        "start": res.start.tolist(),
        "end": np.asarray(res.end).tolist(),
        "presets": {"initial": res.presets.initial.tolist(), "release": res.presets.release.tolist()},
        "mode": res.mode,
        "waiting": _pose_check(res.waiting),
        "release_preset": _pose_check(res.release_check),
        "return_reason": res.return_reason,
        "fruits": [_fruit_out(robot, f, request, max_samples) for f in res.fruits],
        "planning_time_ms": res.planning_time_ms,
        "ik_time_ms": res.ik_time_ms,
        "wall_time_ms": res.wall_time_ms,
        "motion_time_s": res.motion_time_s,
        "lower_bound_s": res.lower_bound_s,
        "seconds_per_fruit": res.seconds_per_fruit,
        "lower_bound_per_fruit_s": (res.lower_bound_s / len(res.picked)) if res.picked else None,
        "fruits_per_hour": res.fruits_per_hour,
    })


def _pose_check(p) -> dict | None:
    """``PoseCheck`` of a ``cycle.ClearPose``."""
    if p is None:
        return None
    return {"configuration": np.asarray(p.configuration).tolist(),
            "preset": np.asarray(p.preset).tolist(), "source": p.source,
            "distance_rad": float(p.distance_rad), "clearance_m": float(p.clearance_m),
            "contact": p.contact}


def _fruit_out(robot: RobotModel, f, request: CycleRequest, max_samples: int) -> dict:
    steps = []
    for m in f.motions:
        steps.append(_motion_out(robot, m, request, max_samples,
                                 f.approach if m.kind.value == "picking" else None))
        if not f.picked:
            continue  # nothing of a skipped fruit is executed: no gripper action
        if m.kind.value == "picking":
            steps.append({"type": "gripper", "action": "close"})
            if f.approach is not None:
                steps.append(_retreat_out(robot, f.approach, request))
        elif m.kind.value == "releasing":
            steps.append({"type": "gripper", "action": "open"})
    return {
        "index": f.index,
        "status": f.status.value,
        "reason": f.reason,
        "moveit_error_code": moveit.code_for(f.reason),
        "message": f.message,
        "failed_motion": None if f.failed_motion is None else f.failed_motion.value,
        "start": np.asarray(f.start).tolist(),
        "approach": None if f.approach is None else approach_info(
            f.approach, _picking_transfer_duration(f)),
        "steps": steps,
        "release": None if f.release is None else np.asarray(f.release).tolist(),
        "planning_time_ms": f.planning_time_ms,
        "ik_time_ms": f.ik_time_ms,
        "motion_time_s": f.motion_time_s,
        "lower_bound_s": f.lower_bound_s,
    }


def _picking_transfer_duration(f) -> float | None:
    picking = next((m for m in f.motions if m.kind.value == "picking"), None)
    if picking is None or picking.trajectory is None:
        return None
    return float(picking.trajectory.executed.duration)


def _motion_out(robot: RobotModel, m, request: CycleRequest, max_samples: int,
                approach) -> dict:
    r, traj, spec = m.result, m.trajectory, request.motion
    executed = None if traj is None else traj.executed
    path = r.waypoints if traj is None else np.asarray(traj.waypoints)
    goal = r.goal
    kinds = None if traj is None else traj.clearance_by_kind
    if approach is not None and len(path):
        # the picking motion runs on into the fruit: one trajectory, one path
        path = np.vstack([path, approach.approach_path[1:]])
        goal = approach.q_grasp
        if executed is not None:
            executed = executed.then(approach.approach.executed)
            kinds = merge_kinds(kinds, approach.approach.clearance_by_kind)
    reason = r.reason.value if r.reason is not None else None
    vlim, alim = _limits_of(robot, spec)
    out = {
        "type": "motion",
        "kind": m.kind.value,
        "status": r.status.value,
        "reason": reason,
        "moveit_error_code": moveit.code_for(reason),
        "planner": r.planner,
        "start": r.start.tolist(),
        "goal": np.asarray(goal).tolist(),
        "waypoints": _plain(path),
        "trajectory": None if executed is None else joint_trajectory(robot, executed),
        "metrics": executed_metrics(robot, r, executed, path, np.asarray(goal), kinds, vlim,
                                    alim),
        "diagnostics": None,
    }
    if request.diagnostics:
        out["diagnostics"] = _diagnostics(
            r, ik_ms=0.0, smoothing_ms=0.0, timing_ms=0.0, traj=traj, picking=None, spec=spec,
            max_samples=max_samples, executed=executed)
    return out


def _retreat_out(robot: RobotModel, approach, request: CycleRequest) -> dict:
    """The retreat as a cycle step: the approach line backwards, the fruit held."""
    back = approach.retreat
    path = np.asarray(approach.retreat_path)
    vlim, alim = _limits_of(robot, request.motion)
    executed = back.executed
    figures = executed_metrics(robot, None, executed, path, path[-1], back.clearance_by_kind,
                               vlim, alim)
    return {
        "type": "motion", "kind": "retreat", "status": "reached", "reason": None,
        "moveit_error_code": moveit.code_for(None), "planner": "line",
        "start": path[0].tolist(), "goal": path[-1].tolist(), "waypoints": _plain(path),
        "trajectory": joint_trajectory(robot, executed), "metrics": figures,
        "diagnostics": None,
    }


def approach_info(ap, pregrasp_time_s: float | None) -> dict:
    """``ApproachInfo`` of an approach plan (``pregrasp_time_s``: when the trajectory is at
    the pre-grasp pose)."""
    return {
        "direction": np.asarray(ap.direction).tolist(),
        "requested_direction": np.asarray(ap.requested_direction).tolist(),
        "distance_m": float(ap.distance),
        "q_pregrasp": np.asarray(ap.q_pregrasp).tolist(),
        "pregrasp_time_s": pregrasp_time_s,
        "line_deviation_m": float(ap.line_deviation),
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
        }
    if motion.approach is not None:
        ap = motion.approach
        return {
            "chosen": int(ap.branch),
            "solutions": int(len(ap.configurations)),
            "collision_free": int(ap.collision_free),
            "configurations": np.asarray(ap.configurations).tolist(),
            "fruit_radius": float(fruit_radius),
        }
    return None


def json_safe(value):
    """``value`` with every non-finite float replaced by None (JSON has no infinity: a
    clearance is infinite when no obstacle is within the arm's reach)."""
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if type(value) is _Checked:
        return list(value)
    if isinstance(value, (list, tuple)):
        # most of an answer is short lists of finite floats (trajectory points, waypoints):
        # one C-level sum tells them apart (issue 14: the walk took ~1 ms of a 77 kB answer).
        # fsum is finite only when every term is; it raises on anything but numbers (then, or
        # on an overflow of huge finite terms, the element-wise walk below decides)
        try:
            if math.isfinite(math.fsum(value)):
                return list(value)
        except (TypeError, OverflowError, ValueError):
            pass
        return [json_safe(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
