"""How a variable of an interface table is written in documents: the start value and
bounds as modelDescription.xml writes them, and the model's equations (the interface
module's docstring). Read by pmlm_model.fmus.builder (docs/fmus.md) and pmlm_model.fmus.docs
(each FMU's documentation/index.html)."""

from __future__ import annotations

import inspect
from types import ModuleType

from .var import BOOLEAN, INTEGER, REAL, Var


def real_text(value: float) -> str:
    """A Real as modelDescription.xml writes it."""
    return f"{value:.16g}"


def start_text(v: Var) -> str:
    """The start value as modelDescription.xml writes it (pythonfmu's formatting)."""
    if v.start is None:
        return ""
    if v.type == REAL:
        return real_text(v.start)
    if v.type == BOOLEAN:
        return str(bool(v.start)).lower()
    if v.type == INTEGER:
        return str(int(v.start))
    return str(v.start)


def bound_text(v: Var, value: float | None) -> str:
    """A min or max attribute (empty if there is none)."""
    if value is None:
        return ""
    return real_text(value) if v.type == REAL else str(int(value))


def equations(module: ModuleType) -> str:
    """The interface module's docstring without its first line (the paper's equations)."""
    lines = inspect.cleandoc(module.__doc__ or "").splitlines()[1:]
    return "\n".join(lines).strip("\n")
