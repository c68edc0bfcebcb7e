"""Section 4.2, Figures 9-10: target not reachable (TPNR), Table 4.

Start (10, 10), goal (0, 0), obstacles at (2, 4), (5, 7), (2, 2), d_0 = 2, Table 3's fields,
obstacle discs of ``plane.OBSTACLE_RADIUS``. The paper: APF oscillates near the goal and never
arrives, IAPF arrives near iteration 20. ``radius_sweep`` shows how the outcome depends on the
obstacle size the paper does not print (the goal enters the influence of the obstacle at (2, 2)
once its radius exceeds 2 sqrt(2) - 2 = 0.83).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from app.core.settings import Method
from app.repro.plane import TPNR, PlaneRun, RunSummary, run_both
from app.repro.plotting import plot_plane_curves, plot_plane_paths

CASE = TPNR

SWEEP_RADII = (1e-6, 0.25, 0.5, 0.75, 1.0)
"""Obstacle radii (plane units) of the sensitivity table; 1e-6 stands for point obstacles."""


def run() -> dict[Method, PlaneRun]:
    """APF and IAPF on Table 4 with the chosen obstacle radius."""
    return run_both(CASE)


def radius_sweep(radii=SWEEP_RADII) -> list[tuple[float, RunSummary, RunSummary]]:
    """``(radius, APF summary, IAPF summary)`` for each radius; everything else unchanged."""
    rows = []
    for r in radii:
        runs = run_both(replace(CASE, radius=float(r)))
        rows.append((float(r), RunSummary.of(runs[Method.APF]), RunSummary.of(runs[Method.IAPF])))
    return rows


def write(out_dir: Path, runs: dict[Method, PlaneRun]) -> list[Path]:
    """Figures 9 (paths) and 10 (curves) into ``out_dir``."""
    title = (f"TPNR, Table 4: obstacles {list(CASE.obstacles)}, radius {CASE.radius:g},"
             f" d_0 = {CASE.d_0:g}")
    return [
        plot_plane_paths(CASE, runs, out_dir / "fig09_tpnr_paths.png", "Figure 9: " + title),
        plot_plane_curves(CASE, runs, out_dir / "fig10_tpnr_curves.png", "Figure 10: " + title),
    ]
