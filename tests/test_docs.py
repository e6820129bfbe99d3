"""The documentation: the generated config reference against the schema, the API pages, cited files, the build.

The config page's keys are compared with keys found by walking ``Scenario.model_json_schema()`` here, an
independent route through the schema (pydantic's JSON schema, not the model fields that
``edrm.config._reference`` walks), so a key that one of the two misses fails the test.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path
from typing import Annotated, Any

import pytest
from pydantic import Field

from edrm.config import Scenario
from edrm.config._reference import config_reference, config_reference_markdown
from edrm.config._sections import Section, key_doc

ROOT = Path(__file__).parents[1]
DOCS = ROOT / "docs"
COLUMNS = ["key", "type", "default", "unit", "allowed", "meaning"]


def _hook() -> Any:
    spec = importlib.util.spec_from_file_location("config_reference_hook", DOCS / "_hooks" / "config_reference.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except ModuleNotFoundError as error:  # the hook imports mkdocs, which only the docs extra installs
        pytest.skip(f"the docs extra is not installed ({error}): pip install -e '.[docs]'")
    return module


def _rendered_config_page() -> str:
    return _hook().render_config_page((DOCS / "config.md").read_text(encoding="utf-8"))


def _split_row(line: str) -> list[str]:
    cells = re.split(r"(?<!\\)\|", line.strip())[1:-1]
    return [cell.strip() for cell in cells]


def _page_rows(markdown: str) -> dict[str, dict[str, str]]:
    """The rows of every key table in the page, by key."""
    rows: dict[str, dict[str, str]] = {}
    for line in markdown.splitlines():
        if line.startswith("| `"):
            cells = _split_row(line)
            assert len(cells) == len(COLUMNS), line
            key = cells[0].strip("`")
            row = dict(zip(COLUMNS, cells, strict=True))
            if key in rows:  # only a key of two variants of a tagged section (arm.gravity), once per variant
                condition = row["allowed"].split(";")[0]
                assert condition.startswith("with ") and condition != rows[key]["allowed"].split(";")[0], (
                    f"{key} is listed twice"
                )
                key = f"{key} ({condition})"
                assert key not in rows, f"{key} is listed twice"
            rows[key] = row
    return rows


def _schema_keys() -> dict[str, dict[str, Any]]:
    """Every key the JSON schema accepts, with its JSON-schema node; ``NAME`` for a table's own keys."""
    schema = Scenario.model_json_schema(by_alias=True)
    definitions = schema["$defs"]

    def resolve(node: dict[str, Any]) -> dict[str, Any]:
        while "$ref" in node:
            node = definitions[node["$ref"].rsplit("/", 1)[1]]
        return node

    def variants(node: dict[str, Any]) -> list[dict[str, Any]]:
        node = resolve(node)
        if "properties" in node:
            return [node]
        members = [resolve(member) for member in node.get("oneOf", [])]
        return members if members and all("properties" in member for member in members) else []

    keys: dict[str, dict[str, Any]] = {}

    def walk(node: dict[str, Any], prefix: str) -> None:
        for section in variants(node):
            for name, child in section["properties"].items():
                child = resolve(child)
                if variants(child):
                    walk(child, f"{prefix}{name}.")
                elif child.get("additionalProperties") is True:  # a table of any keys (a ControlLaw's parameters)
                    keys[f"{prefix}{name}.NAME"] = {}
                elif isinstance(child.get("additionalProperties"), dict):  # a table of NAME = value or section
                    value = child["additionalProperties"]
                    if variants(value):
                        walk(value, f"{prefix}{name}.NAME.")
                    else:
                        keys[f"{prefix}{name}.NAME"] = value
                else:
                    keys.setdefault(f"{prefix}{name}", child)

    walk(schema, "")
    return keys


# -- the config reference -----------------------------------------------------------------------------------------


def test_config_page_lists_exactly_the_keys_of_the_schema():
    page = _page_rows(_rendered_config_page())
    schema = _schema_keys()
    assert len(schema) > 70  # the walk above found the schema's keys, not an empty set
    assert sorted({key.split(" (with ")[0] for key in page}) == sorted(schema)
    # the tables of sections and values are walked, the tagged sections' variants too
    for key in ("controllers.smc-boundary-layer.boundary_layer", "uncertainty.parameters.NAME.spread"):
        assert key in page
    for key in ("nominal.factors.NAME", "load.amplitude", "controller.gains.poles", "path.target"):
        assert key in page


