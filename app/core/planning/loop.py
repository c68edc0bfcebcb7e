"""The potential-field planning loop, compiled: one loop for APF and IAPF, the arm and the plane.

Per iteration: forward kinematics, clearance of every link capsule to every obstacle that can
matter, repulsion mapped through ``J_Pm^T``, attraction (APF: at every frame origin through
``J_Oi^T``; IAPF: directly on the joint error), the temporary force on stalls, and a capped
gradient step that is only accepted when the move to it is certified collision-free. The body
is whatever ``Chain`` describes: the EC63 (six revolute joints) or the paper's point on a plane
(two prismatic joints), so the 2-D experiments run this very code.

The settings arrive packed (``PlannerSettings.pack``); the indices below are that order.
"""

from __future__ import annotations

import math
import time

import numpy as np
from numba import njit, objmode

from app.core.planning.fields import apf_repulsive_force, iapf_attractive_force, iapf_repulsive_force
from app.core.collision.geometry import link_capsules, pair_scalar
from app.core.model.kinematics import add_jacobian_transpose, forward, to_world

# Status and reason codes shared with app.core.planning.planner.
REACHED, NOT_REACHED = 0, 1
R_NONE, R_LOCAL_MINIMUM, R_ITERATION_LIMIT, R_TIME_BUDGET = 0, 1, 2, 3

# Packed settings indices (see PlannerSettings.pack).
_METHOD, _APF_KA, _APF_KR, _APF_D0 = 0, 1, 2, 3
_I_KA, _I_UAMAX, _I_KA1, _I_KA2, _I_BLEND, _I_URMAX, _I_KR1, _I_KR2, _I_D0 = range(4, 13)
_ETA, _MAXSTEP, _TOL, _MAXIT, _MARGIN, _BACKTRACK, _WINDOW, _PROGRESS = range(13, 21)
_ESCAPE, _ESC_IT, _ESC_GAIN, _MAX_ESC, _BUDGET, _ESC_DIST = range(21, 27)

_SKIN = 0.05
"""Verlet skin (m): obstacles farther than d_0 + skin are skipped until the arm has moved that far."""

_OSCILLATION = 0.2
"""A window whose net motion is below this share of the distance travelled is a stall."""

_TRACE_FIXED = 4
"""Trace columns before the per-capsule clearances: joint error, |Gamma_a|, |Gamma_r|, and
whether the temporary force acted on the step from that iterate (1.0) or not (0.0)."""


@njit(cache=True)
def _bound(reach, dq):
    """Upper bound (m) on how far any robot point moves along the straight joint move dq."""
    s = 0.0
    for j in range(dq.shape[0]):
        s += reach[j] * abs(dq[j])
    return s


@njit(cache=True)
def _repulsion(method, prm, d):
    if method == 0:
        d0 = prm[_APF_D0]
        return apf_repulsive_force(d if d > 1e-4 else 1e-4, prm[_APF_KR], d0)
    return iapf_repulsive_force(d, prm[_I_URMAX], prm[_I_KR1], prm[_I_KR2], prm[_I_D0])


