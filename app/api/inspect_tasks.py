"""The functions the pool sends to a worker for the inspection routes.

Light like ``app.api.tasks``: each imports ``app.api.inspect_worker`` (the numerical core) only
when it runs, in a worker: ``inspect_tasks -> inspect_worker -> inspect_jobs``, no cycle.
"""

from __future__ import annotations

from app.api.inspect_jobs import CheckJob, FKJob, IKJob


def run_fk_job(job: FKJob) -> dict:
    """``app.api.inspect_worker.fk_job``, for the pool."""
    from app.api.inspect_worker import fk_job

    return fk_job(job)


def run_ik_job(job: IKJob) -> dict:
    """``app.api.inspect_worker.ik_job``, for the pool."""
    from app.api.inspect_worker import ik_job

    return ik_job(job)


def run_check_job(job: CheckJob) -> dict:
    """``app.api.inspect_worker.check_job``, for the pool."""
    from app.api.inspect_worker import check_job

    return check_job(job)
