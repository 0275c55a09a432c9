"""Scenario files (TOML): schema, loading and validation.

A scenario file has these tables (only ``[experiment]`` stop/step and ``[fmus]`` are
required)::

    [scenario]      name, description, paper_says, known_issue   (strings)
    [experiment]    start, stop, step,
                    algorithm (a name of pmlm_model.cosim.algorithms.registry: "gauss-seidel",
                    "jacobi", "adaptive", "implicit", "implicit2", "model-exchange"),
                    output_interval (s, recording decimation; adaptive: the output grid)
                    adaptive/implicit/implicit2: tolerance (relative), abs_tolerance (absolute),
                    min_step, max_step (s); ``step`` is then the first step tried
                    model-exchange: model_exchange_fmi = "3.0" (default) | "2.0", the FMI
                    version of the Model Exchange FMUs it runs
                    fmus = "python" (default) | "native": the kind of FMUs run
                    (pmlm_model.fmus.kinds; ``--fmus`` overrides it)
    [fmus.NAME]     type = "PMLMPlant" | "RobustBoundedController" | "Trajectory" | "Disturbance"
                    parameters = { Kp = 120.0, ... }   (the FMUs' parameter names)
    [[connections]] from = "plant.y", to = "controller.y"
                    (optional; default: the standard closed loop)
    [checks]        y_bounds = [-0.101, 0.101]  (y must stay strictly inside)
                    maxe, rmse, settling_time   (upper limits, m / m / s)
                    ultimate_error, error_after_settling  (upper limits, m: max |e| over
                             the final window, after the settling time)
                    final_window  (s, the final window's length; default the last 20 %)
                    max_dy  (m: max |y - y_ref| against the monolithic reference,
                             which the run then also solves)
                    signal = "plant.y", trajectory = "trajectory.y_ref",
                    voltage = "controller.v"  (``reference`` is the old name of trajectory)
    [reference]     method, rtol, atol, dt_out  (the monolithic reference, ``pmlm reference``)
    [plots]         figures = ["position", "error", "voltage", "signals"]  (the PNGs of
                    ``pmlm run``), signals = ["controller.rho", ...]  (outputs drawn in
                    signals.png), versus = "OTHER"  (a scenario run beside this one and
                    overlaid in its figures, as ``pmlm run --versus OTHER``),
                    guarantee = true  (the guarantee's bound in error.png where informative)
    [campaign]      Monte Carlo campaign (``pmlm campaign``): parsed and validated by
                    pmlm_model.campaign, ignored by ``pmlm run``

Every error is a ScenarioError naming the file, the key and what was expected. The
full schema is in docs/design.md, section "Scenario schema".
"""

from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from ...fmus.kinds import DEFAULT_KIND, FMU_KINDS
from .fmu_types import (
    CONTROLLER,
    DISTURBANCE,
    FMU_TYPES,
    PLANT,
    STANDARD_LOOP,
    TRAJECTORY,
)

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from ..errors import ScenarioError, did_you_mean
from .bounded_read import read_toml
from .load_checks import (
    COMMAND_LINE,
    bound_warnings,
    check_combinations,
    check_instance,
    model_parameters,
)
from .memory_budget import DEFAULT_MAX_MEMORY, check_run
from .value_checks import identifier, integer, number, only, plain_name, string, table, text


@dataclass(frozen=True)
class FmuInstance:
    """One FMU instance of a scenario: its name, type and parameter values."""

    name: str
    type: str
    parameters: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Connection:
    """Output ``src.src_var`` drives input ``dst.dst_var``."""

    src: str
    src_var: str
    dst: str
    dst_var: str

    def __str__(self) -> str:
        return f"{self.src}.{self.src_var} -> {self.dst}.{self.dst_var}"


#: The algorithm of a scenario that names none (a name of algorithms.ALGORITHMS).
DEFAULT_ALGORITHM = "gauss-seidel"
#: The output grid of a scenario without ``output_interval`` (s): variable steps record
#: on it, fixed steps about every this long (every step when the step is longer).
DEFAULT_OUTPUT_INTERVAL = 1e-3



