"""What each part of IAPF buys: the field alone over many seeded scenes, one part taken out at a time.

Two families of scenes, each planned by every variant with the RRT fallback off:

* **arm**: ``random_canopy(seed, n_spheres=40, n_segments=12)`` for seeds 0..n-1, issue 8's
  hard canopies (``bench/bench_hard.py``): 40 foliage spheres, 12 thin branches, the straight
  joint-space line from start to goal blocked. Settings: the service's defaults.
* **plane**: ``plane_scene(seed)`` for seeds 0..n-1, random discs on the paper's 10 x 10
  square, the start-goal segment blocked. Settings: Table 3's fields, d_0 = 2, ``plane_loop``.

Variants (``VARIANTS``):

* ``iapf``: IAPF as it stands;
* ``iapf_no_sigmoid``: U_a,max = 0, the attraction is ``k_a d`` alone (the sigmoid term gone);
* ``iapf_no_escape``: no temporary force F_t;
* ``iapf_cartesian``: the attraction at the frame origins and the tool through J^T with IAPF's
  sigmoid magnitude of each point's distance (metres) instead of on the joint error
  (``IAPFFieldSettings.cartesian_attraction``); IAPF's repulsion, F_t and step cap unchanged.
  On the plane it is identical to ``iapf`` (the point's joints are its coordinates, J = I);
* ``apf``: classic APF, the baseline;
* ``apf_escape``: APF with IAPF's F_t, the nearest to ``iapf_cartesian`` that settings allow
  (Cartesian attraction, but APF's magnitude and APF's repulsion).

Per variant: successes, iterations (median over every scene, and over the scenes it reached),
path length of the reached paths, time per iteration (loop time over iterations, microseconds),
scenes where F_t fired, and where the failures stopped (median joint error, rad on the arm and
plane units on the plane). ``shared`` compares each variant with ``iapf`` on the scenes both reached.
"""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from app.core.collision.scene import Scene
from app.core.planning.planner import plan
from app.core.result import PlanResult
from app.core.scenarios import Scenario, paper_table6, random_canopy
from app.core.settings import Method, PlannerSettings, with_overrides
from app.repro.ec63m import run_record, settings_for
from app.repro.plane import plane_robot, plane_settings
from app.repro.plotting import new_figure, save
from app.repro.world import arm_robot, robot_world, robot_world_without

SCENES = 50
"""Scenes per family (seeds 0..SCENES-1)."""
ARM_CANOPY = {"n_spheres": 40, "n_segments": 12}
"""Issue 8's hard canopies (``bench/bench_hard.py``)."""

VARIANTS = ("iapf", "iapf_no_sigmoid", "iapf_no_escape", "iapf_cartesian", "apf", "apf_escape")
NOT_RUN: dict[str, str] = {}
PLANE_SAME_AS = {"iapf_cartesian": "iapf"}
"""On the plane the point's joints are its coordinates (J = I): frame-origin attraction is the
joint-space attraction, so that variant is ``iapf`` itself."""

ESCAPE_FIGURE = "fig13b_arm_escape.png"


def variant_settings(name: str, base_iapf: PlannerSettings, base_apf: PlannerSettings):
    """The settings of variant ``name`` from the two planners' bases (fallback off)."""
    if name == "iapf":
        return base_iapf
    if name == "iapf_no_sigmoid":
        return with_overrides(base_iapf, iapf={"u_a_max": 0.0})
    if name == "iapf_no_escape":
        return with_overrides(base_iapf, loop={"escape": False})
    if name == "iapf_cartesian":
        return with_overrides(base_iapf, iapf={"cartesian_attraction": True})
    if name == "apf":
        return base_apf
    if name == "apf_escape":
        return with_overrides(base_apf, loop={"escape": True})
    raise KeyError(name)


# -- the plane scenes ----------------------------------------------------------------------------

PLANE_DISCS = (3, 7)
"""Discs per plane scene: uniform integer in [3, 7)."""
PLANE_RADII = (0.3, 1.0)
"""Disc radii, plane units."""
PLANE_MIN_SEPARATION = 6.0
"""Least start-goal distance, plane units (the paper's is 14.1)."""
PLANE_CLEARANCE = 0.1
"""Least clearance of start and goal to every disc's surface, plane units."""


