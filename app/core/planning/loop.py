"""The potential-field planning loop, compiled: one loop for APF and IAPF, the arm and the plane.

Per iteration: forward kinematics, clearance of every link capsule to everything it is checked
against (``collision.certify.evaluate``: the scene, the robot's surroundings, its own links),
repulsion mapped through ``J_Pm^T`` at each near pair's nearest point, attraction (APF: at every
frame origin through ``J_Oi^T``; IAPF: directly on the joint error), the temporary force on
stalls, and a capped gradient step that is only accepted when the move to it is free by the
one certification rule (``collision.certify``). The body is whatever the ``World`` describes:
the EC63 (six revolute joints) or the paper's point on a plane (two prismatic joints), so the
2-D experiments run this very code.

The method's numbers arrive as a ``LoopParams`` named tuple (``loop_params``), never by index.
"""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import numpy as np
from numba import njit, objmode

from app.core import clock
from app.core.collision import certify as K
from app.core.model.kinematics import add_jacobian_transpose, forward, to_world
from app.core.model.robot import REVOLUTE
from app.core.planning.fields import (
    apf_attractive_force,
    apf_repulsive_force,
    iapf_attractive_force,
    iapf_repulsive_force,
    temporary_force,
)

# Status and reason codes shared with app.core.planning.planner.
REACHED, NOT_REACHED = 0, 1
R_NONE, R_LOCAL_MINIMUM, R_ITERATION_LIMIT, R_TIME_BUDGET = 0, 1, 2, 3

SKIN = 0.05
"""Verlet skin (m): scene obstacles farther than d_0 + skin are skipped until the arm has moved
that far (by the motion bound) from where the near list was built."""

_OSCILLATION = 0.2
"""A window whose net motion is below this share of the distance travelled is a stall."""

TRACE_FIXED = 4
"""Trace columns before the per-capsule clearances: joint error, |Gamma_a|, |Gamma_r|, and
whether the temporary force acted on the step from that iterate (1.0) or not (0.0)."""


class LoopParams(NamedTuple):
    """The numbers the compiled loop reads (``PlannerSettings`` flattened by ``loop_params``).

    Distances in metres (the plane's units in 2-D), joint quantities in radians."""

    method: int
    """0: classic APF, 1: IAPF."""
    apf_k_a: float
    apf_k_r: float
    d_0: float
    """The active method's influence distance."""
    iapf_k_a: float
    iapf_u_a_max: float
    iapf_k_a1: float
    iapf_k_a2: float
    iapf_blend: float
    iapf_u_r_max: float
    iapf_k_r1: float
    iapf_k_r2: float
    iapf_cartesian: bool
    """IAPF's attraction at the attraction points through J^T (research), not on the joint
    error."""
    eta: float
    max_step: float
    goal_tolerance: float
    max_iterations: int
    safety_margin: float
    max_backtracks: int
    stall_window: int
    stall_progress: float
    escape: bool
    escape_iterations: int
    escape_gain: float
    max_escapes: int
    escape_distance: float
    self_influence: float
    """Distance (m) within which two of the arm's links repel each other."""
    budget_s: float
    """Seconds the loop may run (read every 32 iterations)."""


def loop_params(settings, budget_s: float) -> LoopParams:
    """``settings`` (a ``PlannerSettings``) as the loop's named numbers, with ``budget_s``."""
    a, i, lp = settings.apf, settings.iapf, settings.loop
    return LoopParams(
        method=int(settings.method), apf_k_a=a.k_a, apf_k_r=a.k_r, d_0=settings.influence,
        iapf_k_a=i.k_a, iapf_u_a_max=i.u_a_max, iapf_k_a1=i.k_a1, iapf_k_a2=i.k_a2,
        iapf_blend=i.goal_blend, iapf_u_r_max=i.u_r_max, iapf_k_r1=i.k_r1, iapf_k_r2=i.k_r2,
        iapf_cartesian=bool(i.cartesian_attraction),
        eta=lp.eta, max_step=lp.max_step, goal_tolerance=lp.goal_tolerance,
        max_iterations=int(lp.max_iterations), safety_margin=lp.safety_margin,
        max_backtracks=int(lp.max_backtracks), stall_window=int(lp.stall_window),
        stall_progress=lp.stall_progress, escape=bool(lp.escape),
        escape_iterations=int(lp.escape_iterations), escape_gain=lp.escape_gain,
        max_escapes=int(lp.max_escapes), escape_distance=lp.escape_distance,
        self_influence=lp.self_influence, budget_s=float(budget_s),
    )