@dataclass(frozen=True)
class Experiment:
    """Start, stop, communication step, algorithm and output interval (s)."""

    start: float = 0.0
    stop: float = 1.0
    step: float = 1e-4
    algorithm: str = DEFAULT_ALGORITHM
    output_interval: float | None = None
    tolerance: float = 1e-4
    abs_tolerance: float = 1e-6
    min_step: float = 1e-9
    max_step: float = 1e-3
    #: limit on the macro steps (fixed step: known up front; variable: counted)
    max_steps: int = 10_000_000
    #: memory budget (GiB) of the recording (memory_budget.py)
    max_memory: float = DEFAULT_MAX_MEMORY
    #: the FMI version of the Model Exchange FMUs of the model-exchange algorithm
    model_exchange_fmi: str = "3.0"
    #: the kind of FMUs run (fmus.kinds.FMU_KINDS); not in the repr, so a campaign's
    #: scenario digest is the same for both kinds (its FMUs' SHA-256 tells them apart)
    fmus: str = field(default=DEFAULT_KIND, repr=False)

    @property
    def decimation(self) -> int:
        """Under a fixed step: record every n-th macro step (n >= 1)."""
        if self.output_interval is None:
            return (max(1, int(round(DEFAULT_OUTPUT_INTERVAL / self.step)))
                    if self.step < DEFAULT_OUTPUT_INTERVAL else 1)
        ratio = self.output_interval / self.step
        return max(1, int(round(ratio))) if ratio < 2**62 else 2**62

    def sample_interval(self, variable_step: bool) -> float:
        """Seconds between recorded samples: the output grid of a variable-step
        algorithm, ``decimation`` steps of a fixed-step one."""
        if variable_step:
            return self.output_interval or DEFAULT_OUTPUT_INTERVAL
        return self.step * self.decimation

    def check_size(self, src: str, variable_step: bool | None, columns: int = 2,
                   instances: int = 0) -> None:
        """Refuse a run whose number of steps or recording (samples x ``columns``, time
        included) and ``instances`` is not reasonable under a fixed- or variable-step
        algorithm (None: only what holds for both)."""
        span = self.stop - self.start
        steps = span / self.step
        if not (math.isfinite(span) and math.isfinite(steps)) or (
                variable_step is False and steps > self.max_steps):
            raise ScenarioError(src, "experiment.step",
                                f"at most {self.max_steps} steps from start to stop (raise the "
                                "limit with --max-steps)", f"{steps:.3g} steps")
        if variable_step is None:
            return
        samples = span / self.sample_interval(variable_step)
        check_run(src, "experiment.output_interval", samples, columns, self.max_memory,
                  instances)

    @property
    def n_steps(self) -> int:
        """Number of macro steps from start to stop (the last one may be shorter)."""
        return max(1, math.ceil((self.stop - self.start) / self.step - 1e-9))


@dataclass(frozen=True)
class Checks:
    """Requirements on the run: bounds on ``signal`` and upper limits on metrics."""

    y_bounds: tuple[float, float] | None = None
    maxe: float | None = None
    rmse: float | None = None
    settling_time: float | None = None
    max_dy: float | None = None  #: limit on max |y - y_reference| (m); runs the reference
    signal: str = ""  #: the bounded output (``instance.variable``), "" if none
    trajectory: str = ""  #: the output ``signal`` tracks (y_ref), "" if none
    voltage: str = ""  #: the control output, "" if none
    #: limits on the paper's claims (m): max |e| over the final window, after settling
    ultimate_error: float | None = None
    error_after_settling: float | None = None
    final_window: float | None = None  #: length of the final window (s); default last 20 %


@dataclass(frozen=True)
class ReferenceOptions:
    """Options of the monolithic reference (scipy solve_ivp)."""

    method: str = "Radau"
    rtol: float = 1e-8
    atol: float = 1e-10
    dt_out: float | None = None


#: The figures ``pmlm run`` can draw, as ``[plots] figures`` names them.
PLOT_FIGURES = ("position", "error", "voltage", "signals")


