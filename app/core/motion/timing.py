"""Timed trajectories: when the arm is where, within its joint velocity and acceleration limits.

A planned path is a list of joint waypoints; a controller needs a motion: positions,
velocities and accelerations against time, starting and ending at rest. This module makes one
and proves three things about it (``docs/motion.md`` has the measurements):

**1. Limits, exactly.** The geometric path is a cubic spline ``q(s)`` through the waypoints
(chord-length parameter ``s``, radians of joint travel, natural end conditions). TOPP-RA
(``toppra``, Pham & Pham 2018) finds the fastest path speed ``s_dot`` on a grid under the
velocity limits (the URDF's) and acceleration limits (``robots/<name>.toml``), each times its
scale. Between grid points the path acceleration ``u = s_ddot`` is constant (toppra's
``ParametrizeConstAccel``; we keep the profile, not toppra's re-fitted time spline, which
overshoots the acceleration limit by 5 to 24 % on our paths). On one grid interval, with
``x = s_dot^2`` linear in ``s``,

    qdd(s) = q''(s) x(s) + q'(s) u        a quadratic in s (q'' linear, q' quadratic)
    d|qd|^2/dt = 2 qd . qdd               so |qd_j| peaks at an end or where qdd_j = 0,

so the largest ``|qd_j|`` and ``|qdd_j|`` of every interval are computed in closed form, not
sampled (``_peaks``). TOPP-RA enforces the limits at grid points only; where an interval's
interior exceeds a limit the whole motion is slowed by the exact factor ``k`` (times ``k``,
velocities ``1/k``, accelerations ``1/k^2``). ``Trajectory.peak_*_ratio`` report the result,
never above 1.

**2. Bounded deviation.** A spline through the waypoints leaves the certified straight
segments between them. Per spline piece of length ``h``, linear interpolation theory bounds the
gap to the chord: ``|q_j(s) - chord_j(s)| <= h^2/8 max|q_j''|`` (``q''`` is linear on a
piece, so its maximum is at an end). Knots are inserted along the waypoint segments
(``knot_spacing``) and wherever that bound exceeds ``max_deviation`` (rad), so the motion stays
within ``max_deviation`` of the polyline. With a scene the spline is timed unchecked first:
its executed motion (3. below) is certified anyway, and when that passes the spline's own
check would add nothing. Only when it fails does the kernel certify the spline, a piece that
fails is split and the spline refitted, and the result is timed again. After
``max_refinements`` rounds the motion falls back to stopping at every waypoint (straight
segments, each a synchronised trapezoid: always as safe as the path itself).

**3. What the controller executes is what is checked.** The controller gets points with
positions, velocities and accelerations and moves on the quintic between each two
(``motion.quintic``). The points are taken from the profile averaged over ``SMOOTHING_S``
(40 ms: TOPP-RA switches the acceleration instantly, a quintic cannot), at least every
``SMOOTHING_S / POINTS_PER_SMOOTHING``; at rest with zero acceleration at both ends. That
quintic motion (``Trajectory.executed``, which ``sample`` evaluates) is then certified by the
kernel and by coal, chord by chord within ``gap`` metres of it, and held to the joint limits
(positions, and velocities and accelerations by its exact peaks: the whole motion slowed by
the exact factor they need, typically 1-4 %). An interval that fails gets a point more.
Every waypoint has a time (``times``) at which the motion is on it (to ~1e-6 rad).

``smooth_path`` shortcuts an IAPF path before it is timed: the field's small zig-zags (up to
370 waypoints in a dense canopy) cost up to 30 s of motion when followed, ~2 s after
shortcutting (``bench/bench_timing.py``). Each shortcut is a straight joint move certified
with coal to keep ``clearance`` (default 5 mm, the planner's safety margin).

``MotionChecker`` is the check both use: the request's collision model (the arm against the
scene, its surroundings and itself; obstacles listed as ``allowed``, the fruit being picked and
its stem, may touch the tool's body and nothing else) through the one certification kernel.
Once the kernel has accepted the executed motion, coal checks that same motion independently,
chord by chord (``MotionChecker.coal``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from app.core import clock
from app.core.arrays import kernel_array
from app.core.collision import certify as K
from app.core.collision.environment import Environment
from app.core.collision.geometry import chain_arrays
from app.core.collision.scene import Scene
from app.core.collision.validate import CollisionChecker, swept_filter, swept_masks_at
from app.core.collision.world import DEFAULT_MAX_DEPTH, CollisionModel, collision_model
from app.core.defaults import MAX_MOTION_DURATION_S
from app.core.errors import MotionTooSlowError, PlannerInputError, SettingsError, ShapeError
from app.core.model.robot import RobotModel
from app.core.motion import checks, motion_check, topp
from app.core.motion.quintic import (Quintic, chord_samples, overshoot, peaks,
                                     position_violations, subdivision)

STOP_AND_GO = "stop_and_go"
"""``Trajectory.method`` when the motion stops at every waypoint (straight segments)."""
TOPPRA_SPLINE = "toppra_spline"
"""``Trajectory.method`` for TOPP-RA on a cubic spline through the waypoints."""

_DUPLICATE = 1e-12  # rad: consecutive waypoints closer than this are one
_SCALE_SLACK = 1e-9  # relative: the time scale applied on top of the exact overshoot factor
_ROUNDING = 1e-12  # relative: an overshoot this small is the arithmetic's, not the profile's
_GRID_TOLERANCE = 1e-3  # relative overshoot of an interval's interior that makes it split
_MIN_INTERVALS = 16
"""Fewest TOPP-RA grid intervals over a whole path, however short."""

_RESOLVE_ABOVE = 1.01  # time scale above which the grid is refined and TOPP-RA solved again

SHORTCUT_RESOLUTION = 0.075
"""rad (joint-space Euclidean): ``smooth_path``'s bisection for the farthest waypoint a
shortcut reaches stops once the last free and the first blocked candidates are this close:
telling waypoints apart costs full certifications of the longest candidates. With the search
halving from the far end (``checks.shortcut``), on bench_hard's canopies 0-19 (the field's
paths, 165-1111 waypoints) the smoothing's kernel evaluations go 6 897 -> 4 639 against the
doubling search at 0.05 rad it replaced, for 0.04 % more joint travel; over the paper scene
and canopies 0-49 the timed durations are 0.944-1.036 of that search's (median 1.000, sum
1.0001). 0.1 rad: 4 061 evaluations, one motion 4.98 % longer; 0.2 rad: 3 279, two over 5 %."""

_COAL_SKIN = 0.01
"""Metres beyond what a motion needs at which ``MotionChecker.coal_near`` still gives coal a
pair. Coal's verdict needs none (the filter is conservative); the skin lets a later motion
near the first (a refinement round, the retreat) reuse the checker. Each pair coal reads costs
~0.2 us an evaluation: on Table 6 a 5 cm skin gave coal 39 obstacle pairs, this one 25, and
its check of the executed motion took 7.0 -> 5.0 ms."""

_KINDS_REACH = K.BOX_CAP
"""Metres: the kernel's world of a motion (``MotionChecker.kernel_near``: its verdict and the
least clearance per kind) keeps every obstacle that can come this near (or ``margin`` +
``_FILTER_SKIN``, if more), so that each kind's figure is exact wherever the response reports
one (``collision.certify.BOX_CAP``: beyond it a figure is a cap and reported as none)."""

_FILTER_SKIN = 0.05
"""Metres beyond a motion's margin that the kernel's world keeps at least (``_KINDS_REACH``)."""


def _kernel_reach(margin: float) -> float:
    """Metres: how near the arm an obstacle must be able to come for the kernel's world of a
    motion with ``margin`` (m) to keep it (``_KINDS_REACH``, ``_FILTER_SKIN``)."""
    return max(float(margin) + _FILTER_SKIN, _KINDS_REACH)


_FILTER_HOP = 0.02
"""Metres of arm travel (``sum_j reach_j |dq_j|``) between the configurations the near filter
is given (straight moves between the rows it is handed are cut to this)."""


class TimeBudgetSpent(PlannerInputError):
    """The job's time budget (``app.core.clock``) ran out while a motion was smoothed or
    timed: no motion is returned. ``plan_motion`` answers it as ``not_reached`` with reason
    ``time_budget``, the planner's outcome when its own budget is spent. (A
    ``PlannerInputError`` only so that a caller which turns "no timed motion passed" into
    ``not_reached`` never lets it through as a server error.)"""

    reason = "time_budget"


def _on_time(stage: str) -> None:
    """Raise ``TimeBudgetSpent`` when the current job's budget is spent (``clock.left``;
    outside a job there is none) and ``clock.Cancelled`` when the job was cancelled."""
    clock.check()
    if clock.left() <= 0.0:
        raise TimeBudgetSpent(f"the time budget was spent during {stage}", field="time_budget")


# -- collision checks with allowed contacts -------------------------------------------------------


class MotionChecker:
    """The request's collision model for judging motions: kernel certification, coal on demand.

    ``allowed``: indices of scene primitives (the fruit being picked, its stem) that may touch
    the gripper and must keep clear of every other link; ``ignored``: primitives left out
    altogether. Obstacles that no configuration can bring within ``influence`` metres of the
    arm are dropped (``collision.geometry.relevant_obstacles``). ``environment``: the robot's
    surroundings (default ``robot.environment``); ``held_radius`` (m): a fruit held at the
    tool, with ``held_only`` its pairs alone (``collision_model``). Bad indices raise
    ``InvalidGeometryError`` (field ``allowed_contacts`` / ``ignored``).
    """

    def __init__(self, robot: RobotModel, scene: Scene | CollisionModel, *, allowed=(),
                 ignored=(), influence: float = 0.05, environment: Environment | None = None,
                 held_radius: float | None = None, held_only: bool = False):
        if isinstance(scene, CollisionModel):
            self.model = scene
        else:
            self.model = collision_model(robot, scene, environment, influence=influence,
                                         allowed=allowed, ignored=ignored,
                                         held_radius=held_radius, held_only=held_only)
        self.robot = robot
        self.reach = self.model.world.reach
        self._coal: CollisionChecker | None = None
        self._coal_near: CollisionChecker | None = None
        self._kernel_near: MotionChecker | None = None
        self._last_near: tuple = (None, None)
        self._coal_masks: tuple | None = None
        self._kernel_masks: tuple | None = None
        self.coal_builds = 0
        """How many near-motion coal checkers were built (``coal_near``)."""

    def clearance(self, q) -> float:
        """Least clearance (m) at ``q`` over every checked pair."""
        return self.model.clearance(q)

    def slacks(self, q, margin: float = 0.0, *, self_margin: float = 0.0) -> np.ndarray:
        """Per slot, clearance less margin (m), the kernel's slacks (``collision.certify``);
        the arm's own pairs keep the model's self margin, which must cover ``self_margin``."""
        self._own(self_margin)
        return self.model.slacks(q, margin)

    def slack(self, q, margin: float = 0.0) -> float:
        """The least slack (m) at ``q``."""
        return self.model.slack(q, margin)

    def certify(self, qa, qb, margin: float = 0.0, *, ca: float | None = None,
                cb: float | None = None, self_margin: float = 0.0) -> float | None:
        """Certified lower bound on the slack along ``qa -> qb`` with ``margin``, or None.
        ``ca``/``cb``: end slack vectors (``slacks``) with the same margins, when known."""
        self._own(self_margin)
        return self.model.certify(qa, qb, margin, sa=ca, sb=cb)

    def _own(self, self_margin: float) -> None:
        if self_margin > self.model.world.self_margin[0]:
            raise ValueError(f"self margin {self_margin} m exceeds the model's"
                             f" {self.model.world.self_margin[0]} m")

    def coal(self) -> CollisionChecker:
        """Coal's checker of the same pairs, every obstacle of the model (built once)."""
        if self._coal is None:
            self._coal = CollisionChecker(self.robot, self.model)
        return self._coal

    def coal_near(self, qs, margin: float) -> CollisionChecker:
        """Coal's checker of the same pairs for motions along ``qs`` (S, n): every pair (arm
        capsule against capsule obstacle, box or covered box; self pair) that can come within
        ``margin`` + ``_COAL_SKIN`` of the arm on the straight joint moves between consecutive
        rows (``validate.swept_masks_at``, the validator's pre-filter; the arm's capsules are its
        coal geometry). One checker per ``MotionChecker``: it is rebuilt, on the union of what
        it had and what ``qs`` needs, only when ``qs`` brings the arm near a pair it lacks.
        Coal decides on every pair kept; one left out is farther than ``margin`` +
        ``_COAL_SKIN`` from the arm all along ``qs`` (so clearances coal reports are exact up
        to that).
        """
        self._grow(qs, margin)
        if self._coal_near is None:
            keep, boxes, covered, pairs, own = self._coal_masks
            self._coal_near = CollisionChecker(self.robot, self.model, keep, box_mask=boxes,
                                               covered_mask=covered, pair_mask=pairs,
                                               self_mask=own)
            self.coal_builds += 1
        return self._coal_near

    def kernel_near(self, qs, margin: float) -> "MotionChecker":
        """The kernel's checker of the same pairs for motions along ``qs``: this model's world
        with only the obstacles and boxes that can come within ``_KINDS_REACH`` (0.1 m, or
        ``margin`` + ``_FILTER_SKIN`` if more) of the arm along ``qs`` (the same filter as
        ``coal_near``, wider: it is the kernel's own capsules, so for the kernel it is exact).
        A motion the sub-world certifies within ``margin`` is certified in the whole world,
        and its least clearance per kind is exact up to that reach."""
        self._grow(qs, margin)
        if self._kernel_near is None:
            keep, boxes = self._kernel_masks[:2]
            w = self.model.world
            sub = w._replace(obstacles=np.ascontiguousarray(w.obstacles[keep]),
                             obstacle_kind=np.ascontiguousarray(w.obstacle_kind[keep]),
                             obstacle_skip=np.ascontiguousarray(w.obstacle_skip[keep]),
                             boxes=np.ascontiguousarray(w.boxes[boxes]),
                             box_kind=np.ascontiguousarray(w.box_kind[boxes]),
                             box_skip=np.ascontiguousarray(w.box_skip[boxes]))
            m = self.model
            model = CollisionModel(
                sub, K.workspace(sub), m.capsule_names,
                [n for n, k in zip(m.obstacle_names, keep) if k],
                [n for n, k in zip(m.box_names, boxes) if k], m.plane_name, m.covered)
            self._kernel_near = MotionChecker(self.robot, model)
        return self._kernel_near

    def _grow(self, qs, margin: float) -> None:
        """The near masks along ``qs`` joined to what was built; drops the built checkers
        when they grow."""
        if qs is self._last_near[0] and margin == self._last_near[1]:
            return  # the kernel's and coal's checks of one motion ask with the same rows
        self._last_near = (qs, margin)
        # rows at most _FILTER_HOP apart in arm travel: the filter grows each row's boxes by
        # the travel to its neighbours, so coarse rows (a spline's few samples) would keep
        # obstacles the motion never nears
        qs = np.ascontiguousarray(qs, dtype=float)
        hops = np.abs(np.diff(qs, axis=0)) @ self.reach
        m = np.maximum(1, np.ceil(hops / _FILTER_HOP)).astype(np.int64)
        if len(qs) > 1 and m.max() > 1:
            owner, frac = subdivision(m)
            qs = np.vstack([qs[owner] + frac[:, None] * (qs[owner + 1] - qs[owner]), qs[-1:]])
        tight, wide = self._near(qs, (float(margin) + _COAL_SKIN, _kernel_reach(margin)))
        self._coal_masks, grown = _joined(self._coal_masks, tight)
        if grown:
            self._coal_near = None
        self._kernel_masks, grown = _joined(self._kernel_masks, wide)
        if grown:
            self._kernel_near = None

    def _near(self, qs: np.ndarray, margins) -> list[tuple]:
        """What can come within each of ``margins`` (m) of the arm along ``qs``: masks of the
        obstacles, boxes and covered boxes (for the kernel's sub-world and coal's objects), of
        each of their pairs with each capsule (rows in that order, as the validator's
        ``pair_mask``) and of the self pairs (``validate.swept_masks_at``, one pass for all
        margins): coal reads only the pairs that can come near, as the validator does."""
        w = self.model.world
        m, nb = len(w.obstacles), len(w.boxes)
        out = []
        for pairs, own in swept_masks_at(self.model, qs, margins):
            near = pairs.any(axis=1)
            out.append((near[:m], near[m:m + nb], near[m + nb:], pairs, own))
        return out

    # -- many configurations in one compiled call (``motion.checks``) -----------------------

    def clearances(self, qs) -> np.ndarray:
        """(S,) ``clearance`` of every row of ``qs``."""
        qs = np.ascontiguousarray(qs, dtype=float)
        out = np.empty(len(qs))
        checks.clearances(self.model.world, self.model.ws, qs, out)
        return out


