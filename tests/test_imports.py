"""Lazy imports: what ``edrm --help`` and a rejected scenario load, and that the public names still work.

Evidence: ``sys.modules`` of a fresh interpreter after each action (not a timer: the heavy modules
either were imported or were not), identity of every lazily exported object with the one its
defining module holds, and the ``TYPE_CHECKING`` imports of each ``__init__.py`` read back with
``ast`` so that type checkers see exactly the names ``__all__`` promises.
"""

from __future__ import annotations

import ast
import importlib
import json
import subprocess
import sys
from pathlib import Path

import pytest

import edrm

#: what a command's help or a config error must not load: python-control (which itself loads
#: scipy.signal and matplotlib), numba and the compiled core, matplotlib
HEAVY = ("control", "scipy.signal", "numba", "edrm.simulation._kernels", "matplotlib")
PACKAGE_ROOT = Path(edrm.__file__).parent
PACKAGES = sorted(
    ".".join(("edrm", *init.parent.relative_to(PACKAGE_ROOT).parts)) for init in PACKAGE_ROOT.rglob("__init__.py")
)
#: packages whose __init__ re-exports lazily (the CLI package imports its app eagerly: that is what it is for)
LAZY_PACKAGES = [name for name in PACKAGES if name != "edrm.cli"]


def _fresh_interpreter(code: str) -> dict:
    """Run ``code`` in a new interpreter; it must print one JSON object as its last line."""
    preamble = (
        f"import json, sys\nHEAVY = {HEAVY!r}\ndef loaded():\n    return sorted(m for m in HEAVY if m in sys.modules)\n"
    )
    completed = subprocess.run(
        [sys.executable, "-c", preamble + code], capture_output=True, text=True, timeout=120, check=False
    )
    assert completed.returncode == 0, completed.stderr
    return json.loads(completed.stdout.strip().splitlines()[-1])


# --------------------------------------------------------------------------------------------
# what is loaded
# --------------------------------------------------------------------------------------------
def test_import_edrm_loads_nothing_heavy():
    report = _fresh_interpreter("import edrm\nprint(json.dumps({'heavy': loaded(), 'numpy': 'numpy' in sys.modules}))")
    assert report == {"heavy": [], "numpy": False}


def test_every_commands_help_loads_nothing_heavy():
    code = """
import typer
from typer.testing import CliRunner
from edrm.cli import app

def paths(command, prefix):
    yield prefix
    for name, sub in sorted(getattr(command, "commands", {}).items()):
        yield from paths(sub, prefix + [name])

runner = CliRunner()
results = {}
for path in paths(typer.main.get_command(app), []):
    outcome = runner.invoke(app, path + ["--help"])
    results[" ".join(path) or "edrm"] = [outcome.exit_code, "Usage" in outcome.output]
print(json.dumps({"results": results, "heavy": loaded()}))
"""
    report = _fresh_interpreter(code)
    expected_commands = {
        "edrm", "run", "analyze", "montecarlo", "compare", "bench", "scenario", "scenario show", "scenario list",
    }  # fmt: skip
    assert expected_commands <= set(report["results"])  # the README's commands, and any added since
    assert all(result == [0, True] for result in report["results"].values()), report["results"]
    assert report["heavy"] == []


BAD_SCENARIOS = {
    "out of range": ("[arm]\nl1 = -1\n", "arm.l1"),
    "unknown key": ("[arm]\nlength = 1.0\n", "length"),
    "wrong type": ('[simulation]\nduration = "long"\n', "simulation.duration"),
    "inconsistent": ("[path]\nradius = 5.0\n", "path"),  # outside the workspace: found by building
}


@pytest.mark.parametrize(("text", "key"), BAD_SCENARIOS.values(), ids=BAD_SCENARIOS.keys())
def test_rejected_scenario_loads_nothing_heavy(tmp_path, text, key):
    bad = tmp_path / "bad.toml"
    bad.write_text(text, encoding="utf-8")
    code = f"""
import edrm
try:
    edrm.load_scenario({str(bad)!r})
    message = None
except edrm.ConfigError as error:
    message = str(error)
from typer.testing import CliRunner
from edrm.cli import app
outcome = CliRunner().invoke(app, ["run", {str(bad)!r}, "--out", {str(tmp_path / "out")!r}])
print(json.dumps({{"message": message, "exit_code": outcome.exit_code, "output": outcome.output, "heavy": loaded()}}))
"""
    report = _fresh_interpreter(code)
    assert report["message"] is not None and key in report["message"]
    assert report["exit_code"] == 2 and key in report["output"]
    assert report["heavy"] == []
    assert not (tmp_path / "out").exists()


