"""Adversarial but valid scenes for the reliability tests and the figures of
docs/reliability.md: nothing here is refused by the schema or the core's input checks.

``dense_spheres`` is issue 15's "valid 2000-sphere scene": seeded, radius 2-5 cm, centres
within 0.8 m of the base, every sphere clear of the arm at the start and at the goal (so the
request is a planning problem, not a 422), at the primitive cap of the service.
"""

from __future__ import annotations

import math

import numpy as np

START = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
GOAL = [math.pi / 3, -math.pi / 2, math.pi / 3, 0.0, 0.0, 0.0]


def dense_spheres(n: int = 2000, *, seed: int = 15, radius=(0.02, 0.05), within: float = 0.8,
                  clear_of=(START, GOAL), margin: float = 0.01) -> list[dict]:
    """``n`` spheres ``{"center", "radius"}``, none within ``margin`` m of the arm at the
    configurations ``clear_of`` (rejection sampling from one seeded generator)."""
    from app.core.collision.geometry import clearances
    from app.core.collision.scene import Scene
    from app.core.model.robot import load_robot

    chain = load_robot().chain
    rng = np.random.default_rng(seed)
    kept: list[np.ndarray] = []
    while len(kept) < n:
        m = 4 * (n - len(kept)) + 64
        direction = rng.standard_normal((m, 3))
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
        centre = direction * within * np.cbrt(rng.uniform(0.0, 1.0, (m, 1)))
        r = rng.uniform(*radius, (m, 1))
        rows = np.hstack([centre, r])
        ok = np.ones(m, dtype=bool)
        for lo in range(0, m, 2000):
            part = Scene.from_primitives(rows[lo:lo + 2000])
            for q in clear_of:
                c = clearances(chain, part, np.asarray(q, dtype=float))[0]
                ok[lo:lo + 2000] &= c.min(axis=0) > margin
        kept.extend(rows[ok])
    return [{"center": [round(float(v), 5) for v in row[:3]], "radius": round(float(row[3]), 5)}
            for row in kept[:n]]


def line(qa=START, qb=GOAL, count: int = 64) -> list[list[float]]:
    """``count`` configurations along the straight joint move ``qa -> qb``."""
    return [list(np.asarray(qa) + t * (np.asarray(qb) - np.asarray(qa)))
            for t in np.linspace(0.0, 1.0, count)]


def dense_request(n: int = 2000, *, open_line: bool = True, **planner) -> dict:
    """A ``/plan`` request from ``START`` to ``GOAL`` through ``dense_spheres(n)``;
    ``open_line``: every sphere is clear of the straight joint move too, so the field reaches
    the goal and everything after it (validation, smoothing, timing) runs on the full scene."""
    spheres = dense_spheres(n, clear_of=line() if open_line else (START, GOAL))
    return {"start": START, "goal": GOAL, "scene": {"spheres": spheres},
            "planner": {"method": "iapf", **planner}}
