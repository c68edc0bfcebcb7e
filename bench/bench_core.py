"""Benchmark of the planning core against issue 2's "Numbers to reach".

Run from the repository root (takes about a minute):

    .venv/bin/python bench/bench_core.py            # or: make bench

It prints the commit it ran on and, as median / p90 over repeated runs after a warm-up:
(w) what the robot's own world costs on Table 6 (the scene only, as before issue 12, against
Table 6's world and the whole one); (a) IAPF and classic APF on the paper's Table 6 scenario
(posed without the mounting plane, ``scenarios.paper_table6``), with the APF/IAPF time ratio
and a one-line profile of where an IAPF plan's time goes; (b) IAPF on 20 seeded random canopies of
60 spheres and 20 branches; (c) IAPF on seeded 500-primitive canopies. Each figure stands
beside the issue's target. Nothing is asserted: timing is the machine's business, the figures
are for reading (see bench/README.md).

Planning time is ``PlanMetrics.planning_time_ms``: wall time from entering ``plan`` until a
coal-validated path is in hand (input checks, obstacle filtering, the loop, the exact finish
and the validation).
"""

from __future__ import annotations

import argparse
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

import app.core.planning.planner as planner_module  # noqa: E402
from app.core.collision.geometry import relevant_obstacles  # noqa: E402
from app.core.planning.planner import plan  # noqa: E402
from app.core.model.robot import load_robot  # noqa: E402
from app.core.scenarios import large_canopy, paper_table6, random_canopy  # noqa: E402
from app.core.settings import apf_defaults, iapf_defaults  # noqa: E402

BASELINE = "c9e8c3d"
"""The commit before issue 11's whole-robot kernel: issue 12's "its time before the change"."""
TARGET_VS_BASELINE = 1.3
"""Issue 12: Table 6's core plan within 1.3x of its time before the change."""

TARGET_T6_MS = 2.0
TARGET_T6_US_PER_IT = 10.0
TARGET_CANOPY_MS = 5.0
TARGET_LARGE_MS = 20.0


# -- helpers ----------------------------------------------------------------------------------


def git_commit() -> str:
    """Short commit hash, plus the tracked files under app/ and robots/ changed since it."""
    try:
        head = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--", "app", "robots"], cwd=ROOT,
            capture_output=True, text=True, check=True,
        ).stdout.split("\n")
    except (OSError, subprocess.CalledProcessError) as exc:
        return f"unknown ({exc})"
    changed = [line[3:] for line in dirty if line.strip() and not line.startswith("??")]
    return head + (f" + uncommitted changes in {', '.join(changed)}" if changed else "")


def q(values, p: float) -> float:
    return float(np.percentile(np.asarray(values, dtype=float), p)) if len(values) else float("nan")


def mp(values, fmt: str = ".2f") -> str:
    """'median / p90' of ``values``."""
    if not len(values):
        return "n/a"
    return f"{q(values, 50):{fmt}} / {q(values, 90):{fmt}}"


def load() -> str:
    """The 1-minute load average: other processes on the 2 cores inflate the medians."""
    return f"load {os.getloadavg()[0]:.2f}" if hasattr(os, "getloadavg") else "load n/a"


def verdict(value: float, target: float) -> str:
    return "met" if value <= target else "MISSED"


def run_case(robot, scenario, settings, reps: int) -> list:
    """``reps`` plans of one case after one warm-up plan (results, in order), in the world the
    case is posed in (``Scenario.environment``)."""
    env = scenario.environment(robot)
    plan(robot, scenario.scene, scenario.start, scenario.goal, settings, environment=env)
    return [
        plan(robot, scenario.scene, scenario.start, scenario.goal, settings, environment=env)
        for _ in range(reps)
    ]


def status_of(results) -> str:
    """'reached' or 'not_reached (reason)', with counts if the runs disagree."""
    labels = collections.Counter(
        r.status.value + (f" ({r.reason.value})" if r.reason is not None else "") for r in results
    )
    if len(labels) == 1:
        return next(iter(labels))
    return ", ".join(f"{k} x{v}" for k, v in labels.most_common())


# -- the profile: where one plan's time goes ----------------------------------------------------


