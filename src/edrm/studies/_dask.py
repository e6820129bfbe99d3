"""Studies on Dask: a local cluster of worker processes by default, or the workers of an existing scheduler.

A study cuts its work into chunks, each a pure function call whose arguments pickle (a scenario and trial
seeds); :class:`DaskEngine` sends them to the workers and yields each result as it arrives. Workers are
processes with one thread each: the compiled kernels hold the GIL.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import sys
import threading
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import numpy as np

from edrm.errors import ConfigError

__all__ = ["DaskEngine", "check_engine_arguments", "open_engine"]


def check_engine_arguments(workers: Any, scheduler: Any, connect_timeout: Any, *, in_process: bool) -> None:
    """Validate ``workers``, ``scheduler`` and ``connect_timeout`` (option names as on the command line).

    ``in_process``: whether ``workers=0`` (every chunk in the calling process, without Dask) is allowed.
    """
    lowest = 0 if in_process else 1
    if workers is not None and (
        isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < lowest
    ):
        zero = ", 0 (every chunk in this process, without Dask)" if in_process else ""
        raise ConfigError(
            f"--workers: {workers!r} is not allowed; a whole number >= 1{zero} or None (all cores) is required"
        )
    if scheduler is not None:
        if not isinstance(scheduler, str) or "://" not in scheduler:
            raise ConfigError(
                f"--scheduler: {scheduler!r} is not allowed; a Dask scheduler address such as tcp://host:8786 "
                "is required (or none for a local cluster)"
            )
        if workers is not None:
            raise ConfigError(
                f"--workers: {workers!r} is not allowed with --scheduler {scheduler}; the scheduler's workers run "
                "the chunks (leave --workers out)"
            )
    if isinstance(connect_timeout, bool) or not isinstance(connect_timeout, (int, float)) or not connect_timeout > 0:
        raise ConfigError(f"--connect-timeout: {connect_timeout!r} is not allowed; a number of seconds > 0 is required")


@contextlib.contextmanager
def sigint_deferred() -> Iterator[None]:
    """Hold Ctrl-C back while a cluster starts, then raise it.

    ``LocalCluster`` cleans up after an ``Exception`` but not after a ``KeyboardInterrupt``, which would leave
    half-started worker processes running.
    """
    pending: list[object] = []
    try:
        previous = signal.signal(signal.SIGINT, lambda *args: pending.append(args))
    except ValueError:  # not the main thread: signals cannot be handled here
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if pending:
        raise KeyboardInterrupt


class _WorkerStderr:
    """The stderr of a local cluster's worker processes: a pipe, forwarded to this process's stderr by a thread.

    A terminal's Ctrl-C reaches the whole process group, the worker processes too: each raises KeyboardInterrupt
    wherever it is (importing, in its event loop) and prints a traceback, while this process, which decides, closes
    the cluster. No signal setting reaches those processes (multiprocessing's spawn resets the signal mask, and the
    handlers are process-wide), so their stderr is filtered instead: a traceback that ends in KeyboardInterrupt is
    dropped, and once :meth:`silence` is called (the cluster is closing) nothing more is written. Each line waits
    :data:`HOLD_S` before it is written, so that a worker's traceback printed at the Ctrl-C, just before this process
    starts closing, is dropped too. What else the workers write (an error of theirs) comes through.
    """

    #: Seconds a line waits before it is written (workers write only on errors: no one waits for it).
    HOLD_S = 0.5

    def __init__(self) -> None:
        self._read, self._write = os.pipe()
        self._out = os.dup(2)
        self._quiet = threading.Event()
        self._thread = threading.Thread(target=self._forward, name="edrm-dask-stderr", daemon=True)
        self._thread.start()

    @contextlib.contextmanager
    def inherited(self) -> Iterator[None]:
        """File descriptor 2 is the pipe while the cluster starts its processes, which keep it; then as before."""
        sys.stderr.flush()
        os.dup2(self._write, 2)
        try:
            yield
        finally:
            sys.stderr.flush()
            os.dup2(self._out, 2)
            os.close(self._write)  # the workers hold the pipe now: it ends when the last of them exits

    def silence(self) -> None:
        """Write nothing more (the cluster is closing)."""
        self._quiet.set()

    def close(self, timeout: float = 2.0) -> None:
        """Wait a moment for the workers' last lines (they have exited), then stop."""
        self._quiet.set()
        self._thread.join(timeout)

    def _forward(self) -> None:
        block: list[bytes] = []
        with open(self._read, "rb", buffering=0, closefd=True) as pipe, open(self._out, "wb", closefd=False) as out:
            for line in iter(pipe.readline, b""):
                arrived = time.monotonic()
                if block or line.startswith(b"Traceback (most recent call last):"):
                    block.append(line)
                    if line[:1] in (b" ", b"\t") or line.startswith(b"Traceback"):
                        continue  # a traceback goes on to its exception's line
                    lines, block = block, []
                    if b"KeyboardInterrupt" in line:
                        continue
                else:
                    lines = [line]
                if not self._quiet.wait(max(0.0, arrived + self.HOLD_S - time.monotonic())):
                    out.write(b"".join(lines))
                    out.flush()


@contextlib.contextmanager
def _sigint_ignored() -> Iterator[None]:
    """Ignore Ctrl-C (in the main thread; elsewhere signals cannot be set, and Python delivers none there)."""
    try:
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


