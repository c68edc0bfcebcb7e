"""Global fallback: bidirectional RRT-Connect in joint space on the certified capsule geometry.

The potential field is local; where it ends ``not_reached`` a sampling planner takes the rest of
the time budget (issue 8). Everything here runs on the request's collision model
(``collision.world.CollisionModel``: the arm against the scene, its surroundings and itself)
and the one certification kernel (``collision.certify``); nothing is ever assumed free:

- a **node** is kept only when its slack (every pair's clearance less its margin) is positive;
- an **edge** ``q_a -> q_b`` is kept only when ``certify`` proves it free with ``margin`` (the
  motion-bound rule, ``docs/planner.md``, "Certifying a move without sampling"). The known
  slacks of the tree nodes are reused, so a short edge in open space costs no evaluation, and
  edges are bisected coarse to fine, so a blocked edge is refused after a few evaluations.

``rrt_connect`` grows the two trees (Kuffner and LaValle 2000) in one compiled kernel
(``_grow``): nearest neighbour by a linear scan over the preallocated node arrays (Euclidean in
joint space), samples uniform in the start-goal box grown by ``sample_padding`` from a private
``np.random.default_rng(seed)`` handed in by chunks, the clock read every ``check_every``
iterations. ``shortcut`` splices straight chords into a path: first greedily from each vertex
to the farthest later one it reaches, then between random points of the path (each chord
certified the same way before it replaces anything; a chord is taken only when it is shorter). ``plan_fallback`` chains both and
validates the result with coal (``app.core.collision.validate.validate_path``): a path that fails is never
returned.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from enum import Enum
from typing import NamedTuple

import numpy as np
from numba import njit

from app.core.collision import certify as K
from app.core.collision.scene import Scene
from app.core.collision.validate import validate_path
from app.core.collision.world import CollisionModel, collision_model
from app.core.defaults import CLAMP_TOL
from app.core.errors import (
    PlannerInputError,
    SettingsError,
    ShapeError,
)
from app.core.model.robot import RobotModel
from app.core.planning.loop import job_clock
from app.core.result import Status
from app.core.settings import RRTSettings

# kernel outcome codes
_CONNECTED, _NEED_SAMPLES, _NODE_LIMIT, _TIME_BUDGET = 0, 1, 2, 3
# what one extension did
_TRAPPED, _ADVANCED, _REACHED = 0, 1, 2


class Trees(NamedTuple):
    """The two trees in preallocated arrays (tree 0 rooted at the start, tree 1 at the goal)."""

    nodes: np.ndarray
    """(2, max_nodes, n) configurations, rad."""
    parent: np.ndarray
    """(2, max_nodes) int64: each node's parent in its tree (-1 for the root)."""
    slack: np.ndarray
    """(2, max_nodes, slots) each node's slot slacks (``collision.certify``), m."""
    count: np.ndarray
    """(2,) int64 nodes per tree."""
    turn: np.ndarray
    """(1,) int64: the tree that extends next."""
    iterations: np.ndarray
    """(1,) int64: samples drawn so far."""
    meeting: np.ndarray
    """(2,) int64: once connected, the meeting node in tree 0 and in tree 1 (the same
    configuration)."""


class SearchParams(NamedTuple):
    """What one search reads (``RRTSettings`` with the margin in force and the deadline)."""

    step: float
    halvings: int
    margin: float
    max_depth: int
    max_nodes: int
    goal_bias: float
    connect: bool
    balance: bool
    deadline: float
    """``time.perf_counter()`` value at which the search stops."""
    check_every: int

_CHUNK = 512
"""Samples handed to the kernel per call (a chunk costs ~7 us to draw)."""

_SNAP = 1e-3
"""Shortcut points closer than this fraction of a segment to one of its ends snap onto it."""


class FallbackReason(str, Enum):
    """Why the fallback ended without a path (values shared with ``result.Reason`` where equal)."""

    TIME_BUDGET = "time_budget"
    NODE_LIMIT = "node_limit"
    """Both trees together hold ``max_nodes`` nodes and have not met."""
    VALIDATION_FAILED = "validation_failed"
    """The path did not pass the independent coal check (never returned)."""


