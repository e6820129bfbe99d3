"""Parameter sweeps: a Monte Carlo study in every cell of a grid, run on Dask, stored as Parquet, resumable.

A sweep runs the same N trials -- the same trial seeds, hence the same sampled plants (common random numbers)
-- in every cell of :func:`~edrm.studies._sweep_grid.sweep_grid`. The work is cut into chunks (a cell and a
range of its trials); each chunk is a pure function of the cell's scenario and the trials' seeds, so a chunk
computed again, on any worker, in any chunking, gives the same rows bit for bit.

Storage (``out/``)
------------------
``sweep.json``
    The sweep's identity: the varied keys and their values, the base scenario's TOML, the seed, the trial
    count, the chunk size and the edrm version. A rerun into the same folder with the same identity resumes.
``chunks/cell-CCCC-trials-SSSSSS-EEEEEE.parquet``
    One file per chunk (trials ``SSSSSS .. EEEEEE - 1`` of cell ``CCCC``), written by the client as each chunk
    arrives: first to ``NAME.parquet.partial``, then moved into place with :func:`os.replace` (atomic), so a
    file under its final name is always whole. The rows hold no run-dependent value (no time, host, worker):
    a recomputed chunk is byte-identical.
``summary.csv``
    Written once every chunk is stored: per cell and metric, the median, 95th percentile and max over the ok
    trials, and the cell's ok and failed trial counts (:meth:`SweepResult.summary`).

Columns of a chunk (and of :attr:`SweepResult.table`): ``cell`` (int64), one column per varied key named by the
key (scalars as given -- one Arrow type per axis; a list or table value, or an axis mixing types, as its JSON
text), ``trial`` (int64, 0 .. trials - 1), ``seed`` (uint64), ``status`` ("ok", "diverged", "singular"),
``reason`` ("" for ok), ``failure_time_s`` (null for ok), the sampled parameters (the Monte Carlo's
``parameter_names``; where cells sample different ones the table holds their union, null where a cell has none),
then each :data:`edrm.analysis.METRIC_KEYS` metric (float64, null for a failed trial or a metric the task lacks,
where the Monte Carlo has NaN; ``steps`` is int64). Null, Parquet's missing value, stands for every "no value".

The chunk size rule
-------------------
A chunk should take about a second of compute, so that Dask's per-task cost (milliseconds) and the client's
file write are small beside it, yet there should be at least :data:`_CHUNKS_PER_WORKER` chunks per worker so
that the load balances and an interrupted sweep loses little. The default is therefore
``min(trials, ceil(1 s / t), ceil(cells * trials / (4 * workers)))``, at least 1, where ``t`` is an estimated
trial cost: ``duration * control_rate`` control steps times a per-step cost of the core that runs the first cell
(:data:`_STEP_SECONDS`, measured: about 0.2 us for the two-link compiled core, which runs 64 trials in lockstep
-- the paper's 10 s trial takes ~2 ms, so ~500 trials a chunk --, 0.4 us per joint for the core for URDF arms,
120 us for the readable path). On the two-link core a chunk larger than one kernel batch (64 trials) is rounded
down to whole batches. When resuming without an explicit ``chunk_size``, the stored one is used (the chunk files
depend on it).
"""

from __future__ import annotations

import csv
import json
import math
import os
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa  # type: ignore[import-untyped,unused-ignore]
import pyarrow.parquet as pq  # type: ignore[import-untyped,unused-ignore]

from edrm.analysis import METRIC_KEYS
from edrm.config import Scenario
from edrm.errors import ConfigError, StudyInterrupted, SweepError
from edrm.studies._dask import DaskEngine, check_engine_arguments, open_engine
from edrm.studies._memory import MemoryPart, require_study_memory, trial_bytes, worker_part
from edrm.studies._montecarlo import (
    _BATCH,
    FAILURE_REASONS,
    STATUS_NAMES,
    _cell_work,
    _check_study_arguments,
    announce_work_compilation,
    chunk_outcomes,
    trial_seeds,
)
from edrm.studies._sweep_grid import Axis, SweepGrid, _plain, sweep_grid

__all__ = ["SweepResult", "read_sweep", "sweep"]

