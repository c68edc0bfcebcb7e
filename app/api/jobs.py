"""A validated request as plain data for a worker process (no pydantic, no numpy).

The route turns a ``PlanRequest`` into a ``PlanJob``: numbers and lists, the planner options
already named as the core's settings groups. The worker (``app.api.worker``) does everything
numeric with it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from app.api.settings import ServiceSettings
from app.core.errors import SettingsError
from app.models import PlanRequest


@dataclass(frozen=True)
class FruitJob:
    position: list[float]
    approach: list[float] | None
    radius: float
    approach_distance: float = 0.08
    stem: list[float] | None = None
    """Row ``[ax, ay, az, bx, by, bz, r]`` of the fruit's own stem, or None."""


@dataclass(frozen=True, kw_only=True)
class _PlannerJob:
    """What every planning job carries: the robot, the start, the scene and the options."""

    robot: str
    start: list[float]
    spheres: list[list[float]]
    """Rows ``[cx, cy, cz, r]``."""
    segments: list[list[float]]
    """Rows ``[ax, ay, az, bx, by, bz, r]``."""
    method: str
    time_budget_s: float
    clamp_tol: float
    seed: int | None = None
    loop: dict = field(default_factory=dict)
    """Overrides of ``app.core.settings.LoopSettings`` by field name."""
    field_overrides: dict = field(default_factory=dict)
    """Overrides of the method's field settings (``IAPFFieldSettings`` or ``APFFieldSettings``)."""
    top: dict = field(default_factory=dict)
    """Overrides of ``PlannerSettings``' own fields (``fallback``)."""
    motion: dict = field(default_factory=dict)
    """``MotionSpec`` as a dict: scales, smoothing, derivatives, sampling step."""


@dataclass(frozen=True, kw_only=True)
class PlanJob(_PlannerJob):
    """One planning request as the worker receives it (metres, radians, seconds)."""

    goal: list[float] | None
    fruit: FruitJob | None


def _planner_groups(opts, settings: ServiceSettings) -> dict:
    """A request's ``planner`` options as the core's settings groups, and its budget (s)."""
    budget_ms = settings.time_budget_ms if opts.time_budget_ms is None else opts.time_budget_ms
    if budget_ms > settings.max_time_budget_ms:
        raise SettingsError(
            f"must be at most {settings.max_time_budget_ms:g} ms on this service,"
            f" got {budget_ms:g}",
            field="time_budget_ms",
        )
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
    field_overrides = {"d_0": opts.d_0} if opts.d_0 is not None else {}
    top: dict = {} if opts.fallback is None else {"fallback": opts.fallback}
    return dict(method=opts.method, time_budget_s=budget_ms / 1000.0, seed=opts.seed, loop=loop,
                field_overrides=field_overrides, top=top)


def _segment_row(seg) -> list[float]:
    return [*seg.start, *seg.end, seg.radius]


def job_from_request(request: PlanRequest, settings: ServiceSettings) -> PlanJob:
    """Map a request onto the core's names. Raises ``SettingsError`` past the service's cap."""
    groups = _planner_groups(request.planner, settings)
    fruit = None
    if request.fruit is not None:
        stem = request.fruit.stem
        fruit = FruitJob(
            position=list(request.fruit.position),
            approach=list(request.fruit.approach) if request.fruit.approach is not None else None,
            radius=request.fruit.radius,
            approach_distance=request.fruit.approach_distance,
            stem=None if stem is None else _segment_row(stem),
        )
    return PlanJob(
        robot=settings.robot,
        start=list(request.start),
        goal=list(request.goal) if request.goal is not None else None,
        fruit=fruit,
        spheres=[[*s.center, s.radius] for s in request.scene.spheres],
        segments=[_segment_row(g) for g in request.scene.segments],
        clamp_tol=settings.clamp_tol_rad,
        motion=request.motion.model_dump(),
        **groups,
    )


@dataclass(frozen=True, kw_only=True)
class CycleJob(_PlannerJob):
    """One ``/plan/cycle`` request as the worker receives it; ``segments`` are the tree's and
    then every fruit's stem (obstacles throughout the cycle), ``time_budget_s`` is per motion."""

    fruits: list[FruitJob]
    order: str
    presets: dict
    fruit_obstacles: bool


def cycle_job_from_request(request, settings: ServiceSettings) -> CycleJob:
    """Map a ``CycleRequest`` onto the core's names (``SettingsError`` past the budget cap)."""
    groups = _planner_groups(request.planner, settings)
    fruits = [FruitJob(position=list(f.position),
                       approach=list(f.approach) if f.approach is not None else None,
                       radius=f.radius, approach_distance=f.approach_distance)
              for f in request.fruits]
    stems = [_segment_row(f.stem) for f in request.fruits if f.stem is not None]
    presets = {} if request.presets is None else {
        k: list(v) for k, v in request.presets.model_dump().items() if v is not None}
    return CycleJob(
        robot=settings.robot,
        start=list(request.start),
        fruits=fruits,
        spheres=[[*s.center, s.radius] for s in request.scene.spheres],
        segments=[_segment_row(g) for g in request.scene.segments] + stems,
        order=request.order,
        presets=presets,
        fruit_obstacles=request.fruit_obstacles,
        clamp_tol=settings.clamp_tol_rad,
        motion=request.motion.model_dump(),
        **groups,
    )


def run_cycle_job(job: CycleJob) -> dict:
    """``app.api.worker.cycle_job`` for the pool (see ``run_plan_job``)."""
    from app.api.worker import cycle_job

    return cycle_job(job)


def run_plan_job(job: PlanJob) -> dict:
    """``app.api.worker.plan_job`` for the pool: pickled by reference from this light module,
    so the web process never imports the numeric core (the worker imported it at warm-up)."""
    from app.api.worker import plan_job

    return plan_job(job)
