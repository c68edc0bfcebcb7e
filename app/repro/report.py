"""``reproduce``: run every experiment of the paper's section 4 and write figures and a report.

The figures are PNGs (matplotlib, Agg canvas); ``report.md`` holds the numbers beside the
paper's, the parameters used and where they come from. ``docs/reproduction.md`` explains the
choices and the differences.
"""

from __future__ import annotations

import os
import platform
from pathlib import Path

import numpy as np

from app.core.settings import Method
from app.repro import cycle as cycle_repro
from app.repro import ec63m, lmt, surfaces, tpnr
from app.repro.plane import (
    D_0,
    OBSTACLE_RADIUS,
    RunSummary,
    plane_loop,
    table3_fields,
)

FIGURES = (
    "fig07_potential_surfaces.png",
    "fig08_force_curves.png",
    "fig09_tpnr_paths.png",
    "fig10_tpnr_curves.png",
    "fig11_lmt_paths.png",
    "fig12_lmt_curves.png",
    "fig13_ec63m.png",
    *cycle_repro.FIGURES,
)
"""Every PNG ``reproduce`` writes, in order."""
REPORT = "report.md"


def reproduce(out_dir: Path | str, *, timing_repeats: int = 5) -> list[Path]:
    """Run sections 4.1-4.5 and write ``FIGURES`` and ``report.md`` into ``out_dir``.

    ``timing_repeats``: timed EC63M runs per planner and timed picking cycles (their median is
    the reported run time).
    Returns the written paths, the figures first and the report last.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = surfaces.write(out)
    tpnr_runs = tpnr.run()
    paths += tpnr.write(out, tpnr_runs)
    lmt_runs = lmt.run()
    paths += lmt.write(out, lmt_runs)
    arm_runs = ec63m.run_both(timing_repeats)
    paths += ec63m.write(out, arm_runs)
    cycle_run = cycle_repro.run(timing_repeats)
    paths += cycle_repro.write(out, cycle_run)
    text = render(tpnr_runs, tpnr.radius_sweep(), lmt_runs, arm_runs)
    text += "\n" + "\n".join(cycle_repro.render(cycle_run))
    report = out / REPORT
    report.write_text(text, encoding="utf-8")
    return paths + [report]


# -- the report --------------------------------------------------------------------------------


def _num(x: float, digits: int = 3) -> str:
    """``x`` with ``digits`` decimals, or in scientific notation when that would print 0.000."""
    if x != 0 and abs(x) < 10 ** -digits:
        return f"{x:.1e}"
    return f"{x:.{digits}f}"


def _iterate(k: int | None) -> str:
    return "never" if k is None else str(k)


def _outcome(s: RunSummary) -> str:
    return s.status + (f" ({s.reason})" if s.reason else "")


def _machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return (f"{cpu}, {os.cpu_count()} logical CPUs, {platform.system()} {platform.release()},"
            f" Python {platform.python_version()}, numpy {np.__version__}")


def _plane_table(runs, claims: dict[Method, str]) -> list[str]:
    rows = [
        "| planner | outcome | iterations | first iterate within tolerance | final distance to goal"
        " | closest approach to an obstacle surface | F_t escapes | the paper |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for method, run in runs.items():
        s = RunSummary.of(run)
        rows.append(
            f"| {s.method} | {_outcome(s)} | {s.iterations} | {_iterate(s.arrival_iteration)}"
            f" | {_num(s.final_goal_distance)} | {_num(s.min_obstacle_distance)} | {s.escapes}"
            f" | {claims[method]} |"
        )
    return rows


def _sweep_table(rows) -> list[str]:
    out = [
        "| obstacle radius | goal-to-O3-surface distance | APF outcome | APF final distance"
        " | IAPF outcome | IAPF final distance | IAPF first iterate within tolerance |",
        "|---|---|---|---|---|---|---|",
    ]
    o3 = np.asarray(tpnr.CASE.obstacles[2]) - np.asarray(tpnr.CASE.goal)
    for r, a, i in rows:
        gap = float(np.hypot(*o3)) - r
        label = "point (1e-6)" if r < 1e-3 else f"{r:g}"
        out.append(
            f"| {label} | {gap:.2f} ({'inside' if gap <= D_0 else 'outside'} d_0) |"
            f" {_outcome(a)} | {_num(a.final_goal_distance)} |"
            f" {_outcome(i)} | {_num(i.final_goal_distance)} |"
            f" {_iterate(i.arrival_iteration)} |"
        )
    return out


def _arm_table(runs) -> list[str]:
    out = [
        "| planner | source | outcome | iterations | run time | joint error (deg) | total error (deg)"
        " | after exact finish (deg) | min clearance (mm) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for method in (Method.APF, Method.IAPF):
        p = ec63m.PAPER_TABLE7[method]
        arm = runs[method]
        m = arm.result.metrics
        res = arm.result
        outcome = res.status.value + (f" ({res.reason.value})" if res.reason else "")
        err = ", ".join(f"{e:+.2f}" for e in m.field_joint_error_deg)
        out.append(
            f"| {method.name} | paper | reached | {p.iterations} | {p.runtime_s:.2f} s |"
            f" [{', '.join(f'{e:+.2f}' for e in p.joint_error_deg)}] | {p.total_error_deg:.2f} | - | - |"
        )
        out.append(
            f"| {method.name} | ours | {outcome} | {m.iterations} |"
            f" {arm.planning_time_ms:.1f} ms (loop {arm.loop_time_ms:.1f} ms) | [{err}] |"
            f" {m.field_total_error_deg:.2f} | {m.total_error_deg:.2f} | {m.min_clearance_m * 1000:.1f} |"
        )
    return out


def render(tpnr_runs, sweep, lmt_runs, arm_runs) -> str:
    """The Markdown report from the runs' results."""
    apf, iapf = table3_fields(D_0)
    lp = plane_loop(Method.IAPF)
    ratio = ec63m.iteration_ratio(arm_runs)
    t_apf = arm_runs[Method.APF].planning_time_ms
    t_iapf = arm_runs[Method.IAPF].planning_time_ms
    lines = [
        "# Reproduction of Tang et al. 2021, section 4",
        "",
        "Generated by `citrus-planner reproduce` (`app.repro.reproduce`). Every number below comes",
        "from the service's own field functions and planning loop. Choices and differences are",
        "explained in `docs/reproduction.md`.",
        "",
        f"Machine: {_machine()}. The paper: Intel i7-9700F, 16 GB, Python 3 on Windows 10.",
        "",
        "## Parameters of the plane experiments (sections 4.2-4.3)",
        "",
        f"* Fields (Table 3, d_0 = {D_0:g} from Tables 4-5): APF k_a = {apf.k_a:g}, k_r = {apf.k_r:g};"
        f" IAPF k_a = {iapf.k_a:g}, U_a,max = {iapf.u_a_max:g}, k_a1 = {iapf.k_a1:g},"
        f" k_a2 = {iapf.k_a2:g}, U_r,max = {iapf.u_r_max:g}, k_r1 = {iapf.k_r1:g},"
        f" k_r2 = {iapf.k_r2:g} (k_r3 = {iapf.k_r3:.2f}), goal blend {iapf.goal_blend:g}.",
        f"* Obstacles: discs of radius {OBSTACLE_RADIUS:g} (our choice; the paper prints centres only);"
        " d_r is measured from the disc's surface.",
        f"* Loop (the same for both; only APF has no temporary force): eta = {lp.eta:g},"
        f" max step = {lp.max_step:g}, goal tolerance = {lp.goal_tolerance:g},"
        f" safety margin = {lp.safety_margin:g}, max iterations = {lp.max_iterations},"
        f" stall window = {lp.stall_window}, stall progress = {lp.stall_progress:g},"
        f" F_t over {lp.escape_distance:g} units of motion (at most {lp.escape_iterations}"
        f" iterations) with |F_t| = {lp.escape_gain:g} |F_a|,"
        f" at most {lp.max_escapes} escapes, seed {lp.seed}.",
        "",
        "## Section 4.1: field surfaces and force curves (Figures 7-8)",
        "",
        "* `fig07_potential_surfaces.png`: attractive, repulsive, resultant potential of APF (top,"
        f" repulsion clipped at {surfaces.DISPLAY_CAP:g} for display) and IAPF (bottom); Table 3,"
        " point obstacle at (3, 3), d_0 = 5.",
        "* `fig08_force_curves.png`: |F| against distance for the four force models.",
        "",
        "## Section 4.2: TPNR (Table 4; Figures 9-10)",
        "",
        "* `fig09_tpnr_paths.png`, `fig10_tpnr_curves.png`.",
        "",
        *_plane_table(tpnr_runs, {
            Method.APF: "oscillates, never arrives",
            Method.IAPF: "arrives near iteration 20",
        }),
        "",
        "How the obstacle size the paper leaves out decides the TPNR picture (everything else"
        " unchanged):",
        "",
        *_sweep_table(sweep),
        "",
        "## Section 4.3: LMT (Table 5; Figures 11-12)",
        "",
        "* `fig11_lmt_paths.png`, `fig12_lmt_curves.png`.",
        "",
        *_plane_table(lmt_runs, {
            Method.APF: "stays in the trap",
            Method.IAPF: "arrives near iteration 22",
        }),
        "",
        "## Section 4.4: EC63M (Table 6; Figure 13 and Table 7)",
        "",
        "* `fig13_ec63m.png`: joint trajectories and per-capsule clearance of APF and IAPF.",
        "* Settings: the service's `apf_defaults()` and `iapf_defaults()` at the time of the run;"
        " scenario `paper_table6()`.",
        f"* Run time: median of {arm_runs[Method.APF].timed_runs} runs after a warm-up, wall time"
        " of `plan` (field loop, exact finish and coal validation).",
        "* Joint error: where the field stopped (the paper's Table 7 quantity); after the"
        " certified exact finish the returned path ends on the goal.",
        "",
        *_arm_table(arm_runs),
        "",
        f"Iterations IAPF / APF: ours {arm_runs[Method.IAPF].iteration_count} /"
        f" {arm_runs[Method.APF].iteration_count} = {ratio:.0%}; the paper 238 / 549 ="
        f" {ec63m.PAPER_ITERATION_RATIO:.0%}.",
        f"Run time IAPF / APF: ours {t_iapf / t_apf:.0%}; the paper 1.06 / 2.35 = 45%.",
        "",
    ]
    return "\n".join(lines)
