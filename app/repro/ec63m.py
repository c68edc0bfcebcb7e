"""Section 4.4, Figure 13 and Table 7: APF and IAPF on the EC63M arm, Table 6's scene.

The scenario is ``app.core.scenarios.paper_table6`` (our reading of Table 6's lost signs is in
its docstring) and the settings are the service's own ``apf_defaults()`` / ``iapf_defaults()``:
nothing is tuned here. Joint angles are reported in degrees, clearances in millimetres, run
times in milliseconds of wall time on the machine that runs the reproduction.
"""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from app.core.planning.planner import plan
from app.core.result import PlanResult
from app.core.model.robot import RobotModel, load_robot
from app.core.scenarios import Scenario, paper_table6
from app.core.settings import Method, PlannerSettings, apf_defaults, iapf_defaults
from app.repro.plotting import COLOURS, LABELS, new_figure, save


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

    @property
    def iteration_count(self) -> int:
        return self.result.metrics.iterations


def settings_for(method: Method) -> PlannerSettings:
    """The service's defaults for ``method`` (read at call time: colleagues retune them)."""
    return apf_defaults() if method == Method.APF else iapf_defaults()


def run(
    method: Method,
    repeats: int = 5,
    robot: RobotModel | None = None,
    scenario: Scenario | None = None,
) -> ArmRun:
    """Plan Table 6 with ``method``: one warm-up, ``repeats`` timed runs, one traced run."""
    robot = robot or load_robot()
    sc = scenario or paper_table6()
    settings = settings_for(method)
    plan(robot, sc.scene, sc.start, sc.goal, settings)  # warm-up: compilation, caches
    times, loops = [], []
    for _ in range(max(repeats, 1)):
        res = plan(robot, sc.scene, sc.start, sc.goal, settings)
        times.append(res.metrics.planning_time_ms)
        loops.append(res.metrics.loop_time_ms)
    traced = plan(robot, sc.scene, sc.start, sc.goal, settings, trace=True)
    return ArmRun(method, traced, statistics.median(times), statistics.median(loops), len(times))


def run_both(repeats: int = 5) -> dict[Method, ArmRun]:
    """APF and IAPF on Table 6."""
    robot, sc = load_robot(), paper_table6()
    return {m: run(m, repeats, robot, sc) for m in (Method.APF, Method.IAPF)}


def iteration_ratio(runs: dict[Method, ArmRun]) -> float:
    """IAPF iterations over APF iterations (the paper: 43 %)."""
    return runs[Method.IAPF].iteration_count / runs[Method.APF].iteration_count


def capsule_names(robot: RobotModel) -> list[str]:
    """Names of the arm's collision capsules, in the order of the clearance trace."""
    return [obj.name for obj in robot.geom.geometryObjects]


def figure13(out_dir: Path, runs: dict[Method, ArmRun], robot: RobotModel | None = None) -> Path:
    """Figure 13: joint trajectories (deg) and per-capsule clearance (mm) of APF and IAPF."""
    robot = robot or load_robot()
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
    fig.suptitle("Figure 13: EC63M, Table 6 (our reading), service defaults")
    return save(fig, out_dir / "fig13_ec63m.png")


def write(out_dir: Path, runs: dict[Method, ArmRun]) -> list[Path]:
    """Figure 13 into ``out_dir``."""
    return [figure13(out_dir, runs)]
