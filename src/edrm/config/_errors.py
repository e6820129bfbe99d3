"""Turn pydantic's validation errors into one readable :class:`~edrm.errors.ConfigError`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from pydantic import ValidationError

from edrm.config._schema import with_default_tags
from edrm.errors import ConfigError

if TYPE_CHECKING:
    from edrm.config._schema import Scenario

_MISSING = object()


@dataclass
class _Problem:
    location: tuple[str, ...]
    value: Any
    message: str
    kind: str
    union_site: tuple[str, ...] | None
    branch: str | None


def _locate(
    data: Any, location: tuple[Any, ...], error_type: str
) -> tuple[tuple[str, ...], Any, tuple[str, ...] | None, str | None]:
    """Walk ``location`` through ``data``: the key path, the value there, and the first union branch skipped.

    Pydantic inserts labels that are not keys into locations: the tag of a tagged union
    (``'circle'``) and the member type of a plain union (``'constrained-float'``,
    ``'list[...]'``). A label is any part not present in the data, except the last part of a
    ``missing`` error, which is the missing key itself.
    """
    cleaned: list[str] = []
    current = data
    union_site: tuple[str, ...] | None = None
    branch: str | None = None
    for index, part in enumerate(location):
        if isinstance(current, dict) and part in current:
            cleaned.append(str(part))
            current = current[part]
        elif isinstance(current, list) and isinstance(part, int) and 0 <= part < len(current):
            cleaned.append(f"[{part}]")
            current = current[part]
        elif error_type == "missing" and index == len(location) - 1:
            cleaned.append(str(part))
            current = _MISSING
        elif union_site is None and isinstance(current, dict) and part in (current.get("kind"), current.get("method")):
            continue  # the tag of a tagged union: one branch only
        elif union_site is None:
            union_site, branch = tuple(cleaned), str(part)
    return tuple(cleaned), current, union_site, branch


def _join(location: tuple[str, ...]) -> str:
    text = ""
    for part in location:
        text += part if part.startswith("[") or not text else f".{part}"
    return text or "(top level)"


def _choose_union_branches(problems: list[_Problem]) -> list[_Problem]:
    """Keep, at each plain union, the member(s) the value most nearly fits.

    ``R = [1.0, -1.0]`` fails as a number (wrong type) and as a list (entry 1 out of range):
    the list's complaint is the useful one. A member scores by its count of type mismatches,
    then by its count of errors; ties keep every member ("a number or a list").
    """
    by_site: dict[tuple[str, ...], dict[str | None, list[_Problem]]] = {}
    for problem in problems:
        if problem.union_site is not None:
            by_site.setdefault(problem.union_site, {}).setdefault(problem.branch, []).append(problem)
    dropped: set[int] = set()
    for branches in by_site.values():
        if len(branches) < 2:
            continue
        scores = {
            name: (sum(p.kind.endswith("_type") for p in members), len(members)) for name, members in branches.items()
        }
        best = min(scores.values())
        for name, members in branches.items():
            if scores[name] != best:
                dropped.update(id(p) for p in members)
    return [p for p in problems if id(p) not in dropped]


def _reason(problem: _Problem) -> str:
    message = problem.message.removeprefix("Value error, ")
    if problem.kind in ("model_type", "model_attributes_type", "dict_type"):
        return "a table (a TOML section) is required"
    return message


def format_validation_error(error: ValidationError, data: Any, *, source: str) -> ConfigError:
    """One :class:`ConfigError` listing every problem as ``key: value is not allowed: reason``."""
    problems = []
    for item in error.errors(include_url=False):
        location, value, union_site, branch = _locate(data, tuple(item["loc"]), item["type"])
        message = str(item["msg"])
        if item["type"] == "union_tag_invalid":
            tag_key = str(item.get("ctx", {}).get("discriminator", "kind")).strip("'")
            value = value.get(tag_key) if isinstance(value, dict) else item.get("ctx", {}).get("tag")
            location = (*location, tag_key)
            message = f"allowed: {item.get('ctx', {}).get('expected_tags', '')}"
        problems.append(_Problem(location, value, message, item["type"], union_site, branch))
    problems = _choose_union_branches(problems)

    grouped: dict[str, list[_Problem]] = {}
    for problem in problems:
        grouped.setdefault(_join(problem.location), []).append(problem)
    lines = []
    for key, members in grouped.items():
        reasons: list[str] = []
        for problem in members:
            reason = _reason(problem)
            if reasons and reason.startswith("Input should be "):
                reason = reason.removeprefix("Input should be ")
            if reason not in reasons:
                reasons.append(reason)
        value = members[0].value
        if value is _MISSING or any(p.kind == "missing" for p in members):
            lines.append(f"{key}: a required key is missing")
        elif any("unknown key" in r for r in reasons):
            lines.append(f"{key}: " + "; ".join(reasons))
        else:
            lines.append(f"{key}: {value!r} is not allowed; " + " or ".join(reasons))
    return ConfigError(f"invalid scenario ({source}):\n  - " + "\n  - ".join(lines))


def validate_scenario_data(data: Any, *, source: str) -> Scenario:
    """Validate a plain dict (from TOML or :meth:`Scenario.with_`) into a :class:`Scenario`."""
    from edrm.config._schema import Scenario

    if not isinstance(data, dict):
        raise ConfigError(f"invalid scenario ({source}): a table of sections is required, got {type(data).__name__}")
    data = with_default_tags(data)
    try:
        scenario = Scenario.model_validate(data)
    except ValidationError as error:
        raise format_validation_error(error, data, source=source) from None
    from edrm.config._build import check_consistency

    check_consistency(scenario, source=source)
    return scenario
