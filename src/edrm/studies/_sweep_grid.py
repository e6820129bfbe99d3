"""The grid of a parameter sweep: ``--vary KEY=V1,V2,...`` axes, their cells, all validated before any work.

A sweep varies some config keys of a base scenario over the Cartesian product of their values; every
cell of that grid is a whole scenario (a later step runs a Monte Carlo study in each). This module turns the
``--vary`` arguments into :class:`Axis` objects (:func:`parse_vary`) and the axes into a :class:`SweepGrid`
(:func:`sweep_grid`), which refuses an unknown key, a bad value and every inconsistent cell up front, so
that a long study never stops half-way on a typo.

How a value list is read (:func:`parse_vary`)
---------------------------------------------
``KEY=VALUES`` is split at its first ``=``. ``VALUES`` is then read by one rule:

1. If it starts with ``[`` and the whole of it is one TOML array, the array's elements are the values:
   ``controller.a0=[8000,9000]`` is the two values 8000 and 9000, and
   ``controller.gains.mu=[[236.5,5.69,0.0245],[300,6,0.03]]`` is two values, each a list. (So a single
   list value is written ``[[1,2]]``.)
2. Otherwise it is split at its top-level commas (not inside ``[...]``, ``{...}`` or quotes) and each piece is
   one value: ``simulation.control_rate=500,1000``, ``controller.gains.mu=[236.5,5.69,0.0245],[300,6,0.03]``
   (two lists again), ``name="a, b",c`` (the strings ``"a, b"`` and ``"c"``).

Each value is a TOML value (``tomllib`` reads ``v = VALUE``): ``500`` is an int, ``500.0`` a float, ``true`` a
bool, ``"x"`` or ``'x'`` a string, ``[1, 2]`` a list, ``{kind = "point", target = [0.5, 0.3]}`` a table (a
whole section). A bare word that is not TOML -- letters, digits and ``_ . + - /``, starting with a letter or
``_`` (``proposed``, ``mujoco``, ``inverse-dynamics-pd``) -- is taken as that string. Whitespace around
values is ignored. Anything else (``1.2.3``, ``[1, 2``, ``two words``, ``[smc, tde]``) is refused: quote
strings, inside arrays too.
"""

from __future__ import annotations

import difflib
import itertools
import re
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache
from typing import Any

from pydantic import ValidationError

from edrm.config._errors import format_validation_error
from edrm.config._reference import TABLE_KEY, config_reference
from edrm.config._schema import Scenario, with_default_tags
from edrm.errors import ConfigError

__all__ = ["Axis", "Cell", "SweepGrid", "parse_vary", "sweep_grid"]

#: A bare word taken as a string when it is not TOML: a name (``proposed``, ``inverse-dynamics-pd``) or a path.
#: It starts with a letter or ``_`` so that a mistyped number (``1.2.3``, ``-x``) is refused, not read as text.
_BARE_WORD = re.compile(r"[A-Za-z_][A-Za-z0-9_.+\-/]*")

#: The form of a ``--vary`` argument, for the error messages.
_FORM = "write --vary KEY=V1,V2,... (e.g. --vary simulation.control_rate=500,1000)"


@dataclass(frozen=True)
class Axis:
    """One varied key of a sweep and the values it takes, in the order given.

    Attributes
    ----------
    key : str
        A dotted config key, e.g. ``"simulation.control_rate"`` (or a whole section, e.g. ``"path"``).
    values : tuple
        The values, shape (V,), V >= 1, none repeated: TOML types (int, float, str, bool, list, dict), in the
        key's own unit (the config reference's).

    Raises
    ------
    ConfigError
        For an empty key, no value or a repeated value.
    """

    key: str
    values: tuple[Any, ...]

    def __post_init__(self) -> None:
        if not isinstance(self.key, str) or not self.key.strip():
            raise ConfigError(f"sweep axis: key {self.key!r} is not allowed; a dotted config key is required")
        values = tuple(self.values)  # a list given for values is kept as a tuple, as the field says
        object.__setattr__(self, "values", values)
        problem = _values_problem(values)
        if problem is not None:
            raise ConfigError(f"sweep axis {self.key}: {problem}")