@dataclass(frozen=True)
class FallbackResult:
    """Outcome of ``rrt_connect`` or ``plan_fallback``. ``path`` is (W, n) radians, empty
    unless ``status`` is reached; its first row is the start and its last the goal, exactly."""

    status: Status
    reason: FallbackReason | None
    path: np.ndarray
    iterations: int
    """Samples drawn (RRT-Connect iterations)."""
    nodes: int
    """Nodes in both trees when the search ended."""
    evaluations: int
    """Clearance evaluations by the compiled kernels (every link against every obstacle)."""
    planning_time_ms: float
    """Wall time from entering the call to its result (for ``plan_fallback``: search,
    shortcutting and validation)."""
    seed: int
    search_time_ms: float = 0.0
    shortcut_time_ms: float = 0.0
    validation_time_ms: float = 0.0
    raw_length_rad: float = 0.0
    """Joint-space length of the path as the trees found it."""
    path_length_rad: float = 0.0
    """Joint-space length of ``path``."""
    min_clearance_m: float = math.inf
    """Smallest coal clearance at the validated configurations (``plan_fallback`` only)."""
    margin_m: float = 0.0
    """The margin the search kept (``RRTSettings.margin`` or lower, see there)."""
    planner: str = "rrt_connect"

    @property
    def reached(self) -> bool:
        return self.status == Status.REACHED


# -- compiled kernels -------------------------------------------------------------------------


@njit(cache=True)
def _nearest(nodes, count, q):
    """Index of the node of ``nodes[:count]`` nearest to ``q`` (Euclidean, linear scan)."""
    best, best_d = 0, np.inf
    n = q.shape[0]
    for i in range(count):
        d = 0.0
        for j in range(n):
            e = nodes[i, j] - q[j]
            d += e * e
        if d < best_d:
            best, best_d = i, d
    return best


@njit(cache=True)
def _extend(world, ws, trees, prm, t, near, target, q_new, s_new):
    """Grow tree ``t`` from node ``near`` towards ``target`` by at most ``step`` rad.

    A move that is not free is retried at half the length, up to ``halvings`` times. Returns
    (outcome, index of the node that ends the move): ``_REACHED`` when the target was reached
    (added, or already the node), ``_ADVANCED`` when a move short of it was added,
    ``_TRAPPED`` when no move was free (or the node limit is hit).
    """
    nodes, parent, slack, count = trees.nodes, trees.parent, trees.slack, trees.count
    n = target.shape[0]
    d = 0.0
    for j in range(n):
        e = target[j] - nodes[t, near, j]
        d += e * e
    d = math.sqrt(d)
    if d <= 1e-12:
        return _REACHED, near
    if count[0] + count[1] >= prm.max_nodes:
        return _TRAPPED, near
    length = prm.step
    for _h in range(prm.halvings + 1):
        if d <= length:
            for j in range(n):
                q_new[j] = target[j]
            outcome = _REACHED
        else:
            s = length / d
            for j in range(n):
                q_new[j] = nodes[t, near, j] + s * (target[j] - nodes[t, near, j])
            outcome = _ADVANCED
        if K.free_slacks(world, ws, q_new, prm.margin, s_new) > 0.0 and K.certify(
                world, ws, nodes[t, near], slack[t, near], q_new, s_new, prm.margin,
                prm.max_depth) > -np.inf:
            k = count[t]
            for j in range(n):
                nodes[t, k, j] = q_new[j]
            parent[t, k] = near
            slack[t, k] = s_new
            count[t] = k + 1
            return outcome, k
        length = 0.5 * min(length, d)
    return _TRAPPED, near


