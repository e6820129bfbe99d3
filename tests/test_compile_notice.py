"""The compile notice: said before a core that numba's on-disk cache does not hold is compiled, and only then."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from edrm.simulation import _kernels as kernels
from edrm.simulation._compile_notice import CORES

_CORE = textwrap.dedent(
    """
    from numba import njit


    @njit(cache=True)
    def run_batch_plain(x):
        return x + 1.0
    """
)

_CALL = textwrap.dedent(
    """
    import json, sys
    sys.path.insert(0, sys.argv[1])
    import tiny_core
    from edrm.simulation._compile_notice import announce_compilation, set_compile_listener

    notices = []
    set_compile_listener(notices.append)
    announce_compilation(tiny_core.run_batch_plain)
    announce_compilation(tiny_core.run_batch_plain)  # once per process
    tiny_core.run_batch_plain(1.0)
    json.dump(notices, sys.stdout)
    """
)


def _notices(folder: Path) -> list[str]:
    environment = {**os.environ, "NUMBA_CACHE_DIR": str(folder / "cache")}
    done = subprocess.run([sys.executable, "-c", _CALL, str(folder)], capture_output=True, text=True, timeout=300,
                          env=environment, check=True)  # fmt: skip
    return json.loads(done.stdout)


def test_the_notice_comes_before_a_compilation_and_not_once_it_is_cached(tmp_path):
    """A stand-in core named as the paper's (the real one compiles for minutes) in a numba cache of its own."""
    (tmp_path / "tiny_core.py").write_text(_CORE, encoding="utf-8")
    first = _notices(tmp_path)
    assert len(first) == 1 and CORES["run_batch_plain"][0] in first[0]
    assert "first run only" in first[0] and "cached afterwards" in first[0] and CORES["run_batch_plain"][1] in first[0]
    assert _notices(tmp_path) == []  # loaded from the cache: nothing to say
    (tmp_path / "tiny_core.py").write_text(_CORE + "\n# edited: numba's cache of the old source is stale\n")
    assert len(_notices(tmp_path)) == 1


def test_every_core_that_a_command_compiles_has_its_notice():
    from edrm.simulation._chain_loop_kernels import run_chain

    for core in (kernels.run_batch_plain, kernels.run_batch, run_chain):
        assert core.py_func.__name__ in CORES


def test_the_command_line_prints_the_notices_on_stderr(monkeypatch, capsys):
    from edrm.cli import _app
    from edrm.simulation import _compile_notice

    monkeypatch.setattr(_compile_notice, "_listener", None)
    monkeypatch.setattr(sys, "argv", ["edrm", "--help"])
    with pytest.raises(SystemExit):
        _app.main()
    assert _compile_notice._listener is not None
    capsys.readouterr()
    _compile_notice._listener("compiling a core with numba (first run only)")
    captured = capsys.readouterr()
    assert "edrm: compiling a core with numba" in captured.err and captured.out == ""