class Phases:
    """Wraps the planner module's phase functions to time each (a profile pass only).

    Phases: ``setup`` (entry to the loop's start: input checks, obstacle filter, coal checker
    and the two end checks, buffers), ``loop`` (the compiled field loop), ``finish`` (the
    straight exact-finish certification: what lies between the loop and the validation),
    ``validation`` (thinning and coal certification)
    and ``tail`` (metrics and result). The wrappers add about a microsecond each.
    """

    NAMES = ("run", "validate_path")

    def __init__(self):
        self.spans: dict[str, float] = {}
        self.saved = {n: getattr(planner_module, n) for n in self.NAMES}

    def __enter__(self):
        for name, fn in self.saved.items():
            setattr(planner_module, name, self._wrap(name, fn))
        return self

    def __exit__(self, *exc):
        for name, fn in self.saved.items():
            setattr(planner_module, name, fn)

    def _wrap(self, name, fn):
        def timed(*args, **kwargs):
            t = time.perf_counter()
            self.spans[name + ".start"] = t
            try:
                return fn(*args, **kwargs)
            finally:
                self.spans[name] = self.spans.get(name, 0.0) + time.perf_counter() - t

        return timed

    def measure(self, robot, scenario, settings) -> dict[str, float]:
        self.spans = {}
        t0 = time.perf_counter()
        result = plan(robot, scenario.scene, scenario.start, scenario.goal, settings,
                      environment=scenario.environment(robot))
        total = time.perf_counter() - t0
        loop = self.spans.get("run", 0.0)
        validation = self.spans.get("validate_path", 0.0)
        finish = max(self.spans.get("validate_path.start", t0) - self.spans.get("run.start", t0)
                     - loop, 0.0)
        setup = self.spans.get("run.start", t0) - t0
        return {
            "total": total * 1e3,
            "setup": setup * 1e3,
            "loop": loop * 1e3,
            "finish": finish * 1e3,
            "validation": validation * 1e3,
            "tail": (total - setup - loop - finish - validation) * 1e3,
            "us_per_it": loop * 1e6 / max(result.metrics.iterations, 1),
        }


def profile_line(robot, scenario, settings, reps: int) -> str:
    with Phases() as ph:
        ph.measure(robot, scenario, settings)
        rows = [ph.measure(robot, scenario, settings) for _ in range(reps)]
    med = {k: q([r[k] for r in rows], 50) for k in rows[0]}
    parts = " | ".join(
        f"{k} {med[k]:.3f} ms ({100 * med[k] / med['total']:.0f}%)"
        for k in ("setup", "loop", "finish", "validation", "tail")
    )
    return (
        f"  profile IAPF Table 6 (medians of {reps}): total {med['total']:.3f} ms = {parts};"
        f" kernel alone {med['us_per_it']:.2f} us/iteration"
    )


# -- the three parts ----------------------------------------------------------------------------


def part_table6(robot, reps: int) -> None:
    sc = paper_table6()
    print(f"\n(a) paper Table 6 ({len(sc.scene)} spheres), {reps} runs per planner after warm-up,"
          f" interleaved, median / p90 ({load()})")
    # interleaved, so that a burst of load from other processes hits both planners alike
    settings = {"IAPF": iapf_defaults(), "APF": apf_defaults()}
    res = {m: run_case(robot, sc, s, 0) for m, s in settings.items()}
    env = sc.environment(robot)
    for _ in range(reps):
        for m, s in settings.items():
            res[m].append(plan(robot, sc.scene, sc.start, sc.goal, s, environment=env))
    head = f"  {'':24s}{'IAPF':>22s}{'APF':>22s}   target (IAPF)"
    print(head)

    def row(label, fn, fmt=".3f", target=""):
        cells = "".join(f"{mp([fn(r) for r in res[m]], fmt):>22s}" for m in ("IAPF", "APF"))
        print(f"  {label:24s}{cells}   {target}")

    t_iapf = [r.metrics.planning_time_ms for r in res["IAPF"]]
    us_it = [r.metrics.loop_time_ms * 1e3 / max(r.metrics.iterations, 1) for r in res["IAPF"]]
    row("planning time ms", lambda r: r.metrics.planning_time_ms,
        target=f"median <= {TARGET_T6_MS:g} ms: {verdict(q(t_iapf, 50), TARGET_T6_MS)}")
    row("iterations", lambda r: r.metrics.iterations, ".0f", "(paper: IAPF 238, APF 549)")
    row("us / iteration", lambda r: r.metrics.loop_time_ms * 1e3 / max(r.metrics.iterations, 1),
        ".2f", f"<= {TARGET_T6_US_PER_IT:g} us: {verdict(q(us_it, 50), TARGET_T6_US_PER_IT)}"
        "  (loop_time_ms / iterations; loop_time includes setup)")
    row("validation ms", lambda r: r.metrics.validation_time_ms)
    row("path length rad", lambda r: r.metrics.path_length_rad)
    row("min clearance mm", lambda r: r.metrics.min_clearance_m * 1e3, ".1f")
    print(f"  {'status':24s}{status_of(res['IAPF']):>22s}{status_of(res['APF']):>22s}")
    ratio = q([r.metrics.planning_time_ms for r in res["APF"]], 50) / q(t_iapf, 50)
    note = "" if all(r.reached for r in res["APF"]) else (
        "  (APF did not reach the goal: its time is the time to its local minimum)")
    print(f"  APF / IAPF median planning time ratio: {ratio:.2f}{note}")
    print(profile_line(robot, sc, iapf_defaults(), reps))


