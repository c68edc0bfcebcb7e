"""A fruit to pick: the one core type for it, used by ``plan_motion`` and ``plan_cycle``.

Units: metres, the robot's base frame. The service's schema (``app.models.plan.Fruit``) maps
onto this type in one place (``app.api.convert``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from app.core.defaults import (
    DEFAULT_FRUIT_RADIUS,
    MAX_APPROACH_DISTANCE,
    MAX_COORDINATE,
    MAX_FRUIT_RADIUS,
)
from app.core.errors import InvalidGeometryError, NonFiniteError, ShapeError
from app.core.model.ik import vector3

_ZERO_APPROACH = 1e-9
"""An approach direction shorter than this has no direction."""


@dataclass(frozen=True)
class Fruit:
    """A fruit: centre, approach direction, radius, straight-approach length and stem.

    Build one with ``as_fruit`` (which checks every field and names the bad one); the fields
    are then read-only arrays and plain floats.
    """

    position: np.ndarray
    """(3,) metres: the fruit's centre."""
    approach: np.ndarray | None = None
    """(3,) the direction the gripper moves into the fruit (any non-zero length); None:
    ``ik.fruit_target``'s default, horizontal from the robot's base towards the fruit."""
    radius: float = DEFAULT_FRUIT_RADIUS
    """Metres."""
    approach_distance: float | None = None
    """Metres of straight approach: the arm is planned to a pre-grasp pose this far back along
    the approach and then moves straight into the fruit (0: planned to the grasp itself);
    None: the call's ``MotionOptions.approach_distance``."""
    stem: np.ndarray | None = None
    """(7,) ``[ax, ay, az, bx, by, bz, r]`` metres: the fruit's own stem, a branch segment.
    ``plan_motion`` lets it touch the gripper on the straight approach and retreat only;
    ``plan_cycle`` keeps it an obstacle like any branch throughout the cycle."""


def _number(value, name: str) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ShapeError(f"must be a number, got {value!r}", field=name) from None


def as_fruit(value, index: int | None = None) -> Fruit:
    """A checked ``Fruit`` from a ``Fruit``, a ``(position, approach, radius)`` tuple or a
    mapping with the ``Fruit`` field names.

    Raises ``ShapeError``/``NonFiniteError``/``InvalidGeometryError`` naming the field,
    ``fruits[index].position`` etc. (``fruit.position`` when ``index`` is None).
    """
    name = "fruit" if index is None else f"fruits[{index}]"
    distance = stem = None
    if isinstance(value, Fruit):
        position, approach, radius = value.position, value.approach, value.radius
        distance, stem = value.approach_distance, value.stem
    elif isinstance(value, Mapping):
        unknown = set(value) - {"position", "approach", "radius", "approach_distance", "stem"}
        if unknown:
            raise ShapeError(f"unknown field(s) {sorted(unknown)}", field=name)
        if "position" not in value:
            raise ShapeError("a fruit needs a position", field=f"{name}.position")
        position = value["position"]
        approach = value.get("approach")
        radius = value.get("radius", DEFAULT_FRUIT_RADIUS)
        distance = value.get("approach_distance")
        stem = value.get("stem")
    else:
        try:
            position, approach, radius = value
        except (TypeError, ValueError):
            raise ShapeError("a fruit is (position, approach | None, radius)", field=name) from None
    p = vector3(position, f"{name}.position")
    if np.abs(p).max() > MAX_COORDINATE:
        raise InvalidGeometryError(f"a coordinate exceeds {MAX_COORDINATE} m (units are metres)",
                                   field=f"{name}.position")
    a = None
    if approach is not None:
        a = vector3(approach, f"{name}.approach")
        if np.linalg.norm(a) < _ZERO_APPROACH:
            raise InvalidGeometryError("the approach direction must not be zero",
                                       field=f"{name}.approach")
    r = _number(radius, f"{name}.radius")
    if not (math.isfinite(r) and 0.0 < r <= MAX_FRUIT_RADIUS):
        raise InvalidGeometryError(f"must be a finite radius in (0, {MAX_FRUIT_RADIUS}] m, "
                                   f"got {radius!r}", field=f"{name}.radius")
    if distance is not None:
        distance = _number(distance, f"{name}.approach_distance")
        if not (math.isfinite(distance) and 0.0 <= distance <= MAX_APPROACH_DISTANCE):
            raise InvalidGeometryError(f"must be in [0, {MAX_APPROACH_DISTANCE}] m, "
                                       f"got {distance!r}", field=f"{name}.approach_distance")
    s = None
    if stem is not None:
        try:
            s = np.array(stem, dtype=float)
        except (TypeError, ValueError):
            raise ShapeError("a stem is [ax, ay, az, bx, by, bz, r]", field=f"{name}.stem") from None
        if s.shape != (7,):
            raise ShapeError(f"a stem is 7 numbers, got shape {s.shape}", field=f"{name}.stem")
        if not np.all(np.isfinite(s)):
            raise NonFiniteError("a stem's numbers must be finite", field=f"{name}.stem")
        s.setflags(write=False)
    p.setflags(write=False)
    if a is not None:
        a.setflags(write=False)
    return Fruit(p, a, r, distance, s)


__all__ = ["Fruit", "as_fruit"]