@contextlib.contextmanager
def _quiet_shutdown() -> Iterator[None]:
    """Silence Dask's loggers in this process while a client and its cluster close (an interrupted study).

    Closing with tasks outstanding makes distributed log cancelled tasks and closed comms as errors, with
    tracebacks, in the scheduler and nanny of a local cluster (which run in this process); they say nothing
    the user needs after a Ctrl-C or at the end.
    """
    loggers = [logging.getLogger(name) for name in ("distributed", "tornado", "asyncio")]
    levels = [logger.level for logger in loggers]
    for logger in loggers:
        logger.setLevel(logging.CRITICAL + 1)
    try:
        yield
    finally:
        for logger, level in zip(loggers, levels, strict=True):
            logger.setLevel(level)


class DaskEngine:
    """A Dask client and, without a scheduler address, the local cluster it owns; :meth:`close` stops both.

    Parameters
    ----------
    workers : int, optional
        Worker processes of the local cluster (default: all cores); not used with ``scheduler``.
    scheduler : str, optional
        A running scheduler's address, ``tcp://host:port``.
    connect_timeout : float
        Seconds to wait for ``scheduler`` before a :class:`~edrm.errors.ConfigError`.
    """

    def __init__(self, workers: int | None, scheduler: str | None, connect_timeout: float) -> None:
        from distributed import Client, LocalCluster  # type: ignore[import-untyped,unused-ignore]

        self.cluster: Any = None
        self._stderr: _WorkerStderr | None = None
        self.futures: list[Any] = []
        if scheduler is None:
            self._stderr = _WorkerStderr()
            with self._stderr.inherited():
                self.cluster = LocalCluster(
                    n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True, host="127.0.0.1",
                    # no dashboard; the scheduler's own HTTP server (health, metrics) takes any free port, not 8787
                    dashboard_address=None, scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                    # each worker imports the study code as it starts, not on its first task
                    preload=["edrm.studies._montecarlo"], silence_logs=logging.ERROR,
                )  # fmt: skip
                self.client = Client(self.cluster)
        else:
            try:
                self.client = Client(scheduler, timeout=connect_timeout)
            except (OSError, TimeoutError) as error:
                raise ConfigError(
                    f"--scheduler {scheduler}: cannot connect within {connect_timeout:g} s: {error}; give the address "
                    "of a running Dask scheduler (dask scheduler prints it), or no --scheduler for a local cluster"
                ) from None

    def workers(self) -> int:
        """Worker threads (one per process) the scheduler knows now; at least 1."""
        return max(1, sum(self.client.nthreads().values()))

    def run(
        self, function: Callable[..., Any], jobs: Sequence[tuple[str, tuple[Any, ...]]]
    ) -> Iterator[tuple[int, Any, BaseException | None]]:
        """``function(*arguments)`` for each ``(name, arguments)`` job, as tasks: ``(job index, result, error)``.

        Results come in the order they finish; ``error`` is what the task raised (or Dask's
        ``KilledWorker`` when the workers running it kept dying), and then ``result`` is None. A
        worker that dies once has its tasks recomputed elsewhere by the scheduler. Task keys are
        unique to this call, so two studies on one shared scheduler never share a result.
        """
        from distributed import as_completed  # type: ignore[import-untyped,unused-ignore]

        token = uuid.uuid4().hex[:12]
        index_of: dict[Any, int] = {}
        futures = []
        for index, (name, arguments) in enumerate(jobs):
            future = self.client.submit(function, *arguments, key=f"edrm-{name}-{token}", pure=False)
            futures.append(future)
            index_of[future.key] = index
        self.futures = futures
        for future in as_completed(futures):
            try:
                result = future.result()
            except Exception as error:
                yield index_of[future.key], None, error
                continue
            future.release()  # the client holds the result now; the worker may forget it
            yield index_of[future.key], result, None

    def close(self) -> None:
        """Cancel the outstanding tasks and disconnect; a local cluster's worker processes stop.

        A Ctrl-C while it closes is ignored: closing is what a Ctrl-C asks for (a second one, pressed because the
        first seems slow, would otherwise stop the close half-way and leave the workers running).
        """
        if self._stderr is not None:
            self._stderr.silence()
        with _sigint_ignored(), _quiet_shutdown():
            try:
                if self.futures:
                    self.client.cancel(self.futures)
            finally:
                try:
                    self.client.close()
                finally:
                    if self.cluster is not None:
                        self.cluster.close()
                    if self._stderr is not None:
                        self._stderr.close()


def open_engine(
    workers: int | None, scheduler: str | None, connect_timeout: float, *, meanwhile: Callable[[], Any] | None = None
) -> DaskEngine:
    """A :class:`DaskEngine`; a Ctrl-C while the local cluster starts is raised once it has, then closed.

    ``meanwhile``: work of the caller's own to do in this thread while the cluster starts in another (the start
    takes about a second: worker processes spawn and import edrm); what it raises is raised once the engine is
    closed again.
    """
    started: dict[str, Any] = {}

    def start() -> None:
        try:
            started["engine"] = DaskEngine(workers, scheduler, float(connect_timeout))
        except BaseException as error:  # raised in the caller's thread below
            started["error"] = error

    failure: BaseException | None = None
    try:
        with sigint_deferred():
            thread = threading.Thread(target=start, name="edrm-dask-start", daemon=True)
            thread.start()
            try:
                if meanwhile is not None:
                    meanwhile()
            except BaseException as error:
                failure = error
            finally:
                thread.join()
    except KeyboardInterrupt:
        failure = failure or KeyboardInterrupt()
    engine: DaskEngine | None = started.get("engine")
    if failure is None and "error" in started:
        failure = started["error"]
    if failure is not None:
        if engine is not None:
            engine.close()
        raise failure
    assert engine is not None  # the thread either made it or recorded its error
    return engine