def part_world(robot, reps: int) -> None:
    """Issue 12's cost: Table 6 with the checks of before (the scene only), with the robot's
    world as Table 6 is posed (its surroundings less what lies beneath the arm, and
    self-collision), and with the whole world (the mounting plane too: the field's route under
    it is gone and the fallback goes over the vehicle)."""
    from app.core.collision.environment import Environment

    sc = paper_table6()
    cases = [
        ("scene only (before issue 12)", dict(environment=Environment(), self_collision=False)),
        ("Table 6's world (no plane, deck)", dict(environment=sc.environment(robot))),
        ("the whole robot's world", dict()),
    ]
    print(f"\n(w) the robot's own world on Table 6, IAPF, {reps} runs each after warm-up")
    print(f"  {'checks':34s}{'status':>24s}{'iterations':>11s}{'plan ms':>16s}{'loop ms':>9s}"
          f"{'valid. ms':>10s}")
    base = None
    for label, kw in cases:
        plan(robot, sc.scene, sc.start, sc.goal, iapf_defaults(), **kw)
        runs = [plan(robot, sc.scene, sc.start, sc.goal, iapf_defaults(), **kw)
                for _ in range(reps)]
        t = [r.metrics.planning_time_ms for r in runs]
        m = runs[0].metrics
        med = float(np.median(t))
        base = med if base is None else base
        status = runs[0].status.value + ("" if runs[0].reached else f" ({runs[0].reason.value})")
        status += f" [{runs[0].planner}]"
        print(f"  {label:34s}{status:>24s}{m.iterations:>11d}{mp(t):>16s}"
              f"{np.median([r.metrics.loop_time_ms for r in runs]):9.2f}"
              f"{np.median([r.metrics.validation_time_ms for r in runs]):10.2f}"
              f"   x{med / base:.2f} of scene only")
    print("  (issue 12's target: Table 6's plan within 1.3x of its time before the change)")


# -- (v) against the code before the change, side by side --------------------------------------

_BASELINE_WORKER = r"""
import json, sys
sys.path.insert(0, sys.argv[1])
from app.core.model.robot import load_robot
from app.core.planning.planner import plan
from app.core.scenarios import paper_table6
from app.core.settings import iapf_defaults
robot, sc, s = load_robot(), paper_table6(), iapf_defaults()
plan(robot, sc.scene, sc.start, sc.goal, s)
print("BENCH ready", flush=True)
for line in sys.stdin:
    rs = [plan(robot, sc.scene, sc.start, sc.goal, s) for _ in range(int(line))]
    print("BENCH " + json.dumps([[r.metrics.planning_time_ms, r.metrics.iterations,
                                  r.status.value] for r in rs]), flush=True)
"""
"""Runs in the baseline's tree (its own ``app``, numba cache and all): plans Table 6 with IAPF
as that code did (the scene only) in batches the benchmark asks for on stdin."""


def baseline_tree(rev: str) -> Path:
    """A clean checkout of ``rev`` (a clone of this repository) in the temporary directory,
    kept between runs so that its numba cache is too."""
    import tempfile

    full = subprocess.run(["git", "rev-parse", "--verify", f"{rev}^{{commit}}"], cwd=ROOT,
                          capture_output=True, text=True, check=True).stdout.strip()
    tree = Path(tempfile.gettempdir()) / f"citrus-bench-{full[:12]}"
    if not (tree / "app").is_dir():
        subprocess.run(["git", "clone", "-q", "--no-checkout", str(ROOT), str(tree)], check=True)
        subprocess.run(["git", "checkout", "-q", full], cwd=tree, check=True)
    return tree


