"""Section 4.1, Figures 7-8: the fields' surfaces and force curves with Table 3's parameters.

Every value comes from ``app.core.planning.fields`` (the functions the planner uses), vectorised with
``np.vectorize``; nothing here re-states a formula. The plane is Table 3's [0, 10]^2 with the
goal at (0, 0) and a point obstacle at (3, 3) (Table 3 gives no size: the distance is to the
point); lengths in plane units, potentials and forces in the field's units.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from app.core.planning import fields
from app.repro.plotting import new_figure, save


@dataclass(frozen=True)
class Table3:
    """Table 3 as printed (k_r3 is derived: ``fields.iapf_k_r3`` gives ~100, the printed value)."""

    goal: tuple[float, float] = (0.0, 0.0)
    start: tuple[float, float] = (10.0, 10.0)
    obstacle: tuple[float, float] = (3.0, 3.0)
    d_0: float = 5.0
    k_a: float = 1.0
    k_r: float = 1.0
    u_a_max: float = 50.0
    k_a1: float = 5.0
    k_a2: float = 10.0
    u_r_max: float = 50.0
    k_r1: float = 4.0
    k_r2: float = 8.0

    @property
    def k_r3(self) -> float:
        return fields.iapf_k_r3(self.u_r_max, self.k_r1, self.k_r2, self.d_0)


DISPLAY_CAP = 100.0
"""APF's repulsive potential is infinite at the obstacle; surfaces are clipped here for display
(100 is the attractive potential at the start, 1/2 * 1 * 14.14^2)."""

def _vectorize(f):
    """``np.vectorize(f)`` without spurious floating-point warnings.

    The compiled field functions may evaluate a guarded division speculatively (e.g. the goal
    blend's ``d / blend`` with ``blend = 0``); the result is discarded and correct, but the FPU
    flag it raises is reported by numpy's ufunc machinery.
    """
    vec = np.vectorize(f, otypes=[float])

    def call(*args):
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            return vec(*args)

    return call


_apf_ua = _vectorize(fields.apf_attractive_potential)
_apf_ur = _vectorize(fields.apf_repulsive_potential)
_apf_fa = _vectorize(fields.apf_attractive_force)
_apf_fr = _vectorize(fields.apf_repulsive_force)
_iapf_ua = _vectorize(fields.iapf_attractive_potential)
_iapf_ur = _vectorize(fields.iapf_repulsive_potential)
_iapf_fa = _vectorize(fields.iapf_attractive_force)
_iapf_fr = _vectorize(fields.iapf_repulsive_force)


def potentials(t: Table3, n: int = 121) -> dict[str, np.ndarray]:
    """The six surfaces of Figure 7 on an n x n grid of the square (plus ``x``, ``y``)."""
    x, y = np.meshgrid(np.linspace(0.0, 10.0, n), np.linspace(0.0, 10.0, n))
    d_a = np.hypot(x - t.goal[0], y - t.goal[1])
    d_r = np.hypot(x - t.obstacle[0], y - t.obstacle[1])
    apf_a = _apf_ua(d_a, t.k_a)
    apf_r = _apf_ur(d_r, t.k_r, t.d_0)
    iapf_a = _iapf_ua(d_a, t.k_a, t.u_a_max, t.k_a1, t.k_a2, 0.0)
    iapf_r = _iapf_ur(d_r, t.u_r_max, t.k_r1, t.k_r2, t.k_r3, t.d_0)
    return {
        "x": x, "y": y,
        "apf_attractive": apf_a, "apf_repulsive": apf_r, "apf_resultant": apf_a + apf_r,
        "iapf_attractive": iapf_a, "iapf_repulsive": iapf_r, "iapf_resultant": iapf_a + iapf_r,
    }


def force_curves(t: Table3, n: int = 400) -> dict[str, np.ndarray]:
    """The four curves of Figure 8: force magnitude against distance (plane units)."""
    d_a = np.linspace(0.0, 10.0 * np.sqrt(2.0), n)
    d_r = np.linspace(0.0, 1.2 * t.d_0, n)
    return {
        "d_a": d_a,
        "d_r": d_r,
        "apf_attractive": _apf_fa(d_a, t.k_a),
        "apf_repulsive": _apf_fr(d_r, t.k_r, t.d_0),
        "iapf_attractive": _iapf_fa(d_a, t.k_a, t.u_a_max, t.k_a1, t.k_a2, 0.0),
        "iapf_repulsive": _iapf_fr(d_r, t.u_r_max, t.k_r1, t.k_r2, t.d_0),
    }


def figure7(out_dir: Path, t: Table3 = Table3()) -> Path:
    """Figure 7: attractive, repulsive and resultant potential surfaces of APF (top) and IAPF."""
    s = potentials(t)
    fig, axes = new_figure(2, 3, (15.0, 9.0), projection="3d")
    names = ("attractive", "repulsive", "resultant")
    for row, method in enumerate(("apf", "iapf")):
        for col, name in enumerate(names):
            ax = axes[row, col]
            z = s[f"{method}_{name}"]
            clipped = method == "apf" and name != "attractive"
            if clipped:
                z = np.minimum(z, DISPLAY_CAP)
            ax.plot_surface(s["x"], s["y"], z, cmap="viridis", linewidth=0, antialiased=True,
                            rstride=2, cstride=2)
            letter = "abcdef"[3 * row + col]
            note = f" (clipped at {DISPLAY_CAP:g})" if clipped else ""
            ax.set_title(f"({letter}) {name} potential of {method.upper()}{note}", fontsize=9)
            ax.set_xlabel("x")
            ax.set_ylabel("y")
            ax.set_zlabel("U")
            ax.view_init(elev=30, azim=-135)
    fig.suptitle(
        f"Figure 7: potential surfaces, Table 3 (goal {t.goal}, point obstacle {t.obstacle},"
        f" d_0 = {t.d_0:g}, k_r3 = {t.k_r3:.2f})"
    )
    return save(fig, out_dir / "fig07_potential_surfaces.png")


def figure8(out_dir: Path, t: Table3 = Table3()) -> Path:
    """Figure 8: force magnitude against distance, APF and IAPF, attractive and repulsive."""
    c = force_curves(t)
    fig, axes = new_figure(2, 2, (10.0, 7.5))
    (a, b), (cc, d) = axes
    a.plot(c["d_a"], c["apf_attractive"], color="tab:red")
    a.set_title("(a) attractive force of APF: k_a d_a", fontsize=10)
    b.plot(c["d_r"][1:], c["apf_repulsive"][1:], color="tab:red")
    b.set_yscale("log")
    b.set_title("(b) repulsive force of APF (unbounded as d_r -> 0; log scale)", fontsize=10)
    cc.plot(c["d_a"], c["iapf_attractive"], color="tab:blue")
    cc.set_title(f"(c) attractive force of IAPF (step at k_a2/k_a1 = {t.k_a2 / t.k_a1:g})", fontsize=10)
    d.plot(c["d_r"], c["iapf_repulsive"], color="tab:blue")
    d.set_title(f"(d) repulsive force of IAPF (<= U_r,max = {t.u_r_max:g}, 0 beyond d_0)", fontsize=10)
    for ax, xl in ((a, "d_a"), (b, "d_r"), (cc, "d_a"), (d, "d_r")):
        ax.set_xlabel(f"{xl} (plane units)")
        ax.set_ylabel("|F| (field units)")
        ax.grid(True, lw=0.3)
    for ax in (b, d):
        ax.axvline(t.d_0, color="0.5", ls="--", lw=0.8)
    fig.suptitle("Figure 8: force curves, Table 3")
    return save(fig, out_dir / "fig08_force_curves.png")


def write(out_dir: Path) -> list[Path]:
    """Figures 7 and 8 into ``out_dir``."""
    return [figure7(out_dir), figure8(out_dir)]
