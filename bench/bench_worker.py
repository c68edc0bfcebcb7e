"""The worker's whole job, two checkouts side by side: the same requests, interleaved, the
least time of many (issue 14).

On a shared machine whose speed drifts by 2-3x within an hour, two services measured one after
the other (``bench_service.py``) differ by more than most changes do. This runs one process per
checkout, each with its own code and its numba cache, warmed and with its start-up frozen out
of the collector as a service's worker is (``app.api.pool``), and asks them in turn for the
same answer (``app.api.worker.plan_answer``: the plan, the timed motion, its checks and the
JSON, everything but HTTP), the order alternating, ``--rounds`` times; each figure is the least
over all its rounds, so what a neighbour's load adds is left out and the ratio holds. The
requests: the paper's Table 6, ``examples/small_tree.json`` and bench_hard's canopies
(``random_canopy(seed, 40, 12)``), each with the default timed motion and a 1 s budget. The
motion's duration is printed for both: a change that only makes the work cheaper leaves it.

    .venv/bin/python bench/bench_worker.py --baseline <other checkout> [--hard-scenes 20]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def serve(root: str, hard: int) -> None:
    """One checkout's side: plan requests by index from stdin, print ``[ms, status, s]``."""
    sys.path.insert(0, root)  # that checkout's app, never this one's
    import gc

    from app.api.jobs import PlanJob
    from app.api.worker import initialize, plan_answer
    from app.core.defaults import CLAMP_TOL
    from app.core.scenarios import random_canopy
    from app.models import PlanRequest

    sys.path.insert(1, str(ROOT / "bench"))
    from bench_service import scenario_request  # plain dicts; imports nothing of app

    initialize("ec63m")
    bodies = [json.loads((Path(root) / "examples" / f"{n}.json").read_text())
              for n in ("paper_table6", "small_tree")]
    bodies += [scenario_request(random_canopy(s, n_spheres=40, n_segments=12))
               for s in range(hard)]
    jobs = [PlanJob(robot="ec63m", request=PlanRequest.model_validate(b), time_budget_s=1.0,
                    clamp_tol=CLAMP_TOL, max_samples=10_000, timeout_s=60.0,
                    queue_timeout_s=1.0) for b in bodies]
    for job in jobs:
        plan_answer(job)
    gc.collect()
    gc.freeze()  # as a worker does after its warm-up
    print("ready", len(jobs), flush=True)
    for line in sys.stdin:
        i, reps = map(int, line.split())
        best = np.inf
        for _ in range(reps):
            t0 = time.perf_counter()
            answer = plan_answer(jobs[i])
            best = min(best, time.perf_counter() - t0)
        body = json.loads(answer.content)
        points = (body.get("trajectory") or {}).get("points") or [{}]
        print(json.dumps([best * 1e3, body["status"], points[-1].get("time_from_start")]),
              flush=True)


def commit(root: str) -> str:
    try:
        return subprocess.run(["git", "-C", root, "rev-parse", "--short", "HEAD"],
                              capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "?"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--baseline", help="the other checkout (its own numba cache); required")
    ap.add_argument("--hard-scenes", type=int, default=20, help="hard canopies, seeds 0..N-1")
    ap.add_argument("--rounds", type=int, default=4, help="turns per request and checkout")
    ap.add_argument("--reps", type=int, default=2, help="answers per turn")
    ap.add_argument("--serve", nargs=2, metavar=("ROOT", "HARD"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.serve:
        serve(args.serve[0], int(args.serve[1]))
        return 0
    if not args.baseline:
        ap.error("--baseline is required")
    roots = [os.path.abspath(args.baseline), str(ROOT)]
    print(f"the worker's answer side by side: {commit(roots[1])} (new) against "
          f"{commit(roots[0])} (base, {roots[0]}); load {os.getloadavg()[0]:.2f}")
    procs = [subprocess.Popen([sys.executable, __file__, "--serve", r, str(args.hard_scenes)],
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
             for r in roots]
    counts = []
    for p in procs:
        line = p.stdout.readline()
        if not line.startswith("ready"):
            raise SystemExit(f"a side did not start: {line!r}")
        counts.append(int(line.split()[1]))
    m = counts[0]
    best = np.full((2, m), np.inf)
    duration = [[None] * m for _ in roots]
    for rnd in range(args.rounds):
        for i in range(m):
            for k in ((0, 1) if (rnd + i) % 2 == 0 else (1, 0)):
                procs[k].stdin.write(f"{i} {args.reps}\n")
                procs[k].stdin.flush()
                ms, _status, seconds = json.loads(procs[k].stdout.readline())
                best[k, i] = min(best[k, i], ms)
                duration[k][i] = seconds
    for p in procs:
        p.stdin.close()
        p.wait()
    names = ["paper", "small tree"] + [f"hard seed {s}" for s in range(m - 2)]
    print(f"least of {args.rounds} x {args.reps} answers, ms (load "
          f"{os.getloadavg()[0]:.2f})\n  {'request':14s} {'base':>8s} {'new':>8s}  new/base"
          "  duration s base / new")
    for i in range(m):
        d = duration[0][i], duration[1][i]
        same = "same" if d[0] == d[1] else f"{d[0]} / {d[1]}"
        print(f"  {names[i]:14s} {best[0, i]:8.2f} {best[1, i]:8.2f}  {best[1, i] / best[0, i]:8.3f}"
              f"  {same}")
    hard = slice(2, m)
    if m > 2:
        print(f"  hard canopies: median {np.median(best[0, hard]):.2f} -> "
              f"{np.median(best[1, hard]):.2f} ms, sum {best[0, hard].sum():.1f} -> "
              f"{best[1, hard].sum():.1f} ms ({best[1, hard].sum() / best[0, hard].sum():.3f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
