"""Job functions the tests put in place of ``run_plan_job`` (through ``get_plan_job``).

They run in the worker processes, so they live in an importable module (the pool pickles a
function by reference); the workers inherit the test process's ``sys.path``.
"""

from __future__ import annotations

import time

from app.api.jobs import PlanJob
from app.api.tasks import run_plan_job

SLOW_S = 0.5


def slow_plan_job(job: PlanJob) -> dict:
    """A plan that takes at least ``SLOW_S`` seconds: holds a worker for the queue tests."""
    time.sleep(SLOW_S)
    return run_plan_job(job)


def hanging_job(job: PlanJob) -> dict:
    """Never finishes in test time: for killing a worker mid-request and for the hard timeout."""
    time.sleep(120.0)
    return run_plan_job(job)


def failing_job(job: PlanJob) -> dict:
    """A bug in the worker (not bad input)."""
    raise RuntimeError("simulated planner bug")


def sleep_and_return(seconds: float) -> float:
    """Any job: sleeps, then returns its argument (for the pool's own tests)."""
    time.sleep(seconds)
    return seconds


def plain_plan_job(job: PlanJob) -> dict:
    """The answer as plain JSON types (``app.api.worker.plan_job``), as the service's job
    functions returned it before issue 14: the route validates and serialises it itself."""
    from app.api.worker import plan_job

    return plan_job(job)
