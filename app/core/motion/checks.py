"""The kernel's checks of many configurations in one compiled call each.

The smoothing judges every waypoint of the field's path (up to a few hundred) and the timing
reports clearances per kind over a motion's points; through ``CollisionModel``'s Python methods
each is a numpy allocation and a dispatch (~8 us) around a kernel call of about the same cost.
These loops do the same work inside numba, with the same rule and the same margins
(``collision.certify``): nothing is checked less, only the Python between the checks is gone.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from app.core.collision import certify as K


@njit(cache=True)
def clearances(world, ws, qs, out):
    """Least clearance (m, ``certify.clearance``) of every row of ``qs`` into ``out``."""
    for i in range(qs.shape[0]):
        out[i] = K.clearance(world, ws, qs[i])


@njit(cache=True)
def kind_minima(world, ws, qs, out):
    """Least clearance per kind (``certify.KIND_NAMES``) over the rows of ``qs`` into ``out``
    (3,), metres; the values of ``CollisionModel.clearance_by_kind``, by the exact evaluation
    with its broad phase (``MIN``: its per-kind minima are exact, at about half the cost of
    visiting every pair)."""
    for k in range(3):
        out[k] = np.inf
    for i in range(qs.shape[0]):
        K.evaluate(world, ws, qs[i], K.MIN, -1.0, -1.0, -1.0)
        for k in range(3):
            if ws.kind_min[k] < out[k]:
                out[k] = ws.kind_min[k]


@njit(cache=True)
def shortcut(world, ws, path, slack, margin, max_depth, resolution, keep):
    """Greedy shortcutting of ``path`` (W, n), judged with margin ``margin``: from the
    current waypoint, a far later one that a certified straight move reaches. The goal first;
    then the distance to it (in waypoints) halved until a move is free; then bisection between
    that free and the last blocked waypoint, until they are within ``resolution`` (rad,
    joint-space Euclidean) of each other. Consecutive waypoints are taken as they are (the
    planner's own certified segments). ``slack`` (W, slots): a buffer for the waypoints'
    slacks, evaluated when a waypoint is first the end of a candidate (the search probes a
    few per step, not all).

    Why halving from the far end: a blocked move is refused after a few evaluations (the
    certification goes coarse to fine), a free one costs a whole certification, and only the
    last free move found is kept. Doubling from the current waypoint certified every shorter
    move on the way out (on bench_hard's canopies 91 % of the smoothing's evaluations went to
    free moves, most of them then replaced by a longer one). Indices kept into ``keep``;
    returns how many."""
    n = path.shape[0]
    have = np.zeros(n, dtype=np.bool_)
    keep[0] = 0
    count = 1
    i = np.int64(0)  # not the literal 0: a literal index compiled _free a second time (~9 s)
    while i < n - 1:
        if _free(world, ws, path, slack, have, margin, max_depth, i, n - 1):
            keep[count] = n - 1
            count += 1
            break
        good, bad, j = i + 1, n - 1, n - 1
        while True:  # halving towards the current waypoint
            j = i + (j - i) // 2
            if j <= i + 1:
                break
            if _free(world, ws, path, slack, have, margin, max_depth, i, j):
                good = j
                break
            bad = j
        lo, hi = good, bad  # bisection between the last free and the first blocked index
        while hi - lo > 1 and _apart(path, lo, hi) > resolution:
            mid = (lo + hi) // 2
            if _free(world, ws, path, slack, have, margin, max_depth, i, mid):
                lo = mid
            else:
                hi = mid
        keep[count] = lo
        count += 1
        i = lo
    return count


@njit(cache=True, inline="always")
def _apart(path, a, b):
    d = 0.0
    for k in range(path.shape[1]):
        d += (path[b, k] - path[a, k]) ** 2
    return np.sqrt(d)


@njit(cache=True)
def _free(world, ws, path, slack, have, margin, max_depth, i, j):
    if j == i + 1:
        return True
    for k in (i, j):
        if not have[k]:
            K.slacks(world, ws, path[k], margin, slack[k])
            have[k] = True
    return K.certify(world, ws, path[i], slack[i], path[j], slack[j], margin,
                     max_depth) != -np.inf


__all__ = ["clearances", "kind_minima", "shortcut"]