#: The format of ``sweep.json`` (raised when its meaning changes).
_FORMAT = 1
_JSON_NAME = "sweep.json"
_SUMMARY_NAME = "summary.csv"
_CHUNKS = "chunks"
#: The suffix of a chunk file being written; it does not end in ``.parquet``, so a reader never takes it.
_PARTIAL = ".partial"
#: Seconds of compute per control step of one trial, per core, measured on this project's machine (for the chunk
#: size rule only): the two-link core (in batches), the core for URDF arms per joint, the readable path.
_STEP_SECONDS = {"compiled": 2e-7, "chain_per_joint": 4e-7, "readable": 1.2e-4}
_TARGET_CHUNK_SECONDS = 1.0
_CHUNKS_PER_WORKER = 4


# -- the chunks and their files -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Chunk:
    cell: int
    start: int
    stop: int

    @property
    def name(self) -> str:
        return f"cell-{self.cell:04d}-trials-{self.start:06d}-{self.stop:06d}.parquet"


def _axis_columns(grid: SweepGrid) -> list[tuple[str, pa.DataType, list[Any]]]:
    """Per axis: its key, its Arrow type and its values as stored (lists, tables and mixed types as JSON text)."""
    columns = []
    for axis in grid.axes:
        values: list[Any] = list(axis.values)
        kind: pa.DataType | None = None
        if not any(isinstance(v, (list, tuple, dict)) for v in values):
            try:
                kind = pa.array(values).type
            except (pa.ArrowInvalid, pa.ArrowTypeError, TypeError, ValueError):
                kind = None  # e.g. true and 1 together: no one Arrow type holds both as given
        if kind is None or pa.types.is_null(kind):
            kind, values = pa.string(), [json.dumps(_plain(v)) for v in values]
        else:
            values = pa.array(values, type=kind).to_pylist()
        columns.append((axis.key, kind, values))
    return columns


def _cell_axis_values(grid: SweepGrid, axes: list[tuple[str, pa.DataType, list[Any]]], cell: int) -> list[Any]:
    """The stored value of each axis in ``cell``."""
    values = grid.cells[cell].values
    out = []
    for (_key, _kind, stored), axis, value in zip(axes, grid.axes, values, strict=True):
        # the cell's values are the axis's own objects (itertools.product): identity, as 1 == True would mislead
        out.append(stored[next(i for i, v in enumerate(axis.values) if v is value)])
    return out


def _chunk_table(
    chunk: _Chunk, axes: list[tuple[str, pa.DataType, list[Any]]], axis_values: list[Any], outcome: dict[str, Any],
    seeds: np.ndarray,
) -> pa.Table:  # fmt: skip
    """The rows of one chunk as a Table (column order of the module docstring)."""
    n = chunk.stop - chunk.start
    codes = outcome["codes"]
    columns: dict[str, pa.Array] = {"cell": pa.array(np.full(n, chunk.cell, dtype=np.int64))}
    for (key, kind, _stored), value in zip(axes, axis_values, strict=True):
        columns[key] = pa.array([value] * n, type=kind)
    columns["trial"] = pa.array(np.arange(chunk.start, chunk.stop, dtype=np.int64))
    columns["seed"] = pa.array(np.asarray(seeds, dtype=np.uint64), type=pa.uint64())
    columns["status"] = pa.array([STATUS_NAMES[int(c)] for c in codes], type=pa.string())
    columns["reason"] = pa.array([FAILURE_REASONS[int(c)] for c in codes], type=pa.string())
    # NaN ("no value": an ok trial's failure time, a failed trial's metrics, a metric the task lacks) is stored as
    # null, Parquet's missing value; it also lets Table.equals compare tables (NaN != NaN)
    columns["failure_time_s"] = pa.array(outcome["failure_time"], type=pa.float64(), from_pandas=True)
    for i, name in enumerate(outcome["parameter_names"]):
        columns[name] = pa.array(outcome["parameters"][:, i], type=pa.float64(), from_pandas=True)
    metrics = outcome["metrics"]
    for i, key in enumerate(METRIC_KEYS):
        if key == "steps":  # a count: int, null where the trial failed (its metrics are NaN)
            ok = ~np.isnan(metrics[:, i])
            steps = np.where(ok, metrics[:, i], 0).astype(np.int64)
            columns[key] = pa.array(steps, type=pa.int64(), mask=~ok)
        else:
            columns[key] = pa.array(metrics[:, i], type=pa.float64(), from_pandas=True)
    return pa.table(columns)