@dataclass(frozen=True)
class Cell:
    """One point of a sweep's grid.

    Attributes
    ----------
    index : int
        0 .. cells - 1, in row-major order of the axes (the last axis varies fastest).
    values : tuple
        One value per axis, shape (A,), in the order of :attr:`SweepGrid.axes`.
    scenario : Scenario
        The base scenario with these values set (validated and built once).
    """

    index: int
    values: tuple[Any, ...]
    scenario: Scenario


@dataclass(frozen=True)
class SweepGrid:
    """The cells of a sweep: every combination of the axes' values applied to the base scenario.

    A key that changes the set of sampled parameters (``uncertainty.*``, or the arm, which sets the members
    of a group such as ``R``) is allowed. Common random numbers -- the same sampled plants in every cell, so
    that cells differ by the varied key and not by the draws -- hold only among cells whose sampled parameter
    labels are the same; :meth:`common_parameters` says whether all cells share them.

    Attributes
    ----------
    base : Scenario
        The scenario the axes' values are applied to (unchanged).
    axes : tuple of Axis
        The varied keys, shape (A,); no key twice.
    cells : tuple of Cell
        Shape (V_1 * ... * V_A,), in row-major order of the axes (the last axis fastest).
    """

    base: Scenario
    axes: tuple[Axis, ...]
    cells: tuple[Cell, ...]

    def labels(self) -> list[dict[str, Any]]:
        """One ``{key: value}`` per cell, in cell order (a dict in axis order)."""
        keys = [axis.key for axis in self.axes]
        return [dict(zip(keys, cell.values, strict=True)) for cell in self.cells]

    def to_json(self) -> dict[str, Any]:
        """A JSON-serialisable description: the base's name, the keys, each axis's values and the cell count."""
        return {
            "base": self.base.name,
            "keys": [axis.key for axis in self.axes],
            "values": [[_plain(value) for value in axis.values] for axis in self.axes],
            "cells": len(self.cells),
        }

    def common_parameters(self) -> bool:
        """Whether every cell samples the same parameter labels (``m1``, ``R_1``, ``Kb_2``, ..., in order).

        The labels are those a Monte Carlo study draws (as ``_Sampler.from_scenario`` in
        ``edrm.studies._montecarlo`` expands them); when they agree, a trial seed gives the same sampled plant
        factors in every cell (common random numbers).
        """
        first = _sampled_labels(self.cells[0].scenario)
        return all(_sampled_labels(cell.scenario) == first for cell in self.cells[1:])


def parse_vary(text: str) -> Axis:
    """One ``--vary`` argument, ``"KEY=V1,V2,..."``, as an :class:`Axis` (the rule: this module's docstring).

    Parameters
    ----------
    text : str
        E.g. ``"simulation.control_rate=500,1000"``, ``"controller.kind=proposed,smc"``,
        ``"controller.gains.mu=[[236.5,5.69,0.0245],[300,6,0.03]]"``.

    Returns
    -------
    Axis
        The key (stripped) and the parsed values in the order given. The key is not checked here
        (:func:`sweep_grid` checks it against the scenario).

    Raises
    ------
    ConfigError
        Naming ``--vary`` and the text: no ``=``, an empty key, no value (``KEY=`` or ``KEY=[]``), an empty
        or unparsable value, a value given twice.
    """
    if not isinstance(text, str):
        raise ConfigError(f"--vary {text!r}: a string KEY=V1,V2,... is required; {_FORM}")
    key, equals, rest = text.partition("=")
    key, rest = key.strip(), rest.strip()
    if not equals:
        raise ConfigError(f"--vary {text!r}: no '=' between the key and its values; {_FORM}")
    if not key:
        raise ConfigError(f"--vary {text!r}: the key before '=' is empty; {_FORM}")
    values = _parse_values(rest, text)
    problem = _values_problem(values)
    if problem is not None:
        raise ConfigError(f"--vary {text!r}: {problem}")
    return Axis(key, values)


