"""Hard-scene benchmark for issue 8: IAPF, RRT-Connect and IAPF with the RRT-Connect fallback.

Run from the repository root (about a minute):

    .venv/bin/python bench/bench_hard.py            # --scenes 50 --budget-ms 200 --reps 1

Scenes: ``random_canopy(seed, n_spheres=40, n_segments=12)`` for seeds 0.. (issue 8: 40
foliage spheres of 3-10 cm and a dozen thin branches, 5-15 mm, in front of the EC63M; start
and goal more than 1 cm clear by coal; only pairs whose straight joint-space line collides,
checked with coal every 5 mm of arm motion). Each scene is planned, side by side in one run
and interleaved per scene, by

  (a) IAPF alone: ``plan`` with ``iapf_defaults()`` and the budget as ``time_budget_s``;
  (b) RRT-Connect alone: ``plan_fallback`` (search, shortcuts, coal validation) with the budget;
  (c) IAPF, then, when it ends ``not_reached``, ``plan_fallback`` on what is left of the budget
      (wall time of both together is what is counted).

Success is a ``reached`` result within the budget (a reached result that took longer than the
budget counts as a failure: the validation is not cut by the clock and may overrun it).
Planning time is wall time around the calls, over every scene (failures included). Every
returned path is re-checked densely with coal (``CollisionChecker``, a sample at least every
2 mrad of joint motion on every segment) and the colliding ones are counted: there must be none.
Nothing is asserted; the figures stand beside the issue's targets.
"""

from __future__ import annotations

import argparse
from dataclasses import asdict
import collections
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from app.core.planning import rrt as fallback  # noqa: E402
from app.core.planning.rrt import RRTSettings, plan_fallback  # noqa: E402
from app.core.planning.planner import plan, warm_up  # noqa: E402
from app.core.model.robot import load_robot  # noqa: E402
from app.core.scenarios import random_canopy  # noqa: E402
from app.core.settings import iapf_defaults, with_overrides  # noqa: E402
from app.core.collision.validate import CollisionChecker  # noqa: E402

TARGET_SUCCESS = 0.99
TARGET_MEDIAN_MS = 10.0
TARGET_P99_MS = 100.0
DENSE_STEP = 0.002


def git_commit() -> str:
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                              capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "app", "bench"], cwd=ROOT,
                               capture_output=True, text=True, check=True).stdout.split("\n")
    except (OSError, subprocess.CalledProcessError) as exc:
        return f"unknown ({exc})"
    changed = [line[3:] for line in dirty if line.strip()]
    return head + (f" + uncommitted changes in {', '.join(changed)}" if changed else "")


def load() -> str:
    return f"load {os.getloadavg()[0]:.2f}" if hasattr(os, "getloadavg") else "load n/a"


def pct(values, p: float) -> float:
    return float(np.percentile(np.asarray(values, dtype=float), p)) if len(values) else float("nan")


def dense_min_clearance(robot, scene, path: np.ndarray, step: float = DENSE_STEP) -> float:
    """Coal clearance at samples at most ``step`` rad apart along every segment of ``path``."""
    checker = CollisionChecker(robot, scene)
    lowest = np.inf
    for a, b in zip(path[:-1], path[1:]):
        k = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
        for t in np.linspace(0.0, 1.0, k + 1):
            lowest = min(lowest, checker.clearance(a + t * (b - a)))
    if len(path) == 1:
        lowest = checker.clearance(path[0])
    return lowest


class Outcome:
    __slots__ = ("reached", "ms", "path", "label", "detail")

    def __init__(self, reached, ms, path, label, detail=()):
        self.reached, self.ms, self.path, self.label, self.detail = reached, ms, path, label, detail


def run_iapf(robot, sc, budget_s) -> Outcome:
    settings = with_overrides(iapf_defaults(), time_budget_s=budget_s, fallback=False)
    t = time.perf_counter()
    r = plan(robot, sc.scene, sc.start, sc.goal, settings)
    ms = (time.perf_counter() - t) * 1e3
    label = "iapf" if r.reached else f"not_reached ({r.reason.value})"
    return Outcome(r.reached, ms, r.waypoints, label)


