"""The value checks of the input files (scenarios, their ``[campaign]`` tables and
command-line overrides): each raises ScenarioError naming the source and the key."""

from __future__ import annotations

import math
from typing import Any

from .errors import ScenarioError


def number(src: str, key: str, value: Any, positive: bool = False) -> float:
    """A finite number (``positive``: > 0), as a float."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ScenarioError(src, key, "a finite number", value)
    if positive and not value > 0:
        raise ScenarioError(src, key, "a number > 0", value)
    return float(value)


def integer(src: str, key: str, value: Any, minimum: int) -> int:
    """An integer >= ``minimum`` (not a boolean)."""
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ScenarioError(src, key, f"an integer >= {minimum}", value)
    return value


def string(src: str, key: str, value: Any) -> str:
    if not isinstance(value, str):
        raise ScenarioError(src, key, "a string", value)
    return value


def table(src: str, key: str, value: Any) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise ScenarioError(src, key, "a table", value)
    return value


def only(src: str, prefix: str, data: dict[str, Any], allowed: tuple[str, ...]) -> None:
    """Every key of ``data`` is one of ``allowed``."""
    for k in data:
        if k not in allowed:
            where = f"{prefix}.{k}" if prefix else k
            raise ScenarioError(src, where, f"one of the keys {', '.join(allowed)} (unknown key)",
                                k, choices=allowed)
