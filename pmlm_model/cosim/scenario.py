"""Scenario files (TOML): schema, loading and validation.

A scenario file has these tables (only ``[experiment]`` stop/step and ``[fmus]`` are
required)::

    [scenario]      name, description, paper_says, known_issue   (strings)
    [experiment]    start, stop, step,
                    algorithm (a name of pmlm_model.cosim.algorithms: "gauss-seidel",
                    "jacobi", "adaptive", "implicit"),
                    output_interval (s, recording decimation; adaptive: the output grid)
                    adaptive/implicit: tolerance (relative), abs_tolerance (absolute),
                    min_step, max_step (s); ``step`` is then the first step tried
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
                    signal = "plant.y", reference = "trajectory.y_ref", voltage = "controller.v"
    [reference]     method, rtol, atol, dt_out  (the monolithic reference, ``pmlm reference``)
    [campaign]      Monte Carlo campaign (``pmlm campaign``): parsed and validated by
                    pmlm_model.campaign, ignored by ``pmlm run``

Every error is a ScenarioError naming the file, the key and what was expected. The
full schema is in docs/design.md, section "Scenario schema".
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from .algorithms import ALGORITHMS as ALGORITHM_INFO
from .algorithms import DEFAULT as DEFAULT_ALGORITHM
from .algorithms import NAMES as ALGORITHMS
from .catalog import (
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

from .errors import ScenarioError, did_you_mean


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


#: Recorded rows a run may hold (memory: 16 outputs x 8 bytes x 1e7 = 1.3 GB at most).
MAX_SAMPLES = 10_000_000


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

    @property
    def decimation(self) -> int:
        """Record every n-th macro step (n >= 1)."""
        if self.output_interval is None:
            return max(1, int(round(1e-3 / self.step))) if self.step < 1e-3 else 1
        ratio = self.output_interval / self.step
        return max(1, int(round(ratio))) if ratio < 2**62 else 2**62

    @property
    def n_records(self) -> int:
        """Rows the recorder needs (fixed steps: decimated steps; adaptive: the output grid)."""
        if ALGORITHM_INFO[self.algorithm].variable_step:
            interval = self.output_interval or 1e-3
            return math.ceil((self.stop - self.start) / interval - 1e-9) + 3
        return self.n_steps // self.decimation + 3

    def check_size(self, src: str) -> None:
        """Refuse a run whose number of steps or recorded samples is not reasonable."""
        span = self.stop - self.start
        steps = span / self.step
        if not (math.isfinite(span) and math.isfinite(steps)) or (
                not ALGORITHM_INFO[self.algorithm].variable_step and steps > self.max_steps):
            raise ScenarioError(src, "experiment.step",
                                f"at most {self.max_steps} steps from start to stop (raise the "
                                "limit with --max-steps)", f"{steps:.3g} steps")
        interval = self.output_interval or (1e-3 if ALGORITHM_INFO[self.algorithm].variable_step
                                            else self.step * self.decimation)
        samples = span / interval
        if not samples <= MAX_SAMPLES:
            raise ScenarioError(src, "experiment.output_interval",
                                f"at most {MAX_SAMPLES} recorded samples", f"{samples:.3g}")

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
    signal: str = ""
    reference: str = ""
    voltage: str = ""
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
    ) -> Scenario:
        """A copy with command-line overrides applied (validated like the file)."""
        src = "command line"
        exp = self.experiment
        if max_steps is not None:
            if isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 1:
                raise ScenarioError(src, "--max-steps", "an integer >= 1", max_steps)
            exp = replace(exp, max_steps=max_steps)
        if step is not None:
            exp = replace(exp, step=_number(src, "--step", step, positive=True))
        if stop is not None:
            exp = replace(exp, stop=_number(src, "--stop", stop))
        if algorithm is not None:
            if algorithm not in ALGORITHMS:
                raise ScenarioError(src, "--algorithm", f"one of {', '.join(ALGORITHMS)}",
                                    algorithm, choices=ALGORITHMS)
            exp = replace(exp, algorithm=algorithm)
        if not exp.stop > exp.start:
            raise ScenarioError(src, "--stop", f"a stop time > start = {exp.start}", exp.stop)
        exp.check_size(src)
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
            _check_model(src, f"--set {key}", fmus[inst])
        return replace(self, experiment=exp, fmus=fmus)


def _parse_value(text: str) -> Any:
    """A --set value: a TOML value (number, true/false, "string"), else a bare string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def _number(src: str, key: str, value: Any, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ScenarioError(src, key, "a finite number", value)
    if positive and not value > 0:
        raise ScenarioError(src, key, "a number > 0", value)
    return float(value)


def _string(src: str, key: str, value: Any) -> str:
    if not isinstance(value, str):
        raise ScenarioError(src, key, "a string", value)
    return value


def _table(src: str, key: str, value: Any) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise ScenarioError(src, key, "a table", value)
    return value


def _only(src: str, prefix: str, table: dict[str, Any], allowed: tuple[str, ...]) -> None:
    for k in table:
        if k not in allowed:
            where = f"{prefix}.{k}" if prefix else k
            raise ScenarioError(src, where, f"one of the keys {', '.join(allowed)} (unknown key)",
                                k, choices=allowed)


def _enum_items(type_name: str, pname: str) -> tuple[str, ...]:
    """The item names of an Enumeration parameter (the trajectory's kind, the pulse shape)."""
    from ..interfaces import enum_items, variables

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
            from ..interfaces import enum_value, variables

            var = next(v for v in variables(type_name) if v.name == pname)
            number = enum_value(var, value)
            if number is None:
                raise ScenarioError(src, key, "one of " + ", ".join(
                    f'"{n}" ({i})' for i, n in enumerate(items)), value, choices=items)
            return number
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(src, key, "an integer", value)
        return value
    if want is str:  # the disturbance's start times: "7, 9, 11" or [7, 9, 11]
        if isinstance(value, list) and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in value
        ):
            return ", ".join(repr(float(v)) for v in value)
        if isinstance(value, str):
            from ..core.disturbance import parse_times
            from ..core.errors import ParameterError

            try:
                parse_times(value)
            except ParameterError as exc:
                raise ScenarioError(src, key, "numbers separated by commas", value) from exc
            return value
        raise ScenarioError(src, key, "a list of times or a string like \"7, 9, 11\"", value)
    return _number(src, key, value)


