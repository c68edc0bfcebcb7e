"""A pool of planning worker processes with a bounded queue, timeouts and replacement.

Why not ``concurrent.futures.ProcessPoolExecutor``: when one of its workers dies the whole
executor breaks and every request in flight fails with it, and a job past its timeout cannot be
stopped (the worker stays busy, the pool wedges). Here each worker is a ``spawn``-ed process
with its own pipe, so

- a worker that dies fails only the request it was running (``WorkerDied``), and is replaced;
- a job past its hard timeout gets its worker killed and replaced (``WorkerTimeout``);
- admission is bounded: at most ``size + queue_size`` requests in flight, the next one gets
  ``PoolBusy`` at once (the service answers 503 with Retry-After) instead of queueing forever;
- the event loop never blocks on a result: it watches each pipe with ``loop.add_reader``.

Each worker loads the robot and warms the compiled kernels before it takes work
(``app.api.worker.initialize``). This module is imported by the web process and stays light:
the heavy imports happen in the workers.
"""

from __future__ import annotations

import asyncio
import contextvars
import gc
import logging
import multiprocessing
import os
import signal
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any

from app.core import clock  # pure Python, like app.core.errors: the web process stays light
from app.core.errors import PlannerInputError

log = logging.getLogger("citrus_planner.pool")

current_admission: contextvars.ContextVar["Admission | None"] = contextvars.ContextVar(
    "current_admission", default=None)
"""The slot the service took for the request being handled (``AdmissionGate`` sets it);
``WorkerPool.run`` uses it when it is given none, so every planning route counts once."""

RESPAWN_FIRST_DELAY_S = 0.1
RESPAWN_MAX_DELAY_S = 5.0
"""Back-off between attempts to create a replacement worker's process (``WorkerPool._respawn``)."""

_THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")


class PoolError(Exception):
    """Base of the pool's own failures (not the planner's input errors)."""


class PoolBusy(PoolError):
    """Every worker is busy and the queue is full; try again after ``retry_after_s``."""

    def __init__(self, retry_after_s: int, message: str = "all workers are busy and the queue is full"):
        super().__init__(message)
        self.retry_after_s = retry_after_s


class QueueTimeout(PoolBusy):
    """The request waited longer than the queue timeout for a free worker."""


class PoolUnavailable(PoolError):
    """The pool is not running (starting, shutting down, or no worker could start)."""

    def __init__(self, message: str, retry_after_s: int = 1):
        super().__init__(message)
        self.retry_after_s = retry_after_s


class WorkerDied(PoolError):
    """The worker running the request exited (crash, out of memory, killed)."""

    def __init__(self, pid: int | None, exitcode: int | None):
        super().__init__(f"the worker process (pid {pid}) died with exit code {exitcode}")
        self.pid = pid
        self.exitcode = exitcode


class WorkerTimeout(PoolError):
    """The job ran past its hard wall-clock timeout; its worker was killed and replaced."""

    def __init__(self, timeout_s: float):
        super().__init__(f"planning did not finish within {timeout_s:.3g} s; the worker was replaced")
        self.timeout_s = timeout_s


class JobCancelled(PoolError):
    """The job was cancelled in its worker (nobody waited for it any more)."""


class WorkerError(PoolError):
    """The job raised an unexpected exception in the worker (a bug, not bad input)."""

    def __init__(self, type_name: str, message: str, remote_traceback: str):
        super().__init__(f"{type_name}: {message}")
        self.type_name = type_name
        self.remote_traceback = remote_traceback


# -- the worker process -------------------------------------------------------------------------