def _joined(built: tuple | None, masks: tuple) -> tuple[tuple, bool]:
    """``built`` masks joined with ``masks`` (element-wise or), and whether that added any."""
    if built is None:
        return masks, True
    if all(np.all(new <= old) for new, old in zip(masks, built)):
        return built, False
    return tuple(new | old for new, old in zip(masks, built)), True


# -- input checks ---------------------------------------------------------------------------------


def _number(value, name: str, lo: float, hi: float, *, lo_open: bool = True) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = math.nan
    ok = math.isfinite(v) and (lo < v if lo_open else lo <= v) and v <= hi
    if not ok:
        bracket = "(" if lo_open else "["
        raise SettingsError(f"must be a number in {bracket}{lo:g}, {hi:g}], got {value!r}",
                            field=name)
    return v


def _path_array(robot: RobotModel, waypoints, field_name: str = "waypoints") -> np.ndarray:
    try:
        path = np.array(waypoints, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"must be rows of {robot.nq} joint values ({exc})",
                         field=field_name) from None
    if path.ndim != 2 or path.shape[1] != robot.nq or len(path) == 0:
        raise ShapeError(f"must be (W >= 1, {robot.nq}) joint values, got shape {path.shape}",
                         field=field_name)
    tol = 1e-9
    if np.all(np.isfinite(path)) and np.all(path >= robot.lower - tol) and \
            np.all(path <= robot.upper + tol):
        return np.clip(path, robot.lower, robot.upper)  # what the row checks would return
    for i, q in enumerate(path):  # the first bad row raises, naming itself and its joint
        path[i] = robot.check_configuration(q, f"{field_name}[{i}]", clamp_tol=tol)
    return path


