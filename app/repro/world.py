"""Which robot the reproduction's arm runs plan with, and whether its fixed world takes part.

Issue 10 gives the EC63 its fixed surroundings (mounting plane, vehicle boxes, storage box,
self-collision), on by default. The reproduction's arm runs take the robot's defaults
(``arm_robot``), so they pick that world up when it lands, and every arm record says whether it
planned with it (``robot_world`` in ``results.json``). ``USE_ROBOT_WORLD`` is the switch per
experiment: set an entry to False where the paper's scene stops being valid with the world
(e.g. an obstacle of Table 6 inside the vehicle), and make ``arm_robot`` honour it.
"""

from __future__ import annotations

from functools import lru_cache

from app.core.model.robot import RobotModel, load_robot

USE_ROBOT_WORLD = {
    "table6": True,
    "sensitivity": True,
    "canopies": True,
    "escape_case": True,
    "cycle": True,
}
"""Per arm experiment: plan with the robot's fixed world (True) or without it (False)."""


@lru_cache(maxsize=1)
def _default_robot() -> RobotModel:
    return load_robot()


def arm_robot(experiment: str) -> RobotModel:
    """The robot ``experiment`` (a key of ``USE_ROBOT_WORLD``) plans with: the robot's
    defaults, loaded once per process. Wiring point for issue 10: when ``USE_ROBOT_WORLD`` is
    False this must return the robot without its world (the core has no world yet, so both are
    ``load_robot()`` today)."""
    if experiment not in USE_ROBOT_WORLD:
        raise KeyError(f"unknown arm experiment {experiment!r}")
    return _default_robot()


def robot_world_active(robot: RobotModel) -> bool:
    """True when ``robot``'s plans check its fixed world. Wiring point for issue 10: the core
    has no world yet, so False; read the robot's own flag here once it has one."""
    return False


def robot_world(experiment: str) -> bool:
    """The ``robot_world`` record of ``experiment``: whether its plans used the robot's world."""
    return USE_ROBOT_WORLD[experiment] and robot_world_active(arm_robot(experiment))
