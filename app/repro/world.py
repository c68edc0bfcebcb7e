"""Which of the robot's own world the reproduction's arm runs plan with.

The EC63 has fixed surroundings (the mounting plane, the vehicle, the storage box) and its
self-collision, on by default (``robots/ec63m.toml``, ``robots/ec63m.srdf``). The paper models
none of them. Each arm experiment here plans with the robot's world except for what its scene
was posed without: Table 6's route around its spheres passes 75 mm below the mounting plane,
so Table 6 and its sensitivity runs are posed without the plane and the deck
(``scenarios.paper_table6``); self-collision and the rest of the surroundings stay checked
everywhere. Every arm record says what it used (``robot_world`` and ``robot_world_without``
in ``results.json``).
"""

from __future__ import annotations

import copy
from functools import lru_cache

from app.core.model.robot import RobotModel, load_robot
from app.core.scenarios import paper_table6

WITHOUT = {
    "table6": paper_table6().without,
    "sensitivity": paper_table6().without,
    "canopies": (),
    "escape_case": (),
    "cycle": (),
}
"""Per arm experiment: the robot's surroundings it is posed without (names)."""


@lru_cache(maxsize=None)
def arm_robot(experiment: str) -> RobotModel:
    """The robot ``experiment`` (a key of ``WITHOUT``) plans with: the shipped EC63 whose
    default surroundings lack the entries the experiment is posed without (the loaded robot
    itself is shared and never changed)."""
    if experiment not in WITHOUT:
        raise KeyError(f"unknown arm experiment {experiment!r}")
    robot = load_robot()
    if not WITHOUT[experiment]:
        return robot
    posed = copy.copy(robot)
    posed.environment = robot.environment.merge(
        [{"name": n, "enabled": False} for n in WITHOUT[experiment]])
    return posed


def robot_world(experiment: str) -> bool:
    """The ``robot_world`` record: whether the experiment's plans check the robot's own world
    (its self-collision always, its surroundings but ``robot_world_without``)."""
    if experiment not in WITHOUT:
        raise KeyError(f"unknown arm experiment {experiment!r}")
    return True


def robot_world_without(experiment: str) -> list[str]:
    """The ``robot_world_without`` record: the surroundings the experiment is posed without."""
    return list(WITHOUT[experiment])


def describe(record: dict) -> str:
    """What an arm record planned against, in words for the report."""
    if not record.get("robot_world"):
        return "the scene only"
    without = record.get("robot_world_without") or []
    if not without:
        return "the robot's world (its surroundings and self-collision) checked"
    return ("the robot's world checked (self-collision, the surroundings) except "
            + " and ".join(without) + ", which the case is posed without")