@njit(cache=True)
def _grow(world, ws, trees, prm, lo, span, samples):
    """Run RRT-Connect iterations over ``samples`` (rows of n + 1 uniforms in [0, 1)).

    The trees, which one extends next, the iteration count and, once connected, the meeting
    nodes are in ``trees``. Returns ``_CONNECTED``, ``_NODE_LIMIT``, ``_TIME_BUDGET``, or
    ``_NEED_SAMPLES`` when the chunk is used up (call again with the next chunk: the trees
    are kept in the arrays).
    """
    nodes, count = trees.nodes, trees.count
    n = lo.shape[0]
    target = np.empty(n)
    q_new = np.empty(n)
    s_new = np.empty(trees.slack.shape[2])
    for i in range(samples.shape[0]):
        it = trees.iterations[0]
        if it % prm.check_every == 0 and it > 0:
            # +inf once the job is cancelled (app.core.clock); a small compiled helper, not an
            # object-mode block here, whose closure numba would unpickle at every read
            # (loop.perf_counter says why)
            now = job_clock()
            if now > prm.deadline:
                return _TIME_BUDGET
        trees.iterations[0] = it + 1
        a = trees.turn[0]
        trees.turn[0] = 1 - a  # the trees swap roles every iteration
        if prm.balance and count[0] != count[1]:
            a = 0 if count[0] < count[1] else 1  # unless one is larger: the smaller explores
        b = 1 - a
        if samples[i, n] < prm.goal_bias:
            for j in range(n):
                target[j] = nodes[b, 0, j]
        else:
            for j in range(n):
                target[j] = lo[j] + span[j] * samples[i, j]
        near = _nearest(nodes[a], count[a], target)
        res, ka = _extend(world, ws, trees, prm, a, near, target, q_new, s_new)
        if res != _TRAPPED:
            # the other tree goes towards the node just added (or reached)
            for j in range(n):
                target[j] = nodes[a, ka, j]
            kb = _nearest(nodes[b], count[b], target)
            while True:
                res_b, kb = _extend(world, ws, trees, prm, b, kb, target, q_new, s_new)
                if res_b != _ADVANCED or not prm.connect:
                    break
            if res_b == _REACHED:
                trees.meeting[0] = ka if a == 0 else kb
                trees.meeting[1] = kb if a == 0 else ka
                return _CONNECTED
        if count[0] + count[1] >= prm.max_nodes:
            return _NODE_LIMIT
    return _NEED_SAMPLES


@njit(cache=True)
def _vertex_slacks(world, ws, path, margin, out):
    """Each vertex's slot slacks (m) with ``margin`` into ``out`` (W, slots): one compiled call
    instead of W calls from Python (~10 us each)."""
    for i in range(path.shape[0]):
        K.slacks(world, ws, path[i], margin, out[i])


@njit(cache=True)
def _greedy_kernel(world, ws, path, path_clear, margin, max_depth, deadline, out, out_clear):
    """Vertex-to-vertex shortcuts on ``path`` (W, n) whose vertex slot slacks (with ``margin``)
    are ``path_clear`` (W, slots): from the current vertex, the farthest later one that a
    straight move certified free with ``margin`` reaches becomes the next (tried from the far
    end down; a consecutive vertex is the path's own certified segment).

    Cheaper per rad removed than random chords: a blocked chord is refused after a few
    evaluations (coarse to fine), so the cost is mostly the chords kept, each certified once.
    Writes the kept vertices to ``out`` / ``out_clear`` (capacity W) and returns their number;
    once ``deadline`` (``time.perf_counter()`` s) passes, or the job is cancelled, it keeps the
    rest of the path as it is. ``plan_fallback`` gives it the whole budget's end, not the
    search's deadline: the coal validation that follows is never cut and costs more on a path
    left long (bench_hard's fallback scenes: 16 ms median on the trees' path, 12 ms after this
    pass, which takes ~1 ms), so this pass may spend the validation's reserve.
    """
    w = path.shape[0]
    out[0] = path[0]
    out_clear[0] = path_clear[0]
    m = 1
    i = 0
    while i < w - 1:
        nxt = i + 1
        if job_clock() <= deadline:
            for j in range(w - 1, i + 1, -1):
                if K.certify(world, ws, path[i], path_clear[i], path[j], path_clear[j],
                             margin, max_depth) > -np.inf:
                    nxt = j
                    break
        out[m] = path[nxt]
        out_clear[m] = path_clear[nxt]
        m += 1
        i = nxt
    return m


