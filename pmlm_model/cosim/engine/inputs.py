"""Input files: FMU inputs driven from a CSV table (``pmlm run SCENARIO --input FILE.csv``).

The convention is fmpy's (``fmpy.util.read_csv``, ``fmpy.simulation.Input``): a header
row, the first column the time (named ``time``), then one column per driven input,
named ``INSTANCE.INPUT`` (``plant.F_ext``); a scenario with a single FMU instance also
takes the bare input name, as fmpy does for one FMU. A header may carry a unit in
brackets (``plant.F_ext [N]``), as timeseries.csv writes it; it is checked against the
variable's unit. Times may repeat once: the second row of a pair is the value after a
jump at that time.

Before every doStep(t, h) each driven input is set to its value at t, as fmpy's
``simulateCS`` applies its input: a continuous Real input interpolated linearly
between the rows (at a repeated time, the value after the jump), a discrete Real,
Integer, Enumeration or Boolean input held at the value of the last row at or before t
(the variable's variability and type in the built modelDescription decide). Outside the
file's time range the first or last row is held (fmpy does the same); the run records
that in summary.json ("input": "held_before", "held_after") and ``pmlm run`` says so.

A file drives only inputs no connection drives: an input already fed by a connection is
refused (give the scenario ``[[connections]]`` without it), so one input never has two
sources. The driven inputs are recorded in timeseries.csv like every output, after the
outputs, each with the value it has from that time on.

Every problem of a file is a ScenarioError naming the file, the row (its line in the
file: 1 = the header) and the column: exit 2 before anything runs.
"""

from __future__ import annotations

import bisect
import csv
import ctypes
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import ScenarioError
from ..scenario.fmu_types import FMU_TYPES
from ..scenario.scenario_file import Scenario
from .plan import Plan


@dataclass(frozen=True)
class InputTable:
    """A parsed input file: the time column and the named value columns, as in the file."""

    path: str
    time: tuple[float, ...]
    columns: dict[str, tuple[float, ...]]  #: header name (unit removed) -> values
    units: dict[str, str]  #: header name -> the unit in brackets, if the header had one


