"""The paper's plane experiments (sections 4.2-4.3) on the service's own planning loop.

The moving object is ``point_robot_2d``: a point whose two prismatic joints are its x and y, so
the loop's "joint space" is the plane, IAPF's joint-space attraction is the plane attraction
and classic APF pulls its single tool point. Obstacles are circles on the plane, i.e. spheres
centred at z = 0. All lengths here are the paper's plane units (its 10 x 10 square), all forces
are in the field's own units.

What the paper prints (Tables 3-5) is used as printed. What it leaves out is chosen once here,
the same for APF and IAPF, and documented in ``docs/reproduction.md``:

* ``OBSTACLE_RADIUS``, ``TPNR_RADIUS``: the obstacles' size (Tables 4-5 give centres only).
* ``plane_loop()``: the update law's step and the stop rule, in plane units.

Every plane run is the field alone (``PlannerSettings.fallback = False``): the paper's planners
have no RRT fallback, and a run that the fallback rescued would say ``reached`` for a field
that failed. Each summary names the planner that produced it (``RunSummary.planner``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from functools import lru_cache

import numpy as np

from app.core.planning.planner import plan
from app.core.result import PlanResult
from app.core.model.robot import RobotModel, point_robot_2d
from app.core.collision.scene import Scene
from app.core.settings import (
    APFFieldSettings,
    IAPFFieldSettings,
    LoopSettings,
    Method,
    PlannerSettings,
)

START = (10.0, 10.0)
"""Table 4/5: the start P_i."""
GOAL = (0.0, 0.0)
"""Table 4/5: the goal P_g."""

TABLE4_OBSTACLES = ((2.0, 4.0), (5.0, 7.0), (2.0, 2.0))
"""Table 4 (TPNR): obstacle centres P_o1..P_o3."""
TABLE5_OBSTACLES = ((5.0, 5.0),)
"""Table 5 (LMT): one obstacle centre on the start-goal line."""
D_0 = 2.0
"""Tables 4-5: the repulsive influence threshold d_0 (plane units, from the obstacle's surface)."""

OBSTACLE_RADIUS = 0.5
"""Our choice (plane units) for LMT and for the TPNR variant: discs of radius 0.5.

The paper prints centres only. A disc of diameter 1 (a tenth of the square's side) is visible in
the figures. With it the TPNR goal lies 2.83 - 0.5 = 2.33 from the surface of the obstacle at
(2, 2), outside its d_0 = 2, so Table 4's premise (an obstacle whose influence reaches the goal)
does not hold: that case is kept as ``TPNR_VARIANT``.
"""

TPNR_RADIUS = 1.0
"""Our choice (plane units) for the TPNR headline: discs of radius 1.

Section 4.2's premise is an obstacle "near the target position" whose repulsion holds APF off
the goal. With Table 4's centres and d_0 = 2 the goal enters O3's influence once the radius
exceeds 2 sqrt(2) - 2 = 0.83; radius 1 puts it 1.83 from O3's surface. At 0.9 the goal is
inside too, but APF's equilibrium lies only 0.005 short of it, within the 0.01 stop tolerance,
so the stop rule hides the TPNR; ``tpnr.radius_sweep`` shows every size.
"""

PLANE_LOWER = (-1.0, -1.0)
PLANE_UPPER = (11.0, 11.0)
"""Bounds of the point's two joints: the 10 x 10 square with one unit of room on every side."""


def table3_fields(d_0: float) -> tuple[APFFieldSettings, IAPFFieldSettings]:
    """Table 3's field coefficients with the influence threshold ``d_0`` (plane units).

    APF: k_a = 1, k_r = 1. IAPF: k_a = 1, U_a,max = 50, k_a1 = 5, k_a2 = 10, U_r,max = 50,
    k_r1 = 4, k_r2 = 8 (k_r3 is derived from them and d_0). ``goal_blend = 0``: the paper's
    attractive force unchanged (the blend is the arm's anti-chatter ramp, in radians).
    """
    apf = APFFieldSettings(k_a=1.0, k_r=1.0, d_0=d_0)
    iapf = IAPFFieldSettings(
        k_a=1.0, u_a_max=50.0, k_a1=5.0, k_a2=10.0, goal_blend=0.0,
        u_r_max=50.0, k_r1=4.0, k_r2=8.0, d_0=d_0,
    )
    return apf, iapf


def plane_loop(method: Method) -> LoopSettings:
    """The loop on the plane: one choice for both planners, plane units.

    * ``eta = 1``: step gain per unit force. With k_a = 1 this makes APF's attractive step the
      exact (Newton) step of its quadratic potential, the natural gain; IAPF gets the same.
    * ``max_step = 0.7``: the paper's IAPF arrives "near iteration 20" (TPNR) and 22 (LMT) on a
      start-goal distance of 14.1, about 0.7 per iteration.
    * ``goal_tolerance = 0.01`` (0.1 % of the square's side), ``safety_margin = 0.01``.
    * ``max_iterations = 500``: far more than either planner needs when it arrives.
    * ``escape_distance = 5``: F_t acts until the steps under it have crossed one obstacle's
      influence disc, 2 (r + d_0) = 5 plane units (``escape_iterations = 7``, 5 / 0.7 full
      steps, only bounds it). The arm's default, 0.25 rad, is a length in joint space.
    * Stall window (15 iterations), progress share (0.05), escape gain (|F_t| = |F_a|, the
      paper's), number of escapes (12), backtracks (6) and seed (0) are the loop's defaults at
      the time of writing, pinned here so the reproduction does not drift when the arm's
      defaults are retuned.
    * ``escape``: the temporary force F_t is IAPF's; classic APF has none (the only
      difference between the two planners' loops).
    """
    return LoopSettings(
        eta=1.0,
        max_step=0.7,
        goal_tolerance=0.01,
        max_iterations=500,
        safety_margin=0.01,
        max_backtracks=6,
        stall_window=15,
        stall_progress=0.05,
        escape=method == Method.IAPF,
        escape_iterations=7,
        escape_distance=5.0,
        escape_gain=1.0,
        max_escapes=12,
        exact_finish=True,
        seed=0,
    )


def plane_settings(method: Method, d_0: float = D_0) -> PlannerSettings:
    """Everything one plane run needs: Table 3 fields, ``d_0``, ``plane_loop``, a 10 s budget,
    and the field alone (no RRT fallback: the paper has none)."""
    apf, iapf = table3_fields(d_0)
    return PlannerSettings(
        method=method, apf=apf, iapf=iapf, loop=plane_loop(method), time_budget_s=10.0,
        fallback=False,
    )


@dataclass(frozen=True)
class PlaneCase:
    """One plane experiment: obstacle centres and size, threshold, start and goal (plane units)."""

    name: str
    obstacles: tuple[tuple[float, float], ...]
    radius: float = OBSTACLE_RADIUS
    d_0: float = D_0
    start: tuple[float, float] = START
    goal: tuple[float, float] = GOAL

    def scene(self) -> Scene:
        """The obstacles as spheres of ``radius`` centred on the plane (z = 0)."""
        return Scene.from_primitives(spheres=[[x, y, 0.0, self.radius] for x, y in self.obstacles])

    @property
    def goal_obstacle_distance(self) -> float:
        """Distance from the goal to the nearest obstacle surface (plane units); the goal is
        inside an influence when this is below ``d_0``."""
        c = np.asarray(self.obstacles, dtype=float)
        return float((np.linalg.norm(c - np.asarray(self.goal), axis=1) - self.radius).min())


TPNR = PlaneCase("TPNR (Table 4), goal inside O3's influence", TABLE4_OBSTACLES, radius=TPNR_RADIUS)
TPNR_VARIANT = PlaneCase("TPNR variant (Table 4), radius 0.5: goal outside every influence",
                         TABLE4_OBSTACLES, radius=OBSTACLE_RADIUS)
LMT = PlaneCase("LMT (Table 5)", TABLE5_OBSTACLES)


@dataclass(frozen=True)
class PlaneRun:
    """One planner's run on a ``PlaneCase``, with the per-iterate curves of Figures 10 and 12.

    Curves are per accepted iterate (index 0 is the start): a step the loop refused adds none.
    """

    case: PlaneCase
    method: Method
    result: PlanResult
    tolerance: float
    """The stop tolerance used (plane units)."""

    @property
    def points(self) -> np.ndarray:
        """The iterates, (k, 2) plane coordinates."""
        return self.result.trace["iterates"]

    @property
    def goal_distance(self) -> np.ndarray:
        """Distance of each iterate to the goal, (k,) (the loop's joint error on the plane)."""
        return self.result.trace["goal_error"]

    @property
    def obstacle_distance(self) -> np.ndarray:
        """Distance of each iterate to each obstacle's surface, (k, m) plane units.

        Computed here from the iterates (|p - c| - r); the tests check its row minimum against
        the loop's own clearance trace.
        """
        centres = np.asarray(self.case.obstacles, dtype=float)
        diff = self.points[:, None, :] - centres[None, :, :]
        return np.linalg.norm(diff, axis=2) - self.case.radius

    @property
    def attraction(self) -> np.ndarray:
        """|F_a| at each iterate (NaN at the last one when the loop stopped there)."""
        return self.result.trace["attraction"]

    @property
    def repulsion(self) -> np.ndarray:
        """|sum of F_r| at each iterate (NaN at the last one when the loop stopped there)."""
        return self.result.trace["repulsion"]

    @property
    def final_goal_distance(self) -> float:
        """Where the field left the point: its distance to the goal (plane units)."""
        return float(self.goal_distance[-1])

    @property
    def arrival_iteration(self) -> int | None:
        """First iterate index within the tolerance of the goal, or None if never."""
        hit = np.flatnonzero(self.goal_distance <= self.tolerance)
        return int(hit[0]) if len(hit) else None


@lru_cache(maxsize=1)
def plane_robot() -> RobotModel:
    """The point robot on the 10 x 10 square (built once per process, read-only)."""
    return point_robot_2d(lower=PLANE_LOWER, upper=PLANE_UPPER)


def run_case(case: PlaneCase, method: Method) -> PlaneRun:
    """Plan ``case`` with ``method`` on the service's loop, every obstacle traced."""
    settings = plane_settings(method, case.d_0)
    result = plan(plane_robot(), case.scene(), case.start, case.goal, settings, trace=True)
    return PlaneRun(case, method, result, settings.loop.goal_tolerance)


def run_both(case: PlaneCase) -> dict[Method, PlaneRun]:
    """APF and IAPF on ``case``."""
    return {m: run_case(case, m) for m in (Method.APF, Method.IAPF)}


@dataclass(frozen=True)
class RunSummary:
    """The numbers the report prints for one plane run (plane units)."""

    method: str
    status: str
    reason: str | None
    planner: str
    """What produced the result (``apf``, ``iapf``; never ``+rrt_connect`` here)."""
    iterations: int
    escapes: int
    final_goal_distance: float
    arrival_iteration: int | None
    min_obstacle_distance: float

    @staticmethod
    def of(run: PlaneRun) -> "RunSummary":
        res = run.result
        return RunSummary(
            method=res.method.upper(),
            status=res.status.value,
            reason=res.reason.value if res.reason else None,
            planner=res.planner,
            iterations=res.metrics.iterations,
            escapes=res.metrics.lmt_escapes,
            final_goal_distance=run.final_goal_distance,
            arrival_iteration=run.arrival_iteration,
            min_obstacle_distance=float(run.obstacle_distance.min()),
        )

    def record(self) -> dict:
        """The summary as plain JSON values (``results.json``)."""
        return asdict(self)