def _limits(robot: RobotModel, velocity_scale,
            acceleration_scale) -> tuple[np.ndarray, np.ndarray]:
    vs = _number(velocity_scale, "velocity_scale", 0.0, 1.0)
    acs = _number(acceleration_scale, "acceleration_scale", 0.0, 1.0)
    if robot.acceleration_limit is None:
        raise ValueError(f"{robot.name} has no acceleration limits (robots/{robot.name}.toml)")
    vlim = np.asarray(robot.velocity_limit, dtype=float)
    if not (np.all(np.isfinite(vlim)) and np.all(vlim > 0)):
        raise ValueError(f"{robot.name}: the URDF's velocity limits must be positive")
    return vs * vlim, acs * np.asarray(robot.acceleration_limit, dtype=float)


# -- smoothing ------------------------------------------------------------------------------------


def smooth_path(robot: RobotModel, scene: Scene | MotionChecker | None, waypoints, *,
                clearance: float = 0.005, resolution: float = SHORTCUT_RESOLUTION,
                budget: bool = False) -> np.ndarray:
    """A shorter path through a subset of ``waypoints``, every new segment certified free.

    Greedy shortcutting: from the current waypoint, a far later one that a straight joint move
    reaches while keeping more than ``clearance`` metres from every obstacle becomes the next:
    the goal is tried first, then the distance to it halved until a move is free, then the
    index bisected between that and the last blocked one, within ``resolution`` rad
    (``SHORTCUT_RESOLUTION``; ``checks.shortcut``). The check is the one certification kernel with margin ``clearance`` on the
    request's collision model (``scene``: a ``MotionChecker``, or a bare scene checked with the
    robot's surroundings); ``time_parameterize`` re-checks the timed motion with coal. Segments that are kept are the input's own (certified by the planner's
    validator). Returns a (W', n) array, W' <= W, first and last waypoints unchanged; without
    a scene the path is the straight move start-goal. ``budget``: read the job's clock
    (``app.core.clock``) and raise ``TimeBudgetSpent`` once it is spent.
    """
    path = _path_array(robot, waypoints)
    margin = _number(clearance, "clearance", 0.0, 1.0, lo_open=False)
    resolution = _number(resolution, "resolution", 0.0, 10.0, lo_open=False)
    if len(path) <= 2:
        return path
    if scene is None:
        return path[[0, -1]].copy()
    checker = scene if isinstance(scene, MotionChecker) else MotionChecker(
        robot, scene, influence=margin)
    if budget:
        _on_time("smoothing")
    # one compiled call for the shortcutting: the kernel calls the Python loop made, without
    # ~8 us of Python around each, and a waypoint's slacks only once it ends a candidate
    model = checker.model
    slack = np.empty((len(path), model.n_slots))
    keep = np.empty(len(path), dtype=np.int64)
    count = checks.shortcut(model.world, model.ws, np.ascontiguousarray(path), slack, margin,
                            DEFAULT_MAX_DEPTH, resolution, keep)
    if budget:
        _on_time("smoothing")
    return path[keep[:count]].copy()