def test_every_command_rejects_a_scenario_without_loading_anything_heavy(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[arm]\nl1 = -1\n", encoding="utf-8")
    out = str(tmp_path / "out")
    commands = {
        "analyze": ["analyze", str(bad)], "montecarlo": ["montecarlo", str(bad), "--trials", "2", "--out", out],
        "compare": ["compare", str(bad), "--out", out], "scenario show": ["scenario", "show", str(bad)],
    }  # fmt: skip
    code = f"""
from typer.testing import CliRunner
from edrm.cli import app
runner = CliRunner()
codes = {{name: runner.invoke(app, arguments).exit_code for name, arguments in {commands!r}.items()}}
print(json.dumps({{"codes": codes, "heavy": loaded()}}))
"""
    report = _fresh_interpreter(code)
    assert report["codes"] == dict.fromkeys(commands, 2)
    assert report["heavy"] == []


def test_building_a_scenario_loads_neither_numba_nor_matplotlib():
    code = """
import edrm
from edrm.control._registry import CONTROLLER_NAMES
paper = edrm.scenarios.paper()
for kind in CONTROLLER_NAMES:
    paper.with_({"controller.kind": kind}).build()
given = loaded()
paper.with_({"controller.gains": {"method": "place", "poles": [[-40, 0], [-60, 0], [-80, 0]]}}).build()
print(json.dumps({"given": given, "designed": loaded(), "kinds": len(CONTROLLER_NAMES)}))
"""
    report = _fresh_interpreter(code)
    assert report["kinds"] == 7
    assert report["given"] == []  # gains as given: nothing heavy at all
    # designing gains is what python-control is for (it brings scipy.signal and matplotlib along)
    assert "control" in report["designed"] and "numba" not in report["designed"]


def test_simulate_after_a_lazy_import():
    code = """
import edrm
result = edrm.simulate(edrm.scenarios.paper().with_({"simulation.duration": 0.01}))
print(json.dumps({"steps": result.metrics().steps, "samples": int(result.t.size), "heavy": loaded()}))
"""
    report = _fresh_interpreter(code)
    assert report["steps"] == 10 and report["samples"] == 11
    # the compiled core ran; plotting and python-control were never needed
    assert report["heavy"] == ["edrm.simulation._kernels", "numba"]


# --------------------------------------------------------------------------------------------
# the public names are what they were
# --------------------------------------------------------------------------------------------
def _type_checking_imports(package: str) -> dict[str, str]:
    """``name -> defining module`` of the imports under ``if TYPE_CHECKING:`` in a package's __init__."""
    init = PACKAGE_ROOT.joinpath(*package.split(".")[1:], "__init__.py")
    names: dict[str, str] = {}
    for node in ast.parse(init.read_text(encoding="utf-8")).body:
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
            for statement in node.body:
                assert isinstance(statement, ast.ImportFrom), ast.dump(statement)
                for alias in statement.names:
                    names[alias.asname or alias.name] = f"{statement.module}.{alias.name}"
    return names


@pytest.mark.parametrize("package", LAZY_PACKAGES)
def test_every_public_name_resolves_to_its_defining_module(package):
    module = importlib.import_module(package)
    declared = _type_checking_imports(package)
    assert sorted(declared) == module.__all__  # type checkers and editors see what __all__ promises
    for name in module.__all__:
        value = getattr(module, name)
        origin, _, attribute = declared[name].rpartition(".")
        source = importlib.import_module(origin)
        expected = getattr(source, attribute) if hasattr(source, attribute) else importlib.import_module(declared[name])
        assert value is expected, (package, name)
        assert name in dir(module)


def test_public_api_as_documented():
    from edrm import ConfigError, Scenario, scenarios, simulate
    from edrm.control import TaskSpaceRobustController
    from edrm.simulation import simulate_closed_loop

    assert simulate is edrm.simulate and simulate.__module__ == "edrm._api"
    assert isinstance(scenarios.paper(), Scenario)
    assert TaskSpaceRobustController.__module__ == "edrm.control._proposed"
    assert simulate_closed_loop.__module__ == "edrm.simulation._simulator"
    assert issubclass(ConfigError, ValueError)
    assert edrm.__version__ == "0.1.0"
    uncertainty_model = importlib.import_module("edrm.control._uncertainty_model")
    assert edrm.control.closed_loop_matrix is uncertainty_model.closed_loop_matrix


def test_dir_lists_the_public_names():
    listed = dir(edrm)
    assert set(edrm.__all__) <= set(listed)
    assert {"simulate", "analyze", "monte_carlo", "compare", "scenarios", "ConfigError", "__version__"} <= set(listed)
    assert listed == sorted(listed)


def test_subpackages_are_attributes_as_before():
    # the eager imports made every subpackage an attribute of edrm; the lazy ones import on access
    code = """
import edrm
names = ["actuators", "analysis", "benchmark", "config", "control", "models", "plotting", "simulation", "studies",
         "trajectories", "errors", "scenarios"]
before = loaded()
kinds = {name: type(getattr(edrm, name)).__name__ for name in names}
print(json.dumps({"kinds": kinds, "before": before}))
"""
    report = _fresh_interpreter(code)
    assert report["before"] == []
    assert set(report["kinds"].values()) == {"module"} and len(report["kinds"]) == 12


@pytest.mark.parametrize("package", ["edrm", "edrm.control", "edrm.studies"])
def test_unknown_attribute_raises_attribute_error(package):
    module = importlib.import_module(package)
    with pytest.raises(AttributeError, match=rf"module '{package}' has no attribute 'no_such_name'"):
        module.no_such_name  # noqa: B018
    with pytest.raises(AttributeError):
        getattr(module, "not.a.name")
    assert not hasattr(module, "__wrapped__")  # probes of inspect and doctest find nothing
    with pytest.raises(ImportError, match="no_such_name"):
        exec(f"from {package} import no_such_name", {})
