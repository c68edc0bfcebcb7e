"""Side by side with OMPL (issue 14): RRT-Connect plus ``simplifySolution`` against the service.

Run from the repository root (OMPL is an optional extra, not a service dependency):

    .venv/bin/pip install -e '.[ompl]'      # the ompl wheel (2.x, nanobind bindings)
    .venv/bin/python bench/bench_ompl.py    # --scenes 30 --reps 1

What is compared, scene by scene in one run (interleaved, so both see the same load):

- **ours**: a ``POST /v1/plan`` round trip to ``citrus-planner serve`` (2 workers, started here
  as ``bench_service.py`` does, or ``--url``) with the scene, the start and the goal, the
  default timed motion (the answer carries the certified waypoints and the executed
  trajectory); the time is the round trip, send to the last byte read.
- **OMPL**: ``ompl.geometric.SimpleSetup`` over a ``RealVectorStateSpace(6)`` bounded by the
  URDF's joint limits, ``RRTConnect`` with its defaults, ``solve(--solve-time)`` then
  ``simplifySolution(--simplify-time)`` (0.1 s); the time is the wall time of the two calls.
  The state validity checker is written as a Python user of Pinocchio and coal would write it
  (``OmplChecker``): the EC63 collision model from ``robots/ec63m.urdf`` (its capsules), the
  self pairs less those ``robots/ec63m.srdf`` disables, the robot's environment from
  ``robots/ec63m.toml`` (plane, vehicle, cabinet, storage box, with their exemptions) and the
  scene's spheres and branch capsules, ``pinocchio.computeCollisions`` with the pairs'
  ``security_margin`` set to ``--margin`` for the scene and the environment (default: the
  planner's safety margin, 5 mm) and none for self pairs. Motions are checked by OMPL's
  discrete motion validator every ``--resolution-rad`` radians of joint-space distance
  (``setStateValidityCheckingResolution`` as a fraction of the space's extent).

The scenes are ``bench_hard.py``'s and ``bench_service.py``'s hard canopies,
``random_canopy(seed, n_spheres=40, n_segments=12)``: the straight joint line blocked, about
half need our RRT-Connect fallback. An OMPL path is counted only when it passes our dense
check: ``app.core.collision.validate.CollisionChecker`` (coal on the full model, the robot's
world and self-collision) every 2 mrad of joint motion along every segment, clearance > 0 (as
``bench_hard.py`` checks our own paths). Printed: OMPL's outcomes (solved, passed the check),
its solve + simplify times, ours, and the ratio of the medians over the scenes OMPL solved
validly (target: OMPL / ours >= 10).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
import tomllib
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

import bench_service as svc  # noqa: E402

ROBOT = ROOT / "robots" / "ec63m"
TARGET_RATIO = 10.0
DENSE_STEP = 0.002
"""Radians of joint motion between two samples of the dense check."""


# -- the OMPL side: a state validity checker as a Pinocchio/coal user writes it --------------------


class OmplChecker:
    """Collision checking of one scene with Pinocchio and coal, from the robot's files only.

    ``valid(q)``: no pair of (arm capsule, obstacle or surrounding body) closer than
    ``margin`` metres, no enabled self pair in contact; ``pinocchio.computeCollisions`` stops
    at the first colliding pair.
    """

    def __init__(self, spheres: np.ndarray, segments: np.ndarray, margin: float) -> None:
        import coal
        import pinocchio as pin

        self.pin = pin
        urdf, srdf = f"{ROBOT}.urdf", f"{ROBOT}.srdf"
        self.model = pin.buildModelFromUrdf(urdf)
        geom = pin.buildGeomFromUrdf(self.model, urdf, pin.COLLISION)
        arm = list(range(geom.ngeoms))
        names = _collision_names(urdf)  # pinocchio names them <link>_<k>; the toml, by name
        by_name = {names.get(geom.geometryObjects[k].name, ""): k for k in arm}
        geom.addAllCollisionPairs()  # every pair of bodies of different joints...
        pin.removeCollisionPairs(self.model, geom, srdf)  # ...less the SRDF's disabled ones
        n_self = len(geom.collisionPairs)

        world = pin.SE3.Identity()
        others: list[tuple[int, set[int]]] = []  # (geometry index, exempt arm geometries)

        def add(name, shape, placement, exempt=()):
            obj = pin.GeometryObject(name, 0, placement, shape)
            others.append((geom.addGeometryObject(obj), {by_name[e] for e in exempt}))

        for i, s in enumerate(spheres):
            add(f"sphere{i}", coal.Sphere(float(s[3])), pin.SE3(np.eye(3), s[:3].copy()))
        for i, g in enumerate(segments):
            a, b, r = g[0:3], g[3:6], float(g[6])
            add(f"branch{i}", coal.Capsule(r, float(np.linalg.norm(b - a))),
                pin.SE3(_z_to(b - a), (a + b) / 2))
        for entry in tomllib.loads(Path(f"{ROBOT}.toml").read_text())["environment"]:
            if not entry.get("enabled", True):
                continue
            exempt = entry.get("exempt", [])
            if entry["type"] == "plane":
                add(entry["name"], coal.Halfspace(np.array([0.0, 0.0, 1.0]), entry["height"]),
                    world, exempt)
            elif entry["type"] == "box":
                if "quaternion" in entry:
                    raise NotImplementedError("a rotated box in the robot's environment")
                add(entry["name"], coal.Box(*(2 * np.asarray(entry["half_extents"]))),
                    pin.SE3(np.eye(3), np.asarray(entry["center"], dtype=float)), exempt)
            elif entry["type"] == "sphere":
                add(entry["name"], coal.Sphere(entry["radius"]),
                    pin.SE3(np.eye(3), np.asarray(entry["center"], dtype=float)))
            else:  # capsule
                a, b = np.asarray(entry["a"], dtype=float), np.asarray(entry["b"], dtype=float)
                add(entry["name"], coal.Capsule(entry["radius"], float(np.linalg.norm(b - a))),
                    pin.SE3(_z_to(b - a), (a + b) / 2))
        for g, exempt in others:
            for k in arm:
                if k not in exempt:
                    geom.addCollisionPair(pin.CollisionPair(k, g))
        self.geom = geom
        self.gdata = geom.createData()
        for p in range(n_self, len(geom.collisionPairs)):
            self.gdata.collisionRequests[p].security_margin = margin
        self.data = self.model.createData()
        self.calls = 0

    def valid(self, q: np.ndarray) -> bool:
        self.calls += 1
        return not self.pin.computeCollisions(self.model, self.data, self.geom, self.gdata, q,
                                              True)


def _collision_names(urdf: str) -> dict[str, str]:
    """Pinocchio's name of each collision body (``<link>_<k>``) -> the URDF's ``name``."""
    out = {}
    for link in ET.parse(urdf).getroot().iter("link"):
        for k, col in enumerate(link.findall("collision")):
            out[f"{link.get('name')}_{k}"] = col.get("name", "")
    return out


def _z_to(d: np.ndarray) -> np.ndarray:
    """A rotation taking the z axis (coal's capsule axis) onto ``d``."""
    z = d / np.linalg.norm(d)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def ompl_plan(checker: OmplChecker, start, goal, *, solve_s: float, simplify_s: float,
              resolution_rad: float) -> dict:
    """RRT-Connect and simplifySolution; the wall time of the two, the path."""
    from ompl import base as ob
    from ompl import geometric as og

    model = checker.model
    space = ob.RealVectorStateSpace(6)
    bounds = ob.RealVectorBounds(6)
    for j in range(6):
        bounds.setLow(j, float(model.lowerPositionLimit[j]))
        bounds.setHigh(j, float(model.upperPositionLimit[j]))
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)
    ss.setStateValidityChecker(lambda s: checker.valid(np.array([s[j] for j in range(6)])))
    si = ss.getSpaceInformation()
    si.setStateValidityCheckingResolution(resolution_rad / space.getMaximumExtent())
    a, b = space.allocState(), space.allocState()
    for j in range(6):
        a[j], b[j] = float(start[j]), float(goal[j])
    ss.setStartAndGoalStates(a, b)
    ss.setPlanner(og.RRTConnect(si))
    ss.setup()
    checker.calls = 0
    t0 = time.perf_counter()
    ss.solve(solve_s)
    solved = ss.haveExactSolutionPath()
    t_solve = time.perf_counter() - t0
    t1 = time.perf_counter()
    path = None
    if solved:
        p = ss.getSolutionPath()
        # SimpleSetup.simplifySolution(t) runs a first full round whatever t (atLeastOnce):
        # 0.3-0.6 s here; atLeastOnce=False holds the limit (checked between OMPL's steps)
        ss.getPathSimplifier().simplify(p, simplify_s, False)
    t2 = time.perf_counter()
    ms = (t2 - t0) * 1e3
    if solved:
        path = np.array([[p.getState(k)[j] for j in range(6)] for k in range(p.getStateCount())])
    return {"solved": solved, "ms": ms, "solve_ms": t_solve * 1e3,
            "simplify_ms": (t2 - t1) * 1e3, "path": path, "checks": checker.calls}


