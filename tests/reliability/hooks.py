"""The job the fault tests' workers run in place of ``run_plan_job``: the real planner,
except for requests whose ``planner.seed`` asks for a fault. It runs in the worker
processes, so it lives in an importable module (the pool pickles it by reference).

A faulty job first writes ``<MARK_DIR>/<seed>-<pid>-<ns>`` (MARK_DIR from the environment the
workers inherited), so a test knows which worker holds it, and that it started at all."""

from __future__ import annotations

import os
import time
from pathlib import Path

from app.api.jobs import PlanJob
from app.api.tasks import run_plan_job

MARK_DIR_ENV = "CITRUS_TEST_MARK_DIR"
HANG_SEED = 7_000_001
"""Never finishes in test time (for killing its worker, and for the hard timeout)."""
SLOW_SEED = 7_000_002
"""Takes ``SLOW_S`` before planning."""
SLOW_S = 1.0


def _mark(seed: int) -> None:
    directory = os.environ.get(MARK_DIR_ENV)
    if directory:
        (Path(directory) / f"{seed}-{os.getpid()}-{time.monotonic_ns()}").touch()


def faulty_plan_job(job: PlanJob) -> dict:
    if job.seed == HANG_SEED:
        _mark(job.seed)
        time.sleep(120.0)
    elif job.seed == SLOW_SEED:
        _mark(job.seed)
        time.sleep(SLOW_S)
    return run_plan_job(job)


def big_reply(size: int) -> bytes:
    """A reply of ``size`` bytes (far more than a socket buffer holds)."""
    return b"r" * size


def length_of(data: bytes) -> int:
    """The size of a job argument (far more than a socket buffer holds)."""
    return len(data)
