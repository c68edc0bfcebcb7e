"""The planners' parameters: frozen, typed, documented, checked once.

Distances in the workspace are metres, distances in joint space radians. Forces and torques are
in the field's own units (the paper's ``U_max`` scale); only their ratios and the step law turn
them into motion. The defaults are tuned for the EC63 on the paper's Table 6 scene and on
random canopies (see ``docs/parameters.md``); the 2-D experiments use Table 3's values.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from enum import IntEnum

import numpy as np

from app.core.errors import SettingsError
from app.core.fields import iapf_k_r3


class Method(IntEnum):
    """Which planner the loop runs; the value is what the compiled kernel reads."""

    APF = 0
    IAPF = 1


def _check(name: str, value: float, lo: float, hi: float, *, lo_open: bool = False) -> None:
    ok = (lo < value if lo_open else lo <= value) and value <= hi and math.isfinite(value)
    if not ok:
        bracket = "(" if lo_open else "["
        raise SettingsError(f"must be in {bracket}{lo}, {hi}], got {value!r}", field=name)


@dataclass(frozen=True)
class APFFieldSettings:
    """Classic APF (Khatib 1986) on the manipulator.

    Attraction ``F_a = -k_a (O_i - O_i,goal)`` at every frame origin ``O_i`` (and the tool
    point), mapped through ``J_Oi^T``; repulsion ``k_r (1/d - 1/d_0)/d^2`` at the nearest point
    of each link to each obstacle, mapped through ``J_Pm^T``.
    """

    k_a: float = 200.0
    """Attractive gain, force per metre of frame-origin error."""
    k_r: float = 0.003
    """Repulsive gain (force times metre squared)."""
    d_0: float = 0.04
    """Influence distance of an obstacle, metres (surface to surface)."""

    def __post_init__(self) -> None:
        _check("k_a", self.k_a, 0.0, 1e6, lo_open=True)
        _check("k_r", self.k_r, 0.0, 1e6)
        _check("d_0", self.d_0, 0.0, 2.0, lo_open=True)


@dataclass(frozen=True)
class IAPFFieldSettings:
    """IAPF: sigmoid-step attraction in joint space, anti-S bounded repulsion.

    Attraction acts on the configuration error ``dTheta = |Theta - Theta_goal|`` (radians);
    repulsion at the nearest link points, bounded by ``u_r_max``. Table 3's plane values are
    rescaled here to the arm: the repulsion's half-force distance ``k_r2 / k_r1`` is 0.015 m
    and its influence ``d_0`` 0.04 m (Table 3: 2 and 5 on a 10 x 10 plane, the same shape);
    the attraction's step sits at ``k_a2 / k_a1`` = 0.05 rad (2.9 deg) of joint error, so the
    pull is strongest just outside the stop tolerance, where an obstacle near the goal would
    otherwise hold the arm off (TPNR).
    """

    k_a: float = 8.0
    """Quadratic attractive gain, torque per radian."""
    u_a_max: float = 10.0
    """Height of the attractive sigmoid step (Table 3: 50 on the plane)."""
    k_a1: float = 100.0
    """Steepness of the attractive step, 1/rad."""
    k_a2: float = 5.0
    """Offset of the attractive step (Table 3: 10); centre at k_a2/k_a1 rad."""
    goal_blend: float = 0.002
    """Radius (rad) inside which the step's pull ramps to zero so the force vanishes at the goal."""
    u_r_max: float = 50.0
    """Bound of the repulsive force (Table 3: 50)."""
    k_r1: float = 533.0
    """Steepness of the anti-S repulsion, 1/m."""
    k_r2: float = 8.0
    """Offset of the anti-S repulsion (Table 3: 8); half force at k_r2/k_r1 m."""
    d_0: float = 0.04
    """Influence distance of an obstacle, metres (surface to surface)."""

    def __post_init__(self) -> None:
        _check("k_a", self.k_a, 0.0, 1e6)
        _check("u_a_max", self.u_a_max, 0.0, 1e6)
        _check("k_a1", self.k_a1, 0.0, 1e6, lo_open=True)
        _check("k_a2", self.k_a2, 0.0, 1e3)
        _check("goal_blend", self.goal_blend, 0.0, 1.0)
        _check("u_r_max", self.u_r_max, 0.0, 1e6)
        _check("k_r1", self.k_r1, 0.0, 1e6, lo_open=True)
        _check("k_r2", self.k_r2, 0.0, 1e3)
        _check("d_0", self.d_0, 0.0, 2.0, lo_open=True)

    @property
    def k_r3(self) -> float:
        """Compensation constant making U_r(d_0) = 0 (derived, Table 3 prints ~100)."""
        return iapf_k_r3(self.u_r_max, self.k_r1, self.k_r2, self.d_0)