def test_every_key_has_a_type_a_default_a_unit_an_allowed_column_and_a_meaning():
    for key, row in _page_rows(_rendered_config_page()).items():
        for column in COLUMNS[1:]:
            assert row[column], f"{key}: empty {column} cell"
    units = {key: row["unit"] for key, row in _page_rows(config_reference_markdown()).items()}
    assert units["arm.l1"] == "m" and units["motors.R"] == "Ω" and units["simulation.control_rate"] == "Hz"
    assert units["controller.kind"] == "–"


def test_allowed_values_and_defaults_agree_with_the_json_schema():
    page = _page_rows(config_reference_markdown())
    for key, node in _schema_keys().items():
        allowed, default = page[key]["allowed"], page[key]["default"]
        for value in node.get("enum", []) + ([node["const"]] if "const" in node else []):
            assert f'"{value}"' in allowed, f"{key}: {value!r} is not in {allowed!r}"
        if "exclusiveMinimum" in node and node["exclusiveMinimum"] == 0:
            assert "> 0" in allowed, key
        if isinstance(node.get("default"), bool):
            assert default == str(node["default"]).lower(), key
        elif isinstance(node.get("default"), int | float):
            assert float(default) == pytest.approx(node["default"], rel=1e-15), key
        elif isinstance(node.get("default"), str):
            assert default == f'"{node["default"]}"', key
    # a tagged key names its tag, a key without a default says it must be given
    assert page["load.level"]["allowed"].startswith('with kind = "step"')
    assert page["load.level"]["default"] == "required"


def test_a_field_without_documentation_is_an_error():
    from edrm.config._reference import _walk

    class Documented(Section):
        length: Annotated[float, Field(gt=0), key_doc("m", "", "a length")] = 1.0

    class Undocumented(Section):
        length: float = 1.0

    rows: list[Any] = []
    _walk(Documented, ("x",), rows, condition="")
    assert [(row.key, row.unit, row.allowed, row.default) for row in rows] == [("x.length", "m", "> 0", "1.0")]
    with pytest.raises(TypeError, match=r"'x.length' has no documentation"):
        _walk(Undocumented, ("x",), [], condition="")


def test_config_reference_is_in_the_order_of_the_schema():
    keys = [row.key for row in config_reference()]
    assert keys[:2] == ["name", "description"]
    assert keys.index("arm.l1") < keys.index("motors.R") < keys.index("controllers.adrc.observer_bandwidth")


# -- the API reference --------------------------------------------------------------------------------------------

API_PAGES = {
    "edrm": "edrm",
    "control": "edrm.control",
    "models": "edrm.models",
    "simulation": "edrm.simulation",
    "studies": "edrm.studies",
    "analysis": "edrm.analysis",
    "trajectories": "edrm.trajectories",
    "config": "edrm.config",
    "plotting": "edrm.plotting",
    "app": "edrm.app",
    "errors": "edrm.errors",
}


@pytest.mark.parametrize("page", sorted(API_PAGES))
def test_api_page_documents_every_public_name_of_its_module(page):
    text = (DOCS / "api" / f"{page}.md").read_text(encoding="utf-8")
    module = importlib.import_module(API_PAGES[page])
    block = text.split(f"::: {API_PAGES[page]}\n", 1)[1].split("\n\n", 1)[0]
    members = set(re.findall(r"^\s+- (\w+)$", block, flags=re.MULTILINE))
    # edrm.scenarios has its own block on the edrm page, edrm.plotting its own page
    public = set(module.__all__) - {"scenarios", "plotting"}
    assert members == public
    if page == "edrm":
        assert "::: edrm.scenarios" in text
        assert "(plotting.md)" in text


def test_every_page_is_in_the_navigation():
    nav = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    pages = sorted(str(path.relative_to(DOCS)) for path in DOCS.rglob("*.md"))
    assert all(page in nav for page in pages if page != "design.md"), pages


# -- the README and the pages cite what exists --------------------------------------------------------------------

QUICK_START = (
    "python3 -m venv .venv && .venv/bin/pip install . && .venv/bin/edrm run paper --out out/paper\n",
    'python3 -m venv .venv && .venv/bin/pip install ".[test]" && .venv/bin/python -m pytest\n',
)


