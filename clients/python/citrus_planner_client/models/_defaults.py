# Generated from app/core/defaults.py by clients/python/sync_models.py: edit the service's schema, then run it.
"""The defaults a caller of the core or of the service sees, each defined once.

The core's dataclasses (``app.core.settings``, ``app.core.fruit``, ``app.core.motion``) take
their defaults from here, and the service's schemas (``app.models``) state them in their
descriptions from here, so a description cannot drift from the value the planner uses.

Pure Python on purpose: the web process imports the schemas, hence this module, and must not
load numpy, numba or Pinocchio (they belong to the worker processes).
"""

from __future__ import annotations

import math
from pathlib import Path

ROBOTS_DIR = Path(__file__).resolve().parents[1] / "robots"
"""Where the shipped robot models live (``<name>.urdf`` and ``<name>.toml``), inside the
package so that ``pip install .`` carries them."""

# -- inputs -----------------------------------------------------------------------------------

DEFAULT_FRUIT_RADIUS = 0.04
"""Metres: a citrus fruit (the URDF's gripper capsule stops where such a fruit begins)."""

DEFAULT_APPROACH_DISTANCE = 0.08
"""Metres from the pre-grasp tool position to the fruit's centre, along the approach: the arm is
planned to the pre-grasp pose, then moves straight into the fruit."""

MAX_APPROACH_DISTANCE = 0.5
"""Metres: the longest straight approach accepted."""

MAX_FRUIT_RADIUS = 0.25
"""Metres: the largest fruit radius accepted (a citrus is ~0.04)."""

MAX_COORDINATE = 100.0
"""Metres: the largest absolute workspace coordinate accepted (a bigger one is a unit mistake,
millimetres for metres)."""

MAX_PRIMITIVES = 2000
"""Most obstacles (spheres plus segments) one scene may hold."""

QUATERNION_TOLERANCE = 1e-6
"""A box's quaternion whose norm is within this of 1 is normalised; farther is refused."""

CLAMP_TOL = 1e-6
"""Radians: a start or goal outside a joint limit by at most this (encoder noise) is clamped
onto the limit instead of refused."""

# -- how a path becomes a motion ---------------------------------------------------------------

VELOCITY_SCALE = 1.0
"""Fraction (0, 1] of the URDF's joint velocity limits a motion may use."""

ACCELERATION_SCALE = 1.0
"""Fraction (0, 1] of the robot's joint acceleration limits a motion may use."""

TIMING = True
"""Time-parameterise reached paths."""

SMOOTH = True
"""Shorten a path by certified shortcuts before timing it."""

# -- the planner's defaults the service documents ----------------------------------------------

INFLUENCE_DISTANCE = 0.04
"""Metres, surface to surface: an obstacle farther than this from a link does not repel it
(``d_0`` of both fields)."""

MAX_STEP = 0.01
"""Radians: cap on one step's norm over the joints."""

GOAL_TOLERANCE_DEG = 1.0
"""Degrees: the plan stops when the joint error norm is at most this (the paper's ~1 deg)."""

GOAL_TOLERANCE = math.radians(GOAL_TOLERANCE_DEG)
"""``GOAL_TOLERANCE_DEG`` in radians, as the core reads it."""

MAX_ITERATIONS = 3000
"""Iteration limit of the field loop."""

SAFETY_MARGIN = 0.005
"""Metres: least clearance a step may leave between any link and any obstacle."""

EXACT_FINISH = True
"""Finish exactly on the goal when the straight remaining move is certified free."""

FALLBACK = True
"""When IAPF stops short, spend the rest of the budget on RRT-Connect."""

SEED = 0
"""Seed of the escape directions and of the IK's random seeds."""

# -- inspection (``app.core.inspect``: /v1/fk, /v1/ik, /v1/check) ------------------------------

NEAR_DISTANCE = 0.2
"""Metres: an inspection evaluates the bodies within this of the arm; a clearance beyond it is
reported as null ("nothing near"), never as a cap."""

MAX_INSPECT_CONFIGURATIONS = 2000
"""Most configurations one inspection (forward kinematics, a check, a path) may carry."""


__all__ = [
    "ACCELERATION_SCALE",
    "CLAMP_TOL",
    "DEFAULT_APPROACH_DISTANCE",
    "DEFAULT_FRUIT_RADIUS",
    "EXACT_FINISH",
    "FALLBACK",
    "GOAL_TOLERANCE",
    "GOAL_TOLERANCE_DEG",
    "INFLUENCE_DISTANCE",
    "MAX_APPROACH_DISTANCE",
    "MAX_COORDINATE",
    "MAX_FRUIT_RADIUS",
    "MAX_INSPECT_CONFIGURATIONS",
    "MAX_ITERATIONS",
    "MAX_PRIMITIVES",
    "MAX_STEP",
    "NEAR_DISTANCE",
    "ROBOTS_DIR",
    "SAFETY_MARGIN",
    "SEED",
    "SMOOTH",
    "TIMING",
    "VELOCITY_SCALE",
]

MAX_MOTION_DURATION_S = 600.0
"""Longest motion (s) a plan may answer; beyond it the scales are refused (``motion_too_slow``):
at velocity and acceleration scales of 1e-6 a Table 6 motion would take nine days."""