@dataclass(frozen=True)
class Plots:
    """[plots]: the figures ``pmlm run`` draws and what goes into them."""

    figures: tuple[str, ...] = ("position", "error", "voltage")
    signals: tuple[str, ...] = ()  #: outputs (``instance.variable``) drawn in signals.png
    versus: str = ""  #: a scenario (name or path) run beside this one, overlaid; "" none
    guarantee: bool = True  #: the guarantee's bound in error.png where it is informative


@dataclass(frozen=True)
class Scenario:
    """A validated scenario."""

    name: str
    source: str
    description: str
    fmus: dict[str, FmuInstance]
    connections: tuple[Connection, ...]
    experiment: Experiment
    checks: Checks
    reference: ReferenceOptions = field(default_factory=ReferenceOptions)
    paper_says: str = ""
    known_issue: str = ""
    plots: Plots = field(default_factory=Plots)

    @property
    def columns(self) -> int:
        """Values a run records per sample: time and every output of every instance."""
        return 1 + sum(len(FMU_TYPES[f.type].outputs) for f in self.fmus.values())

    def instance_of(self, type_name: str) -> str | None:
        """Name of the only instance of ``type_name`` (None if there is not exactly one)."""
        names = [n for n, f in self.fmus.items() if f.type == type_name]
        return names[0] if len(names) == 1 else None

    def with_overrides(
        self,
        sets: list[str] | None = None,
        step: float | None = None,
        stop: float | None = None,
        algorithm: str | None = None,
        max_steps: int | None = None,
        max_memory: float | None = None,
        fmus: str | None = None,
    ) -> Scenario:
        """A copy with command-line overrides applied (validated like the file)."""
        src = COMMAND_LINE
        exp = self.experiment
        if fmus is not None:
            exp = replace(exp, fmus=fmu_kind(src, "--fmus", fmus))
        if max_steps is not None:
            exp = replace(exp, max_steps=integer(src, "--max-steps", max_steps, 1))
        if max_memory is not None:
            exp = replace(exp, max_memory=number(src, "--max-memory", max_memory, positive=True))
        if step is not None:
            exp = replace(exp, step=number(src, "--step", step, positive=True))
        if stop is not None:
            exp = replace(exp, stop=number(src, "--stop", stop))
        if algorithm is not None:  # a name the registry knows: algorithms.check_experiment
            exp = replace(exp, algorithm=string(src, "--algorithm", algorithm))
        if not exp.stop > exp.start:
            raise ScenarioError(src, "--stop", f"a stop time > start = {exp.start}", exp.stop)
        exp.check_size(src, None)
        fmus = dict(self.fmus)
        for item in sets or ():
            key, sep, text = item.partition("=")
            inst, dot, pname = key.strip().partition(".")
            if not sep or not dot or not pname:
                raise ScenarioError(src, f"--set {item}", "INSTANCE.PARAMETER=VALUE")
            if inst not in fmus:
                raise ScenarioError(src, f"--set {key}", f"an FMU instance ({', '.join(fmus)})",
                                    inst, choices=fmus)
            value = _parse_value(text.strip())
            f = fmus[inst]
            checked = _param(src, f"--set {key}", f.type, pname.strip(), value)
            fmus[inst] = replace(f, parameters={**f.parameters, pname.strip(): checked})
            check_instance(src, f"--set {inst}", fmus[inst])  # names the field at fault
        given = {tuple(k.strip() for k in item.partition("=")[0].partition(".")[::2])
                 for item in sets or ()}

        def where(inst: str, names: tuple[str, ...]) -> tuple[str, str]:
            n = next((n for n in names if (inst, n) in given), None)
            if n is not None:
                return COMMAND_LINE, f"--set {inst}.{n}"
            return _where_in_file(self.source, fmus)(inst, names)

        check_combinations(fmus, self.connections, exp.start, exp.stop, where)
        return replace(self, experiment=exp, fmus=fmus)

    def warnings(self) -> list[str]:
        """Legal but likely slips, one line each (the controller's bounds differing from
        ``checks.y_bounds``)."""
        return bound_warnings(self.fmus, self.connections, self.checks.y_bounds,
                              self.checks.signal)