@njit(cache=True)
def perf_counter():
    """``time.perf_counter()`` (s) from compiled code.

    The object-mode block lives in this small function, never in a large kernel: numba
    unpickles an object-mode block's closure each time it is entered, and inside ``run`` (its
    inlined kernels and all) that closure was 1.1 MB: copied on every clock read, it cost more
    than the iterations between reads (measured with perf and gdb: ~2 us an iteration)."""
    t = 0.0
    with objmode(t="float64"):
        t = time.perf_counter()
    return t


@njit(cache=True)
def job_clock():
    """``app.core.clock.now()`` from compiled code: ``time.perf_counter()``, or +inf once the
    job is cancelled. Kept small for the reason ``perf_counter`` gives."""
    t = 0.0
    with objmode(t="float64"):
        t = clock.now()
    return t


@njit(cache=True, inline="always")
def _add_jt(rot, pos, joint_type, axis, joint, px, py, pz, fx, fy, fz, tau):
    """``tau += J_P^T F`` at world point p (``kinematics.add_jacobian_transpose`` on scalars)."""
    for j in range(joint + 1):
        zx = rot[j, 0, 0] * axis[j, 0] + rot[j, 0, 1] * axis[j, 1] + rot[j, 0, 2] * axis[j, 2]
        zy = rot[j, 1, 0] * axis[j, 0] + rot[j, 1, 1] * axis[j, 1] + rot[j, 1, 2] * axis[j, 2]
        zz = rot[j, 2, 0] * axis[j, 0] + rot[j, 2, 1] * axis[j, 1] + rot[j, 2, 2] * axis[j, 2]
        if joint_type[j] == REVOLUTE:
            rx, ry, rz = px - pos[j, 0], py - pos[j, 1], pz - pos[j, 2]
            tau[j] += (zx * (ry * fz - rz * fy) + zy * (rz * fx - rx * fz)
                       + zz * (rx * fy - ry * fx))
        else:
            tau[j] += zx * fx + zy * fy + zz * fz


@njit(cache=True, inline="always")
def _repulsion(prm, d):
    if prm.method == 0:
        return apf_repulsive_force(d if d > 1e-4 else 1e-4, prm.apf_k_r, prm.d_0)
    return iapf_repulsive_force(d, prm.iapf_u_r_max, prm.iapf_k_r1, prm.iapf_k_r2, prm.d_0)


@njit(cache=True, inline="always")
def _repulse(prm, counts, contacts, cap_joint, rot, pos, joint_type, axis, tau_r, cap_min,
             ws_cap_min, slot_min, ncap, self_margin, slack):
    """After an evaluation (``certify.evaluate_arrays``): the repulsive torque of its contacts
    to ``tau_r``, the per-capsule minima to ``cap_min``, the per-slot slacks to ``slack``; the
    least slack.

    Obstacle slacks are capped at d_0 less the margin: exact as far as the step's
    certification needs, because an obstacle off the near list is farther than d_0."""
    for j in range(tau_r.shape[0]):
        tau_r[j] = 0.0
    # scalars read from the contact rows, no views of them: a view costs two reference counts
    # and a call, more than the product it feeds (measured: ~150 ns a contact)
    for e in range(counts[K.C_CONTACTS]):
        k = int(contacts[e, 1])
        joint = cap_joint[k]
        if joint < 0:
            continue
        f = _repulsion(prm, contacts[e, 0])
        _add_jt(rot, pos, joint_type, axis, joint, contacts[e, 2], contacts[e, 3], contacts[e, 4],
                f * contacts[e, 5], f * contacts[e, 6], f * contacts[e, 7], tau_r)
    for k in range(cap_min.shape[0]):
        cap_min[k] = ws_cap_min[k]
    return K.slacks_of_arrays(slot_min, ncap, self_margin, prm.safety_margin, prm.d_0, slack)


@njit(cache=True)
def _norm(v):
    s = 0.0
    for j in range(v.shape[0]):
        s += v[j] * v[j]
    return math.sqrt(s)


