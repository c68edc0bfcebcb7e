# Generated from app/models/examples.py by clients/python/sync_models.py: edit the service's schema, then run it.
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


CYCLE_EXAMPLE: dict = {   'start': [-0.513, -1.684, 1.107, 0.577, -2.083, -1.571],
    'scene': {   'spheres': [   {'center': [0.75, -0.3, 0.05], 'radius': 0.18},
                                {'center': [0.7, 0.0, 0.05], 'radius': 0.2},
                                {'center': [0.75, 0.3, 0.05], 'radius': 0.18},
                                {'center': [0.72, -0.28, 0.32], 'radius': 0.15},
                                {'center': [0.7, 0.0, 0.33], 'radius': 0.15},
                                {'center': [0.72, 0.28, 0.32], 'radius': 0.15},
                                {'center': [0.95, -0.25, 0.45], 'radius': 0.18},
                                {'center': [0.98, 0.0, 0.48], 'radius': 0.2},
                                {'center': [0.95, 0.25, 0.45], 'radius': 0.18},
                                {'center': [1.0, 0.0, 0.2], 'radius': 0.22},
                                {'center': [0.72, -0.42, 0.55], 'radius': 0.12},
                                {'center': [0.72, 0.42, 0.55], 'radius': 0.12}],
                 'segments': [   {   'start': [0.8, 0.0, 0.4],
                                     'end': [0.76, 0.0, 0.78],
                                     'radius': 0.015},
                                 {   'start': [0.77, 0.0, 0.7],
                                     'end': [0.58, 0.0, 0.74],
                                     'radius': 0.01},
                                 {   'start': [0.58, 0.0, 0.74],
                                     'end': [0.555, 0.0, 0.705],
                                     'radius': 0.005},
                                 {   'start': [0.78, -0.02, 0.55],
                                     'end': [0.58, -0.17, 0.67],
                                     'radius': 0.01},
                                 {   'start': [0.58, -0.17, 0.67],
                                     'end': [0.555, -0.155, 0.655],
                                     'radius': 0.005},
                                 {   'start': [0.78, 0.02, 0.52],
                                     'end': [0.55, 0.18, 0.67],
                                     'radius': 0.01},
                                 {   'start': [0.55, 0.18, 0.67],
                                     'end': [0.525, 0.155, 0.655],
                                     'radius': 0.005},
                                 {   'start': [0.68, -0.07, 0.44],
                                     'end': [0.5, -0.08, 0.58],
                                     'radius': 0.007},
                                 {   'start': [0.66, 0.075, 0.44],
                                     'end': [0.49, 0.08, 0.57],
                                     'radius': 0.007},
                                 {   'start': [0.611, 0.076, 0.477],
                                     'end': [0.483, -0.05, 0.538],
                                     'radius': 0.006},
                                 {   'start': [0.62, -0.05, 0.78],
                                     'end': [0.48, -0.02, 0.72],
                                     'radius': 0.006},
                                 {   'start': [0.565, 0.17, 0.66],
                                     'end': [0.45, 0.255, 0.61],
                                     'radius': 0.006}]},
    'fruits': [   {   'position': [0.55, -0.15, 0.6],
                      'approach': [0.7391, -0.2016, 0.6428],
                      'radius': 0.04},
                  {   'position': [0.55, 0.0, 0.65],
                      'approach': [0.766, 0.0, 0.6428],
                      'radius': 0.04},
                  {   'position': [0.52, 0.15, 0.6],
                      'approach': [0.736, 0.2123, 0.6428],
                      'radius': 0.04}],
    'order': 'given'}
"""The example PSE tree's three-fruit cycle (``examples/citrus_tree_cycle.json``): ``/docs``
plans it with "Try it out"."""
