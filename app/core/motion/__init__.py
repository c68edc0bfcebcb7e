"""From a path to an executed motion: smoothing, timing, the approach line, ``plan_motion``."""

from app.core.motion.pipeline import Motion, MotionOptions, plan_motion, time_path

__all__ = ["Motion", "MotionOptions", "plan_motion", "time_path"]
