"""Pictures of plans: the scene, the arm, the tool's path in 3-D, and the joint curves.

``plot_plan`` draws one motion, ``plot_cycle`` a whole picking cycle (``app.core.cycle``). Both
write a PNG on a ``matplotlib.figure.Figure`` with its own Agg canvas: no pyplot, no global
backend or figure manager, so they are safe in a server process, a worker and the tests.

What is drawn (metres, the robot's base frame; joint angles in degrees):

- canopy spheres as translucent green surfaces, branch segments as brown lines whose width
  grows with the branch radius, fruits as orange spheres (grey when the cycle skipped them);
- the arm as the axes of its collision capsules (``app.core.collision.geometry.link_segments``), drawn as
  thick lines: at the start (blue), at the goal (red), and for a cycle at each picking
  configuration (thin, the fruit's colour);
- the tool point's path, the forward kinematics of the waypoints interpolated every 0.02 rad;
- the joint curves: for one motion against the waypoint index (the validated, thinned
  waypoints, a marker each, the goal dotted); for a cycle against the joint-space path length
  of the executed motions one after the other (the motions have from 2 to 20 waypoints each,
  so an index axis would squeeze the long ones).

Obstacles the arm cannot come near (farther from its shoulder than its reach plus 0.2 m) are
left out of the 3-D view so that it shows the arm's surroundings at a readable scale.

This module is for people, not for the planning core: nothing in ``app/core`` imports it.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import numpy as np

from app.extras import MissingExtra

try:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
except ImportError as exc:  # the [plot] extra is optional
    raise MissingExtra("citrus-planner plan --plot", "plot", "matplotlib") from exc

from app.core.collision.geometry import link_segments
from app.core.model.robot import RobotModel
from app.core.collision.scene import Scene

DPI = 110
_INTERPOLATION_STEP = 0.02  # rad between tool-path samples
_VIEW_MARGIN = 0.2  # m beyond the arm's reach that obstacles are still drawn
_CLOSE_UP_HALF = 0.2  # m: half-width of the close-up cube around the fruit(s) or the goal
_JOINT_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")
_FRUIT_COLOURS = ("tab:orange", "tab:olive", "tab:pink", "tab:cyan", "tab:purple", "tab:brown")
_MOTION_STYLES = {"picking": "-", "releasing": "--", "initialization": ":"}


def _new_figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, out_png) -> Path:
    path = Path(out_png)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png", dpi=DPI)
    return path


def _visible(robot: RobotModel, scene: Scene) -> np.ndarray:
    """Mask of obstacles within the arm's reach plus ``_VIEW_MARGIN`` of its shoulder."""
    from app.core.collision.geometry import relevant_obstacles

    return relevant_obstacles(robot, scene, _VIEW_MARGIN)


def _line(a, b, n: int = 16) -> np.ndarray:
    """(3, n) points from a to b: a clipped view then hides only the part outside it."""
    t = np.linspace(0.0, 1.0, n)[None, :]
    return np.asarray(a, dtype=float)[:, None] * (1.0 - t) + np.asarray(b, dtype=float)[:, None] * t