def sweep_grid(base: Scenario, axes: Sequence[Axis | str]) -> SweepGrid:
    """The grid of a sweep over ``axes`` on ``base``, every cell validated and built before any work.

    The checks, in order, each reporting every problem it finds in one error: at least one axis; no key twice
    (nor one key inside another's section, ``path`` and ``path.radius``); every key a documented one (the
    config reference's) or one :meth:`Scenario.with_` accepts; every value valid for its key (types, ranges,
    allowed names; judged on its own, the base's other values as they are); then every cell's scenario is
    made (:meth:`Scenario.with_`) and built (:func:`~edrm.config.build_scenario` with ``check_workspace=True``).
    A value inconsistent only with some other axis's values, or with the base's, is reported as the cells it
    makes invalid, all of them together. The cost is one build per cell: about a second for a URDF arm (its
    path is followed by inverse kinematics), little for the built-in arm.

    Parameters
    ----------
    base : Scenario
        The scenario the values are applied to; it is not changed.
    axes : sequence of Axis or str
        The varied keys: :class:`Axis` objects or ``--vary`` texts (:func:`parse_vary`).

    Returns
    -------
    SweepGrid
        Its cells in row-major order of ``axes`` (the last axis fastest).

    Raises
    ------
    ConfigError
        For no axis, a key given twice, an unknown key (with the documented keys it most resembles), an
        invalid value (naming the key and the value) or invalid cells (each named by index and values, with
        the reason).
    """
    if not isinstance(base, Scenario):
        raise TypeError(f"sweep_grid: base must be a Scenario, got {type(base).__name__}")
    if isinstance(axes, (str, Axis)):  # one axis given alone, not a sequence of them
        axes = [axes]
    parsed = tuple(axis if isinstance(axis, Axis) else parse_vary(axis) for axis in axes)
    if not parsed:
        raise ConfigError(f"sweep: no axis to vary; give at least one --vary ({_FORM})")
    _check_keys_distinct(parsed)
    _check_keys_known(base, parsed)
    _check_values(base, parsed)
    return SweepGrid(base=base, axes=parsed, cells=_build_cells(base, parsed))


# -- parsing ----------------------------------------------------------------------------------------------------------


def _parse_values(rest: str, text: str) -> tuple[Any, ...]:
    """The values of ``KEY=rest`` by this module's rule (``text``: the whole argument, for messages)."""
    if not rest:
        raise ConfigError(f"--vary {text!r}: no value after '='; give at least one value, {_FORM}")
    if rest.startswith("["):
        whole = _toml_value(rest)
        if isinstance(whole, list):  # rule 1: one TOML array whose elements are the values
            if not whole:
                raise ConfigError(f"--vary {text!r}: the array of values is empty; give at least one value")
            return tuple(whole)
    values = []
    for piece in _split_top_level(rest):  # rule 2: top-level commas
        piece = piece.strip()
        if not piece:
            raise ConfigError(
                f"--vary {text!r}: an empty value (two commas in a row, or one at an end); values are separated "
                "by single commas"
            )
        value = _toml_value(piece)
        if value is _NOT_TOML:
            if not _BARE_WORD.fullmatch(piece):
                raise ConfigError(
                    f'--vary {text!r}: {piece!r} is not a value; allowed: a TOML value (500, 1e-3, true, "text", '
                    "[1, 2], with the strings inside arrays quoted) or a bare name (proposed, mujoco)"
                )
            value = piece  # a bare name, e.g. proposed or inverse-dynamics-pd: TOML would need quotes
        values.append(value)
    return tuple(values)


#: What :func:`_toml_value` returns for text that is not one TOML value.
_NOT_TOML = object()


def _toml_value(text: str) -> Any:
    """``text`` read as one TOML value, or :data:`_NOT_TOML`."""
    try:
        table = tomllib.loads(f"v = {text}")
    except tomllib.TOMLDecodeError:
        return _NOT_TOML
    # a newline in the text could add keys of its own ("1\nw = 2"): that is not one value
    return table["v"] if table.keys() == {"v"} else _NOT_TOML