# -- the trajectory -------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A timed joint motion from rest to rest through ``waypoints``.

    Arrays are read-only. The path is ``q(s)``: cubic pieces ``coef[:, p]`` on
    ``[breaks[p], breaks[p + 1]]`` (``s`` in radians of joint travel); the timing is the path
    speed on ``grid_s``: ``sd^2 = grid_x`` at the grid points and constant path acceleration
    ``grid_u`` between them, reached at ``grid_t`` seconds.
    """

    waypoints: np.ndarray
    """(W, n) rad: the path's vertices, passed through exactly at ``times``."""
    times: np.ndarray
    """(W,) s from the start of the motion, non-decreasing, ``times[0] = 0``,
    ``times[-1] = duration``."""
    duration: float
    """Seconds from rest to rest."""
    velocity_limit: np.ndarray
    """(n,) rad/s the motion respects: the URDF's limits times ``velocity_scale``."""
    acceleration_limit: np.ndarray
    """(n,) rad/s^2: robots/<name>.toml's limits times ``acceleration_scale``."""
    peak_velocity_ratio: float
    """max over time and joints of |qd_j| / velocity_limit_j, computed in closed form (<= 1)."""
    peak_acceleration_ratio: float
    """max over time and joints of |qdd_j| / acceleration_limit_j, closed form (<= 1)."""
    time_scale: float
    """The factor applied to TOPP-RA's times to bring interval interiors within the limits
    (1.0 when none exceeded them)."""
    deviation_bound: float
    """rad: no configuration of the motion is farther (joint-space Euclidean) from the polyline
    through ``waypoints`` than this (0 for ``stop_and_go``)."""
    min_clearance: float
    """m: the smallest clearance at the configurations where the executed motion was
    certified: coal's, over the pairs near the motion, and the least of ``clearance_by_kind``
    (the same capsules; exact up to 0.1 m, ``_KINDS_REACH``; inf without a scene); the check
    certifies more than ``time_parameterize``'s ``min_clearance`` everywhere along the
    motion."""
    method: str
    """``toppra_spline`` or ``stop_and_go`` (the fallback: straight segments, rest at each
    waypoint)."""
    refinements: int
    """Rounds of knot insertion the deviation and collision checks needed."""
    parameterization_ms: float
    """Wall time of ``time_parameterize``, milliseconds."""
    breaks: np.ndarray = field(repr=False)
    coef: np.ndarray = field(repr=False)
    grid_s: np.ndarray = field(repr=False)
    grid_t: np.ndarray = field(repr=False)
    grid_x: np.ndarray = field(repr=False)
    grid_u: np.ndarray = field(repr=False)
    grid_piece: np.ndarray = field(repr=False)
    clearance_by_kind: dict | None = None
    """m per kind (``scene``, ``environment``, ``self``): the least clearance at the
    configurations where the executed motion was certified, by the kernel over every obstacle
    that can come within 0.1 m of it (``_KINDS_REACH``: exact up to that; ``None`` without a
    check)."""

    executed: Quintic | None = field(default=None, repr=False)
    """The motion the controller runs: points and the quintic between each two
    (``motion.quintic``); ``sample`` evaluates it, and every check of the motion is made on it."""

    def sample(self, t):
        """``(q, qd, qdd)`` of the executed motion at time(s) ``t`` (s): shapes (n,) for a
        scalar, (m, n) for m times. Before 0 and after ``duration`` the arm is at rest."""
        return self.executed.sample(t)

    def profile(self, t):
        """``(q, qd, qdd)`` of the TOPP-RA profile (before the quintic points were taken from
        it) at time(s) ``t`` of its own clock (``grid_t``)."""
        return _profile_sample(self, t)

    def reversed(self) -> "Trajectory":
        """The same motion backwards in time: ``q_r(t) = q(duration - t)``, through the
        waypoints in reverse order. It respects the same limits (velocities change sign,
        accelerations do not) and, for these sign-symmetric limits, is as fast as TOPP-RA on
        the reversed path; the geometry, and so every check made on it, is the same."""
        S = float(self.breaks[-1])
        h = np.diff(self.breaks)[::-1]
        c0, c1, c2, c3 = (self.coef[k][::-1] for k in range(4))
        hc = h[:, None]
        coef = np.stack([  # q(sigma) with sigma = h - sigma', expanded in sigma'
            -c0,
            3.0 * hc * c0 + c1,
            -(3.0 * hc * hc * c0 + 2.0 * hc * c1 + c2),
            ((c0 * hc + c1) * hc + c2) * hc + c3,
        ])
        T = self.duration
        out = Trajectory(
            waypoints=self.waypoints[::-1].copy(), times=T - self.times[::-1],
            duration=T, velocity_limit=self.velocity_limit,
            acceleration_limit=self.acceleration_limit,
            peak_velocity_ratio=self.peak_velocity_ratio,
            peak_acceleration_ratio=self.peak_acceleration_ratio, time_scale=self.time_scale,
            deviation_bound=self.deviation_bound, min_clearance=self.min_clearance,
            method=self.method, refinements=self.refinements, parameterization_ms=0.0,
            clearance_by_kind=self.clearance_by_kind,
            breaks=S - self.breaks[::-1], coef=np.ascontiguousarray(coef),
            grid_s=S - self.grid_s[::-1], grid_t=T - self.grid_t[::-1],
            grid_x=self.grid_x[::-1].copy(), grid_u=-self.grid_u[::-1],
            grid_piece=len(h) - 1 - self.grid_piece[::-1],
            executed=self.executed.reversed(),
        )
        _readonly(out.waypoints, out.times, out.breaks, out.coef, out.grid_s, out.grid_t,
                  out.grid_x, out.grid_u, out.grid_piece)
        return out

    def sample_dense(self, dt: float):
        """``(t, q, qd, qdd)`` of the executed motion every ``dt`` seconds from 0, the last
        sample at ``duration``."""
        return self.executed.sample_dense(_number(dt, "dt", 0.0, 10.0))


def _profile_sample(traj: "Trajectory", t):
    """The TOPP-RA profile's ``(q, qd, qdd)`` at times ``t`` of ``traj.grid_t``'s clock
    (accelerations from the right at a grid point, from the left at the end)."""
    scalar = np.ndim(t) == 0
    ts = np.atleast_1d(np.asarray(t, dtype=float))
    end = float(traj.grid_t[-1])
    inside = (ts >= 0.0) & (ts <= end)
    tc = np.clip(ts, 0.0, end)
    i = np.clip(np.searchsorted(traj.grid_t, tc, side="right") - 1, 0, len(traj.grid_u) - 1)
    dt = tc - traj.grid_t[i]
    sd0 = np.sqrt(traj.grid_x[i])
    u = traj.grid_u[i]
    s = np.clip(traj.grid_s[i] + sd0 * dt + 0.5 * u * dt * dt, traj.grid_s[i],
                traj.grid_s[i + 1])
    sd = np.maximum(sd0 + u * dt, 0.0)
    p = traj.grid_piece[i]
    sig = (s - traj.breaks[p])[:, None]
    c0, c1, c2, c3 = (traj.coef[k][p] for k in range(4))
    q = ((c0 * sig + c1) * sig + c2) * sig + c3
    d1 = (3.0 * c0 * sig + 2.0 * c1) * sig + c2
    d2 = 6.0 * c0 * sig + 2.0 * c1
    qd = d1 * sd[:, None]
    qdd = d2 * (sd * sd)[:, None] + d1 * u[:, None]
    qd[~inside] = 0.0
    qdd[~inside] = 0.0
    if scalar:
        return q[0], qd[0], qdd[0]
    return q, qd, qdd


def _readonly(*arrays):
    for a in arrays:
        a.setflags(write=False)


# -- exact peaks on one profile -------------------------------------------------------------------


def _peaks(breaks, coef, piece, grid, x, u):
    """Largest |qd_j| and |qdd_j| on every grid interval, (N, n) each, in closed form.

    On grid interval i (inside spline piece p), with tau = s - grid[i] in [0, D]:
    qdd(tau) = al + be tau + ga tau^2 and qd(tau) = q'(tau) sqrt(x_i + 2 u tau). |qdd| peaks
    at an end or the quadratic's vertex; |qd| at an end or a root of qdd (d|qd|^2/dt = 2 qd qdd).
    Compiled (``topp.grid_peaks``): it runs after every TOPP-RA solve.
    """
    N, n = len(grid) - 1, coef.shape[2]
    vel, acc = np.empty((N, n)), np.empty((N, n))
    topp.grid_peaks(np.ascontiguousarray(breaks, dtype=float), np.ascontiguousarray(coef),
                    np.ascontiguousarray(piece, dtype=np.int64),
                    np.ascontiguousarray(grid, dtype=float), np.ascontiguousarray(x, dtype=float),
                    np.ascontiguousarray(u, dtype=float), vel, acc)
    return vel, acc


def _overshoot(vel, acc, vlim, alim) -> np.ndarray:
    """(N,) time factor each interval needs to be within the limits (<= 1: within them)."""
    return np.maximum((vel / vlim).max(axis=1), np.sqrt((acc / alim).max(axis=1)))


# -- geometry: knots, spline, checks --------------------------------------------------------------


