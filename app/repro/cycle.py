"""Section 4.5, Figures 14-16 and Table 8: the picking cycle on a PSE citrus tree.

The paper plans the three motions of picking "citrus 2", the middle one of three oranges on
the top of its tree, on a PSE model (spheres for the canopy not being picked, segments for the
branches around the fruits) that it does not publish. The tree here is ours,
``examples/citrus_tree_cycle.json`` (``docs/cycle.md`` describes it), and the cycle is the
service's own ``app.core.cycle.plan_cycle`` with ``iapf_defaults()`` (the request has no
``planner`` block), parsed and planned as the service does (``app.api.convert``): the three fruits in the
given order, so citrus 2 is picked from the initial preset after citrus 1, as in the paper's
Figure 4, in the paper's three-motion cycle (``mode: "paper"``; the service's default goes from
one fruit's release straight to the next fruit, docs/cycle.md). The field alone (no RRT fallback), as in the paper. Nothing is tuned here.

Run times are milliseconds of wall time on the machine that runs the reproduction (median of
the timed runs after a warm-up); joint errors are degrees where the field stopped (the paper's
Table 8 quantity) and after the certified exact finish.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from app.api.convert import load_cycle_request, plan_cycle_request, scene
from app.core.collision.scene import Scene
from app.core.cycle import CycleResult, MotionKind
from app.core.model.robot import RobotModel
from app.models.cycle import CycleRequest
from app.plot import plot_cycle
from app.repro.ec63m import PaperRow, run_record, spread
from app.repro.plotting import new_figure, save
from app.repro.world import arm_robot, describe, robot_world, robot_world_without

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
    """The cycle on the example tree: one result for the figures, timed runs' spreads."""

    request: CycleRequest
    """The example's request, as the service parses it."""
    tree: Scene
    """Its tree, the scene every motion starts from (before the fruits are added)."""
    result: CycleResult
    """The first run after the warm-up (every run is the same plan: the cycle is deterministic)."""
    motion_time_ms: dict
    """Citrus 2's motions: spread (``ec63m.spread``) of ``planning_time_ms`` by ``MotionKind``."""
    fruit_time_ms: dict
    """Citrus 2: spread of the three motions' planning time summed."""
    cycle_wall_ms: dict
    """Spread of the wall time of the whole three-fruit ``plan_cycle`` (IK, plans, approach
    lines, timing of every motion)."""
    timed_runs: int

    @property
    def citrus(self):
        return self.result.fruit(CITRUS)


def field_alone(request: CycleRequest) -> CycleRequest:
    """``request`` planned as the paper does: its three motions per fruit (``mode: "paper"``:
    releasing to the release preset, initialization to the initial preset every time) and the
    field alone (no RRT fallback: the paper's planner has none), ``iapf_defaults()``
    otherwise."""
    return request.model_copy(update={"mode": "paper", "planner": request.planner.model_copy(
        update={"fallback": False})})


def run(repeats: int = 5, robot: RobotModel | None = None) -> CycleRun:
    """Plan the example's cycle: one warm-up, ``repeats`` timed runs."""
    robot = robot or arm_robot("cycle")
    request = field_alone(load_cycle_request(EXAMPLE))  # no planner block: iapf_defaults()
    plan_cycle_request(robot, request)  # warm-up: compilation, caches
    results = [plan_cycle_request(robot, request) for _ in range(max(repeats, 1))]
    first = results[0]
    times = {}
    for kind in _KINDS:
        if first.fruit(CITRUS).motion(kind) is not None:
            times[kind] = spread(r.fruit(CITRUS).motion(kind).metrics.planning_time_ms
                                 for r in results if r.fruit(CITRUS).motion(kind) is not None)
    return CycleRun(
        request=request,
        tree=scene(request.scene),
        result=first,
        motion_time_ms=times,
        fruit_time_ms=spread(r.fruit(CITRUS).planning_time_ms for r in results),
        cycle_wall_ms=spread(r.wall_time_ms for r in results),
        timed_runs=len(results),
    )


def _shape(res) -> dict:
    """What Figure 16's curves show, in numbers: how far the iterates leave the straight
    joint-space line from start to goal (rad), and over which iterates any repulsion acted."""
    q = res.trace["iterates"]
    a, b = q[0], q[-1]
    chord = b - a
    t = np.clip((q - a) @ chord / max(chord @ chord, 1e-300), 0.0, 1.0)
    off = np.linalg.norm(q - (a + t[:, None] * chord), axis=1)
    pushed = np.flatnonzero(np.nan_to_num(res.trace["repulsion"]) > 0.0)
    return {
        "max_off_line_rad": float(off.max()),
        "repulsion_iterates": int(len(pushed)),
        "repulsion_span": [int(pushed[0]), int(pushed[-1])] if len(pushed) else None,
    }