def run_rrt(robot, sc, budget_s, rrt) -> Outcome:
    t = time.perf_counter()
    r = plan_fallback(robot, sc.scene, sc.start, sc.goal, rrt, budget_s)
    ms = (time.perf_counter() - t) * 1e3
    label = "rrt_connect" if r.reached else f"not_reached ({r.reason.value})"
    return Outcome(r.reached, ms, r.path, label,
                   (r.search_time_ms, r.shortcut_time_ms, r.validation_time_ms, r.nodes))


def run_combined(robot, sc, budget_s, rrt) -> Outcome:
    """The product's default: ``plan`` with IAPF and its fallback under one budget."""
    settings = with_overrides(iapf_defaults(), time_budget_s=budget_s, rrt=asdict(rrt))
    t = time.perf_counter()
    r = plan(robot, sc.scene, sc.start, sc.goal, settings)
    ms = (time.perf_counter() - t) * 1e3
    label = r.planner if r.reached else f"not_reached ({r.reason.value})"
    return Outcome(r.reached, ms, r.waypoints, label)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenes", type=int, default=50, help="seeds 0..N-1 (default 50)")
    ap.add_argument("--budget-ms", type=float, default=200.0, help="time budget per plan")
    ap.add_argument("--reps", type=int, default=1,
                    help="timed runs per scene and planner; the median time is kept")
    ap.add_argument("--per-scene", action="store_true", help="print one row per scene")
    args = ap.parse_args(argv)
    budget_s = args.budget_ms / 1e3
    rrt = RRTSettings()

    t_start = time.perf_counter()
    print("citrus-planner hard-scene benchmark (issue 8)")
    print(f"commit {git_commit()}")
    print(f"{platform.machine()}, {os.cpu_count()} cores, {load()}, Python"
          f" {platform.python_version()}, numpy {np.__version__}")
    t = time.perf_counter()
    robot = load_robot()
    warm_up()
    fallback.warm_up()
    print(f"warm-up (robot, numba kernels): {time.perf_counter() - t:.1f} s")

    t = time.perf_counter()
    scenes = [random_canopy(seed, n_spheres=40, n_segments=12) for seed in range(args.scenes)]
    straight = [float(np.linalg.norm(s.goal - s.start)) for s in scenes]
    print(f"{len(scenes)} scenes random_canopy(seed, n_spheres=40, n_segments=12), seeds"
          f" 0-{len(scenes) - 1}, straight line blocked in all (coal); generated in"
          f" {time.perf_counter() - t:.1f} s; straight start-goal distance median"
          f" {pct(straight, 50):.2f} rad (p90 {pct(straight, 90):.2f})")
    print(f"budget {args.budget_ms:g} ms per plan; RRT settings: {rrt}")

    configs = {
        "(a) IAPF": lambda sc: run_iapf(robot, sc, budget_s),
        "(b) RRT-Connect": lambda sc: run_rrt(robot, sc, budget_s, rrt),
        "(c) IAPF + RRT-Connect": lambda sc: run_combined(robot, sc, budget_s, rrt),
    }
    # one untimed run of each on a scene outside the set: first calls pay one-time costs
    # (numba's first objmode clock read, coal's first distance calls) that a warmed-up
    # service worker does not
    spare = random_canopy(10_000, n_spheres=40, n_segments=12)
    for fn in configs.values():
        fn(spare)
    results: dict[str, list[Outcome]] = {k: [] for k in configs}
    for sc in scenes:
        for name, fn in configs.items():  # interleaved: load bursts hit all three alike
            runs = [fn(sc) for _ in range(args.reps)]
            best = runs[0]
            best.ms = float(np.median([o.ms for o in runs]))
            results[name].append(best)

    t = time.perf_counter()
    colliding = collections.Counter()
    worst = {}
    for name, outs in results.items():
        lows = []
        for sc, o in zip(scenes, outs):
            if o.reached:
                c = dense_min_clearance(robot, sc.scene, o.path)
                lows.append(c)
                if c <= 0.0:
                    colliding[name] += 1
        worst[name] = min(lows) if lows else float("nan")
    dense_s = time.perf_counter() - t

    n = len(scenes)
    names = list(configs)
    w = 24
    print(f"\nresults over {n} scenes ({load()}); times are wall ms over all scenes,"
          f" failures included")
    print(f"  {'':30s}" + "".join(f"{k:>{w}s}" for k in names) + "   target")

    def row(label, cells, target=""):
        print(f"  {label:30s}" + "".join(f"{c:>{w}s}" for c in cells) + f"   {target}")

    ok = {k: [o.reached and o.ms <= args.budget_ms for o in v] for k, v in results.items()}
    row("success within budget", [f"{sum(ok[k])}/{n} ({100 * sum(ok[k]) / n:.0f}%)" for k in names],
        f">= {100 * TARGET_SUCCESS:.0f}% within {args.budget_ms:g} ms")
    row("reached (any time)", [f"{sum(o.reached for o in results[k])}/{n}" for k in names])
    times = {k: [o.ms for o in v] for k, v in results.items()}
    row("planning time median ms", [f"{pct(times[k], 50):.1f}" for k in names],
        f"<= {TARGET_MEDIAN_MS:g} ms")
    row("planning time p90 ms", [f"{pct(times[k], 90):.1f}" for k in names])
    row("planning time p99 ms", [f"{pct(times[k], 99):.1f}" for k in names],
        f"<= {TARGET_P99_MS:g} ms")
    row("planning time max ms", [f"{max(times[k]):.1f}" for k in names])
    rt = {k: [o.ms for o in v if o.reached] for k, v in results.items()}
    row("time median ms, reached only", [f"{pct(rt[k], 50):.1f}" for k in names])
    lengths = {k: [float(np.linalg.norm(np.diff(o.path, axis=0), axis=1).sum())
                   for o in v if o.reached] for k, v in results.items()}
    row("path length rad median / p90",
        [f"{pct(lengths[k], 50):.2f} / {pct(lengths[k], 90):.2f}" for k in names])
    ratio = {k: [float(np.linalg.norm(np.diff(o.path, axis=0), axis=1).sum()) / s
                 for o, s in zip(results[k], straight) if o.reached] for k in names}
    row("length / straight, median", [f"{pct(ratio[k], 50):.2f}" for k in names])
    wp = {k: [len(o.path) for o in v if o.reached] for k, v in results.items()}
    row("waypoints median", [f"{pct(wp[k], 50):.0f}" for k in names])
    row("colliding paths (dense coal)", [f"{colliding[k]}" for k in names], "0")
    row("min dense clearance mm", [f"{1e3 * worst[k]:.2f}" for k in names], "> 0")
    for k in names:
        labels = collections.Counter(o.label for o in results[k])
        print(f"  {k:30s} outcomes: " + ", ".join(f"{a} {b}" for a, b in labels.most_common()))
    # the same scenes only: where IAPF reached, both path lengths
    both = [(a, b) for a, b in zip(results["(a) IAPF"], results["(b) RRT-Connect"])
            if a.reached and b.reached]
    if both:
        la = [float(np.linalg.norm(np.diff(a.path, axis=0), axis=1).sum()) for a, _ in both]
        lb = [float(np.linalg.norm(np.diff(b.path, axis=0), axis=1).sum()) for _, b in both]
        print(f"  on the {len(both)} scenes both (a) and (b) reached: path length median"
              f" IAPF {pct(la, 50):.2f} rad, RRT-Connect {pct(lb, 50):.2f} rad")
    fb_t = [o.ms for o in results["(c) IAPF + RRT-Connect"] if o.label == "iapf+rrt_connect"]
    if fb_t:
        print(f"  (c) where the fallback ran and reached ({len(fb_t)}): total time median"
              f" {pct(fb_t, 50):.1f} ms, p90 {pct(fb_t, 90):.1f} ms")
    st = np.array([o.detail for o in results["(b) RRT-Connect"] if o.reached], dtype=float)
    if len(st):
        print("  (b) stages, median / p99 over reached: "
              + ", ".join(f"{name} {pct(st[:, i], 50):.1f} / {pct(st[:, i], 99):.1f} ms"
                          for i, name in enumerate(("search", "shortcut", "coal validation")))
              + f"; tree nodes {pct(st[:, 3], 50):.0f} / {pct(st[:, 3], 99):.0f}")
    if args.per_scene:
        print(f"\n    {'seed':>4s} {'straight':>8s}" + "".join(f"{k:>30s}" for k in names))
        for i, sc in enumerate(scenes):
            cells = "".join(f"{results[k][i].label[:18]:>20s} {results[k][i].ms:7.1f}ms"
                            for k in names)
            print(f"    {i:4d} {straight[i]:8.2f}{cells}")
    print(f"\n(dense coal check of every returned path: {dense_s:.1f} s; total benchmark"
          f" {time.perf_counter() - t_start:.0f} s, {load()})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