class BaselineWorker:
    """The baseline's planner in a subprocess, driven batch by batch."""

    def __init__(self, rev: str):
        tree = baseline_tree(rev)
        self.proc = subprocess.Popen([sys.executable, "-c", _BASELINE_WORKER, str(tree)],
                                     cwd=tree, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.DEVNULL, text=True)
        self._read()  # "ready": compiled (the first run in a fresh tree: ~20-60 s) and warm

    def _read(self) -> str:
        for line in self.proc.stdout:
            if line.startswith("BENCH "):
                return line[6:]
        raise RuntimeError("the baseline worker stopped")

    def plans(self, n: int) -> list:
        import json

        self.proc.stdin.write(f"{n}\n")
        self.proc.stdin.flush()
        return json.loads(self._read())

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait(timeout=30)


def part_baseline(robot, reps: int, rev: str = BASELINE, batch: int = 5) -> None:
    """Issue 12's target: Table 6's IAPF plan as part (a) measures it (in the world it is posed
    in), against the same plan by the code at ``rev`` (the scene only, as it was), run in a
    subprocess from a clean checkout of ``rev``, in alternating batches of ``batch`` so that
    both see the same load."""
    sc = paper_table6()
    env = sc.environment(robot)
    settings = iapf_defaults()
    print(f"\n(v) Table 6, IAPF, this code against {rev} (before the whole-robot kernel),"
          f" {reps} runs each in alternating batches of {batch} ({load()})")
    try:
        worker = BaselineWorker(rev)
    except (OSError, RuntimeError, subprocess.CalledProcessError) as exc:
        print(f"  baseline not available: {exc}")
        return
    plan(robot, sc.scene, sc.start, sc.goal, settings, environment=env)
    new, old = [], []
    try:
        while len(new) < reps:
            n = min(batch, reps - len(new))
            old += worker.plans(n)
            new += [plan(robot, sc.scene, sc.start, sc.goal, settings, environment=env)
                    for _ in range(n)]
    finally:
        worker.close()
    t_new = [r.metrics.planning_time_ms for r in new]
    t_old = [r[0] for r in old]
    print(f"  {'code':34s}{'status':>10s}{'iterations':>11s}{'plan ms':>16s}")
    print(f"  {rev + ' (scene only, as it was)':34s}{old[0][2]:>10s}{old[0][1]:>11d}"
          f"{mp(t_old):>16s}")
    print(f"  {'this code (Table 6 world)':34s}{new[0].status.value:>10s}"
          f"{new[0].metrics.iterations:>11d}{mp(t_new):>16s}")
    ratio = q(t_new, 50) / q(t_old, 50)
    print(f"  ratio of medians x{ratio:.2f}   issue 12's target <= x{TARGET_VS_BASELINE:g}:"
          f" {verdict(ratio, TARGET_VS_BASELINE)} ({load()})")
    # under load a median moves with the bursts; the fastest quarter moves least
    print(f"  ratio of lower quartiles x{q(t_new, 25) / q(t_old, 25):.2f}, of minima"
          f" x{min(t_new) / min(t_old):.2f} ({q(t_old, 25):.2f} -> {q(t_new, 25):.2f} ms,"
          f" {min(t_old):.2f} -> {min(t_new):.2f} ms)")


