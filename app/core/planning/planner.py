"""``plan``: from a start to a goal configuration through a PSE scene, checked end to end.

The call checks its input, compiles one collision model of the arm, its surroundings and the
scene (``collision.world``: obstacles that cannot matter dropped), runs the compiled field
loop (``planning.loop``), finishes exactly on the goal when the remaining straight move is
certified free, and validates the path with coal (``collision.validate``) before calling it
reached. When the field (IAPF) ends short of the goal, the rest of the budget goes to
RRT-Connect on the same model (``planning.rrt``), whose shortened path is validated the same
way. "Free" means the whole robot: its links against the scene, against its fixed
surroundings (the mounting plane, the vehicle, the storage box) and against each other.
"""

from __future__ import annotations

import time
from dataclasses import asdict, replace

import numpy as np

from app.core import clock
from app.core.collision.environment import Environment
from app.core.collision.scene import Scene
from app.core.collision.validate import validate_path
from app.core.collision.world import DEFAULT_MAX_DEPTH, CollisionModel, collision_model
from app.core.defaults import CLAMP_TOL
from app.core.model.robot import RobotModel, point_robot_2d
from app.core.planning.loop import (
    NOT_REACHED,
    R_ITERATION_LIMIT,
    R_LOCAL_MINIMUM,
    R_TIME_BUDGET,
    REACHED,
    TRACE_FIXED,
    loop_params,
    run,
)
from app.core.planning.rrt import FallbackResult, end_margin, plan_fallback
from app.core.planning.rrt import warm_up as fallback_warm_up
from app.core.result import PlanMetrics, PlanResult, Reason, Status
from app.core.settings import Method, PlannerSettings, with_overrides

_REASONS = {
    R_LOCAL_MINIMUM: Reason.LOCAL_MINIMUM,
    R_ITERATION_LIMIT: Reason.ITERATION_LIMIT,
    R_TIME_BUDGET: Reason.TIME_BUDGET,
}

_PROBES: dict = {}


def _probes(seed: int, count: int, n: int) -> np.ndarray:
    """Escape probe directions from a private generator (reproducible from the seed).

    Kept per ``(seed, count, n)``: a generator costs ~12 us a plan, and the loop only reads
    the directions (left writable so that ``run`` keeps one compiled signature)."""
    key = (seed, count, n)
    hit = _PROBES.get(key)
    if hit is None:
        if len(_PROBES) > 64:
            _PROBES.clear()
        rng = np.random.default_rng(seed)
        hit = _PROBES[key] = rng.standard_normal((max(count, 1), n))
    return hit


_LEAST_BUDGET_S = 1e-6
"""The budget of a plan whose job's deadline has passed: the loop stops at its first clock
check (32 iterations) and answers ``time_budget``."""

_compiled = False


def warm_up() -> None:
    """Compile every kernel ``plan`` uses (a few seconds once; numba caches them on disk).

    ``plan`` calls it before its clock starts, so compilation never eats a time budget; a
    service calls it when a worker starts, so the first request is as fast as the rest.
    """
    global _compiled
    if _compiled:
        return
    _compiled = True
    body = point_robot_2d()
    scene = Scene.from_primitives([[0.5, 0.3, 0.0, 0.1]])
    # 0.02-unit steps over 1 unit: more than 32 iterations, so the loop's in-kernel clock
    # (numba objmode, ~30 ms on its first use in a process) is paid here too
    loop = {"max_step": 0.02, "eta": 0.1}
    plan(body, scene, np.zeros(2), np.array([1.0, 0.0]), with_overrides(PlannerSettings(), loop=loop))
    plan(body, scene, np.zeros(2), np.array([1.0, 0.0]),
         with_overrides(PlannerSettings(method=Method.APF), loop=loop))
    fallback_warm_up()


