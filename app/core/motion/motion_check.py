"""Certification of the executed motion itself: the controller's quintic, not chords near it.

``collision.certify``'s rule bounds how far the arm travels along a straight joint move by
``B_slot = sum_j W[slot, j] |dq_j|``. The bound only needs, per joint, how far the joint turns
on the way, so it holds for any motion with ``|dq_j|`` replaced by the joint's travel
``V_j = int |qd_j| dt`` (the weights bound ``|d p / d q_j|`` at every configuration, the
travel is additive over time). On a quintic interval ``q_j(tau) = sum_k c_k tau^k``,

    |qd_j(tau)| <= sum_{k>=1} k |c_k| tau^(k-1)   so   V_j(ta, tb) <= sum_{k>=1} |c_k| (tb^k - ta^k)

for ``0 <= ta <= tb <= h``: a bound that needs no roots and, on the ~13 ms between two
trajectory points, is within a few per cent of the true travel. A stretch of the motion whose
end slacks ``s_a``, ``s_b`` satisfy ``(s_a + s_b - B_slot) / 2 > 0`` in every slot keeps every
margin all along it, exactly as a straight move does (``collision.certify``'s docstring).
The kernel's tighter form, each joint's lever arm at the stretch's two ends in place of
``W[slot, j]`` (``certify.piece_bound_radii``), holds the same way: the arm changes only with
the later joints' travel, which adds up over time as well; each evaluated point keeps its
arms beside its slacks. Coal's check keeps the weights.

So the motion is certified on its own points, coarse to fine: stretches of many intervals
first (the bounds add up), split at the middle point when they do not pass, an interval that
does not pass alone split in time (its midpoint evaluated on the quintic) up to ``max_depth``
halvings. In open space a stretch of several points passes at once; near an obstacle the
stretches shrink to what the clearance allows. Against chords within ``gap`` of the motion
(what this replaced) there is no deviation to add to the margins, and no configuration is
evaluated twice.

``kernel_failures`` runs it in the compiled kernel, ``coal_failures`` on coal's distances
(``validate.CollisionChecker``): the same rule, each with its own model's slots and weights.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from app.core.arrays import kernel_array
from app.core.collision import certify as K
from app.core.collision.validate import CollisionChecker
from app.core.collision.world import DEFAULT_MAX_DEPTH
from app.core.motion.quintic import at, positions_at


@njit(cache=True, inline="always")
def _travel(coef, i, ta, tb, out):
    """Per joint, a bound (rad) on how far joint j turns over ``[ta, tb]`` (s from the start of
    interval ``i``): ``sum_k |c_k| (tb^k - ta^k)`` (module docstring)."""
    for j in range(coef.shape[2]):
        s = 0.0
        pa, pb = ta, tb
        for k in range(1, coef.shape[0]):
            s += abs(coef[k, i, j]) * (pb - pa)
            pa *= ta
            pb *= tb
        out[j] = s


@njit(cache=True)
def interval_travel(coef, h):
    """(M, n) ``_travel`` of each whole interval (``h``: their lengths, s), and (M + 1, n) its
    running sums: the travel bound of the points ``a..b`` is ``pre[b] - pre[a]``."""
    M, n = coef.shape[1], coef.shape[2]
    out = np.empty((M, n))
    pre = np.zeros((M + 1, n))
    for i in range(M):
        _travel(coef, i, 0.0, h[i], out[i])
        for j in range(n):
            pre[i + 1, j] = pre[i, j] + out[i, j]
    return out, pre


@njit(cache=True)
def _interval_free(world, ws, coef, i, h, sa, sb, ra, rb, margin, max_depth, st_t, st_d, st_s,
                   st_r, qm, sm, dq, tmp, tmp_r):
    """Whether interval ``i`` (of length ``h`` s, end slacks ``sa``, ``sb``, lever arms
    ``ra``, ``rb``: ``certify.axis_radii``) is certified, halving it in time (depth first,
    ``max_depth`` halvings at most). ``st_*``: the stack's buffers (``max_depth + 2``
    rows)."""
    weight, slot_cap = world.slot_weight, ws.slot_cap
    st_t[0, 0], st_t[0, 1] = 0.0, h
    st_d[0] = 0
    st_s[0, 0] = sa
    st_s[0, 1] = sb
    st_r[0, 0] = ra
    st_r[0, 1] = rb
    size = 1
    while size > 0:
        top = size - 1
        t0, t1, depth = st_t[top, 0], st_t[top, 1], st_d[top]
        _travel(coef, i, t0, t1, dq)
        if K.piece_bound_radii(weight, slot_cap, st_s[top, 0], st_s[top, 1], st_r[top, 0],
                               st_r[top, 1], dq) > 0.0:
            size -= 1
            continue
        if depth >= max_depth:
            return False
        tm = 0.5 * (t0 + t1)
        at(coef, i, tm, qm)
        if not K.free_slacks(world, ws, qm, margin, sm) > 0.0:
            return False
        K.axis_radii(world.joint_type, world.axis, world.cap_joint, ws.rot, ws.pos, ws.ca,
                     ws.cb, ws.r_mid)
        # the popped piece's place takes its second half, the next its first (done first)
        tmp[:] = st_s[top, 0]
        tmp_r[:] = st_r[top, 0]
        st_t[top, 0], st_d[top] = tm, depth + 1
        st_s[top, 0] = sm
        st_r[top, 0] = ws.r_mid
        st_t[size, 0], st_t[size, 1], st_d[size] = t0, tm, depth + 1
        st_s[size, 0] = tmp
        st_s[size, 1] = sm
        st_r[size, 0] = tmp_r
        st_r[size, 1] = ws.r_mid
        size += 1
    return True


@njit(cache=True)
def _kernel_failures(world, ws, t, q, coef, margin, max_depth, failed):
    """The intervals of the quintic ``(t, q, coef)`` the kernel cannot certify with
    ``margin`` (m) into ``failed``, in order; returns how many (module docstring)."""
    npts, n = q.shape
    slots = world.cap_radius.shape[0] + world.self_pairs.shape[0]
    h = np.empty(npts - 1)
    for i in range(npts - 1):
        h[i] = t[i + 1] - t[i]
    _full, pre = interval_travel(coef, h)
    ncap = world.cap_radius.shape[0]
    slack = np.empty((npts, slots))
    arms = np.empty((npts, ncap, n))  # each point's lever arms (certify.axis_radii)
    good = np.zeros(npts, dtype=np.int8)  # 0 not evaluated, 1 free, -1 not
    bad = np.zeros(npts - 1, dtype=np.bool_)
    stack = np.empty((2 * npts + 2, 2), dtype=np.int64)
    st_t = np.empty((max_depth + 2, 2))
    st_d = np.empty(max_depth + 2, dtype=np.int64)
    st_s = np.empty((max_depth + 2, 2, slots))
    st_r = np.empty((max_depth + 2, 2, ncap, n))
    qm, sm, dq, tmp = np.empty(n), np.empty(slots), np.empty(n), np.empty(slots)
    tmp_r = np.empty((ncap, n))
    weight, slot_cap = world.slot_weight, ws.slot_cap
    stack[0, 0], stack[0, 1] = 0, npts - 1
    size = 1
    while size > 0:
        size -= 1
        a, b = stack[size, 0], stack[size, 1]
        for k in (a, b):
            if good[k] == 0:
                good[k] = 1 if K.free_slacks(world, ws, q[k], margin, slack[k]) > 0.0 else -1
                if good[k] > 0:  # a point that is not free bounds nothing
                    K.axis_radii(world.joint_type, world.axis, world.cap_joint, ws.rot,
                                 ws.pos, ws.ca, ws.cb, arms[k])
        if good[a] > 0 and good[b] > 0:
            for j in range(n):
                dq[j] = pre[b, j] - pre[a, j]
            if K.piece_bound_radii(weight, slot_cap, slack[a], slack[b], arms[a], arms[b],
                                   dq) > 0.0:
                continue
            if b == a + 1:
                bad[a] = not _interval_free(world, ws, coef, a, h[a], slack[a], slack[b],
                                            arms[a], arms[b], margin, max_depth, st_t, st_d,
                                            st_s, st_r, qm, sm, dq, tmp, tmp_r)
                continue
        elif b == a + 1:
            bad[a] = True  # a point of it is not free
            continue
        m = (a + b) // 2
        stack[size, 0], stack[size, 1] = m, b
        stack[size + 1, 0], stack[size + 1, 1] = a, m
        size += 2
    count = 0
    for i in range(npts - 1):
        if bad[i]:
            failed[count] = i
            count += 1
    return count


def kernel_failures(model, t, q, coef, margin: float,
                    max_depth: int = DEFAULT_MAX_DEPTH) -> list[int]:
    """Intervals of the piecewise polynomial motion through ``q`` (K, n) at ``t`` (K,) that the
    kernel (a ``CollisionModel``) cannot certify free with ``margin`` (m) from the scene and
    the surroundings and the model's own margin between the arm's links, in order.
    ``coef`` (d + 1, K - 1, n): each interval's coefficients, lowest power first, in the time
    (or path parameter) from the interval's start: a ``Quintic``'s, or a spline's."""
    if len(t) < 2:
        return [] if model.slack(q[0], margin) > 0.0 else [0]
    failed = np.empty(len(t) - 1, dtype=np.int64)
    count = _kernel_failures(model.world, model.ws, kernel_array(t), kernel_array(q),
                             kernel_array(coef), float(margin), int(max_depth), failed)
    return failed[:count].tolist()