def _split_top_level(text: str) -> list[str]:
    """``text`` split at the commas outside brackets, braces and quoted strings."""
    pieces: list[str] = []
    depth, quote, start, i = 0, "", 0, 0
    while i < len(text):
        char = text[i]
        if quote:
            if quote == '"' and char == "\\":  # a basic string's escape: the next character cannot close it
                i += 1
            elif char == quote:
                quote = ""
        elif char in "\"'":
            quote = char
        elif char in "[{":
            depth += 1
        elif char in "]}":
            depth -= 1
        elif char == "," and depth == 0:
            pieces.append(text[start:i])
            start = i + 1
        i += 1
    pieces.append(text[start:])
    return pieces


def _canonical(value: Any) -> Any:
    """A hashable stand-in for ``value`` that tells a repeat: ``1`` and ``1.0`` are one number, ``true`` is not 1."""
    if isinstance(value, bool):
        return ("bool", value)
    if isinstance(value, (int, float)):
        return ("number", value)  # 1 == 1.0: the same float once validated (an int key refuses 1.0 anyway)
    if isinstance(value, (list, tuple)):
        return ("list", tuple(_canonical(item) for item in value))
    if isinstance(value, dict):
        return ("table", tuple(sorted((str(k), _canonical(item)) for k, item in value.items())))
    return (type(value).__name__, value)


def _values_problem(values: tuple[Any, ...]) -> str | None:
    """What is wrong with an axis's values (none, or one repeated), or None."""
    if not values:
        return "no value; give at least one"
    seen: set[Any] = set()
    for value in values:
        canonical = _canonical(value)
        if canonical in seen:
            return f"the value {value!r} is given twice; each value of an axis must differ (it would repeat cells)"
        seen.add(canonical)
    return None


def _plain(value: Any) -> Any:
    """``value`` with tuples and frozen lists and tables as plain lists and dicts (JSON)."""
    if isinstance(value, (list, tuple)):
        return [_plain(item) for item in value]
    if isinstance(value, dict):
        return {str(key): _plain(item) for key, item in value.items()}
    return value


# -- the checks -------------------------------------------------------------------------------------------------------


def _check_keys_distinct(axes: tuple[Axis, ...]) -> None:
    """Refuse a key given twice, or a key inside another axis's section (one would overwrite the other)."""
    problems = []
    for i, axis in enumerate(axes):
        for other in axes[:i]:
            if axis.key == other.key:
                problems.append(f"--vary {axis.key} is given twice; give one --vary per key with all its values")
            elif axis.key.startswith(other.key + ".") or other.key.startswith(axis.key + "."):
                problems.append(
                    f"--vary {other.key} and --vary {axis.key} overlap (one is inside the other's section); "
                    "vary the section or its keys, not both"
                )
    if problems:
        raise ConfigError("sweep: " + "; ".join(problems))


@cache
def _documented_keys() -> tuple[str, ...]:
    """The config reference's keys (``NAME`` for a table's own keys), each once, in the schema's order."""
    return tuple(dict.fromkeys(row.key for row in config_reference()))


def _is_documented(key: str) -> bool:
    """Whether ``key`` is a documented key, or a section or table entry above one (``path``, ``nominal.factors.m1``)."""
    parts = key.split(".")
    for documented in _documented_keys():
        pattern = documented.split(".")
        if len(parts) <= len(pattern) and all(
            part == expected or (expected == TABLE_KEY and part != "")
            for part, expected in zip(parts, pattern, strict=False)
        ):
            return True
    return False


def _check_keys_known(base: Scenario, axes: tuple[Axis, ...]) -> None:
    """Refuse a key the schema does not know, with the documented keys closest to it."""
    problems = []
    for axis in axes:
        # an undocumented key that with_ takes anyway (none today) is the schema's to judge, not this list's
        if _is_documented(axis.key) or not _schema_problems(base, axis.key, axis.values[0]):
            continue
        matches = difflib.get_close_matches(axis.key, _documented_keys(), n=3)
        hint = (
            f"did you mean {' or '.join(map(repr, matches))}?"
            if matches
            else "the keys are listed in the config reference (docs/config.md), e.g. 'simulation.control_rate'"
        )
        problems.append(f"--vary {axis.key}: unknown key; {hint}")
    if len(problems) == 1:
        raise ConfigError(f"sweep: {problems[0]}")
    if problems:
        raise ConfigError(f"sweep: {len(problems)} keys are unknown:\n  - " + "\n  - ".join(problems))


