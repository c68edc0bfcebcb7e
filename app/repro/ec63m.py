"""Section 4.4, Figure 13 and Table 7: APF and IAPF on the EC63M arm, Table 6's scene.

The scenario is ``app.core.scenarios.paper_table6`` (our reading of Table 6's lost signs is in
its docstring) and the settings are the service's own ``apf_defaults()`` / ``iapf_defaults()``
with the RRT fallback off (the field alone, as in the paper): nothing is tuned here. Joint
angles are reported in degrees, clearances in millimetres, run times in milliseconds of wall
time on the machine that runs the reproduction, each with its spread over the timed runs.
"""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from app.core.planning.planner import plan
from app.core.result import PlanResult
from app.core.model.robot import RobotModel
from app.core.scenarios import Scenario, paper_table6
from app.core.settings import Method, PlannerSettings, apf_defaults, iapf_defaults
from app.repro.plotting import COLOURS, LABELS, new_figure, save
from app.repro.world import arm_robot, robot_world, robot_world_without


@dataclass(frozen=True)
class PaperRow:
    """One row of the paper's Table 7 (iterations, run time in s, joint errors in degrees)."""

    iterations: int
    runtime_s: float
    joint_error_deg: tuple[float, ...]
    total_error_deg: float


PAPER_TABLE7 = {
    Method.APF: PaperRow(549, 2.35, (-0.03, 0.1, -0.30, 0.30, -1.79, 0.00), 1.85),
    Method.IAPF: PaperRow(238, 1.06, (-0.39, 0.8, -0.39, 0.02, 0.00, 0.00), 1.01),
}
PAPER_ITERATION_RATIO = 238 / 549
"""IAPF / APF iterations in Table 7: 43 %."""
PAPER_TIME_REDUCTION = 1.0 - 1.06 / 2.35
"""Section 4.4's "reduces the operation time by 54.89 %" (Table 7's run times)."""
PAPER_ERROR_REDUCTION = 1.0 - 1.01 / 1.85
"""Section 4.4's "and the total joint error by 45.41 %" (Table 7's total errors)."""


def spread(values) -> dict:
    """Median, minimum, maximum and count of ``values`` (the unit is the caller's)."""
    v = [float(x) for x in values]
    return {"median": statistics.median(v), "min": min(v), "max": max(v), "n": len(v)}


@dataclass(frozen=True)
class ArmRun:
    """One planner on Table 6: the traced run (for Figure 13) and the timed runs' median."""

    method: Method
    result: PlanResult
    """The run with ``trace=True`` (every obstacle evaluated each iteration, for the plots)."""
    planning_time_ms: float
    """Median wall time of ``plan`` over the timed runs (``trace=False``, as the service runs)."""
    loop_time_ms: float
    """Median time of the same runs until the field loop ended (before exact finish/validation)."""
    timed_runs: int
    timings: dict
    """Spread (``spread``) over the timed runs of ``planning_ms`` (the whole ``plan``),
    ``without_validation_ms`` (``plan`` less the coal validation), ``loop_ms`` and
    ``per_iteration_us`` (loop time per iteration, microseconds)."""

    @property
    def iteration_count(self) -> int:
        return self.result.metrics.iterations


def settings_for(method: Method) -> PlannerSettings:
    """The service's defaults for ``method`` (read at call time: colleagues retune them), the
    field alone: no RRT fallback, as in the paper."""
    base = apf_defaults() if method == Method.APF else iapf_defaults()
    return replace(base, fallback=False)


def timed(robot: RobotModel, sc: Scenario, settings: PlannerSettings, repeats: int):
    """One warm-up and ``repeats`` timed ``plan`` calls; returns (last result, timings)."""
    plan(robot, sc.scene, sc.start, sc.goal, settings)  # warm-up: compilation, caches
    runs = [plan(robot, sc.scene, sc.start, sc.goal, settings) for _ in range(max(repeats, 1))]
    m = [r.metrics for r in runs]
    timings = {
        "planning_ms": spread(x.planning_time_ms for x in m),
        "without_validation_ms": spread(x.planning_time_ms - x.validation_time_ms for x in m),
        "loop_ms": spread(x.loop_time_ms for x in m),
        "per_iteration_us": spread(1e3 * x.loop_time_ms / max(x.iterations, 1) for x in m),
    }
    return runs[-1], timings


def run(
    method: Method,
    repeats: int = 5,
    robot: RobotModel | None = None,
    scenario: Scenario | None = None,
) -> ArmRun:
    """Plan Table 6 with ``method``: one warm-up, ``repeats`` timed runs, one traced run."""
    robot = robot or arm_robot("table6")
    sc = scenario or paper_table6()
    settings = settings_for(method)
    _, timings = timed(robot, sc, settings, repeats)
    traced = plan(robot, sc.scene, sc.start, sc.goal, settings, trace=True)
    return ArmRun(method, traced, timings["planning_ms"]["median"],
                  timings["loop_ms"]["median"], timings["planning_ms"]["n"], timings)


def run_both(repeats: int = 5) -> dict[Method, ArmRun]:
    """APF and IAPF on Table 6."""
    robot, sc = arm_robot("table6"), paper_table6()
    return {m: run(m, repeats, robot, sc) for m in (Method.APF, Method.IAPF)}