def _write_atomic(path: Path, write: Callable[[Path], object]) -> None:
    """Write ``path`` through a temporary sibling and :func:`os.replace`; no temporary survives, even on Ctrl-C."""
    temporary = path.with_name(path.name + _PARTIAL)
    try:
        write(temporary)
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)


def _write_chunk(folder: Path, chunk: _Chunk, table: pa.Table) -> None:
    # no statistics-free options or timestamps to worry about: Parquet stores none; the writer's version string
    # ("parquet-cpp-arrow version ...") is the only non-data text, and it is the same for the same pyarrow
    _write_atomic(folder / chunk.name, lambda path: pq.write_table(table, path))


def _read_table(folder: Path, chunks: Sequence[_Chunk]) -> pa.Table | None:
    """The rows of the stored chunks, sorted by cell and trial; None if none is stored."""
    tables = [pq.read_table(folder / c.name) for c in chunks if (folder / c.name).exists()]
    if not tables:
        return None
    fixed = [name for name in tables[0].column_names if name not in METRIC_KEYS]
    fixed = fixed[: fixed.index("failure_time_s") + 1]
    parameters: dict[str, None] = {}  # their union, in order of first appearance (cell order)
    for table in tables:
        parameters.update((name, None) for name in table.column_names if name not in fixed and name not in METRIC_KEYS)
    table = pa.concat_tables(tables, promote_options="default")
    table = table.select([*fixed, *parameters, *METRIC_KEYS])
    return table.sort_by([("cell", "ascending"), ("trial", "ascending")])


# -- the result -----------------------------------------------------------------------------------------------------
@dataclass(frozen=True, kw_only=True, eq=False)
class SweepResult:
    """A sweep: one row per (cell, trial) stored.

    Attributes
    ----------
    table : pyarrow.Table
        Every stored row, sorted by cell and trial (columns: see the module docstring). An interrupted sweep
        holds the chunks that were complete.
    grid : SweepGrid
        The cells.
    out : pathlib.Path
        The sweep's folder.
    interrupted : bool
        True when chunks are missing (Ctrl-C, or :func:`read_sweep` of an unfinished sweep).
    seed, trials, chunk_size : int
        The sweep's seed, trials per cell and trials per chunk.
    computed : int
        Chunks computed by this run (the others were on disk already); 0 for :func:`read_sweep`.
    """

    table: pa.Table
    grid: SweepGrid
    out: Path
    interrupted: bool
    seed: int
    trials: int
    chunk_size: int
    computed: int = 0
    _axes: list[tuple[str, pa.DataType, list[Any]]] = field(default_factory=list, repr=False)

    def summary(self) -> list[dict[str, Any]]:
        """Per cell (in cell order) and metric: median, p95 and max over the cell's ok trials, ok and failures.

        Each dict: ``cell``, the varied keys' stored values, ``metric``, ``ok``, ``failures``, ``median``,
        ``p95``, ``max`` (None where no ok trial has a value, e.g. the orientation errors of a planar task).
        A cell with no stored row is left out.
        """
        rows: list[dict[str, Any]] = []
        if self.table.num_rows == 0:
            return rows
        cells = self.table.column("cell").to_numpy()
        status = np.array(self.table.column("status").to_pylist(), dtype=object)
        keys = [axis.key for axis in self.grid.axes]
        for cell in np.unique(cells):
            rows_of_cell = cells == cell
            ok = rows_of_cell & (status == "ok")
            first = int(np.flatnonzero(rows_of_cell)[0])
            labels = {key: self.table.column(key)[first].as_py() for key in keys}
            for metric in METRIC_KEYS:
                column = self.table.column(metric).to_numpy(zero_copy_only=False).astype(float)[ok]
                column = column[~np.isnan(column)]  # NaN: a metric the task lacks
                statistics: dict[str, float | None] = {"median": None, "p95": None, "max": None}
                if column.size:
                    statistics = {
                        "median": float(np.median(column)), "p95": float(np.percentile(column, 95)),
                        "max": float(np.max(column)),
                    }  # fmt: skip
                rows.append({
                    "cell": int(cell), **labels, "metric": metric, "ok": int(np.count_nonzero(ok)),
                    "failures": int(np.count_nonzero(rows_of_cell & ~(status == "ok"))), **statistics,
                })  # fmt: skip
        return rows

    def _write_summary(self) -> None:
        rows = self.summary()
        if not rows:
            return

        def write(path: Path) -> None:
            with open(path, "w", newline="", encoding="utf-8") as handle:
                writer = csv.writer(handle)
                writer.writerow(rows[0])
                for row in rows:
                    writer.writerow(["" if v is None else repr(v) if isinstance(v, float) else v for v in row.values()])

        _write_atomic(self.out / _SUMMARY_NAME, write)


