"""Benchmark of the picking cycle against issue 5's "Numbers to reach".

Run from the repository root (a few seconds):

    .venv/bin/python bench/bench_cycle.py [--reps 50]

It plans the whole three-fruit cycle of ``examples/citrus_tree_cycle.json`` (nine motions:
picking, releasing and initialization for each fruit, every one validated with coal) with
``iapf_defaults()``, ``--reps`` times after a warm-up, and prints the commit, the machine's load,
and as median / p90 over the runs: the wall time of ``plan_cycle`` (order, IK, nine plans,
validation: the figure the target is about), the sum of the motions' planning times, the IK
time, and per motion its iterations, planning and validation time. Nothing is asserted; the
target (<= 50 ms on the 2-core development machine, every motion validated) stands beside the
figure with ``met`` or ``MISSED``.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from bench_core import git_commit, load, mp  # noqa: E402

from app.api.convert import load_cycle_request, plan_cycle_request, scene  # noqa: E402
from app.core.cycle import MotionKind  # noqa: E402
from app.core.motion.pipeline import MotionOptions  # noqa: E402
from app.core.planning.planner import warm_up  # noqa: E402
from app.core.model.robot import load_robot  # noqa: E402

TARGET_CYCLE_MS = 50.0
EXAMPLE = ROOT / "examples" / "citrus_tree_cycle.json"


def verdict(value: float, target: float) -> str:
    return "met" if value <= target else "MISSED"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--reps", type=int, default=50, help="timed cycles (default 50)")
    args = parser.parse_args(argv)

    print(f"commit {git_commit()}")
    print(f"{os.cpu_count()} cores, {load()}, Python {platform.python_version()},"
          f" numpy {np.__version__}")
    t0 = time.perf_counter()
    robot = load_robot()
    warm_up()
    request = load_cycle_request(EXAMPLE)  # no planner block: iapf_defaults()
    tree = scene(request.scene)
    first = plan_cycle_request(robot, request)
    print(f"warm-up {(time.perf_counter() - t0):.1f} s (robot, kernels, one cycle)")
    print(f"tree: {tree.n_spheres} spheres, {tree.n_segments} segments,"
          f" {len(request.fruits)} fruits, order {request.order}")

    # issue 5's figure: the nine transfer plans with their validation (no approach lines, no
    # timing); then the whole motion as the service returns it (issue 7: approach, retreat,
    # every motion timed)
    bare = MotionOptions(approach_distance=0.0, timing=False)
    plain = [plan_cycle_request(robot, request, options=bare) for _ in range(max(args.reps, 1))]
    results = [plan_cycle_request(robot, request) for _ in range(max(args.reps, 1))]
    pw = [r.wall_time_ms for r in plain]
    print(f"\nplanning only (nine validated plans + IK, no approach lines, no timing), {len(plain)} runs:")
    print(f"  wall time of plan_cycle   {mp(pw)} ms   target <= {TARGET_CYCLE_MS:g} ms:"
          f" {verdict(float(np.median(pw)), TARGET_CYCLE_MS)} (median),"
          f" {verdict(float(np.percentile(pw, 90)), TARGET_CYCLE_MS)} (p90)")
    print(f"  every motion reached: {sum(all(m.reached for m in r.motions) for r in plain)} / {len(plain)}")
    print(f"\nwith approach and retreat at each fruit and every motion timed (as served):")
    walls = [r.wall_time_ms for r in results]
    plans = [r.planning_time_ms for r in results]
    iks = [r.ik_time_ms for r in results]
    reached = [all(m.reached for m in r.motions) and len(r.motions) == 3 * len(request.fruits)
               for r in results]
    print(f"\nwhole cycle, {len(results)} runs ({load()}):")
    print(f"  wall time of plan_cycle   {mp(walls)} ms   (the {TARGET_CYCLE_MS:g} ms target is"
          " the planning's, above; timing adds ~7 ms a motion, the approach lines ~13 ms a fruit)")
    print(f"  sum of the nine plans     {mp(plans)} ms")
    print(f"  IK of the three fruits    {mp(iks)} ms")
    print(f"  every motion reached and validated: {sum(reached)} / {len(results)} runs;"
          f" picked {list(first.picked)}, skipped {list(first.skipped)}")
    print(f"  motion time of the cycle  {first.motion_time_s:.2f} s (the arm's execution, which"
          f" the paper argues dominates planning)")

    print("\nper motion (median / p90 over the runs):")
    print(f"  {'fruit':8s} {'motion':15s} {'iterations':>10s} {'planning ms':>14s}"
          f" {'validation ms':>14s} {'min clear mm':>12s}")
    for fc in first.fruits:
        for kind in MotionKind:
            rows = [r.fruit(fc.index).motion(kind) for r in results]
            rows = [m for m in rows if m is not None]
            if not rows:
                continue
            me = rows[0].metrics
            print(f"  citrus {fc.index + 1} {kind.value:15s} {me.iterations:10d}"
                  f" {mp([m.metrics.planning_time_ms for m in rows]):>14s}"
                  f" {mp([m.metrics.validation_time_ms for m in rows]):>14s}"
                  f" {me.min_clearance_m * 1000:12.1f}")
        totals = [r.fruit(fc.index).planning_time_ms for r in results]
        print(f"  citrus {fc.index + 1} {'(three motions)':15s} {'':10s} {mp(totals):>14s}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
