"""Parameter checks shared by the global planners: each raises ConfigError naming the value."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from acodwa_env.errors import ConfigError


def require(ok: bool, message: str) -> None:
    """Raises ConfigError with ``message`` unless ``ok``."""
    if not ok:
        raise ConfigError(message)


def require_int(**values: Any) -> None:
    """Raises ConfigError unless every value is an integer > 0 (naming the first bad one)."""
    for name, v in values.items():
        require(
            bool(isinstance(v, (int, np.integer)) and not isinstance(v, bool) and v > 0),
            f"{name} must be an integer > 0, got {v!r}",
        )


def require_number(test: Callable[[float], bool], what: str, **values: Any) -> None:
    """Raises ConfigError unless every value is a finite real number passing ``test``."""
    for name, v in values.items():
        ok = isinstance(v, (int, float, np.number)) and math.isfinite(v) and test(float(v))
        require(ok, f"{name} must be a finite number {what}, got {v!r}")


def require_choice(**values: tuple[str, tuple[str, ...]]) -> None:
    """Raises ConfigError unless each ``(value, options)`` pair has its value in the options."""
    for name, (v, options) in values.items():
        require(v in options, f"unknown {name} {v!r}; choose one of {options}")