def model_parameters(inst: FmuInstance) -> Any:
    """The core's parameter object of an instance (PlantParams, ControllerParams,
    Trajectory or PulseTrain); the plant FMU's numerics and initial state (h_int,
    integrator, tolerance, y0, y_dot0) are not part of it. Raises the core's
    PMLMError for values the core rejects."""
    from ..core import ControllerParams, PlantParams, PulseTrain, Trajectory
    from ..core.disturbance import parse_times

    p = dict(inst.parameters)
    if inst.type == PLANT:
        model = {f.name for f in fields(PlantParams) if f.init}
        return PlantParams(**{k: v for k, v in p.items() if k in model})
    if inst.type == CONTROLLER:
        return ControllerParams(**p)
    if inst.type == TRAJECTORY:
        return Trajectory(**p)
    if "start_times" in p:
        p["start_times"] = parse_times(p["start_times"])
    return PulseTrain(**p)


def _check_model(src: str, key: str, inst: FmuInstance) -> None:
    """The instance's parameters as the core validates them (the FMU would refuse them at
    initialisation): a bad combination is bad input, found before anything runs."""
    from ..core import PMLMError

    if inst.type == PLANT:
        p = inst.parameters
        for name, ok, expected in (("h_int", lambda x: x > 0, "a number > 0"),
                                   ("tolerance", lambda x: 0 < x < 1, "a number in (0, 1)"),
                                   ("integrator", lambda x: x in (0, 1), "0 or 1")):
            if name in p and not ok(p[name]):
                raise ScenarioError(src, f"{key}.{name}", expected, p[name])
    try:
        model_parameters(inst)
    except PMLMError as exc:
        field = getattr(exc, "field", None)
        raise ScenarioError(src, f"{key}.{field}" if field else key,
                            f"valid {inst.type} parameters ({exc})") from None


def _endpoint(
    src: str, key: str, text: Any, fmus: dict[str, FmuInstance], kind: str
) -> tuple[str, str]:
    s = _string(src, key, text)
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
    meta = _table(src, "scenario", data.get("scenario", {}))
    _only(src, "scenario", meta, ("name", "description", "paper_says", "known_issue"))
    for k, v in meta.items():
        _string(src, f"scenario.{k}", v)
    return meta


