"""Named scenes and start/goal pairs: the paper's experiments and generated canopies.

Shared by the tests, the benchmarks, the reproduction and the examples, so that every one of
them plans the same problem.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from app.core.scene import Scene


@dataclass(frozen=True)
class Scenario:
    """A planning problem: scene, start and goal configurations (radians)."""

    name: str
    scene: Scene
    start: np.ndarray
    goal: np.ndarray


PAPER_OBSTACLE_RADIUS = 0.12
"""Table 6: all seven obstacle spheres have radius 120 mm."""


def paper_table6() -> Scenario:
    """The paper's EC63M experiment (section 4.4, Table 6) in our reading of its lost signs.

    Printed: Theta_i = 0, Theta_g = [pi/3, pi/2, pi/3, 0, 0, 0], obstacles at (400, 100, z) mm
    for z = 300, 400, 450, 500, 550, then (400, 100, 300) and (400, 100, 500) again. Reading
    (docs/table6.md): theta_2 = -pi/2, the minus sign lost, which stands the upper arm up (with
    +pi/2 the arm would reach 0.26 m below its own base); the two repeated centres are the
    mirror images (400, -100, 300) and (400, -100, 500), a second column of foliage. With that
    reading the straight joint-space line from start to goal passes 0.14 m deep through the
    spheres, and the goal has 37 mm of clearance: a fruit close to the canopy.
    """
    centres = [(0.4, 0.1, z) for z in (0.30, 0.40, 0.45, 0.50, 0.55)]
    centres += [(0.4, -0.1, 0.30), (0.4, -0.1, 0.50)]
    spheres = [(*c, PAPER_OBSTACLE_RADIUS) for c in centres]
    return Scenario(
        name="paper_table6",
        scene=Scene.from_primitives(spheres),
        start=np.zeros(6),
        goal=np.array([math.pi / 3, -math.pi / 2, math.pi / 3, 0.0, 0.0, 0.0]),
    )