def test_the_quick_start_commands_are_the_same_in_the_readme_and_in_getting_started():
    for path in (ROOT / "README.md", DOCS / "getting-started.md"):
        text = path.read_text(encoding="utf-8")
        assert all(command in text for command in QUICK_START), path


def _markdown_files() -> list[Path]:
    return [ROOT / "README.md", *sorted(DOCS.rglob("*.md"))]


@pytest.mark.parametrize("path", _markdown_files(), ids=lambda path: str(path.relative_to(ROOT)))
def test_every_file_a_page_cites_exists(path):
    text = path.read_text(encoding="utf-8")
    cited = 0
    for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text):  # Markdown links and images
        if "://" not in target:
            cited += 1
            assert (path.parent / target).exists(), f"{path.name} links {target}"
    for target in re.findall(r"(?<![\w/])((?:src|tests|docs|examples)/[\w./-]*\w)", text):  # paths in the text
        assert (ROOT / target).exists(), f"{path.name} names {target}"
    if path.name in ("README.md", "index.md"):
        assert cited > 10


def test_the_readme_shows_a_figure_and_links_every_docs_page():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert re.search(r"!\[[^\]]+\]\(docs/figures/\w+\.png\)", readme)
    assert "mkdocs build --strict" in readme
    for page in ("getting-started", "paper", "cli", "benchmarks", "config", "howto/scenario", "concepts/plant"):
        assert f"(docs/{page}.md)" in readme


# -- the build ----------------------------------------------------------------------------------------------------


@pytest.mark.slow
def test_the_docs_build_with_warnings_as_errors(tmp_path):
    pytest.importorskip("mkdocs", reason="the docs extra is not installed: pip install -e '.[docs]'")
    pytest.importorskip("mkdocstrings_handlers.python", reason="the docs extra is not installed")
    site = tmp_path / "site"
    done = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
        check=False,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    config_page = (site / "config.html").read_text(encoding="utf-8")
    assert "uncertainty.parameters.NAME.spread" in config_page and "config-reference:" not in config_page
    assert "edrm.control.Controller" in (site / "api" / "control.html").read_text(encoding="utf-8")


def test_the_tuning_page_states_every_search_space_as_the_code_declares_it():
    import edrm
    from edrm.control import search_space
    from edrm.control._registry import CONTROLLER_NAMES

    page = (DOCS / "howto" / "tune.md").read_text(encoding="utf-8")
    rows = {}
    for line in page.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 5 and cells[1].startswith("`") and "…" in cells[2]:
            for name in re.findall(r"`([^`]+)`", cells[0]):
                rows[(name, cells[1].split()[0].strip("`"))] = (cells[2], cells[3], cells[4])
    scenario = edrm.scenarios.paper()
    for name in CONTROLLER_NAMES:
        for gain in search_space(scenario, name).gains:
            key = (name, "omega_k" if gain.name.startswith("omega") else "zeta_k" if "zeta" in gain.name else gain.name)
            assert key in rows, key
            assert rows[key] == (f"{gain.lower:g} … {gain.upper:g}", gain.scale, gain.unit), key


def test_the_scenario_page_lists_every_preset():
    from edrm.scenarios import PRESETS

    page = (DOCS / "howto" / "scenario.md").read_text(encoding="utf-8")
    listed = re.search(r"edrm scenario list +# the presets \(([^)]*)\)", page)
    assert listed is not None, "the page's `edrm scenario list` line names no presets"
    assert [name.strip() for name in listed.group(1).split(",")] == list(PRESETS)


def test_the_comparison_page_has_a_row_for_every_registered_controller():
    """``docs/howto/compare.md``'s controller table: one row per registry entry, in its order, with its module."""
    from edrm.control._registry import CONTROLLER_KINDS

    page = (DOCS / "howto" / "compare.md").read_text(encoding="utf-8")
    rows = re.findall(r"^\| `([a-z0-9-]+)` \| `(_[a-z_]+\.py)` \|", page, flags=re.MULTILINE)
    assert [name for name, _ in rows] == list(CONTROLLER_KINDS)
    for name, module in rows:
        assert CONTROLLER_KINDS[name].module == f"edrm.control.{module[:-3]}", name