def record(cycle_run: CycleRun) -> dict:
    """``results.json``'s ``table8``: citrus 2's three motions beside the paper's rows, every
    fruit's iterations, and the executed motion times (the nearest we have to Figure 17)."""
    res = cycle_run.result
    citrus = cycle_run.citrus
    rows = {}
    for kind in _KINDS:
        p = PAPER_TABLE8[kind]
        m = citrus.motion(kind)
        rows[kind.value] = {
            "paper": {"iterations": p.iterations, "runtime_s": p.runtime_s,
                      "joint_error_deg": list(p.joint_error_deg),
                      "total_error_deg": p.total_error_deg},
            "ours": None if m is None else {
                **run_record(m.result),
                "time_ms": cycle_run.motion_time_ms[kind],
                "motion_duration_s": m.duration_s,
                "path_length_rad": m.metrics.path_length_rad,
                **_shape(m.result),
            },
        }
    fruits = []
    for f in res.fruits:
        fruits.append({
            "citrus": f.index + 1,
            "status": f.status.value,
            "reason": f.reason,
            "iterations": {k.value: (None if f.motion(k) is None else f.motion(k).metrics.iterations)
                           for k in _KINDS},
            "planners": {k.value: (None if f.motion(k) is None else f.motion(k).result.planner)
                         for k in _KINDS},
            "motion_time_s": f.motion_time_s,
            "ik_time_ms": f.ik_time_ms,
            "planning_time_ms": f.planning_time_ms,
        })
    tree = cycle_run.tree
    return {
        "tree": {"file": "examples/citrus_tree_cycle.json", "spheres": tree.n_spheres,
                 "segments": tree.n_segments},
        "robot_world": robot_world("cycle"), "robot_world_without": robot_world_without("cycle"),
        "citrus": CITRUS + 1,
        "rows": rows,
        "citrus_planning_ms": cycle_run.fruit_time_ms,
        "citrus_ik_ms": citrus.ik_time_ms,
        "citrus_motion_time_s": citrus.motion_time_s,
        "paper_single_citrus_s": PAPER_SINGLE_CITRUS_S,
        "cycle_wall_ms": cycle_run.cycle_wall_ms,
        "cycle_motion_time_s": res.motion_time_s,
        "fruits": fruits,
        "timed_runs": cycle_run.timed_runs,
    }


def figure16(out_dir: Path, cycle_run: CycleRun, robot: RobotModel | None = None) -> Path:
    """Figure 16: citrus 2's joint trajectories (deg) per iteration, (a) picking, (b)
    releasing, (c) initialization; each motion's goal dotted."""
    robot = robot or arm_robot("cycle")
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
                 " IAPF service defaults, the field alone)")
    return save(fig, out_dir / FIGURES[1])


def figure15(out_dir: Path, cycle_run: CycleRun, robot: RobotModel | None = None) -> Path:
    """Our PSE tree with the whole cycle (the analogue of Figures 14b/15f and 16's scene)."""
    robot = robot or arm_robot("cycle")
    return plot_cycle(
        robot, cycle_run.tree, cycle_run.result, out_dir / FIGURES[0],
        title=("Figures 14-15 (ours): PSE tree, the arm at start and at the three picking"
               " configurations, tool paths of the nine motions"),
    )


def write(out_dir: Path, cycle_run: CycleRun) -> list[Path]:
    """``FIGURES`` into ``out_dir``."""
    robot = arm_robot("cycle")
    return [figure15(out_dir, cycle_run, robot), figure16(out_dir, cycle_run, robot)]


def _errors(values) -> str:
    return "[" + ", ".join(f"{v:+.2f}" for v in values) + "]"