@njit(cache=True)
def piece_bounds(weight, coef, interval, ta, tb, slack, ra, rb, out):
    """``(s_a + s_b - B_slot) / 2``, least over slots, of each piece ``[ta[p], tb[p]]`` of
    interval ``interval[p]`` whose ends' slacks are rows ``ra[p]``, ``rb[p]`` of ``slack``,
    into ``out`` (m): positive where the piece keeps every margin."""
    dq = np.empty(coef.shape[2])
    for p in range(interval.shape[0]):
        _travel(coef, interval[p], ta[p], tb[p], dq)
        out[p] = K.piece_bound_arrays(weight, slack[ra[p]], slack[rb[p]], dq)


def coal_failures(checker: CollisionChecker, qu, margin: float,
                  max_depth: int = DEFAULT_MAX_DEPTH) -> tuple[list[int], float, np.ndarray, np.ndarray]:
    """``kernel_failures`` on coal's distances: the intervals coal cannot certify with
    ``margin`` (m) from the scene and the surroundings, the arm's own links not touching; the
    least clearance (m) coal evaluated; the configurations it evaluated between the points and
    their times (s), (E, n) and (E,).

    Level by level, so that Python does little more than coal's calls (~10 us each, in
    ``CollisionChecker.path_slacks``'s bound loop): every
    point is evaluated, each interval judged alone (one compiled call), and those that do not
    pass are halved in time together, their midpoints evaluated, the halves judged again, up
    to ``max_depth`` halvings."""
    npts, n = qu.q.shape
    if npts < 2:
        c = checker.clearance(qu.q[0])
        return ([] if c > margin else [0]), c, np.zeros((0, n)), np.zeros(0)
    coef = qu.coef
    slack, lowest = checker.path_slacks(qu.q, margin)
    free = slack.min(axis=1) > 0.0
    failed = set(np.flatnonzero(~(free[:-1] & free[1:])).tolist())  # a point of it is not
    iv = np.flatnonzero(free[:-1] & free[1:])
    ta, tb = np.zeros(len(iv)), np.diff(qu.t)[iv]
    ra, rb = iv, iv + 1
    mids, mid_t = [], []
    for depth in range(max_depth + 1):
        lb = np.empty(len(iv))
        piece_bounds(checker.weight, coef, iv, ta, tb, slack, ra, rb, lb)
        open_ = lb <= 0.0
        if not open_.any():
            break
        if depth == max_depth:
            failed.update(iv[open_].tolist())
            break
        iv, ta, tb, ra, rb = iv[open_], ta[open_], tb[open_], ra[open_], rb[open_]
        tm = 0.5 * (ta + tb)
        qm = np.empty((len(iv), n))
        positions_at(coef, iv, tm, qm)
        sm, least = checker.path_slacks(qm, margin)
        lowest = min(lowest, least)
        mids.append(qm)
        mid_t.append(qu.t[iv] + tm)
        rm = len(slack) + np.arange(len(iv))
        slack = np.vstack([slack, sm])
        ok = sm.min(axis=1) > 0.0
        failed.update(iv[~ok].tolist())
        ok &= ~np.isin(iv, list(failed))
        iv, ta, tb, ra, rb, tm, rm = iv[ok], ta[ok], tb[ok], ra[ok], rb[ok], tm[ok], rm[ok]
        # both halves of every piece still open
        iv, ra, rb = np.concatenate([iv, iv]), np.concatenate([ra, rm]), np.concatenate([rm, rb])
        ta, tb = np.concatenate([ta, tm]), np.concatenate([tm, tb])
    qs = np.vstack(mids) if mids else np.zeros((0, n))
    return sorted(failed), lowest, qs, (np.concatenate(mid_t) if mid_t else np.zeros(0))


__all__ = ["coal_failures", "interval_travel", "kernel_failures", "piece_bounds"]
