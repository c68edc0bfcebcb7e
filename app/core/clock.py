"""The clock of the job being planned: its deadline, and whether it has been cancelled.

A service job (one ``/plan`` or ``/plan/cycle`` request) has one time budget for everything
it does: converting the scene, IK, the planning loop, the fallback. Its worker opens a
``job(budget_s, cancelled=...)`` around it; inside it

- ``left()`` is what remains of the budget (``plan`` never plans past it, whatever its
  settings say, so the scene's preprocessing and the IK before it count too);
- ``now()`` is the clock the compiled loops read where they check their budget
  (``planning.loop``, ``planning.rrt``): ``time.perf_counter()``, or +inf once the job is
  cancelled, so each loop stops at its next check (every 32 field iterations, every
  ``check_every`` RRT iterations: well under a millisecond) as if its budget were spent;
- ``check()`` raises ``Cancelled`` once the job is cancelled (``plan`` calls it when its
  loops return), so nothing is smoothed, timed or serialised for a client that has gone.

Outside a job (a script, a test, the reproduction) there is no deadline and nothing is ever
cancelled: ``left()`` is inf and ``now()`` is ``time.perf_counter()``. The state is a context
variable, so threads (and the compiled loops' object-mode blocks, which run in the calling
thread) see their own job.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass


class Cancelled(Exception):
    """The job was cancelled (its client went away); nobody waits for its answer."""


@dataclass(frozen=True)
class _Job:
    deadline: float
    """``time.perf_counter()`` value at which the budget is spent (inf: none)."""
    cancelled: Callable[[], bool] | None
    """Whether the job has been cancelled (read at every clock check; must be cheap)."""


_NONE = _Job(math.inf, None)
_JOB: ContextVar[_Job] = ContextVar("citrus_planner_job", default=_NONE)


@contextmanager
def job(budget_s: float | None = None, *, cancelled: Callable[[], bool] | None = None
        ) -> Iterator[None]:
    """Run the block as a job of ``budget_s`` seconds from now (None: the enclosing job's
    deadline, or none), cancelled when ``cancelled()`` turns true (None: the enclosing job's
    test). Nested jobs keep the nearer deadline."""
    outer = _JOB.get()
    deadline = outer.deadline
    if budget_s is not None:
        deadline = min(deadline, time.perf_counter() + float(budget_s))
    token = _JOB.set(_Job(deadline, cancelled if cancelled is not None else outer.cancelled))
    try:
        yield
    finally:
        _JOB.reset(token)


def is_cancelled() -> bool:
    """Whether the current job has been cancelled."""
    test = _JOB.get().cancelled
    return test is not None and bool(test())


def now() -> float:
    """``time.perf_counter()``, or +inf once the job is cancelled (every budget check fires)."""
    if is_cancelled():
        return math.inf
    return time.perf_counter()


def left() -> float:
    """Seconds left of the current job's budget (inf: no deadline; <= 0: spent or cancelled)."""
    current = _JOB.get()
    if current.cancelled is not None and current.cancelled():
        return -math.inf
    return current.deadline - time.perf_counter()


def check() -> None:
    """Raise ``Cancelled`` when the current job has been cancelled."""
    if is_cancelled():
        raise Cancelled("the job was cancelled")


__all__ = ["Cancelled", "check", "is_cancelled", "job", "left", "now"]
