"""Small helpers that turn bad parameters into :class:`~edrm.errors.ConfigError` early.

They are used in ``__post_init__`` of the frozen parameter objects so that a wrong value is
reported with its name at construction, not as a NaN deep inside a simulation.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from edrm.errors import ConfigError


def require_finite(name: str, value: Any) -> float:
    """Return ``value`` as float, or raise if it is not a finite real number."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name}: {value!r} is not a number; a finite real number is required") from None
    if not math.isfinite(number):
        raise ConfigError(f"{name}: {value!r} is not allowed; a finite real number is required")
    return number


def require_positive(name: str, value: Any) -> float:
    """Return ``value`` as float, or raise unless it is finite and > 0."""
    number = require_finite(name, value)
    if number <= 0.0:
        raise ConfigError(f"{name}: {value!r} is not allowed; it must be > 0")
    return number


def require_non_negative(name: str, value: Any) -> float:
    """Return ``value`` as float, or raise unless it is finite and >= 0."""
    number = require_finite(name, value)
    if number < 0.0:
        raise ConfigError(f"{name}: {value!r} is not allowed; it must be >= 0")
    return number


def as_vector(name: str, value: Any, length: int, *, positive: bool = False, non_negative: bool = False) -> np.ndarray:
    """Broadcast a scalar or sequence to a finite float vector of ``length`` entries.

    Raises
    ------
    ConfigError
        If the value has the wrong length, is not finite, or violates the sign requirement.
    """
    try:
        array = np.array(value, dtype=float) if not isinstance(value, np.ndarray) else value.astype(float)
    except (TypeError, ValueError):
        raise ConfigError(
            f"{name}: {value!r} is not allowed; a number or a list of {length} numbers is required"
        ) from None
    if array.ndim == 0:
        array = np.full(length, float(array))
    if array.shape != (length,):
        raise ConfigError(f"{name}: {value!r} has shape {array.shape}; a scalar or {length} values are required")
    if not np.all(np.isfinite(array)):
        raise ConfigError(f"{name}: {value!r} is not allowed; all entries must be finite")
    if positive and np.any(array <= 0.0):
        raise ConfigError(f"{name}: {value!r} is not allowed; all entries must be > 0")
    if non_negative and np.any(array < 0.0):
        raise ConfigError(f"{name}: {value!r} is not allowed; all entries must be >= 0")
    array.setflags(write=False)
    return array