def _schema_problems(base: Scenario, key: str, value: Any) -> list[str]:
    """What the schema says of ``key = value`` on ``base`` (types, ranges, names), as ``key: reason`` lines.

    This is :meth:`Scenario.with_` without its final build (``check_consistency``): a value that conflicts
    only with the base's other values may be made consistent by another axis, so that is judged per cell.
    """
    data = with_default_tags(base.changed_data({key: value}))
    try:
        Scenario.model_validate(data)
    except ValidationError as error:
        return _reasons(format_validation_error(error, data, source="--vary"))
    return []


def _reasons(error: ConfigError) -> list[str]:
    """The ``key: reason`` lines of a scenario error (``invalid scenario (...):`` and the bullets dropped)."""
    lines = str(error).splitlines()
    if lines and lines[0].startswith("invalid scenario"):
        lines = lines[1:]
    return [line.strip().removeprefix("- ") for line in lines if line.strip()] or [str(error)]


def _check_values(base: Scenario, axes: tuple[Axis, ...]) -> None:
    """Refuse a value the schema does not accept for its key; every such value in one error."""
    problems = []
    for axis in axes:
        for value in axis.values:
            reasons = _schema_problems(base, axis.key, value)
            if reasons:
                problems.append(f"--vary {axis.key}={value!r}: " + "; ".join(reasons))
    if problems:
        count = "1 value is" if len(problems) == 1 else f"{len(problems)} values are"
        raise ConfigError(f"sweep: {count} not allowed:\n  - " + "\n  - ".join(problems))


def _cell_text(index: int, keys: list[str], values: tuple[Any, ...]) -> str:
    return f"cell {index} (" + ", ".join(f"{key}={value!r}" for key, value in zip(keys, values, strict=True)) + ")"


def _build_cells(base: Scenario, axes: tuple[Axis, ...]) -> tuple[Cell, ...]:
    """Every cell's scenario, made and built; all invalid cells reported together."""
    from edrm.config._build import build_scenario

    keys = [axis.key for axis in axes]
    cells: list[Cell] = []
    invalid: list[str] = []
    # itertools.product is row-major: the last axis varies fastest
    for index, values in enumerate(itertools.product(*(axis.values for axis in axes))):
        try:
            scenario = base.with_(dict(zip(keys, values, strict=True)))
            # with_ builds too (check_consistency); this says so explicitly, and the path check is cached by content
            build_scenario(scenario, check_workspace=True)
        except ConfigError as error:
            invalid.append(f"{_cell_text(index, keys, values)}: " + "; ".join(_reasons(error)))
            continue
        cells.append(Cell(index=index, values=values, scenario=scenario))
    if invalid:
        total = len(cells) + len(invalid)
        verb = "is" if len(invalid) == 1 else "are"
        raise ConfigError(
            f"sweep: {len(invalid)} of {total} cells {verb} invalid (each must be a consistent scenario; change "
            "the values or the base):\n  - " + "\n  - ".join(invalid)
        )
    return tuple(cells)


def _sampled_labels(scenario: Scenario) -> tuple[str, ...]:
    """The parameter labels a Monte Carlo study of ``scenario`` draws, in order (as ``_Sampler.from_scenario``)."""
    from edrm.config._build import build_scenario

    plant = build_scenario(scenario, check_workspace=False).plant  # checked when the grid was made
    labels = [label for name in scenario.uncertainty.parameters for label in plant.expand_parameter(name)]
    if scenario.uncertainty.tie_kb_to_km:  # tied Kb_j follow the drawn ones, taking Km_j's factor
        labels += [f"Kb_{joint + 1}" for joint in range(plant.n_joints)]
    return tuple(labels)
