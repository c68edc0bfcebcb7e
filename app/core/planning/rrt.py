"""Global fallback: bidirectional RRT-Connect in joint space on the certified capsule geometry.

The potential field is local; where it ends ``not_reached`` a sampling planner takes the rest of
the time budget (issue 8). Everything here runs on the planner's own collision model (the link
capsules of ``app.core.model.robot.Chain`` against the scene's capsules, ``app.core.planning.loop._evaluate``)
and nothing is ever assumed free:

- a **node** is kept only when its clearance (every link capsule against every obstacle that
  can matter) is at least ``margin``;
- an **edge** ``q_a -> q_b`` is kept only when it is certified by the motion bound: along a
  straight joint move no robot point travels farther than ``B = sum_j reach_j |dq_j|``, so a
  piece whose end clearances satisfy ``(c_a - margin) + (c_b - margin) > B`` keeps at least
  ``margin`` everywhere (``docs/planner.md``, "Certifying a move without sampling"); otherwise
  its midpoint is evaluated and both halves certified in turn (``_edge_free``). The known
  clearances of the tree nodes are reused, so a short edge in open space costs no evaluation.

A clearance evaluation is ``_evaluate`` restricted to the obstacles that can hold the minimum
(a bounding-sphere broad phase, exact: 3.2 us instead of 7.5 us on issue 8's canopies), and
edges are bisected coarse to fine, so a blocked edge is refused after a few evaluations.

``rrt_connect`` grows the two trees (Kuffner and LaValle 2000) in one compiled kernel
(``_grow``): nearest neighbour by a linear scan over the preallocated node arrays (Euclidean in
joint space), samples uniform in the start-goal box grown by ``sample_padding`` from a private
``np.random.default_rng(seed)`` handed in by chunks, the clock read every ``check_every``
iterations. ``shortcut`` splices straight chords
between random points of a path (each chord certified the same way before it replaces
anything; a chord is taken only when it is shorter). ``plan_fallback`` chains both and
validates the result with coal (``app.core.collision.validate.validate_path``): a path that fails is never
returned.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from enum import Enum

import numpy as np
from numba import njit, objmode

from app.core.errors import (
    GoalInCollisionError,
    PlannerInputError,
    SettingsError,
    ShapeError,
    StartInCollisionError,
)
from app.core.collision.geometry import chain_arrays, link_capsules
from app.core.planning.loop import _APF_D0, _ESC_DIST, _bound, _evaluate
from app.core.result import Status
from app.core.model.robot import RobotModel
from app.core.settings import RRTSettings
from app.core.collision.scene import Scene
from app.core.collision.validate import validate_path

# kernel outcome codes
_CONNECTED, _NEED_SAMPLES, _NODE_LIMIT, _TIME_BUDGET = 0, 1, 2, 3
# what one extension did
_TRAPPED, _ADVANCED, _REACHED = 0, 1, 2
# slots of the kernel's int64 state vector
_S_ACTIVE, _S_ITER, _S_EVALS, _S_CONN0, _S_CONN1 = range(5)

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


_QUEUE = 1024
"""Pieces an edge certification may hold at once; an edge needing more is refused (never
assumed free)."""


@njit(cache=True)
def _workspace(ch, obstacles, n, ncap, max_depth):
    """Buffers the kernels reuse: _evaluate's, the broad phase's, the bisection queue, two
    joint vectors."""
    prm = np.zeros(_ESC_DIST + 1)
    prm[_APF_D0] = -1.0  # clearances only, no repulsion
    nobs = obstacles.shape[0]
    # bounding spheres: obstacles (centre, half length + radius), link axes (half length)
    omid = np.empty((max(nobs, 1), 3))
    orad = np.empty(max(nobs, 1))
    for i in range(nobs):
        h = 0.0
        for a in range(3):
            omid[i, a] = 0.5 * (obstacles[i, a] + obstacles[i, 3 + a])
            h += (obstacles[i, 3 + a] - obstacles[i, a]) ** 2
        orad[i] = 0.5 * math.sqrt(h) + obstacles[i, 6]
    cap_a, cap_b = ch[4], ch[5]
    chalf = np.empty(ncap)
    for k in range(ncap):
        h = 0.0
        for a in range(3):
            h += (cap_b[k, a] - cap_a[k, a]) ** 2
        chalf[k] = 0.5 * math.sqrt(h)
    return (
        np.empty((n, 3, 3)), np.empty((n, 3)), np.empty((ncap, 3)), np.empty((ncap, 3)),
        np.empty(3), np.empty(3), np.empty(3), np.zeros(n), np.empty(ncap),
        np.empty(max(nobs, 1), dtype=np.int64), prm,
        np.empty((_QUEUE, 2)), np.empty((_QUEUE, 2)), np.empty(_QUEUE, dtype=np.int64),
        np.empty(n), np.empty(n), omid, orad, chalf, np.empty(max(nobs, 1)),
    )


@njit(cache=True)
def _clearance(ch, cap_radius, obstacles, q, ws, counter):
    """Smallest clearance (m) of any link capsule to any obstacle at ``q`` (inf: none).

    Exact, as ``_evaluate`` over every obstacle, but ``_evaluate`` only visits the obstacles
    that can hold the minimum: with bounding spheres around each link axis and each obstacle,
    ``lb_o`` (sphere gap) bounds obstacle o's clearance from below and the gap between the
    axes' midpoints minus the two radii bounds some clearance from above (``ub``); an obstacle
    with ``lb_o > ub`` cannot be the nearest and is skipped.
    """
    counter[_S_EVALS] += 1
    nobs = obstacles.shape[0]
    if nobs == 0:
        return np.inf
    rot, pos, ca, cb, near = ws[0], ws[1], ws[2], ws[3], ws[9]
    omid, orad, chalf, lbs = ws[16], ws[17], ws[18], ws[19]
    link_capsules(ch, q, rot, pos, ca, cb)
    ncap = ca.shape[0]
    ub = np.inf
    for i in range(nobs):
        lb = np.inf
        for k in range(ncap):
            dx = 0.5 * (ca[k, 0] + cb[k, 0]) - omid[i, 0]
            dy = 0.5 * (ca[k, 1] + cb[k, 1]) - omid[i, 1]
            dz = 0.5 * (ca[k, 2] + cb[k, 2]) - omid[i, 2]
            d = math.sqrt(dx * dx + dy * dy + dz * dz)
            u = d - cap_radius[k] - obstacles[i, 6]
            if u < ub:
                ub = u
            v = d - chalf[k] - cap_radius[k] - orad[i]
            if v < lb:
                lb = v
        lbs[i] = lb
    count = 0
    for i in range(nobs):
        if lbs[i] <= ub:
            near[count] = i
            count += 1
    c, _ = _evaluate(ch, cap_radius, obstacles, near, count, False, -1.0, 0, ws[10], q,
                     rot, pos, ca, cb, ws[4], ws[5], ws[6], ws[7], ws[8])
    return c


@njit(cache=True)
def _edge_free(ch, cap_radius, reach, obstacles, q_a, c_a, q_b, c_b, margin, max_depth, ws,
               counter):
    """True if every point of the straight move q_a -> q_b keeps ``margin`` (m) of clearance.

    ``c_a``, ``c_b`` are the known clearances at the ends. Bisection on the motion bound, as
    ``loop.certify_segment``, with the margin kept along the pieces and not only at the
    evaluated configurations: a piece is free when ``(c0 - m) + (c1 - m)`` exceeds the bound
    on any point's travel along it (then no point comes closer than ``m``). The pieces are
    taken coarse to fine (a FIFO queue), so a blocked edge is usually refused after a few
    evaluations; an edge that would need more than ``_QUEUE`` pieces at once, or pieces
    finer than ``max_depth`` halvings, is refused.
    """
    if c_a < margin or c_b < margin:
        return False
    n = q_a.shape[0]
    qt, qc, qd, dq, qm = ws[11], ws[12], ws[13], ws[14], ws[15]
    qt[0, 0], qt[0, 1] = 0.0, 1.0
    qc[0, 0], qc[0, 1] = c_a, c_b
    qd[0] = 0
    head, size = 0, 1
    while size > 0:
        t0, t1 = qt[head, 0], qt[head, 1]
        c0, c1 = qc[head, 0], qc[head, 1]
        depth = qd[head]
        head = (head + 1) % _QUEUE
        size -= 1
        for j in range(n):
            dq[j] = (t1 - t0) * (q_b[j] - q_a[j])
        if (c0 - margin) + (c1 - margin) > _bound(reach, dq):
            continue
        if depth >= max_depth or size + 2 > _QUEUE:
            return False
        tm = 0.5 * (t0 + t1)
        for j in range(n):
            qm[j] = q_a[j] + tm * (q_b[j] - q_a[j])
        cm = _clearance(ch, cap_radius, obstacles, qm, ws, counter)
        if cm < margin:
            return False
        tail = (head + size) % _QUEUE
        qt[tail, 0], qt[tail, 1] = t0, tm
        qc[tail, 0], qc[tail, 1] = c0, cm
        qd[tail] = depth + 1
        tail = (tail + 1) % _QUEUE
        qt[tail, 0], qt[tail, 1] = tm, t1
        qc[tail, 0], qc[tail, 1] = cm, c1
        qd[tail] = depth + 1
        size += 2
    return True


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
def _extend(ch, cap_radius, reach, obstacles, nodes, parent, clear, count, t, near, target,
            step, halvings, margin, max_depth, max_nodes, ws, counter, q_new):
    """Grow tree ``t`` from node ``near`` towards ``target`` by at most ``step`` rad.

    A move that is not free is retried at half the length, up to ``halvings`` times. Returns
    (outcome, index of the node that ends the move): ``_REACHED`` when the target was reached
    (added, or already the node), ``_ADVANCED`` when a move short of it was added,
    ``_TRAPPED`` when no move was free (or the node limit is hit).
    """
    n = target.shape[0]
    d = 0.0
    for j in range(n):
        e = target[j] - nodes[t, near, j]
        d += e * e
    d = math.sqrt(d)
    if d <= 1e-12:
        return _REACHED, near
    if count[0] + count[1] >= max_nodes:
        return _TRAPPED, near
    length = step
    for _h in range(halvings + 1):
        if d <= length:
            for j in range(n):
                q_new[j] = target[j]
            outcome = _REACHED
        else:
            s = length / d
            for j in range(n):
                q_new[j] = nodes[t, near, j] + s * (target[j] - nodes[t, near, j])
            outcome = _ADVANCED
        c_new = _clearance(ch, cap_radius, obstacles, q_new, ws, counter)
        if c_new >= margin and _edge_free(ch, cap_radius, reach, obstacles, nodes[t, near],
                                          clear[t, near], q_new, c_new, margin, max_depth, ws,
                                          counter):
            k = count[t]
            for j in range(n):
                nodes[t, k, j] = q_new[j]
            parent[t, k] = near
            clear[t, k] = c_new
            count[t] = k + 1
            return outcome, k
        length = 0.5 * min(length, d)
    return _TRAPPED, near


@njit(cache=True)
def _grow(ch, cap_radius, reach, obstacles, lo, span, nodes, parent, clear, count, state,
          samples, step, halvings, margin, max_depth, max_nodes, goal_bias, connect, balance,
          deadline, check_every):
    """Run RRT-Connect iterations over ``samples`` (rows of n + 1 uniforms in [0, 1)).

    Tree 0 is rooted at the start, tree 1 at the goal; ``state`` carries which tree extends
    next, the iteration and evaluation counters and, once connected, the meeting nodes
    (``state[_S_CONN0]`` in tree 0, ``state[_S_CONN1]`` in tree 1, the same configuration).
    Returns ``_CONNECTED``, ``_NODE_LIMIT``, ``_TIME_BUDGET``, or ``_NEED_SAMPLES`` when the
    chunk is used up (call again with the next chunk: the trees are kept in the arrays).
    """
    n = lo.shape[0]
    ws = _workspace(ch, obstacles, n, cap_radius.shape[0], max_depth)
    target = np.empty(n)
    q_new = np.empty(n)
    for i in range(samples.shape[0]):
        it = state[_S_ITER]
        if it % check_every == 0 and it > 0:
            now = 0.0
            with objmode(now="float64"):
                now = time.perf_counter()
            if now > deadline:
                return _TIME_BUDGET
        state[_S_ITER] = it + 1
        a = state[_S_ACTIVE]
        state[_S_ACTIVE] = 1 - a  # the trees swap roles every iteration
        if balance and count[0] != count[1]:
            a = 0 if count[0] < count[1] else 1  # unless one is larger: the smaller explores
        b = 1 - a
        if samples[i, n] < goal_bias:
            for j in range(n):
                target[j] = nodes[b, 0, j]
        else:
            for j in range(n):
                target[j] = lo[j] + span[j] * samples[i, j]
        near = _nearest(nodes[a], count[a], target)
        res, ka = _extend(ch, cap_radius, reach, obstacles, nodes, parent, clear, count, a,
                          near, target, step, halvings, margin, max_depth, max_nodes, ws, state,
                          q_new)
        if res != _TRAPPED:
            # the other tree goes towards the node just added (or reached)
            for j in range(n):
                target[j] = nodes[a, ka, j]
            kb = _nearest(nodes[b], count[b], target)
            while True:
                res_b, kb_new = _extend(ch, cap_radius, reach, obstacles, nodes, parent, clear,
                                        count, b, kb, target, step, halvings, margin,
                                        max_depth, max_nodes, ws, state, q_new)
                kb = kb_new
                if res_b != _ADVANCED or not connect:
                    break
            if res_b == _REACHED:
                state[_S_CONN0] = ka if a == 0 else kb
                state[_S_CONN1] = kb if a == 0 else ka
                return _CONNECTED
        if count[0] + count[1] >= max_nodes:
            return _NODE_LIMIT
    return _NEED_SAMPLES


@njit(cache=True)
def _shortcut_kernel(ch, cap_radius, reach, obstacles, path, path_clear, draws, margin,
                     max_depth, deadline, check_every, out, out_clear, counter):
    """Random shortcuts on ``path`` (W, n) whose vertex clearances are ``path_clear``.

    Each draw picks two points (fractions of the path's length); when a vertex lies between
    them and the chord is shorter than the stretch it replaces and certified free
    (``_edge_free`` with ``margin``), it is spliced in. Writes the result to ``out`` /
    ``out_clear`` (capacity W + draws + 2) and returns its number of vertices.
    """
    n = path.shape[1]
    w = path.shape[0]
    ws = _workspace(ch, obstacles, n, cap_radius.shape[0], max_depth)
    cur = out
    cur_c = out_clear
    tmp = np.empty_like(out)
    tmp_c = np.empty_like(out_clear)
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
            now = 0.0
            with objmode(now="float64"):
                now = time.perf_counter()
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
        c1 = _clearance(ch, cap_radius, obstacles, p1, ws, counter) if f1 > 0.0 else cur_c[i1]
        c2 = _clearance(ch, cap_radius, obstacles, p2, ws, counter) if f2 > 0.0 else cur_c[i2]
        if not _edge_free(ch, cap_radius, reach, obstacles, p1, c1, p2, c2, margin, max_depth,
                          ws, counter):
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


@njit(cache=True)
def _certify_path(ch, cap_radius, reach, obstacles, path, margin, max_depth, clear, counter):
    """Clearance of every vertex into ``clear``; index of the first vertex or segment that
    does not keep ``margin`` (vertex k: 2k, segment k-k+1: 2k+1), -1 if all are free."""
    n = path.shape[1]
    ws = _workspace(ch, obstacles, n, cap_radius.shape[0], max_depth)
    for i in range(path.shape[0]):
        clear[i] = _clearance(ch, cap_radius, obstacles, path[i], ws, counter)
        if clear[i] < margin:
            return 2 * i
    for i in range(path.shape[0] - 1):
        if not _edge_free(ch, cap_radius, reach, obstacles, path[i], clear[i], path[i + 1],
                          clear[i + 1], margin, max_depth, ws, counter):
            return 2 * i + 1
    return -1


# -- Python API -------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Problem:
    """What the kernels need for one request: the chain arrays and the obstacles that matter."""

    ch: tuple
    cap_radius: np.ndarray
    reach: np.ndarray
    obstacles: np.ndarray


def _prepare(robot: RobotModel, scene: Scene, margin: float) -> _Problem:
    # imported here so that app.core.planning.planner can import this module at its top (no cycle)
    from app.core.collision.geometry import relevant_obstacles

    mask = relevant_obstacles(robot, scene, margin)
    obstacles = np.ascontiguousarray(scene.capsules[mask], dtype=np.float64)
    ch = robot.chain
    return _Problem(chain_arrays(ch), ch.cap_radius, ch.reach, obstacles)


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


def _search(robot, prob, q_start, q_goal, settings, deadline, counter):
    """The search proper: returns (code, path or None, iterations, nodes, margin used)."""
    n = robot.nq
    ws = _workspace(prob.ch, prob.obstacles, n, len(prob.cap_radius), settings.max_depth)
    c_start = _clearance(prob.ch, prob.cap_radius, prob.obstacles, q_start, ws, counter)
    if c_start <= 0.0:
        raise StartInCollisionError(
            f"the start configuration touches an obstacle (clearance {c_start * 1000:.1f} mm)",
            field="start",
        )
    c_goal = _clearance(prob.ch, prob.cap_radius, prob.obstacles, q_goal, ws, counter)
    if c_goal <= 0.0:
        raise GoalInCollisionError(
            f"the goal configuration touches an obstacle (clearance {c_goal * 1000:.1f} mm)",
            field="goal",
        )
    margin = min(settings.margin, 0.5 * c_start, 0.5 * c_goal)
    if _edge_free(prob.ch, prob.cap_radius, prob.reach, prob.obstacles, q_start, c_start,
                  q_goal, c_goal, margin, settings.max_depth, ws, counter):
        return _CONNECTED, np.array([q_start, q_goal]), 0, 2, margin

    cap = settings.max_nodes
    nodes = np.empty((2, cap, n))
    parent = np.empty((2, cap), dtype=np.int64)
    clear = np.empty((2, cap))
    nodes[0, 0], nodes[1, 0] = q_start, q_goal
    parent[:, 0] = -1
    clear[0, 0], clear[1, 0] = c_start, c_goal
    count = np.array([1, 1], dtype=np.int64)
    state = counter
    state[_S_ACTIVE] = 0
    lo, span = _sampling_box(robot, q_start, q_goal, settings.sample_padding)
    rng = np.random.default_rng(settings.seed)
    while True:
        samples = rng.random((_CHUNK, n + 1))
        code = _grow(prob.ch, prob.cap_radius, prob.reach, prob.obstacles, lo, span, nodes,
                     parent, clear, count, state, samples, settings.step,
                     settings.halvings, margin,
                     settings.max_depth, settings.max_nodes, settings.goal_bias,
                     settings.connect, settings.balance, deadline, settings.check_every)
        if code != _NEED_SAMPLES:
            break
    total = int(count[0] + count[1])
    if code != _CONNECTED:
        return code, None, int(state[_S_ITER]), total, margin
    half0 = _trace(nodes[0], parent[0], int(state[_S_CONN0]))[::-1]
    half1 = _trace(nodes[1], parent[1], int(state[_S_CONN1]))
    path = np.array(half0 + half1[1:])  # the meeting configuration once
    path[0], path[-1] = q_start, q_goal
    return code, path, int(state[_S_ITER]), total, margin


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
    clamp_tol: float = 1e-6,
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
    prob = _prepare(robot, scene, max(settings.margin, settings.shortcut_margin))
    return _rrt(robot, prob, q_start, q_goal, settings, t0, t0 + time_budget_s)


def _rrt(robot, prob, q_start, q_goal, settings, t0, deadline) -> FallbackResult:
    counter = np.zeros(5, dtype=np.int64)
    code, path, iterations, nodes, margin = _search(robot, prob, q_start, q_goal, settings,
                                                    deadline, counter)
    if path is None:
        reason = FallbackReason.NODE_LIMIT if code == _NODE_LIMIT else FallbackReason.TIME_BUDGET
        return _not_reached(reason, robot.nq, t0, settings.seed, iterations, nodes,
                            int(counter[_S_EVALS]), margin,
                            search_time_ms=(time.perf_counter() - t0) * 1e3)
    ms = (time.perf_counter() - t0) * 1e3
    length = _length(path)
    return FallbackResult(
        status=Status.REACHED, reason=None, path=path, iterations=iterations, nodes=nodes,
        evaluations=int(counter[_S_EVALS]), planning_time_ms=ms, seed=settings.seed,
        search_time_ms=ms, raw_length_rad=length, path_length_rad=length, margin_m=margin,
    )


def shortcut(
    robot: RobotModel,
    scene: Scene,
    path,
    settings: RRTSettings | None = None,
    time_budget_s: float = 0.05,
) -> np.ndarray:
    """``path`` (W, n) shortened by ``settings.shortcut_iterations`` random shortcuts.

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
    prob = _prepare(robot, scene, max(settings.margin, settings.shortcut_margin))
    counter = np.zeros(5, dtype=np.int64)
    ws = _workspace(prob.ch, prob.obstacles, robot.nq, len(prob.cap_radius), settings.max_depth)
    ends = min(_clearance(prob.ch, prob.cap_radius, prob.obstacles, arr[0], ws, counter),
               _clearance(prob.ch, prob.cap_radius, prob.obstacles, arr[-1], ws, counter))
    margin = min(settings.margin, 0.5 * ends) if ends > 0.0 else settings.margin
    clear = np.empty(len(arr))
    bad = _certify_path(prob.ch, prob.cap_radius, prob.reach, prob.obstacles, arr, margin,
                        settings.max_depth, clear, counter)
    if bad >= 0:
        what = f"configuration {bad // 2}" if bad % 2 == 0 else f"segment {bad // 2}-{bad // 2 + 1}"
        raise PlannerInputError(f"{what} does not keep {margin * 1000:.1f} mm of clearance",
                                field="path")
    return _shortcut(prob, arr, clear, settings, max(margin, settings.shortcut_margin),
                     t0 + time_budget_s, counter)


def _shortcut(prob, path, clear, settings, margin, deadline, counter) -> np.ndarray:
    if len(path) < 3 or settings.shortcut_iterations == 0:
        return path.copy()
    rng = np.random.default_rng(np.random.SeedSequence([settings.seed, 1]))
    draws = rng.random((settings.shortcut_iterations, 2))
    cap = len(path) + settings.shortcut_iterations + 2
    out = np.empty((cap, path.shape[1]))
    out_clear = np.empty(cap)
    w = _shortcut_kernel(prob.ch, prob.cap_radius, prob.reach, prob.obstacles, path, clear,
                         draws, margin, settings.max_depth, deadline, settings.check_every, out,
                         out_clear, counter)
    result = out[:w].copy()
    result[0], result[-1] = path[0], path[-1]
    return result


def plan_fallback(
    robot: RobotModel,
    scene: Scene,
    start,
    goal,
    settings: RRTSettings | None = None,
    time_budget_s: float = 0.2,
    *,
    clamp_tol: float = 1e-6,
    simplify_tolerance: float = 0.005,
) -> FallbackResult:
    """RRT-Connect, then shortcuts, then the independent coal validation (``validate_path``).

    The search and the shortcuts share ``time_budget_s`` less ``validation_reserve_s``; the
    validation always runs after them (a few milliseconds, not cut by the clock) because
    nothing unvalidated is returned.
    ``reached`` carries the validated (and thinned, within ``simplify_tolerance`` rad) path;
    a path that fails validation comes back ``not_reached`` with ``validation_failed``.
    """
    warm_up()
    t0 = time.perf_counter()
    settings = settings or RRTSettings()
    _check_budget(time_budget_s)
    q_start = robot.check_configuration(start, "start", clamp_tol=clamp_tol)
    q_goal = robot.check_configuration(goal, "goal", clamp_tol=clamp_tol)
    prob = _prepare(robot, scene, max(settings.margin, settings.shortcut_margin))
    deadline = t0 + max(time_budget_s - settings.validation_reserve_s, 0.5 * time_budget_s)
    found = _rrt(robot, prob, q_start, q_goal, settings, t0, deadline)
    if not found.reached:
        return found
    t1 = time.perf_counter()
    counter = np.zeros(5, dtype=np.int64)
    clear = np.empty(len(found.path))
    ws = _workspace(prob.ch, prob.obstacles, robot.nq, len(prob.cap_radius), settings.max_depth)
    for i, q in enumerate(found.path):
        clear[i] = _clearance(prob.ch, prob.cap_radius, prob.obstacles, q, ws, counter)
    short = _shortcut(prob, found.path, clear, settings,
                      max(found.margin_m, settings.shortcut_margin), deadline, counter)
    t2 = time.perf_counter()
    report = validate_path(robot, scene, short, tolerance=simplify_tolerance)
    t3 = time.perf_counter()
    times = dict(search_time_ms=found.search_time_ms, shortcut_time_ms=(t2 - t1) * 1e3,
                 validation_time_ms=(t3 - t2) * 1e3)
    evaluations = found.evaluations + int(counter[_S_EVALS])
    if not report.valid:
        return _not_reached(FallbackReason.VALIDATION_FAILED, robot.nq, t0, settings.seed,
                            found.iterations, found.nodes, evaluations, found.margin_m, **times)
    out = report.waypoints.copy()
    out[0], out[-1] = q_start, q_goal
    return FallbackResult(
        status=Status.REACHED, reason=None, path=out, iterations=found.iterations,
        nodes=found.nodes, evaluations=evaluations,
        planning_time_ms=(time.perf_counter() - t0) * 1e3, seed=settings.seed,
        raw_length_rad=found.raw_length_rad, path_length_rad=_length(out),
        min_clearance_m=float(report.min_clearance), margin_m=found.margin_m, **times,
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
    prob = _prepare(body, scene, 0.0)
    settings = RRTSettings(step=0.05, shortcut_iterations=10, sample_padding=2.0, check_every=1)
    found = _rrt(body, prob, np.array([0.0, 0.0]), np.array([1.0, 0.0]), settings,
                 time.perf_counter(), time.perf_counter() + 60.0)
    if found.reached:
        counter = np.zeros(5, dtype=np.int64)
        clear = np.full(len(found.path), 0.1)
        _shortcut(prob, found.path, clear, settings, 0.0, time.perf_counter() + 60.0, counter)
        _certify_path(prob.ch, prob.cap_radius, prob.reach, prob.obstacles, found.path, 0.0,
                      settings.max_depth, clear, counter)


__all__ = [
    "FallbackReason",
    "FallbackResult",
    "RRTSettings",
    "plan_fallback",
    "rrt_connect",
    "shortcut",
    "warm_up",
]
