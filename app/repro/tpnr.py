"""Section 4.2, Figures 9-10: target not reachable (TPNR), Table 4.

Start (10, 10), goal (0, 0), obstacles at (2, 4), (5, 7), (2, 2), d_0 = 2, Table 3's fields, the
field alone. The paper: APF, pushed back by an obstacle near the goal, oscillates and never
arrives; IAPF arrives near iteration 20.

The headline (``CASE``) makes the paper's premise hold: discs of ``plane.TPNR_RADIUS`` = 1 put
the goal 1.83 from O3's surface, inside its influence, and APF's field then has its minimum
short of the goal. Our loop calls that a stall and ends ``not_reached (local_minimum)``: in a
loop with a stall test, TPNR shows as a stop short of the goal, not as an endless oscillation.
``VARIANT`` is the earlier case (radius 0.5, goal outside every influence, APF arrives);
``radius_sweep`` and ``threshold_sweep`` show how the outcome depends on the obstacle size the
paper does not print and on Table 3's d_0 = 5 against Tables 4-5's d_0 = 2.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from app.core.planning import fields
from app.core.settings import Method
import numpy as np

from app.repro.plane import (
    PLANE_LOWER,
    PLANE_UPPER,
    TPNR,
    TPNR_VARIANT,
    PlaneCase,
    PlaneRun,
    RunSummary,
    run_both,
    table3_fields,
)
from app.repro.plotting import plot_plane_curves, plot_plane_paths

CASE = TPNR
VARIANT = TPNR_VARIANT

SWEEP_RADII = (1e-6, 0.25, 0.5, 0.75, 0.9, 1.0, 1.25)
"""Obstacle radii (plane units) of the radius table; 1e-6 stands for point obstacles."""

SWEEP_D0 = (2.0, 5.0)
"""Tables 4-5's influence threshold and Table 3's (plane units)."""


def run() -> dict[Method, PlaneRun]:
    """APF and IAPF on the headline case."""
    return run_both(CASE)


def run_variant() -> dict[Method, PlaneRun]:
    """APF and IAPF on the documented variant (radius 0.5)."""
    return run_both(VARIANT)


def _row(case: PlaneCase) -> dict:
    runs = run_both(case)
    return {
        "radius": case.radius,
        "d_0": case.d_0,
        "goal_obstacle_distance": case.goal_obstacle_distance,
        "goal_inside_influence": case.goal_obstacle_distance < case.d_0,
        "apf": RunSummary.of(runs[Method.APF]).record(),
        "iapf": RunSummary.of(runs[Method.IAPF]).record(),
    }


def radius_sweep(radii=SWEEP_RADII) -> list[dict]:
    """One row per radius (d_0 = 2, everything else unchanged): the goal's distance to the
    nearest surface and both planners' summaries (``RunSummary.record``)."""
    return [_row(replace(CASE, radius=float(r))) for r in radii]


def threshold_sweep(d0s=SWEEP_D0, radii=(VARIANT.radius, CASE.radius)) -> list[dict]:
    """Rows for each ``d_0`` and radius: Table 3's d_0 = 5 beside Tables 4-5's d_0 = 2."""
    return [_row(replace(CASE, radius=float(r), d_0=float(d))) for d in d0s for r in radii]


def forces_at_goal(case: PlaneCase = CASE) -> dict:
    """|F_a| and |F_r| of both fields at the goal itself (field units): why neither field has
    its minimum there when the goal is inside an influence. The attraction is evaluated at
    1e-9 from the goal, where its direction is still defined."""
    apf, iapf = table3_fields(case.d_0)
    d_r = case.goal_obstacle_distance
    return {
        "goal_obstacle_distance": d_r,
        "apf": {"attraction": fields.apf_attractive_force(1e-9, apf.k_a),
                "repulsion": fields.apf_repulsive_force(d_r, apf.k_r, apf.d_0)},
        "iapf": {"attraction": fields.iapf_attractive_force(1e-9, iapf.k_a, iapf.u_a_max,
                                                            iapf.k_a1, iapf.k_a2, iapf.goal_blend),
                 "repulsion": fields.iapf_repulsive_force(d_r, iapf.u_r_max, iapf.k_r1,
                                                          iapf.k_r2, iapf.d_0),
                 "attraction_peak_at": iapf.k_a2 / iapf.k_a1,
                 "attraction_peak": float(fields.iapf_attractive_force(
                     iapf.k_a2 / iapf.k_a1, iapf.k_a, iapf.u_a_max, iapf.k_a1, iapf.k_a2,
                     iapf.goal_blend))},
    }


def iterates_on_limits(run: PlaneRun) -> int:
    """How many iterates sit on the point's joint limits (the loop clamps a step there)."""
    p = run.points
    on = np.isclose(p, PLANE_LOWER, atol=1e-9) | np.isclose(p, PLANE_UPPER, atol=1e-9)
    return int(np.any(on, axis=1).sum())


def record(runs, variant, sweep, thresholds) -> dict:
    """``results.json``'s ``tpnr``: the headline's two runs, its geometry, the variant and the
    sweeps."""
    return {
        "case": CASE.name,
        "obstacles": [list(c) for c in CASE.obstacles],
        "radius": CASE.radius,
        "d_0": CASE.d_0,
        "goal_obstacle_distance": CASE.goal_obstacle_distance,
        "apf": RunSummary.of(runs[Method.APF]).record(),
        "iapf": RunSummary.of(runs[Method.IAPF]).record(),
        "forces_at_goal": forces_at_goal(CASE),
        "iterates_on_limits": {m.name.lower(): iterates_on_limits(runs[m]) for m in runs},
        "variant": {
            "case": VARIANT.name,
            "radius": VARIANT.radius,
            "d_0": VARIANT.d_0,
            "goal_obstacle_distance": VARIANT.goal_obstacle_distance,
            "apf": RunSummary.of(variant[Method.APF]).record(),
            "iapf": RunSummary.of(variant[Method.IAPF]).record(),
        },
        "radius_sweep": sweep,
        "threshold_sweep": thresholds,
    }


def write(out_dir: Path, runs: dict[Method, PlaneRun]) -> list[Path]:
    """Figures 9 (paths) and 10 (curves) of the headline case into ``out_dir``."""
    title = (f"TPNR, Table 4: obstacles {list(CASE.obstacles)}, radius {CASE.radius:g},"
             f" d_0 = {CASE.d_0:g}, goal {CASE.goal_obstacle_distance:.2f} from O3")
    return [
        plot_plane_paths(CASE, runs, out_dir / "fig09_tpnr_paths.png", "Figure 9: " + title),
        plot_plane_curves(CASE, runs, out_dir / "fig10_tpnr_curves.png", "Figure 10: " + title),
    ]


__all__ = ["CASE", "VARIANT", "forces_at_goal", "radius_sweep", "record", "run", "run_variant",
           "threshold_sweep", "write"]
