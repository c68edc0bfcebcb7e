"""A validated request as a job for a worker process: the request and what the service adds.

The route turns a ``PlanRequest`` (or a ``CycleRequest``) into a job here: the request itself,
plus what only the service knows, each computed once in this module: the robot, the time
budget of each plan after the service's default and cap, the clamp tolerance, the sample cap
and the hard timeout the pool puts on the job. The worker (``app.api.worker``) maps the
request onto the core (``app.api.convert``) and plans it.

Light on purpose (pydantic and the settings only): the web process imports it, never the
numerical core.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from types import SimpleNamespace

from app.api.settings import ServiceSettings
from app.core.errors import SettingsError, ShapeError
from app.models import PlanRequest
from app.models.cycle import CycleRequest


def _rebuilt(cls, model, request: dict, rest: dict) -> "_Job":
    """A job from its pickled parts (``_Job.__reduce__``): the request validated again from
    its plain types."""
    return cls(request=model.model_validate(request), **rest)


@dataclass(frozen=True, kw_only=True)
class _Job:
    """What every planning job carries besides its request.

    A job crosses to its worker pickled, and pickle would copy the request's models one object
    at a time (a hard canopy's 52 obstacle models: 0.25 ms to pickle in the web process, 0.28
    ms to unpickle in the worker). It crosses as the request's plain types
    (``model_dump``, 0.10 ms with their pickling) and is validated again in the worker (0.20 ms
    with the unpickling): the models' validators only check, so the request is the same."""

    def __reduce__(self):
        request = self.request  # type: ignore[attr-defined]
        rest = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "request"}
        return _rebuilt, (type(self), type(request), request.model_dump(), rest)

    robot: str
    """The shipped robot model the worker plans for."""
    time_budget_s: float
    """Budget of each plan (IK plus planning), seconds: the request's or the service's default,
    at most the service's cap."""
    clamp_tol: float
    """Radians: a start or goal this far outside a joint limit is clamped."""
    max_samples: int
    """Most dense samples (``motion.sample_dt``) the response may carry."""
    max_response_bytes: int = 32 * 1024 * 1024
    """Largest answer, bytes, estimated before serialising (larger: 422)."""
    max_motion_s: float = 600.0
    """Longest a planned motion may last, seconds (slower: 422 ``motion_too_slow``)."""
    timeout_s: float
    """Hard wall-clock timeout of the job in its worker, seconds (the pool kills it after)."""
    queue_timeout_s: float
    """Longest the job waits for a free worker, seconds (then 503 ``queue_timeout``)."""


@dataclass(frozen=True, kw_only=True)
class PlanJob(_Job):
    """One ``/plan`` request as the worker receives it."""

    request: PlanRequest

    @property
    def seed(self) -> int | None:
        """The request's ``planner.seed`` (None: the default)."""
        return self.request.planner.seed


@dataclass(frozen=True, kw_only=True)
class CycleJob(_Job):
    """One ``/plan/cycle`` request as the worker receives it (``time_budget_s`` per motion)."""

    request: CycleRequest
    cycle_budget_s: float
    """Budget of the whole cycle, seconds (``total_time_budget_ms`` or the service's default,
    at most its cap): the worker's clock for the job (``app.core.clock``)."""

    @property
    def seed(self) -> int | None:
        return self.request.planner.seed


