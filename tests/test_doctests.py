"""Every docstring example under ``src/edrm`` runs as a doctest: the examples a reader copies must be true.

One case per docstring that has examples, named by its object (``edrm.config._schema.Scenario``). Every module
of the package is walked (``pkgutil.walk_packages``); a module is imported only when its source holds a ``>>>``
prompt, so collecting stays fast (the design page's Panel, MuJoCo and Dask are not imported for nothing). An
example that would write files or take seconds carries ``# doctest: +SKIP`` with the reason beside it.
"""

from __future__ import annotations

import doctest
import importlib
import importlib.util
import pkgutil
from pathlib import Path

import pytest

import edrm

_FINDER = doctest.DocTestFinder(exclude_empty=True)


def _module_names() -> list[str]:
    """Every module and package under ``edrm``, by its dotted name."""
    return sorted(info.name for info in pkgutil.walk_packages(edrm.__path__, prefix="edrm."))


def _may_hold_examples(name: str) -> bool:
    spec = importlib.util.find_spec(name)
    assert spec is not None and spec.origin is not None, name
    return ">>>" in Path(spec.origin).read_text(encoding="utf-8")


def _docstrings_with_examples() -> list[doctest.DocTest]:
    tests = []
    for name in _module_names():
        if _may_hold_examples(name):
            tests += [test for test in _FINDER.find(importlib.import_module(name)) if test.examples]
    return sorted(tests, key=lambda test: test.name)


DOCTESTS = _docstrings_with_examples()


def test_the_walk_finds_the_packages_modules_and_their_examples():
    names = _module_names()
    # a subpackage's private modules are walked too, not only the top level
    assert {"edrm.scenarios", "edrm.config._schema", "edrm.simulation._result", "edrm._output"} <= set(names)
    found = {test.name for test in DOCTESTS}
    assert {"edrm.config._schema.Scenario", "edrm.trajectories._circle.CirclePath"} <= found
    # every module whose source shows a prompt gives at least one doctest (none hidden where the finder cannot look)
    with_prompts = [name for name in names if _may_hold_examples(name)]
    missing = [name for name in with_prompts if not any(test.name.startswith(name + ".") for test in DOCTESTS)]
    assert not missing


@pytest.mark.parametrize("test", DOCTESTS, ids=[test.name for test in DOCTESTS])
def test_docstring_examples_are_true(test, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # an example that writes relative paths writes here
    fresh = doctest.DocTest(test.examples, dict(test.globs), test.name, test.filename, test.lineno, test.docstring)
    report: list[str] = []
    runner = doctest.DocTestRunner()
    result = runner.run(fresh, out=report.append)
    assert result.failed == 0, "".join(report)
