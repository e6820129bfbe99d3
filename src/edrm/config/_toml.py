"""Reading and writing scenarios as TOML."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import TYPE_CHECKING, Any

import tomli_w

from edrm.errors import ConfigError

if TYPE_CHECKING:
    from edrm.config._schema import Scenario


def _drop_none(value: Any) -> Any:
    # TOML has no null: an unset optional value is simply left out.
    if isinstance(value, dict):
        return {k: _drop_none(v) for k, v in value.items() if v is not None}
    if isinstance(value, list):
        return [_drop_none(v) for v in value]
    return value


def scenario_to_toml(scenario: Scenario) -> str:
    """TOML text of a :class:`~edrm.config.Scenario`."""
    data = _drop_none(scenario.model_dump(mode="json", by_alias=True))
    header = "# edrm scenario: every key is documented in docs/config.md (the config reference).\n"
    return header + tomli_w.dumps(data)


def scenario_from_toml(
    text: str, *, source: str = "<string>", default_name: str | None = None, folder: str | Path | None = None
) -> Scenario:
    """Parse and validate TOML text into a :class:`~edrm.config.Scenario`.

    Parameters
    ----------
    text : str
        TOML.
    source : str
        Where the text came from, for messages.
    default_name : str, optional
        The scenario's ``name`` when the text has no ``name`` key (:func:`load_scenario` gives the
        file's stem); without it such a scenario is named like the preset, ``"paper"``.
    folder : str or pathlib.Path, optional
        Where a relative ``arm.urdf`` is read from (:func:`load_scenario` gives the file's folder);
        without it, the current directory. The scenario holds the absolute path.
    """
    from edrm.config._errors import validate_scenario_data

    if not isinstance(text, str):
        raise ConfigError(f"text: a str of TOML is required, got {type(text).__name__} (decode bytes first, as UTF-8)")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise ConfigError(f"invalid scenario ({source}): not valid TOML: {error}") from None
    if default_name is not None and "name" not in data:
        data["name"] = default_name
    arm = data.get("arm")
    if folder is not None and isinstance(arm, dict) and isinstance(arm.get("urdf"), str):
        urdf = Path(arm["urdf"]).expanduser()
        if not urdf.is_absolute():  # a URDF beside the scenario file, as a user keeps them together
            data["arm"] = {**arm, "urdf": str(Path(folder) / urdf)}
    return validate_scenario_data(data, source=source)


def _decode(raw: bytes, source: str) -> str:
    """The UTF-8 text of a scenario file (a leading byte-order mark is dropped, as editors on Windows write one)."""
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as error:
        # utf-8-sig reports offsets after a BOM it removed: count them from the file's first byte
        offset = error.start + (3 if raw.startswith(b"\xef\xbb\xbf") else 0)
        line = raw.count(b"\n", 0, offset) + 1
        raise ConfigError(
            f"scenario file: {source!r} is not UTF-8 text: byte {offset} (line {line}) is "
            f"0x{raw[offset]:02x}, which does not decode; a scenario is a TOML file saved as UTF-8"
        ) from None


def load_scenario(path: str | Path) -> Scenario:
    """Read a scenario file.

    Parameters
    ----------
    path : str or pathlib.Path
        A TOML file; sections left out take the ``paper`` preset's values.

    Returns
    -------
    Scenario
        Named by the file's ``name`` key, or else after the file (``my_robot.toml`` is ``"my_robot"``).
        A relative ``arm.urdf`` is read from the file's folder and held as an absolute path.

    Raises
    ------
    ConfigError
        If the file is missing or unreadable, is not UTF-8 text, is not TOML, or holds an unknown
        key, a wrong type or an out-of-range value (the message names the key, the value and what
        is allowed).
    """
    if not isinstance(path, (str, Path)):
        raise ConfigError(
            f"scenario file: {path!r} is not a path; a str or pathlib.Path naming a TOML file is required"
        )
    file = Path(path)
    if not str(path).strip():  # Path("") is the current folder
        raise ConfigError(f"scenario file: {str(path)!r} is not allowed; a path to a TOML file is required")
    if file.is_dir():
        raise ConfigError(f"scenario file: {str(file)!r} is not allowed: it is a folder; a TOML file is required")
    if not file.is_file():
        raise ConfigError(f"scenario file: {str(file)!r} does not exist (or is not a file)")
    try:
        raw = file.read_bytes()
    except OSError as error:
        raise ConfigError(f"scenario file: {str(file)!r} cannot be read: {error.strerror or error}") from None
    return scenario_from_toml(_decode(raw, str(file)), source=str(file), default_name=file.stem, folder=file.parent)