def plan(
    robot: RobotModel,
    scene: Scene,
    start,
    goal,
    settings: PlannerSettings | None = None,
    *,
    environment: Environment | None = None,
    held_radius: float | None = None,
    trace: bool = False,
    clamp_tol: float = CLAMP_TOL,
    simplify_tolerance: float = 0.005,
    validate: bool = True,
    self_collision: bool = True,
) -> PlanResult:
    """Plan a collision-free joint path from ``start`` to ``goal`` (radians).

    ``environment``: the robot's fixed surroundings (default ``robot.environment``, merged
    with a request's by the caller); ``held_radius`` (m): a fruit of that radius is held at the
    tool and checked like a link. Raises a ``PlannerInputError`` subclass for bad input (wrong
    length, non-finite, outside the joint limits by more than ``clamp_tol`` rad, start or goal
    in collision: the message names both bodies). Otherwise returns a ``PlanResult``:
    ``reached`` with validated waypoints, or ``not_reached`` with the reason. ``trace=True``
    evaluates every obstacle at every iteration so the per-link clearance curves are exact
    (slower; for plots). ``simplify_tolerance`` (rad) is how far the returned waypoints may
    deviate from the field's iterates. ``validate=False`` skips coal's check of the path, for
    a caller that validates the motion it executes instead (``motion.pipeline``): the path is
    then certified by the kernel only. ``self_collision=False`` leaves the arm's own pairs
    out (research and benchmarks only: a service answer always checks them).
    """
    warm_up()
    t0 = time.perf_counter()
    settings = settings or PlannerSettings()
    clock.check()
    job_left = clock.left()  # a service job's deadline (app.core.clock): its scene, IK, earlier plans
    if job_left < settings.time_budget_s:
        settings = replace(settings, time_budget_s=max(job_left, _LEAST_BUDGET_S))
    q_start = robot.check_configuration(start, "start", clamp_tol=clamp_tol)
    q_goal = robot.check_configuration(goal, "goal", clamp_tol=clamp_tol)
    reach_margin = max(settings.influence, settings.rrt.margin, settings.rrt.shortcut_margin)
    model = collision_model(robot, scene, environment, influence=reach_margin,
                            held_radius=held_radius, self_collision=self_collision)
    # both ends by kind once, for the refusal and the margins (four compiled evaluations were
    # two); the least over kinds is the clearance check_ends tests, which names the bodies
    ends = (model.clearance_by_kind(q_start), model.clearance_by_kind(q_goal))
    if not (min(ends[0].values()) > 0.0 and min(ends[1].values()) > 0.0):
        model.check_ends(q_start, q_goal)
    margin = end_margin(model, q_start, q_goal, settings.loop.safety_margin, by_kind=ends)
    if margin < settings.loop.safety_margin:
        settings = replace(settings, loop=replace(settings.loop, safety_margin=margin))
    falls_back = settings.fallback and settings.method == Method.IAPF
    share = settings.field_budget_share if falls_back else 1.0
    field = _field_stage(robot, model, q_start, q_goal, settings, t0,
                         settings.time_budget_s * share, trace, simplify_tolerance, validate)
    clock.check()  # a cancelled job's loop stopped as if out of time: nobody wants the rest
    left = settings.time_budget_s - (time.perf_counter() - t0)
    if field.reached or not falls_back or left <= 0.0:
        return field
    rrt = plan_fallback(robot, model, q_start, q_goal, settings.rrt, left,
                        simplify_tolerance=simplify_tolerance, validate=validate)
    clock.check()
    return _combine(field, rrt, t0)


def _combine(field: PlanResult, rrt: FallbackResult, t0: float) -> PlanResult:
    """The field's result followed by the fallback's: one result, both stages' metrics."""
    stages = dict(field.stages)
    stages["rrt_connect"] = _fallback_stage_metrics(rrt)
    fm = field.metrics
    if not rrt.reached:
        reason = Reason(rrt.reason.value) if rrt.reason is not None else field.reason
        metrics = replace(fm, planning_time_ms=(time.perf_counter() - t0) * 1e3)
        return replace(field, reason=reason, metrics=metrics, stages=stages,
                       planner=f"{field.planner}+rrt_connect")
    out = rrt.path
    err = np.degrees(out[-1] - field.goal)
    metrics = replace(
        fm,
        planning_time_ms=(time.perf_counter() - t0) * 1e3,
        validation_time_ms=fm.validation_time_ms + rrt.validation_time_ms,
        joint_error_deg=err.tolist(),
        total_error_deg=float(np.linalg.norm(err)),
        exact_finish=False,
        min_clearance_m=rrt.min_clearance_m,
        path_length_rad=rrt.path_length_rad,
        checked_configurations=fm.checked_configurations + rrt.evaluations,
    )
    return replace(field, status=Status.REACHED, reason=None, waypoints=out, metrics=metrics,
                   stages=stages, planner=f"{field.planner}+rrt_connect")


def _fallback_stage_metrics(rrt: FallbackResult) -> dict:
    """The fallback stage's figures as plain values (what a response shows per stage)."""
    return {
        "status": rrt.status.value,
        "reason": rrt.reason.value if rrt.reason is not None else None,
        "planning_time_ms": rrt.planning_time_ms,
        "search_time_ms": rrt.search_time_ms,
        "shortcut_time_ms": rrt.shortcut_time_ms,
        "validation_time_ms": rrt.validation_time_ms,
        "iterations": rrt.iterations,
        "nodes": rrt.nodes,
        "evaluations": rrt.evaluations,
        "raw_length_rad": rrt.raw_length_rad,
        "path_length_rad": rrt.path_length_rad,
        "min_clearance_m": rrt.min_clearance_m,
        "margin_m": rrt.margin_m,
        "seed": rrt.seed,
    }


