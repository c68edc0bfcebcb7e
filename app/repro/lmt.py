"""Section 4.3, Figures 11-12: local minimum trap (LMT), Table 5.

Start (10, 10), goal (0, 0), one obstacle at (5, 5) on the start-goal line, d_0 = 2, Table 3's
fields, obstacle disc of ``plane.OBSTACLE_RADIUS``. On the diagonal attraction and repulsion
are collinear, so classic APF comes to rest in front of the obstacle; IAPF's loop detects the
stall and adds the temporary force F_t (|F_t| = |F_a|, perpendicular to F_a). The paper: APF
stays trapped, IAPF arrives near iteration 22. The field alone, as every plane run.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from app.core.settings import Method
from app.repro.plane import LMT, PlaneRun, RunSummary, run_both
from app.repro.plotting import plot_plane_curves, plot_plane_paths

CASE = LMT


def run() -> dict[Method, PlaneRun]:
    """APF and IAPF on Table 5 with the chosen obstacle radius."""
    return run_both(CASE)


def record(runs: dict[Method, PlaneRun], table3_d0: float = 5.0) -> dict:
    """``results.json``'s ``lmt``: both runs, and both again with Table 3's d_0 = 5."""
    t3 = run_both(replace(CASE, d_0=table3_d0))
    return {
        "case": CASE.name,
        "obstacles": [list(c) for c in CASE.obstacles],
        "radius": CASE.radius,
        "d_0": CASE.d_0,
        "apf": RunSummary.of(runs[Method.APF]).record(),
        "iapf": RunSummary.of(runs[Method.IAPF]).record(),
        "table3_d_0": {"d_0": table3_d0,
                       "apf": RunSummary.of(t3[Method.APF]).record(),
                       "iapf": RunSummary.of(t3[Method.IAPF]).record()},
    }


def write(out_dir: Path, runs: dict[Method, PlaneRun]) -> list[Path]:
    """Figures 11 (paths) and 12 (curves) into ``out_dir``."""
    title = f"LMT, Table 5: obstacle {CASE.obstacles[0]}, radius {CASE.radius:g}, d_0 = {CASE.d_0:g}"
    return [
        plot_plane_paths(CASE, runs, out_dir / "fig11_lmt_paths.png", "Figure 11: " + title),
        plot_plane_curves(CASE, runs, out_dir / "fig12_lmt_curves.png", "Figure 12: " + title),
    ]