def _densify(path: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Knots on the polyline at most ``spacing`` apart; returns (knots, index of each vertex)."""
    knots = [path[0]]
    vertex = [0]
    for a, b in zip(path[:-1], path[1:]):
        m = max(1, int(math.ceil(float(np.linalg.norm(b - a)) / spacing)))
        for k in range(1, m + 1):
            knots.append(a + (k / m) * (b - a) if k < m else b)
        vertex.append(len(knots) - 1)
    return np.array(knots), np.array(vertex)


def _chord_params(knots: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(knots, axis=0), axis=1))])


def _second_derivative_bound(coef: np.ndarray, breaks: np.ndarray) -> np.ndarray:
    """(K, n) max |q_j''| on each piece (q'' is linear: the larger end)."""
    h = np.diff(breaks)[:, None]
    return np.maximum(np.abs(2.0 * coef[1]), np.abs(6.0 * coef[0] * h + 2.0 * coef[1]))


def _collision_failures(checker, coef, breaks, min_clearance, gap):
    """Pieces that cannot be certified free, and the smallest clearance evaluated.

    The spline itself is certified with ``min_clearance`` (``motion_check``: each stretch's
    travel bound from its own cubic), among the obstacles near chords within ``gap`` metres
    of arm motion of it (``sum_j reach_j h^2/8 max|q_j''|``). ``checker``: a
    ``MotionChecker`` (the kernel, in one compiled call).
    """
    reach = checker.reach
    M = _second_derivative_bound(coef, breaks)
    lengths = np.diff(breaks)
    G = M @ reach
    with np.errstate(divide="ignore", invalid="ignore"):
        m = np.where(G > 0.0, np.ceil(lengths / np.sqrt(8.0 * gap / G)), 1.0)
    m = np.maximum(1, m).astype(np.int64)
    owner, frac = subdivision(m)
    sig = (frac * lengths[owner])[:, None]
    c = coef[:, owner, :]
    qs = ((c[0] * sig + c[1]) * sig + c[2]) * sig + c[3]
    qs = np.vstack([qs, coef[3, -1] + lengths[-1] * (coef[2, -1] + lengths[-1] * (
        coef[1, -1] + lengths[-1] * coef[0, -1]))])
    # the obstacles near the spline: the filter judges straight moves between rows, and the
    # spline is within gap of these
    checker = checker.kernel_near(qs, min_clearance + gap)
    knots = np.flatnonzero(np.diff(np.concatenate([[-1], owner])) != 0)
    at_knots = qs[np.append(knots, len(qs) - 1)]
    failed = motion_check.kernel_failures(checker.model, breaks, at_knots, coef[::-1],
                                          min_clearance)
    return failed, float(checker.clearances(at_knots).min())


def merge_kinds(*kinds: dict | None) -> dict | None:
    """The least clearance per kind over several motions' ``clearance_by_kind`` (None ones
    skipped; None when all are)."""
    given = [k for k in kinds if k is not None]
    if not given:
        return None
    return {name: min(k[name] for k in given) for name in given[0]}


def kind_minima(checker: MotionChecker, points) -> dict:
    """Least clearance per kind over ``points`` (configurations), metres (one compiled call)."""
    out = np.empty(3)
    checks.kind_minima(checker.model.world, checker.model.ws,
                       kernel_array(np.atleast_2d(points)), out)
    return {"scene": float(out[0]), "environment": float(out[1]), "self": float(out[2])}


def quintic_failures(checker, qu: Quintic, min_clearance: float):
    """Intervals of the executed motion ``qu`` that cannot be certified free with
    ``min_clearance`` (m), the smallest clearance evaluated (m) and the configurations it was
    judged on (its points, and coal's evaluations between them).

    The motion itself is certified, not chords near it (``motion_check``): each stretch's
    travel bound comes from the quintic's own coefficients. ``checker``: a ``MotionChecker``
    (the kernel, in one compiled call) or a ``CollisionChecker`` (coal). The configurations
    are in time order.
    """
    if isinstance(checker, MotionChecker):
        failed = motion_check.kernel_failures(checker.model, qu.t, qu.q, qu.coef, min_clearance)
        return failed, float(checker.clearances(qu.q[[0, -1]]).min()), qu.q
    failed, lowest, mids, mid_t = motion_check.coal_failures(checker, qu, min_clearance)
    if not len(mids):
        return failed, lowest, qu.q
    order = np.argsort(np.concatenate([qu.t, mid_t]), kind="stable")
    return failed, lowest, np.vstack([qu.q, mids])[order]


def motion_is_free(traj: "Trajectory", checker: MotionChecker, min_clearance: float = 0.0,
                   gap: float = 0.001) -> bool:
    """Whether the executed motion of ``traj`` is free with ``min_clearance`` (m) in
    ``checker``'s model, by the kernel and then by coal (e.g. a retreat checked again with the
    fruit held). ``gap`` (m): how far the executed motion may lie from the straight moves
    between the rows the near filters are handed (``quintic.chord_samples``)."""
    qu = traj.executed
    rows = chord_samples(qu, checker.reach, gap)[0]
    near = min_clearance + gap
    for c in (checker.kernel_near(rows, near), checker.coal_near(rows, near)):
        if quintic_failures(c, qu, min_clearance)[0]:
            return False
    return True


SMOOTHING_S = 0.04
"""Seconds of the moving average the executed motion takes of the time-optimal profile.

TOPP-RA's profile switches the path acceleration instantly (bang-bang), and it starts and stops
at full acceleration; the controller's quintic between points is C2 and would overshoot each
step by up to 37 %. The executed motion follows instead ``s~(t) = (1/w) int_{t-w}^{t} s``: its
path speed and acceleration are the profile's averaged over ``w`` (``sd~(t) = (s(t) - s(t-w))
/ w``, ``sdd~(t) = (sd(t) - sd(t-w)) / w``), so the path acceleration is continuous, zero at
rest at both ends, its rate bounded by ``2 max|u| / w``; the motion is ``w`` longer than the
profile (40 ms) and passes through the same path ``q(s)``."""

POINTS_PER_SMOOTHING = 3
"""Executed points per ``SMOOTHING_S`` at least (one every ~13 ms): fine enough for the
quintic between points to follow the smoothed profile's acceleration ramps."""

_EXECUTE_ROUNDS = 4  # rounds of point insertion on intervals that fail a check


def _smoothed(prof, t, w: float = SMOOTHING_S):
    """``(q, qd, qdd)`` of the executed (smoothed) motion at times ``t`` (``SMOOTHING_S``;
    compiled: ``topp.smoothed_states``), (m, n) each."""
    t = np.ascontiguousarray(np.atleast_1d(t), dtype=float)
    n = prof.coef.shape[2]
    q, qd, qdd = np.empty((len(t), n)), np.empty((len(t), n)), np.empty((len(t), n))
    topp.smoothed_states(*(np.ascontiguousarray(a, dtype=float) for a in (
        prof.grid_t, prof.grid_s, prof.grid_x, prof.grid_u, prof.breaks, prof.coef)),
        float(w), t, q, qd, qdd)
    return q, qd, qdd


def _time_at(prof, s_target, w: float = SMOOTHING_S):
    """Times at which the smoothed motion reaches path parameters ``s_target`` (bisection on
    the monotone ``s~``, compiled: ``topp.smoothed_times``)."""
    out = np.empty(len(s_target))
    topp.smoothed_times(*(np.ascontiguousarray(a, dtype=float) for a in (
        prof.grid_t, prof.grid_s, prof.grid_x, prof.grid_u)), float(w),
        np.ascontiguousarray(s_target, dtype=float), out)
    return out


