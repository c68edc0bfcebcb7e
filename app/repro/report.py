"""``reproduce``: run every experiment of the paper's section 4, write figures, ``results.json``
and a report.

The figures are PNGs (matplotlib, Agg canvas). ``results.json`` holds every figure of the run
as plain JSON (``RESULTS``); ``report.md`` renders it beside the paper's numbers. The report's
tables are built from ``results.json`` alone (``BLOCKS``), so ``docs/reproduction.md`` embeds
the same tables and ``app.repro.docsync`` checks them against a run (timings aside).
"""

from __future__ import annotations

import json
import os
import platform
from pathlib import Path

import numpy as np

from app.core.settings import Method
from app.repro import ablation, ec63m, lmt, sensitivity, surfaces, tpnr
from app.repro import cycle as cycle_repro
from app.repro.plane import D_0, plane_loop, table3_fields
from app.repro.world import describe

FIGURES = (
    "fig07_potential_surfaces.png",
    "fig08_force_curves.png",
    "fig09_tpnr_paths.png",
    "fig10_tpnr_curves.png",
    "fig11_lmt_paths.png",
    "fig12_lmt_curves.png",
    "fig13_ec63m.png",
    ablation.ESCAPE_FIGURE,
    *cycle_repro.FIGURES,
)
"""Every PNG ``reproduce`` writes, in order."""
RESULTS = "results.json"
REPORT = "report.md"

FIG17 = {
    "reproducible": False,
    "paper": "Figure 17: photographs of the robot at three picking poses in the orchard",
    "cannot": "the real EC63 on its vehicle, the orchard tree, the camera's fruit positions and"
              " the executed motion; none of these exists here",
    "nearest": "fig15_pse_tree.png (the arm at the three picking configurations of our tree) and"
               " the cycle's timed motions (table8.citrus_motion_time_s, cycle_motion_time_s):"
               " the paper's claim that moving takes much longer than planning is checked on them",
}
"""What of Figure 17 (section 4.5) can and cannot be reproduced, and the nearest we have."""