def _sphere_mesh(centre, radius, n: int = 14):
    u = np.linspace(0.0, 2.0 * math.pi, n)
    v = np.linspace(0.0, math.pi, max(n // 2, 4))
    x = centre[0] + radius * np.outer(np.cos(u), np.sin(v))
    y = centre[1] + radius * np.outer(np.sin(u), np.sin(v))
    z = centre[2] + radius * np.outer(np.ones_like(u), np.cos(v))
    return x, y, z


def _draw_scene(ax, robot: RobotModel, scene: Scene, bounds: list) -> None:
    visible = _visible(robot, scene)
    caps = scene.capsules
    for k in np.flatnonzero(visible):
        a, b, r = caps[k, 0:3], caps[k, 3:6], caps[k, 6]
        if k < scene.n_spheres:
            ax.plot_surface(*_sphere_mesh(a, r), color="forestgreen", alpha=0.13, linewidth=0.2,
                            edgecolor="darkgreen", shade=False, axlim_clip=True)
            bounds += [a - r, a + r]
        else:
            ax.plot(*_line(a, b), color="saddlebrown", lw=max(1.2, r * 350.0),
                    solid_capstyle="round", axlim_clip=True)
            bounds += [np.minimum(a, b) - r, np.maximum(a, b) + r]


def _draw_fruit(ax, position, radius, colour, label=None, bounds=None) -> None:
    p = np.asarray(position, dtype=float)
    ax.plot_surface(*_sphere_mesh(p, radius, 12), color=colour, alpha=0.85, linewidth=0, shade=True,
                    axlim_clip=True)
    if label:
        ax.text(p[0], p[1], p[2] + radius + 0.015, label, fontsize=7, ha="center", axlim_clip=True)
    if bounds is not None:
        bounds += [p - radius, p + radius]


def _draw_arm(ax, robot: RobotModel, q, colour, *, lw: float = 5.0, alpha: float = 0.85,
              label=None, bounds=None) -> None:
    ca, cb = link_segments(robot.chain, np.asarray(q, dtype=float))
    for k, (a, b) in enumerate(zip(ca, cb)):
        ax.plot(*_line(a, b), color=colour, lw=lw, alpha=alpha, solid_capstyle="round",
                label=label if k == 0 else None, axlim_clip=True)
    tool = robot.tool_pose(q).translation
    ax.scatter(*tool, color=colour, s=14, depthshade=False, axlim_clip=True)
    if bounds is not None:
        bounds += [ca.min(axis=0), ca.max(axis=0), cb.min(axis=0), cb.max(axis=0)]


def tool_path(robot: RobotModel, waypoints: np.ndarray, step: float = _INTERPOLATION_STEP) -> np.ndarray:
    """Tool-point positions (P, 3), metres, along ``waypoints`` interpolated every ``step`` rad."""
    wp = np.asarray(waypoints, dtype=float)
    if len(wp) == 0:
        return np.zeros((0, 3))
    data = robot.model.createData()
    qs = [wp[0]]
    for a, b in zip(wp[:-1], wp[1:]):
        n = max(1, int(math.ceil(np.linalg.norm(b - a) / step)))
        qs += [a + t * (b - a) for t in np.linspace(0.0, 1.0, n + 1)[1:]]
    return np.array([robot.tool_pose(q, data).translation for q in qs])


def _finish_3d(ax, bounds: list, title: str | None, *, legend: bool = True) -> None:
    pts = np.array(bounds, dtype=float).reshape(-1, 3)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre, half = 0.5 * (lo + hi), 0.5 * float((hi - lo).max()) + 0.02
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1.0, 1.0, 1.0))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.view_init(elev=20.0, azim=-135.0)
    if title:
        ax.set_title(title, fontsize=10)
    if legend:
        ax.legend(loc="upper left", fontsize=7)


def _close_up(points, half: float = _CLOSE_UP_HALF) -> list:
    """Bounds of a cube of half-width ``half`` (m) around the points' box centre."""
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    c = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    return [c - half, c + half]


def _joint_axes(ax, q_deg: np.ndarray, x: np.ndarray, joint_names: Sequence[str]) -> None:
    for j in range(q_deg.shape[1]):
        ax.plot(x, q_deg[:, j], "-o", ms=2.5, lw=1.2, color=_JOINT_COLOURS[j % 6],
                label=joint_names[j] if j < len(joint_names) else f"joint {j + 1}")
    ax.set_ylabel("joint angle (deg)")
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=7, ncol=3)


def _plan_view(ax, robot, scene, start, goal, wp, path, fruit, bounds) -> None:
    _draw_scene(ax, robot, scene, bounds)
    if fruit is not None:
        _draw_fruit(ax, fruit[0], fruit[1], "tab:orange", "fruit", bounds)
    _draw_arm(ax, robot, start, "tab:blue", label="arm at start", bounds=bounds)
    _draw_arm(ax, robot, goal, "tab:red", label="arm at goal", bounds=bounds)
    if len(path):
        ax.plot(*path.T, color="k", lw=1.6, label="tool path", axlim_clip=True)
        bounds += [path.min(axis=0), path.max(axis=0)]