@dataclass(frozen=True)
class LoopSettings:
    """The update law, the stop rule, stall detection and the escape (shared by both planners).

    Update: ``Theta <- Theta + eta * Gamma``, the step's norm capped at ``max_step``; a step that
    would bring any link closer than ``safety_margin`` to an obstacle is halved (up to
    ``max_backtracks`` times) and otherwise refused, which counts as a stall.
    Stop: joint error ``|Theta - Theta_goal| <= goal_tolerance``.
    Stall: over the last ``stall_window`` iterations the configuration moved (net) less than
    ``stall_progress`` times the smaller of the joint error and ``stall_window * max_step``,
    or no step could be taken. With ``escape`` on (IAPF) a stall adds the temporary force ``F_t`` for
    ``escape_iterations`` iterations or ``escape_distance`` of motion, whichever comes first, at
    most ``max_escapes`` times; otherwise the plan ends
    with reason ``local_minimum``.
    """

    eta: float = 0.01
    """Step gain, radians per unit of joint torque."""
    max_step: float = 0.01
    """Cap on one step's norm over the joints, radians."""
    goal_tolerance: float = math.radians(1.0)
    """Stop when the joint error norm is at most this, radians (the paper's ~1 deg)."""
    max_iterations: int = 3000
    """Iteration limit; reaching it ends the plan with reason ``iteration_limit``."""
    safety_margin: float = 0.005
    """Minimum clearance a step may leave between any link and any obstacle, metres."""
    max_backtracks: int = 6
    """How many times a step that would violate ``safety_margin`` is halved before a stall."""
    stall_window: int = 15
    """Iterations over which progress is measured for stall detection."""
    stall_progress: float = 0.05
    """Least net motion over the window, as a fraction of the joint error, that is no stall."""
    escape: bool = True
    """Add the temporary force F_t on a stall (IAPF); off for classic APF."""
    escape_iterations: int = 25
    """Most iterations F_t acts once triggered."""
    escape_distance: float = 0.25
    """F_t stops once the steps under it add up to this much motion (rad; plane units in 2-D):
    the escape's length then does not depend on the step size."""
    escape_gain: float = 1.0
    """|F_t| as a multiple of |Gamma_a| (the paper: equal, 1.0)."""
    max_escapes: int = 12
    """How many times F_t may be triggered before the plan ends with ``local_minimum``."""
    exact_finish: bool = True
    """Finish on the goal exactly when the straight remaining move is certified free."""
    seed: int = 0
    """Seed of the escape directions' private random generator."""

    def __post_init__(self) -> None:
        _check("eta", self.eta, 0.0, 1e3, lo_open=True)
        _check("max_step", self.max_step, 0.0, 1.0, lo_open=True)
        _check("goal_tolerance", self.goal_tolerance, 0.0, 1.0, lo_open=True)
        _check("max_iterations", self.max_iterations, 1, 1_000_000)
        _check("safety_margin", self.safety_margin, 0.0, 0.5)
        _check("max_backtracks", self.max_backtracks, 0, 30)
        _check("stall_window", self.stall_window, 2, 10_000)
        _check("stall_progress", self.stall_progress, 0.0, 10.0)
        _check("escape_iterations", self.escape_iterations, 1, 10_000)
        _check("escape_gain", self.escape_gain, 0.0, 100.0)
        _check("escape_distance", self.escape_distance, 0.0, 1e3, lo_open=True)
        _check("max_escapes", self.max_escapes, 0, 10_000)
        _check("seed", self.seed, 0, 2**63 - 1)


@dataclass(frozen=True)
class PlannerSettings:
    """Everything one planning call needs besides the robot, the scene and the two ends."""

    method: Method = Method.IAPF
    apf: APFFieldSettings = field(default_factory=APFFieldSettings)
    iapf: IAPFFieldSettings = field(default_factory=IAPFFieldSettings)
    loop: LoopSettings = field(default_factory=LoopSettings)
    time_budget_s: float = 1.0
    """Wall-clock budget of the loop, seconds; reaching it ends with reason ``time_budget``."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "method", Method(self.method))
        _check("time_budget_s", self.time_budget_s, 0.0, 3600.0, lo_open=True)

    @property
    def influence(self) -> float:
        """The active method's obstacle influence distance d_0, metres."""
        return self.apf.d_0 if self.method == Method.APF else self.iapf.d_0

    def pack(self) -> np.ndarray:
        """The numbers the compiled loop reads, in the order ``app.core.loop`` unpacks them."""
        a, i, lp = self.apf, self.iapf, self.loop
        return np.array(
            [
                float(self.method),
                a.k_a, a.k_r, a.d_0,
                i.k_a, i.u_a_max, i.k_a1, i.k_a2, i.goal_blend, i.u_r_max, i.k_r1, i.k_r2, i.d_0,
                lp.eta, lp.max_step, lp.goal_tolerance, float(lp.max_iterations),
                lp.safety_margin, float(lp.max_backtracks), float(lp.stall_window),
                lp.stall_progress, 1.0 if lp.escape else 0.0, float(lp.escape_iterations),
                lp.escape_gain, float(lp.max_escapes), self.time_budget_s, lp.escape_distance,
            ],
            dtype=np.float64,
        )


def apf_defaults() -> PlannerSettings:
    """Classic APF as the paper's baseline: no temporary force, its own tuned step."""
    return PlannerSettings(
        method=Method.APF, loop=LoopSettings(escape=False)
    )


def iapf_defaults() -> PlannerSettings:
    """IAPF with the defaults above."""
    return PlannerSettings(method=Method.IAPF)


def with_overrides(settings: PlannerSettings, **groups: dict) -> PlannerSettings:
    """A copy with fields replaced per group: ``with_overrides(s, loop={"max_step": 0.01})``.

    Unknown groups or fields raise ``SettingsError`` naming them (typos never pass silently).
    """
    out = settings
    for group, values in groups.items():
        if group in ("method", "time_budget_s"):
            out = replace(out, **{group: values})
            continue
        current = getattr(out, group, None)
        if current is None or not hasattr(current, "__dataclass_fields__"):
            raise SettingsError("unknown settings group", field=group)
        known = {f.name for f in fields(current)}
        for name in values:
            if name not in known:
                raise SettingsError("unknown setting", field=f"{group}.{name}")
        out = replace(out, **{group: replace(current, **values)})
    return out
