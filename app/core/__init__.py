"""The planning core: pure numerics, importable without FastAPI.

Its parts, each a subpackage (``docs/architecture.md``):

- ``model``: the robot (URDF through Pinocchio), compiled kinematics, inverse kinematics;
- ``collision``: the PSE scene, distances, the one certification kernel, coal validation;
- ``planning``: the potential fields, the compiled APF/IAPF loop, ``plan``, the RRT fallback;
- ``motion``: smoothing, timing, the approach line, ``plan_motion``;
- ``cycle``: the picking cycle, ``plan_cycle``.

The entry points are exported here (``from app.core import plan, load_robot, Scene``). They
are resolved on first use, so importing ``app.core.errors`` alone (as the web process does)
does not load the numerical stack.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "plan": "app.core.planning.planner",
    "plan_motion": "app.core.motion.pipeline",
    "MotionOptions": "app.core.motion.pipeline",
    "Fruit": "app.core.fruit",
    "plan_cycle": "app.core.cycle",
    "load_robot": "app.core.model.robot",
    "RobotModel": "app.core.model.robot",
    "Scene": "app.core.collision.scene",
    "PlannerSettings": "app.core.settings",
    "LoopSettings": "app.core.settings",
    "RRTSettings": "app.core.settings",
    "Method": "app.core.settings",
    "PlanResult": "app.core.result",
    "Status": "app.core.result",
    "Reason": "app.core.result",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    try:
        module = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module 'app.core' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # resolved once
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
