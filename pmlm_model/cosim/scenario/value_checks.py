"""The value checks of the input files (scenarios, their ``[campaign]`` tables and
command-line overrides): each raises ScenarioError naming the source and the key."""

from __future__ import annotations

import math
import re
from typing import Any

from ..errors import ScenarioError


def number(src: str, key: str, value: Any, positive: bool = False) -> float:
    """A finite number (``positive``: > 0), as a float (an integer beyond the float range,
    ``1`` followed by 400 zeros, is not one)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not _finite(value):
        raise ScenarioError(src, key, "a finite number", value)
    if positive and not value > 0:
        raise ScenarioError(src, key, "a number > 0", value)
    return float(value)


def _finite(value: float) -> bool:
    try:
        return math.isfinite(value)
    except OverflowError:  # an int too large for a float
        return False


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


#: The longest instance name accepted.
MAX_NAME = 200
#: The longest scenario name accepted, in bytes of UTF-8: it becomes file and folder
#: names with suffixes (``-reference``, ``.<name>.pmlm-lock``, ``_closed_loop_ref.csv``)
#: on file systems that allow 255 bytes a name.
MAX_FILE_NAME = 100
_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
#: What a scenario name may be, as its error message says.
PLAIN_NAME = (f"a plain file name: 1 to {MAX_FILE_NAME} bytes (UTF-8) of printable characters, "
              "no '/', '\\' or '..', not starting with '.'")


def name_problem(s: str) -> str | None:
    """Why ``s`` cannot be a scenario name, or None. A name becomes one component of the
    paths pmlm writes (``results/<name>``, ``<name>.ssp``...), so it is a plain file name
    that cannot reach another folder; printable, as it reaches terminals and XML."""
    if not s.strip():
        return "it is empty"
    bad = next((c for c in s if not c.isprintable()), None)  # NUL, controls, line breaks
    if bad is not None:
        return f"a control character {bad!r} at position {s.index(bad)}"
    for part in ("/", "\\", ".."):
        if part in s:
            return f"it contains {part!r}"
    if s.startswith("."):
        return "it starts with '.'"
    if len(s.encode("utf-8", "surrogatepass")) > MAX_FILE_NAME:
        return f"it is {len(s.encode('utf-8', 'surrogatepass'))} bytes long"
    return None


def plain_name(src: str, key: str, value: Any) -> str:
    """A scenario name: a plain file-name component (name_problem), never a path."""
    s = string(src, key, value)
    why = name_problem(s)
    if why is not None:
        raise ScenarioError(src, key, f"{PLAIN_NAME} ({why})", s)
    return s


def text(src: str, key: str, value: Any) -> str:
    """A free text (a description): printable characters, line breaks and tabs (no
    control characters: they reach a terminal raw and make junit.xml unparsable)."""
    s = string(src, key, value)
    bad = next((c for c in s if not (c.isprintable() or c in "\n\t")), None)
    if bad is not None:
        raise ScenarioError(src, key, f"printable text (a control character {bad!r} at "
                            f"position {s.index(bad)})")
    return s


def identifier(src: str, key: str, value: Any) -> str:
    """An identifier-like instance name (letters, digits, _; not starting with a digit):
    it becomes ``INSTANCE.VARIABLE`` column names, CSV headers and FMI instance names."""
    s = string(src, key, value)
    if not (len(s) <= MAX_NAME and _IDENTIFIER.match(s)):
        raise ScenarioError(src, key, "an instance name of letters, digits and _ (not "
                            "starting with a digit)", s)
    return s
