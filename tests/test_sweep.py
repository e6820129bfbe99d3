"""Parameter sweeps: bit-identical engines and chunkings, common random numbers, storage, resume, failures, Ctrl-C."""

from __future__ import annotations

import multiprocessing
import shutil
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

import edrm
from edrm.analysis import METRIC_KEYS
from edrm.errors import ConfigError, StudyInterrupted, SweepError
from edrm.studies import _montecarlo as montecarlo_module
from edrm.studies import trial_seeds
from edrm.studies._sweep import read_sweep, sweep

BASE = edrm.scenarios.paper().with_({"simulation.duration": 0.2})
VARY = ["controller.a0=8000,9000", "simulation.control_rate=500,1000"]
TRIALS, SEED = 8, 3


def run(out, **options):
    return sweep(BASE, options.pop("vary", VARY), trials=TRIALS, seed=SEED, out=out, **options)


def chunk_bytes(folder: Path) -> dict[str, bytes]:
    return {path.name: path.read_bytes() for path in sorted((folder / "chunks").iterdir())}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The in-process reference (no Dask), 3 trials a chunk."""
    out = tmp_path_factory.mktemp("reference") / "sweep"
    return run(out, workers=0, chunk_size=3)


def test_local_cluster_gives_the_reference_bit_for_bit(reference, tmp_path):
    other = run(tmp_path / "dask", workers=2, chunk_size=3)
    assert other.table.equals(reference.table)
    assert chunk_bytes(other.out) == chunk_bytes(reference.out)  # also: no run-dependent value in the files
    assert other.computed == 12 and not other.interrupted


def test_the_chunk_size_does_not_change_the_rows(reference, tmp_path):
    other = run(tmp_path / "one-chunk-a-cell", workers=0, chunk_size=TRIALS)
    assert len(list((other.out / "chunks").iterdir())) == 4
    assert other.table.equals(reference.table)


def test_the_table_and_its_files(reference):
    table = reference.table
    assert table.num_rows == 4 * TRIALS
    assert table.column_names[:8] == [
        "cell", "controller.a0", "simulation.control_rate", "trial", "seed", "status", "reason", "failure_time_s",
    ]  # fmt: skip
    assert table.column_names[-len(METRIC_KEYS) :] == list(METRIC_KEYS)
    assert table.column("cell").to_pylist() == [c for c in range(4) for _ in range(TRIALS)]
    assert table.column("trial").to_pylist() == list(range(TRIALS)) * 4
    assert table.column("controller.a0").to_pylist()[::TRIALS] == [8000, 8000, 9000, 9000]
    assert set(table.column("status").to_pylist()) == {"ok"}
    names = sorted(path.name for path in (reference.out / "chunks").iterdir())
    assert names[:3] == [
        "cell-0000-trials-000000-000003.parquet", "cell-0000-trials-000003-000006.parquet",
        "cell-0000-trials-000006-000008.parquet",
    ]  # fmt: skip
    assert len(names) == 12  # no temporary file either
    assert (reference.out / "sweep.json").exists()
    summary = (reference.out / "summary.csv").read_text().splitlines()
    assert len(summary) == 1 + 4 * len(METRIC_KEYS)
    assert summary[0].startswith("cell,controller.a0,simulation.control_rate,metric,ok,failures,median,p95,max")
    assert len(reference.summary()) == 4 * len(METRIC_KEYS)
    assert read_sweep(reference.out).table.equals(table)


def test_common_random_numbers(reference):
    table = reference.table
    seeds = np.array(table.column("seed").to_pylist(), dtype=np.uint64).reshape(4, TRIALS)
    np.testing.assert_array_equal(seeds, np.tile(trial_seeds(SEED, TRIALS), (4, 1)))
    for name in ("m1", "R_1", "Km_2"):
        values = table.column(name).to_numpy().reshape(4, TRIALS)
        assert np.array_equal(values, np.tile(values[0], (4, 1)))  # trial i: the same plant in every cell
        assert np.unique(values[0]).size == TRIALS


def test_resume_computes_only_the_missing_chunk(reference, tmp_path):
    out = tmp_path / "resume"
    shutil.copytree(reference.out, out)
    (out / "chunks" / "cell-0002-trials-000003-000006.parquet").unlink()
    (out / "chunks" / "cell-0001-trials-000000-000003.parquet.partial").write_bytes(b"half")  # a killed write
    calls = []
    again = run(out, workers=0, progress=lambda *a: calls.append(a))  # chunk size: the stored one
    assert calls == [(4 * TRIALS, 4 * TRIALS, 4)]
    assert again.computed == 1 and again.chunk_size == 3
    assert again.table.equals(reference.table)
    assert chunk_bytes(out) == chunk_bytes(reference.out)  # the leftover temporary is gone too


def test_another_sweep_in_the_folder_is_refused_unless_overwrite(reference, tmp_path):
    out = tmp_path / "other"
    shutil.copytree(reference.out, out)
    with pytest.raises(ConfigError, match=r"--out.*another sweep.*seed.*or --overwrite to replace it"):
        sweep(BASE, VARY, trials=TRIALS, seed=SEED + 1, out=out, workers=0)
    with pytest.raises(ConfigError, match=r"--chunk-size.*\(or --overwrite\)"):
        run(out, workers=0, chunk_size=4)
    replaced = sweep(BASE, VARY, trials=TRIALS, seed=SEED + 1, out=out, workers=0, chunk_size=8, overwrite=True)
    assert len(list((out / "chunks").iterdir())) == 4  # the old chunks are gone
    assert not replaced.table.equals(reference.table)
    assert read_sweep(out).table.equals(replaced.table)


def test_ctrl_c_keeps_the_stored_chunks_and_resumes(reference, tmp_path):
    out = tmp_path / "interrupted"

    def stop_after_two(done, total, cells):
        if done >= 6:
            raise KeyboardInterrupt

    with pytest.raises(StudyInterrupted) as caught:
        run(out, workers=0, chunk_size=3, progress=stop_after_two)
    partial = caught.value.partial
    assert partial.interrupted and partial.table.num_rows == 6
    assert sorted(p.name for p in (out / "chunks").iterdir()) == [
        "cell-0000-trials-000000-000003.parquet", "cell-0000-trials-000003-000006.parquet",
    ]  # fmt: skip
    assert read_sweep(out).interrupted
    assert not (out / "summary.csv").exists()
    assert run(out, workers=0).table.equals(reference.table)


def test_ctrl_c_on_a_local_cluster_stops_its_workers(reference, tmp_path):
    def stop(done, total, cells):
        raise KeyboardInterrupt

    with pytest.raises(StudyInterrupted) as caught:
        run(tmp_path / "i", workers=2, chunk_size=3, progress=stop)
    assert caught.value.partial.table.num_rows == 3
    assert len(list((tmp_path / "i" / "chunks").iterdir())) == 1  # the stored chunk, no temporary file
    assert multiprocessing.active_children() == []  # the cluster's worker processes have stopped


def test_a_diverging_cell_is_rows_with_their_reason(tmp_path):
    result = sweep(BASE, ["simulation.max_joint_speed=1e-6,100.0"], trials=3, seed=SEED, out=tmp_path / "d", workers=0)
    table = result.table
    assert table.column("status").to_pylist() == ["diverged"] * 3 + ["ok"] * 3
    assert table.column("reason").to_pylist()[0] == "a joint speed exceeded simulation.max_joint_speed"
    assert table.column("failure_time_s").null_count == 3
    assert table.column("rms_task_error_m").to_pylist()[:3] == [None] * 3
    failures = {row["cell"]: row["failures"] for row in result.summary()}
    assert failures == {0: 3, 1: 0}


def test_a_failing_task_names_its_cell_and_trials(tmp_path, monkeypatch):
    def broken(*args, **kwargs):
        raise RuntimeError("a bug")

    monkeypatch.setattr(montecarlo_module, "_run_trials", broken)
    with pytest.raises(SweepError, match=r"cell 0 \(controller.a0=8000, simulation.control_rate=500\), trials 0..7"):
        run(tmp_path / "f", workers=0)


def test_an_unreachable_scheduler_is_a_config_error_in_bounded_time(tmp_path):
    start = time.perf_counter()
    with pytest.raises(ConfigError, match=r"--scheduler tcp://127\.0\.0\.1:1: cannot connect within 1 s"):
        run(tmp_path / "s", scheduler="tcp://127.0.0.1:1", connect_timeout=1.0)
    assert time.perf_counter() - start < 10


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"workers": -1}, "--workers"),
        ({"scheduler": "localhost"}, "--scheduler"),
        ({"scheduler": "tcp://127.0.0.1:1", "workers": 2}, "--workers"),
        ({"chunk_size": 0}, "--chunk-size"),
        ({"connect_timeout": 0}, "--connect-timeout"),
    ],
)
def test_bad_options_are_refused(tmp_path, options, message):
    with pytest.raises(ConfigError, match=message):
        run(tmp_path / "x", **options)
    assert not (tmp_path / "x").exists()


def test_list_values_are_stored_as_their_json_text(tmp_path):
    result = sweep(
        BASE, ["controller.gains.mu=[236.5,5.69,0.0245],[300,6,0.03]"], trials=1, seed=SEED, out=tmp_path / "l",
        workers=0,
    )  # fmt: skip
    assert result.table.column("controller.gains.mu").to_pylist() == ["[236.5, 5.69, 0.0245]", "[300, 6, 0.03]"]
    assert pq.read_table(next((tmp_path / "l" / "chunks").iterdir())).num_rows == 1