def reproduce(out_dir: Path | str, *, timing_repeats: int = 10, scenes: int = ablation.SCENES
              ) -> list[Path]:
    """Run sections 4.1-4.5, the sensitivity and the ablations; write ``FIGURES``,
    ``results.json`` and ``report.md`` into ``out_dir``.

    ``timing_repeats``: timed runs per Table 7 planner and timed picking cycles (median and
    spread are reported; the sensitivity rows use a third of it, at least one). ``scenes``:
    arm canopies and plane scenes of the ablations (``ablation.SCENES`` = 50; fewer gives a
    quicker run whose ablation figures differ from ``docs/reproduction.md``'s).
    Returns the written paths: the figures, then ``results.json``, then the report.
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
    many = ablation.run(scenes)
    seed = ablation.escape_seed(many["arm"])
    escape = None
    if seed is not None:
        case = ablation.run_escape_case(seed)
        escape = ablation.escape_record(case)
        paths.append(ablation.escape_figure(out, case))
    cycle_run = cycle_repro.run(timing_repeats)
    paths += cycle_repro.write(out, cycle_run)

    results = {
        "meta": {"machine": _machine(), "timing_repeats": timing_repeats, "scenes": scenes,
                 "figures": [p.name for p in paths]},
        "parameters": _parameters(),
        "tpnr": tpnr.record(tpnr_runs, tpnr.run_variant(), tpnr.radius_sweep(),
                            tpnr.threshold_sweep()),
        "lmt": lmt.record(lmt_runs),
        "table7": ec63m.record(arm_runs),
        "sensitivity": sensitivity.run(max(timing_repeats // 3, 1)),
        "many_scenes": many,
        "escape_case": escape,
        "table8": cycle_repro.record(cycle_run),
        "fig17": FIG17,
    }
    results["claims"] = claims(results)
    results_path = out / RESULTS
    results_path.write_text(json.dumps(results, indent=1, default=_json_default) + "\n",
                            encoding="utf-8")
    report = out / REPORT
    report.write_text(render(results), encoding="utf-8")
    return paths + [results_path, report]


def _json_default(x):
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


def load_results(path: Path | str) -> dict:
    """``results.json`` as written by ``reproduce``."""
    return json.loads(Path(path).read_text(encoding="utf-8"))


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


def _parameters() -> dict:
    apf, iapf = table3_fields(D_0)
    lp = plane_loop(Method.IAPF)
    return {
        "plane": {
            "apf": {"k_a": apf.k_a, "k_r": apf.k_r, "d_0": apf.d_0},
            "iapf": {"k_a": iapf.k_a, "u_a_max": iapf.u_a_max, "k_a1": iapf.k_a1,
                     "k_a2": iapf.k_a2, "u_r_max": iapf.u_r_max, "k_r1": iapf.k_r1,
                     "k_r2": iapf.k_r2, "k_r3": iapf.k_r3, "d_0": iapf.d_0,
                     "goal_blend": iapf.goal_blend},
            "loop": {"eta": lp.eta, "max_step": lp.max_step, "goal_tolerance": lp.goal_tolerance,
                     "safety_margin": lp.safety_margin, "max_iterations": lp.max_iterations,
                     "stall_window": lp.stall_window, "stall_progress": lp.stall_progress,
                     "escape_distance": lp.escape_distance,
                     "escape_iterations": lp.escape_iterations, "escape_gain": lp.escape_gain,
                     "max_escapes": lp.max_escapes, "seed": lp.seed},
            "fallback": False,
        },
        "table3_k_r3": surfaces.Table3().k_r3,
        "arm": {"settings": "apf_defaults() / iapf_defaults()", "fallback": False},
    }


def claims(results: dict) -> dict:
    """The paper's 54.89 % time and 45.41 % error reductions (section 4.4), each against ours.

    Time: one minus the ratio of the medians of IAPF's and APF's timed runs, with the range
    the runs' extremes allow. Error: as run (both stop at the shared 1 deg, so the errors are
    set by the stop rule), and with the stop rule out of the way (``sensitivity``'s
    0.001 deg row: each field's own resting error).
    """
    t7 = results["table7"]
    ta, ti = t7["apf"]["timings"]["planning_ms"], t7["iapf"]["timings"]["planning_ms"]
    open_row = sensitivity.row(results["sensitivity"], "goal_tolerance_deg", sensitivity.OPEN_STOP_DEG)
    ea, ei = open_row["apf"]["field_total_error_deg"], open_row["iapf"]["field_total_error_deg"]
    return {
        "time_reduction": {
            "paper": ec63m.PAPER_TIME_REDUCTION,
            "ours": t7["time_reduction"],
            "range": [1.0 - ti["max"] / ta["min"], 1.0 - ti["min"] / ta["max"]],
            "per_iteration_ratio": (t7["iapf"]["timings"]["per_iteration_us"]["median"]
                                    / t7["apf"]["timings"]["per_iteration_us"]["median"]),
            "loop_reduction": 1.0 - (t7["iapf"]["timings"]["loop_ms"]["median"]
                                     / t7["apf"]["timings"]["loop_ms"]["median"]),
            "iteration_reduction": 1.0 - t7["iteration_ratio"],
        },
        "error_reduction": {
            "paper": ec63m.PAPER_ERROR_REDUCTION,
            "shared_stop": {"apf_deg": t7["apf"]["field_total_error_deg"],
                            "iapf_deg": t7["iapf"]["field_total_error_deg"],
                            "reduction": t7["error_reduction"],
                            "tolerance_deg": results["sensitivity"]["defaults"]["goal_tolerance_deg"]},
            "open_stop": {"tolerance_deg": sensitivity.OPEN_STOP_DEG,
                          "apf_status": open_row["apf"]["status"],
                          "apf_reason": open_row["apf"]["reason"],
                          "apf_deg": ea, "iapf_status": open_row["iapf"]["status"],
                          "iapf_deg": ei, "reduction": 1.0 - ei / ea if ea > 0 else None},
        },
    }


# -- Markdown blocks (from results.json alone) ------------------------------------------------


def _num(x, digits: int = 3) -> str:
    """``x`` with ``digits`` decimals, in scientific notation when that would print 0.000,
    ``-`` for None."""
    if x is None:
        return "-"
    if x != 0 and abs(x) < 10 ** -digits:
        return f"{x:.1e}"
    return f"{x:.{digits}f}"


def _outcome(s: dict) -> str:
    return s["status"] + (f" ({s['reason']})" if s.get("reason") else "")


def _iterate(k) -> str:
    return "never" if k is None else str(k)


def _errors(values) -> str:
    return "[" + ", ".join(f"{v:+.2f}" for v in values) + "]"


def _plane_rows(rec: dict, claims_: dict | None = None) -> list[str]:
    head = ("| planner | outcome | planner that produced it | iterations | first iterate within"
            " tolerance | final distance to goal | closest approach to a surface | F_t escapes |")
    rows = [head + (" the paper |" if claims_ else ""),
            "|---|---|---|---|---|---|---|---|" + ("---|" if claims_ else "")]
    for key in ("apf", "iapf"):
        s = rec[key]
        rows.append(
            f"| {s['method']} | {_outcome(s)} | {s['planner']} | {s['iterations']} |"
            f" {_iterate(s['arrival_iteration'])} | {_num(s['final_goal_distance'])} |"
            f" {_num(s['min_obstacle_distance'])} | {s['escapes']} |"
            + (f" {claims_[key]} |" if claims_ else "")
        )
    return rows


def block_tpnr(r: dict) -> list[str]:
    t = r["tpnr"]
    return [f"Obstacles {t['obstacles']}, radius {t['radius']:g}, d_0 = {t['d_0']:g}: the goal is"
            f" {t['goal_obstacle_distance']:.2f} from O3's surface"
            f" ({'inside' if t['goal_obstacle_distance'] < t['d_0'] else 'outside'} its influence).",
            "",
            *_plane_rows(t, {"apf": "oscillates, never arrives",
                             "iapf": "arrives near iteration 20"})]


def block_tpnr_variant(r: dict) -> list[str]:
    v = r["tpnr"]["variant"]
    return [f"Radius {v['radius']:g}, d_0 = {v['d_0']:g}: the goal is"
            f" {v['goal_obstacle_distance']:.2f} from O3's surface"
            f" ({'inside' if v['goal_obstacle_distance'] < v['d_0'] else 'outside'} every influence).",
            "", *_plane_rows(v)]


def _sweep_rows(rows: list[dict]) -> list[str]:
    out = [
        "| obstacle radius | d_0 | goal to nearest surface | APF | APF final distance | APF iterations"
        " | IAPF | IAPF final distance | IAPF iterations | IAPF escapes |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        a, i = row["apf"], row["iapf"]
        r = row["radius"]
        label = "point (1e-6)" if r < 1e-3 else f"{r:g}"
        out.append(
            f"| {label} | {row['d_0']:g} | {row['goal_obstacle_distance']:.2f}"
            f" ({'inside' if row['goal_inside_influence'] else 'outside'}) | {_outcome(a)} |"
            f" {_num(a['final_goal_distance'])} | {a['iterations']} | {_outcome(i)} |"
            f" {_num(i['final_goal_distance'])} | {i['iterations']} | {i['escapes']} |"
        )
    return out


def block_tpnr_radius(r: dict) -> list[str]:
    return _sweep_rows(r["tpnr"]["radius_sweep"])


def block_tpnr_d0(r: dict) -> list[str]:
    return _sweep_rows(r["tpnr"]["threshold_sweep"])


def block_lmt(r: dict) -> list[str]:
    m = r["lmt"]
    t3 = m["table3_d_0"]
    return [*_plane_rows(m, {"apf": "stays in the trap", "iapf": "arrives near iteration 22"}),
            "",
            f"With Table 3's d_0 = {t3['d_0']:g} instead: APF {_outcome(t3['apf'])} after"
            f" {t3['apf']['iterations']} iterations, {_num(t3['apf']['final_goal_distance'])} from"
            f" the goal; IAPF {_outcome(t3['iapf'])} after {t3['iapf']['iterations']} iterations"
            f" ({t3['iapf']['escapes']} escape(s))."]


def block_table7(r: dict) -> list[str]:
    t = r["table7"]
    out = [
        "| planner | source | outcome | planner that produced it | iterations | joint error where"
        " the field stopped (deg) | total (deg) | after exact finish (deg) | min clearance (mm)"
        " | path length (rad) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for key in ("apf", "iapf"):
        x, p = t[key], t[key]["paper"]
        out.append(f"| {key.upper()} | paper | reached | - | {p['iterations']} |"
                   f" {_errors(p['joint_error_deg'])} | {p['total_error_deg']:.2f} | - | - | - |")
        out.append(f"| {key.upper()} | ours | {_outcome(x)} | {x['planner']} | {x['iterations']} |"
                   f" {_errors(x['field_joint_error_deg'])} | {x['field_total_error_deg']:.2f} |"
                   f" {x['total_error_deg']:.2f} | {x['min_clearance_mm']:.1f} |"
                   f" {x['path_length_rad']:.2f} |")
    out += ["", f"Iterations IAPF / APF: ours {t['iapf']['iterations']} / {t['apf']['iterations']}"
            f" = {t['iteration_ratio']:.0%}; the paper 238 / 549 = {t['paper_iteration_ratio']:.0%}."
            f" Collision model: {describe(t)}."]
    return out


def _sens_value(row: dict) -> str:
    if row["varied"] == "goal_tolerance_deg" and row["value"] == "paper":
        return (f"stop at the paper's totals (APF {row['apf']['goal_tolerance_deg']:.2f} deg,"
                f" IAPF {row['iapf']['goal_tolerance_deg']:.2f} deg)")
    if row["varied"] == "goal_tolerance_deg":
        return f"stop at {row['value']:g} deg (the stop rule out of the way)"
    return f"{row['varied']} = {row['value']:g}"


def block_sensitivity(r: dict) -> list[str]:
    s = r["sensitivity"]
    d = s["defaults"]
    out = [
        f"Defaults: max_step = {d['max_step']:g} rad, eta = {d['eta']:g}, d_0 = {d['d_0']:g} m,"
        f" stop at {d['goal_tolerance_deg']:g} deg; one of them changed per row, for both.",
        "",
        "| row | APF | APF iterations | APF error (deg) | IAPF | IAPF iterations | IAPF error (deg)"
        " | IAPF path (rad) | iterations IAPF / APF |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for row in s["rows"]:
        a, i = row["apf"], row["iapf"]
        ratio = "-" if row["iteration_ratio"] is None else f"{row['iteration_ratio']:.0%}"
        out.append(f"| {_sens_value(row)} | {_outcome(a)} | {a['iterations']} |"
                   f" {a['field_total_error_deg']:.2f} | {_outcome(i)} | {i['iterations']} |"
                   f" {i['field_total_error_deg']:.2f} | {i['path_length_rad']:.2f} | {ratio} |")
    return out


def block_timings_sensitivity(r: dict) -> list[str]:
    out = ["| row | APF time (ms) | IAPF time (ms) | time IAPF / APF |", "|---|---|---|---|"]
    for row in r["sensitivity"]["rows"]:
        a, i = row["apf"]["time_ms"], row["iapf"]["time_ms"]
        out.append(f"| {_sens_value(row)} | {a:.2f} | {i:.2f} | {i / a:.0%} |")
    return out


_VARIANT_LABEL = {
    "iapf": "IAPF (all parts)",
    "iapf_no_sigmoid": "IAPF without the sigmoid term",
    "iapf_no_escape": "IAPF without F_t",
    "iapf_cartesian": "IAPF, Cartesian attraction",
    "apf": "APF",
    "apf_escape": "APF with F_t",
}


def _many_rows(fam: dict, units: str, extra: dict) -> list[str]:
    out = [
        f"| variant | reached | iterations, median (all / reached) | path length of reached"
        f" ({units}), median | scenes where F_t fired | failures: error left ({units}),"
        " median | vs IAPF on scenes both reached: scenes, iterations ratio, path ratio |",
        "|---|---|---|---|---|---|---|",
    ]
    for name in ablation.VARIANTS:
        if name in extra:
            out.append(f"| {_VARIANT_LABEL[name]} | {extra[name]} | | | | | |")
            continue
        v = fam["summary"][name]
        sh = v["shared"]
        ratio = ("-" if sh["iterations_ratio_median"] is None else
                 f"{sh['scenes']}, {sh['iterations_ratio_median']:.2f}, {sh['path_length_ratio_median']:.2f}")
        out.append(f"| {_VARIANT_LABEL[name]} | {v['success']} / {v['scenes']} |"
                   f" {_num(v['iterations_median'], 1)} / {_num(v['iterations_median_reached'], 1)} |"
                   f" {_num(v['path_length_median'], 2)} | {v['escape_scenes']} |"
                   f" {_num(v['failed_error_median'], 2)} | {ratio} |")
    return out


def block_many_arm(r: dict) -> list[str]:
    arm = r["many_scenes"]["arm"]
    return [f"{len(arm['seeds'])} canopies `{arm['family']}`, seeds 0-{len(arm['seeds']) - 1},"
            f" service defaults, the field alone. Collision model: {describe(arm)}.",
            "", *_many_rows(arm, "rad", {})]


def block_many_table6(r: dict) -> list[str]:
    t6 = r["many_scenes"]["table6"]
    out = ["| variant on Table 6 | outcome | iterations | F_t escapes | path length (rad) |",
           "|---|---|---|---|---|"]
    for name in ablation.VARIANTS:
        if name not in t6:
            continue
        o = t6[name]
        outcome = "reached" if o["reached"] else f"not_reached ({o['reason']})"
        out.append(f"| {_VARIANT_LABEL[name]} | {outcome} | {o['iterations']} | {o['escapes']} |"
                   f" {_num(o['path_length'], 2)} |")
    return out


def block_many_plane(r: dict) -> list[str]:
    pl = r["many_scenes"]["plane"]
    return [f"{len(pl['seeds'])} scenes `{pl['family']}`, Table 3's fields, d_0 = 2, the plane"
            " loop, the field alone.",
            "", *_many_rows(pl, "plane units", {"iapf_cartesian": "= IAPF (J = I on the plane)"})]


def block_timings_many(r: dict) -> list[str]:
    out = ["| variant | arm: time per iteration (us), median | plane: time per iteration (us), median |",
           "|---|---|---|"]
    arm, pl = r["many_scenes"]["arm"]["summary"], r["many_scenes"]["plane"]["summary"]
    for name in ablation.VARIANTS:
        a = arm.get(name, {}).get("per_iteration_us_median")
        p = pl.get(name, {}).get("per_iteration_us_median")
        out.append(f"| {_VARIANT_LABEL[name]} | {_num(a, 2)} | {_num(p, 2)} |")
    return out


def block_escape_case(r: dict) -> list[str]:
    e = r["escape_case"]
    if e is None:
        return ["No canopy of the set where F_t frees a stalled field."]
    w, b = e["with_escape"], e["without_escape"]
    spans = ", ".join(f"{a}-{c}" for a, c in w["escape_spans"])
    return [
        "| run | outcome | iterations | F_t escapes | F_t acting at iterates | joint error where"
        " the field stopped (deg) | min clearance (mm) |",
        "|---|---|---|---|---|---|---|",
        f"| IAPF without F_t | {_outcome(b)} | {b['iterations']} | 0 | - |"
        f" {b['field_total_error_deg']:.1f} | {_num(b['min_clearance_mm'], 1)} |",
        f"| IAPF | {_outcome(w)} | {w['iterations']} | {w['escapes']} | {spans} |"
        f" {w['field_total_error_deg']:.2f} | {w['min_clearance_mm']:.1f} |",
        "",
        f"`{e['family']}` with seed {e['seed']}; the first F_t starts"
        f" {_num(e['error_at_first_escape_deg'], 1)} deg from the goal. Collision model:"
        f" {describe(e)}.",
    ]


def block_table8(r: dict) -> list[str]:
    return [*cycle_repro.table8_rows(r["table8"], timings=False), "",
            *cycle_repro.fruit_rows(r["table8"])]


def _spread(s: dict, digits: int = 2) -> str:
    return f"{s['median']:.{digits}f} ({s['min']:.{digits}f}-{s['max']:.{digits}f})"


def block_timings(r: dict) -> list[str]:
    t7, t8 = r["table7"], r["table8"]
    n = t7["apf"]["timings"]["planning_ms"]["n"]
    out = [
        f"Median (min-max) over {n} timed runs after a warm-up, wall time on"
        f" {r['meta']['machine']}.",
        "",
        "| planner | plan (ms) | plan without validation (ms) | field loop (ms) | per iteration (us) |"
        " the paper |",
        "|---|---|---|---|---|---|",
    ]
    for key in ("apf", "iapf"):
        t = t7[key]["timings"]
        out.append(f"| {key.upper()} | {_spread(t['planning_ms'])} | {_spread(t['without_validation_ms'])}"
                   f" | {_spread(t['loop_ms'])} | {_spread(t['per_iteration_us'], 1)} |"
                   f" {t7[key]['paper']['runtime_s']:.2f} s |")
    c = r["claims"]["time_reduction"]
    out += ["", f"Time IAPF / APF: {t7['time_ratio']:.0%}, a reduction of {c['ours']:.0%}"
            f" ({c['range'][0]:.0%} to {c['range'][1]:.0%} over the runs' extremes); the paper"
            f" {c['paper']:.2%}. The field loop alone (no validation): a reduction of"
            f" {c['loop_reduction']:.0%}; iterations alone: {c['iteration_reduction']:.0%};"
            f" time per iteration IAPF / APF: {c['per_iteration_ratio']:.0%}.",
            "",
            f"Picking cycle (median (min-max) of {t8['timed_runs']} runs): citrus 2's three"
            f" plans {_spread(t8['citrus_planning_ms'])} ms (the paper 2.56 s); the whole"
            f" three-fruit cycle {_spread(t8['cycle_wall_ms'], 1)} ms."]
    for kind, row in t8["rows"].items():
        if row["ours"] is not None:
            out.append(f"* {kind}: {_spread(row['ours']['time_ms'])} ms (the paper"
                       f" {row['paper']['runtime_s']:.2f} s).")
    return out


def block_claims(r: dict) -> list[str]:
    e = r["claims"]["error_reduction"]
    s, o = e["shared_stop"], e["open_stop"]
    red = "-" if o["reduction"] is None else f"{o['reduction']:.0%}"
    return [
        "| stop rule | APF error (deg) | IAPF error (deg) | reduction | the paper |",
        "|---|---|---|---|---|",
        f"| shared {s['tolerance_deg']:g} deg (as run) | {s['apf_deg']:.2f} | {s['iapf_deg']:.2f} |"
        f" {s['reduction']:.0%} | 1.85 -> 1.01: {e['paper']:.2%} |",
        f"| {o['tolerance_deg']:g} deg (out of the way) | {o['apf_deg']:.3f} ({o['apf_status']}"
        f"{', ' + o['apf_reason'] if o['apf_reason'] else ''}) | {o['iapf_deg']:.3f}"
        f" ({o['iapf_status']}) | {red} | |",
    ]


def block_fig17(r: dict) -> list[str]:
    t8 = r["table8"]
    plan_s = t8["citrus_planning_ms"]["median"] / 1e3
    return [f"Citrus 2's executed motion (timed under the robot's limits) lasts"
            f" {t8['citrus_motion_time_s']:.2f} s against {plan_s * 1e3:.1f} ms of planning"
            f" ({t8['citrus_motion_time_s'] / plan_s:.0f} times longer). The paper states that"
            " the arm's motion takes much longer than its 2.56 s of planning, so the next fruit"
            " can be planned while the arm moves; it prints no motion time to compare with."]


BLOCKS = {
    "tpnr": block_tpnr,
    "tpnr_variant": block_tpnr_variant,
    "tpnr_radius": block_tpnr_radius,
    "tpnr_d0": block_tpnr_d0,
    "lmt": block_lmt,
    "table7": block_table7,
    "sensitivity": block_sensitivity,
    "claims": block_claims,
    "many_arm": block_many_arm,
    "many_table6": block_many_table6,
    "many_plane": block_many_plane,
    "escape_case": block_escape_case,
    "table8": block_table8,
    "timings": block_timings,
    "timings_sensitivity": block_timings_sensitivity,
    "timings_many": block_timings_many,
    "timings_fig17": block_fig17,
}
"""Every Markdown block the report and ``docs/reproduction.md`` share, built from
``results.json`` alone. Names starting with ``timings`` hold wall times: ``docsync`` fills them
but does not compare them."""


def block(name: str, results: dict) -> str:
    """Block ``name`` of ``BLOCKS`` as Markdown text."""
    return "\n".join(BLOCKS[name](results))


def render(r: dict) -> str:
    """The Markdown report from ``results.json``'s content."""
    p = r["parameters"]["plane"]
    a, i, lp = p["apf"], p["iapf"], p["loop"]
    b = lambda name: block(name, r)  # noqa: E731
    lines = [
        "# Reproduction of Tang et al. 2021, section 4",
        "",
        "Generated by `citrus-planner reproduce` (`app.repro.reproduce`). Every number below comes",
        "from the service's own field functions and planning loop, and is in `results.json`.",
        "Every run is the field alone (no RRT fallback). Choices and differences are explained in",
        "`docs/reproduction.md`.",
        "",
        f"Machine: {r['meta']['machine']}. The paper: Intel i7-9700F, 16 GB, Python 3 on Windows 10.",
        "",
        "## Parameters of the plane experiments (sections 4.2-4.3)",
        "",
        f"* Fields (Table 3, d_0 = {a['d_0']:g} from Tables 4-5): APF k_a = {a['k_a']:g},"
        f" k_r = {a['k_r']:g}; IAPF k_a = {i['k_a']:g}, U_a,max = {i['u_a_max']:g},"
        f" k_a1 = {i['k_a1']:g}, k_a2 = {i['k_a2']:g}, U_r,max = {i['u_r_max']:g},"
        f" k_r1 = {i['k_r1']:g}, k_r2 = {i['k_r2']:g} (k_r3 = {i['k_r3']:.2f}), goal blend"
        f" {i['goal_blend']:g}.",
        f"* Loop (the same for both; only APF has no temporary force): eta = {lp['eta']:g},"
        f" max step = {lp['max_step']:g}, goal tolerance = {lp['goal_tolerance']:g},"
        f" safety margin = {lp['safety_margin']:g}, max iterations = {lp['max_iterations']},"
        f" stall window = {lp['stall_window']}, stall progress = {lp['stall_progress']:g},"
        f" F_t over {lp['escape_distance']:g} units of motion (at most"
        f" {lp['escape_iterations']} iterations) with |F_t| = {lp['escape_gain']:g} |F_a|,"
        f" at most {lp['max_escapes']} escapes, seed {lp['seed']}.",
        "",
        "## Section 4.1: field surfaces and force curves (Figures 7-8)",
        "",
        "* `fig07_potential_surfaces.png`: attractive, repulsive, resultant potential of APF (top,"
        f" repulsion clipped at {surfaces.DISPLAY_CAP:g} for display) and IAPF (bottom); Table 3,"
        f" point obstacle at (3, 3), d_0 = 5 (k_r3 = {r['parameters']['table3_k_r3']:.2f}).",
        "* `fig08_force_curves.png`: |F| against distance for the four force models.",
        "",
        "## Section 4.2: TPNR (Table 4; Figures 9-10)",
        "",
        "* `fig09_tpnr_paths.png`, `fig10_tpnr_curves.png`: the headline case.",
        "",
        b("tpnr"),
        "",
        "The variant with radius 0.5 (the goal outside every influence):",
        "",
        b("tpnr_variant"),
        "",
        "How the obstacle size the paper leaves out decides the picture (d_0 = 2):",
        "",
        b("tpnr_radius"),
        "",
        "Table 3's d_0 = 5 beside Tables 4-5's d_0 = 2:",
        "",
        b("tpnr_d0"),
        "",
        "## Section 4.3: LMT (Table 5; Figures 11-12)",
        "",
        "* `fig11_lmt_paths.png`, `fig12_lmt_curves.png`.",
        "",
        b("lmt"),
        "",
        "## Section 4.4: EC63M (Table 6; Figure 13 and Table 7)",
        "",
        "* `fig13_ec63m.png`: joint trajectories and per-capsule clearance of APF and IAPF.",
        "* Settings: the service's `apf_defaults()` and `iapf_defaults()`, fallback off;"
        " scenario `paper_table6()`. Joint error: where the field stopped (the paper's Table 7"
        " quantity); after the certified exact finish the returned path ends on the goal.",
        "",
        b("table7"),
        "",
        "### Table 7 under other loop settings",
        "",
        b("sensitivity"),
        "",
        "### The paper's 45.41 % error reduction",
        "",
        b("claims"),
        "",
        "### Timings",
        "",
        b("timings"),
        "",
        b("timings_sensitivity"),
        "",
        "## What each part of IAPF buys",
        "",
        b("many_arm"),
        "",
        b("many_table6"),
        "",
        b("many_plane"),
        "",
        b("timings_many"),
        "",
        f"### An arm case where the field stalls and F_t frees it (`{ablation.ESCAPE_FIGURE}`)",
        "",
        b("escape_case"),
        "",
        "\n".join(cycle_repro.render(r["table8"])),
        "## Figure 17 (the real robot)",
        "",
        f"Not reproducible here: {r['fig17']['cannot']}. Nearest: {r['fig17']['nearest']}.",
        "",
        b("timings_fig17"),
        "",
    ]
    return "\n".join(lines)


__all__ = ["BLOCKS", "FIGURES", "REPORT", "RESULTS", "block", "claims", "load_results", "render",
           "reproduce"]
