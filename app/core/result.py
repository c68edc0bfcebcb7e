"""What a planning call returns: a status, a reason, the path and its metrics."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import numpy as np


class Status(str, Enum):
    REACHED = "reached"
    NOT_REACHED = "not_reached"


class Reason(str, Enum):
    """Why a plan ended without reaching the goal."""

    LOCAL_MINIMUM = "local_minimum"
    """The field stalled (and, for IAPF, every temporary-force escape was spent)."""
    ITERATION_LIMIT = "iteration_limit"
    TIME_BUDGET = "time_budget"
    VALIDATION_FAILED = "validation_failed"
    """The path did not pass the independent collision check (never returned as a success)."""
    NODE_LIMIT = "node_limit"
    """The fallback's trees reached their node limit without connecting."""


@dataclass(frozen=True)
class PlanMetrics:
    """Numbers of one plan. Angles in degrees where the name says so, else radians/metres."""

    iterations: int
    planning_time_ms: float
    """Wall time until a validated path was in hand (loop + exact finish + validation)."""
    loop_time_ms: float
    validation_time_ms: float
    joint_error_deg: list[float]
    """Per-joint error of the returned path's last waypoint against the goal, degrees."""
    total_error_deg: float
    """Euclidean norm of ``joint_error_deg`` (the paper's 'total error')."""
    field_joint_error_deg: list[float]
    """Per-joint error where the field itself stopped (the paper's Table 7 figure), degrees."""
    field_total_error_deg: float
    exact_finish: bool
    """True when the last move went straight onto the goal (certified collision-free)."""
    min_clearance_m: float
    """Smallest link-obstacle clearance along the path (coal, at the checked configurations)."""
    path_length_rad: float
    """Sum of the joint-space lengths of the path's segments, radians."""
    lmt_escapes: int
    """How many times the temporary force F_t was triggered."""
    checked_configurations: int
    """How many configurations the validator evaluated with coal."""


@dataclass(frozen=True)
class PlanResult:
    """A plan. ``waypoints`` is (W, n) radians and only non-empty when ``status`` is reached."""

    status: Status
    reason: Reason | None
    method: str
    start: np.ndarray
    goal: np.ndarray
    waypoints: np.ndarray
    metrics: PlanMetrics
    seed: int
    trace: dict[str, np.ndarray] = field(default_factory=dict, repr=False)
    """Per-iteration curves for plots, one row per iterate (``iterates``), also when not
    reached: ``goal_error`` (rad), ``attraction`` and ``repulsion`` (|Gamma_a|, |Gamma_r|),
    ``escape`` (bool: the temporary force acted on the step from that iterate) and
    ``link_clearance`` (iterates x capsules, m; with ``trace=True`` over every obstacle, else
    over the near ones, inf where none is near)."""
    planner: str = ""
    """What produced ``waypoints``: ``"iapf"``, ``"apf"``, or ``"iapf+rrt_connect"`` when the
    field stopped short and the fallback found the path."""
    stages: dict[str, dict] = field(default_factory=dict)
    """Each stage's own figures, keyed by planner (``"iapf"``, ``"rrt_connect"``): status,
    reason and timings; the field's are its ``PlanMetrics`` fields."""

    @property
    def reached(self) -> bool:
        return self.status == Status.REACHED