@njit(cache=True)
def _shortcut_kernel(world, ws, path, path_clear, draws, margin, max_depth, deadline,
                     check_every, out, out_clear):
    """Random shortcuts on ``path`` (W, n) whose vertex slot slacks (with ``margin``) are
    ``path_clear`` (W, slots).

    Each draw picks two points (fractions of the path's length); when a vertex lies between
    them and the chord is shorter than the stretch it replaces and certified free with
    ``margin``, it is spliced in. Writes the result to ``out`` / ``out_clear`` (capacity
    W + draws + 2) and returns its number of vertices.
    """
    n = path.shape[1]
    w = path.shape[0]
    cur = out
    cur_c = out_clear
    tmp = np.empty_like(out)
    tmp_c = np.empty_like(out_clear)
    c1 = np.empty(out_clear.shape[1])
    c2 = np.empty(out_clear.shape[1])
    for i in range(w):
        for j in range(n):
            cur[i, j] = path[i, j]
        cur_c[i] = path_clear[i]
    swapped = False
    cum = np.empty(out.shape[0])
    p1 = np.empty(n)
    p2 = np.empty(n)
    for it in range(draws.shape[0]):
        if w < 3:
            break
        if it % check_every == 0 and it > 0:
            now = job_clock()  # +inf once cancelled; a small helper (see _grow)
            if now > deadline:
                break
        cum[0] = 0.0
        for i in range(w - 1):
            s = 0.0
            for j in range(n):
                e = cur[i + 1, j] - cur[i, j]
                s += e * e
            cum[i + 1] = cum[i] + math.sqrt(s)
        total = cum[w - 1]
        if total <= 0.0:
            break
        u, v = draws[it, 0] * total, draws[it, 1] * total
        if u > v:
            u, v = v, u
        # locate both points as (segment, fraction), snapping onto vertices
        i1 = 0
        while i1 < w - 2 and cum[i1 + 1] <= u:
            i1 += 1
        i2 = i1
        while i2 < w - 2 and cum[i2 + 1] <= v:
            i2 += 1
        len1 = cum[i1 + 1] - cum[i1]
        len2 = cum[i2 + 1] - cum[i2]
        f1 = (u - cum[i1]) / len1 if len1 > 0.0 else 0.0
        f2 = (v - cum[i2]) / len2 if len2 > 0.0 else 0.0
        if f1 < _SNAP:
            f1 = 0.0
        elif f1 > 1.0 - _SNAP:
            i1, f1 = i1 + 1, 0.0
        if f2 < _SNAP:
            f2 = 0.0
        elif f2 > 1.0 - _SNAP:
            i2, f2 = i2 + 1, 0.0
        # vertices strictly between the two points: i1 + 1 .. last
        last = i2 if f2 > 0.0 else i2 - 1
        if last < i1 + 1:
            continue
        for j in range(n):
            p1[j] = cur[i1, j] + f1 * (cur[i1 + 1, j] - cur[i1, j]) if f1 > 0.0 else cur[i1, j]
            p2[j] = cur[i2, j] + f2 * (cur[i2 + 1, j] - cur[i2, j]) if f2 > 0.0 else cur[i2, j]
        old = (cum[i2] + f2 * len2) - (cum[i1] + f1 * len1)
        s = 0.0
        for j in range(n):
            e = p2[j] - p1[j]
            s += e * e
        chord = math.sqrt(s)
        if chord >= old - 1e-9:
            continue
        if f1 > 0.0:
            if not K.free_slacks(world, ws, p1, margin, c1) > 0.0:
                continue
        else:
            c1[:] = cur_c[i1]
        if f2 > 0.0:
            if not K.free_slacks(world, ws, p2, margin, c2) > 0.0:
                continue
        else:
            c2[:] = cur_c[i2]
        if K.certify(world, ws, p1, c1, p2, c2, margin, max_depth) == -np.inf:
            continue
        # splice: vertices 0..i1, p1 (if inside a segment), p2 (if inside), the rest
        m = 0
        for i in range(i1 + 1):
            tmp[m] = cur[i]
            tmp_c[m] = cur_c[i]
            m += 1
        if f1 > 0.0:
            tmp[m] = p1
            tmp_c[m] = c1
            m += 1
        if f2 > 0.0:
            tmp[m] = p2
            tmp_c[m] = c2
            m += 1
            first = i2 + 1
        else:
            first = i2
        for i in range(first, w):
            tmp[m] = cur[i]
            tmp_c[m] = cur_c[i]
            m += 1
        cur, tmp = tmp, cur
        cur_c, tmp_c = tmp_c, cur_c
        swapped = not swapped
        w = m
    if swapped:
        for i in range(w):
            out[i] = cur[i]
            out_clear[i] = cur_c[i]
    return w


