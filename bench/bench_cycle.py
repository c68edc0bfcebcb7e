"""Benchmarks of the picking cycle: issue 5's "Numbers to reach" and issue 19's harvest.

Run from the repository root:

    .venv/bin/python bench/bench_cycle.py [--reps 50]            # the example tree, seconds
    .venv/bin/python bench/bench_cycle.py --trees 50 [--fruits 4] # harvest, ~2.5 min

``--trees N``: issue 19's benchmark (``harvest``): N seeded synthetic trees of varied density
(``synthetic_tree``), today's cycle (paper mode, given order, the tree refused whole when the
initial preset touches it) beside the new one (direct mode, ``order="fastest"``): the share of
the pickable fruits picked (``pickable``, independent of the cycle), the median and p90
executed seconds per picked fruit, fruits per hour of arm motion, the joint limits' floor
and the gap to it, the planning time per tree, and the targets (>= 95 % picked, <= 15 %
over the floor) with ``met`` or ``MISSED``.

Without ``--trees``:
it plans the whole three-fruit cycle of ``examples/citrus_tree_cycle.json`` (nine motions:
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


# -- issue 19: harvest throughput on synthetic trees --------------------------------------------

DENSITIES = ("sparse", "medium", "dense")


def synthetic_tree(seed: int, fruits: int = 4) -> dict:
    """A seeded tree in front of the robot as a ``/plan/cycle`` body's ``scene`` and ``fruits``.

    ``fruits`` fruits (r 35-45 mm) 0.40-0.52 m in front of the base, spread over y in
    [-0.25, 0.25] and z in [0.35, 0.70] at least 0.11 m apart, each approached from below at
    30-40 degrees in the vertical plane through the base (as on the example tree). The density
    (sparse, medium, dense by ``seed``) sets the leaf clusters (spheres r 0.06-0.14): a crown
    behind the fruits (x 0.62-0.90), clusters between neighbouring fruits (a gap of 3-8 cm
    each side), leaves either side of a third (medium) or two thirds (dense) of the fruits a
    little in front of them, 2.5-5 cm away (fruits inside gaps) and, on dense trees, low
    clusters in front;
    branches (segments r 8-15 mm) run from a leader at x 0.80 towards fruits, passing 3-6 cm
    from a third of them (fruits near branches). Nothing is placed within 2 cm of a fruit.
    """
    rng = np.random.default_rng(seed)
    density = DENSITIES[seed % 3]
    out: list[tuple[np.ndarray, float]] = []
    for _ in range(500):
        if len(out) == fruits:
            break
        p = np.array([rng.uniform(0.40, 0.52), rng.uniform(-0.25, 0.25), rng.uniform(0.35, 0.70)])
        if all(np.linalg.norm(p - q) >= 0.11 for q, _ in out):
            out.append((p, float(rng.uniform(0.035, 0.045))))
    spheres: list[list[float]] = []
    segments: list[dict] = []

    def clear_of_fruits(c, r, gap=0.02):
        return all(np.linalg.norm(c - q) >= r + fr + gap for q, fr in out)

    def add_sphere(c, r):
        if clear_of_fruits(np.asarray(c), r):
            spheres.append([*map(float, c), float(r)])

    n_back = {"sparse": 4, "medium": 7, "dense": 10}[density]
    for _ in range(n_back):  # the crown behind the fruits
        add_sphere([rng.uniform(0.62, 0.90), rng.uniform(-0.35, 0.35), rng.uniform(0.15, 0.80)],
                   rng.uniform(0.10, 0.16))
    between = {"sparse": 0.3, "medium": 0.6, "dense": 0.9}[density]
    for a in range(len(out)):  # clusters between neighbouring fruits
        for b in range(a + 1, len(out)):
            pa, pb = out[a][0], out[b][0]
            if np.linalg.norm(pa - pb) > 0.30 or rng.uniform() > between:
                continue
            mid = 0.5 * (pa + pb) + np.array([rng.uniform(0.0, 0.06), 0.0, 0.0])
            room = 0.5 * np.linalg.norm(pa - pb) - max(out[a][1], out[b][1])
            r = room - rng.uniform(0.03, 0.08)
            if r >= 0.04:
                add_sphere(mid, min(r, 0.14))
    gaps = {"sparse": 0.0, "medium": 0.35, "dense": 0.7}[density]
    for q, fr in out:  # fruits inside gaps: leaves either side, a little in front
        if rng.uniform() >= gaps:
            continue
        r = rng.uniform(0.05, 0.08)
        side = r + fr + rng.uniform(0.025, 0.05)
        tilt = rng.uniform(-0.5, 0.5)
        for sign in (-1.0, 1.0):
            add_sphere(q + np.array([-rng.uniform(0.0, 0.04), sign * side * np.cos(tilt),
                                     sign * side * np.sin(tilt)]), r)
    if density == "dense":  # low clusters in front
        for _ in range(3):
            add_sphere([rng.uniform(0.40, 0.60), rng.uniform(-0.3, 0.3), rng.uniform(0.15, 0.30)],
                       rng.uniform(0.06, 0.10))
    leader = np.array([0.80, rng.uniform(-0.05, 0.05), 0.10])
    segments.append({"start": leader.tolist(), "end": [0.78, float(leader[1]), 0.85],
                     "radius": 0.015})
    for k, (q, fr) in enumerate(out):  # bearing branches towards some fruits
        if k % 3:
            continue
        miss = rng.uniform(0.03, 0.06) + fr
        end = q + np.array([0.0, 0.0, miss]) + np.array([rng.uniform(-0.01, 0.02), 0.0, 0.0])
        root = np.array([0.79, leader[1], np.clip(q[2] + rng.uniform(-0.05, 0.10), 0.2, 0.8)])
        segments.append({"start": root.tolist(), "end": end.tolist(),
                         "radius": float(rng.uniform(0.008, 0.015))})
    fruit_rows = []
    for q, fr in out:
        lift = np.radians(rng.uniform(30.0, 40.0))
        h = q[:2] / np.linalg.norm(q[:2])
        fruit_rows.append({"position": q.tolist(), "radius": fr,
                           "approach": [float(np.cos(lift) * h[0]), float(np.cos(lift) * h[1]),
                                        float(np.sin(lift))]})
    return {"scene": {"spheres": [{"center": s[:3], "radius": s[3]} for s in spheres],
                      "segments": segments},
            "fruits": fruit_rows, "density": density}


def pickable(robot, tree, fruits, index, distance: float = 0.08) -> bool:
    """Whether ``fruits[index]`` has a collision-free grasp with its straight approach, found
    independently of the cycle by the inspection routes' core (``app.core.inspect``, what
    ``/v1/ik`` and ``/v1/check`` answer): over the requested approach and the directions tilted
    15, 30, 45 degrees from it at 8 azimuths (the set ``plan_approach`` tries), some IK branch
    within the limits is free at the grasp (``ik_branches``: the tree, the robot's
    surroundings, its own links) and so is the straight tool line from ``distance`` m back to
    it (``cartesian_line`` from the pre-grasp branch nearest the grasp branch, certified as a
    path by ``check``). The scene: the tree alone (the other fruits gone, the most a cycle can
    hope for)."""
    import pinocchio as pin

    from app.core.errors import FruitUnreachableError
    from app.core.inspect import check, ik_branches
    from app.core.model.ik import fruit_target
    from app.core.motion.approach import _directions, cartesian_line

    f = fruits[index]
    z0 = np.asarray(f["approach"], float)
    for z in _directions(z0 / np.linalg.norm(z0), (15.0, 30.0, 45.0), 8):
        fruit = {"position": f["position"], "radius": f["radius"], "approach": z.tolist()}
        grasps = [b.configuration for b in ik_branches(robot, tree, fruit=fruit).branches
                  if b.within_limits and b.collision_free]
        if not grasps:
            continue
        grasp = fruit_target(np.asarray(f["position"]), z)
        pre = pin.SE3(grasp.rotation, grasp.translation - distance * grasp.rotation[:, 2])
        pres = [b.configuration for b in ik_branches(robot, tree, tool_pose=pre).branches
                if b.within_limits]
        if not pres:
            continue
        pres = np.array(pres)
        for q in grasps:
            p = pres[int(np.argmin(np.linalg.norm(pres - q, axis=1)))]
            try:
                line = cartesian_line(robot, p, grasp)
            except FruitUnreachableError:
                continue
            if np.linalg.norm(line[-1] - q) > 0.05:
                continue
            if check(robot, tree, None, line, path=True).valid:
                return True
    return False


def harvest(args) -> int:
    """Issue 19's benchmark: ``--trees`` seeded synthetic trees, today's cycle beside the new."""
    from app.core.cycle import plan_cycle
    from app.api.convert import fruit as to_fruit
    from app.core.collision.world import collision_model

    robot = load_robot()
    warm_up()
    start = robot.presets["release"]  # the arm over the box, after the previous tree
    rows = {"today": [], "new": []}
    t_all = time.perf_counter()
    for seed in range(args.seed, args.seed + args.trees):
        body = synthetic_tree(seed, args.fruits)
        tree = scene(_scene_spec(body["scene"]))
        fruits = [to_fruit(_fruit_spec(f), i) for i, f in enumerate(body["fruits"])]
        ok = [pickable(robot, tree, body["fruits"], i) for i in range(len(fruits))]
        with_fruits = scene(_scene_spec({
            "spheres": body["scene"]["spheres"] + [{"center": f["position"], "radius": f["radius"]}
                                                   for f in body["fruits"]],
            "segments": body["scene"]["segments"]}))
        # the old cycle's refusal: the kernel's check of the preset against tree and fruits
        preset_clear = collision_model(robot, with_fruits, None, influence=np.inf).clearance(
            robot.presets["initial"]) > 0.0
        for name, mode, order in (("today", "paper", "given"), ("new", "direct", "fastest")):
            if name == "today" and not preset_clear:  # issue 19: the whole tree was a 422
                rows[name].append(dict(seed=seed, density=body["density"], pickable=ok,
                                       picked=[], refused=True, motion_s=0.0, floor_s=0.0,
                                       per_fruit=[], wall_ms=0.0))
                continue
            t0 = time.perf_counter()
            res = plan_cycle(robot, tree, start, fruits, mode=mode, order=order)
            wall = (time.perf_counter() - t0) * 1e3
            rows[name].append(dict(
                seed=seed, density=body["density"], pickable=ok, picked=list(res.picked),
                refused=False, motion_s=res.motion_time_s, floor_s=res.lower_bound_s,
                per_fruit=[f.motion_time_s for f in res.fruits if f.picked], wall_ms=wall,
                waiting=res.waiting.source))
        if args.verbose:
            r = rows["new"][-1]
            print(f"  tree {seed:3d} {body['density']:6s} pickable {sum(ok)}/{len(ok)}"
                  f" today {len(rows['today'][-1]['picked'])}"
                  f"{' (refused)' if rows['today'][-1]['refused'] else ''}"
                  f" new {len(r['picked'])} ({r['waiting']}) {r['motion_s']:.1f} s"
                  f" floor {r['floor_s']:.1f} s {r['wall_ms']:.0f} ms", flush=True)
    total_s = time.perf_counter() - t_all
    n_fruits = sum(len(r["pickable"]) for r in rows["new"])
    n_pickable = sum(sum(r["pickable"]) for r in rows["new"])
    print(f"\n{args.trees} trees (seeds {args.seed}..{args.seed + args.trees - 1}), {n_fruits}"
          f" fruits, {n_pickable} pickable (app.core.inspect: an IK branch and its approach line"
          f" free, the tree alone);"
          f" start: the release preset; {total_s:.0f} s in all, {load()}")
    print(f"  {'':28s} {'today (paper, given)':>22s} {'new (direct, fastest)':>22s}")

    def line(label, fn, fmt):
        print(f"  {label:28s} {fn(rows['today']):>22{fmt}} {fn(rows['new']):>22{fmt}}")

    def share(rs, among_pickable=True):
        got = sum(sum(1 for i in r["picked"] if r["pickable"][i] or not among_pickable) for r in rs)
        return 100.0 * got / max(n_pickable if among_pickable else n_fruits, 1)

    per = {k: [t for r in v for t in r["per_fruit"]] for k, v in rows.items()}
    print(f"  {'trees refused whole (422)':28s} {sum(r['refused'] for r in rows['today']):>22d}"
          f" {sum(r['refused'] for r in rows['new']):>22d}")
    line("picked, all fruits", lambda rs: f"{sum(len(r['picked']) for r in rs)} / {n_fruits}", "s")
    line("picked of the pickable %", lambda rs: share(rs), ".1f")
    key = {id(rows["today"]): "today", id(rows["new"]): "new"}
    line("s per picked fruit, median", lambda rs: float(np.median(per[key[id(rs)]] or [np.nan])), ".2f")
    line("s per picked fruit, p90", lambda rs: float(np.percentile(per[key[id(rs)]] or [np.nan], 90)), ".2f")

    def fph(rs):
        m = sum(r["motion_s"] for r in rs)
        return 3600.0 * sum(len(r["picked"]) for r in rs) / m if m else float("nan")

    def gap(rs):
        m, f = sum(r["motion_s"] for r in rs), sum(r["floor_s"] for r in rs)
        return 100.0 * (m / f - 1.0) if f else float("nan")

    def floor_per(rs):
        k = sum(len(r["picked"]) for r in rs)
        return sum(r["floor_s"] for r in rs) / k if k else float("nan")

    line("fruits per hour of motion", fph, ".0f")
    line("floor s per fruit (limits)", floor_per, ".2f")
    line("executed over the floor %", gap, ".1f")
    walls = {k: [r["wall_ms"] / 1e3 for r in v if not r["refused"]] for k, v in rows.items()}
    line("planning s per tree, median", lambda rs: float(np.median(walls[key[id(rs)]] or [np.nan])), ".2f")
    line("planning s per tree, p90", lambda rs: float(np.percentile(walls[key[id(rs)]] or [np.nan], 90)), ".2f")
    subst = sum(r["waiting"] != "preset" for r in rows["new"])
    print(f"  new: waiting pose substituted (initial preset in the tree) on {subst} trees")
    s = share(rows["new"])
    g = gap(rows["new"])
    print(f"\ntargets: picked of the pickable >= 95 %: {'met' if s >= 95.0 else 'MISSED'} ({s:.1f} %);"
          f" executed within 15 % of the floor: {'met' if g <= 15.0 else 'MISSED'} ({g:.1f} %)")
    return 0


def _scene_spec(d):
    from app.models.plan import SceneSpec
    return SceneSpec.model_validate(d)


def _fruit_spec(d):
    from app.models.plan import Fruit as FruitSpec
    return FruitSpec.model_validate(d)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--reps", type=int, default=50, help="timed cycles (default 50)")
    parser.add_argument("--trees", type=int, default=0,
                        help="issue 19's harvest benchmark on this many synthetic trees instead"
                        " (e.g. 50)")
    parser.add_argument("--fruits", type=int, default=4, help="fruits per synthetic tree")
    parser.add_argument("--seed", type=int, default=0, help="first tree's seed")
    parser.add_argument("--verbose", action="store_true", help="a line per tree")
    args = parser.parse_args(argv)
    if args.trees:
        print(f"commit {git_commit()}")
        print(f"{os.cpu_count()} cores, {load()}, Python {platform.python_version()}")
        print(f"command: .venv/bin/python bench/bench_cycle.py --trees {args.trees}"
              f" --fruits {args.fruits} --seed {args.seed}")
        return harvest(args)

    print(f"commit {git_commit()}")
    print(f"{os.cpu_count()} cores, {load()}, Python {platform.python_version()},"
          f" numpy {np.__version__}")
    t0 = time.perf_counter()
    robot = load_robot()
    warm_up()
    # no planner block: iapf_defaults(); issue 5's figure is the paper's nine-motion cycle
    request = load_cycle_request(EXAMPLE).model_copy(update={"mode": "paper"})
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