def plot_plan(
    robot: RobotModel,
    scene: Scene,
    start,
    goal,
    waypoints,
    out_png,
    *,
    title: str | None = None,
    joint_curves: bool = True,
    fruit: tuple[Sequence[float], float] | None = None,
    motion: dict | None = None,
) -> Path:
    """Draw one motion into ``out_png`` and return its path.

    ``start``, ``goal`` (radians) and ``waypoints`` ((W, n) radians; may be empty when the plan
    did not reach: then only the two postures are drawn). ``fruit``: an optional ``(position,
    radius)`` drawn as the target. Panels: the whole scene around the arm; a close-up, 0.4 m
    wide, around the tool at the goal; with ``joint_curves`` the joint angles (degrees)
    against the waypoint index. ``motion``: the timed motion sampled densely, a dict of ``t``
    (s), ``q`` (rad), ``qd`` (rad/s), ``qdd`` (rad/s^2) and the limits ``velocity_limit``,
    ``acceleration_limit``: a second row draws position, velocity and acceleration against
    time with the limits dashed.
    """
    start = np.asarray(start, dtype=float)
    goal = np.asarray(goal, dtype=float)
    wp = np.asarray(waypoints, dtype=float).reshape(-1, robot.nq)
    path = tool_path(robot, wp)
    rows = 2 if motion is not None else 1
    fig = _new_figure(18.0 if joint_curves else 12.0, 6.3 * rows)
    ncols = 3 if joint_curves else 2
    ax_all = fig.add_subplot(rows, ncols, 1, projection="3d")
    ax_near = fig.add_subplot(rows, ncols, 2, projection="3d")
    bounds: list = []
    _plan_view(ax_all, robot, scene, start, goal, wp, path, fruit, bounds)
    _finish_3d(ax_all, bounds, "scene, arm at start and goal, tool path")
    _plan_view(ax_near, robot, scene, start, goal, wp, path, fruit, [])
    _finish_3d(ax_near, _close_up(robot.tool_pose(goal).translation),
               "close-up at the goal (0.4 m cube)", legend=False)
    if motion is not None:
        _motion_axes(fig, rows, ncols, motion, robot.joint_names)
    if joint_curves:
        axj = fig.add_subplot(rows, ncols, 3)
        if len(wp):
            _joint_axes(axj, np.degrees(wp), np.arange(len(wp)), robot.joint_names)
            for j in range(robot.nq):
                axj.axhline(math.degrees(goal[j]), color=_JOINT_COLOURS[j % 6], ls=":", lw=0.8)
            axj.set_title("joint angles at the validated waypoints (dotted: goal)", fontsize=10)
        else:
            axj.text(0.5, 0.5, "no path (not reached)", ha="center", va="center",
                     transform=axj.transAxes)
        axj.set_xlabel("waypoint index")
    fig.suptitle(title or "plan", fontsize=11)
    return _save(fig, out_png)


def _motion_axes(fig, rows: int, ncols: int, motion: dict, joint_names: Sequence[str]) -> None:
    """Position, velocity and acceleration against time, the limits dashed (bottom row)."""
    t = np.asarray(motion["t"], dtype=float)
    curves = (("q", "joint angle (deg)", None, True),
              ("qd", "joint velocity (deg/s)", motion.get("velocity_limit"), True),
              ("qdd", "joint acceleration (deg/s²)", motion.get("acceleration_limit"), True))
    for k, (key, label, limit, _) in enumerate(curves):
        ax = fig.add_subplot(rows, ncols, ncols + 1 + min(k, ncols - 1))
        values = np.degrees(np.asarray(motion[key], dtype=float))
        for j in range(values.shape[1]):
            colour = _JOINT_COLOURS[j % 6]
            ax.plot(t, values[:, j], color=colour, lw=1.2, label=joint_names[j])
            if limit is not None:
                lim = math.degrees(float(limit[j]))
                ax.axhline(lim, color=colour, ls="--", lw=0.7)
                ax.axhline(-lim, color=colour, ls="--", lw=0.7)
        ax.set_xlabel("time (s)")
        ax.set_ylabel(label)
        ax.grid(True, lw=0.3)
        ax.set_title(label.split(" (")[0] + (" (dashed: the limits)" if limit is not None else ""),
                     fontsize=10)
        if k == 0:
            ax.legend(fontsize=7, ncol=3)