def _parse_value(text: str) -> Any:
    """A --set value: a TOML value (number, true/false, "string"), else a bare string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except ValueError:  # TOMLDecodeError, or an integer of more than 4300 digits
        return text


#: The values an FMI 2.0 Integer (fmi2Integer, a C int) can hold: a larger one reaches
#: the FMU truncated (ctypes keeps the low 32 bits).
INT32_RANGE = (-(2**31), 2**31 - 1)


def _integer_range(type_name: str, pname: str) -> tuple[int, int]:
    """The values an Integer parameter may take: its declared min/max (the interface
    table, which modelDescription.xml carries) within INT32_RANGE."""
    from ...interfaces import variables

    var = next(v for v in variables(type_name) if v.name == pname)
    lo = INT32_RANGE[0] if var.min is None else max(INT32_RANGE[0], math.ceil(var.min))
    hi = INT32_RANGE[1] if var.max is None else min(INT32_RANGE[1], math.floor(var.max))
    return lo, hi


def _enum_items(type_name: str, pname: str) -> tuple[str, ...]:
    """The item names of an Enumeration parameter (the trajectory's kind, the pulse shape)."""
    from ...interfaces import enum_items, variables

    return next((enum_items(v) for v in variables(type_name) if v.name == pname), ())


def _param(src: str, key: str, type_name: str, pname: str, value: Any) -> Any:
    """Check one FMU parameter value against its type; returns the value for the FMU."""
    ptypes = FMU_TYPES[type_name].parameters
    if pname not in ptypes:
        raise ScenarioError(
            src, key, f"a parameter of {type_name} ({', '.join(ptypes)})", pname, choices=ptypes
        )
    want = ptypes[pname]
    if want is bool:
        if not isinstance(value, bool):
            raise ScenarioError(src, key, "a boolean (true/false)", value)
        return value
    if want is int:
        items = _enum_items(type_name, pname)
        if items:  # an FMI Enumeration: an item name or its integer value
            from ...interfaces import enum_value, variables

            var = next(v for v in variables(type_name) if v.name == pname)
            value_number = enum_value(var, value)
            if value_number is None:
                raise ScenarioError(src, key, "one of " + ", ".join(
                    f'"{n}" ({i})' for i, n in enumerate(items)), value, choices=items)
            return value_number
        lo, hi = _integer_range(type_name, pname)
        if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
            raise ScenarioError(src, key, f"an integer from {lo} to {hi}", value)
        return value
    if want is str:  # the disturbance's start times: "7, 9, 11" or [7, 9, 11]
        if isinstance(value, list) and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in value
        ):
            return ", ".join(repr(float(v)) for v in value)
        if isinstance(value, str):
            from ...core.disturbance import parse_times
            from ...core.errors import ParameterError

            try:
                parse_times(value)
            except ParameterError as exc:
                raise ScenarioError(src, key, "numbers separated by commas", value) from exc
            return value
        raise ScenarioError(src, key, "a list of times or a string like \"7, 9, 11\"", value)
    return number(src, key, value)


def _endpoint(
    src: str, key: str, text: Any, fmus: dict[str, FmuInstance], kind: str
) -> tuple[str, str]:
    s = string(src, key, text)
    inst, dot, var = s.partition(".")
    if not dot or inst not in fmus:
        raise ScenarioError(src, key, f"INSTANCE.VARIABLE, INSTANCE one of {', '.join(fmus)}", s,
                            choices=[f"{n}.{var}" for n in fmus] if dot else fmus)
    ft = FMU_TYPES[fmus[inst].type]
    names = ft.outputs if kind == "output" else ft.inputs
    if var not in names:
        raise ScenarioError(src, key, f"an {kind} of {ft.name} ({', '.join(names) or 'none'})", var,
                            choices=names)
    return inst, var


