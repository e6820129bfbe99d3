"""Fixtures shared by the test modules."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

#: A 0.3 s paper scenario: every command runs on it in about a second.
SHORT_SCENARIO = 'name = "short"\n[simulation]\nduration = 0.3\n'


@pytest.fixture()
def short(tmp_path) -> Path:
    """A scenario file holding :data:`SHORT_SCENARIO`."""
    file = tmp_path / "short.toml"
    file.write_text(SHORT_SCENARIO)
    return file


def edited_preset_toml(preset: str, changes: dict[str, Any]) -> str:
    """A preset's TOML with some dotted keys replaced, not validated: a user's edited file (maybe a bad one)."""
    import tomli_w

    import edrm

    data = edrm.scenarios.preset(preset).model_dump(mode="json", by_alias=True)
    for dotted, value in changes.items():
        *parents, last = dotted.split(".")
        target = data
        for key in parents:
            target = target.setdefault(key, {})
        target[last] = value
    return tomli_w.dumps(_drop_none(data))


def _drop_none(value: Any) -> Any:
    # TOML has no null: an unset key is left out, as Scenario.to_toml does
    if isinstance(value, dict):
        return {key: _drop_none(item) for key, item in value.items() if item is not None}
    return value


# -- the compiled cores, compiled once before the tests (in parallel) -------------------------------------------
#: Each core's first compilation takes minutes (numba, one CPU); the cache on disk serves every later process. Run
#: by the tests as they come, the two pytest-xdist workers would compile the same core side by side (neither sees
#: the other's cache until it is written), so the session compiles each core once first, all at once.
_WARM_CORES = {  # each core in a process of its own: the longest sets the wait, the others share the second CPU
    "the paper's core": (
        "import edrm\nedrm.simulate(edrm.scenarios.preset('paper').with_({'simulation.duration': 0.02}))\n"
    ),  # run_batch_plain
    "the other two-link core": (
        "import edrm\nedrm.simulate(edrm.scenarios.preset('paper').with_({'simulation.duration': 0.02, "
        "'controller.kind': 'smc'}))\n"
    ),  # run_batch
    "the URDF core": (
        "import edrm\nedrm.simulate(edrm.scenarios.preset('ur5-position').with_({'simulation.duration': 0.02}))\n"
    ),  # run_chain
    "the test laws' loops": (
        f"import sys\nsys.path.insert(0, {str(Path(__file__).parent)!r})\nimport edrm\nfor law in ('PD', 'PID'):\n"
        "    edrm.simulate(edrm.scenarios.preset('ur5-position').with_({'simulation.duration': 0.02, "
        "'controller.kind': 'control_laws:' + law}))\n"
    ),  # tests/control_laws.py in edrm.simulation._law_core
    "the test law's two-link core": (
        f"import sys\nsys.path.insert(0, {str(Path(__file__).parent)!r})\nimport edrm\n"
        "edrm.simulate(edrm.scenarios.preset('paper').with_({'simulation.duration': 0.02, "
        "'controller.kind': 'control_laws:PID'}))\n"
    ),  # tests/control_laws.py's PID in edrm.simulation._kernels.make_two_link_law_core: the plain kernel
    "the test law's general two-link core": (
        f"import sys\nsys.path.insert(0, {str(Path(__file__).parent)!r})\nimport edrm\n"
        "edrm.simulate(edrm.scenarios.preset('paper').with_({'simulation.duration': 0.02, "
        "'controller.kind': 'control_laws:PID', 'simulation.computation_delay': True}))\n"
    ),  # and the general one (friction, loads, sensors, delay)
}


def _cores_cached() -> bool:
    import sys

    from edrm.simulation._chain_loop_kernels import run_chain
    from edrm.simulation._compile_notice import is_cached
    from edrm.simulation._kernels import run_batch, run_batch_plain

    sys.path.insert(0, str(Path(__file__).parent))
    from control_laws import PD, PID

    from edrm.simulation._law_core import law_core, two_link_law_core

    laws = [law_core(law) for law in (PD, PID)] + list(two_link_law_core(PID))
    return all(is_cached(core) for core in (run_batch, run_batch_plain, run_chain, *laws))


def pytest_sessionstart(session: pytest.Session) -> None:
    """Compile the cores missing from numba's cache, in parallel subprocesses, before any test (or worker) starts."""
    import subprocess
    import sys
    import time

    if hasattr(session.config, "workerinput") or _cores_cached():  # a pytest-xdist worker: the controller did it
        return
    started = time.monotonic()
    sys.stderr.write(f"conftest: compiling {', '.join(_WARM_CORES)} once for the suite (a few minutes)\n")
    processes = {
        name: subprocess.Popen(
            [sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
        )
        for name, code in _WARM_CORES.items()
    }
    for name, process in processes.items():
        output, _ = process.communicate()
        if process.returncode:  # the tests that use this core will fail with the reason; say it here too
            sys.stderr.write(f"conftest: compiling {name} failed (exit {process.returncode}):\n{output}\n")
    sys.stderr.write(f"conftest: compiled in {time.monotonic() - started:.0f} s\n")
