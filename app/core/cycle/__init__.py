"""The picking cycle: fruit after fruit, pick and release over the box (``run.plan_cycle``).

Parts: ``run`` (the cycle, its results, the fruit rule, the paper's order), ``release``
(release poses over the box's opening), ``waiting`` (a clear waiting pose), ``order`` (the
order by the cost of the moves between fruits), ``bounds`` (the joint limits' floor).
``docs/cycle.md`` describes them.
"""

from app.core.cycle.bounds import joint_floor, joint_times, line_time
from app.core.cycle.release import ReleaseBox, best_release, release_box, release_candidates
from app.core.cycle.run import (
    DUPLICATE_FRUIT,
    MODES,
    ORDERS,
    CycleMotion,
    CyclePresets,
    CycleResult,
    Fruit,
    FruitCycle,
    FruitStatus,
    MotionKind,
    as_fruit,
    cycle_presets,
    duplicate_fruits,
    plan_cycle,
    run_joint_distance,
    shortest_order,
)
from app.core.cycle.waiting import NEAREST_CLEAR, PRESET, ClearPose, WaitingSearch, clear_pose

__all__ = [
    "DUPLICATE_FRUIT", "MODES", "NEAREST_CLEAR", "ORDERS", "PRESET", "ClearPose", "CycleMotion",
    "CyclePresets", "CycleResult", "Fruit", "FruitCycle", "FruitStatus", "MotionKind",
    "ReleaseBox", "WaitingSearch", "as_fruit", "best_release", "clear_pose", "cycle_presets",
    "duplicate_fruits", "joint_floor", "joint_times", "line_time", "plan_cycle",
    "release_box", "release_candidates", "run_joint_distance", "shortest_order",
]
