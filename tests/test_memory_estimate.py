"""Long runs: figures drawn from a bounded min/max envelope, and a memory estimate that covers writing and drawing."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.lines import Line2D

import edrm
from edrm.plotting import plot_path, plot_task_error, plot_voltages
from edrm.plotting._envelope import MAX_CURVE_POINTS, envelope, envelope_indices

plt.switch_backend("Agg")

#: 1 s at 10 kHz: 10,001 samples, more than a curve may draw
LONG = edrm.scenarios.paper().with_({"simulation.duration": 1.0, "simulation.control_rate": 1e4})


@pytest.fixture(scope="module")
def long_run():
    return edrm.simulate(LONG)


@pytest.mark.parametrize("plot", [plot_path, plot_task_error, plot_voltages])
def test_figures_of_a_long_run_draw_a_bounded_number_of_points(long_run, plot):
    assert long_run.t.size > 2 * MAX_CURVE_POINTS
    figure = plot(long_run)
    lines = [line for ax in figure.axes for line in ax.get_lines() if isinstance(line, Line2D)]
    sizes = [np.asarray(line.get_xdata()).size for line in lines]
    assert max(sizes) <= MAX_CURVE_POINTS + 1
    assert max(sizes) > MAX_CURVE_POINTS // 4  # an envelope, not a handful of points
    plt.close(figure)


def test_the_envelope_keeps_every_spike_and_both_ends():
    rng = np.random.default_rng(4)
    t = np.linspace(0.0, 10.0, 1_000_003)
    y = 0.01 * rng.standard_normal(t.size)
    spikes = rng.choice(t.size, size=40, replace=False)
    y[spikes] = rng.choice([-5.0, 5.0], size=spikes.size) * rng.uniform(1.0, 2.0, size=spikes.size)
    y[17] = np.nan  # a gap is never taken for an extreme
    kept_t, kept_y = envelope(t, y)
    assert kept_t.size <= MAX_CURVE_POINTS
    assert np.all(np.diff(kept_t) > 0)  # still a curve in time order
    assert kept_t[0] == t[0] and kept_t[-1] == t[-1]
    assert set(spikes.tolist()) <= set(envelope_indices(t, y).tolist())
    assert np.nanmax(kept_y) == np.nanmax(y) and np.nanmin(kept_y) == np.nanmin(y)


def test_a_short_curve_is_drawn_as_it_is():
    values = np.arange(MAX_CURVE_POINTS, dtype=float)
    assert np.array_equal(envelope_indices(values), np.arange(MAX_CURVE_POINTS))


_MEASURE = textwrap.dedent(
    """
    import json, sys, tempfile
    from pathlib import Path

    import edrm
    from edrm.cli._app import _write_run_files
    from edrm._output import OutputFolder
    from edrm.simulation._compiled import compiled_columns
    from edrm.simulation._options import SINGLE_RUN_USE_FACTOR, estimated_bytes

    def resident(key):  # VmRSS (now) or VmHWM (the peak since the last reset), bytes
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith(key + ":"):
                return int(line.split()[1]) * 1024  # kB

    out = Path(tempfile.mkdtemp())

    def write(result, scenario):  # as edrm run does, into one output folder
        with OutputFolder(out, option="--out", command="edrm run") as output:
            _write_run_files(output, result, scenario)
            output.commit()

    short = edrm.scenarios.paper().with_({"simulation.duration": 0.2})
    write(edrm.simulate(short), short)  # imports, compiled cores and the figures' fonts
    before = resident("VmRSS")
    # the peak from here on: a larger one of the short run (a compilation, say, when another process is writing
    # numba's cache) would hide this run's
    Path("/proc/self/clear_refs").write_text("5")
    scenario = edrm.scenarios.paper().with_({"simulation.duration": 2.5, "simulation.control_rate": 1e5})
    write(edrm.simulate(scenario), scenario)  # what edrm run does: metrics, CSV, figures
    built = scenario.build()
    columns = compiled_columns(built.plant, built.controller, built.options)
    estimate = estimated_bytes(built.options, columns=columns, use_factor=SINGLE_RUN_USE_FACTOR)
    used = resident("VmHWM") - before
    json.dump({"used": used, "estimate": estimate, "arrays": estimate / SINGLE_RUN_USE_FACTOR}, sys.stdout)
    """
)


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/clear_refs").exists(), reason="resets the peak RSS through Linux's /proc")
def test_the_memory_estimate_covers_the_csv_and_the_figures():
    """Peak RSS of a 250,001-sample run with its files, above the resident memory before it, is within the estimate."""
    done = subprocess.run([sys.executable, "-c", _MEASURE], capture_output=True, text=True, timeout=600, check=True)
    measured = json.loads(done.stdout)
    assert measured["used"] > measured["arrays"]  # the files cost more than the arrays alone: the point of the factor
    assert measured["used"] <= measured["estimate"], measured
