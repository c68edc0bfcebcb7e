"""The inspection routes' jobs (``/v1/fk``, ``/v1/ik``, ``/v1/check``): the validated request
plus what the service adds, as ``app.api.jobs`` does for ``/plan``.

Light on purpose (pydantic and the settings only): the web process imports it, never the
numerical core. The worker side is ``app.api.inspect_worker``, sent through
``app.api.inspect_tasks``.
"""

from __future__ import annotations

from dataclasses import dataclass

from app.api.settings import ServiceSettings
from app.models.inspect import CheckRequest, FKRequest, IKRequest
from app.models.plan import SceneSpec

PER_CONFIGURATION_S = 0.005
"""Seconds of hard timeout added per configuration of a request."""

PER_PRIMITIVE_S = 0.005
"""... per scene primitive: coal's model of a request is built body by body, and a fresh
worker spends ~3 ms per body adding 2000 of them (Pinocchio's ``addGeometryObject`` grows an
n x n pair table each time)."""

PER_PAIR_S = 1e-5
"""... per configuration and primitive (coal's distances to the primitives near the arm)."""


@dataclass(frozen=True, kw_only=True)
class _InspectJob:
    """What every inspection job carries besides its request."""

    robot: str
    """The shipped robot model the worker loads."""
    clamp_tol: float
    """Radians: a configuration this far outside a joint limit is clamped (``/v1/check``,
    ``/v1/ik``'s start)."""
    timeout_s: float
    """Hard wall-clock timeout in the worker, seconds: the longest plan the service accepts
    (``max_time_budget_ms``) and its margin, plus what the request's size adds
    (``PER_CONFIGURATION_S``, ``PER_PRIMITIVE_S``, ``PER_PAIR_S``)."""
    queue_timeout_s: float
    """Longest the job waits for a free worker, seconds (then 503 ``queue_timeout``)."""


@dataclass(frozen=True, kw_only=True)
class FKJob(_InspectJob):
    """One ``/v1/fk`` request as the worker receives it."""

    request: FKRequest


@dataclass(frozen=True, kw_only=True)
class IKJob(_InspectJob):
    """One ``/v1/ik`` request as the worker receives it."""

    request: IKRequest


@dataclass(frozen=True, kw_only=True)
class CheckJob(_InspectJob):
    """One ``/v1/check`` request as the worker receives it."""

    request: CheckRequest


def _common(settings: ServiceSettings, configurations: int, scene) -> dict:
    primitives = len(scene.spheres) + len(scene.segments) + len(scene.boxes)
    return dict(
        robot=settings.robot,
        clamp_tol=settings.clamp_tol_rad,
        timeout_s=(settings.max_time_budget_ms + settings.timeout_margin_ms) / 1000.0
        + PER_CONFIGURATION_S * configurations + PER_PRIMITIVE_S * primitives
        + PER_PAIR_S * configurations * primitives,
        queue_timeout_s=settings.queue_timeout_ms / 1000.0,
    )


def fk_job_from_request(request: FKRequest, settings: ServiceSettings) -> FKJob:
    """The job of a ``/v1/fk`` request."""
    n = 1 if request.configurations is None else len(request.configurations)
    return FKJob(request=request, **_common(settings, n, SceneSpec()))


def ik_job_from_request(request: IKRequest, settings: ServiceSettings) -> IKJob:
    """The job of a ``/v1/ik`` request (at most 8 branches: a configuration's time each)."""
    return IKJob(request=request, **_common(settings, 8, request.scene))


def check_job_from_request(request: CheckRequest, settings: ServiceSettings) -> CheckJob:
    """The job of a ``/v1/check`` request."""
    n = 1 if request.path is None else len(request.path)
    return CheckJob(request=request, **_common(settings, n, request.scene))
