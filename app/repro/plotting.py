"""Plotting helpers for the reproduction: Agg canvases only, no pyplot, no global state.

Every figure is a ``matplotlib.figure.Figure`` on its own ``FigureCanvasAgg``, so nothing here
touches matplotlib's global backend or figure manager (safe in a server process and in tests).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from app.extras import MissingExtra

try:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle
except ImportError as exc:  # the [plot] extra is optional
    raise MissingExtra("citrus-planner reproduce", "plot", "matplotlib") from exc

from app.core.settings import Method

COLOURS = {Method.APF: "tab:red", Method.IAPF: "tab:blue"}
LABELS = {Method.APF: "APF", Method.IAPF: "IAPF"}
DPI = 110


def new_figure(nrows: int, ncols: int, size: tuple[float, float], **subplot_kw):
    """A figure on an Agg canvas and its axes array (always 2-D)."""
    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False, subplot_kw=subplot_kw or None)
    return fig, axes


def save(fig: Figure, path: Path) -> Path:
    """Write ``fig`` as PNG to ``path`` and return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png", dpi=DPI)
    return path


def draw_obstacles(ax, case) -> None:
    """The case's obstacle discs (filled) and their d_0 influence circles (dashed)."""
    for i, (x, y) in enumerate(case.obstacles):
        ax.add_patch(Circle((x, y), case.radius, color="0.35", zorder=2))
        ax.add_patch(
            Circle((x, y), case.radius + case.d_0, fill=False, ls="--", lw=0.8, color="0.5", zorder=1)
        )
        ax.annotate(f"O{i + 1}", (x, y), color="white", ha="center", va="center", fontsize=7, zorder=3)


def plot_plane_paths(case, runs: dict, path: Path, title: str) -> Path:
    """Figures 9 / 11: each planner's iterates on the 10 x 10 square, one panel each."""
    fig, axes = new_figure(1, len(runs), (5.2 * len(runs), 5.0))
    for ax, (method, run) in zip(axes[0], runs.items()):
        draw_obstacles(ax, case)
        p = run.points
        ax.plot(p[:, 0], p[:, 1], "-o", ms=2.5, lw=1.0, color=COLOURS[method], zorder=4)
        ax.plot(*case.start, "s", color="k", ms=7, zorder=5, label="start")
        ax.plot(*case.goal, "*", color="gold", mec="k", ms=13, zorder=5, label="goal")
        res = run.result
        outcome = "reached" if res.reached else f"not reached ({res.reason.value})"
        ax.set_title(
            f"{LABELS[method]}: {outcome}\n{len(p) - 1} iterates, ends {run.final_goal_distance:.3g}"
            f" from goal, {res.metrics.lmt_escapes} escape(s)",
            fontsize=9,
        )
        ax.set_xlim(-1.0, 11.0)
        ax.set_ylim(-1.0, 11.0)
        ax.set_aspect("equal")
        ax.set_xlabel("x (plane units)")
        ax.set_ylabel("y (plane units)")
        ax.grid(True, lw=0.3)
        ax.legend(loc="upper left", fontsize=8)
    fig.suptitle(title)
    return save(fig, path)


def plot_plane_curves(case, runs: dict, path: Path, title: str) -> Path:
    """Figures 10 / 12: distance to goal, to each obstacle, |F_a| and |F_r| per iterate."""
    fig, axes = new_figure(2, 2, (10.5, 7.5))
    ax_goal, ax_obs, ax_att, ax_rep = axes.ravel()
    styles = ["-", "--", ":", "-."]
    for method, run in runs.items():
        c, lab = COLOURS[method], LABELS[method]
        k = np.arange(len(run.points))
        ax_goal.plot(k, run.goal_distance, color=c, label=lab)
        for i in range(len(case.obstacles)):
            ax_obs.plot(k, run.obstacle_distance[:, i], styles[i % 4], color=c, label=f"{lab} O{i + 1}")
        ax_att.plot(k, run.attraction, color=c, label=lab)
        ax_rep.plot(k, run.repulsion, color=c, label=lab)
    ax_obs.axhline(case.d_0, color="0.5", lw=0.8, ls="--", label="d_0")
    ax_goal.set_yscale("symlog", linthresh=0.01)
    panels = (
        (ax_goal, "(a) distance to goal"),
        (ax_obs, "(b) distance to obstacle surfaces"),
        (ax_att, "(c) attractive force |F_a|"),
        (ax_rep, "(d) repulsive force |F_r|"),
    )
    for ax, name in panels:
        ax.set_title(name, fontsize=10)
        ax.set_xlabel("iterate")
        ax.grid(True, lw=0.3)
        ax.legend(fontsize=7, ncol=2)
    ax_goal.set_ylabel("plane units")
    ax_obs.set_ylabel("plane units")
    ax_att.set_ylabel("force (field units)")
    ax_rep.set_ylabel("force (field units)")
    fig.suptitle(title)
    return save(fig, path)
