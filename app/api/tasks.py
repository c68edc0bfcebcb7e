"""The functions the pool sends to a worker: ``run_plan_job`` and ``run_cycle_job``.

The pool pickles a function by reference, so the web process must hold the function object;
these two stay light and import ``app.api.worker`` (the numerical core) only when they run,
in a worker, which imported it at warm-up. They live apart from ``app.api.jobs`` so that the
job types and the worker do not import each other: ``tasks -> worker -> jobs``, no cycle.
"""

from __future__ import annotations

from app.api.jobs import Answer, CycleJob, PlanJob


def run_plan_job(job: PlanJob) -> Answer:
    """``app.api.worker.plan_answer``, for the pool: the answer validated and serialised."""
    from app.api.worker import plan_answer

    return plan_answer(job)


def run_cycle_job(job: CycleJob) -> Answer:
    """``app.api.worker.cycle_answer``, for the pool."""
    from app.api.worker import cycle_answer

    return cycle_answer(job)
