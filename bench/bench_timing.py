"""Benchmark of the motion layer (issue 7): time parameterisation and the straight approach.

Run from the repository root (about half a minute):

    .venv/bin/python bench/bench_timing.py [--reps 20] [--seeds 20]

It prints the commit it ran on, then for the paper's Table 6 scene and seeded random canopies
(``scenarios.random_canopy``, the same seeds as bench_core), for each reached IAPF plan:

- the raw path (the planner's validated waypoints) and the smoothed one (``smooth_path``):
  waypoints, motion duration (s, ``Trajectory.duration``), the cost of ``smooth_path`` and of
  ``time_parameterize`` with the coal re-check (ms, median / p90 over ``--reps`` runs after a
  warm-up), the exact time scale applied after TOPP-RA, knot refinements and the method;
- the largest velocity and acceleration ratios to the limits found by sampling every
  millisecond (never above 1.001: the issue's bound) and the closed-form peaks;
- for the canopies, the straight approach (``plan_approach``) to a fruit at the goal's tool
  point with its stem: cost, approach duration and the tool's line-deviation bound.

Nothing is asserted: the figures are for reading (docs/motion.md quotes them).
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import toppra  # noqa: E402

from app.core.motion.approach import plan_approach  # noqa: E402
from app.core.errors import FruitUnreachableError, GoalInCollisionError  # noqa: E402
from app.core.planning.planner import plan  # noqa: E402
from app.core.model.robot import load_robot  # noqa: E402
from app.core.scenarios import paper_table6, random_canopy  # noqa: E402
from app.core.collision.scene import Scene  # noqa: E402
from app.core.motion.timing import smooth_path, time_parameterize  # noqa: E402


def git_commit() -> str:
    """Short commit hash, plus the tracked files under app/ changed since it."""
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                              capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "app"], cwd=ROOT,
                               capture_output=True, text=True, check=True).stdout.split("\n")
    except (OSError, subprocess.CalledProcessError) as exc:
        return f"unknown ({exc})"
    changed = [line[3:] for line in dirty if line.strip() and not line.startswith("??")]
    return head + (f" + uncommitted changes in {', '.join(changed)}" if changed else "")


def mp(values, fmt: str = ".1f") -> str:
    v = np.asarray(values, dtype=float)
    if not len(v):
        return "n/a"
    return f"{np.percentile(v, 50):{fmt}} / {np.percentile(v, 90):{fmt}}"


def load() -> str:
    return f"load {os.getloadavg()[0]:.2f}" if hasattr(os, "getloadavg") else "load n/a"


def timed_runs(fn, reps: int):
    fn()
    out, spans = None, []
    for _ in range(reps):
        t0 = time.perf_counter()
        out = fn()
        spans.append((time.perf_counter() - t0) * 1e3)
    return out, spans


def sampled_ratios(robot, traj):
    _, _, qd, qdd = traj.sample_dense(1e-3)
    return (float(np.max(np.abs(qd) / traj.velocity_limit)),
            float(np.max(np.abs(qdd) / traj.acceleration_limit)))


def fruit_scene(robot, sc):
    """The canopy plus a fruit (r 0.04 m) at the goal's tool point and its stem."""
    M = robot.tool_pose(sc.goal)
    fruit = np.array(M.translation)
    spheres = np.vstack([sc.scene.spheres(), [[*fruit, 0.04]]])
    top = fruit + [0.0, 0.0, 0.04]
    segments = np.vstack([sc.scene.segments(), [[*top, *(top + [0.01, 0.0, 0.08]), 0.004]]])
    scene = Scene.from_primitives(spheres, segments)
    return scene, fruit, np.array(M.rotation[:, 2]), [len(spheres) - 1, len(scene) - 1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--reps", type=int, default=20, help="timed runs per case (after a warm-up)")
    ap.add_argument("--seeds", type=int, default=20, help="random canopies (seeds 0..N-1)")
    args = ap.parse_args()

    t0 = time.perf_counter()
    robot = load_robot()
    warm = paper_table6()
    plan(robot, warm.scene, warm.start, warm.goal)
    smooth_path(robot, warm.scene, np.array([warm.start, warm.goal]))
    print(f"commit {git_commit()}")
    print(f"python {platform.python_version()}, numpy {np.__version__}, toppra "
          f"{getattr(toppra, '__version__', '0.6.x')}, {os.cpu_count()} cores, {load()}, "
          f"warm-up {time.perf_counter() - t0:.1f} s")
    print(f"limits: velocity {np.round(robot.velocity_limit, 3).tolist()} rad/s (URDF), "
          f"acceleration {robot.acceleration_limit.tolist()} rad/s^2 (robots/ec63m.toml)\n")

    cases = [paper_table6()] + [random_canopy(s) for s in range(args.seeds)]
    head = (f"{'case':28s} {'path':6s} {'W':>4s} {'T (s)':>7s} {'smooth ms':>11s} "
            f"{'timing ms':>11s} {'scale':>7s} {'ref':>3s} {'method':>13s} "
            f"{'v/vmax':>8s} {'a/amax':>8s} {'dev rad':>7s}")
    print(head)
    print("-" * len(head))
    totals = {"raw": [], "smoothed": []}
    costs = {"raw": [], "smoothed": [], "smooth": []}
    worst = [0.0, 0.0]
    for sc in cases:
        res = plan(robot, sc.scene, sc.start, sc.goal)
        if not res.reached:
            print(f"{sc.name[:28]:28s} not reached ({res.reason.value}): nothing to time")
            continue
        smoothed, s_ms = timed_runs(lambda: smooth_path(robot, sc.scene, res.waypoints), args.reps)
        costs["smooth"] += s_ms
        for label, wp, extra in (("raw", res.waypoints, "-"), ("smoothed", smoothed, mp(s_ms))):
            traj, t_ms = timed_runs(lambda: time_parameterize(robot, wp, scene=sc.scene),
                                    args.reps)
            v, a = sampled_ratios(robot, traj)
            worst = [max(worst[0], v), max(worst[1], a)]
            totals[label].append(traj.duration)
            costs[label] += t_ms
            print(f"{sc.name[:28]:28s} {label[:6]:6s} {len(wp):4d} {traj.duration:7.3f} "
                  f"{extra:>11s} {mp(t_ms):>11s} {traj.time_scale:7.4f} {traj.refinements:3d} "
                  f"{traj.method:>13s} {v:8.5f} {a:8.5f} {traj.deviation_bound:7.4f}")
    print()
    for label in ("raw", "smoothed"):
        d = totals[label]
        print(f"{label:9s} motions: duration median {np.median(d):.3f} s, max {np.max(d):.3f} s,"
              f" sum {np.sum(d):.2f} s over {len(d)}; time_parameterize {mp(costs[label])} ms")
    print(f"smooth_path: {mp(costs['smooth'])} ms")
    print(f"largest sampled ratio to the limits (1 ms): velocity {worst[0]:.6f}, "
          f"acceleration {worst[1]:.6f}  (issue bound 1.001)\n")

    print(f"{'approach case':28s} {'ms':>11s} {'tried':>5s} {'T (s)':>6s} {'dev mm':>7s} "
          f"{'clear mm':>8s}")
    a_ms = []
    for sc in cases[1:]:
        scene, fruit, approach, allowed = fruit_scene(robot, sc)
        try:
            p, spans = timed_runs(lambda: plan_approach(robot, scene, fruit, approach, sc.start,
                                                        allowed=allowed), max(1, args.reps // 4))
        except (FruitUnreachableError, GoalInCollisionError) as exc:  # an outcome to report
            print(f"{sc.name[:28]:28s} {type(exc).__name__}: {str(exc)[:80]}")
            continue
        a_ms += spans
        print(f"{sc.name[:28]:28s} {mp(spans):>11s} {p.candidates_tried:5d} "
              f"{p.approach.duration:6.3f} {p.line_deviation * 1e3:7.3f} "
              f"{p.min_clearance * 1e3:8.1f}")
    print(f"\nplan_approach: {mp(a_ms)} ms; {load()}")


if __name__ == "__main__":
    main()
