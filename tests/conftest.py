"""Fixtures shared by the test modules."""

from __future__ import annotations

from pathlib import Path

import pytest

#: A 0.3 s paper scenario: every command runs on it in about a second.
SHORT_SCENARIO = 'name = "short"\n[simulation]\nduration = 0.3\n'


@pytest.fixture()
def short(tmp_path) -> Path:
    """A scenario file holding :data:`SHORT_SCENARIO`."""
    file = tmp_path / "short.toml"
    file.write_text(SHORT_SCENARIO)
    return file