@dataclass(frozen=True, slots=True)
class Answer:
    """A job's answer as its worker sends it back: serialised there as the route's response
    model (``app.api.worker.plan_answer`` writes a plan's from its plain types, which the
    tests hold to be exactly a ``PlanResponse``; ``cycle_answer`` validates a cycle's), so the
    web process only forwards bytes.

    Why in the worker (issue 14): the answer as plain JSON types (tens of thousands of floats
    for a timed motion) was pickled by the worker, unpickled on the event loop, validated and
    serialised again in a thread: ~0.7 ms of the web process's CPU and a thread hop per
    request for the paper scene, a large answer's unpickling held the event loop. Bytes cross
    the pipe as one copy, and the worker has no event loop to hold.
    """

    content: bytes
    """The JSON body, as pydantic's serialiser writes the response model (``model_dump_json``,
    or ``pydantic_core.to_json`` on the same plain types); a plan's ``diagnostics`` only when
    the request asked for them."""
    summary: SimpleNamespace
    """What the route logs and counts (``app.api.logs.note``, ``app.api.metrics.observe``),
    under the response model's names: a plan's ``status``, ``reason``, ``metrics``
    (``planning_time_ms``, ``worker_time_ms``) and ``diagnostics`` (its stage times, also when
    they are not sent); a cycle's ``picked``, ``skipped`` and times."""


def _time_budget_s(budget_ms: float | None, settings: ServiceSettings, *,
                   default_ms: float | None = None, cap_ms: float | None = None,
                   field: str = "time_budget_ms") -> float:
    """The request's budget (ms, None: the service's default) in seconds, or ``SettingsError``
    past the service's cap (in ms, the field's unit). Defaults: ``planner.time_budget_ms``'s
    default and cap."""
    default_ms = settings.time_budget_ms if default_ms is None else default_ms
    cap_ms = settings.max_time_budget_ms if cap_ms is None else cap_ms
    budget_ms = default_ms if budget_ms is None else budget_ms
    if budget_ms > cap_ms:
        raise SettingsError(
            f"must be at most {cap_ms:g} ms on this service, got {budget_ms:g} ms",
            field=field,
        )
    return budget_ms / 1000.0


def job_from_request(request: PlanRequest, settings: ServiceSettings) -> PlanJob:
    """The job of a ``/plan`` request. Raises ``SettingsError`` past the service's budget cap.

    Its hard timeout is the plan's budget plus ``timeout_margin_ms``.
    """
    budget_s = _time_budget_s(request.planner.time_budget_ms, settings)
    return PlanJob(
        robot=settings.robot,
        request=request,
        time_budget_s=budget_s,
        clamp_tol=settings.clamp_tol_rad,
        max_samples=settings.max_samples,
        max_motion_s=settings.max_motion_s,
        max_response_bytes=settings.max_response_bytes,
        timeout_s=budget_s + settings.timeout_margin_ms / 1000.0,
        queue_timeout_s=settings.queue_timeout_ms / 1000.0,
    )


def cycle_job_from_request(request: CycleRequest, settings: ServiceSettings) -> CycleJob:
    """The job of a ``/plan/cycle`` request. Raises ``SettingsError`` past the service's budget
    caps (a motion's, the whole cycle's) and ``ShapeError`` (field ``fruits``) past its
    ``max_fruits``.

    Its hard timeout follows from the cycle's total budget (issue 15; it was 3 x fruits x the
    motion budget, up to 10 minutes): the total, ``cycle_fruit_extra_ms`` for the fruit in
    progress when it runs out, and ``timeout_margin_ms``.
    """
    if len(request.fruits) > settings.max_fruits:
        raise ShapeError(f"{len(request.fruits)} fruits; at most {settings.max_fruits} per "
                         "request on this service", field="fruits")
    budget_s = _time_budget_s(request.planner.time_budget_ms, settings)
    total_s = _time_budget_s(request.total_time_budget_ms, settings,
                             default_ms=settings.cycle_time_budget_ms,
                             cap_ms=settings.max_cycle_time_budget_ms,
                             field="total_time_budget_ms")
    return CycleJob(
        robot=settings.robot,
        request=request,
        time_budget_s=budget_s,
        cycle_budget_s=total_s,
        clamp_tol=settings.clamp_tol_rad,
        max_samples=settings.max_samples,
        max_motion_s=settings.max_motion_s,
        max_response_bytes=settings.max_response_bytes,
        timeout_s=total_s + settings.cycle_fruit_extra_ms / 1000.0
        + settings.timeout_margin_ms / 1000.0,
        queue_timeout_s=settings.queue_timeout_ms / 1000.0,
    )