def _parse_experiment(src: str, data: dict[str, Any]) -> Experiment:
    """[experiment]: start, stop, step, algorithm, output_interval, step control."""
    if "experiment" not in data:
        raise ScenarioError(src, "experiment", "an [experiment] table with stop and step")
    ex = _table(src, "experiment", data["experiment"])
    _only(src, "experiment", ex, ("start", "stop", "step", "algorithm", "output_interval",
                                  "tolerance", "abs_tolerance", "min_step", "max_step",
                                  "max_steps"))
    for k in ("stop", "step"):
        if k not in ex:
            raise ScenarioError(src, f"experiment.{k}", "a number (required)")
    start = _number(src, "experiment.start", ex.get("start", 0.0))
    stop = _number(src, "experiment.stop", ex["stop"])
    step = _number(src, "experiment.step", ex["step"], positive=True)
    if not stop > start:
        raise ScenarioError(src, "experiment.stop", f"a stop time > start = {start}", stop)
    algorithm = _string(src, "experiment.algorithm", ex.get("algorithm", DEFAULT_ALGORITHM))
    if algorithm not in ALGORITHMS:
        raise ScenarioError(src, "experiment.algorithm", f"one of {', '.join(ALGORITHMS)}",
                            algorithm)
    out_iv = None
    if "output_interval" in ex:
        out_iv = _number(src, "experiment.output_interval", ex["output_interval"], positive=True)
    control = {k: _number(src, f"experiment.{k}", ex[k], positive=True)
               for k in ("tolerance", "abs_tolerance", "min_step", "max_step") if k in ex}
    if "max_steps" in ex:
        n = ex["max_steps"]
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ScenarioError(src, "experiment.max_steps", "an integer >= 1", n)
        control["max_steps"] = n
    experiment = Experiment(start, stop, step, algorithm, out_iv, **control)
    if not experiment.min_step <= experiment.max_step:
        raise ScenarioError(src, "experiment.min_step",
                            f"min_step <= max_step = {experiment.max_step}", experiment.min_step)
    experiment.check_size(src)
    return experiment


def _parse_fmus(src: str, data: dict[str, Any]) -> dict[str, FmuInstance]:
    """[fmus.NAME]: type and parameters of each FMU instance."""
    if "fmus" not in data:
        raise ScenarioError(src, "fmus", "a [fmus.NAME] table per FMU instance")
    fmus: dict[str, FmuInstance] = {}
    for iname, spec in _table(src, "fmus", data["fmus"]).items():
        key = f"fmus.{iname}"
        spec = _table(src, key, spec)
        _only(src, key, spec, ("type", "parameters"))
        tname = _string(src, f"{key}.type", spec.get("type"))
        if tname not in FMU_TYPES:
            raise ScenarioError(src, f"{key}.type", f"an FMU type ({', '.join(FMU_TYPES)})", tname,
                                choices=FMU_TYPES)
        params = _table(src, f"{key}.parameters", spec.get("parameters", {}))
        checked = {p: _param(src, f"{key}.parameters.{p}", tname, p, v) for p, v in params.items()}
        fmus[iname] = FmuInstance(iname, tname, checked)
        _check_model(src, f"{key}.parameters", fmus[iname])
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
            c = _table(src, key, c)
            _only(src, key, c, ("from", "to"))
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


#: [checks] keys of the paper's claims (metrics.py): two limits (m) and a window (s)
CLAIM_KEYS = ("ultimate_error", "error_after_settling", "final_window")


