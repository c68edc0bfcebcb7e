"""The functions the pool sends to a worker: ``run_plan_job`` and ``run_cycle_job``.

The pool pickles a function by reference, so the web process must hold the function object;
these two stay light and import ``app.api.worker`` (the numerical core) only when they run,
in a worker, which imported it at warm-up. They live apart from ``app.api.jobs`` so that the
job types and the worker do not import each other: ``tasks -> worker -> jobs``, no cycle.
"""

from __future__ import annotations

from app.api.jobs import CycleJob, PlanJob


def run_plan_job(job: PlanJob) -> dict:
    """``app.api.worker.plan_job``, for the pool."""
    from app.api.worker import plan_job

    return plan_job(job)


def run_cycle_job(job: CycleJob) -> dict:
    """``app.api.worker.cycle_job``, for the pool."""
    from app.api.worker import cycle_job

    return cycle_job(job)