@dataclass(frozen=True)
class PlaneScene:
    """One random plane problem: disc centres and radii, start and goal (plane units)."""

    seed: int
    centres: np.ndarray
    radii: np.ndarray
    start: np.ndarray
    goal: np.ndarray

    def scene(self) -> Scene:
        return Scene.from_primitives(
            spheres=[[x, y, 0.0, r] for (x, y), r in zip(self.centres, self.radii)])


def _segment_hits(a, b, centres, radii) -> bool:
    ab = b - a
    t = np.clip(((centres - a) @ ab) / (ab @ ab), 0.0, 1.0)
    closest = a + t[:, None] * ab
    return bool(np.any(np.linalg.norm(centres - closest, axis=1) < radii))


def plane_scene(seed: int, max_draws: int = 100_000) -> PlaneScene:
    """A seeded plane problem from ``np.random.default_rng(seed)``: ``PLANE_DISCS`` discs with
    centres uniform in [1, 9]^2 and radii in ``PLANE_RADII``; start and goal uniform in the
    square [0, 10]^2, at least ``PLANE_MIN_SEPARATION`` apart and ``PLANE_CLEARANCE`` clear of
    every disc, kept only when the straight segment between them crosses a disc (so the field
    must go round). Raises ``ValueError`` after ``max_draws`` rejected draws."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(*PLANE_DISCS))
    centres = rng.uniform(1.0, 9.0, (n, 2))
    radii = rng.uniform(*PLANE_RADII, n)
    for _ in range(max_draws):
        s, g = rng.uniform(0.0, 10.0, 2), rng.uniform(0.0, 10.0, 2)
        if np.linalg.norm(s - g) < PLANE_MIN_SEPARATION:
            continue
        if min((np.linalg.norm(centres - p, axis=1) - radii).min() for p in (s, g)) < PLANE_CLEARANCE:
            continue
        if _segment_hits(s, g, centres, radii):
            return PlaneScene(seed, centres, radii, s, g)
    raise ValueError(f"plane_scene({seed}): no blocked start/goal pair in {max_draws} draws")


# -- running ---------------------------------------------------------------------------------------


def _outcome(res: PlanResult) -> dict:
    m = res.metrics
    return {
        "reached": res.reached,
        "reason": res.reason.value if res.reason else None,
        "planner": res.planner,
        "iterations": m.iterations,
        "escapes": m.lmt_escapes,
        "path_length": m.path_length_rad if res.reached else None,
        "per_iteration_us": 1e3 * m.loop_time_ms / max(m.iterations, 1),
        "field_error": math.radians(m.field_total_error_deg),
    }


def _median(values):
    v = [x for x in values if x is not None]
    return statistics.median(v) if v else None


def summarise(per_scene: dict[str, list[dict]], units: str) -> dict:
    """Figures per variant from the per-scene outcomes (``_outcome``), and each variant
    against ``iapf`` on the scenes both reached."""
    out = {}
    ref = per_scene["iapf"]
    for name, rows in per_scene.items():
        reached = [r for r in rows if r["reached"]]
        both = [(a, b) for a, b in zip(ref, rows) if a["reached"] and b["reached"]]
        out[name] = {
            "success": len(reached),
            "scenes": len(rows),
            "iterations_median": _median(r["iterations"] for r in rows),
            "iterations_median_reached": _median(r["iterations"] for r in reached),
            "path_length_median": _median(r["path_length"] for r in reached),
            "path_length_units": units,
            "per_iteration_us_median": _median(r["per_iteration_us"] for r in rows),
            "escape_scenes": sum(r["escapes"] > 0 for r in rows),
            "failed_error_median": _median(r["field_error"] for r in rows if not r["reached"]),
            "planners": sorted({r["planner"] for r in rows}),
            "shared": {
                "scenes": len(both),
                "iterations_ratio_median": _median(b["iterations"] / a["iterations"] for a, b in both),
                "path_length_ratio_median": _median(b["path_length"] / a["path_length"]
                                                    for a, b in both if a["path_length"]),
            },
        }
    return out


@lru_cache(maxsize=4)
def arm_scenes(n: int = SCENES) -> tuple[Scenario, ...]:
    """Issue 8's hard canopies, seeds 0..n-1 (built once per process)."""
    return tuple(random_canopy(seed, **ARM_CANOPY) for seed in range(n))


