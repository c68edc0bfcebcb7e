"""The potential fields of APF and IAPF as scalar laws of a distance, for the planners and plots.

Each function takes a distance (metres in the workspace, radians in joint space) and returns
a scalar: a potential ``U`` or the magnitude ``f`` of the force ``F = -dU/dd * grad(d)``. For
attraction the force points down the distance gradient (towards the goal), for repulsion up it
(away from the obstacle); callers multiply by the unit direction. Formulas: Tang et al. 2021,
§3.1-3.2, restated with labels in ``docs/equations.md`` ((E1)-(E4), (E7)-(E11)).

The compiled loop (``app.core.planning.loop``) calls the repulsive laws of both fields and
IAPF's attraction from here; classic APF's attraction on the frame origins (E2, a linear
``k_a`` times the error) and the temporary force ``F_t`` it writes itself, with their
Jacobian mapping.

The functions are numba-compiled so the planning loop calls them without Python overhead; they
are ordinary callables from Python too (and numpy-vectorised through ``np.vectorize`` where a
plot wants curves).
"""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True)
def _sigmoid(x: float) -> float:
    """Logistic 1 / (1 + e^-x), without overflow for large |x|."""
    if x >= 0.0:
        return 1.0 / (1.0 + math.exp(-x))
    e = math.exp(x)
    return e / (1.0 + e)


@njit(cache=True)
def _softplus(x: float) -> float:
    """ln(1 + e^x), without overflow for large x."""
    if x > 30.0:
        return x + math.log1p(math.exp(-x))
    return math.log1p(math.exp(x))


# ---------------------------------------------------------------------------------------------
# Classic APF (Khatib 1986)


@njit(cache=True)
def apf_attractive_potential(d: float, k_a: float) -> float:
    """U_a = 1/2 k_a d^2."""
    return 0.5 * k_a * d * d


@njit(cache=True)
def apf_attractive_force(d: float, k_a: float) -> float:
    """|F_a| = k_a d: fades linearly to zero at the goal (the cause of TPNR)."""
    return k_a * d


@njit(cache=True)
def apf_repulsive_potential(d: float, k_r: float, d_0: float) -> float:
    """U_r = 1/2 k_r (1/d - 1/d_0)^2 inside d_0, else 0; infinite at contact (d <= 0)."""
    if d >= d_0:
        return 0.0
    if d <= 0.0:
        return math.inf
    g = 1.0 / d - 1.0 / d_0
    return 0.5 * k_r * g * g


@njit(cache=True)
def apf_repulsive_force(d: float, k_r: float, d_0: float) -> float:
    """|F_r| = k_r (1/d - 1/d_0) / d^2 inside d_0, else 0; unbounded as d -> 0."""
    if d >= d_0:
        return 0.0
    if d <= 0.0:
        return math.inf
    return k_r * (1.0 / d - 1.0 / d_0) / (d * d)


# ---------------------------------------------------------------------------------------------
# IAPF: sigmoid-step attraction and anti-S repulsion


@njit(cache=True)
def iapf_attractive_force(
    d: float, k_a: float, u_max: float, k_a1: float, k_a2: float, blend: float
) -> float:
    """|F_a| = k_a1 U_a,max s'(k_a1 d - k_a2) w(d) + k_a d, s the logistic.

    The paper's sigmoid step keeps a strong pull near the goal. Its slope at ``d = 0`` is not
    quite zero (``k_a1 U_a,max e^-k_a2``), which would make the force jump at the goal and the
    iterate chatter there, so inside ``blend`` the step term is ramped linearly to zero:
    ``w(d) = min(1, d / blend)``. ``blend = 0`` gives the paper's force unchanged.
    """
    s = _sigmoid(k_a1 * d - k_a2)
    step = k_a1 * u_max * s * (1.0 - s)
    if blend > 0.0 and d < blend:
        step *= d / blend
    return step + k_a * d


@njit(cache=True)
def iapf_attractive_potential(
    d: float, k_a: float, u_max: float, k_a1: float, k_a2: float, blend: float
) -> float:
    """U_a = U_a,max s(k_a1 d - k_a2) + 1/2 k_a d^2, zero at the goal.

    With ``blend > 0`` the step part inside ``blend`` is the exact antiderivative of the ramped
    force (integrating ``d s'(k_a1 d - k_a2)`` by parts), so ``F = -dU/dd`` everywhere.
    The constant ``U_a,max s(-k_a2)`` is subtracted so the potential is 0 at the goal.
    """
    quad = 0.5 * k_a * d * d
    if blend <= 0.0:
        return u_max * (_sigmoid(k_a1 * d - k_a2) - _sigmoid(-k_a2)) + quad
    dd = d if d < blend else blend
    # U_step(dd) = (k_a1 u_max / blend) * [dd s(x)/k_a1 - (softplus(x) - softplus(-k_a2)) / k_a1^2]
    x = k_a1 * dd - k_a2
    inner = dd * _sigmoid(x) / k_a1 - (_softplus(x) - _softplus(-k_a2)) / (k_a1 * k_a1)
    u_step = k_a1 * u_max / blend * inner
    if d > blend:
        u_step += u_max * (_sigmoid(k_a1 * d - k_a2) - _sigmoid(k_a1 * blend - k_a2))
    return u_step + quad


@njit(cache=True)
def iapf_repulsive_force(d: float, u_max: float, k_r1: float, k_r2: float, d_0: float) -> float:
    """|F_r| = U_r,max / (1 + e^(k_r1 d - k_r2)) inside d_0, else 0: bounded by U_r,max.

    At contact and inside an obstacle (d <= 0) the force stays at its bound's value for d, so a
    penetrating link is still pushed out, never by more than U_r,max.
    """
    if d > d_0:
        return 0.0
    return u_max * _sigmoid(-(k_r1 * d - k_r2))


@njit(cache=True)
def iapf_repulsive_potential(
    d: float, u_max: float, k_r1: float, k_r2: float, k_r3: float, d_0: float
) -> float:
    """U_r = -U_r,max d + U_r,max ln(e^(k_r1 d - k_r2) + 1) / k_r1 + k_r3 inside d_0, else 0."""
    if d > d_0:
        return 0.0
    return -u_max * d + u_max * _softplus(k_r1 * d - k_r2) / k_r1 + k_r3


def iapf_k_r3(u_max: float, k_r1: float, k_r2: float, d_0: float) -> float:
    """The constant ``k_r3`` that makes U_r(d_0) = 0 (Table 3: 50, 4, 8, 5 give ~100)."""
    return u_max * d_0 - u_max * float(_softplus(k_r1 * d_0 - k_r2)) / k_r1


# ---------------------------------------------------------------------------------------------
# The temporary force that escapes a local minimum (section 3.3)


@njit(cache=True)
def temporary_force(attraction_norm: float, gain: float) -> float:
    """|F_t| = gain |Gamma_a|: perpendicular to the attraction, applied for a few iterations
    after a stall. The paper makes the two equal (gain 1)."""
    return gain * attraction_norm
