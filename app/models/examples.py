"""Ready requests: shown by ``/docs`` ("Try it out" plans them) and stored in ``examples/``.

``tests/api/test_examples.py`` checks that ``examples/*.json`` hold exactly these.
"""

from __future__ import annotations

import math

PAPER_TABLE6_EXAMPLE: dict = {
    "start": [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    "goal": [math.pi / 3, -math.pi / 2, math.pi / 3, 0.0, 0.0, 0.0],
    "scene": {
        "spheres": [
            {"center": list(c), "radius": 0.12}
            for c in (
                (0.4, 0.1, 0.3), (0.4, 0.1, 0.4), (0.4, 0.1, 0.45), (0.4, 0.1, 0.5),
                (0.4, 0.1, 0.55), (0.4, -0.1, 0.3), (0.4, -0.1, 0.5),
            )
        ],
        "segments": [],
    },
    "planner": {"method": "iapf"},
}
"""The paper's EC63M experiment (Table 6; ``app.core.scenarios.paper_table6``) with its goal."""

SMALL_TREE_EXAMPLE: dict = {
    "start": [0.0, -math.pi / 2, math.pi / 2, 0.0, 0.0, 0.0],
    "fruit": {"position": [0.50, 0.02, 0.40], "radius": 0.04},
    "scene": {
        "spheres": [
            {"center": [0.68, 0.02, 0.42], "radius": 0.12},
            {"center": [0.52, 0.20, 0.52], "radius": 0.09},
            {"center": [0.52, -0.17, 0.50], "radius": 0.09},
            {"center": [0.50, 0.04, 0.62], "radius": 0.10},
            {"center": [0.55, 0.18, 0.25], "radius": 0.08},
            {"center": [0.42, -0.22, 0.26], "radius": 0.08},
            {"center": [0.28, 0.02, 0.60], "radius": 0.07},
        ],
        "segments": [
            {"start": [0.66, 0.02, 0.58], "end": [0.50, 0.02, 0.45], "radius": 0.008},
            {"start": [0.78, -0.30, 0.36], "end": [0.52, -0.10, 0.36], "radius": 0.012},
            {"start": [0.80, 0.30, 0.30], "end": [0.50, 0.12, 0.34], "radius": 0.010},
        ],
    },
    "planner": {"method": "iapf"},
}
"""A small PSE citrus tree: seven foliage spheres, the fruit's twig and two branches; the
fruit at (0.50, 0.02, 0.40) m is approached horizontally from the base. Of its eight IK
solutions four touch the shoot over the approach; the straight joint-space line from the
upright start passes through the foliage, so the field has to go round it."""