def _cycle_view(ax, robot, scene, res, bounds, *, labels: bool) -> None:
    _draw_scene(ax, robot, scene, bounds)
    _draw_arm(ax, robot, res.start, "tab:blue", label="arm at start", bounds=bounds)
    _draw_arm(ax, robot, res.presets.release, "0.45", lw=3.0, alpha=0.5, label="release preset",
              bounds=bounds)
    for n, fc in enumerate(res.fruits):
        colour = _FRUIT_COLOURS[n % len(_FRUIT_COLOURS)] if fc.picked else "0.6"
        name = f"citrus {fc.index + 1}" + ("" if fc.picked else f" (skipped: {fc.reason})")
        _draw_fruit(ax, fc.fruit.position, fc.fruit.radius, colour, name if labels else None,
                    bounds)
        if fc.picked:
            _draw_arm(ax, robot, fc.motions[0].goal, colour, lw=2.5, alpha=0.7, bounds=bounds)
        for m in fc.motions:
            if not m.reached:
                continue
            path = tool_path(robot, m.waypoints)
            ax.plot(*path.T, color=colour, lw=1.4, ls=_MOTION_STYLES[m.kind.value],
                    label=f"citrus {fc.index + 1} {m.kind.value}", axlim_clip=True)


def plot_cycle(robot: RobotModel, scene: Scene, cycle_result, out_png, *, title: str | None = None) -> Path:
    """Draw a picking cycle (``app.core.cycle.CycleResult``) into ``out_png``; returns the path.

    ``scene``: the tree the cycle was planned in (without the fruits: they are drawn from the
    result, coloured when picked, grey when skipped). Panels: the 3-D view with the arm at the
    start, at the release preset (grey) and at each picking configuration (the fruit's colour)
    and the tool's path of every planned motion (solid: picking, dashed: releasing, dotted:
    initialization); a close-up, 0.4 m wide, of the fruits; the joint angles of the executed
    motions one after the other against the joint-space path length (radians; a marker per
    validated waypoint), a grey line where a motion begins.
    """
    res = cycle_result
    fig = _new_figure(19.0, 6.6)
    ax3 = fig.add_subplot(1, 3, 1, projection="3d")
    ax_near = fig.add_subplot(1, 3, 2, projection="3d")
    axj = fig.add_subplot(1, 3, 3)
    bounds: list = []
    _cycle_view(ax3, robot, scene, res, bounds, labels=False)
    _finish_3d(ax3, bounds, "tree, arm, tool paths")
    _cycle_view(ax_near, robot, scene, res, [], labels=True)
    fruit_points = [fc.fruit.position for fc in res.fruits] or [robot.tool_pose(res.start).translation]
    _finish_3d(ax_near, _close_up(fruit_points), "close-up of the fruits (0.4 m cube)", legend=False)

    blocks, x0 = [], 0.0
    for fc in res.fruits:
        if not fc.picked:
            continue
        for m in fc.motions:
            wp = m.waypoints
            s = x0 + np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(wp, axis=0), axis=1))]
            blocks.append((s, fc.index, m.kind.value, np.degrees(wp)))
            x0 = float(s[-1])
    if blocks:
        for j in range(robot.nq):
            for k, (s, _, _, q) in enumerate(blocks):
                axj.plot(s, q[:, j], "-o", ms=2.0, lw=1.2, color=_JOINT_COLOURS[j % 6],
                         label=robot.joint_names[j] if k == 0 else None)
        axj.set_ylabel("joint angle (deg)")
        axj.grid(True, lw=0.3)
        axj.legend(fontsize=7, ncol=3, loc="lower left")
        top = axj.get_ylim()[1]
        for s, index, kind, _ in blocks:
            axj.axvline(s[0], color="0.6", lw=0.8)
            axj.text(0.5 * (s[0] + s[-1]), top, f"c{index + 1}\n{kind[:4]}.", ha="center",
                     va="bottom", fontsize=7)
        axj.set_xlabel("joint-space path length along the executed motions (rad);"
                       " markers: validated waypoints")
        axj.set_title("joint angles, motion after motion", fontsize=10, pad=22)
    else:
        axj.text(0.5, 0.5, "no fruit picked", ha="center", va="center", transform=axj.transAxes)
    picked, skipped = len(res.picked), len(res.skipped)
    fig.suptitle(
        title or (f"picking cycle: {picked} picked, {skipped} skipped, order"
                  f" {[i + 1 for i in res.order]} (citrus numbers), planning"
                  f" {res.planning_time_ms:.1f} ms (wall {res.wall_time_ms:.1f} ms)"),
        fontsize=11,
    )
    return _save(fig, out_png)


