"""What the joint limits allow: the time floor of a cycle's motions (docs/cycle.md, "The floor").

A motion from rest at ``q0`` to rest at ``q1`` moves each joint j by ``d_j = |q1_j - q0_j|``
with ``|qd_j| <= v_j`` and ``|qdd_j| <= a_j``. Whatever the path, joint j alone needs at least
the time-optimal rest-to-rest time of a double integrator (bang-bang, or trapezoidal once the
speed limit is reached)::

    t_j = 2 sqrt(d_j / a_j)          if d_j <= v_j^2 / a_j
    t_j = d_j / v_j + v_j / a_j      otherwise

so the motion needs at least ``max_j t_j`` (``joint_floor``). This is a true lower bound for
any path between the two configurations; it ignores every obstacle and the coupling of the
joints. ``line_time`` is the time-optimal traversal of the *straight* joint-space line
``q0 -> q1`` (the path scaled by the joint that binds it): at least the floor, equal to it
when one joint binds both the speed and the acceleration. Units: radians, seconds.
"""

from __future__ import annotations

import numpy as np


def joint_times(d, vlim, alim) -> np.ndarray:
    """Each joint's rest-to-rest time-optimal time (s) for displacements ``d`` (rad, any sign;
    broadcast over leading axes) under ``vlim`` (rad/s) and ``alim`` (rad/s^2)."""
    d = np.abs(np.asarray(d, dtype=float))
    v = np.asarray(vlim, dtype=float)
    a = np.asarray(alim, dtype=float)
    short = d <= v * v / a
    return np.where(short, 2.0 * np.sqrt(d / a), d / v + v / a)


def joint_floor(q0, q1, vlim, alim) -> float:
    """The least time (s) any rest-to-rest motion from ``q0`` to ``q1`` takes under the joint
    limits: the slowest joint's bang-bang time (module docstring)."""
    return float(joint_times(np.asarray(q1, dtype=float) - np.asarray(q0, dtype=float),
                             vlim, alim).max(initial=0.0))


def line_time(q0, q1, vlim, alim) -> np.ndarray | float:
    """The time-optimal rest-to-rest time (s) along the straight joint-space line ``q0 ->
    q1`` (rows broadcast): the path parameter's speed is capped by ``min_j v_j / |d_j|`` and
    its acceleration by ``min_j a_j / |d_j|``, a bang-bang on the parameter."""
    d = np.abs(np.asarray(q1, dtype=float) - np.asarray(q0, dtype=float))
    with np.errstate(divide="ignore"):
        speed = np.min(np.where(d > 0.0, np.asarray(vlim) / d, np.inf), axis=-1)
        accel = np.min(np.where(d > 0.0, np.asarray(alim) / d, np.inf), axis=-1)
    moving = np.isfinite(speed)
    speed = np.where(moving, speed, 1.0)
    accel = np.where(moving, accel, 1.0)
    t = np.where(1.0 <= speed * speed / accel, 2.0 * np.sqrt(1.0 / accel),
                 1.0 / speed + speed / accel)
    t = np.where(moving, t, 0.0)
    return float(t) if np.ndim(t) == 0 else t


__all__ = ["joint_floor", "joint_times", "line_time"]