def table8_rows(rec: dict, *, timings: bool = True) -> list[str]:
    """Table 8 beside ours as Markdown rows, from ``record``'s output; ``timings=False``
    leaves the run-time column out (the rows ``docs/reproduction.md`` checks)."""
    time_col = " run time |" if timings else ""
    rows = [
        "| process | source | outcome | planner | iterations |" + time_col +
        " joint error where the field stopped (deg) | total (deg) | after exact finish (deg)"
        " | min clearance (mm) |",
        "|---|---|---|---|---|" + ("---|" if timings else "") + "---|---|---|---|",
    ]
    for kind, row in rec["rows"].items():
        p, m = row["paper"], row["ours"]
        pt = f" {p['runtime_s']:.2f} s |" if timings else ""
        rows.append(f"| {kind} | paper | reached | IAPF | {p['iterations']} |{pt}"
                    f" {_errors(p['joint_error_deg'])} | {p['total_error_deg']:.2f} | - | - |")
        if m is None:
            rows.append(f"| {kind} | ours | not planned | - | - |" + (" - |" if timings else "")
                        + " - | - | - | - |")
            continue
        outcome = m["status"] + (f" ({m['reason']})" if m["reason"] else "")
        mt = f" {m['time_ms']['median']:.2f} ms |" if timings else ""
        rows.append(
            f"| {kind} | ours | {outcome} | {m['planner']} | {m['iterations']} |{mt}"
            f" {_errors(m['field_joint_error_deg'])} | {m['field_total_error_deg']:.2f} |"
            f" {m['total_error_deg']:.2f} | {m['min_clearance_mm']:.1f} |"
        )
    return rows


def fruit_rows(rec: dict) -> list[str]:
    """Every fruit's outcome and iterations (no timings), Markdown rows."""
    rows = ["| fruit | outcome | picking | releasing | initialization | planners |",
            "|---|---|---|---|---|---|"]
    for f in rec["fruits"]:
        it = [("-" if v is None else str(v)) for v in f["iterations"].values()]
        planners = sorted({p for p in f["planners"].values() if p})
        outcome = f["status"] + (f" ({f['reason']})" if f["reason"] else "")
        rows.append(f"| citrus {f['citrus']} | {outcome} | {' | '.join(it)} | {', '.join(planners)} |")
    return rows


def render(rec: dict) -> list[str]:
    """The report's section 4.5 as Markdown lines, from ``record``'s output."""
    t = rec["tree"]
    w = rec["cycle_wall_ms"]
    c = rec["citrus_planning_ms"]
    return [
        "## Section 4.5: the picking cycle on a PSE tree (Figures 14-16, Table 8)",
        "",
        "* The tree is ours: the paper's PSE model of its target tree is not published."
        f" `{t['file']}`: {t['spheres']} canopy spheres, {t['segments']} branch segments"
        " (5-15 mm), three fruits of 40 mm radius near the top, approached from below at 40"
        " degrees (`docs/cycle.md`).",
        "* The cycle: `app.core.cycle.plan_cycle` with `iapf_defaults()` and the field alone"
        " (no RRT fallback), the fruits in the given order from the initial preset; fruits"
        " still on the tree are obstacles, a picked one leaves the scene. Citrus 2 is picked"
        " second, from the initial preset. The picking motion ends at the pre-grasp pose; the"
        " straight approach into the fruit and the retreat are separate lines, not planned by"
        f" the field. Collision model: {describe(rec)}.",
        f"* `{FIGURES[0]}`: the PSE tree, the arm at the start and at the three picking"
        " configurations, the tool paths of the nine motions, and the joint angles over the"
        " cycle.",
        f"* `{FIGURES[1]}`: Figure 16, citrus 2's joint trajectories per iteration in (a)"
        " picking, (b) releasing, (c) initialization.",
        f"* Run time: median of {rec['timed_runs']} runs after a warm-up, wall time of `plan`"
        " (field loop, exact finish and coal validation) for each motion.",
        "",
        *table8_rows(rec),
        "",
        f"Citrus 2 in all: ours {c['median']:.2f} ms of planning (min {c['min']:.2f}, max"
        f" {c['max']:.2f}; plus {rec['citrus_ik_ms']:.2f} ms of IK and approach line); the paper"
        f" {rec['paper_single_citrus_s']:.2f} s. Its executed motion (three timed motions,"
        f" approach and retreat) lasts {rec['citrus_motion_time_s']:.2f} s. The whole"
        f" three-fruit cycle (IK, nine plans, validation, timing): median {w['median']:.1f} ms"
        f" (min {w['min']:.1f}, max {w['max']:.1f}) for {rec['cycle_motion_time_s']:.2f} s of"
        " arm motion.",
        "",
        "Every fruit of the run shown in the figures (iterations):",
        "",
        *fruit_rows(rec),
        "",
    ]