def run_arm(n: int = SCENES) -> dict:
    """Every arm variant on ``arm_scenes(n)``: per-scene outcomes and the summary."""
    robot = arm_robot("canopies")
    base_i, base_a = settings_for(Method.IAPF), settings_for(Method.APF)
    scenes = arm_scenes(n)
    per_scene = {}
    for name in VARIANTS:
        if name in NOT_RUN:
            continue
        s = variant_settings(name, base_i, base_a)
        per_scene[name] = [_outcome(plan(robot, sc.scene, sc.start, sc.goal, s)) for sc in scenes]
    return {
        "family": "random_canopy(seed, n_spheres=40, n_segments=12)",
        "seeds": list(range(n)),
        "robot_world": robot_world("canopies"), "robot_world_without": robot_world_without("canopies"),
        "summary": summarise(per_scene, "rad"),
        "not_run": dict(NOT_RUN),
        "per_scene": per_scene,
    }


def run_plane(n: int = SCENES) -> dict:
    """Every plane variant on ``plane_scene(seed)`` for seeds 0..n-1."""
    robot = plane_robot()
    base_i, base_a = plane_settings(Method.IAPF), plane_settings(Method.APF)
    per_scene = {}
    problems = [plane_scene(seed) for seed in range(n)]
    for name in VARIANTS:
        if name in NOT_RUN or name in PLANE_SAME_AS:
            continue
        s = variant_settings(name, base_i, base_a)
        per_scene[name] = [_outcome(plan(robot, p.scene(), p.start, p.goal, s)) for p in problems]
    return {
        "family": "plane_scene(seed): 3-6 discs of radius 0.3-1.0 on [0, 10]^2, segment blocked",
        "seeds": list(range(n)),
        "summary": summarise(per_scene, "plane units"),
        "same_as": dict(PLANE_SAME_AS),
        "per_scene": per_scene,
    }


def run_table6() -> dict:
    """Every arm variant on Table 6 itself (``paper_table6``): one outcome per variant."""
    robot = arm_robot("table6")
    base_i, base_a = settings_for(Method.IAPF), settings_for(Method.APF)
    sc = paper_table6()
    return {name: _outcome(plan(robot, sc.scene, sc.start, sc.goal,
                                variant_settings(name, base_i, base_a)))
            for name in VARIANTS if name not in NOT_RUN}


def run(n: int = SCENES) -> dict:
    """``results.json``'s ``many_scenes``: both families and Table 6 under every variant."""
    arm, plane_ = run_arm(n), run_plane(n)
    return {"scenes": {"arm": n, "plane": n}, "arm": arm, "plane": plane_,
            "table6": run_table6()}


# -- the arm case where F_t frees the field (issue 18 item 5) -------------------------------------


def escape_seed(arm: dict) -> int | None:
    """The first arm seed where IAPF reached with F_t and, without it, stopped in a local
    minimum (from ``run_arm``'s per-scene outcomes), or None."""
    full, bare = arm["per_scene"]["iapf"], arm["per_scene"]["iapf_no_escape"]
    for seed, a, b in zip(arm["seeds"], full, bare):
        if a["reached"] and a["escapes"] > 0 and not b["reached"] and b["reason"] == "local_minimum":
            return seed
    return None


@dataclass(frozen=True)
class EscapeCase:
    """IAPF with and without F_t on one canopy, traced (for ``ESCAPE_FIGURE``)."""

    seed: int
    with_escape: PlanResult
    without_escape: PlanResult