def run_record(res: PlanResult) -> dict:
    """One arm result's figures as JSON values (degrees, millimetres, radians of path)."""
    m = res.metrics
    return {
        "status": res.status.value,
        "reason": res.reason.value if res.reason else None,
        "planner": res.planner,
        "iterations": m.iterations,
        "iterates": int(len(res.trace["iterates"])),
        "escapes": m.lmt_escapes,
        "field_joint_error_deg": list(m.field_joint_error_deg),
        "field_total_error_deg": m.field_total_error_deg,
        "total_error_deg": m.total_error_deg,
        "exact_finish": m.exact_finish,
        "min_clearance_mm": m.min_clearance_m * 1000.0,
        "path_length_rad": m.path_length_rad,
    }


def record(runs: dict[Method, ArmRun]) -> dict:
    """``results.json``'s ``table7``: both runs beside the paper's row, the ratios, timings."""
    out = {"scenario": "paper_table6", "robot_world": robot_world("table6"),
           "robot_world_without": robot_world_without("table6")}
    for method in (Method.APF, Method.IAPF):
        p = PAPER_TABLE7[method]
        out[method.name.lower()] = {
            **run_record(runs[method].result),
            "timings": runs[method].timings,
            "paper": {"iterations": p.iterations, "runtime_s": p.runtime_s,
                      "joint_error_deg": list(p.joint_error_deg),
                      "total_error_deg": p.total_error_deg},
        }
    t = {m: runs[m].timings["planning_ms"]["median"] for m in runs}
    out["iteration_ratio"] = iteration_ratio(runs)
    out["paper_iteration_ratio"] = PAPER_ITERATION_RATIO
    out["time_ratio"] = t[Method.IAPF] / t[Method.APF]
    out["time_reduction"] = 1.0 - out["time_ratio"]
    out["paper_time_reduction"] = PAPER_TIME_REDUCTION
    e = {m: runs[m].result.metrics.field_total_error_deg for m in runs}
    out["error_reduction"] = 1.0 - e[Method.IAPF] / e[Method.APF]
    out["paper_error_reduction"] = PAPER_ERROR_REDUCTION
    return out


def iteration_ratio(runs: dict[Method, ArmRun]) -> float:
    """IAPF iterations over APF iterations (the paper: 43 %)."""
    return runs[Method.IAPF].iteration_count / runs[Method.APF].iteration_count


def capsule_names(robot: RobotModel) -> list[str]:
    """Names of the arm's collision capsules, in the order of the clearance trace."""
    return [obj.name for obj in robot.geom.geometryObjects]


def figure13(out_dir: Path, runs: dict[Method, ArmRun], robot: RobotModel | None = None) -> Path:
    """Figure 13: joint trajectories (deg) and per-capsule clearance (mm) of APF and IAPF."""
    robot = robot or arm_robot("table6")
    names = capsule_names(robot)
    fig, axes = new_figure(2, 2, (12.0, 8.5))
    for col, method in enumerate((Method.APF, Method.IAPF)):
        arm = runs[method]
        res = arm.result
        q = np.degrees(res.trace["iterates"])
        k = np.arange(len(q))
        ax = axes[0, col]
        for j in range(q.shape[1]):
            line, = ax.plot(k, q[:, j], label=f"theta_{j + 1}")
            ax.axhline(math.degrees(res.goal[j]), color=line.get_color(), ls=":", lw=0.8)
        outcome = "reached" if res.reached else f"not reached ({res.reason.value})"
        ax.set_title(
            f"({'ab'[col]}) joint trajectory by {LABELS[method]}: {outcome},"
            f" {res.metrics.iterations} iterations", fontsize=10,
        )
        ax.set_ylabel("joint angle (deg); dotted: goal")
        ax.legend(fontsize=7, ncol=3)
        ax = axes[1, col]
        clear = res.trace["link_clearance"] * 1000.0
        for c in range(clear.shape[1]):
            ax.plot(k, clear[:, c], label=names[c] if c < len(names) else f"capsule {c}")
        infl = settings_for(method).influence * 1000.0
        ax.axhline(infl, color="0.4", ls="--", lw=0.8, label=f"d_0 = {infl:g} mm")
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_title(
            f"({'cd'[col]}) distance of each link capsule to the obstacles, {LABELS[method]}"
            f" (min {np.nanmin(clear):.1f} mm)", fontsize=10, color=COLOURS[method],
        )
        ax.set_ylabel("clearance (mm)")
        ax.set_yscale("symlog", linthresh=50.0)
        ax.legend(fontsize=7, ncol=2)
        for a in axes[:, col]:
            a.set_xlabel("iteration")
            a.grid(True, lw=0.3)
    fig.suptitle("Figure 13: EC63M, Table 6 (our reading), service defaults, the field alone")
    return save(fig, out_dir / "fig13_ec63m.png")


def write(out_dir: Path, runs: dict[Method, ArmRun]) -> list[Path]:
    """Figure 13 into ``out_dir``."""
    return [figure13(out_dir, runs)]