def standard_connections(fmus: dict[str, FmuInstance]) -> tuple[Connection, ...]:
    """The standard closed loop between the (single) instances of each type present."""
    by_type: dict[str, list[str]] = {}
    for n, f in fmus.items():
        by_type.setdefault(f.type, []).append(n)
    out = []
    for st, so, dt, di in STANDARD_LOOP:
        if len(by_type.get(st, [])) == 1 and len(by_type.get(dt, [])) == 1:
            out.append(Connection(by_type[st][0], so, by_type[dt][0], di))
    return tuple(out)


def _parse_meta(src: str, data: dict[str, Any]) -> dict[str, str]:
    """[scenario]: name, description, paper_says, known_issue (strings)."""
    meta = table(src, "scenario", data.get("scenario", {}))
    only(src, "scenario", meta, ("name", "description", "paper_says", "known_issue"))
    for k, v in meta.items():
        (plain_name if k == "name" else text)(src, f"scenario.{k}", v)
    return meta


def fmu_kind(src: str, key: str, value: Any) -> str:
    """A kind of FMUs (fmus.kinds.FMU_KINDS), else ScenarioError naming ``key``."""
    kind = string(src, key, value)
    if kind not in FMU_KINDS:
        raise ScenarioError(src, key, " or ".join(f'"{k}"' for k in FMU_KINDS), kind,
                            choices=FMU_KINDS)
    return kind


def _parse_experiment(src: str, data: dict[str, Any]) -> Experiment:
    """[experiment]: start, stop, step, algorithm, output_interval, step control."""
    if "experiment" not in data:
        raise ScenarioError(src, "experiment", "an [experiment] table with stop and step")
    ex = table(src, "experiment", data["experiment"])
    only(src, "experiment", ex, ("start", "stop", "step", "algorithm", "output_interval",
                                  "tolerance", "abs_tolerance", "min_step", "max_step",
                                  "max_steps", "max_memory", "model_exchange_fmi", "fmus"))
    for k in ("stop", "step"):
        if k not in ex:
            raise ScenarioError(src, f"experiment.{k}", "a number (required)")
    start = number(src, "experiment.start", ex.get("start", 0.0))
    stop = number(src, "experiment.stop", ex["stop"])
    step = number(src, "experiment.step", ex["step"], positive=True)
    if not stop > start:
        raise ScenarioError(src, "experiment.stop", f"a stop time > start = {start}", stop)
    # the name is checked against the registry where it is read (algorithms.check_experiment)
    algorithm = string(src, "experiment.algorithm", ex.get("algorithm", DEFAULT_ALGORITHM))
    out_iv = None
    if "output_interval" in ex:
        out_iv = number(src, "experiment.output_interval", ex["output_interval"], positive=True)
    control = {k: number(src, f"experiment.{k}", ex[k], positive=True)
               for k in ("tolerance", "abs_tolerance", "min_step", "max_step") if k in ex}
    if "max_steps" in ex:
        control["max_steps"] = integer(src, "experiment.max_steps", ex["max_steps"], 1)
    if "max_memory" in ex:
        control["max_memory"] = number(src, "experiment.max_memory", ex["max_memory"],
                                       positive=True)
    if "model_exchange_fmi" in ex:
        fmi = string(src, "experiment.model_exchange_fmi", ex["model_exchange_fmi"])
        if fmi not in ("2.0", "3.0"):
            raise ScenarioError(src, "experiment.model_exchange_fmi", '"2.0" or "3.0"', fmi)
        control["model_exchange_fmi"] = fmi
    if "fmus" in ex:
        control["fmus"] = fmu_kind(src, "experiment.fmus", ex["fmus"])
    experiment = Experiment(start, stop, step, algorithm, out_iv, **control)
    if not experiment.min_step <= experiment.max_step:
        raise ScenarioError(src, "experiment.min_step",
                            f"min_step <= max_step = {experiment.max_step}", experiment.min_step)
    experiment.check_size(src, None)
    return experiment


