"""Section 4.5, Figures 14-16 and Table 8: the picking cycle on a PSE citrus tree.

The paper plans the three motions of picking "citrus 2", the middle one of three oranges on
the top of its tree, on a PSE model (spheres for the canopy not being picked, segments for the
branches around the fruits) that it does not publish. The tree here is ours,
``examples/citrus_tree_cycle.json`` (``docs/cycle.md`` describes it), and the cycle is the
service's own ``app.core.cycle.plan_cycle`` with ``iapf_defaults()`` (the request has no
``planner`` block), parsed and planned as the service does (``app.api.convert``): the three fruits in the
given order, so citrus 2 is picked from the initial preset after citrus 1, as in the paper's
Figure 4. Nothing is tuned here.

Run times are milliseconds of wall time on the machine that runs the reproduction (median of
the timed runs after a warm-up); joint errors are degrees where the field stopped (the paper's
Table 8 quantity) and after the certified exact finish.
"""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from app.api.convert import load_cycle_request, plan_cycle_request, scene
from app.core.collision.scene import Scene
from app.core.cycle import CycleResult, MotionKind
from app.core.model.robot import RobotModel, load_robot
from app.models.cycle import CycleRequest
from app.plot import plot_cycle
from app.repro.ec63m import PaperRow
from app.repro.plotting import new_figure, save

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "citrus_tree_cycle.json"
"""The tree, the start (the initial preset) and the three fruits."""

CITRUS = 1
"""Index of "citrus 2", the fruit of Figure 16 and Table 8."""

PAPER_TABLE8 = {
    MotionKind.PICKING: PaperRow(113, 0.40, (0.29, -0.55, 0.04, 1.16, -0.20, 0.04), 1.33),
    MotionKind.RELEASING: PaperRow(315, 1.12, (-0.11, 0.09, 0.19, -0.15, 1.06, 0.00), 1.10),
    MotionKind.INITIALIZATION: PaperRow(299, 1.04, (0.02, 0.08, -0.22, -0.21, -1.09, -0.01), 1.13),
}
PAPER_SINGLE_CITRUS_S = 2.56
"""The paper: "ICPR took 2.56 s to plan a path to pick single citrus" (the three rows' sum)."""

FIGURES = ("fig15_pse_tree.png", "fig16_cycle_joints.png")
"""The PNGs ``write`` produces, in order."""

_KINDS = (MotionKind.PICKING, MotionKind.RELEASING, MotionKind.INITIALIZATION)


@dataclass(frozen=True)
class CycleRun:
    """The cycle on the example tree: one result for the figures, timed runs' medians."""

    request: CycleRequest
    """The example's request, as the service parses it."""
    tree: Scene
    """Its tree, the scene every motion starts from (before the fruits are added)."""
    result: CycleResult
    """The first run after the warm-up (every run is the same plan: the cycle is deterministic)."""
    motion_time_ms: dict
    """Citrus 2's motions: median ``planning_time_ms`` by ``MotionKind``."""
    fruit_time_ms: float
    """Citrus 2: median of the three motions' planning time summed."""
    cycle_wall_ms: float
    """Median wall time of the whole three-fruit ``plan_cycle``."""
    cycle_wall_p90_ms: float
    timed_runs: int

    @property
    def citrus(self):
        return self.result.fruit(CITRUS)


def run(repeats: int = 5, robot: RobotModel | None = None) -> CycleRun:
    """Plan the example's cycle: one warm-up, ``repeats`` timed runs."""
    robot = robot or load_robot()
    request = load_cycle_request(EXAMPLE)  # no planner block: iapf_defaults()
    plan_cycle_request(robot, request)  # warm-up: compilation, caches
    results = [plan_cycle_request(robot, request) for _ in range(max(repeats, 1))]
    first = results[0]
    times = {
        kind: statistics.median(r.fruit(CITRUS).motion(kind).metrics.planning_time_ms
                                for r in results if r.fruit(CITRUS).motion(kind) is not None)
        if first.fruit(CITRUS).motion(kind) is not None else math.nan
        for kind in _KINDS
    }
    walls = [r.wall_time_ms for r in results]
    return CycleRun(
        request=request,
        tree=scene(request.scene),
        result=first,
        motion_time_ms=times,
        fruit_time_ms=statistics.median(r.fruit(CITRUS).planning_time_ms for r in results),
        cycle_wall_ms=statistics.median(walls),
        cycle_wall_p90_ms=float(np.percentile(walls, 90)),
        timed_runs=len(results),
    )


def figure16(out_dir: Path, cycle_run: CycleRun, robot: RobotModel | None = None) -> Path:
    """Figure 16: citrus 2's joint trajectories (deg) per iteration, (a) picking, (b)
    releasing, (c) initialization; each motion's goal dotted."""
    robot = robot or load_robot()
    fig, axes = new_figure(1, 3, (16.0, 4.8))
    for ax, kind, letter in zip(axes[0], _KINDS, "abc"):
        m = cycle_run.citrus.motion(kind)
        if m is None:
            ax.text(0.5, 0.5, "not planned", ha="center", va="center", transform=ax.transAxes)
            continue
        q = np.degrees(m.result.trace["iterates"])
        k = np.arange(len(q))
        for j in range(q.shape[1]):
            line, = ax.plot(k, q[:, j], label=f"theta_{j + 1}")
            ax.axhline(math.degrees(m.goal[j]), color=line.get_color(), ls=":", lw=0.8)
        outcome = "reached" if m.reached else f"not reached ({m.result.reason.value})"
        ax.set_title(f"({letter}) {kind.value} of citrus 2: {outcome}, {m.metrics.iterations}"
                     " iterations", fontsize=10)
        ax.set_xlabel("iteration")
        ax.set_ylabel("joint angle (deg); dotted: goal")
        ax.grid(True, lw=0.3)
        ax.legend(fontsize=7, ncol=3)
    fig.suptitle("Figure 16: joint trajectories of the EC63M picking citrus 2 (our PSE tree,"
                 " IAPF service defaults)")
    return save(fig, out_dir / FIGURES[1])