def part_canopies(robot, label: str, scenarios, reps: int, target_ms: float) -> None:
    settings = iapf_defaults()
    print(f"\n({label}) IAPF on {len(scenarios)} seeds of {scenarios[0].name.split('(')[0]}"
          f" ({len(scenarios[0].scene)} primitives), {reps} runs per seed after warm-up"
          f" ({load()})")
    all_t, reached_t, per_seed, val_share, us_it, lengths, relevant = [], [], [], [], [], [], []
    reasons = collections.Counter()
    val_sum = plan_sum = 0.0
    for sc in scenarios:
        rs = run_case(robot, sc, settings, reps)
        relevant.append(int(relevant_obstacles(robot, sc.scene, settings.influence).sum()))
        lengths.append(float(np.linalg.norm(sc.goal - sc.start)))
        t = [r.metrics.planning_time_ms for r in rs]
        all_t += t
        first = rs[0]
        end = first.trace["iterates"][-1]
        gap = float(np.linalg.norm(
            robot.tool_pose(end).translation - robot.tool_pose(sc.goal).translation))
        per_seed.append((sc.name, status_of(rs), q(t, 50), first.metrics.iterations,
                         first.metrics.lmt_escapes, first.metrics.field_total_error_deg, gap))
        reasons[rs[0].reason.value if rs[0].reason is not None else "reached"] += 1
        us_it += [r.metrics.loop_time_ms * 1e3 / max(r.metrics.iterations, 1) for r in rs]
        for r in rs:
            if r.reached:
                reached_t.append(r.metrics.planning_time_ms)
                val_sum += r.metrics.validation_time_ms
                plan_sum += r.metrics.planning_time_ms
                val_share.append(r.metrics.validation_time_ms / r.metrics.planning_time_ms)
    n = len(scenarios)
    ok = reasons["reached"]
    print(f"  {'success rate':34s}{f'{ok}/{n} ({100 * ok / n:.0f}%)':>18s}")
    print(f"  {'outcomes (first run per seed)':34s}{'':>18s}   "
          + ", ".join(f"{k} {v}" for k, v in reasons.most_common()))
    target = f"target median <= {target_ms:g} ms:"
    print(f"  {'planning time ms, all plans':34s}{mp(all_t):>18s}   {target}"
          f" {verdict(q(all_t, 50), target_ms)}")
    print(f"  {'planning time ms, reached only':34s}{mp(reached_t):>18s}   {target}"
          f" {verdict(q(reached_t, 50), target_ms) if reached_t else 'n/a'}")
    share = f"{100 * val_sum / plan_sum:.0f}%" if plan_sum else "n/a"
    print(f"  {'validation share (reached)':34s}{share:>18s}   (sum validation / sum planning;"
          f" per plan median / p90 {mp([100 * s for s in val_share], '.0f')} %)")
    print(f"  {'us / iteration':34s}{mp(us_it):>18s}   (loop_time_ms / iterations)")
    print(f"  {'straight start-goal distance rad':34s}{mp(lengths):>18s}")
    print(f"  {'obstacles kept by relevant_obstacles':34s}{mp(relevant, '.0f'):>18s}"
          f"   of {len(scenarios[0].scene)}")
    print(f"    {'per seed':36s} {'status':30s} {'med ms':>7s} {'iters':>6s} {'F_t':>4s}"
          f" {'err deg':>8s} {'tool-goal m':>11s}")
    for name, status, t, it, esc, err, gap in per_seed:
        print(f"    {name:36s} {status:30s} {t:7.2f} {it:6d} {esc:4d} {err:8.1f} {gap:11.3f}")
    print("    (F_t: temporary-force escapes used; err: the field's final joint error; tool-goal:"
          " where the field stopped, tool point to the goal's tool point)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--reps", type=int, default=50, help="runs per Table 6 planner (default 50)")
    ap.add_argument("--canopy-seeds", type=int, default=20)
    ap.add_argument("--canopy-reps", type=int, default=50, help="runs per canopy seed")
    ap.add_argument("--large-seeds", type=int, default=10)
    ap.add_argument("--large-reps", type=int, default=50, help="runs per large-canopy seed")
    ap.add_argument("--baseline", default=BASELINE, metavar="REV",
                    help=f"commit to compare Table 6 with in part (v) (default {BASELINE},"
                    " before the whole-robot kernel; '' to skip)")
    ap.add_argument("--only-table6", action="store_true",
                    help="parts (w), (v) and (a) only, no canopies")
    args = ap.parse_args(argv)

    t_start = time.perf_counter()
    print("citrus-planner core benchmark (issue 2, 'Numbers to reach')")
    print(f"commit {git_commit()}")
    print(f"{platform.machine()}, {os.cpu_count()} cores, {load()}, Python"
          f" {platform.python_version()}, numpy {np.__version__}")

    t = time.perf_counter()
    robot = load_robot()
    sc = paper_table6()
    for s in (iapf_defaults(), apf_defaults()):
        plan(robot, sc.scene, sc.start, sc.goal, s, environment=sc.environment(robot))
    print("warm-up (robot load, numba kernels from the disk cache or compiled):"
          f" {time.perf_counter() - t:.1f} s")

    part_world(robot, args.reps)
    if args.baseline:
        part_baseline(robot, args.reps, args.baseline)
    part_table6(robot, args.reps)
    if args.only_table6:
        print(f"\ntotal benchmark time {time.perf_counter() - t_start:.0f} s ({load()})")
        return 0

    t = time.perf_counter()
    canopies = [random_canopy(seed) for seed in range(args.canopy_seeds)]
    larges = [large_canopy(seed) for seed in range(args.large_seeds)]
    print(f"\n(scenario generation: {time.perf_counter() - t:.1f} s, not timed below)")
    part_canopies(robot, "b", canopies, args.canopy_reps, TARGET_CANOPY_MS)
    part_canopies(robot, "c", larges, args.large_reps, TARGET_LARGE_MS)
    print(f"\ntotal benchmark time {time.perf_counter() - t_start:.0f} s ({load()})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
