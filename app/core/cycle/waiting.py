"""The waiting pose: the ``initial`` preset when it is clear of the scene, else the nearest
clear configuration found.

A fixed preset (the tool 0.45 m in front of the base) lies inside a tree that grows close to
the robot; issue 19 found five of eight synthetic trees refused whole for it. The search is
deterministic: configurations on joint-space spheres of growing radius around the preset
(``WaitingSearch.radii``, ``samples`` seeded directions each, clipped to the joint limits) are
checked; on the first sphere with a clear one, the nearest clear one is taken and the segment
from the preset to it bisected to the first point found clear. "Clear" keeps
``margin`` metres from the scene, the robot's surroundings and its own links (the arm waits
there while the canopy moves in the wind).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.core.collision.world import CollisionModel
from app.core.model.robot import RobotModel

PRESET = "preset"
NEAREST_CLEAR = "nearest_clear"


@dataclass(frozen=True)
class WaitingSearch:
    """How the nearest clear configuration is searched for (radians, metres)."""

    margin_m: float = 0.02
    """Clearance a substitute keeps from the scene and the surroundings (the preset itself
    need only be clear); from the arm's own links, any clearance (the presets themselves keep
    a few millimetres between neighbouring links)."""
    radii: tuple[float, ...] = (0.05, 0.1, 0.2, 0.3, 0.45, 0.6, 0.8, 1.0, 1.3, 1.6, 2.0)
    """Joint-space radii of the spheres tried, in order (rad, Euclidean over the joints)."""
    samples: int = 128
    """Directions per sphere."""
    bisections: int = 12
    seed: int = 0

    def __post_init__(self) -> None:
        if not (self.margin_m >= 0.0 and self.samples >= 1 and self.bisections >= 0
                and self.radii and min(self.radii) > 0.0):
            raise ValueError("WaitingSearch: margin >= 0, samples >= 1, positive radii")


@dataclass(frozen=True)
class ClearPose:
    """A pose the cycle uses in place of a preset."""

    configuration: np.ndarray
    """Radians."""
    preset: np.ndarray
    """The preset asked for, radians."""
    source: str
    """``preset`` (it was clear) or ``nearest_clear`` (it touched; this is the substitute)."""
    distance_rad: float
    """Euclidean joint distance from the preset."""
    clearance_m: float
    """Clearance of ``configuration`` in the world it was checked in."""
    contact: str | None = None
    """What the preset touched (``CollisionModel.describe_contact``), when it did."""


def _clear(model: CollisionModel, q, margin: float) -> bool:
    kinds = model.clearance_by_kind(q)
    return (kinds.get("scene", np.inf) > margin and kinds.get("environment", np.inf) > margin
            and kinds.get("self", np.inf) > 0.0)


def clear_pose(robot: RobotModel, model: CollisionModel, preset,
               search: WaitingSearch | None = None) -> ClearPose | None:
    """``preset`` when ``model`` finds it clear, else the nearest clear configuration the
    search of the module docstring finds; None when it finds none."""
    search = search or WaitingSearch()
    q0 = np.asarray(preset, dtype=float)
    c0 = model.clearance(q0)
    if c0 > 0.0:
        return ClearPose(q0.copy(), q0.copy(), PRESET, 0.0, c0)
    contact = model.describe_contact(q0)
    rng = np.random.default_rng(search.seed)
    lo, hi = robot.lower, robot.upper
    for radius in search.radii:
        dirs = rng.normal(size=(search.samples, robot.nq))
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        cands = np.clip(q0 + radius * dirs, lo, hi)
        clear = [(float(np.linalg.norm(c - q0)), k) for k, c in enumerate(cands)
                 if _clear(model, c, search.margin_m)]
        if not clear:
            continue
        _, k = min(clear)
        inside, outside = 0.0, 1.0  # fractions along preset -> candidate: touching, clear
        for _ in range(search.bisections):
            mid = 0.5 * (inside + outside)
            if _clear(model, q0 + mid * (cands[k] - q0), search.margin_m):
                outside = mid
            else:
                inside = mid
        q = q0 + outside * (cands[k] - q0)
        return ClearPose(q, q0.copy(), NEAREST_CLEAR, float(np.linalg.norm(q - q0)),
                         model.clearance(q), contact)
    return None


__all__ = ["NEAREST_CLEAR", "PRESET", "ClearPose", "WaitingSearch", "clear_pose"]