def figure15(out_dir: Path, cycle_run: CycleRun, robot: RobotModel | None = None) -> Path:
    """Our PSE tree with the whole cycle (the analogue of Figures 14b/15f and 16's scene)."""
    robot = robot or load_robot()
    return plot_cycle(
        robot, cycle_run.tree, cycle_run.result, out_dir / FIGURES[0],
        title=("Figures 14-15 (ours): PSE tree, the arm at start and at the three picking"
               " configurations, tool paths of the nine motions"),
    )


def write(out_dir: Path, cycle_run: CycleRun) -> list[Path]:
    """``FIGURES`` into ``out_dir``."""
    robot = load_robot()
    return [figure15(out_dir, cycle_run, robot), figure16(out_dir, cycle_run, robot)]


def _errors(values) -> str:
    return "[" + ", ".join(f"{v:+.2f}" for v in values) + "]"


def render(cycle_run: CycleRun) -> list[str]:
    """The report's section 4.5 as Markdown lines."""
    res = cycle_run.result
    tree = cycle_run.tree
    rows = [
        "| process | source | outcome | iterations | run time | joint error where the field"
        " stopped (deg) | total (deg) | after exact finish (deg) | min clearance (mm) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for kind in _KINDS:
        p = PAPER_TABLE8[kind]
        rows.append(f"| {kind.value} | paper | reached | {p.iterations} | {p.runtime_s:.2f} s |"
                    f" {_errors(p.joint_error_deg)} | {p.total_error_deg:.2f} | - | - |")
        m = cycle_run.citrus.motion(kind)
        if m is None:
            rows.append(f"| {kind.value} | ours | not planned ({cycle_run.citrus.reason}) |"
                        " - | - | - | - | - | - |")
            continue
        me = m.metrics
        outcome = m.status.value + (f" ({m.result.reason.value})" if m.result.reason else "")
        rows.append(
            f"| {kind.value} | ours | {outcome} | {me.iterations} |"
            f" {cycle_run.motion_time_ms[kind]:.2f} ms | {_errors(me.field_joint_error_deg)} |"
            f" {me.field_total_error_deg:.2f} | {me.total_error_deg:.2f} |"
            f" {me.min_clearance_m * 1000:.1f} |"
        )
    every = [
        "| fruit | outcome | picking it. / ms | releasing it. / ms | initialization it. / ms"
        " | IK ms | fruit total ms |",
        "|---|---|---|---|---|---|---|",
    ]
    for f in res.fruits:
        cells = []
        for kind in _KINDS:
            m = f.motion(kind)
            cells.append("-" if m is None else f"{m.metrics.iterations} / {m.metrics.planning_time_ms:.2f}")
        outcome = f.status.value + (f" ({f.reason})" if f.reason else "")
        every.append(f"| citrus {f.index + 1} | {outcome} | {' | '.join(cells)} |"
                     f" {f.ik_time_ms:.2f} | {f.planning_time_ms:.2f} |")
    return [
        "## Section 4.5: the picking cycle on a PSE tree (Figures 14-16, Table 8)",
        "",
        "* The tree is ours: the paper's PSE model of its target tree is not published."
        f" `examples/citrus_tree_cycle.json`: {tree.n_spheres} canopy spheres,"
        f" {tree.n_segments} branch segments (5-15 mm), three fruits of 40 mm radius near the"
        " top, approached from below at 40 degrees (`docs/cycle.md`).",
        "* The cycle: `app.core.cycle.plan_cycle` with `iapf_defaults()`, the fruits in the given"
        " order from the initial preset; fruits still on the tree are obstacles, a picked one"
        " leaves the scene. Citrus 2 is picked second, from the initial preset.",
        f"* `{FIGURES[0]}`: the PSE tree, the arm at the start and at the three picking"
        " configurations, the tool paths of the nine motions, and the joint angles over the"
        " cycle.",
        f"* `{FIGURES[1]}`: Figure 16, citrus 2's joint trajectories per iteration in (a)"
        " picking, (b) releasing, (c) initialization.",
        f"* Run time: median of {cycle_run.timed_runs} runs after a warm-up, wall time of `plan`"
        " (field loop, exact finish and coal validation) for each motion.",
        "",
        *rows,
        "",
        f"Citrus 2 in all: ours {cycle_run.fruit_time_ms:.2f} ms of planning (plus"
        f" {cycle_run.citrus.ik_time_ms:.2f} ms of IK); the paper {PAPER_SINGLE_CITRUS_S:.2f} s."
        f" The whole three-fruit cycle (IK, nine plans, validation): median"
        f" {cycle_run.cycle_wall_ms:.1f} ms, p90 {cycle_run.cycle_wall_p90_ms:.1f} ms.",
        "",
        "Every fruit of the run shown in the figures (iterations / planning ms):",
        "",
        *every,
        "",
    ]
