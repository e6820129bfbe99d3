"""Turn pydantic's validation errors into one readable :class:`~edrm.errors.ConfigError`."""

from __future__ import annotations

from typing import Any

from pydantic import ValidationError

from edrm.errors import ConfigError

_MISSING = object()


def _clean_location(data: Any, location: tuple[Any, ...]) -> tuple[tuple[str, ...], Any]:
    """Drop pydantic's union-member labels from ``location``; return it with the offending value."""
    cleaned: list[str] = []
    current = data
    for part in location:
        if isinstance(current, dict) and part in current:
            cleaned.append(str(part))
            current = current[part]
        elif isinstance(current, list) and isinstance(part, int) and 0 <= part < len(current):
            cleaned.append(f"[{part}]")
            current = current[part]
        elif isinstance(current, dict) and isinstance(part, str):
            if part in (current.get("kind"), current.get("method")) or cleaned_is_union_label(part):
                continue  # a discriminator tag or union-member label, not a key
            cleaned.append(part)  # a missing key: name it
            current = _MISSING
        # else: a union-member label below a scalar value: not a key
    return tuple(cleaned), current


def cleaned_is_union_label(part: str) -> bool:
    """Pydantic labels union members by type (``float``, ``list[...]``) or by tag (``circle``)."""
    return any(char in part for char in "[]()'") or part in {"float", "int", "str", "bool", "list", "dict"}


def _join(location: tuple[str, ...]) -> str:
    text = ""
    for part in location:
        text += part if part.startswith("[") or not text else f".{part}"
    return text or "(top level)"


def format_validation_error(error: ValidationError, data: Any, *, source: str) -> ConfigError:
    """One :class:`ConfigError` listing every problem as ``key: value is not allowed: reason``."""
    grouped: dict[str, dict[str, Any]] = {}
    for item in error.errors(include_url=False):
        location, value = _clean_location(data, tuple(item["loc"]))
        key = _join(location)
        message = str(item["msg"]).removeprefix("Value error, ")
        if item["type"] == "union_tag_invalid":
            context = item.get("ctx", {})
            tag_key = str(context.get("discriminator", "kind")).strip("'")
            key = f"{key}.{tag_key}" if location else tag_key
            value = context.get("tag")
            message = f"allowed: {context.get('expected_tags', '')}"
        entry = grouped.setdefault(key, {"value": value, "messages": [], "types": []})
        if message not in entry["messages"]:
            entry["messages"].append(message)
            entry["types"].append(item["type"])
    lines = []
    for key, entry in grouped.items():
        messages = entry["messages"]
        # For a number-or-list field, a range error beats the "should be a list" alternative.
        specific = [m for m, t in zip(messages, entry["types"]) if not t.endswith("_type")]
        reason = "; ".join(specific) if specific else " or ".join(messages)
        value = entry["value"]
        if value is _MISSING or any(t == "missing" for t in entry["types"]):
            lines.append(f"{key}: a required key is missing")
        elif "unknown key" in reason:
            lines.append(f"{key}: {reason}")
        else:
            lines.append(f"{key}: {value!r} is not allowed: {reason}")
    return ConfigError(f"invalid scenario ({source}):\n  - " + "\n  - ".join(lines))


def validate_scenario_data(data: Any, *, source: str):  # -> Scenario
    """Validate a plain dict (from TOML or :meth:`Scenario.with_`) into a :class:`Scenario`."""
    from edrm.config._schema import Scenario

    if not isinstance(data, dict):
        raise ConfigError(f"invalid scenario ({source}): a table of sections is required, got {type(data).__name__}")
    try:
        scenario = Scenario.model_validate(data)
    except ValidationError as error:
        raise format_validation_error(error, data, source=source) from None
    from edrm.config._build import check_consistency

    check_consistency(scenario, source=source)
    return scenario