def _parse_checks(src: str, data: dict[str, Any], fmus: dict[str, FmuInstance]) -> Checks:
    """[checks]: y_bounds, maxe, rmse, settling_time, max_dy and the signals they read."""
    ch = _table(src, "checks", data.get("checks", {}))
    _only(src, "checks", ch, ("y_bounds", "maxe", "rmse", "settling_time", "max_dy", "signal",
                              "reference", "voltage", *CLAIM_KEYS))
    bounds = None
    if "y_bounds" in ch:
        b = ch["y_bounds"]
        if not (isinstance(b, list) and len(b) == 2):
            raise ScenarioError(src, "checks.y_bounds", "[y_min, y_max] (m)", b)
        lo = _number(src, "checks.y_bounds[0]", b[0])
        hi = _number(src, "checks.y_bounds[1]", b[1])
        if not lo < hi:
            raise ScenarioError(src, "checks.y_bounds", "y_min < y_max", b)
        bounds = (lo, hi)
    limits = {k: _number(src, f"checks.{k}", ch[k], positive=True)
              for k in ("maxe", "rmse", "settling_time", "max_dy", *CLAIM_KEYS) if k in ch}
    plant, ctrl, traj = (next((n for n, f in fmus.items() if f.type == t), None)
                         for t in (PLANT, CONTROLLER, TRAJECTORY))
    signals = {}
    for k, default, kind in (("signal", f"{plant}.y", "output"),
                             ("reference", f"{traj}.y_ref", "output"),
                             ("voltage", f"{ctrl}.v", "output")):
        text = ch.get(k, default)
        if k not in ch and text.startswith("None."):
            signals[k] = ""
            continue
        inst, var = _endpoint(src, f"checks.{k}", text, fmus, kind)
        signals[k] = f"{inst}.{var}"
    if (bounds or limits) and not (signals["signal"] and signals["reference"]):
        raise ScenarioError(src, "checks", "a signal and a reference (plant and trajectory FMUs)")
    return Checks(bounds, limits.get("maxe"), limits.get("rmse"), limits.get("settling_time"),
                  limits.get("max_dy"), signals["signal"], signals["reference"],
                  signals["voltage"], **{k: limits.get(k) for k in CLAIM_KEYS})


def _parse_reference(src: str, data: dict[str, Any]) -> ReferenceOptions:
    """[reference]: method, rtol, atol, dt_out of the monolithic reference."""
    rf = _table(src, "reference", data.get("reference", {}))
    _only(src, "reference", rf, ("method", "rtol", "atol", "dt_out"))
    return ReferenceOptions(
        _string(src, "reference.method", rf.get("method", "Radau")),
        _number(src, "reference.rtol", rf.get("rtol", 1e-8), positive=True),
        _number(src, "reference.atol", rf.get("atol", 1e-10), positive=True),
        _number(src, "reference.dt_out", rf["dt_out"], positive=True) if "dt_out" in rf else None,
    )


def parse_scenario(data: dict[str, Any], source: str, name: str) -> Scenario:
    """Validate a parsed TOML document; ``source`` names it in errors."""
    # [campaign] is read by pmlm_model.campaign (pmlm campaign), not here
    _only(source, "", data, ("scenario", "experiment", "fmus", "connections", "checks",
                             "reference", "campaign"))
    meta = _parse_meta(source, data)
    experiment = _parse_experiment(source, data)
    fmus = _parse_fmus(source, data)
    return Scenario(
        name=meta.get("name", name),
        source=source,
        description=meta.get("description", ""),
        fmus=fmus,
        connections=_parse_connections(source, data, fmus),
        experiment=experiment,
        checks=_parse_checks(source, data, fmus),
        reference=_parse_reference(source, data),
        paper_says=meta.get("paper_says", ""),
        known_issue=meta.get("known_issue", ""),
    )


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file (raises ScenarioError)."""
    p = Path(path)
    src = str(p)
    try:
        text = p.read_bytes().decode("utf-8")
    except OSError as exc:
        raise ScenarioError(src, "file", "a readable scenario file", exc.strerror) from None
    except UnicodeDecodeError as exc:
        raise ScenarioError(src, "file", "a UTF-8 text file",
                            f"byte {exc.start}: {exc.reason}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(src, "toml", f"valid TOML ({exc})") from None
    return parse_scenario(data, src, p.stem)


def scenario_dirs() -> list[Path]:
    """Where bare scenario names are looked up, in order: ./scenarios in the current
    directory, then the scenarios bundled with the package (pmlm_model.bundled; listed
    once when ./scenarios is that folder, as in the checkout)."""
    from ..bundled import scenarios_dir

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
        if (d / f"{p}.toml").is_file():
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
    "ALGORITHMS", "CONTROLLER", "DISTURBANCE", "PLANT", "TRAJECTORY", "Checks", "Connection",
    "Experiment", "FmuInstance", "ReferenceOptions", "Scenario", "ScenarioError",
    "available_scenarios", "find_scenarios", "load_scenario", "parse_scenario",
    "resolve_scenario", "scenario_dirs",
    "standard_connections",
]
