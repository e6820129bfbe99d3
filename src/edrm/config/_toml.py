"""Reading and writing scenarios as TOML."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

import tomli_w

from edrm.errors import ConfigError


def _drop_none(value: Any) -> Any:
    # TOML has no null: an unset optional value is simply left out.
    if isinstance(value, dict):
        return {k: _drop_none(v) for k, v in value.items() if v is not None}
    if isinstance(value, list):
        return [_drop_none(v) for v in value]
    return value


def scenario_to_toml(scenario) -> str:
    """TOML text of a :class:`~edrm.config.Scenario`."""
    data = _drop_none(scenario.model_dump(mode="json", by_alias=True))
    header = "# edrm scenario: every key is documented in the README's config reference.\n"
    return header + tomli_w.dumps(data)


def scenario_from_toml(text: str, *, source: str = "<string>"):
    """Parse and validate TOML text into a :class:`~edrm.config.Scenario`."""
    from edrm.config._errors import validate_scenario_data

    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise ConfigError(f"invalid scenario ({source}): not valid TOML: {error}") from None
    return validate_scenario_data(data, source=source)


def load_scenario(path: str | Path):
    """Read a scenario file.

    Parameters
    ----------
    path : str or pathlib.Path
        A TOML file; sections left out take the ``paper`` preset's values.

    Returns
    -------
    Scenario

    Raises
    ------
    ConfigError
        If the file is missing, is not TOML, or holds an unknown key, a wrong type or an
        out-of-range value (the message names the key, the value and what is allowed).
    """
    file = Path(path)
    if not file.is_file():
        raise ConfigError(f"scenario file: {str(file)!r} does not exist (or is not a file)")
    return scenario_from_toml(file.read_text(encoding="utf-8"), source=str(file))