@njit(cache=True)
def _evaluate(ch, cap_radius, obstacles, near, n_near_in, full, d_infl, method, prm, q,
              rot, pos, ca, cb, pt, nrm, force, tau_r, cap_min):
    """Clearances and repulsive torque at ``q``.

    With ``full`` every obstacle is visited and the near list rebuilt (obstacles within
    ``d_infl`` of the arm); otherwise only the near list is. Returns (min clearance over the
    visited pairs, new near count). ``cap_min[k]`` gets each capsule's own minimum.
    """
    link_capsules(ch, q, rot, pos, ca, cb)
    placement, joint_type, axis, cap_joint, cap_a, cap_b = ch
    ncap = ca.shape[0]
    for j in range(tau_r.shape[0]):
        tau_r[j] = 0.0
    for k in range(ncap):
        cap_min[k] = np.inf
    cmin = np.inf
    count = obstacles.shape[0] if full else n_near_in
    n_near = 0
    d0 = prm[_APF_D0] if method == 0 else prm[_I_D0]
    for ii in range(count):
        i = ii if full else near[ii]
        cx, cy, cz = obstacles[i, 0], obstacles[i, 1], obstacles[i, 2]
        dx, dy, dz, r2 = obstacles[i, 3], obstacles[i, 4], obstacles[i, 5], obstacles[i, 6]
        omin = np.inf
        for k in range(ncap):
            d, px, py, pz, nx, ny, nz = pair_scalar(
                ca[k, 0], ca[k, 1], ca[k, 2], cb[k, 0], cb[k, 1], cb[k, 2], cap_radius[k],
                cx, cy, cz, dx, dy, dz, r2,
            )
            if d < omin:
                omin = d
            if d < cap_min[k]:
                cap_min[k] = d
            if d <= d0 and cap_joint[k] >= 0:
                f = _repulsion(method, prm, d)
                pt[0], pt[1], pt[2] = px, py, pz
                force[0], force[1], force[2] = f * nx, f * ny, f * nz
                add_jacobian_transpose(rot, pos, joint_type, axis, cap_joint[k], pt, force, tau_r)
        if omin < cmin:
            cmin = omin
        if full and omin <= d_infl:
            near[n_near] = i
            n_near += 1
    return cmin, (n_near if full else n_near_in)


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
def certify_segment(ch, cap_radius, reach, obstacles, q_a, q_b, margin, max_depth,
                    rot, pos, ca, cb, pt, nrm, force, tau, cap_min, near):
    """True if the straight joint move q_a -> q_b keeps every link clear of every obstacle.

    Bisection on the motion bound: a sub-segment whose end clearances sum to more than the
    bound of any point's travel along it is free (no point can close both gaps at once);
    otherwise its midpoint is evaluated. Every evaluation visits every obstacle. Ends and
    midpoints must keep ``margin``; false after ``max_depth`` halvings.
    """
    n = q_a.shape[0]
    prm = np.zeros(_ESC_DIST + 1)
    prm[_APF_D0] = -1.0  # no repulsion needed, clearances only
    c_a, _ = _evaluate(ch, cap_radius, obstacles, near, 0, True, -1.0, 0, prm, q_a,
                       rot, pos, ca, cb, pt, nrm, force, tau, cap_min)
    c_b, _ = _evaluate(ch, cap_radius, obstacles, near, 0, True, -1.0, 0, prm, q_b,
                       rot, pos, ca, cb, pt, nrm, force, tau, cap_min)
    if c_a < margin or c_b < margin:
        return False
    stack_t = np.empty((2 * max_depth + 4, 2))
    stack_c = np.empty((2 * max_depth + 4, 2))
    stack_d = np.empty(2 * max_depth + 4, dtype=np.int64)
    top = 0
    stack_t[0, 0], stack_t[0, 1] = 0.0, 1.0
    stack_c[0, 0], stack_c[0, 1] = c_a, c_b
    stack_d[0] = 0
    top = 1
    dq = np.empty(n)
    qm = np.empty(n)
    while top > 0:
        top -= 1
        t0, t1 = stack_t[top, 0], stack_t[top, 1]
        c0, c1 = stack_c[top, 0], stack_c[top, 1]
        depth = stack_d[top]
        for j in range(n):
            dq[j] = (t1 - t0) * (q_b[j] - q_a[j])
        if c0 + c1 > _bound(reach, dq):
            continue
        if depth >= max_depth:
            return False
        tm = 0.5 * (t0 + t1)
        for j in range(n):
            qm[j] = q_a[j] + tm * (q_b[j] - q_a[j])
        cm, _ = _evaluate(ch, cap_radius, obstacles, near, 0, True, -1.0, 0, prm, qm,
                          rot, pos, ca, cb, pt, nrm, force, tau, cap_min)
        if cm < margin:
            return False
        stack_t[top, 0], stack_t[top, 1] = t0, tm
        stack_c[top, 0], stack_c[top, 1] = c0, cm
        stack_d[top] = depth + 1
        top += 1
        stack_t[top, 0], stack_t[top, 1] = tm, t1
        stack_c[top, 0], stack_c[top, 1] = cm, c1
        stack_d[top] = depth + 1
        top += 1
    return True