def _parse_fmus(src: str, data: dict[str, Any]) -> dict[str, FmuInstance]:
    """[fmus.NAME]: type and parameters of each FMU instance."""
    if "fmus" not in data:
        raise ScenarioError(src, "fmus", "a [fmus.NAME] table per FMU instance")
    fmus: dict[str, FmuInstance] = {}
    for iname, spec in table(src, "fmus", data["fmus"]).items():
        key = f"fmus.{identifier(src, 'fmus', iname)}"
        spec = table(src, key, spec)
        only(src, key, spec, ("type", "parameters"))
        tname = string(src, f"{key}.type", spec.get("type"))
        if tname not in FMU_TYPES:
            raise ScenarioError(src, f"{key}.type", f"an FMU type ({', '.join(FMU_TYPES)})", tname,
                                choices=FMU_TYPES)
        params = table(src, f"{key}.parameters", spec.get("parameters", {}))
        checked = {p: _param(src, f"{key}.parameters.{p}", tname, p, v) for p, v in params.items()}
        fmus[iname] = FmuInstance(iname, tname, checked)
        check_instance(src, f"{key}.parameters", fmus[iname])
    if not fmus:
        raise ScenarioError(src, "fmus", "at least one FMU instance")
    return fmus


def _parse_connections(src: str, data: dict[str, Any],
                       fmus: dict[str, FmuInstance]) -> tuple[Connection, ...]:
    """[[connections]]: from = "INSTANCE.OUTPUT", to = "INSTANCE.INPUT" (default: the
    standard closed loop); one source per input."""
    if "connections" in data:
        conns = []
        raw = data["connections"]
        if not isinstance(raw, list):
            raise ScenarioError(src, "connections", "an array of tables {from, to}", raw)
        for i, c in enumerate(raw):
            key = f"connections[{i}]"
            c = table(src, key, c)
            only(src, key, c, ("from", "to"))
            s, so = _endpoint(src, f"{key}.from", c.get("from"), fmus, "output")
            d, di = _endpoint(src, f"{key}.to", c.get("to"), fmus, "input")
            conns.append(Connection(s, so, d, di))
        connections = tuple(conns)
    else:
        connections = standard_connections(fmus)
    seen: dict[tuple[str, str], Connection] = {}
    for c in connections:
        if (c.dst, c.dst_var) in seen:
            raise ScenarioError(src, "connections", f"one source per input ({c.dst}.{c.dst_var})")
        seen[(c.dst, c.dst_var)] = c
    return connections


#: The signals [checks] reads: key -> (instance type, output) of its default.
CHECK_SIGNALS: dict[str, tuple[str, str]] = {
    "signal": (PLANT, "y"),
    "trajectory": (TRAJECTORY, "y_ref"),
    "voltage": (CONTROLLER, "v"),
}
#: Old names of [checks] keys, still accepted: old -> new.
OLD_CHECK_KEYS = {"reference": "trajectory"}


#: [checks] keys of the paper's claims (metrics.py): two limits (m) and a window (s)
CLAIM_KEYS = ("ultimate_error", "error_after_settling", "final_window")


def _parse_checks(src: str, data: dict[str, Any], fmus: dict[str, FmuInstance]) -> Checks:
    """[checks]: y_bounds, maxe, rmse, settling_time, max_dy and the signals they read
    (``signal``, ``trajectory``, ``voltage``; ``reference`` is the old name of
    ``trajectory``). A signal not given defaults to the output of the first instance of
    its type, or to none ("") when there is no such instance."""
    ch = dict(table(src, "checks", data.get("checks", {})))
    only(src, "checks", ch, ("y_bounds", "maxe", "rmse", "settling_time", "max_dy",
                             *CHECK_SIGNALS, *OLD_CHECK_KEYS, *CLAIM_KEYS))
    for old, new in OLD_CHECK_KEYS.items():
        if old in ch:
            if new in ch:
                raise ScenarioError(src, f"checks.{old}", f"either {new} or its old name {old}")
            ch[new] = ch.pop(old)
    bounds = None
    if "y_bounds" in ch:
        b = ch["y_bounds"]
        if not (isinstance(b, list) and len(b) == 2):
            raise ScenarioError(src, "checks.y_bounds", "[y_min, y_max] (m)", b)
        lo = number(src, "checks.y_bounds[0]", b[0])
        hi = number(src, "checks.y_bounds[1]", b[1])
        if not lo < hi:
            raise ScenarioError(src, "checks.y_bounds", "y_min < y_max", b)
        bounds = (lo, hi)
    limits = {k: number(src, f"checks.{k}", ch[k], positive=True)
              for k in ("maxe", "rmse", "settling_time", "max_dy", *CLAIM_KEYS) if k in ch}
    signals = {}
    for k, (type_name, var) in CHECK_SIGNALS.items():
        if k in ch:
            inst, var = _endpoint(src, f"checks.{k}", ch[k], fmus, "output")
            signals[k] = f"{inst}.{var}"
        else:
            inst = next((n for n, f in fmus.items() if f.type == type_name), None)
            signals[k] = "" if inst is None else f"{inst}.{var}"
    if (bounds or limits) and not (signals["signal"] and signals["trajectory"]):
        raise ScenarioError(src, "checks", "a signal and a trajectory (plant and trajectory FMUs)")
    return Checks(bounds, limits.get("maxe"), limits.get("rmse"), limits.get("settling_time"),
                  limits.get("max_dy"), signals["signal"], signals["trajectory"],
                  signals["voltage"], **{k: limits.get(k) for k in CLAIM_KEYS})


