"""Section 4.4, Table 7 under other loop settings: what the APF / IAPF comparison depends on.

Table 7's figures come from one setting of the update law the paper does not print. Here both
planners run Table 6 (``paper_table6``, the field alone) with one setting changed at a time from
the service's defaults, the same change for both:

* the step cap ``max_step`` (rad): IAPF's iterations are about its path length over the cap;
* the step gain ``eta`` (rad per unit torque);
* the influence distance ``d_0`` (m), both fields';
* the stop rule: APF stopped at the paper's 1.85 deg (its Table 7 total), IAPF at 1.01 deg;
  and both at 0.001 deg, the stop rule out of the way, so each field shows where it comes to
  rest (the fair form of the paper's error comparison: with a shared 1 deg stop both errors
  are set by the tolerance, not by the fields).

Times are milliseconds of wall time (median and spread of the timed runs), errors degrees
where the field stopped.
"""

from __future__ import annotations

import math

from app.core.scenarios import paper_table6
from app.core.settings import LoopSettings, Method, with_overrides
from app.repro.ec63m import run_record, settings_for, timed
from app.repro.world import arm_robot, robot_world, robot_world_without

STEP_CAPS = (0.005, 0.0075, 0.01, 0.015, 0.02)
"""Step caps (rad); 0.01 is the service's default."""
ETAS = (0.005, 0.01, 0.02)
"""Step gains (rad per unit torque); 0.01 is the default."""
D0S = (0.03, 0.04, 0.05, 0.08)
"""Influence distances (m), docs/table6.md's grid; 0.04 is the default."""
PAPER_STOP_DEG = {Method.APF: 1.85, Method.IAPF: 1.01}
"""Table 7's total joint errors, used as each planner's own stop tolerance (deg)."""
OPEN_STOP_DEG = 0.001
"""A tolerance no field reaches by chance (deg): the stop rule out of the way."""
OPEN_STOP_ITERATIONS = 5000
"""Iteration limit with ``OPEN_STOP_DEG`` (both planners arrive or stall well before it)."""


def _variants():
    """(varied parameter, value, per-method override groups) for every row."""
    rows = [("max_step", v, {m: {"loop": {"max_step": v}} for m in Method}) for v in STEP_CAPS]
    rows += [("eta", v, {m: {"loop": {"eta": v}} for m in Method}) for v in ETAS]
    rows += [("d_0", v, {Method.APF: {"apf": {"d_0": v}}, Method.IAPF: {"iapf": {"d_0": v}}})
             for v in D0S]
    rows.append(("goal_tolerance_deg", "paper",
                 {m: {"loop": {"goal_tolerance": math.radians(PAPER_STOP_DEG[m])}} for m in Method}))
    rows.append(("goal_tolerance_deg", OPEN_STOP_DEG,
                 {m: {"loop": {"goal_tolerance": math.radians(OPEN_STOP_DEG),
                               "max_iterations": OPEN_STOP_ITERATIONS}} for m in Method}))
    return rows


def run(repeats: int = 3) -> dict:
    """Every row of ``_variants`` for both planners; ``results.json``'s ``sensitivity``."""
    robot, sc = arm_robot("sensitivity"), paper_table6()
    defaults = LoopSettings()
    rows = []
    for name, value, overrides in _variants():
        row = {"varied": name, "value": value}
        for method in (Method.APF, Method.IAPF):
            s = with_overrides(settings_for(method), **overrides[method])
            res, timings = timed(robot, sc, s, repeats)
            row[method.name.lower()] = {
                **run_record(res),
                "goal_tolerance_deg": math.degrees(s.loop.goal_tolerance),
                "time_ms": timings["planning_ms"]["median"],
                "timings": timings,
            }
            # the settings both planners ran with, once per row (the stop may differ per method)
            row.setdefault("max_step", s.loop.max_step)
            row.setdefault("eta", s.loop.eta)
            row.setdefault("d_0", s.influence)
        a, i = row["apf"], row["iapf"]
        both = a["status"] == i["status"] == "reached"
        row["iteration_ratio"] = i["iterations"] / a["iterations"] if both else None
        rows.append(row)
    return {
        "scenario": "paper_table6",
        "robot_world": robot_world("sensitivity"), "robot_world_without": robot_world_without("sensitivity"),
        "defaults": {"max_step": defaults.max_step, "eta": defaults.eta,
                     "d_0": settings_for(Method.IAPF).influence,
                     "goal_tolerance_deg": math.degrees(defaults.goal_tolerance)},
        "timed_runs": max(repeats, 1),
        "rows": rows,
    }


def row(sens: dict, varied: str, value) -> dict:
    """The row of ``sens`` (``run``'s output) that varied ``varied`` to ``value``."""
    for r in sens["rows"]:
        if r["varied"] == varied and r["value"] == value:
            return r
    raise KeyError((varied, value))


__all__ = ["D0S", "ETAS", "OPEN_STOP_DEG", "PAPER_STOP_DEG", "STEP_CAPS", "row", "run"]
