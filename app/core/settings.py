"""The planners' parameters: frozen, typed, documented, checked once.

Distances in the workspace are metres, distances in joint space radians. Forces and torques are
in the field's own units (the paper's ``U_max`` scale); only their ratios and the step law turn
them into motion. The defaults are tuned for the EC63 on the paper's Table 6 scene and on
random canopies (``docs/planner.md``, "Defaults for the EC63"; the service-visible ones are
defined once in ``app.core.defaults``); the 2-D experiments use Table 3's values.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from enum import IntEnum

import numpy as np

from app.core import defaults
from app.core.errors import SettingsError
from app.core.planning.fields import iapf_k_r3


class Method(IntEnum):
    """Which planner the loop runs; the value is what the compiled kernel reads."""

    APF = 0
    IAPF = 1


def _check(name: str, value: float, lo: float, hi: float, *, lo_open: bool = False) -> None:
    ok = (lo < value if lo_open else lo <= value) and value <= hi and math.isfinite(value)
    if not ok:
        bracket = "(" if lo_open else "["
        raise SettingsError(f"must be in {bracket}{lo}, {hi}], got {value!r}", field=name)


D0_MAX = 10.0
"""Largest influence distance ``d_0`` the settings accept (metres on the arm, plane units in
2-D). Wide enough for Table 3's d_0 = 5 on the paper's 10 x 10 plane (section 4.1), which the
reproduction's plane runs use; the arm is bounded tighter where requests come in (the API's
``d_0`` is at most 0.5 m), so no arm request can reach this bound."""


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
    d_0: float = defaults.INFLUENCE_DISTANCE
    """Influence distance of an obstacle, metres (surface to surface)."""

    def __post_init__(self) -> None:
        _check("k_a", self.k_a, 0.0, 1e6, lo_open=True)
        _check("k_r", self.k_r, 0.0, 1e6)
        _check("d_0", self.d_0, 0.0, D0_MAX, lo_open=True)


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
    d_0: float = defaults.INFLUENCE_DISTANCE
    """Influence distance of an obstacle, metres (surface to surface)."""
    cartesian_attraction: bool = False
    """Research only (the reproduction's ablation): apply the attraction as APF does, at every
    frame origin and the tool through J^T with IAPF's magnitude of each point's distance to
    its goal position (metres), instead of on the joint error (the paper's IAPF)."""

    def __post_init__(self) -> None:
        _check("k_a", self.k_a, 0.0, 1e6)
        _check("u_a_max", self.u_a_max, 0.0, 1e6)
        _check("k_a1", self.k_a1, 0.0, 1e6, lo_open=True)
        _check("k_a2", self.k_a2, 0.0, 1e3)
        _check("goal_blend", self.goal_blend, 0.0, 1.0)
        _check("u_r_max", self.u_r_max, 0.0, 1e6)
        _check("k_r1", self.k_r1, 0.0, 1e6, lo_open=True)
        _check("k_r2", self.k_r2, 0.0, 1e3)
        _check("d_0", self.d_0, 0.0, D0_MAX, lo_open=True)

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
    max_step: float = defaults.MAX_STEP
    """Cap on one step's norm over the joints, radians."""
    goal_tolerance: float = defaults.GOAL_TOLERANCE
    """Stop when the joint error norm is at most this, radians (the paper's ~1 deg)."""
    max_iterations: int = defaults.MAX_ITERATIONS
    """Iteration limit; reaching it ends the plan with reason ``iteration_limit``."""
    safety_margin: float = defaults.SAFETY_MARGIN
    """Minimum clearance a step may leave between any link and any obstacle, metres."""
    self_influence: float = 0.005
    """Two of the arm's own links repel each other within this distance, metres (the field's
    d_0 for self pairs). Small on purpose: the EC63's wrist holds two enabled pairs 8 mm and
    one 3.5 mm apart by construction, and a larger influence would push on them constantly."""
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
    escape_gain: float = 2.0
    """|F_t| as a multiple of |Gamma_a|. The paper makes them equal (1.0, what the plane
    reproduction uses); twice the attraction escapes 33 of issue 8's 50 hard canopies against
    31 (docs/planner.md), and no variant of duration or count did better."""
    max_escapes: int = 12
    """How many times F_t may be triggered before the plan ends with ``local_minimum``."""
    exact_finish: bool = defaults.EXACT_FINISH
    """Finish on the goal exactly when the straight remaining move is certified free."""
    seed: int = defaults.SEED
    """Seed of the escape directions' private random generator."""

    def __post_init__(self) -> None:
        _check("eta", self.eta, 0.0, 1e3, lo_open=True)
        _check("max_step", self.max_step, 0.0, 1.0, lo_open=True)
        _check("goal_tolerance", self.goal_tolerance, 0.0, 1.0, lo_open=True)
        _check("max_iterations", self.max_iterations, 1, 1_000_000)
        _check("safety_margin", self.safety_margin, 0.0, 0.5)
        _check("self_influence", self.self_influence, 0.0, 0.5)
        _check("max_backtracks", self.max_backtracks, 0, 30)
        _check("stall_window", self.stall_window, 2, 10_000)
        _check("stall_progress", self.stall_progress, 0.0, 10.0)
        _check("escape_iterations", self.escape_iterations, 1, 10_000)
        _check("escape_gain", self.escape_gain, 0.0, 100.0)
        _check("escape_distance", self.escape_distance, 0.0, 1e3, lo_open=True)
        _check("max_escapes", self.max_escapes, 0, 10_000)
        _check("seed", self.seed, 0, 2**63 - 1)


@dataclass(frozen=True)
class RRTSettings:
    """RRT-Connect and shortcutting. Joint-space quantities in radians, clearances in metres."""

    step: float = 0.5
    """Longest edge added by one extension, radians (Euclidean norm over the joints)."""
    connect: bool = True
    """RRT-Connect's greedy CONNECT (extend the other tree towards the new node until it is
    reached or trapped); False: a single extension per iteration (RRT-ExtExt)."""
    balance: bool = True
    """Extend the smaller tree with each sample (the trees only alternate while equal)."""
    halvings: int = 0
    """How many times a move that is not free is retried at half its length before the
    extension counts as trapped (0: RRT-Connect as published)."""
    goal_bias: float = 0.0
    """Probability that a sample is the other tree's root instead of a uniform draw."""
    max_nodes: int = 20_000
    """Most nodes of both trees together; reaching it ends with reason ``node_limit``."""
    margin: float = 0.002
    """Clearance every node and every point of every edge keeps, metres. When the start or the
    goal is closer than this to an obstacle (but clear of it) the margin is lowered to half of
    that end's clearance, so the path can leave it."""
    sample_padding: float | None = 1.5
    """Samples are uniform in the box spanned by start and goal grown by this much per joint
    (radians), within the joint limits; None samples the whole joint-limit box (the EC63's
    +-2 pi wrist joints make that mostly wasted space)."""
    max_depth: int = 24
    """Most halvings when certifying one edge (an edge needing more is refused)."""
    seed: int = 0
    """Seed of the private generators of the samples and of the shortcut points."""
    shortcut_greedy: bool = True
    """Before the random shortcuts, one greedy pass: from each vertex, the farthest later
    vertex a certified chord reaches (tried from the far end down). A blocked chord is refused
    after a few evaluations, so this removes most of the detours for the cost of certifying
    the chords kept once; the random chords then work on a path of fewer vertices."""
    shortcut_iterations: int = 15
    """Random shortcut attempts after a path is found and the greedy pass (0: none). A random
    chord may start and end inside segments, which the greedy pass cannot; after it, 15 give
    the length 50 gave alone (issue 14, bench_hard's fallback scenes: 0.755 of the raw length
    against 0.754) for half the kernel evaluations, and half the waypoints."""
    shortcut_margin: float = 0.01
    """Clearance a chord spliced in by a shortcut keeps, metres (at least ``margin``). Above
    ``margin`` so that shortcuts do not pull the path tight against the foliage: the path is
    safer to execute and cheaper to validate (measured in bench/bench_hard.py's runs: 1 cm
    costs 1 % of path length and saves ~1 ms of coal validation against 2 mm)."""
    check_every: int = 16
    """Iterations between two reads of the clock inside the compiled loops."""
    validation_reserve_s: float = 0.015
    """Seconds of ``plan_fallback``'s budget kept for the coal validation, which is never cut
    short: the search and the random shortcuts stop that much before the budget ends (but get
    at least half of it); the greedy shortcut pass may run into it, since it makes the
    validation cheaper. Validation took 3.5 ms median, ~10 ms at worst, on issue 8's scenes."""

    def __post_init__(self) -> None:
        _check("rrt.step", self.step, 0.0, 10.0, lo_open=True)
        _check("rrt.halvings", self.halvings, 0, 20)
        _check("rrt.goal_bias", self.goal_bias, 0.0, 1.0)
        _check("rrt.max_nodes", self.max_nodes, 2, 10_000_000)
        _check("rrt.margin", self.margin, 0.0, 0.5)
        if self.sample_padding is not None:
            _check("rrt.sample_padding", self.sample_padding, 0.0, 100.0)
        _check("rrt.max_depth", self.max_depth, 1, 60)
        _check("rrt.seed", self.seed, 0, 2**63 - 1)
        _check("rrt.shortcut_iterations", self.shortcut_iterations, 0, 1_000_000)
        _check("rrt.shortcut_margin", self.shortcut_margin, 0.0, 0.5)
        _check("rrt.check_every", self.check_every, 1, 1_000_000)
        _check("rrt.validation_reserve_s", self.validation_reserve_s, 0.0, 3600.0)
        integers = ("halvings", "max_nodes", "max_depth", "seed", "shortcut_iterations",
                    "check_every")
        for name in integers:
            if not isinstance(getattr(self, name), (int, np.integer)):
                raise SettingsError("must be an integer", field=f"rrt.{name}")


@dataclass(frozen=True)
class PlannerSettings:
    """Everything one planning call needs besides the robot, the scene and the two ends."""

    method: Method = Method.IAPF
    apf: APFFieldSettings = field(default_factory=APFFieldSettings)
    iapf: IAPFFieldSettings = field(default_factory=IAPFFieldSettings)
    loop: LoopSettings = field(default_factory=LoopSettings)
    rrt: RRTSettings = field(default_factory=RRTSettings)
    fallback: bool = defaults.FALLBACK
    """When IAPF ends not reached, spend what is left of the budget on RRT-Connect (on the
    same certified geometry) and return its shortened, validated path. False: the field only,
    as in the paper (for research). Classic APF never falls back: it is the baseline."""
    field_budget_share: float = 0.5
    """With ``fallback`` on, the share of ``time_budget_s`` the field may use before the
    fallback gets the rest (the field fails fast on the hard cases, but is cut here if not)."""
    time_budget_s: float = 1.0
    """Wall-clock budget of the whole plan (field, fallback, validation), seconds; reaching it
    ends with reason ``time_budget``."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "method", Method(self.method))
        _check("time_budget_s", self.time_budget_s, 0.0, 3600.0, lo_open=True)
        _check("field_budget_share", self.field_budget_share, 0.0, 1.0, lo_open=True)

    @property
    def influence(self) -> float:
        """The active method's obstacle influence distance d_0, metres."""
        return self.apf.d_0 if self.method == Method.APF else self.iapf.d_0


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
        if group in ("method", "time_budget_s", "fallback", "field_budget_share"):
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