def run_escape_case(seed: int) -> EscapeCase:
    """Trace IAPF with and without F_t on ``random_canopy(seed, **ARM_CANOPY)``."""
    robot = arm_robot("escape_case")
    sc = random_canopy(seed, **ARM_CANOPY)  # the same scene as arm_scenes' (seeded), built alone
    s = settings_for(Method.IAPF)
    traced = lambda st: plan(robot, sc.scene, sc.start, sc.goal, st, trace=True)  # noqa: E731
    return EscapeCase(seed, traced(s), traced(with_overrides(s, loop={"escape": False})))


def _escape_spans(res: PlanResult) -> list[list[int]]:
    """[first, last] iterate index of each stretch during which F_t acted."""
    on = np.asarray(res.trace["escape"], dtype=bool)
    spans, start = [], None
    for k, v in enumerate(on):
        if v and start is None:
            start = k
        if not v and start is not None:
            spans.append([start, k - 1])
            start = None
    if start is not None:
        spans.append([start, len(on) - 1])
    return spans


def escape_record(case: EscapeCase) -> dict:
    """``results.json``'s ``escape_case``: both runs, where F_t acted, and the joint error (deg)
    at the first escape's start."""
    spans = _escape_spans(case.with_escape)
    err = np.degrees(case.with_escape.trace["goal_error"])
    return {
        "family": "random_canopy(seed, n_spheres=40, n_segments=12)",
        "seed": case.seed,
        "robot_world": robot_world("escape_case"), "robot_world_without": robot_world_without("escape_case"),
        "with_escape": {**run_record(case.with_escape), "escape_spans": spans},
        "without_escape": run_record(case.without_escape),
        "error_at_first_escape_deg": float(err[spans[0][0]]) if spans else None,
    }


def escape_figure(out_dir: Path, case: EscapeCase) -> Path:
    """Joint error and least link clearance per iterate, IAPF with and without F_t; the
    stretches where F_t acted shaded."""
    fig, axes = new_figure(1, 2, (12.0, 4.5))
    ax_e, ax_c = axes[0]
    # the run without F_t is the first stretch of the other one: drawn on top, dashed, its
    # stop marked, so both stay visible
    for res, label, colour, style in ((case.with_escape, "IAPF (with F_t)", "tab:blue", "-"),
                                      (case.without_escape, "IAPF without F_t", "tab:red", "--")):
        k = np.arange(len(res.trace["iterates"]))
        outcome = "reached" if res.reached else f"not reached ({res.reason.value})"
        err = np.degrees(res.trace["goal_error"])
        clear = 1000.0 * np.nanmin(res.trace["link_clearance"], axis=1)
        ax_e.plot(k, err, style, color=colour, lw=1.6, label=f"{label}: {outcome}")
        ax_c.plot(k, clear, style, color=colour, lw=1.6, label=label)
        if not res.reached:
            ax_e.plot(k[-1], err[-1], "x", color=colour, ms=9, mew=2)
            ax_c.plot(k[-1], clear[-1], "x", color=colour, ms=9, mew=2)
    for a, b in _escape_spans(case.with_escape):
        for ax in (ax_e, ax_c):
            ax.axvspan(a, b, color="tab:blue", alpha=0.12, lw=0)
    ax_e.set_ylabel("joint error (deg)")
    ax_e.set_title("(a) distance to the goal in joint space; shaded: F_t acting", fontsize=10)
    ax_c.set_ylabel("least link clearance (mm)")
    ax_c.set_title("(b) closest link-obstacle distance", fontsize=10)
    for ax in (ax_e, ax_c):
        ax.set_xlabel("iterate")
        ax.grid(True, lw=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"EC63 on random_canopy({case.seed}, 40 spheres, 12 branches): the field stalls,"
                 " F_t frees it (service defaults, the field alone)")
    return save(fig, out_dir / ESCAPE_FIGURE)


__all__ = ["ESCAPE_FIGURE", "SCENES", "VARIANTS", "EscapeCase", "PlaneScene", "arm_scenes",
           "escape_figure", "escape_record", "escape_seed", "plane_scene", "run", "run_arm",
           "run_escape_case", "run_plane", "summarise", "variant_settings"]