def plot_plan_response(request: dict, response: dict, out_png, robot: RobotModel | None = None,
                       *, title: str | None = None) -> Path:
    """``plot_plan`` from a ``/plan`` request and its response, both plain JSON types (what
    ``app.cli.plan_file`` returns): the scene and the fruit from the request, the start, goal
    and waypoints from the response. ``robot`` defaults to the shipped EC63M."""
    from app.core.model.robot import load_robot

    robot = robot or load_robot()
    spec = request.get("scene") or {}
    scene = Scene.from_primitives(
        [[*s["center"], s["radius"]] for s in spec.get("spheres", [])],
        [[*g["start"], *g["end"], g["radius"]] for g in spec.get("segments", [])],
    )
    fruit = request.get("fruit")
    target = None if fruit is None else (fruit["position"], fruit.get("radius", 0.04))
    status = response.get("status", "?") + (f" ({response['reason']})" if response.get("reason") else "")
    metrics = response.get("metrics") or {}
    duration = metrics.get("duration_s")
    default = (f"{response.get('planner', 'plan')}: {status},"
               f" planned in {metrics.get('planning_time_ms', float('nan')):.1f} ms"
               + (f", {duration:.2f} s of motion" if duration is not None else ""))
    motion = None
    diag = response.get("diagnostics") or {}
    if diag.get("samples"):
        timing = diag.get("timing") or {}
        motion = {**diag["samples"], "velocity_limit": timing.get("velocity_limit"),
                  "acceleration_limit": timing.get("acceleration_limit")}
    return plot_plan(robot, scene, response["start"], response["goal"], response.get("waypoints") or [],
                     out_png, title=title or default, fruit=target, motion=motion)


def plot_cycle_response(request: dict, response: dict, out_png, robot: RobotModel | None = None,
                        *, title: str | None = None) -> Path:
    """``plot_cycle`` from a ``/plan/cycle`` request and its response (plain JSON types): the
    tree from the request, fruits, motions and presets from the response."""
    from types import SimpleNamespace as NS

    from app.core.model.robot import load_robot

    robot = robot or load_robot()
    spec = request.get("scene") or {}
    scene = Scene.from_primitives(
        [[*s["center"], s["radius"]] for s in spec.get("spheres", [])],
        [[*g["start"], *g["end"], g["radius"]] for g in spec.get("segments", [])],
    )
    fruits_in = request.get("fruits") or []

    def motion(m: dict):
        return NS(kind=NS(value=m["kind"]), reached=m["status"] == "reached",
                  goal=np.asarray(m["goal"]), waypoints=np.asarray(m["waypoints"]).reshape(-1, robot.nq))

    fruits = []
    for f in response.get("fruits", []):
        given = fruits_in[f["index"]] if f["index"] < len(fruits_in) else {}
        fruits.append(NS(
            index=f["index"], picked=f["status"] == "picked", reason=f.get("reason"),
            fruit=NS(position=np.asarray(given.get("position", f["start"][:3])),
                     radius=given.get("radius", 0.04)),
            motions=[motion(m) for m in f.get("steps", [])
                     if m.get("type") == "motion" and m.get("kind") != "retreat"],
        ))
    result = NS(start=np.asarray(response["start"]),
                presets=NS(release=np.asarray(response["presets"]["release"])),
                fruits=fruits, picked=response.get("picked", []), skipped=response.get("skipped", []),
                order=response.get("order", []), planning_time_ms=response.get("planning_time_ms", 0.0),
                wall_time_ms=response.get("wall_time_ms", 0.0))
    return plot_cycle(robot, scene, result, out_png, title=title)


__all__ = ["plot_plan", "plot_plan_response", "plot_cycle", "plot_cycle_response", "tool_path"]