# -- checks ------------------------------------------------------------------------------------------------------------
def _identity(grid: SweepGrid, seed: int, trials: int, chunk_size: int) -> dict[str, Any]:
    from edrm._version import __version__

    described = grid.to_json()
    identity = {
        "format": _FORMAT, "keys": described["keys"], "values": described["values"], "cells": described["cells"],
        "base": grid.base.to_toml(), "seed": seed, "trials": trials, "chunk_size": chunk_size,
        "edrm_version": __version__,
    }  # fmt: skip
    return json.loads(json.dumps(identity))  # as it reads back: tuples as lists


def _check_arguments(workers: Any, scheduler: Any, connect_timeout: Any, chunk_size: Any) -> None:
    check_engine_arguments(workers, scheduler, connect_timeout, in_process=True)
    if chunk_size is not None and (
        isinstance(chunk_size, bool) or not isinstance(chunk_size, (int, np.integer)) or chunk_size < 1
    ):
        raise ConfigError(f"--chunk-size: {chunk_size!r} is not allowed; a whole number >= 1 (or None) is required")


def _check_cells(grid: SweepGrid) -> None:
    """Refuse, before any work, the cells a Monte Carlo study cannot run (its only check beyond the build's)."""
    bad = [cell for cell in grid.cells if cell.scenario.simulation.control_mode != "sampled"]
    if bad:
        keys = [axis.key for axis in grid.axes]
        names = ", ".join(
            f"cell {c.index} (" + ", ".join(f"{k}={v!r}" for k, v in zip(keys, c.values, strict=True)) + ")"
            for c in bad
        )
        raise ConfigError(
            f"sweep: simulation.control_mode 'continuous' is not available in {names}; sweeps run on the compiled "
            "sampled-data core: use 'sampled'"
        )


def _require_memory(grid: SweepGrid, trials: int, workers: int | None, scheduler: str | None) -> None:
    """Refuse a sweep whose rows read back, seeds and local worker processes would not fit in memory (a lower bound).

    The chunks are written to disk as they finish, but the sweep holds every trial's seed, and its result (and
    summary.csv) reads every stored row back. Each declared uncertain parameter counts one column (a per-joint one
    is more), so the estimate is at most what the sweep takes.
    """
    parameters = max(len(cell.scenario.uncertainty.parameters) for cell in grid.cells)
    local = 0 if scheduler is not None else (os.cpu_count() or 1) if workers is None else int(workers)
    require_study_memory(
        [MemoryPart("--trials", trials, 8 + len(grid.cells) * trial_bytes(parameters, len(grid.axes)),
                    f"each trial's seed and its rows of the {len(grid.cells)} cells, which the result reads back "
                    "from the stored chunks"),
         worker_part(local)],
        study="a sweep",
        hint="sweep fewer trials per cell or fewer cells (the chunks stream to disk, the summary reads them back)",
    )  # fmt: skip


def _default_chunk_size(grid: SweepGrid, trials: int, workers: int) -> int:
    """The chunk size rule of the module docstring."""
    work = _cell_work(grid.cells[0].scenario, None, None)
    simulation = grid.cells[0].scenario.simulation
    steps = simulation.duration * simulation.control_rate
    if work["readable"] is None:
        step_seconds = _STEP_SECONDS["compiled"]
    elif work["chain"]:
        step_seconds = _STEP_SECONDS["chain_per_joint"] * work["built"].plant.n_joints
    else:
        step_seconds = _STEP_SECONDS["readable"]
    for_time = math.ceil(_TARGET_CHUNK_SECONDS / max(1e-9, steps * step_seconds))
    for_balance = math.ceil(len(grid.cells) * trials / (_CHUNKS_PER_WORKER * max(1, workers)))
    size = max(1, min(trials, for_time, for_balance))
    if work["readable"] is None and _BATCH < size < trials:  # whole kernel batches: no short batch per chunk
        size -= size % _BATCH
    return size


