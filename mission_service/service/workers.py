"""A pool of worker processes for the service's CPU-heavy jobs (plans, smoke simulations).

Jobs run off the event loop, one per worker process at a time. A job is a top-level
function ``fn(payload, report)`` (importable by name, as ``spawn`` needs) that returns
something picklable; ``report(event)`` sends a progress dict back while it runs. The
caller gets a :class:`concurrent.futures.Future`. One dispatcher thread feeds the
workers and reads their results; a worker that dies fails its job with the reason and
is replaced, and a running job can be cancelled by replacing its worker. Workers ignore
Ctrl-C (the service stops them) and exit when the service's end of their pipe closes.
"""

from __future__ import annotations

import contextlib
import importlib
import itertools
import logging
import multiprocessing as mp
import os
import signal
import socket
import threading
from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures import Future
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from typing import Any

from threadpoolctl import threadpool_limits

log = logging.getLogger(__name__)

EXIT_WAIT_S = 5.0
"""How long a worker whose pipe closed may take to exit before it is killed."""

Report = Callable[[dict], None]
Task = Callable[[Any, Report], Any]


class JobError(RuntimeError):
    """A job failed: in its function (the message says why) or because its worker died."""


class PoolClosed(JobError):
    """The pool was closed before the job finished."""


def _worker_main(conn: Connection, nice: int, preload: Sequence[str]) -> None:
    """The loop of one worker process: run jobs from ``conn`` until it closes."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if nice:
        os.nice(nice)
    for name in preload:
        importlib.import_module(name)
    # the pool runs as many processes as it may use cores: each one's BLAS on one thread
    # (two threads a worker made a 10-drone re-plan twice as slow on two loaded cores)
    threadpool_limits(1)
    conn.send(("ready", None, None))
    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            return
        if message is None:
            return
        job_id, fn, payload = message

        def report(event: dict, job_id: str = job_id) -> None:
            conn.send(("event", job_id, event))

        try:
            result = fn(payload, report)
        except Exception as exc:  # the job's failure is its result, reported to the caller
            conn.send(("error", job_id, f"{type(exc).__name__}: {exc}"))
            continue
        try:
            conn.send(("done", job_id, result))
        except Exception as exc:  # e.g. an unpicklable result
            conn.send(("error", job_id, f"cannot send the result back: {exc}"))


@dataclass
class _Job:
    id: str
    fn: Task
    payload: Any
    on_event: Report | None
    future: Future = field(default_factory=Future)


@dataclass
class _Worker:
    process: mp.process.BaseProcess
    conn: Connection
    ready: bool = False
    job: _Job | None = None


class WorkerPool:
    """``workers`` processes (``spawn``), each running one job at a time.

    Parameters
    ----------
    workers : number of processes.
    nice : niceness added in each worker (0 leaves it), so request handling stays fast.
    preload : modules each worker imports before it reports ready.
    """

    def __init__(self, workers: int, *, nice: int = 0, preload: Sequence[str] = ()) -> None:
        if workers < 1:
            raise ValueError(f"workers must be at least 1, got {workers}")
        self.size = workers
        self._nice = nice
        self._preload = tuple(preload)
        self._ctx = mp.get_context("spawn")
        self._lock = threading.Lock()
        self._queue: deque[_Job] = deque()
        self._cancel: set[str] = set()
        self._workers: list[_Worker] = []
        self._ids = itertools.count()
        self._closed = False
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._thread = threading.Thread(target=self._run, name="worker-pool", daemon=True)

    # -- public -----------------------------------------------------------------------

    def start(self) -> WorkerPool:
        """Start the processes and the dispatcher; returns at once (see :attr:`ready_workers`)."""
        self._workers = [self._spawn() for _ in range(self.size)]
        self._thread.start()
        return self

    @property
    def ready_workers(self) -> int:
        """Workers that are up and have imported their modules."""
        return sum(1 for w in self._workers if w.ready and w.process.is_alive())

    def submit(self, fn: Task, payload: Any, *, on_event: Report | None = None, job_id: str | None = None) -> Future:
        """Queue ``fn(payload, report)``; the future gives its result or a :class:`JobError`.

        ``on_event`` is called with each dict the job reports, in the dispatcher thread.
        """
        job = _Job(job_id or f"job-{next(self._ids)}", fn, payload, on_event)
        with self._lock:
            if self._closed:
                raise PoolClosed("the worker pool is closed")
            self._queue.append(job)
        self._wake()
        return job.future

    def cancel(self, job_id: str) -> None:
        """Stop the job ``job_id``: drop it if queued, replace its worker if running."""
        with self._lock:
            self._cancel.add(job_id)
        self._wake()

    def close(self) -> None:
        """Stop every worker (running jobs are killed) and fail what has not finished."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        self._wake()
        if self._thread.is_alive():
            self._thread.join(timeout=10.0)
        for w in self._workers:
            if w.job is None:
                with contextlib.suppress(OSError, ValueError):
                    w.conn.send(None)
        for w in self._workers:
            w.process.join(timeout=0.5 if w.job is None else 0.0)
            if w.process.is_alive():
                w.process.terminate()
                w.process.join(timeout=5.0)
            if w.process.is_alive():
                w.process.kill()
                w.process.join(timeout=5.0)
            w.conn.close()
            if w.job is not None:
                self._fail(w.job, PoolClosed("interrupted: the service stopped while the job ran"))
                w.job = None
        with self._lock:
            pending, self._queue = list(self._queue), deque()
        for job in pending:
            self._fail(job, PoolClosed("interrupted: the service stopped before the job ran"))
        self._wake_r.close()
        self._wake_w.close()

    # -- dispatcher -------------------------------------------------------------------

    def _spawn(self) -> _Worker:
        parent, child = self._ctx.Pipe(duplex=True)
        process = self._ctx.Process(
            target=_worker_main, args=(child, self._nice, self._preload), name="mission-worker", daemon=True
        )
        process.start()
        child.close()
        return _Worker(process, parent)

    def _wake(self) -> None:
        with contextlib.suppress(OSError):
            self._wake_w.send(b"\0")

    @staticmethod
    def _fail(job: _Job, exc: BaseException) -> None:
        if not job.future.done():
            job.future.set_exception(exc)

    def _replace(self, index: int, reason: str) -> None:
        """Kill worker ``index`` (if alive), fail its job with ``reason`` and start another."""
        w = self._workers[index]
        if w.process.is_alive():
            w.process.kill()
        w.process.join(timeout=5.0)
        w.conn.close()
        if w.job is not None:
            self._fail(w.job, JobError(reason))
        self._workers[index] = self._spawn()

    def _died(self, index: int) -> None:
        """Worker ``index``'s pipe closed or its process ended: fail its job with its exit code, replace it.

        A process's end of the pipe closes as it exits, before its exit status can be read,
        so it is waited for first (and killed, if it lives on without its pipe).
        """
        w = self._workers[index]
        w.process.join(timeout=EXIT_WAIT_S)
        code = w.process.exitcode
        self._replace(
            index,
            f"the worker process died (exit code {code})"
            if code is not None
            else "the worker's pipe closed while its process lived on",
        )

    def _apply_cancellations(self) -> None:
        with self._lock:
            cancel, self._cancel = self._cancel, set()
            if cancel:
                kept = deque(j for j in self._queue if j.id not in cancel)
                for job in self._queue:
                    if job.id in cancel:
                        self._fail(job, JobError("cancelled"))
                self._queue = kept
        for i, w in enumerate(self._workers):
            if w.job is not None and w.job.id in cancel:
                self._replace(i, "cancelled")

    def _assign(self) -> None:
        for w in self._workers:
            if not (w.ready and w.job is None):
                continue
            with self._lock:
                if not self._queue:
                    return
                job = self._queue.popleft()
            if not job.future.set_running_or_notify_cancel():
                continue
            try:
                w.conn.send((job.id, job.fn, job.payload))
            except Exception as exc:  # e.g. an unpicklable payload: the job fails, the worker is fine
                self._fail(job, JobError(f"cannot send the job to a worker: {exc}"))
                continue
            w.job = job

    def _on_message(self, index: int) -> None:
        w = self._workers[index]
        try:
            kind, job_id, data = w.conn.recv()
        except (EOFError, OSError):
            self._died(index)
            return
        if kind == "ready":
            w.ready = True
            return
        job = w.job
        if job is None or job.id != job_id:
            return
        if kind == "event":
            if job.on_event is not None:
                try:
                    job.on_event(data)
                except Exception:
                    log.exception("progress callback of %s failed", job_id)
            return
        w.job = None
        if kind == "done":
            job.future.set_result(data)
        else:
            job.future.set_exception(JobError(data))

    def _run(self) -> None:
        while True:
            with self._lock:
                if self._closed:
                    return
            self._apply_cancellations()
            self._assign()
            conns = {w.conn: i for i, w in enumerate(self._workers)}
            sentinels = {w.process.sentinel: i for i, w in enumerate(self._workers)}
            for obj in wait([*conns, *sentinels, self._wake_r]):
                if obj is self._wake_r:
                    with contextlib.suppress(OSError):
                        self._wake_r.recv(4096)
                elif obj in conns:
                    if self._workers[conns[obj]].conn is obj:  # not replaced meanwhile
                        self._on_message(conns[obj])
                elif obj in sentinels:
                    i = sentinels[obj]
                    w = self._workers[i]
                    if w.process.sentinel == obj and not w.process.is_alive():
                        while w.conn.poll():  # a result sent just before exiting still counts
                            self._on_message(i)
                            if self._workers[i] is not w:
                                break
                        if self._workers[i] is w:
                            self._died(i)
