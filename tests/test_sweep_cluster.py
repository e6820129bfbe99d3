"""Sweeps on real Dask processes: a scheduler and ``dask worker`` processes, a killed worker, SIGINT and resume.

The chunks of a sweep are pure functions of their cell and trial seeds, so whatever runs them -- this process
(``workers=0``, the reference), a scheduler and worker processes started here, a cluster that loses a worker
half-way, a local cluster interrupted by SIGINT and the rest computed in this process -- the table is the same bit
for bit, and every (cell, trial) is stored once.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import importlib
import json
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("distributed", reason="the cluster tests need dask.distributed (pip install 'dask[distributed]')")
psutil = pytest.importorskip("psutil", reason="the cluster tests need psutil (a dependency of dask.distributed)")

from distributed import Client  # noqa: E402

import edrm  # noqa: E402
from edrm.studies._sweep import SweepResult, sweep  # noqa: E402

pytestmark = pytest.mark.slow

VARY = ["controller.a0=8000,9000", "simulation.control_rate=500,1000"]
SEED = 3
#: A short sweep (0.2 s trials): 4 cells of 8 trials in chunks of 3, 12 chunks.
SHORT = edrm.scenarios.paper().with_({"simulation.duration": 0.2})
SHORT_TRIALS, SHORT_CHUNK = 8, 3
#: A slow one: 1000 s trials (0.1 to 0.2 s of compute each, plus ~0.3 s to prepare a cell on a process), one trial
#: a chunk: 16 chunks, each long enough to catch a worker computing it (the scheduler is polled every few ms).
SLOW_DURATION = 1000.0
SLOW = edrm.scenarios.paper().with_({"simulation.duration": SLOW_DURATION})
SLOW_TRIALS, SLOW_CHUNK = 4, 1
#: Generous bounds (seconds): the machine may be busy with other test runs.
START_TIMEOUT = 90.0
SWEEP_TIMEOUT = 240.0
STOP_TIMEOUT = 15.0


def chunk_bytes(folder: Path) -> dict[str, bytes]:
    return {path.name: path.read_bytes() for path in sorted((folder / "chunks").iterdir())}


def assert_every_row_once(result: SweepResult, trials: int) -> None:
    pairs = list(zip(result.table.column("cell").to_pylist(), result.table.column("trial").to_pylist(), strict=True))
    assert len(pairs) == len(set(pairs)), "a (cell, trial) is stored twice"
    assert sorted(pairs) == [(cell, trial) for cell in range(4) for trial in range(trials)]


def wait_for(condition: Callable[[], Any], timeout: float, what: str, interval: float = 0.05) -> Any:
    """Poll ``condition`` until it returns a true value (returned), failing after ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while True:
        value = condition()
        if value:
            return value
        if time.monotonic() > deadline:
            pytest.fail(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(interval)


def dask_command(*arguments: str) -> list[str]:
    """The ``dask`` CLI of this interpreter's environment (its script, else ``python -m dask``)."""
    script = Path(sys.executable).parent / "dask"
    return [str(script), *arguments] if script.exists() else [sys.executable, "-m", "dask", *arguments]


@pytest.fixture(scope="module")
def short_reference(tmp_path_factory) -> SweepResult:
    out = tmp_path_factory.mktemp("short-reference") / "sweep"
    return sweep(SHORT, VARY, trials=SHORT_TRIALS, seed=SEED, out=out, workers=0, chunk_size=SHORT_CHUNK)


@pytest.fixture(scope="module")
def slow_reference(tmp_path_factory) -> SweepResult:
    out = tmp_path_factory.mktemp("slow-reference") / "sweep"
    return sweep(SLOW, VARY, trials=SLOW_TRIALS, seed=SEED, out=out, workers=0, chunk_size=SLOW_CHUNK)


class Processes:
    """The subprocesses a test starts, each in its own session (process group); all stopped at the end."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.started: list[subprocess.Popen[bytes]] = []
        self.logs: dict[int, Path] = {}

    def start(self, name: str, command: list[str]) -> subprocess.Popen[bytes]:
        log = self.folder / f"{name}.log"
        with open(log, "wb") as handle:
            process = subprocess.Popen(
                command, stdin=subprocess.DEVNULL, stdout=handle, stderr=subprocess.STDOUT, cwd=self.folder,
                start_new_session=True,
            )  # fmt: skip
        self.started.append(process)
        self.logs[process.pid] = log
        return process

    def log(self, process: subprocess.Popen[bytes]) -> str:
        return self.logs[process.pid].read_text(errors="replace")[-4000:]

    def stop(self) -> None:
        """Terminate (SIGTERM: a worker, a nanny, the scheduler close cleanly), then kill what is left."""
        for process in reversed(self.started):  # each worker, then the scheduler (a worker closes faster then)
            if process.poll() is None:
                process.terminate()
            try:
                process.wait(STOP_TIMEOUT)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait(STOP_TIMEOUT)
            # whatever the process left in its group (a nanny's worker process, say) goes too
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(process.pid, signal.SIGKILL)


@pytest.fixture()
def processes(tmp_path) -> Iterator[Processes]:
    folder = tmp_path / "processes"
    folder.mkdir()
    started = Processes(folder)
    try:
        yield started
    finally:
        started.stop()


def start_cluster(processes: Processes, *, nanny: bool) -> tuple[str, list[subprocess.Popen[bytes]]]:
    """A scheduler on localhost and two one-thread ``dask worker`` processes; its address and the workers."""
    file = processes.folder / "scheduler.json"
    scheduler = processes.start(
        "scheduler",
        dask_command(
            "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard", "--scheduler-file", str(file)
        ),
    )

    def address() -> str | None:
        if scheduler.poll() is not None:
            pytest.fail(f"dask scheduler exited ({scheduler.returncode}):\n{processes.log(scheduler)}")
        try:
            return str(json.loads(file.read_text())["address"])
        except (OSError, ValueError, KeyError):
            return None  # not written yet, or half-written

    where = wait_for(address, START_TIMEOUT, "the scheduler file")
    options = ["--nworkers", "1", "--nthreads", "1", "--no-dashboard", "--death-timeout", "60"]
    workers = [
        processes.start(f"worker-{i}", dask_command("worker", where, *options, *([] if nanny else ["--no-nanny"])))
        for i in range(2)
    ]
    with Client(where, timeout=START_TIMEOUT, set_as_default=False) as client:

        def two_workers() -> bool:
            for worker in workers:
                if worker.poll() is not None:
                    pytest.fail(f"dask worker exited ({worker.returncode}):\n{processes.log(worker)}")
            return len(client.scheduler_info()["workers"]) == 2

        wait_for(two_workers, START_TIMEOUT, "two workers to connect to the scheduler")
    return where, workers


# -- (c) a scheduler and two worker processes give the in-process table ------------------------------------------
def test_a_scheduler_and_two_worker_processes_give_the_reference_bit_for_bit(short_reference, processes, tmp_path):
    address, _workers = start_cluster(processes, nanny=True)
    with Client(address, timeout=START_TIMEOUT, set_as_default=False) as client:
        client.run(lambda: importlib.import_module("edrm.studies._montecarlo")._CELL_WORK.clear())
        result = sweep(
            SHORT, VARY, trials=SHORT_TRIALS, seed=SEED, out=tmp_path / "cluster", scheduler=address,
            chunk_size=SHORT_CHUNK, connect_timeout=START_TIMEOUT,
        )  # fmt: skip
        prepared = client.run(lambda: len(importlib.import_module("edrm.studies._montecarlo")._CELL_WORK))
        assert len(prepared) == 2 and all(n > 0 for n in prepared.values()), prepared  # both processes ran chunks
        # the sweep's client closed; its tasks were released: the scheduler holds none of them
        assert not any(keys for keys in client.processing().values())
    assert not result.interrupted and result.computed == 12
    assert result.table.equals(short_reference.table)
    assert chunk_bytes(result.out) == chunk_bytes(short_reference.out)
    assert_every_row_once(result, SHORT_TRIALS)
    assert (result.out / "summary.csv").read_bytes() == (short_reference.out / "summary.csv").read_bytes()


# -- Monte Carlo and compare --trials on the same scheduler -------------------------------------------------------
def test_monte_carlo_and_compare_on_a_scheduler_give_the_local_tables(processes, tmp_path):
    from typer.testing import CliRunner

    from edrm.cli import app

    address, _workers = start_cluster(processes, nanny=True)
    local = edrm.monte_carlo(SHORT, trials=10, seed=SEED, workers=1)
    with Client(address, timeout=START_TIMEOUT, set_as_default=False) as client:
        client.run(lambda: importlib.import_module("edrm.studies._montecarlo")._CELL_WORK.clear())
        remote = edrm.monte_carlo(
            SHORT, trials=10, seed=SEED, scheduler=address, connect_timeout=START_TIMEOUT, _chunk_size=3
        )
        prepared = client.run(lambda: len(importlib.import_module("edrm.studies._montecarlo")._CELL_WORK))
        assert len(prepared) == 2 and all(n > 0 for n in prepared.values()), prepared  # both processes ran chunks
    for name in ("parameters", "metrics", "failure_time_s"):
        assert np.array_equal(getattr(remote, name), getattr(local, name), equal_nan=True), name
    for name in ("trial_seeds", "status", "reason"):
        assert np.array_equal(getattr(remote, name), getattr(local, name)), name

    controllers = "proposed,inverse-dynamics-pd"
    compared = edrm.compare(SHORT, controllers=controllers, trials=4, seed=SEED, workers=1)
    on_cluster = edrm.compare(SHORT, controllers=controllers, trials=4, seed=SEED, scheduler=address)
    assert on_cluster.monte_carlo is not None and compared.monte_carlo is not None
    for name, study in compared.monte_carlo.items():
        assert np.array_equal(on_cluster.monte_carlo[name].metrics, study.metrics, equal_nan=True), name

    scenario_file = tmp_path / "short.toml"
    scenario_file.write_text(SHORT.to_toml(), encoding="utf-8")
    outputs = {}
    for label, options in (("local", ["--workers", "1"]), ("cluster", ["--scheduler", address])):
        out = tmp_path / f"mc-{label}"
        result = CliRunner().invoke(
            app, ["montecarlo", str(scenario_file), "--trials", "6", "--seed", str(SEED), "--out", str(out), *options]
        )
        assert result.exit_code == 0, result.output
        outputs[label] = (out / "trials.csv").read_bytes()
    assert outputs["cluster"] == outputs["local"]


# -- a worker killed while it computes a chunk ---------------------------------------------------------------------
def test_a_worker_killed_while_computing_a_chunk_loses_nothing(slow_reference, processes, tmp_path):
    # --no-nanny: the `dask worker` process is the worker itself (no nanny to restart it), so SIGKILL of it is a
    # final crash, with no goodbye to the scheduler; the other worker must compute what it held
    address, workers = start_cluster(processes, nanny=False)
    victim, survivor = workers
    with Client(address, timeout=START_TIMEOUT, set_as_default=False) as client:
        by_pid = {pid: where for where, pid in client.run(os.getpid).items()}
        assert set(by_pid) == {victim.pid, survivor.pid}  # no nanny: the worker runs in the process started here
        victim_address = by_pid[victim.pid]
        with concurrent.futures.ThreadPoolExecutor(1) as pool:
            running = pool.submit(
                sweep, SLOW, VARY, trials=SLOW_TRIALS, seed=SEED, out=tmp_path / "faulty", scheduler=address,
                chunk_size=SLOW_CHUNK, connect_timeout=START_TIMEOUT,
            )  # fmt: skip

            def victim_computes() -> list[str]:
                if running.done():
                    pytest.fail(f"the sweep ended before the victim got a chunk: {running.result()!r}")
                held = client.processing(workers=[victim_address]).get(victim_address, [])
                return [str(key) for key in held if str(key).startswith("edrm-sweep-")]

            held = wait_for(victim_computes, SWEEP_TIMEOUT, "the victim worker to hold a chunk", interval=0.005)
            victim.send_signal(signal.SIGKILL)
            assert victim.wait(STOP_TIMEOUT) == -signal.SIGKILL
            result = running.result(timeout=SWEEP_TIMEOUT)
        # the scheduler saw the death: only the survivor is left, and it was not restarted
        wait_for(
            lambda: list(client.scheduler_info()["workers"]) == [by_pid[survivor.pid]], START_TIMEOUT,
            "the scheduler to drop the killed worker",
        )  # fmt: skip
    assert survivor.poll() is None
    assert held  # the victim held these chunks when it died; they are stored all the same
    assert not result.interrupted and result.computed == 4 * SLOW_TRIALS
    assert_every_row_once(result, SLOW_TRIALS)
    assert result.table.equals(slow_reference.table)
    assert chunk_bytes(result.out) == chunk_bytes(slow_reference.out)


# -- (d) SIGINT half-way through a sweep on a local cluster, resumed in this process ------------------------------
INTERRUPTED_SCRIPT = """
import json, sys
import edrm
from edrm.errors import StudyInterrupted
from edrm.studies._sweep import sweep

options = json.loads(sys.argv[1])
base = edrm.scenarios.paper().with_({"simulation.duration": options.pop("duration")})


def progress(done, total, cells):
    print(f"progress {done} {total} {cells}", flush=True)


try:
    sweep(base, progress=progress, workers=2, **options)
except StudyInterrupted as interrupted:
    print(f"interrupted {interrupted.partial.table.num_rows}", flush=True)
    sys.exit(130)
print("finished", flush=True)
"""


def _lines(stream: Any, into: queue.Queue[str | None]) -> None:
    for line in stream:
        into.put(line.rstrip("\n"))
    into.put(None)


def test_sigint_half_way_stops_the_workers_keeps_whole_chunks_and_resumes(slow_reference, tmp_path):
    out = tmp_path / "interrupted"
    options = {
        "duration": SLOW_DURATION, "vary": VARY, "trials": SLOW_TRIALS, "seed": SEED, "out": str(out),
        "chunk_size": SLOW_CHUNK,
    }  # fmt: skip
    with open(tmp_path / "stderr.txt", "wb") as errors:  # Dask's logs (e.g. of its shutdown); the child keeps it
        process = subprocess.Popen(
            [sys.executable, "-c", INTERRUPTED_SCRIPT, json.dumps(options)], stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE, stderr=errors, text=True, cwd=tmp_path, start_new_session=True,
            # as a terminal's foreground job: a background job of a shell without job control inherits SIGINT
            # ignored, and Python then installs no Ctrl-C handler
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        )  # fmt: skip
    lines: queue.Queue[str | None] = queue.Queue()
    threading.Thread(target=_lines, args=(process.stdout, lines), daemon=True).start()
    output: list[str] = []
    children: list[Any] = []
    try:

        def next_line(timeout: float) -> str | None:
            try:
                line = lines.get(timeout=timeout)
            except queue.Empty:
                pytest.fail(f"no output for {timeout:g} s; so far:\n" + "\n".join(output))
            if line is not None:
                output.append(line)
            return line

        while True:
            line = next_line(START_TIMEOUT + SWEEP_TIMEOUT)
            assert line is not None, "the script ended before its first progress line:\n" + "\n".join(output)
            if line.startswith("progress "):
                break
        children = psutil.Process(process.pid).children(recursive=True)  # the local cluster's worker processes
        commands = [" ".join(_cmdline(child)) for child in children]
        os.kill(process.pid, signal.SIGINT)  # Ctrl-C, to the sweeping process only (not its group)
        status = process.wait(SWEEP_TIMEOUT)
        assert status == 130, "\n".join(output) + (tmp_path / "stderr.txt").read_text(errors="replace")[-4000:]
        while next_line(STOP_TIMEOUT) is not None:
            pass
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(process.pid, signal.SIGKILL)
    workers = [child for child, command in zip(children, commands, strict=True) if "multiprocessing.spawn" in command]
    assert len(workers) == 2, commands  # the local cluster's two worker processes (and a resource tracker)
    # the cluster was closed before the process exited: its workers are gone already; the resource tracker, which
    # stops when its pipe from the parent closes, gets a moment
    assert [w for w in workers if _alive(w)] == [], "worker processes outlived the sweep's process"
    psutil.wait_procs(children, timeout=STOP_TIMEOUT)
    alive = [command for child, command in zip(children, commands, strict=True) if _alive(child)]
    assert alive == [], f"left running after the sweep's process exited: {alive}"
    logged = (tmp_path / "stderr.txt").read_text(errors="replace")
    assert "KeyboardInterrupt" not in logged, logged  # exit 130: it was StudyInterrupted, caught

    names = sorted(path.name for path in (out / "chunks").iterdir())
    assert not [name for name in names if name.endswith(".partial")]
    assert all(name.endswith(".parquet") for name in names)
    total = 4 * SLOW_TRIALS // SLOW_CHUNK
    assert 1 <= len(names) < total, names
    assert output[-1] == f"interrupted {len(names) * SLOW_CHUNK}", output
    assert (out / "sweep.json").exists() and not (out / "summary.csv").exists()
    for name in names:  # each stored chunk is whole, and the reference's
        assert (out / "chunks" / name).read_bytes() == (slow_reference.out / "chunks" / name).read_bytes()

    resumed = sweep(SLOW, VARY, trials=SLOW_TRIALS, seed=SEED, out=out, workers=0)  # the stored chunk size
    assert resumed.computed == total - len(names) and not resumed.interrupted
    assert_every_row_once(resumed, SLOW_TRIALS)
    assert resumed.table.equals(slow_reference.table)
    assert chunk_bytes(out) == chunk_bytes(slow_reference.out)


def _cmdline(process: Any) -> list[str]:
    try:
        return list(process.cmdline())
    except (psutil.NoSuchProcess, psutil.ZombieProcess, psutil.AccessDenied):
        return ["?"]


def _alive(process: Any) -> bool:
    try:
        return bool(process.is_running()) and process.status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


# -- gain tuning on the same kind of cluster -----------------------------------------------------------------------
def test_tuning_on_a_scheduler_gives_the_local_gains(processes):
    address, _workers = start_cluster(processes, nanny=True)
    local = edrm.tune(SHORT, trials=10, budget=9, seed=SEED, workers=1)
    with Client(address, timeout=START_TIMEOUT, set_as_default=False) as client:
        remote = edrm.tune(SHORT, trials=10, budget=9, seed=SEED, scheduler=address, connect_timeout=START_TIMEOUT)
        # each worker ran its share of every candidate: both sampled (and kept) a part of the training plants
        kept = client.run(lambda: len(importlib.import_module("edrm.studies._tune")._PLANT_CACHE))
        assert len(kept) == 2 and all(n > 0 for n in kept.values()), kept
    np.testing.assert_array_equal(remote.gains, local.gains)
    for name in ("objective", "violation", "failures"):  # NaN: an evaluation in which every trial failed
        values = [[getattr(a, name) for a in result.history] for result in (remote, local)]
        np.testing.assert_array_equal(*values, err_msg=name)
    for which in ("default", "tuned"):
        np.testing.assert_array_equal(remote.holdout[which].objective, local.holdout[which].objective)