def _field_stage(
    robot: RobotModel,
    model: CollisionModel,
    q_start: np.ndarray,
    q_goal: np.ndarray,
    settings: PlannerSettings,
    t0: float,
    budget_s: float,
    trace: bool,
    simplify_tolerance: float,
    validate: bool,
) -> PlanResult:
    """The potential-field plan (APF or IAPF) in ``model``, validated."""
    ch = robot.chain
    lp = settings.loop
    prm = loop_params(settings, budget_s - (time.perf_counter() - t0))  # what is left of it
    n_buf = lp.max_iterations + 2
    path = np.empty((n_buf, robot.nq))
    ncap = len(model.world.cap_radius)
    tr = np.full((n_buf, TRACE_FIXED + ncap), np.nan)
    clear = np.empty(n_buf)
    escape_count = lp.max_escapes if lp.escape else 0
    status, reason, n_path, iterations, escapes, field_error = run(
        model.world, model.ws, prm, ch.point_joint, ch.point_local, robot.lower, robot.upper,
        q_start, q_goal, _probes(lp.seed, escape_count, robot.nq), trace, path, tr, clear,
    )
    t_loop = time.perf_counter()
    field_end = path[n_path - 1].copy()
    waypoints = path[:n_path]
    exact = False
    if status == REACHED and lp.exact_finish and not np.array_equal(field_end, q_goal):
        # the same rule and margin as every step of the loop
        exact = model.certify(field_end, q_goal, lp.safety_margin,
                              max_depth=DEFAULT_MAX_DEPTH) is not None
        if exact:
            waypoints = np.vstack([waypoints, q_goal])
    t_finish = time.perf_counter()

    final_status, final_reason = Status.NOT_REACHED, _REASONS.get(reason)
    report = None
    if status == REACHED and validate:
        report = validate_path(robot, model, waypoints, tolerance=simplify_tolerance)
        if report.valid:
            final_status, final_reason = Status.REACHED, None
        else:
            final_reason = Reason.VALIDATION_FAILED
    elif status == REACHED:
        final_status, final_reason = Status.REACHED, None
    t_end = time.perf_counter()

    if report is not None:
        out = report.waypoints if report.valid else np.zeros((0, robot.nq))
    else:
        out = waypoints.copy() if final_status == Status.REACHED else np.zeros((0, robot.nq))
    end = out[-1] if len(out) else field_end
    err = np.degrees(end - q_goal)
    field_err = np.degrees(field_end - q_goal)
    metrics = PlanMetrics(
        iterations=int(iterations),
        planning_time_ms=(t_end - t0) * 1e3,
        loop_time_ms=(t_loop - t0) * 1e3,
        validation_time_ms=(t_end - t_finish) * 1e3,
        joint_error_deg=err.tolist(),
        total_error_deg=float(np.linalg.norm(err)),
        field_joint_error_deg=field_err.tolist(),
        field_total_error_deg=float(np.linalg.norm(field_err)),
        exact_finish=exact,
        min_clearance_m=(float(report.min_clearance) if report is not None
                         else float(np.min(clear[:n_path]))),
        path_length_rad=float(np.linalg.norm(np.diff(out, axis=0), axis=1).sum()) if len(out) else 0.0,
        lmt_escapes=int(escapes),
        checked_configurations=report.checked if report is not None else 0,
    )
    traces = {
        "iterates": path[:n_path].copy(),
        "goal_error": tr[:n_path, 0].copy(),
        "attraction": tr[:n_path, 1].copy(),
        "repulsion": tr[:n_path, 2].copy(),
        "escape": tr[:n_path, 3] > 0.5,
        "link_clearance": tr[:n_path, TRACE_FIXED:].copy(),
    }
    method = "apf" if settings.method == Method.APF else "iapf"
    stage = {"status": final_status.value,
             "reason": final_reason.value if final_reason is not None else None,
             **asdict(metrics)}
    return PlanResult(
        status=final_status,
        reason=final_reason,
        method=method,
        start=q_start,
        goal=q_goal,
        waypoints=out,
        metrics=metrics,
        seed=lp.seed,
        trace=traces,
        planner=method,
        stages={method: stage},
    )


__all__ = ["plan", "warm_up", "NOT_REACHED"]
