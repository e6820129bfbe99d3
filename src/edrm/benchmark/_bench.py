"""``edrm bench``: the paper scenario through every path, side by side in one process."""

from __future__ import annotations

import functools
import os
import platform
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from edrm._api import simulate
from edrm.benchmark._closed_loop_ode import solve_ivp_closed_loop
from edrm.benchmark._pinocchio_loop import pinocchio_loop
from edrm.control._registry import controller_names
from edrm.errors import StudyInterrupted
from edrm.scenarios import paper, paper_urdf, ur5, ur5_position
from edrm.simulation import simulate_closed_loop
from edrm.simulation._compiled import unsupported_reason
from edrm.studies import monte_carlo


def _peak_memory_mib() -> float:
    """Peak resident memory of this process and of its (finished) worker processes, MiB."""
    import resource

    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    children = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return max(own, children) / 1024.0  # ru_maxrss is in KiB on Linux


def machine_description() -> str:
    """CPU model (from /proc/cpuinfo where there is one) and architecture."""
    model = platform.processor()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as handle:
            for line in handle:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{model} ({platform.machine()})" if model else platform.machine()


def _median_time(function: Callable[[], Any], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def _alternating_times(first: Callable[[], Any], second: Callable[[], Any], repeats: int) -> tuple[float, float]:
    """The median times (s) of two functions run in turn, ``repeats`` times each (after one warm-up call each)."""
    first()
    second()
    times: tuple[list[float], list[float]] = ([], [])
    for _ in range(repeats):
        for function, record in ((first, times[0]), (second, times[1])):
            start = time.perf_counter()
            function()
            record.append(time.perf_counter() - start)
    return float(np.median(times[0])), float(np.median(times[1]))


#: The two processes of the warm-run row: a whole ``edrm run paper`` (its console script's entry point) and the
#: imports that any such run starts with.
_RUN_PAPER = "from edrm.cli import main; main()"
_IMPORTS = "import matplotlib.pyplot, edrm"


def warm_run_times(folder: str, repeats: int) -> tuple[float, float, float, float]:
    """Medians (s) for ``edrm run paper --out folder`` and ``python -c "import matplotlib.pyplot, edrm"``.

    Each a new Python process (``sys.executable``, ``MPLBACKEND=Agg``), the two in turn ``repeats`` times after one
    warm-up each (which loads numba's cache, or compiles the core on a first use), so that their ratio sees the same
    machine load. Returns the wall times of the run and of the imports, then their CPU times (user and system, of
    the child processes): on a shared machine the CPU times move less with the load than the wall times.
    """
    import resource
    import subprocess
    import sys

    environment = {**os.environ, "MPLBACKEND": "Agg"}
    cpu: tuple[list[float], list[float]] = ([], [])

    def process(record: list[float], *arguments: str) -> Callable[[], Any]:
        command = [sys.executable, "-c", *arguments]

        def call() -> None:
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            subprocess.run(command, env=environment, check=True, capture_output=True)
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            record.append(after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime)

        return call

    run, imports = _alternating_times(
        process(cpu[0], _RUN_PAPER, "run", "paper", "--out", folder), process(cpu[1], _IMPORTS), repeats
    )
    return run, imports, float(np.median(cpu[0][1:])), float(np.median(cpu[1][1:]))  # without the warm-ups


def controller_rows(
    kind: str, *, repeats: int, ur5_trials: int, workers: int, say: Callable[[str], None] = lambda message: None
) -> dict[str, Any]:
    """A controller's rows beside the built-in inverse-dynamics PD's, each pair timed in turn (same machine load).

    ``kind`` is any ``controller.kind``, a user's ``package.module:ClassName`` of a ControlLaw included (the module
    must import here, e.g. with ``PYTHONPATH``). On ``paper`` (the two-link core: the law's and the built-in's),
    ``paper-urdf`` and ``ur5`` (compiled, 10 s runs, median of ``repeats``) and a Monte Carlo study of
    ``ur5_trials`` trials of ``ur5`` on ``workers`` processes: ``{preset}_median_s``,
    ``{preset}_beside_pd_median_s``, ``{preset}_over_pd``, ``mc_ur5_s``, ``mc_ur5_beside_pd_s``, ``mc_ur5_over_pd``.
    """
    rows: dict[str, Any] = {}
    for key, make in (("paper", paper), ("paper_urdf", paper_urdf), ("ur5", ur5)):
        timed = []
        for name in (kind, "inverse-dynamics-pd"):
            built = make().with_({"controller.kind": name}).build()
            timed.append(functools.partial(
                simulate_closed_loop, plant=built.plant, controller=built.controller, path=built.path,
                reference_model=built.reference_model, initial_state=built.initial_state, options=built.options,
                engine="compiled",
            ))  # fmt: skip
        say(f"{kind} on {key} beside inverse-dynamics-pd: {repeats} runs each, in turn")
        mine, pd = _alternating_times(timed[0], timed[1], repeats)
        rows[f"{key}_median_s"], rows[f"{key}_beside_pd_median_s"], rows[f"{key}_over_pd"] = mine, pd, mine / pd
    say(f"{kind}: Monte Carlo of {ur5_trials} ur5 trials beside inverse-dynamics-pd's")
    seconds = []
    for name in (kind, "inverse-dynamics-pd"):
        scenario = ur5().with_({"controller.kind": name})
        monte_carlo(scenario, trials=min(ur5_trials, 2 * workers), seed=1, workers=workers)  # workers warm
        start = time.perf_counter()
        monte_carlo(scenario, trials=ur5_trials, seed=0, workers=workers)
        seconds.append(time.perf_counter() - start)
    rows["mc_ur5_s"], rows["mc_ur5_beside_pd_s"], rows["mc_ur5_over_pd"] = (
        seconds[0],
        seconds[1],
        seconds[0] / seconds[1],
    )
    return rows


def run_benchmark(
    *, repeats: int = 20, slow_repeats: int = 3, trials: int = 10_000, ur5_trials: int = 1000,
    workers: int | None = None,
    report: Callable[[str], None] | None = None,
    controllers: tuple[str, ...] = (),
) -> dict[str, Any]:  # fmt: skip
    """Time the ``paper`` scenario (10 s at 1 kHz) on each simulation path and a Monte Carlo study.

    The paths: (a) the compiled core, (b) the readable path, (c) ``solve_ivp`` RK45 with a 1 ms
    maximum step; then each controller once through ``edrm.simulate`` (on the compiled core where it
    has one: ``controllers``), the ``ur5-position`` and ``ur5`` presets (URDF arms) on the compiled core for
    URDF arms and on the readable path, a Monte Carlo study of ``trials`` trials of ``paper`` on the compiled
    core and one of ``ur5_trials`` trials of ``ur5``.
    Medians over repeats; ratios relative to (a).

    Returns
    -------
    dict
        ``single_compiled_median_s``, ``single_readable_median_s``, ``single_solve_ivp_median_s``,
        ``ur5_compiled_median_s``, ``ur5_readable_median_s`` (and ``ur5_position_...``),
        ``paper_urdf_compiled_median_s`` and ``paper_urdf_compiled_over_compiled`` (over
        ``paper_urdf_beside_compiled_median_s``, the two-link core timed in turn with it),
        ``ur5_pinocchio_loop_median_s`` (the lean loop of :mod:`edrm.benchmark._pinocchio_loop`),
        ``single_mujoco_plant_median_s`` and ``ur5_mujoco_plant_median_s`` (``paper`` and ``ur5`` with
        ``simulation.plant_engine = "mujoco"``: the controller in Python at the control rate, MuJoCo stepping the
        plant, the loop a user of MuJoCo would write),
        ``mc_<ur5_trials>_ur5_compiled_s``,
        ``mc_<trials>_compiled_s``, ``warm_run_paper_median_s`` and ``warm_run_over_imports`` (a warm ``edrm run
        paper`` in a new process over ``imports_beside_warm_run_median_s``, ``python -c "import matplotlib.pyplot,
        edrm"``, timed in turn with it: :func:`warm_run_times`; the same in CPU time: ``warm_run_over_imports_cpu``),
        the ratios, ``cpu_count``, ``workers``, the machine and
        ``interrupted`` (False); with ``controllers`` (kinds, a user's ControlLaw included), ``extra_controllers``:
        each kind's :func:`controller_rows`.

    Raises
    ------
    StudyInterrupted
        On Ctrl-C (KeyboardInterrupt): ``partial`` is the same dict with what was measured so far
        (a path whose repeats did not all finish is left out) and ``interrupted = True``.
    """
    say = report or (lambda message: None)
    cpu_count = os.cpu_count() or 1
    used_workers = cpu_count if workers is None else workers
    numbers: dict[str, Any] = {
        "interrupted": False, "repeats": repeats, "slow_repeats": slow_repeats, "mc_trials": trials,
        "mc_ur5_trials": ur5_trials,
        "cpu_count": cpu_count, "workers": used_workers, "machine": machine_description(),
        "python": platform.python_version(),
    }  # fmt: skip
    try:
        if controllers:
            extra: dict[str, Any] = {}
            numbers["extra_controllers"] = extra
            for kind in controllers:  # first: a kind that does not import fails before the long measurements
                extra[kind] = controller_rows(
                    kind, repeats=repeats, ur5_trials=ur5_trials, workers=used_workers, say=say
                )
        _measure(
            numbers, repeats=repeats, slow_repeats=slow_repeats, trials=trials, ur5_trials=ur5_trials,
            workers=used_workers, say=say,
        )  # fmt: skip
    except KeyboardInterrupt:  # also StudyInterrupted from the Monte Carlo study: its partial timing is not kept
        numbers["interrupted"] = True
        numbers["peak_memory_MiB"] = _peak_memory_mib()
        raise StudyInterrupted("the benchmark was interrupted", partial=numbers) from None
    numbers["peak_memory_MiB"] = _peak_memory_mib()
    return numbers


def _measure(
    numbers: dict[str, Any],
    *,
    repeats: int,
    slow_repeats: int,
    trials: int,
    ur5_trials: int,
    workers: int,
    say: Callable[[str], None],
) -> None:
    """Fill ``numbers`` path by path, so that an interrupt leaves every finished measurement in it."""
    built = paper().build()
    arguments: dict[str, Any] = dict(
        plant=built.plant, controller=built.controller, path=built.path, reference_model=built.reference_model,
        initial_state=built.initial_state, options=built.options,
    )  # fmt: skip
    say("warming up the compiled core")
    simulate_closed_loop(**arguments, engine="compiled")
    say(f"compiled path: {repeats} runs")
    compiled = _median_time(lambda: simulate_closed_loop(**arguments, engine="compiled"), repeats)
    numbers["single_compiled_median_s"] = compiled
    numbers["real_time_over_compiled"] = built.options.duration / compiled
    say(f"edrm run paper, warm, in a new process beside the imports it starts with: {slow_repeats} runs each")
    import tempfile

    with tempfile.TemporaryDirectory(prefix="edrm-bench-") as folder:
        warm_run, imports, warm_run_cpu, imports_cpu = warm_run_times(os.path.join(folder, "paper"), slow_repeats)
    numbers["warm_run_paper_median_s"] = warm_run
    numbers["imports_beside_warm_run_median_s"] = imports
    numbers["warm_run_over_imports"] = warm_run / imports
    numbers["warm_run_paper_cpu_s"] = warm_run_cpu
    numbers["imports_beside_warm_run_cpu_s"] = imports_cpu
    numbers["warm_run_over_imports_cpu"] = warm_run_cpu / imports_cpu
    say(f"readable path: {slow_repeats} runs")
    readable = _median_time(lambda: simulate_closed_loop(**arguments, engine="readable"), slow_repeats)
    numbers["single_readable_median_s"] = readable
    numbers["readable_over_compiled"] = readable / compiled
    say(f"solve_ivp RK45 (max_step 1 ms): {slow_repeats} runs")
    ivp = _median_time(lambda: solve_ivp_closed_loop(built), slow_repeats)
    numbers["single_solve_ivp_median_s"] = ivp
    numbers["solve_ivp_over_compiled"] = ivp / compiled
    say("each controller on the paper scenario")
    controllers: dict[str, dict[str, Any]] = {}
    numbers["controllers"] = controllers
    for name in controller_names():
        variant = paper().with_({"controller.kind": name})
        variant_built = variant.build()
        reason = unsupported_reason(
            plant=variant_built.plant, controller=variant_built.controller, path=variant_built.path,
            options=variant_built.options,
        )  # fmt: skip
        path_used = "compiled" if reason is None else "readable"
        runs = repeats if path_used == "compiled" else 1
        median = _median_time(functools.partial(simulate, variant), runs)
        controllers[name] = {"median_s": median, "path": path_used}
    for key, preset_name, make in (("ur5_position", "ur5-position", ur5_position), ("ur5", "ur5", ur5)):
        scenario = make()
        built = scenario.build()
        urdf_arguments: dict[str, Any] = dict(
            plant=built.plant, controller=built.controller, path=built.path, reference_model=built.reference_model,
            initial_state=built.initial_state, options=built.options,
        )  # fmt: skip
        say(f"{preset_name}: the compiled core for URDF arms, {repeats} runs")
        simulate_closed_loop(**urdf_arguments, engine="compiled")  # compiles (first use) or loads the cache
        urdf_compiled = _median_time(
            functools.partial(simulate_closed_loop, **urdf_arguments, engine="compiled"), repeats
        )
        numbers[f"{key}_compiled_median_s"] = urdf_compiled
        numbers[f"{key}_compiled_over_compiled"] = urdf_compiled / compiled
        say(f"{preset_name}: the readable path (Pinocchio from Python), {slow_repeats} runs")
        urdf_readable = _median_time(
            functools.partial(simulate_closed_loop, **urdf_arguments, engine="readable"), slow_repeats
        )
        numbers[f"{key}_readable_median_s"] = urdf_readable
        numbers[f"{key}_readable_over_compiled"] = urdf_readable / compiled
    built_urdf = paper_urdf().build()
    paper_urdf_arguments: dict[str, Any] = dict(
        plant=built_urdf.plant, controller=built_urdf.controller, path=built_urdf.path,
        reference_model=built_urdf.reference_model, initial_state=built_urdf.initial_state, options=built_urdf.options,
    )  # fmt: skip
    say(f"paper-urdf: the paper's arm from its URDF on the compiled core for URDF arms, {repeats} runs")
    # side by side with the two-link core (the runs alternate), so that the ratio sees the same machine load
    urdf_times, two_link_times = _alternating_times(
        functools.partial(simulate_closed_loop, **paper_urdf_arguments, engine="compiled"),
        lambda: simulate_closed_loop(**arguments, engine="compiled"),
        repeats,
    )  # fmt: skip
    numbers["paper_urdf_compiled_median_s"] = urdf_times
    numbers["paper_urdf_beside_compiled_median_s"] = two_link_times
    numbers["paper_urdf_compiled_over_compiled"] = urdf_times / two_link_times
    say(f"ur5: the lean Pinocchio-from-Python RK4 loop a user would write (the peer), {slow_repeats} runs")
    peer = _median_time(functools.partial(pinocchio_loop, ur5()), slow_repeats)
    numbers["ur5_pinocchio_loop_median_s"] = peer
    numbers["ur5_pinocchio_loop_over_compiled"] = peer / compiled
    numbers["ur5_pinocchio_loop_over_ur5_compiled"] = peer / numbers["ur5_compiled_median_s"]
    for key, label, make in (("single_mujoco_plant", "paper", paper), ("ur5_mujoco_plant", "ur5", ur5)):
        say(f"{label} on the MuJoCo plant (edrm's controller in Python, MuJoCo stepping the arm), {slow_repeats} runs")
        on_mujoco = make().with_({"simulation.plant_engine": "mujoco"})
        seconds = _median_time(functools.partial(simulate, on_mujoco), slow_repeats)
        numbers[f"{key}_median_s"] = seconds
        numbers[f"{key}_over_compiled"] = seconds / compiled
    say(f"Monte Carlo: {ur5_trials} trials of ur5 on {workers} workers")
    start = time.perf_counter()
    ur5_study = monte_carlo(ur5(), trials=ur5_trials, seed=0, workers=workers)
    numbers[f"mc_{ur5_trials}_ur5_compiled_s"] = time.perf_counter() - start
    numbers["mc_ur5_failures"] = ur5_study.failures
    say(f"Monte Carlo: {trials} trials on {workers} workers")
    start = time.perf_counter()
    study = monte_carlo(paper(), trials=trials, seed=0, workers=workers)
    mc_seconds = time.perf_counter() - start
    numbers[f"mc_{trials}_compiled_s"] = mc_seconds
    numbers["mc_failures"] = study.failures
    numbers["mc_seconds_per_trial_per_worker"] = mc_seconds * workers / trials
