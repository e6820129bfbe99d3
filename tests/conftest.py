"""Fixtures shared by the test modules."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

#: A 0.3 s paper scenario: every command runs on it in about a second.
SHORT_SCENARIO = 'name = "short"\n[simulation]\nduration = 0.3\n'


@pytest.fixture()
def short(tmp_path) -> Path:
    """A scenario file holding :data:`SHORT_SCENARIO`."""
    file = tmp_path / "short.toml"
    file.write_text(SHORT_SCENARIO)
    return file


def edited_preset_toml(preset: str, changes: dict[str, Any]) -> str:
    """A preset's TOML with some dotted keys replaced, not validated: a user's edited file (maybe a bad one)."""
    import tomli_w

    import edrm

    data = edrm.scenarios.preset(preset).model_dump(mode="json", by_alias=True)
    for dotted, value in changes.items():
        *parents, last = dotted.split(".")
        target = data
        for key in parents:
            target = target.setdefault(key, {})
        target[last] = value
    return tomli_w.dumps(_drop_none(data))


def _drop_none(value: Any) -> Any:
    # TOML has no null: an unset key is left out, as Scenario.to_toml does
    if isinstance(value, dict):
        return {key: _drop_none(item) for key, item in value.items() if item is not None}
    return value