def _parse_plots(src: str, data: dict[str, Any], fmus: dict[str, FmuInstance]) -> Plots:
    """[plots]: figures (names of PLOT_FIGURES), signals (outputs), versus (a scenario
    name or path, read by ``pmlm run``), guarantee (boolean). Listing signals adds the
    signals figure; the signals figure needs signals."""
    pl = table(src, "plots", data.get("plots", {}))
    only(src, "plots", pl, ("figures", "signals", "versus", "guarantee"))
    out: dict[str, Any] = {}
    for key in ("figures", "signals"):
        if key in pl:
            items = pl[key]
            if not (isinstance(items, list) and all(isinstance(i, str) for i in items)):
                raise ScenarioError(src, f"plots.{key}", "a list of strings", items)
    if "signals" in pl:
        out["signals"] = tuple(
            ".".join(_endpoint(src, f"plots.signals[{i}]", s, fmus, "output"))
            for i, s in enumerate(pl["signals"]))
    if "figures" in pl:
        for i, name in enumerate(pl["figures"]):
            if name not in PLOT_FIGURES:
                raise ScenarioError(src, f"plots.figures[{i}]",
                                    f"one of {', '.join(PLOT_FIGURES)}", name,
                                    choices=PLOT_FIGURES)
        out["figures"] = tuple(dict.fromkeys(pl["figures"]))
    if "figures" not in pl and out.get("signals"):
        out["figures"] = (*Plots.figures, "signals")
    if "signals" in out.get("figures", ()) and not out.get("signals"):
        raise ScenarioError(src, "plots.signals", "the outputs the signals figure draws "
                            "(a list like [\"controller.rho\"])")
    if "versus" in pl:
        out["versus"] = string(src, "plots.versus", pl["versus"]).strip()
    if "guarantee" in pl:
        if not isinstance(pl["guarantee"], bool):
            raise ScenarioError(src, "plots.guarantee", "a boolean (true/false)",
                                pl["guarantee"])
        out["guarantee"] = pl["guarantee"]
    return Plots(**out)


def _parse_reference(src: str, data: dict[str, Any]) -> ReferenceOptions:
    """[reference]: method, rtol, atol, dt_out of the monolithic reference."""
    rf = table(src, "reference", data.get("reference", {}))
    only(src, "reference", rf, ("method", "rtol", "atol", "dt_out"))
    return ReferenceOptions(
        string(src, "reference.method", rf.get("method", "Radau")),
        number(src, "reference.rtol", rf.get("rtol", 1e-8), positive=True),
        number(src, "reference.atol", rf.get("atol", 1e-10), positive=True),
        number(src, "reference.dt_out", rf["dt_out"], positive=True) if "dt_out" in rf else None,
    )


def _where_in_file(source: str, fmus: dict[str, FmuInstance]):
    """combinations.Where for a scenario file: the first of the names the file sets
    (else the first name), as ``fmus.INSTANCE.parameters.NAME``."""
    def where(inst: str, names: tuple[str, ...]) -> tuple[str, str]:
        n = next((n for n in names if n in fmus[inst].parameters), names[0])
        return source, f"fmus.{inst}.parameters.{n}"
    return where