# -- our dense check ------------------------------------------------------------------------------


def dense_min_clearance(robot, scene, path: np.ndarray, step: float = DENSE_STEP) -> float:
    """Coal clearance (our ``CollisionChecker``: the full model, the robot's world,
    self-collision) at samples at most ``step`` rad apart along every segment of ``path``."""
    from app.core.collision.validate import CollisionChecker

    checker = CollisionChecker(robot, scene)
    lowest = checker.clearance(path[0])
    for a, b in zip(path[:-1], path[1:]):
        k = max(1, int(math.ceil(np.linalg.norm(b - a) / step)))
        for t in np.linspace(0.0, 1.0, k + 1)[1:]:
            lowest = min(lowest, checker.clearance(a + t * (b - a)))
    return lowest


def pct(values, q: float) -> float:
    return float(np.percentile(values, q)) if len(values) else float("nan")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", type=int, default=30, help="hard canopies, seeds 0..N-1")
    ap.add_argument("--reps", type=int, default=1, help="runs of each per scene")
    ap.add_argument("--solve-time", type=float, default=1.0,
                    help="OMPL's solve() limit, s (the service's default budget is 1 s)")
    ap.add_argument("--simplify-time", type=float, default=0.1,
                    help="OMPL's simplifySolution() limit, s")
    ap.add_argument("--resolution-rad", type=float, default=0.01,
                    help="OMPL's motion check: joint-space distance between checked states")
    ap.add_argument("--margin", type=float, default=None,
                    help="clearance OMPL's checker requires from obstacles and the "
                    "surroundings, m (default: the planner's safety margin)")
    ap.add_argument("--seed", type=int, default=1, help="OMPL's random seed")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--url", default=None, help="a running service instead of starting one")
    args = ap.parse_args()

    try:
        from ompl import util as ou
    except ImportError as exc:
        print(f"ompl does not import here ({exc}); install the extra: pip install -e '.[ompl]'")
        return 2
    ou.setLogLevel(ou.LOG_WARN)
    ou.RNG.setSeed(args.seed)
    from app.core.defaults import SAFETY_MARGIN
    from app.core.model.robot import load_robot
    from importlib.metadata import version

    margin = SAFETY_MARGIN if args.margin is None else args.margin
    print(f"OMPL side by side (issue 14) at commit {svc.git_commit()}")
    print(f"{platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}, "
          f"ompl {version('ompl')}, {svc.load()}")
    print(f"OMPL: RRTConnect (defaults), solve {args.solve_time:g} s, simplify "
          f"{args.simplify_time:g} s, motion check every {args.resolution_rad:g} rad, margin "
          f"{1e3 * margin:g} mm to obstacles and surroundings, seed {args.seed}; counted only "
          f"when our dense coal check (every {1e3 * DENSE_STEP:g} mrad) finds clearance > 0")
    scenes = svc.hard_scenes(args.scenes)
    robot = load_robot()
    service = svc.Service(args.url) if args.url else svc.start_service(args.workers)
    try:
        client = svc.Client(service.url)
        bodies = [json.dumps(svc.scenario_request(c)).encode() for c in scenes]
        for body in bodies[:5]:  # warm connections and workers
            client.post(svc.PLAN_PATH, body)
        print(f"ours: {service.url}, {args.workers} workers; {len(scenes)} hard canopies "
              f"random_canopy(seed, 40, 12), seeds 0-{len(scenes) - 1}, x {args.reps}")
        rows = []
        t_all = time.perf_counter()
        for i, (case, body) in enumerate(zip(scenes, bodies)):
            checker = OmplChecker(case.scene.spheres(), case.scene.segments(), margin)
            if not checker.valid(case.start) or not checker.valid(case.goal):
                rows.append({"seed": i, "skip": "start or goal invalid for OMPL's checker"})
                continue
            for r in range(args.reps):
                first_ours = (i + r) % 2 == 0  # alternate who goes first
                ours = omp = None
                for turn in ((0, 1) if first_ours else (1, 0)):
                    if turn == 0:
                        status, data, ms = client.post(svc.PLAN_PATH, body)
                        answer = json.loads(data)
                        ours = {"ms": ms, "reached": status == 200
                                and answer["status"] == "reached",
                                "planner": answer.get("planner"),
                                "length": answer.get("metrics", {}).get("path_length_rad")}
                    else:
                        omp = ompl_plan(checker, case.start, case.goal, solve_s=args.solve_time,
                                        simplify_s=args.simplify_time,
                                        resolution_rad=args.resolution_rad)
                if omp["solved"]:
                    omp["clearance"] = dense_min_clearance(robot, case.scene, omp["path"])
                    omp["length"] = float(np.linalg.norm(np.diff(omp["path"], axis=0),
                                                         axis=1).sum())
                rows.append({"seed": i, "ours": ours, "ompl": omp})
        wall = time.perf_counter() - t_all
    finally:
        service.stop()

    runs = [r for r in rows if "skip" not in r]
    skipped = [r for r in rows if "skip" in r]
    solved = [r for r in runs if r["ompl"]["solved"]]
    valid = [r for r in solved if r["ompl"]["clearance"] > 0.0]
    ours_ok = [r for r in runs if r["ours"]["reached"]]
    print(f"\n{len(runs)} runs over {len(scenes) - len(skipped)} scenes ({svc.load()}; "
          f"{wall:.0f} s)" + (f"; skipped {len(skipped)}: "
                              + ", ".join(f"seed {r['seed']} ({r['skip']})" for r in skipped)
                              if skipped else ""))
    print(f"  ours: reached {len(ours_ok)}/{len(runs)}; round trip median "
          f"{pct([r['ours']['ms'] for r in runs], 50):.1f} ms, p90 "
          f"{pct([r['ours']['ms'] for r in runs], 90):.1f} ms; planners "
          + ", ".join(f"{p} {sum(r['ours']['planner'] == p for r in runs)}"
                      for p in sorted({str(r['ours']['planner']) for r in runs})))
    colliding = [f"{1e3 * r['ompl']['clearance']:.1f}" for r in solved
                 if r["ompl"]["clearance"] <= 0.0]
    print(f"  OMPL: solved {len(solved)}/{len(runs)}, of which {len(valid)} pass the dense check"
          + (f" ({len(colliding)} collide: min clearance {', '.join(colliding)} mm)"
             if colliding else "")
          + f"; least dense clearance of the valid ones "
          f"{1e3 * min((r['ompl']['clearance'] for r in valid), default=math.nan):.2f} mm")
    if solved:
        print(f"  OMPL solve+simplify median {pct([r['ompl']['ms'] for r in solved], 50):.1f} ms"
              f" (solve {pct([r['ompl']['solve_ms'] for r in solved], 50):.1f} ms, simplify "
              f"{pct([r['ompl']['simplify_ms'] for r in solved], 50):.1f} ms, limit "
              f"{1e3 * args.simplify_time:g} ms), validity checks median "
              f"{pct([r['ompl']['checks'] for r in solved], 50):.0f}")
    if not valid:
        print("  no OMPL path passed the dense check: no ratio")
        return 1
    o = pct([r["ompl"]["ms"] for r in valid], 50)
    u = pct([r["ours"]["ms"] for r in valid], 50)
    lo = pct([r["ompl"]["length"] for r in valid], 50)
    lu = pct([r["ours"]["length"] for r in valid if r["ours"]["length"] is not None], 50)
    print(f"  on the {len(valid)} runs OMPL solved validly: OMPL solve+simplify median {o:.1f} ms,"
          f" ours (HTTP round trip, timed motion) median {u:.1f} ms; path length median OMPL"
          f" {lo:.2f} rad, ours {lu:.2f} rad")
    ratio = o / u
    print(f"  ratio OMPL / ours = {ratio:.1f} (target >= {TARGET_RATIO:g}): "
          f"{'met' if ratio >= TARGET_RATIO else 'NOT met'}")
    sys.stdout.flush()
    # nanobind reports OMPL's objects still alive at exit (a cycle through the Python
    # callback) as leaks; nothing is left to free
    os._exit(0 if ratio >= TARGET_RATIO else 1)


if __name__ == "__main__":
    sys.exit(main())