# -- Python API -------------------------------------------------------------------------------


def _model(robot: RobotModel, scene, settings: RRTSettings) -> CollisionModel:
    """The collision model to search in: the caller's, or one built for a bare scene."""
    if isinstance(scene, CollisionModel):
        return scene
    return collision_model(robot, scene, influence=max(settings.margin, settings.shortcut_margin))


def end_margin(model: CollisionModel, q_start: np.ndarray, q_goal: np.ndarray,
               margin: float, *, by_kind: tuple | None = None) -> float:
    """``margin`` lowered to half the obstacle clearance of an end that is closer (but clear),
    so a path can leave it; the self margin likewise (``model.world.self_margin``,
    ``CollisionModel.leave_self_margin``). ``by_kind``: both ends' ``model.clearance_by_kind``
    when the caller has them already."""
    if by_kind is None:
        by_kind = (model.clearance_by_kind(q_start), model.clearance_by_kind(q_goal))
    obstacle = min(min(kinds["scene"], kinds["environment"]) for kinds in by_kind)
    model.leave_self_margin(own=min(kinds["self"] for kinds in by_kind))
    return min(margin, 0.5 * obstacle)


def _length(path: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()) if len(path) > 1 else 0.0


def _sampling_box(robot: RobotModel, q_start, q_goal, padding):
    if padding is None:
        return robot.lower.copy(), robot.upper - robot.lower
    lo = np.maximum(robot.lower, np.minimum(q_start, q_goal) - padding)
    hi = np.minimum(robot.upper, np.maximum(q_start, q_goal) + padding)
    return lo, hi - lo


def _trace(nodes: np.ndarray, parent: np.ndarray, k: int) -> list[np.ndarray]:
    """Configurations from node ``k`` back to the tree's root."""
    out = []
    while k >= 0:
        out.append(nodes[k].copy())
        k = int(parent[k]) if k > 0 else -1
    return out


def _search(robot, model, q_start, q_goal, settings, deadline):
    """The search proper: returns (code, path or None, iterations, nodes, margin used)."""
    n = robot.nq
    w, ws = model.world, model.ws
    model.check_ends(q_start, q_goal)
    margin = end_margin(model, q_start, q_goal, settings.margin)
    s_start = model.slacks(q_start, margin)
    s_goal = model.slacks(q_goal, margin)
    if K.certify(w, ws, q_start, s_start, q_goal, s_goal, margin, settings.max_depth) > -np.inf:
        return _CONNECTED, np.array([q_start, q_goal]), 0, 2, margin

    cap = settings.max_nodes
    trees = Trees(nodes=np.empty((2, cap, n)), parent=np.empty((2, cap), dtype=np.int64),
                  slack=np.empty((2, cap, model.n_slots)), count=np.ones(2, dtype=np.int64),
                  turn=np.zeros(1, dtype=np.int64), iterations=np.zeros(1, dtype=np.int64),
                  meeting=np.zeros(2, dtype=np.int64))
    trees.nodes[0, 0], trees.nodes[1, 0] = q_start, q_goal
    trees.parent[:, 0] = -1
    trees.slack[0, 0], trees.slack[1, 0] = s_start, s_goal
    prm = SearchParams(step=float(settings.step), halvings=int(settings.halvings),
                       margin=float(margin), max_depth=int(settings.max_depth),
                       max_nodes=int(settings.max_nodes), goal_bias=float(settings.goal_bias),
                       connect=bool(settings.connect), balance=bool(settings.balance),
                       deadline=float(deadline), check_every=int(settings.check_every))
    lo, span = _sampling_box(robot, q_start, q_goal, settings.sample_padding)
    rng = np.random.default_rng(settings.seed)
    while True:
        samples = rng.random((_CHUNK, n + 1))
        code = _grow(w, ws, trees, prm, lo, span, samples)
        if code != _NEED_SAMPLES:
            break
    nodes, parent = trees.nodes, trees.parent
    total = int(trees.count[0] + trees.count[1])
    iterations = int(trees.iterations[0])
    if code != _CONNECTED:
        return code, None, iterations, total, margin
    half0 = _trace(nodes[0], parent[0], int(trees.meeting[0]))[::-1]
    half1 = _trace(nodes[1], parent[1], int(trees.meeting[1]))
    path = np.array(half0 + half1[1:])  # the meeting configuration once
    path[0], path[-1] = q_start, q_goal
    return code, path, iterations, total, margin