def _execute(prof, checker, robot: RobotModel, vlim, alim, min_clearance: float,
             gap: float, w: float = SMOOTHING_S, budget: bool = False,
             optimistic: bool = False):
    """The executed motion of a timed profile, certified: ``(quintic, time_scale, lowest
    clearance, least clearance per kind)`` (m; the kinds over the configurations coal
    evaluated, by the kernel, None without ``checker``), or None when some interval stays
    uncertified.

    Points every ``w / POINTS_PER_SMOOTHING`` or closer on the smoothed profile
    (``SMOOTHING_S``); an interval that leaves the joint limits or that the kernel, then coal,
    cannot certify gets the smoothed profile's state at its middle as a new point (the quintic
    then follows it more closely), ``_EXECUTE_ROUNDS`` times at most. The certified quintic is
    then slowed by the exact factor its peaks need (``quintic.overshoot``; averaging mixes the
    limits of nearby path points, so it is not exactly 1), which leaves its path, and so every
    check, unchanged. ``optimistic``: the profile's spline was not certified; None as soon as
    a collision check fails (its spline is then certified and refined, not its points)."""
    T = float(prof.grid_t[-1]) + w
    count = max(2, int(math.ceil(T * POINTS_PER_SMOOTHING / w)))
    t = np.linspace(0.0, T, count + 1)
    q, qd, qdd = _smoothed(prof, t, w)
    qd[[0, -1]] = 0.0
    qdd[[0, -1]] = 0.0
    q[-1] = _smoothed(prof, np.array([T + w]), w)[0][0]  # the path's end exactly
    qu = Quintic(t, q, qd, qdd)
    lowest, kinds = math.inf, None
    for round_ in range(_EXECUTE_ROUNDS + 1):
        if budget:
            _on_time("timing")
        vel, acc = peaks(qu)
        bad = set(position_violations(qu, robot.lower, robot.upper, acc).tolist())
        if not bad and checker is not None:
            # the kernel, then coal, each with every obstacle near the motion: rows within
            # ``gap`` of it for the near filters, which judge straight moves between rows
            rows = chord_samples(qu, checker.reach, gap, acc)[0]
            near = min_clearance + gap
            kernel = checker.kernel_near(rows, near)
            failed, lowest, qs = quintic_failures(kernel, qu, min_clearance)
            if not failed:
                failed, lowest, qs = quintic_failures(checker.coal_near(rows, near), qu,
                                                      min_clearance)
                kinds = kind_minima(kernel, qs)
                # the same capsules at the same configurations: coal's figure is exact up to
                # its narrower reach, the kernel's per kind up to _KINDS_REACH
                lowest = min(lowest, min(kinds.values()))
            if failed and optimistic:
                return None
            bad = set(failed)
        if not bad:
            break
        if round_ == _EXECUTE_ROUNDS:
            return None
        idx = np.array(sorted(bad))
        mid = 0.5 * (qu.t[idx] + qu.t[idx + 1])
        qu = qu.inserted(mid, *_smoothed(prof, mid, w))
    vel, acc = peaks(qu)
    k = float(overshoot(vel, acc, vlim, alim).max()) if len(vel) else 1.0
    if k > 1.0 + _ROUNDING:
        k *= 1.0 + _SCALE_SLACK
        qu = qu.scaled(k)
    else:
        k = 1.0
    return qu, k, lowest, kinds


# -- timing ---------------------------------------------------------------------------------------