@njit(cache=True)
def run(ch, cap_radius, reach, point_joint, point_local, lower, upper, obstacles,
        q_start, q_goal, prm, probes, full_trace, path, trace, clear):
    """Plan from ``q_start`` to ``q_goal``; fills ``path`` (waypoints), ``trace``, ``clear``.

    Returns ``(status, reason, n_waypoints, iterations, escapes, field_error)`` where
    ``field_error`` is the joint error norm (rad) at which the field stopped, before any exact
    finish. ``clear[w]`` is the certified lower bound on clearance at waypoint ``w``.
    """
    n = q_start.shape[0]
    ncap = cap_radius.shape[0]
    method = int(prm[_METHOD])
    d0 = prm[_APF_D0] if method == 0 else prm[_I_D0]
    eta, max_step, tol = prm[_ETA], prm[_MAXSTEP], prm[_TOL]
    max_it = int(prm[_MAXIT])
    margin = prm[_MARGIN]
    n_bt = int(prm[_BACKTRACK])
    window = int(prm[_WINDOW])
    progress = prm[_PROGRESS]
    escape_on = prm[_ESCAPE] > 0.5
    esc_it = int(prm[_ESC_IT])
    esc_dist = prm[_ESC_DIST]
    esc_gain = prm[_ESC_GAIN]
    max_esc = int(prm[_MAX_ESC])
    budget = prm[_BUDGET]
    d_infl = d0 + _SKIN

    rot = np.empty((n, 3, 3))
    pos = np.empty((n, 3))
    ca = np.empty((ncap, 3))
    cb = np.empty((ncap, 3))
    pt = np.empty(3)
    nrm = np.empty(3)
    force = np.empty(3)
    tau_r = np.zeros(n)
    tau_r_try = np.zeros(n)
    tau_a = np.zeros(n)
    tau = np.zeros(n)
    u = np.zeros(n)
    cap_min = np.empty(ncap)
    cap_min_try = np.empty(ncap)
    near = np.empty(obstacles.shape[0], dtype=np.int64)
    q = q_start.copy()
    q_try = np.empty(n)
    q_ref = q_start.copy()
    dq = np.empty(n)
    step = np.empty(n)
    hist = np.empty((window, n))
    hist_len = np.zeros(window)
    hist_err = np.zeros(window)
    probe = np.zeros(n)

    # APF's attraction targets: every attraction point where it sits at the goal.
    npts = point_joint.shape[0]
    goal_pts = np.empty((npts, 3))
    forward(ch[0], ch[1], ch[2], q_goal, rot, pos)
    for p in range(npts):
        to_world(rot, pos, point_joint[p], point_local[p], goal_pts[p])
    xp = np.empty(3)

    t_start = 0.0
    with objmode(t_start="float64"):
        t_start = time.perf_counter()

    c, n_near = _evaluate(ch, cap_radius, obstacles, near, 0, True, d_infl, method, prm, q,
                          rot, pos, ca, cb, pt, nrm, force, tau_r, cap_min)
    c_eff = min(c, d0)
    path[0] = q
    clear[0] = c
    for k in range(ncap):
        trace[0, _TRACE_FIXED + k] = cap_min[k]
    n_path = 1
    escape_travel = 0.0
    status, reason = NOT_REACHED, R_ITERATION_LIMIT
    escapes = 0
    escape_left = 0
    since_reset = 0
    it = 0
    err = 0.0
    while it < max_it:
        for j in range(n):
            dq[j] = q[j] - q_goal[j]
        err = _norm(dq)
        # trace of the state the step starts from
        trace[n_path - 1, 0] = err
        if err <= tol:
            status, reason = REACHED, R_NONE
            break
        if it % 32 == 31:
            now = 0.0
            with objmode(now="float64"):
                now = time.perf_counter()
            if now - t_start > budget:
                reason = R_TIME_BUDGET
                break
        it += 1

        # attraction
        for j in range(n):
            tau_a[j] = 0.0
        if method == 0:
            forward(ch[0], ch[1], ch[2], q, rot, pos)
            ka = prm[_APF_KA]
            for p in range(npts):
                to_world(rot, pos, point_joint[p], point_local[p], xp)
                force[0] = -ka * (xp[0] - goal_pts[p, 0])
                force[1] = -ka * (xp[1] - goal_pts[p, 1])
                force[2] = -ka * (xp[2] - goal_pts[p, 2])
                add_jacobian_transpose(rot, pos, ch[1], ch[2], point_joint[p], xp, force, tau_a)
        else:
            f = iapf_attractive_force(err, prm[_I_KA], prm[_I_UAMAX], prm[_I_KA1], prm[_I_KA2],
                                      prm[_I_BLEND])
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
                for j in range(n):
                    probe[j] = u[j]  # keep the sense from one iteration to the next
                    tau[j] += esc_gain * na * u[j]
            escape_left -= 1

        # capped gradient step, halved until the move to it is certified free
        for j in range(n):
            step[j] = eta * tau[j]
        # never farther than max_step, nor (IAPF, which aims at the goal) past the goal
        cap = max_step if method == 0 else min(max_step, err)
        ns = _norm(step)
        if ns > cap:
            for j in range(n):
                step[j] *= cap / ns
        accepted = False
        for _bt in range(n_bt + 1):
            for j in range(n):
                v = q[j] + step[j]
                q_try[j] = lower[j] if v < lower[j] else (upper[j] if v > upper[j] else v)
                dq[j] = q_try[j] - q[j]
            dmove = _bound(reach, dq)
            if dmove <= 1e-15:
                break
            for j in range(n):
                dq[j] = q_try[j] - q_ref[j]
            full = full_trace or _bound(reach, dq) > _SKIN
            c_try, nn = _evaluate(ch, cap_radius, obstacles, near, n_near, full, d_infl, method,
                                  prm, q_try, rot, pos, ca, cb, pt, nrm, force, tau_r_try,
                                  cap_min_try)
            if full:
                n_near = nn
                for j in range(n):
                    q_ref[j] = q_try[j]
            c_try_eff = min(c_try, d0)
            if c_try >= margin and c_eff + c_try_eff > dmove:
                accepted = True
                break
            for j in range(n):
                step[j] *= 0.5
        stalled = False
        if accepted:
            for j in range(n):
                q[j] = q_try[j]
                tau_r[j] = tau_r_try[j]
            c, c_eff = c_try, c_try_eff
            for k in range(ncap):
                cap_min[k] = cap_min_try[k]
            path[n_path] = q
            clear[n_path] = c_eff if c > d0 else c
            if escape_left > 0:
                # the escape ends after escape_distance of motion (or escape_iterations)
                escape_travel += _norm(step)
                if escape_travel >= esc_dist:
                    escape_left = 0
            for k in range(ncap):
                trace[n_path, _TRACE_FIXED + k] = cap_min[k]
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
            if escape_on and escapes < max_esc:
                for j in range(n):
                    probe[j] = probes[escapes, j]
                escapes += 1
                escape_left = esc_it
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
