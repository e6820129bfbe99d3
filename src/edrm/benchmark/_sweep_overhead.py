"""``edrm bench --sweep``: what running a Monte Carlo as a sweep on Dask costs, beside ``edrm montecarlo``.

The same trials of ``paper`` run (a) as one Monte Carlo study on the process pool of :func:`edrm.monte_carlo`
and (b) as a sweep of ``cells`` cells on the default local Dask cluster, in turn, in this process; the ratio of
their trials per second is the sweep's overhead (cluster start, per-task scheduling, the Parquet files). Then a
large sweep reports its time and peak memory (this process and its worker processes together).
"""

from __future__ import annotations

import os
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from edrm.benchmark._bench import machine_description
from edrm.errors import ConfigError, StudyInterrupted
from edrm.scenarios import paper
from edrm.studies import monte_carlo
from edrm.studies._sweep import sweep

__all__ = ["run_sweep_benchmark"]

#: The varied key of the benchmark's sweeps: the circle's radius (m), which leaves a trial's cost unchanged.
_VARIED_KEY = "path.radius"


def _radii(cells: int) -> str:
    return ",".join(f"{0.10 + 0.005 * i:.3f}" for i in range(cells))


class _PeakMemory:
    """The largest resident memory (MiB) of this process and its child processes together, sampled every 0.1 s."""

    def __init__(self) -> None:
        import psutil  # type: ignore[import-untyped,unused-ignore]  # a dependency of dask.distributed

        self._process = psutil.Process()
        self._stop = threading.Event()
        self.peak_mib = 0.0
        self._thread = threading.Thread(target=self._sample, daemon=True)

    def _total_mib(self) -> float:
        import psutil  # type: ignore[import-untyped,unused-ignore]

        total = 0
        for process in [self._process, *self._process.children(recursive=True)]:
            try:
                total += process.memory_info().rss
            except (psutil.NoSuchProcess, psutil.AccessDenied, psutil.ZombieProcess):
                continue
        return total / 2**20

    def _sample(self) -> None:
        while not self._stop.is_set():
            self.peak_mib = max(self.peak_mib, self._total_mib())
            self._stop.wait(0.1)

    def __enter__(self) -> _PeakMemory:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()


def run_sweep_benchmark(
    *,
    cells: int = 10,
    trials_per_cell: int = 2000,
    large_trials: int = 100_000,
    repeats: int = 2,
    workers: int | None = None,
    report: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Time ``cells x trials_per_cell`` trials of ``paper`` as a Monte Carlo and as a sweep, in turn; then a large one.

    Parameters
    ----------
    cells, trials_per_cell : int
        The sweep's grid (``path.radius`` takes ``cells`` values) and trials per cell; the Monte Carlo runs
        ``cells * trials_per_cell`` trials.
    large_trials : int
        Trials of the large sweep (``cells`` cells of ``large_trials // cells``); 0 leaves it out.
    repeats : int
        Alternating runs of each of the two (the medians are compared).
    workers : int, optional
        Processes of both (default: all cores).
    report : callable, optional
        ``report(message)`` before each step.

    Returns
    -------
    dict
        ``montecarlo_s``, ``sweep_s`` (median wall times, s), ``montecarlo_trials_per_s``, ``sweep_trials_per_s``,
        ``sweep_over_montecarlo`` (the ratio of trials per second; 1 = no overhead), ``runs`` (each pair's times),
        ``sweep_chunk_size``, and for the large sweep ``large_sweep_trials``, ``large_sweep_s``,
        ``large_sweep_trials_per_s``, ``large_sweep_peak_memory_mib``.

    Raises
    ------
    StudyInterrupted
        On Ctrl-C, with the numbers measured so far as ``partial``.
    """
    for name, value, lowest in (("cells", cells, 1), ("trials_per_cell", trials_per_cell, 1), ("repeats", repeats, 1),
                                ("large_trials", large_trials, 0)):  # fmt: skip
        if isinstance(value, bool) or not isinstance(value, int) or value < lowest:
            raise ConfigError(f"{name}: {value!r} is not allowed; a whole number >= {lowest} is required")
    say = report or (lambda message: None)
    scenario = paper()
    trials = cells * trials_per_cell
    vary = [f"{_VARIED_KEY}={_radii(cells)}"]
    numbers: dict[str, Any] = {
        "machine": machine_description(), "cpu_count": os.cpu_count(), "cells": cells,
        "trials_per_cell": trials_per_cell, "trials": trials, "workers": workers or os.cpu_count(),
        "varied_key": _VARIED_KEY, "runs": [],
    }  # fmt: skip
    try:
        with tempfile.TemporaryDirectory(prefix="edrm-bench-sweep-") as folder:
            say("warming up (compiling)")
            monte_carlo(scenario, trials=8, seed=0, workers=1)
            pairs: list[tuple[float, float]] = []
            for run in range(repeats):
                say(f"Monte Carlo of {trials} trials ({run + 1}/{repeats})")
                start = time.perf_counter()
                monte_carlo(scenario, trials=trials, seed=run, workers=workers)
                montecarlo_s = time.perf_counter() - start
                say(f"sweep of {cells} x {trials_per_cell} trials on a local Dask cluster ({run + 1}/{repeats})")
                start = time.perf_counter()
                result = sweep(
                    scenario, vary, trials=trials_per_cell, seed=run, out=Path(folder) / f"sweep-{run}", workers=workers
                )
                sweep_s = time.perf_counter() - start
                pairs.append((montecarlo_s, sweep_s))
                numbers["runs"].append({"montecarlo_s": montecarlo_s, "sweep_s": sweep_s})
                numbers["sweep_chunk_size"] = result.chunk_size
            montecarlo_s, sweep_s = (float(np.median([pair[i] for pair in pairs])) for i in (0, 1))
            numbers.update({
                "montecarlo_s": montecarlo_s, "sweep_s": sweep_s, "montecarlo_trials_per_s": trials / montecarlo_s,
                "sweep_trials_per_s": trials / sweep_s, "sweep_over_montecarlo": montecarlo_s / sweep_s,
            })  # fmt: skip
            if large_trials:
                per_cell = max(1, large_trials // cells)
                say(f"large sweep: {cells} x {per_cell} trials")
                with _PeakMemory() as memory:
                    start = time.perf_counter()
                    sweep(scenario, vary, trials=per_cell, seed=0, out=Path(folder) / "large", workers=workers)
                    large_s = time.perf_counter() - start
                numbers.update({
                    "large_sweep_trials": cells * per_cell, "large_sweep_s": large_s,
                    "large_sweep_trials_per_s": cells * per_cell / large_s,
                    "large_sweep_peak_memory_mib": memory.peak_mib,
                })  # fmt: skip
    except KeyboardInterrupt:
        raise StudyInterrupted("sweep benchmark interrupted", partial=numbers) from None
    return numbers
