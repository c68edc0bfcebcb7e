"""Where the worker's answer spends its time, stage by stage (issue 14).

The worker's whole answer (``app.api.worker.plan_answer``: the plan, the timed motion, its
checks and the JSON) for the paper's Table 6, ``examples/small_tree.json`` and bench_hard's
canopies (``random_canopy(seed, 40, 12)``), warmed and with the start-up frozen out of the
collector as a service's worker is. Each stage below is a function of ``app.core`` or
``app.api`` timed by a wrapper around it (about a microsecond a call, so the figures are the
stages' own); a stage's time includes the stages it calls, so the rows do not add up. Printed
per request: calls and milliseconds, the median over ``--reps`` rounds.

    .venv/bin/python bench/bench_stages.py [--hard-scenes 20] [--reps 5]

Nothing is asserted; it tells where the next millisecond is.
"""

from __future__ import annotations

import argparse
import functools
import gc
import importlib
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(1, str(ROOT / "bench"))

STAGES = (
    ("app.core.planning.planner", "plan", "plan (field, fallback)"),
    ("app.core.planning.planner", "_field_stage", "  the field (IAPF)"),
    ("app.core.planning.rrt", "plan_fallback", "  the fallback"),
    ("app.core.planning.rrt", "_search", "    RRT-Connect's search"),
    ("app.core.planning.rrt", "_shortcut", "    its shortcuts"),
    ("app.core.motion.timing", "smooth_path", "smoothing"),
    ("app.core.motion.timing", "time_parameterize", "timing (time_parameterize)"),
    ("app.core.motion.timing", "_spline_profile", "  the spline's profile"),
    ("app.core.motion.timing", "_toppra_profile", "    TOPP-RA"),
    ("app.core.motion.timing", "_execute", "  the executed motion, certified"),
    ("app.core.motion.motion_check", "kernel_failures", "    the kernel's check"),
    ("app.core.motion.motion_check", "coal_failures", "    coal's check"),
    ("app.core.motion.timing", "kind_minima", "    the clearance per kind"),
    ("app.core.motion.timing", "MotionChecker._grow", "    the near filters"),
    ("app.core.collision.validate", "CollisionChecker.__init__", "coal checkers built"),
    ("app.core.collision.world", "collision_model", "collision models built"),
    ("app.api.convert", "plan_response", "the response"),
)


def git_commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                              capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def _wrap(totals: dict, module: str, attr: str) -> None:
    """Time ``module.attr`` (a function, or ``Class.method``) into ``totals[attr]``, in every
    module that imported the function by name as well."""
    owner = importlib.import_module(module)
    *path, name = attr.split(".")
    for part in path:
        owner = getattr(owner, part)
    func = getattr(owner, name)
    entry = totals.setdefault(attr, [0, 0.0])

    @functools.wraps(func)
    def timed(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return func(*args, **kwargs)
        finally:
            entry[0] += 1
            entry[1] += time.perf_counter() - t0

    setattr(owner, name, timed)
    if not path:
        for mod in list(sys.modules.values()):
            if mod is not None and mod is not owner and getattr(mod, name, None) is func:
                setattr(mod, name, timed)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--hard-scenes", type=int, default=20, help="hard canopies, seeds 0..N-1")
    ap.add_argument("--reps", type=int, default=5, help="rounds over every request")
    args = ap.parse_args()

    from app.api.jobs import PlanJob
    from app.api.worker import initialize, plan_answer
    from app.core.defaults import CLAMP_TOL
    from app.core.scenarios import random_canopy
    from app.models import PlanRequest
    from bench_service import scenario_request

    initialize("ec63m")
    rows = [(n, json.loads((ROOT / "examples" / f"{n}.json").read_text()))
            for n in ("paper_table6", "small_tree")]
    hard = [scenario_request(random_canopy(s, n_spheres=40, n_segments=12))
            for s in range(args.hard_scenes)]
    groups = [("paper", [rows[0][1]]), ("small tree", [rows[1][1]]),
              (f"{args.hard_scenes} hard canopies, per request", hard)]

    def job(body):
        return PlanJob(robot="ec63m", request=PlanRequest.model_validate(body),
                       time_budget_s=1.0, clamp_tol=CLAMP_TOL, max_samples=10_000,
                       timeout_s=60.0, queue_timeout_s=1.0)

    jobs = [(label, [job(b) for b in bodies]) for label, bodies in groups]
    for _label, js in jobs:
        for j in js:
            plan_answer(j)
    totals: dict = {}
    for module, attr, _title in STAGES:
        _wrap(totals, module, attr)
    gc.collect()
    gc.freeze()  # as a worker does after its warm-up

    print(f"where the worker's answer spends its time at {git_commit()}; "
          f"load {os.getloadavg()[0]:.2f}; median of {args.reps} rounds; ms per request "
          f"(calls per request)")
    for label, js in jobs:
        whole, per_stage = [], {attr: [] for _m, attr, _t in STAGES}
        calls = {}
        for _ in range(args.reps):
            for entry in totals.values():
                entry[0], entry[1] = 0, 0.0
            t0 = time.perf_counter()
            for j in js:
                plan_answer(j)
            whole.append((time.perf_counter() - t0) * 1e3 / len(js))
            for attr, (count, seconds) in totals.items():
                per_stage[attr].append(seconds * 1e3 / len(js))
                calls[attr] = count / len(js)
        print(f"\n{label}: the whole answer {np.median(whole):.2f} ms")
        for _module, attr, title in STAGES:
            if calls.get(attr):
                print(f"  {title:<36} {np.median(per_stage[attr]):7.2f}  ({calls[attr]:.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
