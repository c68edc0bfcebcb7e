"""Benchmark of the motion layer (issues 7 and 14): the timed motion, before and after, in one run.

Run from the repository root (a few minutes on a loaded 2-core machine):

    .venv/bin/python bench/bench_timing.py [--reps 7] [--seeds 20] [--before 2fefaa2]

It prints the commit it ran on and the load, then, for the paper's Table 6 scene, seeded
random canopies (``scenarios.random_canopy``, the seeds of bench_core) and one big scene (a
canopy with 2000 extra spheres around the arm), for each reached plan:

- the request's timing as the service runs it (``pipeline.time_path``: smoothing, then the
  timed motion with coal's check of what is executed) with this tree's code and with the
  code of ``--before`` (loaded from git into this process: ``toppra``, coal on every obstacle,
  the Python loops), on the same path: waypoints after smoothing, duration (s) before/after
  and their ratio, cost (ms, median over ``--reps`` runs after a warm-up) before/after and the
  ratio after/before;
- for the new motion: the largest velocity and acceleration ratios to the limits sampled every
  millisecond (the issue's bound: 1.001) and the least coal clearance (the validator's checker,
  every obstacle) of the executed motion every 2 mm of arm travel between 1 ms samples;
- TOPP-RA alone on the same grids: ``toppra`` against ``motion.topp`` (ms per solve and the
  largest relative difference of the durations);
- for the canopies, the straight approach to a fruit at the goal's tool point (with its stem):
  ``plan_approach``'s cost, the line-deviation bound and its FK samples, the first-order bound
  of ``--before`` on the same motion and its samples.

Nothing is asserted: the figures are for reading (docs/motion.md quotes them).
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import subprocess
import sys
import time
import types
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import toppra  # noqa: E402  (the test extra: the "before" and the independent check)
import toppra.algorithm  # noqa: E402
import toppra.constraint  # noqa: E402

from app.core.collision.scene import Scene  # noqa: E402
from app.core.collision.validate import CollisionChecker  # noqa: E402
from app.core.errors import FruitUnreachableError, GoalInCollisionError  # noqa: E402
from app.core.model.robot import load_robot  # noqa: E402
from app.core.motion import timing, topp  # noqa: E402
from app.core.motion.approach import plan_approach, trajectory_line_deviation  # noqa: E402
from app.core.motion.pipeline import MotionOptions, time_path  # noqa: E402
from app.core.planning.planner import plan  # noqa: E402
from app.core.scenarios import paper_table6, random_canopy  # noqa: E402

BEFORE = "2fefaa2"
"""The last commit whose timing ran toppra (issue 14's measurements)."""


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


def old_module(rev: str, path: str, name: str) -> types.ModuleType:
    """``path`` as it was at ``rev``, loaded as module ``name`` (its imports are this tree's:
    only the motion modules changed, except ``motion.checks``, which is taken from ``rev``
    too while it loads: the kernel loops it held for the old timing are gone since)."""
    import app.core.motion as motion

    saved = motion.checks
    motion.checks = _old_source_module(rev, "app/core/motion/checks.py", name + "_checks",
                                       nocache=True)
    try:
        # uncached too: a module of ``rev`` with cached kernels (approach.py's since issue 14's
        # compiled trace) is no file numba can cache beside
        return _old_source_module(rev, path, name, nocache=True)
    finally:
        motion.checks = saved


def _old_source_module(rev: str, path: str, name: str, nocache: bool = False):
    src = subprocess.run(["git", "show", f"{rev}:{path}"], cwd=ROOT, capture_output=True,
                         text=True, check=True).stdout
    if nocache:  # numba caches only functions of a file on disk
        src = src.replace("@njit(cache=True)", "@njit").replace("@njit(cache=True, ", "@njit(")
    mod = types.ModuleType(name)
    mod.__file__ = f"{rev}:{path}"
    sys.modules[name] = mod
    exec(compile(src, mod.__file__, "exec"), mod.__dict__)
    return mod


def load() -> str:
    return f"load {os.getloadavg()[0]:.2f}" if hasattr(os, "getloadavg") else "load n/a"


def median_ms(fn, reps: int):
    fn()
    out, spans = None, []
    for _ in range(reps):
        t0 = time.perf_counter()
        out = fn()
        spans.append((time.perf_counter() - t0) * 1e3)
    return out, float(np.median(spans))


def old_time_path(old, robot, scene, waypoints):
    """``pipeline.time_path`` as it was: one checker, smoothing, the timed motion."""
    checker = old.MotionChecker(robot, scene, influence=0.06)
    path = old.smooth_path(robot, checker, waypoints)
    return old.time_parameterize(robot, path, checker=checker)


def sampled_ratios(traj):
    _, _, qd, qdd = traj.sample_dense(1e-3)
    return (float(np.max(np.abs(qd) / traj.velocity_limit)),
            float(np.max(np.abs(qdd) / traj.acceleration_limit)))


def executed_clearance(robot, scene, traj, travel=0.002):
    """Least coal clearance (every obstacle, the validator's checker) of the executed motion,
    every ``travel`` m of arm motion between its 1 ms samples."""
    checker = CollisionChecker(robot, scene)
    _, q, _, _ = traj.sample_dense(1e-3)
    moves = np.abs(np.diff(q, axis=0)) @ robot.chain.reach
    qs = [q[0]]
    for a, b, m in zip(q[:-1], q[1:], moves):
        for s in np.linspace(0.0, 1.0, max(1, int(math.ceil(m / travel))) + 1)[1:]:
            qs.append(a + s * (b - a))
    return min(checker.clearance(x) for x in qs)


def big_scene(robot, sc, waypoints, seed=0):
    """``sc``'s canopy plus ``count`` spheres (r 1-2 cm) in the arm's reach, none within 3 cm
    of the arm's capsules along the planned path (so the same path stays free)."""
    from app.core.collision.geometry import chain_arrays
    from app.core.collision.validate import swept_filter

    count = 2000 - len(sc.scene)
    rng = np.random.default_rng(seed)
    centre = robot.chain.placement[0][:3, 3]
    pts = centre + rng.uniform(-1.0, 1.0, (4 * count, 3)) * robot.max_reach
    pts[:, 2] = np.abs(pts[:, 2] - centre[2]) + centre[2]  # above the mounting plane
    rows = np.hstack([pts, pts, rng.uniform(0.01, 0.02, (len(pts), 1))])
    near = np.zeros(len(rows), dtype=bool)
    dense, _ = timing._densify(np.asarray(waypoints), 0.02)
    swept_filter(chain_arrays(robot.chain), robot.chain.cap_radius, robot.chain.reach,
                 np.ascontiguousarray(dense), np.ascontiguousarray(rows), 0.03, near)
    extra = np.hstack([pts[~near][:count], rows[~near][:count, 6:7]])
    return Scene.from_primitives(np.vstack([sc.scene.spheres(), extra]), sc.scene.segments())


def toppra_x(traj, vlim, alim):
    """toppra (the library) on the new trajectory's spline and grid: x = sd^2."""
    c, h = traj.coef, traj.breaks[-1] - traj.breaks[-2]
    knots = np.vstack([c[3], ((c[0, -1] * h + c[1, -1]) * h + c[2, -1]) * h + c[3, -1]])
    spline = toppra.SplineInterpolator(traj.breaks, knots, bc_type="natural")
    algo = toppra.algorithm.TOPPRA(
        [toppra.constraint.JointVelocityConstraint(np.column_stack([-vlim, vlim])),
         toppra.constraint.JointAccelerationConstraint(np.column_stack([-alim, alim]))],
        spline, gridpoints=traj.grid_s, parametrizer="ParametrizeConstAccel")
    _, sd, _ = algo.compute_parameterization(0.0, 0.0)
    return None if sd is None else np.asarray(sd) ** 2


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
    ap.add_argument("--reps", type=int, default=7, help="timed runs per case (after a warm-up)")
    ap.add_argument("--seeds", type=int, default=20, help="random canopies (seeds 0..N-1)")
    ap.add_argument("--before", default=BEFORE, help="the revision to compare with")
    args = ap.parse_args()

    t0 = time.perf_counter()
    robot = load_robot()
    old = old_module(args.before, "app/core/motion/timing.py", "bench_old_timing")
    old_approach = old_module(args.before, "app/core/motion/approach.py", "bench_old_approach")
    cases = [(sc.name, sc) for sc in [paper_table6()] + [random_canopy(s)
                                                          for s in range(args.seeds)]]
    plans = []
    for name, sc in cases:
        res = plan(robot, sc.scene, sc.start, sc.goal, validate=False)
        if res.reached:
            plans.append((name, sc.scene, res.waypoints, sc))
        else:
            print(f"{name[:28]:28s} not reached ({res.reason.value}): nothing to time")
    big = next(p for p in plans if p[0].startswith("random_canopy"))
    plans.append((f"{big[0][:16]} at 2000 prims", big_scene(robot, big[3], big[2]), big[2], big[3]))
    opts = MotionOptions()
    time_path(robot, plans[0][1], plans[0][2], opts)  # compile once
    old_time_path(old, robot, plans[0][1], plans[0][2])
    print(f"commit {git_commit()}, before = {args.before}")
    print(f"python {platform.python_version()}, numpy {np.__version__}, {os.cpu_count()} cores, "
          f"{load()}, warm-up {time.perf_counter() - t0:.1f} s\n")

    head = (f"{'case':30s} {'W':>3s} {'T before':>8s} {'T after':>8s} {'T a/b':>7s} "
            f"{'ms before':>9s} {'ms after':>8s} {'cost a/b':>8s} {'v/vmax':>8s} "
            f"{'a/amax':>8s} {'clear mm':>8s} {'toppra ms':>9s} {'topp ms':>7s} {'|dT|/T':>8s}")
    print(head)
    print("-" * len(head))
    before_ms, after_ms, t_ratio, worst, solve = [], [], [], [0.0, 0.0], [[], []]
    for name, scene, wp, _sc in plans:
        new, ms_new = median_ms(lambda: time_path(robot, scene, wp, opts)[0], args.reps)
        was, ms_old = median_ms(lambda: old_time_path(old, robot, scene, wp), args.reps)
        v, a = sampled_ratios(new)
        worst = [max(worst[0], v), max(worst[1], a)]
        clear = executed_clearance(robot, scene, new)
        vlim, alim = new.velocity_limit, new.acceleration_limit
        x_lib, ms_lib = median_ms(lambda: toppra_x(new, vlim, alim), args.reps)
        x_own, ms_own = median_ms(lambda: topp.profile(new.breaks, new.coef, new.grid_s,
                                                       new.grid_piece, vlim, alim), args.reps)
        dT = math.nan
        if x_lib is not None and x_own is not None and new.method == timing.TOPPRA_SPLINE:
            for x in (x_lib, x_own):
                x[0] = x[-1] = 0.0
            t_lib = timing._times_of(new.grid_s, x_lib)[0][-1]
            dT = abs(timing._times_of(new.grid_s, x_own)[0][-1] - t_lib) / t_lib
            solve[0].append(ms_lib)
            solve[1].append(ms_own)
        before_ms.append(ms_old)
        after_ms.append(ms_new)
        t_ratio.append(new.duration / was.duration)
        print(f"{name[:30]:30s} {len(new.waypoints):3d} {was.duration:8.3f} {new.duration:8.3f} "
              f"{new.duration / was.duration:7.4f} {ms_old:9.1f} {ms_new:8.1f} "
              f"{ms_new / ms_old:8.3f} {v:8.5f} {a:8.5f} {clear * 1e3:8.1f} {ms_lib:9.2f} "
              f"{ms_own:7.3f} {dT:8.1e}")
    b, a_ = np.array(before_ms), np.array(after_ms)
    print(f"\ntiming cost per request after/before: median {np.median(a_ / b):.3f}, "
          f"sum {a_.sum() / b.sum():.3f} ({a_.sum():.0f} / {b.sum():.0f} ms over {len(b)}); "
          f"the big scene {a_[-1]:.0f} / {b[-1]:.0f} ms")
    print(f"durations after/before: {min(t_ratio):.4f} to {max(t_ratio):.4f} "
          f"(median {np.median(t_ratio):.4f})")
    print(f"TOPP-RA per solve: toppra {np.median(solve[0]):.2f} ms, motion.topp "
          f"{np.median(solve[1]):.3f} ms (median), ratio {np.median(np.array(solve[1]) / np.array(solve[0])):.3f}")
    print(f"largest sampled ratio to the limits (1 ms): velocity {worst[0]:.6f}, "
          f"acceleration {worst[1]:.6f}  (issue bound 1.001); {load()}\n")

    print(f"{'approach case':30s} {'ms':>6s} {'tried':>5s} {'T (s)':>6s} {'dev mm':>7s} "
          f"{'FK':>5s} {'old dev mm':>10s} {'old FK':>6s}")
    a_ms = []
    for name, sc in cases[1:]:
        scene, fruit, approach, allowed = fruit_scene(robot, sc)
        try:
            p, ms = median_ms(lambda: plan_approach(robot, scene, fruit, approach, sc.start,
                                                    allowed=allowed), max(1, args.reps // 3))
        except (FruitUnreachableError, GoalInCollisionError) as exc:  # an outcome to report
            print(f"{name[:30]:30s} {type(exc).__name__}: {str(exc)[:80]}")
            continue
        a_ms.append(ms)
        p0, p1 = p.pregrasp_pose.translation, p.grasp_pose.translation
        counts = {}
        dev = trajectory_line_deviation(robot, p.approach, p0, p1, counts=counts)
        old_dev = old_approach.trajectory_line_deviation(robot, p.approach, p0, p1)
        qu = p.approach.executed
        vel, acc = timing.peaks(qu)
        h, reach = qu.intervals, robot.chain.reach
        old_fk = 1 + int(np.maximum(1, np.ceil(np.maximum(
            (vel @ reach) * h / 2e-4, h * np.sqrt((acc @ reach) / (8.0 * 2e-4))))).sum())
        print(f"{name[:30]:30s} {ms:6.1f} {p.candidates_tried:5d} {p.approach.duration:6.3f} "
              f"{dev * 1e3:7.3f} {counts['samples']:5d} {old_dev * 1e3:10.3f} {old_fk:6d}")
    print(f"\nplan_approach: median {np.median(a_ms):.1f} ms; {load()}")


if __name__ == "__main__":
    main()