@njit(cache=True)
def _orthogonal(probe, a, r, out):
    """``probe`` made orthogonal to ``a`` and (where independent of it) to ``r``, unit length.

    Joint space has several directions perpendicular to both the attraction and the
    repulsion; ``probe`` picks one. In the plane the only one left is the perpendicular of the
    attraction, which is what the paper draws (Figure 6). Returns False if nothing is left.
    """
    n = probe.shape[0]
    for j in range(n):
        out[j] = probe[j]
    na = _norm(a)
    if na > 1e-12:
        dot = 0.0
        for j in range(n):
            dot += out[j] * a[j]
        for j in range(n):
            out[j] -= dot / (na * na) * a[j]
    # the part of r independent of a
    rp = r.copy()
    if na > 1e-12:
        dot = 0.0
        for j in range(n):
            dot += rp[j] * a[j]
        for j in range(n):
            rp[j] -= dot / (na * na) * a[j]
    nr = _norm(rp)
    if nr > 1e-6 * max(_norm(r), 1e-12):
        save = out.copy()
        dot = 0.0
        for j in range(n):
            dot += out[j] * rp[j]
        for j in range(n):
            out[j] -= dot / (nr * nr) * rp[j]
        if _norm(out) < 1e-9:
            for j in range(n):
                out[j] = save[j]
    no = _norm(out)
    if no < 1e-12:
        return False
    for j in range(n):
        out[j] /= no
    return True