def _worker_main(conn: Connection, robot: str, warmup: bool, cancel=None, index: int = 0) -> None:
    """Entry point of a worker process: initialise, then run jobs until told to stop.

    ``index``: the worker's number; odd ones warm the motion's kernels first
    (``initialize(motion_first=True)``), so that on a fresh machine two workers compile the
    two halves side by side instead of the same kernels twice.

    ``cancel``: a shared integer the parent sets to a job's number when nobody waits for that
    job any more; the job's clock (``app.core.clock``) reads it, so the compiled loops stop at
    their next clock check and the job ends with ``Cancelled`` (answered ``cancelled``).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C goes to the server, which stops us
    for name in _THREAD_ENV:  # one thread per worker, so workers = cores (before numpy loads)
        os.environ.setdefault(name, "1")
    try:
        from app.api.worker import initialize

        info = initialize(robot, warmup=warmup, motion_first=index % 2 == 1)
        # what the start-up built lives as long as the process: out of the collector's sight,
        # so a full collection during a request scans the request's objects only (measured:
        # a full collection of a warm worker's ~270 000 objects took 100-200 ms)
        gc.collect()
        gc.freeze()
    except BaseException:  # report any start-up failure to the parent, then exit
        conn.send(("startup_failed", traceback.format_exc()))
        return
    conn.send(("ready", info))
    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            return  # the parent is gone
        if message is None:
            return
        fn, args, number = message
        try:
            with clock.job(cancelled=None if cancel is None
                           else (lambda number=number: cancel.value == number)):
                reply = ("ok", fn(*args))
        except clock.Cancelled:
            reply = ("cancelled",)
        except PlannerInputError as exc:
            reply = ("input_error", type(exc), exc.message, exc.field)
        except Exception as exc:
            reply = ("error", type(exc).__name__, str(exc), traceback.format_exc())
        try:
            conn.send(reply)
        except Exception as exc:  # e.g. an unpicklable result: still answer the parent
            conn.send(("error", type(exc).__name__, str(exc), traceback.format_exc()))


# -- the parent's view --------------------------------------------------------------------------


@dataclass
class _Worker:
    index: int
    process: multiprocessing.process.BaseProcess
    conn: Connection
    state: str = "starting"  # starting | idle | busy | dead
    info: dict | None = None
    job: asyncio.Future | None = None
    ready: asyncio.Future | None = None
    cancel: Any = None
    """Shared with the process: the number of a job nobody waits for (``_worker_main``)."""
    number: int = 0
    """The number of the job it runs (or ran last)."""

    @property
    def pid(self) -> int | None:
        return self.process.pid


@dataclass(frozen=True)
class PoolStats:
    size: int
    alive: int
    busy: int
    waiting: int
    in_flight: int
    capacity: int
    restarts: int
    robot_loaded: bool
    running: bool


class WorkerPool:
    """``size`` planning processes; ``run`` submits a job and awaits its result.

    Create it, ``await start()`` (in the app's lifespan), ``await run(fn, *args, timeout=...)``
    from request handlers, ``await close()`` at shutdown. ``fn`` must be a module-level function
    (it is pickled by reference); it runs in a worker with the robot loaded.
    """

    def __init__(
        self,
        size: int,
        queue_size: int,
        *,
        robot: str = "ec63m",
        warmup: bool = True,
        retry_after_s: int = 1,
        start_method: str = "spawn",
    ) -> None:
        if size < 1 or queue_size < 0:
            raise ValueError("size must be >= 1 and queue_size >= 0")
        self.size = size
        self.queue_size = queue_size
        self.robot = robot
        self.warmup = warmup
        self.retry_after_s = retry_after_s
        self._ctx = multiprocessing.get_context(start_method)
        self._workers: dict[int, _Worker] = {}
        self._idle: asyncio.Queue[_Worker | None] | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._in_flight = 0
        self._waiting = 0
        self._restarts = 0
        self._numbers = 0
        self._running = False
        self._started = False
        self._closing = False
        self._startup_timeout_s = 300.0
        self._start_failures: dict[int, int] = {}
        self._background: set[asyncio.Task] = set()

    # -- lifecycle ------------------------------------------------------------------------------

    @property
    def capacity(self) -> int:
        """Most requests admitted at once: one per worker plus the queue."""
        return self.size + self.queue_size

    @property
    def full(self) -> bool:
        """``capacity`` requests are admitted: the next one would be refused (``PoolBusy``)."""
        return self._in_flight >= self.capacity

    async def start(self, timeout_s: float = 300.0) -> None:
        """Start every worker and wait until each has loaded the robot and warmed up.

        Raises ``PoolUnavailable`` when a worker fails to start (its traceback is logged).
        """
        self._loop = asyncio.get_running_loop()
        self._idle = asyncio.Queue()
        self._startup_timeout_s = timeout_s
        workers = [await self._spawn(i) for i in range(self.size)]
        try:
            await asyncio.wait_for(
                asyncio.gather(*(w.ready for w in workers)), timeout=timeout_s
            )
        except BaseException:
            await self.close()
            raise
        self._running = True
        self._started = True
        log.info("worker pool ready: %d workers (pids %s)", self.size, self.worker_pids())

    async def close(self, timeout_s: float = 5.0) -> None:
        """Stop every worker (politely, then by force) and fail whatever is still pending."""
        self._closing = True
        self._running = False
        for task in list(self._background):
            task.cancel()
        if self._idle is not None:
            for _ in range(self._waiting):
                self._idle.put_nowait(None)  # wakes every request waiting for a worker
        workers = list(self._workers.values())
        for w in workers:
            self._forget(w)
            if w.state != "dead":
                try:
                    w.conn.send(None)
                except OSError:
                    pass
            for fut in (w.job, w.ready):
                if fut is not None and not fut.done():
                    fut.set_exception(PoolUnavailable("the service is shutting down"))
        loop = asyncio.get_running_loop()
        await asyncio.gather(
            *(loop.run_in_executor(None, _stop_process, w.process, timeout_s) for w in workers)
        )
        for w in workers:
            w.conn.close()
        self._workers.clear()

    def stop_admitting(self) -> None:
        """Refuse new work from now on (``PoolUnavailable``: 503 ``unavailable``) and wake every
        request waiting for a worker with the same; jobs already planning go on. For the stop
        signal (``app.api.lifecycle.begin_shutdown``): safe from a signal handler or another
        thread. ``close`` follows once the open connections have drained."""
        self._running = False
        if self._loop is not None and not self._loop.is_closed():
            self._loop.call_soon_threadsafe(self._wake_waiting)

    def _wake_waiting(self) -> None:
        if self._idle is not None:
            for _ in range(self._waiting):
                self._idle.put_nowait(None)

    async def _spawn(self, index: int) -> _Worker:
        """Start worker ``index``; raises (``OSError``...) when the process cannot be created,
        leaving nothing open behind."""
        parent, child = self._ctx.Pipe(duplex=True)
        try:
            cancel = self._ctx.RawValue("q", 0)
            process = self._ctx.Process(
                target=_worker_main,
                args=(child, self.robot, self.warmup, cancel, index),
                name=f"citrus-planner-worker-{index}",
                daemon=True,
            )
            await asyncio.get_running_loop().run_in_executor(None, process.start)
        except BaseException:
            parent.close()
            child.close()
            raise
        child.close()  # the parent keeps one end only, so a dead worker reads as EOF
        worker = _Worker(index, process, parent, cancel=cancel)
        worker.ready = self._loop.create_future()
        worker.ready.add_done_callback(_silence)
        self._workers[index] = worker
        self._loop.add_reader(parent.fileno(), self._on_readable, worker)
        # uvloop's add_reader makes the socket non-blocking; Connection.recv/send are written
        # for a blocking one, so a reply larger than the socket buffer (a dense trajectory,
        # ~700 kB) then failed half-read with BlockingIOError and the worker was buried as
        # dead. The loop only polls the socket for readiness; blocking mode suits it.
        os.set_blocking(parent.fileno(), True)
        return worker

    def _forget(self, worker: _Worker) -> None:
        try:
            self._loop.remove_reader(worker.conn.fileno())
        except (OSError, ValueError):
            pass

    # -- messages from workers ------------------------------------------------------------------

    def _on_readable(self, worker: _Worker) -> None:
        try:
            message = worker.conn.recv()
        except (EOFError, OSError):
            self._on_death(worker)
            return
        except Exception as exc:  # an undecodable reply: fail the job, do not trust the pipe
            log.exception("unreadable reply from worker %s", worker.pid)
            self._fail_job(worker, WorkerError(type(exc).__name__, str(exc), ""))
            worker.process.kill()
            return
        kind = message[0]
        if kind == "ready":
            worker.info = message[1]
            worker.state = "idle"
            log.info("worker %d (pid %s) ready in %.0f ms", worker.index, worker.pid,
                     worker.info.get("warmup_ms", 0.0))
            self._start_failures.pop(worker.index, None)
            if not worker.ready.done():
                worker.ready.set_result(worker.info)
            if not self._closing:
                self._idle.put_nowait(worker)
            return
        if kind == "startup_failed":
            log.error("worker %d failed to start:\n%s", worker.index, message[1])
            if not worker.ready.done():
                worker.ready.set_exception(PoolUnavailable("a planning worker failed to start"))
            return
        job, worker.job = worker.job, None
        worker.state = "idle"
        if job is not None and not job.done():
            if kind == "ok":
                job.set_result(message[1])
            elif kind == "cancelled":
                job.set_exception(JobCancelled("the job was cancelled"))
            elif kind == "input_error":
                _, cls, text, field = message
                job.set_exception(cls(text, field=field))
            else:
                _, type_name, text, remote = message
                log.error("planning job failed in worker %s:\n%s", worker.pid, remote)
                job.set_exception(WorkerError(type_name, text, remote))
        if not self._closing:
            self._idle.put_nowait(worker)

    def _fail_job(self, worker: _Worker, exc: BaseException) -> None:
        job, worker.job = worker.job, None
        if job is not None and not job.done():
            job.set_exception(exc)

    def _on_death(self, worker: _Worker) -> None:
        if worker.state == "dead":
            return
        was = worker.state
        worker.state = "dead"
        self._forget(worker)
        task = self._loop.create_task(self._bury(worker, was))
        self._background.add(task)
        task.add_done_callback(self._background.discard)

    async def _bury(self, worker: _Worker, was: str) -> None:
        """Reap the dead process, fail its job, start a replacement (unless shutting down)."""
        loop = asyncio.get_running_loop()
        await loop.run_in_executor(None, _stop_process, worker.process, 1.0)
        worker.conn.close()
        exitcode = worker.process.exitcode
        log.error("worker %d (pid %s) died with exit code %s while %s",
                  worker.index, worker.pid, exitcode, was)
        self._fail_job(worker, WorkerDied(worker.pid, exitcode))
        if worker.ready is not None and not worker.ready.done():
            worker.ready.set_exception(PoolUnavailable("a planning worker died while starting"))
        if self._workers.get(worker.index) is worker:
            del self._workers[worker.index]
        if self._closing or not self._started:
            return
        self._restarts += 1
        # a worker that cannot even start (was == "starting") is retried with a back-off
        failures = self._start_failures.get(worker.index, 0) + 1 if was == "starting" else 0
        self._start_failures[worker.index] = failures
        await asyncio.sleep(0.0 if failures == 0 else min(2.0 ** (failures - 1), 30.0))
        replacement = await self._respawn(worker.index)
        if replacement is None:
            return
        try:
            await asyncio.wait_for(asyncio.shield(replacement.ready), self._startup_timeout_s)
        except asyncio.TimeoutError:
            log.error("replacement worker %d did not warm up in %.0f s: killing it",
                      worker.index, self._startup_timeout_s)
            replacement.process.kill()  # its EOF buries it and tries again
        except PoolError:
            pass  # it died while starting: its own burial retries

    async def _respawn(self, index: int) -> _Worker | None:
        """Start worker ``index`` again, retrying with a back-off (0.1 s doubling to
        ``RESPAWN_MAX_DELAY_S``) while the process cannot even be created, e.g. ``Pipe()``
        raising EMFILE while the descriptors are exhausted (issue 15: the first failure ended
        this task and the pool stayed ``degraded`` for good). None once the pool closes."""
        delay = RESPAWN_FIRST_DELAY_S
        attempts = 0
        while not self._closing:
            try:
                return await self._spawn(index)
            except Exception as exc:
                attempts += 1
                log.error("could not start a replacement for worker %d (%s: %s); retrying "
                          "in %.1f s", index, type(exc).__name__, exc, delay,
                          extra={"fields": {"event": "respawn_failed", "worker": index,
                                            "attempt": attempts}})
                await asyncio.sleep(delay)
                delay = min(2.0 * delay, RESPAWN_MAX_DELAY_S)
        return None

    # -- running jobs ---------------------------------------------------------------------------

    def admit(self) -> "Admission":
        """Take one of the ``capacity`` admission slots now (the service does it as soon as a
        planning request's body has arrived, before parsing it), or raise ``PoolBusy`` /
        ``PoolUnavailable``. Pass it to ``run``; ``release()`` it if ``run`` is never called."""
        if not self._running:
            raise PoolUnavailable("the planning workers are not running", self.retry_after_s)
        if self.full:
            raise PoolBusy(self.retry_after_s)
        self._in_flight += 1
        return Admission(self)

    async def run(
        self,
        fn: Callable[..., Any],
        *args: Any,
        timeout_s: float,
        queue_timeout_s: float = 10.0,
        admission: "Admission | None" = None,
    ) -> Any:
        """Run ``fn(*args)`` in a worker and return its result.

        ``admission``: a slot taken earlier with ``admit()`` (default: the request's, from
        ``current_admission``; ``run`` takes one itself when there is none, or when that one
        is already in use by another job) and released when the job ends. Raises ``PoolBusy`` when ``capacity``
        requests are already admitted, ``QueueTimeout`` after ``queue_timeout_s`` without a
        free worker, ``WorkerTimeout`` when the job runs past ``timeout_s`` (its worker is
        killed and replaced), ``WorkerDied``, ``WorkerError``, ``PoolUnavailable``, and
        re-raises the planner's ``PlannerInputError`` from the worker.
        """
        if admission is None:
            admission = current_admission.get()
        if admission is None or not admission.held or admission.owned_by_pool:
            admission = self.admit()
        elif not self._running:
            admission.release()
            raise PoolUnavailable("the planning workers are not running", self.retry_after_s)
        admission.owned_by_pool = True
        handed_over = False
        try:
            worker = await self._acquire(queue_timeout_s)
            job = self._loop.create_future()
            job.add_done_callback(_silence)
            worker.job = job
            worker.state = "busy"
            self._numbers += 1
            worker.number = self._numbers
            deadline = self._loop.time() + timeout_s
            try:
                worker.conn.send((fn, args, worker.number))
            except OSError:
                self._on_death(worker)
            try:
                return await asyncio.wait_for(asyncio.shield(job), timeout_s)
            except asyncio.TimeoutError:
                if job.done() and not job.cancelled():
                    return job.result()  # the reply landed as the timeout fired
                self._kill_if_still_on(worker, job, timeout_s)
                raise WorkerTimeout(timeout_s) from None
            except asyncio.CancelledError:
                # the caller left (its client disconnected): the job is cancelled in its worker
                # (the compiled loops stop at their next clock check: a few ms), keeping its
                # worker and its admission slot until it ends; the hard timeout still guards it
                if not job.done():
                    handed_over = True
                    self._cancel(worker, job)
                    self._watch(worker, job, deadline, timeout_s, admission)
                raise
        finally:
            if not handed_over:
                admission.release()

    def _cancel(self, worker: _Worker, job: asyncio.Future) -> None:
        """Ask ``worker`` to stop ``job`` (its number in the shared value, read by the job's
        clock; a job that has already ended is left alone: the next one has a new number)."""
        if worker.job is job and worker.cancel is not None:
            worker.cancel.value = worker.number

    def _kill_if_still_on(self, worker: _Worker, job: asyncio.Future, timeout_s: float) -> None:
        if worker.job is job:
            log.error("job past its %.3g s timeout in worker %s: killing it", timeout_s, worker.pid)
            job.cancel()
            worker.process.kill()  # EOF follows: the worker is buried and replaced

    def _watch(self, worker: _Worker, job: asyncio.Future, deadline: float, timeout_s: float,
               admission: "Admission") -> None:
        """Keep the hard timeout of a job nobody waits for any more; free its slot when it ends."""

        async def watch() -> None:
            try:
                await asyncio.wait_for(asyncio.shield(job), max(deadline - self._loop.time(), 0.0))
            except asyncio.TimeoutError:
                if not job.done():
                    self._kill_if_still_on(worker, job, timeout_s)
            except Exception:
                pass  # its outcome (an input error, the worker's death) has nobody to go to
            finally:
                admission.release()

        task = self._loop.create_task(watch())
        self._background.add(task)
        task.add_done_callback(self._background.discard)

    async def _acquire(self, queue_timeout_s: float) -> _Worker:
        self._waiting += 1
        try:
            async with asyncio.timeout(queue_timeout_s):
                while True:
                    worker = await self._idle.get()
                    if worker is None or self._closing or not self._running:
                        if worker is not None:
                            self._idle.put_nowait(worker)  # still idle, for the jobs left
                        raise PoolUnavailable("the service is shutting down", self.retry_after_s)
                    if worker.state == "idle":
                        return worker
        except TimeoutError:
            raise QueueTimeout(
                self.retry_after_s, f"no worker became free within {queue_timeout_s:.3g} s"
            ) from None
        finally:
            self._waiting -= 1

    # -- observation ----------------------------------------------------------------------------

    def stats(self) -> PoolStats:
        alive = [w for w in self._workers.values() if w.state in ("idle", "busy")]
        return PoolStats(
            size=self.size,
            alive=len(alive),
            busy=sum(w.state == "busy" for w in alive),
            waiting=self._waiting,
            in_flight=self._in_flight,
            capacity=self.capacity,
            restarts=self._restarts,
            robot_loaded=bool(alive) and all(w.info is not None for w in alive),
            running=self._running,
        )

    def worker_pids(self) -> list[int]:
        """PIDs of the live workers (for operators and tests)."""
        return [w.pid for w in self._workers.values() if w.state in ("idle", "busy")]

    def busy_pids(self) -> list[int]:
        """PIDs of the workers running a job right now."""
        return [w.pid for w in self._workers.values() if w.state == "busy"]


class Admission:
    """One admission slot of a ``WorkerPool``, from ``admit()`` until ``release()`` (idempotent).

    Once handed to ``run`` (``owned_by_pool``) the pool releases it when the job ends, also
    when the caller has gone away by then; until then, whoever took it releases it.
    """

    __slots__ = ("_pool", "held", "owned_by_pool")

    def __init__(self, pool: WorkerPool) -> None:
        self._pool = pool
        self.held = True
        self.owned_by_pool = False

    def release(self) -> None:
        if self.held:
            self.held = False
            self._pool._in_flight -= 1


def _stop_process(process: multiprocessing.process.BaseProcess, timeout_s: float) -> None:
    """Join ``process``; terminate, then kill it if it does not exit in time (blocking)."""
    process.join(timeout_s)
    if process.is_alive():
        process.terminate()
        process.join(1.0)
    if process.is_alive():
        process.kill()
        process.join()


def _silence(future: asyncio.Future) -> None:
    """Retrieve a future's exception so an abandoned one is not logged as never retrieved."""
    if not future.cancelled():
        future.exception()
