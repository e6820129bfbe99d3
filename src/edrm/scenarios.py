"""Preset scenarios.

``paper()`` is the seed paper's simulation (section 4) with the choices of docs/design.md section 4
for what the paper leaves open: nominal = 0.7 x true for m1, m2, B, R, Jm, Km, Kb; start at
rest on the path's first point with q2 > 0; 10 s at 1 kHz, zero-order hold, no voltage limit.
"""

from __future__ import annotations

from edrm.config import Scenario

PRESETS: tuple[str, ...] = ("paper",)


def paper() -> Scenario:
    """The paper's two-link arm tracking the circle (40) with 30 % parameter errors."""
    return Scenario(
        name="paper",
        description=(
            "Two-link planar arm driven by geared PMDC motors tracking the circle of eq. (40); "
            "nominal model 0.7 x true for m1, m2, B, R, Jm, Km, Kb; p = 1 uncertainty model."
        ),
    )


def preset(name: str) -> Scenario:
    """A preset by name.

    Raises
    ------
    ConfigError
        If there is no such preset (the message lists them).
    """
    from edrm.errors import ConfigError

    if name not in PRESETS:
        raise ConfigError(f"scenario: {name!r} is not a preset; presets: {', '.join(PRESETS)}")
    return {"paper": paper}[name]()