def _number(path: str, row: int, column: str, text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ScenarioError(path, f"row {row}, column {column!r}", "a number",
                            text) from None
    if not math.isfinite(value):
        raise ScenarioError(path, f"row {row}, column {column!r}", "a finite number", text)
    return value


def read_input_csv(path: str | Path) -> InputTable:
    """Read and check an input file (ScenarioError naming file, row and column)."""
    src = str(path)
    try:
        with Path(path).open(newline="", encoding="utf-8-sig") as fh:
            reader = csv.reader(fh)  # (line number, cells), blank lines skipped
            numbered = [(reader.line_num, r) for r in reader if r and any(c.strip() for c in r)]
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(src, "--input", "a readable CSV file",
                            getattr(exc, "strerror", None) or str(exc)) from None
    except csv.Error as exc:
        raise ScenarioError(src, "--input", "a CSV file", str(exc)) from None
    rows = [r for _, r in numbered]
    line = [n for n, _ in numbered]
    if len(rows) < 2:
        raise ScenarioError(src, "row 1", "a header row (time, then INSTANCE.INPUT columns) "
                            "and at least one row of values")
    names, units = [], {}
    for j, head in enumerate(rows[0]):
        name, _, unit = head.strip().strip('"').partition(" [")
        name = name.strip()
        if not name:
            raise ScenarioError(src, f"row 1, column {j + 1}", "a column name", head)
        if name in names:
            raise ScenarioError(src, f"row 1, column {name!r}", "each column once",
                                f"{name!r} twice")
        names.append(name)
        if unit:
            units[name] = unit.rstrip("]").strip()
    if names[0] != "time":
        raise ScenarioError(src, "row 1, column 1", "the time column, named 'time'", names[0])
    if len(names) < 2:
        raise ScenarioError(src, "row 1", "at least one input column after 'time'")
    if units.get("time", "s") != "s":
        raise ScenarioError(src, "row 1, column 'time'", "the time in s", units["time"])
    values: list[list[float]] = [[] for _ in names]
    for i, r in enumerate(rows[1:], start=1):
        if len(r) != len(names):
            raise ScenarioError(src, f"row {line[i]}", f"{len(names)} values (as the header)",
                                f"{len(r)}")
        for j, text in enumerate(r):
            values[j].append(_number(src, line[i], names[j], text.strip()))
    time = values[0]
    for i in range(1, len(time)):
        if time[i] < time[i - 1]:
            raise ScenarioError(src, f"row {line[i + 1]}, column 'time'",
                                f"times that do not decrease (row {line[i]} has "
                                f"{time[i - 1]!r})", time[i])
        if i >= 2 and time[i] == time[i - 1] == time[i - 2]:
            raise ScenarioError(src, f"row {line[i + 1]}, column 'time'",
                                "a time at most twice (a jump: the value before, then after)",
                                time[i])
    return InputTable(src, tuple(time), {n: tuple(v) for n, v in zip(names[1:], values[1:])},
                      {n: u for n, u in units.items() if n != "time"})


@dataclass(frozen=True)
class InputSignal:
    """One input column bound to an FMU input."""

    instance: str
    variable: str
    column: str  #: the name in the file
    values: tuple[float, ...]


@dataclass(frozen=True)
class InputFile:
    """An input table checked against a scenario: which FMU input each column drives."""

    path: str
    time: tuple[float, ...]
    signals: tuple[InputSignal, ...]

    @property
    def names(self) -> list[str]:
        """``instance.variable`` of each signal (its column in timeseries.csv)."""
        return [f"{s.instance}.{s.variable}" for s in self.signals]

    def coverage(self, start: float, stop: float) -> dict[str, object]:
        """What summary.json's "input" says: the file, the columns, its time range and
        the parts of [start, stop] where a first or last row is held."""
        t0, t1 = self.time[0], self.time[-1]
        return {"file": self.path, "columns": self.names, "time_range": [t0, t1],
                "held_before": [start, t0] if t0 > start else None,
                "held_after": [t1, stop] if t1 < stop else None}


def bind_inputs(table: InputTable, sc: Scenario) -> InputFile:
    """The columns of ``table`` as inputs of ``sc`` (ScenarioError: unknown column with
    "did you mean", an input a connection already drives, a unit that differs)."""
    src = table.path
    if sc.checks.max_dy is not None:
        raise ScenarioError(src, "--input", "a scenario without a max_dy check (the monolithic "
                            "reference it compares with does not see the input file)", sc.name)
    choices = {f"{n}.{v}": (n, v) for n, f in sc.fmus.items()
               for v in FMU_TYPES[f.type].inputs}
    if len(sc.fmus) == 1:  # one FMU: fmpy's bare names
        (only,) = sc.fmus
        choices.update({v: (only, v) for v in FMU_TYPES[sc.fmus[only].type].inputs})
    driven = {(c.dst, c.dst_var): c for c in sc.connections}
    signals, seen = [], set()
    for name, values in table.columns.items():
        if name not in choices:
            raise ScenarioError(src, f"row 1, column {name!r}",
                                f"an input of {sc.name} as INSTANCE.INPUT "
                                f"({', '.join(k for k in choices if '.' in k) or 'none'})",
                                name, choices=choices)
        inst, var = choices[name]
        if (inst, var) in driven:
            c = driven[(inst, var)]
            raise ScenarioError(src, f"row 1, column {name!r}",
                                "an input no connection drives (give the scenario "
                                "[[connections]] without it)",
                                f"{inst}.{var}, driven by {c.src}.{c.src_var}")
        if (inst, var) in seen:
            raise ScenarioError(src, f"row 1, column {name!r}", "each input once",
                                f"{inst}.{var} twice")
        seen.add((inst, var))
        want = _input_unit(sc.fmus[inst].type, var)
        got = table.units.get(name)
        if got is not None and want is not None and got != want:
            raise ScenarioError(src, f"row 1, column {name!r}", f"the unit [{want}]",
                                f"[{got}]")
        signals.append(InputSignal(inst, var, name, values))
    return InputFile(src, table.time, tuple(signals))


def _input_unit(type_name: str, var: str) -> str:
    from ...interfaces import variables

    return next((v.unit or "1" for v in variables(type_name) if v.name == var), "1")


def value_at(time: tuple[float, ...], values: tuple[float, ...], t: float,
             held: bool) -> float:
    """fmpy's Input.interpolate at a communication point (after_event): the first or
    last value outside the table; at a repeated time, the value after the jump; else
    linear (``held`` False) or the last row at or before t (``held`` True)."""
    i = bisect.bisect_right(time, t)  # rows 0..i-1 are at or before t
    if i == 0:
        return values[0]
    if i == len(time):
        return values[-1]
    if held or time[i - 1] == t:
        return values[i - 1]
    t0, t1 = time[i - 1], time[i]
    w = (t - t0) / (t1 - t0)
    return values[i - 1] + w * (values[i] - values[i - 1])


class Feeder:
    """The inputs of a file bound to a plan: sets them before every doStep of their
    instance (by wrapping the port's step call) and, for the recorder, writes the
    values of time t into ``record_buf``."""

    def __init__(self, inputs: InputFile, plan: Plan) -> None:
        self.inputs = inputs
        self.names = inputs.names
        self.units: dict[str, str] = {}
        self.record_buf = np.zeros(len(inputs.signals))
        self._held: list[bool] = []
        by_port: dict[str, list[int]] = {}
        for k, s in enumerate(inputs.signals):
            port = plan.port(s.instance)
            var = port.instance.vars[s.variable]
            self._held.append(not (var.type == "Real" and var.variability == "continuous"))
            self.units[self.names[k]] = port.instance.unit(s.variable)
            by_port.setdefault(s.instance, []).append(k)
        self._setters: list[Callable[[float], int]] = []
        for name, ks in by_port.items():
            port = plan.port(name)
            setter = self._setter(port, ks)
            self._setters.append(setter)
            port.do_step = _fed(setter, port.do_step, port.instance.raise_on_error)

    def _setter(self, port, ks: list[int]) -> Callable[[float], None]:
        """A function of t that sets the inputs ``ks`` of ``port`` (checks the status)."""
        time, sigs, held = self.inputs.time, self.inputs.signals, self._held
        instance = port.instance
        real = [k for k in ks if instance.vars[sigs[k].variable].type == "Real"]
        other = [k for k in ks if k not in real]
        vr = (ctypes.c_uint * len(real))(*(instance.vr(sigs[k].variable) for k in real))
        buf = (ctypes.c_double * len(real))()
        n = len(real)

        def set_inputs(t: float) -> None:
            for j, k in enumerate(real):
                buf[j] = value_at(time, sigs[k].values, t, held[k])
            if n and (status := instance.set_real(vr, n, buf)) > 1:
                instance.raise_on_error("fmi2SetReal", status, t)
            for k in other:
                instance.set_value(sigs[k].variable, value_at(time, sigs[k].values, t, True), t)

        return set_inputs

    def apply(self, t: float) -> None:
        """Set every driven input to its value at t (the start, before the first step)."""
        for setter in self._setters:
            setter(t)

    def record(self, t: float) -> None:
        """The values of time t into ``record_buf`` (the recorder copies them)."""
        time, sigs, held = self.inputs.time, self.inputs.signals, self._held
        for k, s in enumerate(sigs):
            self.record_buf[k] = value_at(time, s.values, t, held[k])


def _fed(setter: Callable[[float], None], do_step: Callable[[float, float, int], int],
         check: Callable[[str, int, float], None]) -> Callable[[float, float, int], int]:
    """``do_step`` preceded by the inputs of time t."""

    def step(t: float, h: float, no_prior: int) -> int:
        setter(t)
        return do_step(t, h, no_prior)

    return step


__all__ = ["Feeder", "InputFile", "InputTable", "bind_inputs", "read_input_csv", "value_at"]