@njit(cache=True)
def run(world, ws, prm, point_joint, point_local, lower, upper, q_start, q_goal, probes,
        full_trace, path, trace, clear):
    """Plan from ``q_start`` to ``q_goal``; fills ``path`` (waypoints), ``trace``, ``clear``.

    Returns ``(status, reason, n_waypoints, iterations, escapes, field_error)`` where
    ``field_error`` is the joint error norm (rad) at which the field stopped, before any exact
    finish. ``clear[w]`` is a lower bound on the least clearance at waypoint ``w`` (capped at
    d_0: the near list only knows that much). ``point_joint``/``point_local``: the points classic APF pulls.
    """
    n = q_start.shape[0]
    method = prm.method
    d0 = prm.d_0
    max_step, tol = prm.max_step, prm.goal_tolerance
    window = prm.stall_window
    progress = prm.stall_progress
    d_infl = d0 + SKIN
    # every array the iterations read, bound once and passed on one by one, borrowed: their
    # reference counts cost a third of an iteration (certify.borrowed; world and ws own them
    # until run returns)
    B = K.borrowed
    placement, joint_type, axis = B(world.placement), B(world.joint_type), B(world.axis)
    reach, cap_joint, cap_a = B(world.reach), B(world.cap_joint), B(world.cap_a)
    cap_b, rad, obs = B(world.cap_b), B(world.cap_radius), B(world.obstacles)
    obs_kind, obs_skip, boxes = B(world.obstacle_kind), B(world.obstacle_skip), B(world.boxes)
    box_kind, box_skip, plane = B(world.box_kind), B(world.box_skip), B(world.plane)
    plane_skip, pairs, weight = B(world.plane_skip), B(world.self_pairs), B(world.slot_weight)
    self_margin = world.self_margin[0]
    rot, pos, ca, cb, counts = B(ws.rot), B(ws.pos), B(ws.ca), B(ws.cb), B(ws.counts)
    near, near_box, near_min = B(ws.near), B(ws.near_box), B(ws.near_min)
    slot_min, ws_cap_min, contacts = B(ws.slot_min), B(ws.cap_min), B(ws.contacts)
    q_ref_k, self_ref, kind_min = B(ws.q_ref), B(ws.self_ref), B(ws.kind_min)
    closest, omid, orad = B(ws.closest), B(ws.omid), B(ws.orad)
    cap_ub, pair_lb, chalf = B(ws.cap_ub), B(ws.pair_lb), B(ws.chalf)
    ncap = rad.shape[0]

    tau_r = np.zeros(n)
    tau_r_try = np.zeros(n)
    tau_a = np.zeros(n)
    tau = np.zeros(n)
    u = np.zeros(n)
    cap_min = np.empty(ncap)
    cap_min_try = np.empty(ncap)
    slots = weight.shape[0]
    s_cur = np.empty(slots)
    s_try = np.empty(slots)
    q = q_start.copy()
    q_try = np.empty(n)
    q_ref = q_start.copy()
    dq = np.empty(n)
    step = np.empty(n)
    hist = np.empty((window, n))
    hist_len = np.zeros(window)
    hist_err = np.zeros(window)
    probe = np.zeros(n)
    force = np.empty(3)

    # APF's attraction targets: every attraction point where it sits at the goal.
    npts = point_joint.shape[0]
    goal_pts = np.empty((npts, 3))
    forward(placement, joint_type, axis, q_goal, rot, pos)
    for p in range(npts):
        to_world(rot, pos, point_joint[p], point_local[p], goal_pts[p])
    xp = np.empty(3)

    t_start = perf_counter()

    # the field at q: clearance and repulsion (certify.evaluate_arrays), then the torque
    c = K.evaluate_arrays(
        placement, joint_type, axis, cap_joint, cap_a, cap_b, rad, obs, obs_kind, obs_skip, boxes,
        box_kind, box_skip, plane, plane_skip, pairs, weight, rot, pos, ca, cb, counts, near,
        near_box, near_min, slot_min, ws_cap_min, contacts, q_ref_k, self_ref, kind_min, closest,
        omid, orad, cap_ub, pair_lb, chalf,
        q, K.ALL, d0, prm.self_influence, d_infl)
    _least = _repulse(prm, counts, contacts, cap_joint, rot, pos, joint_type, axis, tau_r, cap_min,
                      ws_cap_min, slot_min, ncap, self_margin, s_cur)
    path[0] = q
    clear[0] = c
    for k in range(ncap):
        trace[0, TRACE_FIXED + k] = cap_min[k]
    n_path = 1
    escape_travel = 0.0
    status, reason = NOT_REACHED, R_ITERATION_LIMIT
    escapes = 0
    escape_left = 0
    since_reset = 0
    it = 0
    err = 0.0
    while it < prm.max_iterations:
        for j in range(n):
            dq[j] = q[j] - q_goal[j]
        err = _norm(dq)
        # trace of the state the step starts from
        trace[n_path - 1, 0] = err
        if err <= tol:
            status, reason = REACHED, R_NONE
            break
        if it % 32 == 31:
            now = job_clock()  # +inf once the job is cancelled (app.core.clock)
            if now - t_start > prm.budget_s:
                reason = R_TIME_BUDGET
                break
        it += 1

        # attraction: APF at every frame origin through J^T (Cartesian), IAPF on the joint
        # error directly (joint space), each with its magnitude from app.core.planning.fields
        for j in range(n):
            tau_a[j] = 0.0
        if method == 0 or prm.iapf_cartesian:
            forward(placement, joint_type, axis, q, rot, pos)
            for p in range(npts):
                to_world(rot, pos, point_joint[p], point_local[p], xp)
                ex, ey, ez = goal_pts[p, 0] - xp[0], goal_pts[p, 1] - xp[1], goal_pts[p, 2] - xp[2]
                dist = math.sqrt(ex * ex + ey * ey + ez * ez)
                if dist <= 0.0:
                    continue
                if method == 0:
                    f = apf_attractive_force(dist, prm.apf_k_a)
                else:
                    f = iapf_attractive_force(dist, prm.iapf_k_a, prm.iapf_u_a_max,
                                              prm.iapf_k_a1, prm.iapf_k_a2, prm.iapf_blend)
                force[0], force[1], force[2] = f * ex / dist, f * ey / dist, f * ez / dist
                add_jacobian_transpose(rot, pos, joint_type, axis,
                                       point_joint[p], xp, force, tau_a)
        else:
            f = iapf_attractive_force(err, prm.iapf_k_a, prm.iapf_u_a_max, prm.iapf_k_a1,
                                      prm.iapf_k_a2, prm.iapf_blend)
            for j in range(n):
                tau_a[j] = -f * dq[j] / err
        for j in range(n):
            tau[j] = tau_a[j] + tau_r[j]
        na = _norm(tau_a)
        trace[n_path - 1, 1] = na
        trace[n_path - 1, 2] = _norm(tau_r)
        trace[n_path - 1, 3] = 1.0 if escape_left > 0 else 0.0
        if escape_left > 0:
            if _orthogonal(probe, tau_a, tau_r, u):
                ft = temporary_force(na, prm.escape_gain)
                for j in range(n):
                    probe[j] = u[j]  # keep the sense from one iteration to the next
                    tau[j] += ft * u[j]
            escape_left -= 1

        # capped gradient step, halved until the move to it is certified free
        for j in range(n):
            step[j] = prm.eta * tau[j]
        # never farther than max_step, nor (IAPF, which aims at the goal) past the goal
        cap = max_step if method == 0 else min(max_step, err)
        ns = _norm(step)
        if ns > cap:
            for j in range(n):
                step[j] *= cap / ns
        accepted = False
        c_try = c
        for _bt in range(prm.max_backtracks + 1):
            for j in range(n):
                v = q[j] + step[j]
                q_try[j] = lower[j] if v < lower[j] else (upper[j] if v > upper[j] else v)
                dq[j] = q_try[j] - q[j]
            dmove = K.motion_bound(reach, dq)
            if dmove <= 1e-15:
                break
            for j in range(n):
                dq[j] = q_try[j] - q_ref[j]
            full = full_trace or K.motion_bound(reach, dq) > SKIN
            # (no conditional expressions among a long call's arguments: numba cannot
            # compile the bytecode Python makes of them)
            mode = K.ALL if full else K.NEAR
            d_near = d_infl if full else -1.0
            c_try = K.evaluate_arrays(
                placement, joint_type, axis, cap_joint, cap_a, cap_b, rad, obs, obs_kind,
                obs_skip, boxes, box_kind, box_skip, plane, plane_skip, pairs, weight, rot, pos,
                ca, cb, counts, near, near_box, near_min, slot_min, ws_cap_min, contacts,
                q_ref_k, self_ref, kind_min, closest, omid, orad, cap_ub, pair_lb, chalf,
                q_try, mode, d0, prm.self_influence, d_near)
            least = _repulse(prm, counts, contacts, cap_joint, rot, pos, joint_type, axis,
                             tau_r_try, cap_min_try, ws_cap_min, slot_min, ncap, self_margin,
                             s_try)
            if full:
                for j in range(n):
                    q_ref[j] = q_try[j]
            # the one rule (collision.certify): in every slot the slack (clearance less
            # margin) at both ends outweighs that slot's travel
            for j in range(n):
                dq[j] = q_try[j] - q[j]
            if least > 0.0 and K.piece_bound_arrays(weight, s_cur, s_try, dq) > 0.0:
                accepted = True
                break
            for j in range(n):
                step[j] *= 0.5
        stalled = False
        if accepted:
            for j in range(n):
                q[j] = q_try[j]
                tau_r[j] = tau_r_try[j]
            c = c_try
            for k in range(slots):
                s_cur[k] = s_try[k]
            for k in range(ncap):
                cap_min[k] = cap_min_try[k]
            path[n_path] = q
            clear[n_path] = min(c, d0)
            if escape_left > 0:
                # the escape ends after escape_distance of motion (or escape_iterations)
                escape_travel += _norm(step)
                if escape_travel >= prm.escape_distance:
                    escape_left = 0
            for k in range(ncap):
                trace[n_path, TRACE_FIXED + k] = cap_min[k]
            n_path += 1
        else:
            stalled = True
        for j in range(n):
            dq[j] = q[j] - q_goal[j]
        err_now = _norm(dq)
        # stall: over the window the configuration moved (net) less than `progress` times the
        # remaining joint error (or, far from the goal, times the most the window's steps can
        # move): at rest in a minimum or oscillating about one. Going around an obstacle moves
        # the arm a lot even when the error does not shrink, so that is no stall.
        # An oscillation (TPNR: pushed back and forth about a point short of the goal) moves a
        # lot and gets nowhere: net motion below `_OSCILLATION` of the distance travelled while
        # the error shrinks by less than `progress` of itself (a zig-zag that converges is fine).
        if escape_left == 0 and not stalled:
            slot = since_reset % window
            if since_reset >= window:
                travelled = 0.0
                for w in range(window):
                    travelled += hist_len[w]
                for j in range(n):
                    dq[j] = q[j] - hist[slot, j]
                net = _norm(dq)
                shrink = hist_err[slot] - err_now
                if net < progress * min(err_now, window * max_step):
                    stalled = True
                elif net < _OSCILLATION * travelled and shrink < progress * hist_err[slot]:
                    stalled = True
            for j in range(n):
                hist[slot, j] = q[j]
            hist_len[slot] = _norm(step) if accepted else 0.0
            hist_err[slot] = err_now
            since_reset += 1
        if stalled:
            if prm.escape and escapes < prm.max_escapes:
                for j in range(n):
                    probe[j] = probes[escapes, j]
                escapes += 1
                escape_left = prm.escape_iterations
                escape_travel = 0.0
                since_reset = 0
            else:
                reason = R_LOCAL_MINIMUM
                break
    else:
        reason = R_ITERATION_LIMIT
    if status == REACHED:
        reason = R_NONE
    for j in range(n):
        dq[j] = q[j] - q_goal[j]
    field_error = _norm(dq)
    trace[n_path - 1, 0] = field_error
    return status, reason, n_path, it, escapes, field_error