def _not_reached(reason, nq, t0, seed, iterations=0, nodes=0, evaluations=0, margin=0.0,
                 **times):
    return FallbackResult(
        status=Status.NOT_REACHED, reason=reason, path=np.zeros((0, nq)), iterations=iterations,
        nodes=nodes, evaluations=evaluations, planning_time_ms=(time.perf_counter() - t0) * 1e3,
        seed=seed, margin_m=margin, **times,
    )


def _check_budget(time_budget_s: float) -> None:
    if not (math.isfinite(time_budget_s) and 0.0 < time_budget_s <= 3600.0):
        raise SettingsError(f"must be in (0, 3600] s, got {time_budget_s!r}", field="time_budget_s")


def rrt_connect(
    robot: RobotModel,
    scene: Scene,
    start,
    goal,
    settings: RRTSettings | None = None,
    time_budget_s: float = 0.2,
    *,
    clamp_tol: float = CLAMP_TOL,
) -> FallbackResult:
    """Bidirectional RRT-Connect from ``start`` to ``goal`` (radians) within the joint limits.

    Raises a ``PlannerInputError`` subclass for bad input (as ``planner.plan``: shape, finite,
    limits, start or goal touching an obstacle). Returns a ``FallbackResult``: ``reached``
    with the trees' path (every node and edge certified, see the module docstring; not yet
    shortened nor validated with coal), or ``not_reached`` with ``time_budget`` or
    ``node_limit``. The same seed gives the same path unless the clock stops the search.
    """
    warm_up()  # compilation never eats the budget
    t0 = time.perf_counter()
    settings = settings or RRTSettings()
    _check_budget(time_budget_s)
    q_start = robot.check_configuration(start, "start", clamp_tol=clamp_tol)
    q_goal = robot.check_configuration(goal, "goal", clamp_tol=clamp_tol)
    return _rrt(robot, _model(robot, scene, settings), q_start, q_goal, settings, t0,
                t0 + time_budget_s)


def _rrt(robot, model, q_start, q_goal, settings, t0, deadline) -> FallbackResult:
    evals0 = int(model.ws.counts[K.C_EVALS])
    code, path, iterations, nodes, margin = _search(robot, model, q_start, q_goal, settings,
                                                    deadline)
    evaluations = int(model.ws.counts[K.C_EVALS]) - evals0
    if path is None:
        reason = FallbackReason.NODE_LIMIT if code == _NODE_LIMIT else FallbackReason.TIME_BUDGET
        return _not_reached(reason, robot.nq, t0, settings.seed, iterations, nodes,
                            evaluations, margin,
                            search_time_ms=(time.perf_counter() - t0) * 1e3)
    ms = (time.perf_counter() - t0) * 1e3
    length = _length(path)
    return FallbackResult(
        status=Status.REACHED, reason=None, path=path, iterations=iterations, nodes=nodes,
        evaluations=evaluations, planning_time_ms=ms, seed=settings.seed,
        search_time_ms=ms, raw_length_rad=length, path_length_rad=length, margin_m=margin,
    )


