"""One FMU variable (``Var``) and the SI units the FMUs declare.

Pure standard library: this module is bundled into every FMU (under a private,
content-stamped package name) next to the core, and read by the builder, the
co-simulation catalog, the monolithic reference and the docs generator.
"""

from __future__ import annotations

from typing import NamedTuple

REAL = "Real"
INTEGER = "Integer"
BOOLEAN = "Boolean"
STRING = "String"

PARAMETER = "parameter"
INPUT = "input"
OUTPUT = "output"

#: FMI type name -> the Python type of its values.
PYTHON_TYPES: dict[str, type] = {REAL: float, INTEGER: int, BOOLEAN: bool, STRING: str}


class Var(NamedTuple):
    """One FMU variable: everything modelDescription.xml says about it.

    The order of the rows in a table is the order of the value references
    (0, 1, 2, ...) of the built FMU.
    """

    name: str
    type: str  #: REAL, INTEGER, BOOLEAN or STRING
    causality: str  #: PARAMETER, INPUT or OUTPUT
    start: object  #: default value (parameters, inputs); None for outputs
    unit: str | None  #: a key of UNIT_DEFINITIONS, or None
    description: str
    min: float | None = None
    max: float | None = None
    #: outputs: the inputs it depends on directly (direct feedthrough)
    depends: tuple[str, ...] = ()
    #: outputs: the knowns it depends on at initialisation (None: all parameters + depends)
    init_depends: tuple[str, ...] | None = None
    #: INTEGER parameters that are an FMI Enumeration: (type name, ((item, description),
    #: ...)); item i has the value i. The FMU reads and writes it as an Integer.
    enumeration: tuple[str, tuple[tuple[str, str], ...]] | None = None


def enum_items(var: Var) -> tuple[str, ...]:
    """The item names of an enumeration variable (value = index); () for other variables."""
    return () if var.enumeration is None else tuple(n for n, _ in var.enumeration[1])


def enum_value(var: Var, value: object) -> int | None:
    """The integer value of ``value`` for an enumeration variable: an item name (``"sine"``)
    or one of the integer values; None if it is neither."""
    items = enum_items(var)
    if isinstance(value, str) and value in items:
        return items.index(value)
    if isinstance(value, int) and not isinstance(value, bool) and 0 <= value < len(items):
        return value
    return None


#: Base units in the order of FMI 2.0's BaseUnit attributes.
BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")

#: Every unit an FMU variable may carry: name -> base-unit exponents.
UNIT_DEFINITIONS: dict[str, dict[str, int]] = {
    "1": {},
    "1/s": {"s": -1},
    "kg": {"kg": 1},
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N/A": {"kg": 1, "m": 1, "s": -2, "A": -1},
    "N.s/m": {"kg": 1, "s": -1},
    "Ohm": {"kg": 1, "m": 2, "s": -3, "A": -2},
    "rad/m": {"m": -1, "rad": 1},
    "rad/s": {"s": -1, "rad": 1},
    "s": {"s": 1},
    "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
    "V.s/m": {"kg": 1, "m": 1, "s": -2, "A": -1},
}


def names(table: tuple[Var, ...], causality: str) -> tuple[str, ...]:
    """The names of the variables of one causality, in table order."""
    return tuple(v.name for v in table if v.causality == causality)
