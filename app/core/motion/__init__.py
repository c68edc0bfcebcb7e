"""From a path to an executed motion: smoothing, timing, the approach line, ``plan_motion``."""

from app.core.motion.pipeline import FruitTarget, Motion, MotionOptions, plan_motion, time_path

__all__ = ["FruitTarget", "Motion", "MotionOptions", "plan_motion", "time_path"]