def shortcut(
    robot: RobotModel,
    scene: Scene,
    path,
    settings: RRTSettings | None = None,
    time_budget_s: float = 0.05,
) -> np.ndarray:
    """``path`` (W, n) shortened by the greedy pass (``settings.shortcut_greedy``) and
    ``settings.shortcut_iterations`` random shortcuts.

    The input is certified first (every vertex and segment keeps ``settings.margin``, or the
    smaller clearance of its two ends if that is below it); a path that does not raises
    ``PlannerInputError`` (field ``path``). Every chord spliced in is certified the same way,
    keeping ``settings.shortcut_margin``, before it replaces anything, and is strictly shorter
    than what it replaces, so the result
    is no longer than the input, starts and ends on the same configurations, and every one of
    its segments is certified. Stops early when ``time_budget_s`` is spent.
    """
    warm_up()
    t0 = time.perf_counter()
    settings = settings or RRTSettings()
    _check_budget(time_budget_s)
    arr = np.ascontiguousarray(path, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != robot.nq or len(arr) < 1:
        raise ShapeError(f"expected a (W, {robot.nq}) path, got shape {arr.shape}", field="path")
    if not np.all(np.isfinite(arr)):
        raise PlannerInputError("joint values must be finite numbers", field="path")
    model = _model(robot, scene, settings)
    ends = min(model.clearance(arr[0]), model.clearance(arr[-1]))
    margin = end_margin(model, arr[0], arr[-1], settings.margin) if ends > 0.0 else settings.margin
    slack = np.empty((len(arr), model.n_slots))
    bad = K.certify_path(model.world, model.ws, arr, margin, settings.max_depth, slack)
    if bad >= 0:
        what = f"configuration {bad // 2}" if bad % 2 == 0 else f"segment {bad // 2}-{bad // 2 + 1}"
        raise PlannerInputError(f"{what} does not keep {margin * 1000:.1f} mm of clearance",
                                field="path")
    return _shortcut(model, arr, settings, max(margin, settings.shortcut_margin),
                     t0 + time_budget_s)


def _shortcut(model, path, settings, margin, deadline, greedy_deadline=None) -> np.ndarray:
    """Shortcuts on a certified ``path``; every chord spliced in is free with ``margin``:
    the greedy vertex-to-vertex pass first (``RRTSettings.shortcut_greedy``, until
    ``greedy_deadline``, default ``deadline``), then the random chords
    (``shortcut_iterations``, until ``deadline``) on what it left."""
    if len(path) < 3 or (settings.shortcut_iterations == 0 and not settings.shortcut_greedy):
        return path.copy()
    slack = np.empty((len(path), model.n_slots))
    _vertex_slacks(model.world, model.ws, np.ascontiguousarray(path), margin, slack)
    if settings.shortcut_greedy:
        kept = np.empty_like(path)
        kept_clear = np.empty_like(slack)
        w = _greedy_kernel(model.world, model.ws, path, slack, margin, settings.max_depth,
                           deadline if greedy_deadline is None else greedy_deadline,
                           kept, kept_clear)
        path, slack = kept[:w], kept_clear[:w]
        if len(path) < 3 or settings.shortcut_iterations == 0:
            return path.copy()
    rng = np.random.default_rng(np.random.SeedSequence([settings.seed, 1]))
    draws = rng.random((settings.shortcut_iterations, 2))
    cap = len(path) + settings.shortcut_iterations + 2
    out = np.empty((cap, path.shape[1]))
    out_clear = np.empty((cap, model.n_slots))
    w = _shortcut_kernel(model.world, model.ws, path, slack, draws, margin, settings.max_depth,
                         deadline, settings.check_every, out, out_clear)
    result = out[:w].copy()
    result[0], result[-1] = path[0], path[-1]
    return result


def plan_fallback(
    robot: RobotModel,
    scene: Scene | CollisionModel,
    start,
    goal,
    settings: RRTSettings | None = None,
    time_budget_s: float = 0.2,
    *,
    clamp_tol: float = CLAMP_TOL,
    simplify_tolerance: float = 0.005,
    validate: bool = True,
) -> FallbackResult:
    """RRT-Connect, then shortcuts, then the independent coal validation (``validate_path``).

    ``scene``: a bare scene (checked with the robot's default surroundings) or the request's
    ``CollisionModel``. The search and the random shortcuts share ``time_budget_s`` less
    ``validation_reserve_s`` (the greedy shortcut pass may use the reserve: it makes the
    validation cheaper, see ``_greedy_kernel``); the validation always runs after them (a few milliseconds, not cut
    by the clock) because nothing unvalidated is returned (``validate=False``: the caller
    validates the motion it executes instead).
    ``reached`` carries the validated (and thinned, within ``simplify_tolerance`` rad) path;
    a path that fails validation comes back ``not_reached`` with ``validation_failed``.
    """
    warm_up()
    t0 = time.perf_counter()
    settings = settings or RRTSettings()
    _check_budget(time_budget_s)
    q_start = robot.check_configuration(start, "start", clamp_tol=clamp_tol)
    q_goal = robot.check_configuration(goal, "goal", clamp_tol=clamp_tol)
    model = _model(robot, scene, settings)
    deadline = t0 + max(time_budget_s - settings.validation_reserve_s, 0.5 * time_budget_s)
    found = _rrt(robot, model, q_start, q_goal, settings, t0, deadline)
    if not found.reached:
        return found
    t1 = time.perf_counter()
    evals0 = int(model.ws.counts[K.C_EVALS])
    short = _shortcut(model, found.path, settings,
                      max(found.margin_m, settings.shortcut_margin), deadline,
                      greedy_deadline=t0 + time_budget_s)
    evaluations = found.evaluations + int(model.ws.counts[K.C_EVALS]) - evals0
    t2 = time.perf_counter()
    if validate:
        report = validate_path(robot, model, short, tolerance=simplify_tolerance)
        out, min_clear = report.waypoints.copy(), float(report.min_clearance)
        valid = report.valid
    else:
        out, min_clear, valid = short, math.inf, True
    t3 = time.perf_counter()
    times = dict(search_time_ms=found.search_time_ms, shortcut_time_ms=(t2 - t1) * 1e3,
                 validation_time_ms=(t3 - t2) * 1e3)
    if not valid:
        return _not_reached(FallbackReason.VALIDATION_FAILED, robot.nq, t0, settings.seed,
                            found.iterations, found.nodes, evaluations, found.margin_m, **times)
    out[0], out[-1] = q_start, q_goal
    return FallbackResult(
        status=Status.REACHED, reason=None, path=out, iterations=found.iterations,
        nodes=found.nodes, evaluations=evaluations,
        planning_time_ms=(time.perf_counter() - t0) * 1e3, seed=settings.seed,
        raw_length_rad=found.raw_length_rad, path_length_rad=_length(out),
        min_clearance_m=min_clear, margin_m=found.margin_m, **times,
    )


_compiled = False


def warm_up() -> None:
    """Compile the kernels (once per process; numba caches them on disk) before a clock runs.

    Runs a tiny problem on the 2-D point robot with the clock read at every iteration: the
    first ``objmode`` clock read of a process costs ~30 ms, which must not land in a budget.
    (A worker should also plan one small request on its own robot at start, so that the
    first coal validation's set-up is paid there too.)
    """
    global _compiled
    if _compiled:
        return
    _compiled = True
    from app.core.model.robot import point_robot_2d

    body = point_robot_2d()
    scene = Scene.from_primitives([[0.5, 0.0, 0.0, 0.2]])
    settings = RRTSettings(step=0.05, shortcut_iterations=10, sample_padding=2.0, check_every=1)
    model = _model(body, scene, settings)
    found = _rrt(body, model, np.array([0.0, 0.0]), np.array([1.0, 0.0]), settings,
                 time.perf_counter(), time.perf_counter() + 60.0)
    if found.reached:
        _shortcut(model, found.path, settings, 0.0, time.perf_counter() + 60.0)
        K.certify_path(model.world, model.ws, found.path, 0.0, settings.max_depth,
                       np.empty((len(found.path), model.n_slots)))


__all__ = [
    "FallbackReason",
    "FallbackResult",
    "RRTSettings",
    "end_margin",
    "plan_fallback",
    "rrt_connect",
    "shortcut",
    "warm_up",
]
