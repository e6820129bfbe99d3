"""The packages import downwards only: each edge goes to a lower layer, so no import circle spans packages.

Evidence: every ``import`` and ``from ... import`` in ``src/edrm`` read back with ``ast``, at module level, inside
functions and under ``TYPE_CHECKING`` alike, and every module named in a string (the lazy exports' tables), each
mapped to its package; the graph of packages is then checked against the declared layers. A new edge upwards,
or a new package missing from the table, fails here with the module and the import that made it.
"""

from __future__ import annotations

import ast
from pathlib import Path

import edrm

PACKAGE_ROOT = Path(edrm.__file__).parent

#: the layers, lowest first: a package may import from its own layer's lower entries and from lower layers only
LAYERS: tuple[tuple[str, ...], ...] = (
    ("edrm.errors",),
    ("edrm._version", "edrm._lazy", "edrm._validation", "edrm._rotations", "edrm._rk4", "edrm._output"),
    ("edrm.actuators", "edrm.trajectories"),
    ("edrm.models",),
    ("edrm.control",),
    ("edrm.plants",),
    ("edrm.analysis",),
    ("edrm.simulation",),
    ("edrm.config",),
    ("edrm.scenarios",),
    ("edrm._api", "edrm._starter", "edrm._check"),
    ("edrm.studies",),
    ("edrm.plotting",),
    ("edrm.benchmark",),
    ("edrm",),  # the package facade
    ("edrm.app",),
    ("edrm.cli",),
)
RANK = {package: rank for rank, layer in enumerate(LAYERS) for package in layer}


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE_ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(path): path for path in PACKAGE_ROOT.rglob("*.py")}


def _package(module: str) -> str:
    """``edrm.x`` for anything under ``edrm/x/`` or for the top-level module ``edrm/x.py``; ``edrm`` for the facade."""
    return ".".join(module.split(".")[:2])


def _imports(module: str) -> set[str]:
    """The edrm modules ``module`` names: imports anywhere in it (functions and TYPE_CHECKING too), and strings."""
    path = MODULES[module]
    package_parts = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
    named: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            named.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package_parts[: len(package_parts) - node.level + 1]
                source = ".".join([*base, node.module] if node.module else base)
            else:
                source = node.module or ""
            named.add(source)
            named.update(f"{source}.{alias.name}" for alias in node.names)
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) and node.value.startswith("edrm."):
            named.add(node.value)
    return {name for name in named if name in MODULES and name != module}


def _edges() -> dict[tuple[str, str], list[str]]:
    edges: dict[tuple[str, str], list[str]] = {}
    for module in MODULES:
        for target in _imports(module):
            source_package, target_package = _package(module), _package(target)
            if source_package != target_package:
                edges.setdefault((source_package, target_package), []).append(f"{module} imports {target}")
    return edges


def test_every_package_has_a_layer():
    missing = sorted({_package(module) for module in MODULES} - set(RANK))
    assert not missing, f"add these packages to LAYERS: {missing}"


def test_imports_go_down_the_layers_only():
    upwards = [
        f"{where} ({source} is in layer {RANK[source]}, {target} in layer {RANK[target]})"
        for (source, target), places in sorted(_edges().items())
        if RANK.get(target, -1) >= RANK.get(source, -1)
        for where in places
    ]
    assert not upwards, "imports that go up or sideways:\n" + "\n".join(upwards)


def test_the_check_sees_an_upward_import(tmp_path):
    """The reader finds imports inside functions and under TYPE_CHECKING: what the layering test relies on."""
    sample = tmp_path / "sample.py"
    sample.write_text(
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from edrm.config import Scenario\n"
        "def f():\n    from ..studies import _tune\n    import edrm.cli._app\n",
        encoding="utf-8",
    )
    MODULES["edrm.models._sample"] = sample
    try:
        assert _imports("edrm.models._sample") == {"edrm.config", "edrm.studies", "edrm.studies._tune", "edrm.cli._app"}
    finally:
        del MODULES["edrm.models._sample"]
