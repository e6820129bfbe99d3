"""Objectives and constraints over the trials of a study: ``p95:rms_task_error_m``, ``max:max_abs_voltage_V<=24``.

A *statistic* is ``STAT:KEY``: STAT one of ``median``, ``mean``, ``max``, ``min`` or a percentile ``pNN`` (``p95``,
``p99.9``), KEY a metric of :data:`edrm.analysis.METRIC_KEYS`, taken over the trials that finished. An objective is
a weighted sum of statistics, ``p95:rms_task_error_m + 0.05*p95:rms_orientation_error_rad``; a constraint is a
statistic, ``<=`` or ``>=``, and a number.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from edrm.analysis import METRIC_KEYS
from edrm.errors import ConfigError

_STATISTIC = re.compile(r"^\s*(median|mean|max|min|p\d+(?:\.\d+)?)\s*:\s*([A-Za-z_][A-Za-z0-9_]*)\s*$")
_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_TERM = re.compile(rf"^\s*(?:({_NUMBER})\s*\*\s*)?(.+?)\s*$")
_CONSTRAINT = re.compile(rf"^\s*(.+?)\s*(<=|>=)\s*({_NUMBER})\s*$")
_FORMS = "STAT:KEY with STAT median, mean, max, min or pNN (e.g. p95)"


@dataclass(frozen=True)
class Statistic:
    """``STAT:KEY``: a statistic of one metric over the trials that finished (SI units, as the metric)."""

    name: str
    key: str

    @property
    def text(self) -> str:
        """The statistic as it is written, ``p95:rms_task_error_m``."""
        return f"{self.name}:{self.key}"

    def of(self, metrics: np.ndarray, ok: np.ndarray) -> float:
        """The statistic of the ``ok`` rows of ``metrics`` (shape (n, len(METRIC_KEYS))); NaN when no trial is ok."""
        column = metrics[ok, METRIC_KEYS.index(self.key)]
        column = column[~np.isnan(column)]
        if column.size == 0:
            return math.nan
        if self.name == "median":
            return float(np.median(column))
        if self.name == "mean":
            return float(np.mean(column))
        if self.name == "max":
            return float(np.max(column))
        if self.name == "min":
            return float(np.min(column))
        return float(np.percentile(column, float(self.name[1:])))


def parse_statistic(text: str, *, field: str) -> Statistic:
    """``STAT:KEY`` as a :class:`Statistic`; ``field`` names the option in the error.

    Raises
    ------
    ConfigError
        Malformed text, an unknown statistic or metric, a percentile outside 0 ... 100.
    """
    match = _STATISTIC.match(text) if isinstance(text, str) else None
    if match is None:
        raise ConfigError(f"{field}: {text!r} is not allowed; {_FORMS} and KEY a metric, e.g. 'p95:rms_task_error_m'")
    name, key = match.groups()
    if key not in METRIC_KEYS:
        raise ConfigError(f"{field}: {key!r} in {text!r} is not a metric; metrics: {', '.join(METRIC_KEYS)}")
    if name.startswith("p") and not 0.0 <= float(name[1:]) <= 100.0:
        raise ConfigError(f"{field}: {name!r} in {text!r} is not allowed; a percentile pNN needs 0 <= NN <= 100")
    return Statistic(name, key)


@dataclass(frozen=True)
class Objective:
    """A weighted sum of statistics, to be minimised."""

    terms: tuple[tuple[float, Statistic], ...]

    @property
    def text(self) -> str:
        """The objective as it is written."""
        return " + ".join(s.text if w == 1.0 else f"{w:g}*{s.text}" for w, s in self.terms)

    @property
    def statistics(self) -> tuple[Statistic, ...]:
        """Its statistics, in order."""
        return tuple(s for _, s in self.terms)

    def value(self, metrics: np.ndarray, ok: np.ndarray) -> float:
        """The objective's value over the ``ok`` rows of ``metrics``; NaN when a statistic has no value."""
        return float(sum(weight * statistic.of(metrics, ok) for weight, statistic in self.terms))


def parse_objective(text: str) -> Objective:
    """``[W*]STAT:KEY [+ [W*]STAT:KEY ...]`` as an :class:`Objective` (weights > 0).

    Raises
    ------
    ConfigError
        Malformed text, a weight <= 0, an unknown statistic or metric.
    """
    if not isinstance(text, str) or not text.strip():
        raise ConfigError(f"objective: {text!r} is not allowed; e.g. 'p95:rms_task_error_m' ({_FORMS})")
    terms = []
    for part in re.split(r"(?<![eE])\+", text):  # not the sign of an exponent, 1e+3
        match = _TERM.match(part)
        if match is None or not match.group(2):
            raise ConfigError(f"objective: {text!r} is not allowed; terms are [WEIGHT*]STAT:KEY joined by '+'")
        weight = 1.0 if match.group(1) is None else float(match.group(1))
        if not (math.isfinite(weight) and weight > 0):
            raise ConfigError(f"objective: weight {match.group(1)!r} in {text!r} is not allowed; a weight > 0")
        terms.append((weight, parse_statistic(match.group(2), field="objective")))
    return Objective(tuple(terms))


@dataclass(frozen=True)
class Constraint:
    """``STAT:KEY <= BOUND`` or ``>= BOUND``."""

    statistic: Statistic
    operator: str
    bound: float

    @property
    def text(self) -> str:
        """The constraint as it is written, ``p95:max_abs_voltage_V<=24``."""
        return f"{self.statistic.text}{self.operator}{self.bound:g}"

    def violation(self, value: float) -> float:
        """How far ``value`` lies beyond the bound, relative to the bound's size (0 when met; 1 for NaN)."""
        if math.isnan(value):
            return 1.0
        excess = value - self.bound if self.operator == "<=" else self.bound - value
        return max(0.0, excess) / max(abs(self.bound), 1e-12)


def parse_constraint(text: str) -> Constraint:
    """``STAT:KEY<=NUMBER`` or ``STAT:KEY>=NUMBER`` as a :class:`Constraint`.

    Raises
    ------
    ConfigError
        Malformed text, an unknown statistic or metric, a bound that is not a finite number.
    """
    match = _CONSTRAINT.match(text) if isinstance(text, str) else None
    if match is None:
        raise ConfigError(
            f"constraint: {text!r} is not allowed; STAT:KEY<=NUMBER or STAT:KEY>=NUMBER, e.g. "
            f"'p95:max_abs_voltage_V<=24' ({_FORMS})"
        )
    statistic = parse_statistic(match.group(1), field="constraint")
    bound = float(match.group(3))
    if not math.isfinite(bound):
        raise ConfigError(f"constraint: the bound in {text!r} is not allowed; a finite number is required")
    return Constraint(statistic, match.group(2), bound)