def _grid(breaks: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Grid points (every knot among them), the piece of each interval, the grid index of
    each knot: each piece cut into ``ceil(length / step)`` equal intervals (rad of s;
    ``topp.grid_points``, counted, then filled)."""
    breaks = np.ascontiguousarray(breaks, dtype=float)
    step = float(step)
    none = np.empty(0, dtype=np.int64)
    N = topp.grid_points(breaks, step, np.empty(0), none, none, False)
    grid, piece = np.empty(N + 1), np.empty(N, dtype=np.int64)
    knot_at = np.empty(len(breaks), dtype=np.int64)
    topp.grid_points(breaks, step, grid, piece, knot_at, True)
    return grid, piece, knot_at


def _toppra_profile(breaks, coef, grid, piece, vlim, alim) -> np.ndarray | None:
    """x = sd^2 at the grid points from TOPP-RA (``motion.topp``: toppra's algorithm,
    compiled), or None when it finds no profile."""
    x = topp.profile(breaks, coef, grid, piece, vlim, alim)
    if x is None or not np.all(np.isfinite(x)):
        return None
    x = np.maximum(x, 0.0)
    x[0] = x[-1] = 0.0
    if np.any(x[1:-1] <= 0.0):
        return None  # an interior stop: the path is not followable at speed here
    return x


def _times_of(grid, x):
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        # denormal limits give infinite times: refused afterwards as motion_too_slow
        sd = np.sqrt(x)
        dt = 2.0 * np.diff(grid) / (sd[:-1] + sd[1:])
        u = np.diff(x) / (2.0 * np.diff(grid))
        return np.concatenate([[0.0], np.cumsum(dt)]), u


def _stop_and_go(path: np.ndarray, vlim: np.ndarray, alim: np.ndarray):
    """Straight segments, each a synchronised trapezoid (or triangle) from rest to rest.

    Along segment e = (b - a)/|b - a| (per radian of s), joint j moves at e_j sd: the fastest
    path speed is min_j vlim_j / |e_j|, the largest path acceleration min_j alim_j / |e_j|.
    Returns (breaks, coef, grid, piece, knot grid index, x, u, t).
    """
    s = _chord_params(path)
    K = len(path) - 1
    coef = np.zeros((4, K, path.shape[1]))
    grid, piece, x, knot_at = [0.0], [], [0.0], [0]
    for p in range(K):
        L = s[p + 1] - s[p]
        e = (path[p + 1] - path[p]) / L
        coef[2, p] = e
        coef[3, p] = path[p]
        with np.errstate(divide="ignore"):
            v = float(np.min(vlim / np.abs(e)))
            a = float(np.min(alim / np.abs(e)))
        ramp = v * v / a  # distance to reach v and stop again
        if L <= ramp:
            pts, xs = [s[p] + 0.5 * L, s[p + 1]], [a * L, 0.0]
        else:
            pts, xs = [s[p] + 0.5 * ramp, s[p + 1] - 0.5 * ramp, s[p + 1]], [v * v, v * v, 0.0]
        grid += pts
        x += xs
        piece += [p] * len(pts)
        knot_at.append(len(grid) - 1)
    grid, x = np.array(grid), np.array(x)
    t, u = _times_of(grid, x)
    return s, coef, grid, np.array(piece), np.array(knot_at), x, u, t


def _far_from(robot: RobotModel, scene: Scene, path: np.ndarray, deviation: float,
              margin: float) -> np.ndarray:
    """Indices of obstacles no motion within ``deviation`` rad of ``path`` can come within
    ``margin`` m of (``validate.swept_filter``, grown by how far such a deviation moves the
    arm): coal need not look at them, and on a canopy most are that far."""
    if len(scene) == 0:
        return np.zeros(0, dtype=np.int64)
    keep = np.zeros(len(scene), dtype=bool)
    grow = margin + float(np.linalg.norm(robot.chain.reach)) * deviation
    dense, _ = _densify(np.asarray(path, dtype=float), 0.05)  # short hops: tight boxes
    swept_filter(chain_arrays(robot.chain), robot.chain.cap_radius, robot.chain.reach,
                  np.ascontiguousarray(dense), scene.capsules, grow, keep)
    return np.flatnonzero(~keep)


def time_parameterize(
    robot: RobotModel,
    waypoints,
    *,
    velocity_scale: float = 1.0,
    acceleration_scale: float = 1.0,
    scene: Scene | None = None,
    checker: MotionChecker | None = None,
    max_deviation: float = 0.05,
    knot_spacing: float = 0.25,
    grid_step: float = 0.02,
    min_clearance: float = 0.0,
    gap: float = 0.001,
    max_refinements: int = 8,
    grid_rounds: int = 2,
    method: str = TOPPRA_SPLINE,
    max_duration: float = MAX_MOTION_DURATION_S,
    budget: bool = False,
) -> Trajectory:
    """The fastest motion (TOPP-RA) from rest to rest through ``waypoints`` (W, n) rad.

    Velocity and acceleration stay within the robot's limits times ``velocity_scale`` and
    ``acceleration_scale`` (each in (0, 1], else ``SettingsError`` naming the field), checked
    in closed form on every grid interval (see the module docstring). The geometric path is a
    natural cubic spline through the waypoints and knots inserted at most ``knot_spacing`` rad
    apart along them, refined until it is within ``max_deviation`` rad of the polyline and
    inside the joint limits; with ``scene`` (checked with the robot's surroundings and its own
    links) or a prepared ``checker`` (e.g. one that allows the fruit to touch the gripper) it
    is certified by the kernel, then by coal, to keep ``min_clearance`` m from obstacles and
    its links apart (chords between samples keep ``gap`` more). When ``max_refinements`` rounds do not
    suffice, or toppra fails, the motion stops at every waypoint instead (``method``
    ``stop_and_go``; ask for it with ``method="stop_and_go"``: the path followed exactly).
    ``grid_step`` (rad of s) is TOPP-RA's grid spacing; when an interval's interior exceeds a
    limit by more than 1 %, every interval over 0.1 % is halved and TOPP-RA solved again,
    ``grid_rounds`` times at most, before the exact time scale removes what is left.

    Raises ``ShapeError``/``NonFiniteError``/``JointLimitError`` for bad waypoints (field
    ``waypoints[i]``), ``SettingsError`` for bad options, ``MotionTooSlowError`` (field the
    smaller scale's) when the motion would last more than ``max_duration`` seconds, and
    ``PlannerInputError`` (field ``waypoints``) when the polyline itself is not collision-free
    in ``scene``. ``budget``: read the job's clock (``app.core.clock``) between its stages and
    raise ``TimeBudgetSpent`` once the budget is spent (never a motion finished late).
    """
    t0 = time.perf_counter()
    vlim, alim = _limits(robot, velocity_scale, acceleration_scale)
    max_dev = _number(max_deviation, "max_deviation", 0.0, 10.0)
    spacing = _number(knot_spacing, "knot_spacing", 0.0, 100.0)
    step = _number(grid_step, "grid_step", 0.0, 1.0)
    clear_min = _number(min_clearance, "min_clearance", 0.0, 1.0, lo_open=False)
    gap_m = _number(gap, "gap", 0.0, 0.1)
    rounds = int(_number(max_refinements, "max_refinements", 0, 30, lo_open=False))
    grid_rounds = int(_number(grid_rounds, "grid_rounds", 0, 20, lo_open=False))
    if method not in (TOPPRA_SPLINE, STOP_AND_GO):
        raise SettingsError(f"must be {TOPPRA_SPLINE!r} or {STOP_AND_GO!r}, got {method!r}",
                            field="method")
    given = _path_array(robot, waypoints)
    if checker is None and scene is not None:
        # everything the kernel's world of the motion may keep (kernel_near: the clearance
        # per kind is exact up to _KINDS_REACH)
        reach = _kernel_reach(clear_min + gap_m)
        checker = MotionChecker(robot, scene, ignored=_far_from(robot, scene, given, max_dev,
                                                                reach), influence=reach)

    # distinct consecutive waypoints; each input waypoint maps onto one of them
    moved = np.concatenate([[True], np.linalg.norm(np.diff(given, axis=0), axis=1) > _DUPLICATE])
    path = given[moved]
    owner = np.cumsum(moved) - 1
    if len(path) == 1:
        zero = np.zeros((4, 1, robot.nq))
        zero[3, 0] = path[0]
        traj = Trajectory(
            waypoints=given, times=np.zeros(len(given)), duration=0.0, velocity_limit=vlim,
            acceleration_limit=alim, peak_velocity_ratio=0.0, peak_acceleration_ratio=0.0,
            time_scale=1.0, deviation_bound=0.0,
            min_clearance=checker.coal_near(path, clear_min).clearance(path[0]) if checker
            else math.inf,
            method=TOPPRA_SPLINE, refinements=0,
            clearance_by_kind=None if checker is None else kind_minima(checker, path[:1]),
            parameterization_ms=(time.perf_counter() - t0) * 1e3,
            breaks=np.array([0.0, 1.0]), coef=zero, grid_s=np.array([0.0, 1.0]),
            grid_t=np.array([0.0, 0.0]), grid_x=np.zeros(2), grid_u=np.zeros(1),
            grid_piece=np.zeros(1, dtype=np.int64),
            executed=Quintic(np.zeros(1), path[:1], np.zeros((1, robot.nq)),
                             np.zeros((1, robot.nq))),
        )
        _readonly(traj.waypoints, traj.times, traj.velocity_limit, traj.acceleration_limit)
        return traj

    knots, vertex = _densify(path, spacing)
    profile = done = None
    if method == TOPPRA_SPLINE:
        # optimistic first: the spline timed without certifying it. Its executed motion is
        # certified (kernel, then coal) either way, and it is what the controller runs; only
        # when that fails is the spline certified and refined where it fails (the second
        # pass). Most splines pass, and their check (~10 % of a request) is saved. Without a
        # scene there is nothing to certify: one pass.
        for spline_checker in ((None, checker) if checker is not None else (None,)):
            last = spline_checker is checker
            profile = _spline_profile(robot, knots, vertex, spline_checker, vlim, alim, max_dev,
                                      step, clear_min, gap_m, rounds, grid_rounds, budget)
            if profile is None:
                continue
            if last:
                _refuse_slow(profile, max_duration, velocity_scale, acceleration_scale)
            elif _duration(profile) > max_duration:
                continue  # the certified pass decides, and refuses it if it is as slow
            if budget:
                _on_time("timing")
            done = _execute(profile, checker, robot, vlim, alim, clear_min, gap_m,
                            budget=budget, optimistic=not last)
            if done is not None:
                break
    if done is None:
        if checker is not None:
            coal = checker.coal_near(path, clear_min)
            for a, b in zip(path[:-1], path[1:]):
                for c in (checker, coal):  # the kernel, then coal on what it accepted
                    if c.certify(a, b, clear_min) is None:
                        raise PlannerInputError(
                            "the path's own segments are not collision-free in the scene",
                            field="waypoints")
        profile = _stop_and_go_profile(path, vlim, alim)
        _refuse_slow(profile, max_duration, velocity_scale, acceleration_scale)
        done = _stop_and_go_executed(path, checker, robot, vlim, alim, clear_min, gap_m,
                                     budget)
        executed, k_exec, clearance, kinds, times = done
    else:
        executed, k_exec, clearance, kinds = done
        times = _time_at(profile, profile.breaks[profile.vertex_knots]) * k_exec
    vel, acc = peaks(executed)
    times[0], times[-1] = 0.0, executed.duration
    times = times[owner]
    traj = Trajectory(
        waypoints=given,
        times=times,
        duration=executed.duration,
        velocity_limit=vlim,
        acceleration_limit=alim,
        peak_velocity_ratio=float(np.max(vel.max(axis=0) / vlim)) if len(vel) else 0.0,
        peak_acceleration_ratio=float(np.max(acc.max(axis=0) / alim)) if len(acc) else 0.0,
        time_scale=profile.time_scale * k_exec,
        deviation_bound=profile.deviation_bound,
        min_clearance=clearance if checker is not None else math.inf,
        method=profile.method,
        refinements=profile.refinements,
        parameterization_ms=(time.perf_counter() - t0) * 1e3,
        clearance_by_kind=kinds,
        breaks=np.ascontiguousarray(profile.breaks),
        coef=np.ascontiguousarray(profile.coef),
        grid_s=profile.grid_s,
        grid_t=profile.grid_t,
        grid_x=profile.grid_x,
        grid_u=profile.grid_u,
        grid_piece=np.asarray(profile.grid_piece, dtype=np.int64),
        executed=executed,
    )
    _readonly(traj.waypoints, traj.times, traj.velocity_limit, traj.acceleration_limit,
              traj.breaks, traj.coef, traj.grid_s, traj.grid_t, traj.grid_x, traj.grid_u,
              traj.grid_piece)
    return traj


def _duration(profile: "_Profile") -> float:
    """Seconds the executed motion of ``profile`` lasts (inf for ever)."""
    return float(profile.grid_t[-1]) + SMOOTHING_S


def _refuse_slow(profile: "_Profile", max_duration: float, vs, acs) -> None:
    """``MotionTooSlowError`` when the profile lasts longer than ``max_duration`` s (or for
    ever: limits scaled to denormals); checked before any point is taken from it."""
    duration = _duration(profile)
    if math.isfinite(duration) and duration <= max_duration:
        return
    name = "velocity_scale" if float(vs) <= float(acs) else "acceleration_scale"
    took = f"{duration:.3g} s" if math.isfinite(duration) else "for ever"
    raise MotionTooSlowError(
        f"at velocity_scale {float(vs):.3g} and acceleration_scale {float(acs):.3g} the motion "
        f"would take {took}, more than the {max_duration:g} s a plan may last (raise the scales)",
        field=f"motion.{name}")


class _Profile(NamedTuple):
    """A timed profile within the limits: the path ``q(s)`` (cubic pieces) and ``s(t)`` on a
    grid (``Trajectory``'s fields of the same names), before the executed points are taken."""

    breaks: np.ndarray
    coef: np.ndarray
    grid_s: np.ndarray
    grid_t: np.ndarray
    grid_x: np.ndarray
    grid_u: np.ndarray
    grid_piece: np.ndarray
    vertex_knots: np.ndarray
    """Index into ``breaks`` of each distinct waypoint."""
    time_scale: float
    deviation_bound: float
    method: str
    refinements: int


def _scaled_profile(breaks, coef, grid, piece, knot_at, x, u, t, vlim, alim, dev_bound, method,
                    refinements) -> _Profile:
    """The profile slowed by the exact factor its interval interiors need (``_peaks``)."""
    vel, acc = _peaks(breaks, coef, piece, grid, x, u)
    k = float(_overshoot(vel, acc, vlim, alim).max())
    if k > 1.0 + _ROUNDING:
        k *= 1.0 + _SCALE_SLACK
        t, x, u = t * k, x / (k * k), u / (k * k)
    else:
        k = 1.0
    return _Profile(breaks, coef, grid, t, x, u, np.asarray(piece, dtype=np.int64), knot_at,
                    k, dev_bound, method, refinements)


def _refined_spline(robot, knots, vertex, checker, max_dev, clear_min, gap_m, rounds,
                    budget: bool = False):
    """The spline through ``knots`` refined by ``topp.refine_spline`` (within ``max_dev`` of
    the polyline, inside the joint limits) and, with ``checker``, certified by the kernel
    (``_collision_failures``): its failing pieces are split at their middles and the spline
    refined again, ``rounds`` refinements in all. Returns ``((breaks, coef, largest
    deviation) or None, vertex, refinements)``."""
    lower = np.ascontiguousarray(robot.lower, dtype=float)
    upper = np.ascontiguousarray(robot.upper, dtype=float)
    knots = np.ascontiguousarray(knots, dtype=float)
    vertex = np.ascontiguousarray(vertex, dtype=np.int64)
    done = 0
    while True:
        if budget:
            _on_time("timing")
        ok, knots, vertex, breaks, coef, dev_max, r = topp.refine_spline(
            knots, vertex, lower, upper, float(max_dev), int(rounds - done))
        done += r
        if not ok:
            return None, vertex, done
        bad = np.zeros(0, dtype=np.int64) if checker is None else np.unique(np.asarray(
            _collision_failures(checker, coef, breaks, clear_min, gap_m)[0], dtype=np.int64))
        if not len(bad):
            return (breaks, coef, float(dev_max)), vertex, done
        if done == rounds:
            return None, vertex, done
        # split every failing piece (sorted) at its middle, a point of the polyline:
        # consecutive knots lie on one waypoint segment; a vertex moves up by the middles
        # inserted before it
        vertex = vertex + np.searchsorted(bad, vertex)
        knots = np.insert(knots, bad + 1, 0.5 * (knots[bad] + knots[bad + 1]), axis=0)
        done += 1


def _spline_profile(robot, knots, vertex, checker, vlim, alim, max_dev, step, clear_min, gap_m,
                    rounds, grid_rounds, budget: bool = False) -> _Profile | None:
    """TOPP-RA on a cubic spline through ``knots``, refined until it is within ``max_dev`` of
    the polyline, inside the joint limits and, with ``checker``, certified by the kernel
    (``_refined_spline``); None when that takes more than ``rounds`` refinements or TOPP-RA
    fails. (Coal checks the executed motion.)"""
    result, vertex, refinements = _refined_spline(robot, knots, vertex, checker, max_dev,
                                                  clear_min, gap_m, rounds, budget)
    if result is None:
        return None
    breaks, coef, dev_bound = result
    # at least _MIN_INTERVALS grid intervals: a short move inside one interval would get
    # x = [0, 0] (at rest at both ends of the only interval) and an infinite duration
    grid, piece, _ = _grid(breaks, min(step, float(breaks[-1] - breaks[0]) / _MIN_INTERVALS))
    x = None
    for round_ in range(grid_rounds + 1):
        x = _toppra_profile(breaks, coef, grid, piece, vlim, alim)
        if x is None:
            return None
        t, u = _times_of(grid, x)
        vel, acc = _peaks(breaks, coef, piece, grid, x, u)
        ratio = _overshoot(vel, acc, vlim, alim)
        if ratio.max() <= _RESOLVE_ABOVE or round_ == grid_rounds:
            break
        over = np.flatnonzero(ratio > 1.0 + _GRID_TOLERANCE)
        # TOPP-RA holds the limits at grid points only: where an interior exceeds them by
        # more than 1 %, halve the intervals over 0.1 % and solve again (what is left is
        # removed by the exact time scale)
        grid = np.insert(grid, over + 1, 0.5 * (grid[over] + grid[over + 1]))
        piece = np.insert(piece, over + 1, piece[over])
    return _scaled_profile(breaks, coef, grid, piece, np.asarray(vertex), x, u, t, vlim, alim, dev_bound,
                           TOPPRA_SPLINE, refinements)


def _stop_and_go_executed(path, checker, robot, vlim, alim, clear_min, gap_m,
                          budget: bool = False):
    """The executed motion that stops at every waypoint: each straight segment its own
    smoothed trapezoid (the average must not cross a rest: the path turns there), certified,
    one after the other on one clock. Returns ``_execute``'s tuple plus each waypoint's time;
    raises ``PlannerInputError`` (field ``waypoints``) when a segment's motion fails."""
    parts, lowest, kinds, k_max = [], math.inf, [], 1.0
    for a, b in zip(path[:-1], path[1:]):
        done = _execute(_stop_and_go_profile(np.stack([a, b]), vlim, alim), checker, robot,
                        vlim, alim, clear_min, gap_m, budget=budget)
        if done is None:
            raise PlannerInputError("no executed motion along the path's own segments passes "
                                    "the collision and limit checks", field="waypoints")
        parts.append(done[0])
        k_max = max(k_max, done[1])
        lowest = min(lowest, done[2])
        kinds.append(done[3])
    executed = parts[0]
    times = [0.0, parts[0].duration]
    for part in parts[1:]:
        executed = executed.then(part)
        times.append(executed.duration)
    return executed, k_max, lowest, merge_kinds(*kinds), np.array(times)


def _stop_and_go_profile(path, vlim, alim) -> _Profile:
    breaks, coef, grid, piece, _, x, u, t = _stop_and_go(path, vlim, alim)
    return _scaled_profile(breaks, coef, grid, piece, np.arange(len(path)), x, u, t, vlim, alim, 0.0,
                           STOP_AND_GO, 0)


__all__ = ["MotionChecker", "SMOOTHING_S", "TimeBudgetSpent", "Trajectory", "kind_minima", "merge_kinds",
           "motion_is_free", "smooth_path",
           "time_parameterize",
           "STOP_AND_GO", "TOPPRA_SPLINE"]