def _prepare_folder(out: Path, identity: dict[str, Any], chunk_size: int | None, overwrite: bool) -> int | None:
    """Check ``out`` against the sweep; clear it for ``overwrite``; the stored chunk size to resume with, or None."""
    text = str(out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out: {text!r} is not allowed: it is a file; a folder (new, or a sweep's) is required")
    described = out / _JSON_NAME
    chunks = out / _CHUNKS
    stored: dict[str, Any] | None = None
    if described.exists():
        try:
            stored = json.loads(described.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            stored = None
    if overwrite:
        _clear(out)
        return None
    if stored is None:
        if described.exists() or (chunks.exists() and any(chunks.iterdir())) or (out / _SUMMARY_NAME).exists():
            raise ConfigError(
                f"--out: {text!r} holds sweep files but no readable {_JSON_NAME}; use another --out, or --overwrite "
                "to remove them"
            )
        return None
    same = {k: v for k, v in stored.items() if k != "chunk_size"} == {
        k: v for k, v in identity.items() if k != "chunk_size"
    }
    if not same:
        differing = sorted(
            k for k in identity.keys() | stored.keys() if k != "chunk_size" and stored.get(k) != identity.get(k)
        )
        raise ConfigError(
            f"--out: {text!r} holds another sweep (it differs in {', '.join(differing)}); use another --out, or "
            "--overwrite to replace it"
        )
    if chunk_size is not None and chunk_size != stored.get("chunk_size"):
        raise ConfigError(
            f"--chunk-size: {chunk_size} is not allowed when resuming the sweep in --out {text!r}, stored with chunk "
            f"size {stored.get('chunk_size')}; give that size or none (or --overwrite)"
        )
    return int(stored["chunk_size"])


def is_sweep_file(name: str) -> bool:
    """Whether ``name`` (a '/'-separated path relative to a sweep's folder) is a file this store writes there.

    ``sweep.json``, ``summary.csv``, ``chunks/*.parquet`` and a chunk being written (``chunks/*.partial``):
    anything else in the folder is not the sweep's (the CLI refuses such a folder, as every command does).
    """
    folder, _, file = name.rpartition("/")
    if not folder:
        return file in (_JSON_NAME, _SUMMARY_NAME)
    return folder == _CHUNKS and (file.endswith(".parquet") or file.endswith(_PARTIAL))


def _clear(out: Path) -> None:
    """Remove the files of a sweep (and only those) from ``out``."""
    chunks = out / _CHUNKS
    if chunks.is_dir():
        for path in chunks.iterdir():
            if path.is_file() and (path.name.endswith(".parquet") or path.name.endswith(_PARTIAL)):
                path.unlink()
    for name in (_JSON_NAME, _SUMMARY_NAME):
        (out / name).unlink(missing_ok=True)


# -- the engines ---------------------------------------------------------------------------------------------------
def _in_process(jobs: Sequence[tuple[str, tuple[Any, ...]]]) -> Iterator[tuple[int, Any, BaseException | None]]:
    """The jobs run one after the other in this process, yielded as :meth:`DaskEngine.run` yields them."""
    for index, (_name, arguments) in enumerate(jobs):
        try:
            outcome = chunk_outcomes(*arguments)
        except Exception as error:  # reported as a Dask task's error is: naming the chunk
            yield index, None, error
            return
        yield index, outcome, None


# -- the public API ---------------------------------------------------------------------------------------------------
def sweep(
    scenario: Scenario,
    vary: Sequence[str | Axis],
    *,
    trials: int,
    seed: int = 0,
    out: str | os.PathLike[str],
    workers: int | None = None,
    scheduler: str | None = None,
    connect_timeout: float = 10.0,
    chunk_size: int | None = None,
    overwrite: bool = False,
    progress: Callable[[int, int, int], None] | None = None,
) -> SweepResult:
    """Run a Monte Carlo study of ``trials`` trials in every cell of ``sweep_grid(scenario, vary)``.

    Every cell runs the same trial seeds (trial i: ``trial_seeds(seed, trials)[i]``), so cells that sample the
    same parameters see the same plants. The rows are the same bit for bit whatever the engine, the workers and
    the chunk size.

    Parameters
    ----------
    scenario : Scenario
        The base scenario.
    vary : sequence of str or Axis
        The varied keys (``--vary`` texts or :class:`Axis`).
    trials : int
        Trials per cell (> 0).
    seed : int
        The sweep's seed (>= 0).
    out : path
        The folder to write (created); an existing one holding the same sweep is resumed.
    workers : int, optional
        Local worker processes (default: all cores); ``0`` runs every chunk in this process, without Dask (the
        reference; no process is started). Not allowed with ``scheduler``.
    scheduler : str, optional
        A running Dask scheduler's address (``tcp://host:port``); default: a local cluster of ``workers``
        processes, one thread each, closed at the end.
    connect_timeout : float
        Seconds to wait for ``scheduler``.
    chunk_size : int, optional
        Trials per chunk (default: the module docstring's rule; when resuming, the stored size).
    overwrite : bool
        Replace a different sweep in ``out`` (its chunks, json and summary are removed first; nothing else).
    progress : callable, optional
        ``progress(trials_done, trials_total, cells_done)`` after each stored chunk (done counts stored chunks of
        earlier runs too).

    Returns
    -------
    SweepResult

    Raises
    ------
    ConfigError
        An invalid grid or argument, an unreachable scheduler, or ``out`` holding another sweep.
    SweepError
        A chunk's task failed (the chunks already stored are kept).
    StudyInterrupted
        On Ctrl-C: the outstanding tasks are cancelled, the cluster closed, the completed chunks kept and no
        temporary file left; ``partial`` is the :class:`SweepResult` of the stored chunks (``interrupted=True``
        unless every chunk was stored: a Ctrl-C while the cluster closed or the summary was written).
    """
    _check_study_arguments(scenario, trials, seed, None)
    _check_arguments(workers, scheduler, connect_timeout, chunk_size)
    trials, seed = int(trials), int(seed)
    grid = sweep_grid(scenario, vary)
    _check_cells(grid)
    _require_memory(grid, trials, workers, scheduler)
    folder = Path(os.fspath(out))
    # the identity without the chunk size decides whether out holds this sweep, before any cluster starts
    stored_size = _prepare_folder(folder, _identity(grid, seed, trials, 0), chunk_size, overwrite)
    chunks_folder = folder / _CHUNKS
    chunks_folder.mkdir(parents=True, exist_ok=True)
    for leftover in chunks_folder.glob(f"*{_PARTIAL}"):  # a killed run's half-written file
        leftover.unlink()
    (folder / _SUMMARY_NAME).unlink(missing_ok=True)  # it describes a complete sweep only

    engine: DaskEngine | None = None
    computed = 0
    size = 1
    chunks: list[_Chunk] = []
    axes = _axis_columns(grid)
    try:
        if workers != 0:
            # the first cell's work (for the chunk size rule) is built while the cluster starts
            engine = open_engine(
                workers, scheduler, float(connect_timeout),
                meanwhile=lambda: _cell_work(grid.cells[0].scenario, None, None),
            )  # fmt: skip
        size = (
            int(chunk_size) if chunk_size is not None else stored_size
            if stored_size is not None else _default_chunk_size(grid, trials, engine.workers() if engine else 1)
        )  # fmt: skip
        announce_work_compilation(_cell_work(grid.cells[0].scenario, None, None))  # the first cell's core
        identity = _identity(grid, seed, trials, size)
        text = json.dumps(identity, indent=2) + "\n"
        _write_atomic(folder / _JSON_NAME, lambda path: path.write_bytes(text.encode("utf-8")))
        seeds = trial_seeds(seed, trials)
        chunks = [
            _Chunk(cell.index, start, min(start + size, trials))
            for cell in grid.cells
            for start in range(0, trials, size)
        ]
        missing = [c for c in chunks if not (chunks_folder / c.name).exists()]
        # whole chunks first, the shorter last ones of each cell at the end: the workers finish closer together
        missing.sort(key=lambda c: c.start - c.stop)
        keys = {cell.index: cell.scenario.model_dump_json() for cell in grid.cells}
        jobs = [
            (f"sweep-cell{c.cell}-{c.start}-{c.stop}", (grid.cells[c.cell].scenario, seeds[c.start : c.stop], None,
                                                        keys[c.cell]))
            for c in missing
        ]  # fmt: skip
        left = {cell.index: 0 for cell in grid.cells}
        for c in missing:
            left[c.cell] += 1
        done = trials * len(grid.cells) - sum(c.stop - c.start for c in missing)
        total = trials * len(grid.cells)
        stream = engine.run(chunk_outcomes, jobs) if engine is not None else _in_process(jobs)
        for index, outcome, error in stream:
            chunk = missing[index]
            if error is not None:
                cell = grid.cells[chunk.cell]
                labels = ", ".join(f"{a.key}={v!r}" for a, v in zip(grid.axes, cell.values, strict=True))
                raise SweepError(
                    f"sweep: the chunk of cell {chunk.cell} ({labels}), trials {chunk.start}..{chunk.stop - 1}, "
                    f"failed: {type(error).__name__}: {error}; the chunks already stored in {folder} are kept "
                    "(rerun to resume)"
                ) from error
            table = _chunk_table(
                chunk, axes, _cell_axis_values(grid, axes, chunk.cell), outcome, seeds[chunk.start : chunk.stop]
            )
            _write_chunk(chunks_folder, chunk, table)
            computed += 1
            done += chunk.stop - chunk.start
            left[chunk.cell] -= 1
            if progress is not None:
                progress(done, total, sum(1 for n in left.values() if n == 0))
        # closing the cluster takes a while: a Ctrl-C then, or while the summary is written, is an interrupt too
        if engine is not None:
            closing, engine = engine, None
            closing.close()
        result = _result(grid, folder, chunks, seed, trials, size, computed, axes)
        result._write_summary()
    except KeyboardInterrupt:
        if engine is not None:
            closing, engine = engine, None
            closing.close()
        partial = _result(grid, folder, chunks, seed, trials, size, computed, axes)
        stored = partial.table.num_rows
        total = trials * len(grid.cells)
        what = "summary.csv not written" if stored == total else "rerun with the same --out to resume"
        raise StudyInterrupted(
            f"sweep interrupted: {stored} of {total} trials stored in {folder}; {what}",
            partial=partial,
        ) from None
    finally:
        if engine is not None:
            engine.close()
    return result


def _result(
    grid: SweepGrid, folder: Path, chunks: list[_Chunk], seed: int, trials: int, size: int, computed: int,
    axes: list[tuple[str, pa.DataType, list[Any]]],
) -> SweepResult:  # fmt: skip
    table = _read_table(folder / _CHUNKS, chunks)
    complete = bool(chunks) and all((folder / _CHUNKS / c.name).exists() for c in chunks)
    if table is None:
        table = pa.table({})
    return SweepResult(
        table=table, grid=grid, out=folder, interrupted=not complete, seed=seed, trials=trials, chunk_size=size,
        computed=computed, _axes=axes,
    )  # fmt: skip


def read_sweep(out: str | os.PathLike[str]) -> SweepResult:
    """The sweep stored in ``out`` (complete or not: ``interrupted`` says), its grid rebuilt from ``sweep.json``."""
    from edrm.config._toml import scenario_from_toml

    folder = Path(os.fspath(out))
    try:
        identity = json.loads((folder / _JSON_NAME).read_text(encoding="utf-8"))
    except (OSError, ValueError) as error:
        raise ConfigError(f"--out: {str(folder)!r} holds no readable sweep ({_JSON_NAME}: {error})") from None
    base = scenario_from_toml(identity["base"], source=str(folder / _JSON_NAME))
    grid = sweep_grid(base, [Axis(k, tuple(v)) for k, v in zip(identity["keys"], identity["values"], strict=True)])
    trials, size = int(identity["trials"]), int(identity["chunk_size"])
    chunks = [_Chunk(cell.index, s, min(s + size, trials)) for cell in grid.cells for s in range(0, trials, size)]
    return _result(grid, folder, chunks, int(identity["seed"]), trials, size, 0, _axis_columns(grid))