def parse_scenario(data: dict[str, Any], source: str, name: str) -> Scenario:
    """Validate a parsed TOML document; ``source`` names it in errors."""
    # [campaign] is read by pmlm_model.campaign (pmlm campaign), not here
    only(source, "", data, ("scenario", "experiment", "fmus", "connections", "checks",
                             "reference", "plots", "campaign"))
    meta = _parse_meta(source, data)
    if "name" not in meta:  # the name is the file's
        plain_name(source, "scenario.name (from the file name)", name)
    experiment = _parse_experiment(source, data)
    fmus = _parse_fmus(source, data)
    connections = _parse_connections(source, data, fmus)
    check_combinations(fmus, connections, experiment.start, experiment.stop,
                       _where_in_file(source, fmus))
    return Scenario(
        name=meta.get("name", name),
        source=source,
        description=meta.get("description", ""),
        fmus=fmus,
        connections=connections,
        experiment=experiment,
        checks=_parse_checks(source, data, fmus),
        reference=_parse_reference(source, data),
        paper_says=meta.get("paper_says", ""),
        known_issue=meta.get("known_issue", ""),
        plots=_parse_plots(source, data, fmus),
    )


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file (raises ScenarioError)."""
    p = Path(path)
    src = str(p)
    data = read_toml(p, src)  # bounded, regular files only, nesting errors caught
    return parse_scenario(data, src, p.stem)


def scenario_dirs() -> list[Path]:
    """Where bare scenario names are looked up, in order: ./scenarios in the current
    directory, then the scenarios bundled with the package (pmlm_model.bundled; listed
    once when ./scenarios is that folder, as in the checkout)."""
    from ...bundled import scenarios_dir

    local, bundled = Path("scenarios"), scenarios_dir()
    dirs = [local]
    if bundled is not None and not (local.is_dir() and local.resolve() == bundled.resolve()):
        dirs.append(bundled)
    return dirs


def resolve_scenario(name: str | Path) -> Path:
    """A scenario argument: a path (a name ending in .toml, or an existing file) wins;
    else ``NAME.toml`` in the first of scenario_dirs() that has it. A bare name found
    nowhere is a ScenarioError that lists the names there are."""
    p = Path(name)
    if p.suffix == ".toml" or p.is_file():
        return p
    for d in scenario_dirs():
        if os.path.lexists(d / f"{p}.toml"):  # a FIFO or a device too: read_text names it
            return d / f"{p}.toml"
    names = [f.stem for f in available_scenarios()]
    # with a close match, "did you mean" replaces the list of every name
    listed = "" if did_you_mean(str(name), names) else f" ({', '.join(names) or 'none'})"
    raise ScenarioError(str(name), "scenario", f"a scenario file or the name of a scenario in "
                        f"./scenarios or bundled with pmlm-model{listed}", str(name),
                        choices=names)


def find_scenarios(folder: str | Path = "scenarios") -> list[Path]:
    """The scenario files of a folder, sorted by name."""
    return sorted(Path(folder).glob("*.toml"))


def available_scenarios() -> list[Path]:
    """Every scenario a bare name reaches: one file per name, the first of scenario_dirs()
    that has it (./scenarios shadows a bundled scenario of the same name), sorted by name."""
    found: dict[str, Path] = {}
    for d in scenario_dirs():
        for f in find_scenarios(d):
            found.setdefault(f.stem, f)
    return [found[k] for k in sorted(found)]


__all__ = [
    "CONTROLLER", "DISTURBANCE", "PLANT", "TRAJECTORY", "Checks", "Connection",
    "Experiment", "FmuInstance", "PLOT_FIGURES", "Plots", "ReferenceOptions", "Scenario",
    "ScenarioError",
    "available_scenarios", "find_scenarios", "load_scenario", "model_parameters",
    "parse_scenario",
    "resolve_scenario", "scenario_dirs",
    "standard_connections",
]
