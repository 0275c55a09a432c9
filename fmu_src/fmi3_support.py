"""Shared plumbing of the PMLM FMI 3.0 slaves (pythonfmu3): variables from the interface table.

Bundled into every FMI 3.0 FMU under a private, content-stamped module name by
``pmlm_model/fmus/builder3.py``, which rewrites the ``from pythonfmu3...``,
``from pmlm_model import core`` and ``from pmlm_model.interfaces...`` imports below
to the stamped copies and sets ``BUILD_STAMP``. The modelDescription.xml is written
by the builder from the same interface table (value reference = row of the table),
not by pythonfmu3.

No equations live here: the slaves call ``core``.

The FMI 3.0 boundary (docs/fmus.md, "FMI 3.0"): with the FMUs' x86_64-linux binary
(pmlm_model/fmus/native/src/pmlm_fmi3.c) a Python exception in a callback is fmi3Error
with its text logged and the instance stays usable; pythonfmu3 0.3.4's x86_64-windows
DLL makes it fmi3Fatal and drops the instance. So nothing here raises in normal use.
fmi3EnterInitializationMode's startTime arrives as ``setup_experiment(start_time)``
(the native binary; pythonfmu3's DLL does not call it): the slave starts there.
A non-finite input or parameter, or one outside the table's min/max, is logged with
status fmi3Error (category ``logStatusError``) and refused: the previous value stays. A call that
cannot be honoured (an unknown value reference, a parameter set after
initialisation, an output set) is logged the same way and changes nothing. Outputs
that cannot be computed at a point (the controller's measured y outside the bounds
at a solver's trial point) are logged and NaN in Model Exchange, so the host's solver
rejects the point. Only what cannot be computed at all (m(t) <= 0 in the plant's
derivatives, an invalid parameter set at exitInitializationMode) raises after logging
its reason, so the call returns fmi3Error (fmi3Fatal with pythonfmu3's DLL) instead of
the host integrating garbage.
"""

from __future__ import annotations

import json
import math

from pythonfmu3.enums import Fmi3Causality, Fmi3Status, Fmi3Variability
from pythonfmu3.fmi3slave import Fmi3SlaveBase as _PythonFmu3Base
from pythonfmu3.fmi3slave import Fmi3StepResult
from pythonfmu3.modelexchange import Fmi3UpdateDiscreteStatesResult
from pythonfmu3.variables import Boolean, Enumeration, Float64, Int32, String

from pmlm_model import core
from pmlm_model.interfaces.var import BOOLEAN, INPUT, INTEGER, OUTPUT, REAL, STRING, Var

#: The build's content hash (set by pmlm_model.fmus.builder3 when it bundles this file).
BUILD_STAMP = "unbundled"
#: Version of the FMU-state layout below.
STATE_FORMAT = 1
#: Relative tolerance on currentCommunicationPoint against the FMU's time.
TIME_TOLERANCE = 1e-9

_CONVERT = {REAL: float, INTEGER: int, BOOLEAN: bool, STRING: str}
_PLACEHOLDER = {REAL: 0.0, INTEGER: 0, BOOLEAN: False, STRING: ""}
#: FMI 3.0 getter/setter family of each table type ("int64" serves Enumerations).
_FAMILY = {REAL: "float64", INTEGER: "int32", BOOLEAN: "boolean", STRING: "string"}


class FmiError(Exception):
    """Raised from a callback once its reason is logged (fmi3Error; pythonfmu3's DLL:
    fmi3Fatal)."""


def family(var: Var) -> str:
    """The FMI 3.0 type family of a table variable (float64, int32, int64, boolean, string)."""
    return "int64" if var.enumeration is not None else _FAMILY[var.type]


def _check(var: Var, value):
    """The value converted and checked (finite, within min/max); raise ValueError."""
    value = _CONVERT[var.type](value)
    if var.type == REAL and not math.isfinite(value):
        raise ValueError(f"{var.name} = {value!r} is not a finite number")
    if var.min is not None and value < var.min:
        raise ValueError(f"{var.name} = {value!r} is below its min {var.min!r}")
    if var.max is not None and value > var.max:
        raise ValueError(f"{var.name} = {value!r} is above its max {var.max!r}")
    return value


class Fmi3SlaveBase(_PythonFmu3Base):
    """pythonfmu3's Fmi3SlaveBase plus the table-driven plumbing of the PMLM FMUs.

    It keeps pythonfmu3's name on purpose: pythonfmu3's binary finds the model
    class by the regular expression ``class X(... Fmi3SlaveBase ...):``.

    Subclasses set ``INTERFACE`` (a module of pmlm_model.interfaces) and implement
    ``_parameters()`` (the core's validated parameter object from ``self._val``)
    and ``_compute_all()`` (every output at ``self.time``, the state and the inputs,
    in table order). Model Exchange slaves with continuous states set ``STATES``
    ((state, derivative) output names) and implement ``_derivatives()``.
    """

    INTERFACE = None
    #: (state output, its derivative output) pairs, in state order
    STATES: tuple[tuple[str, str], ...] = ()
    #: nominal magnitude of each state (the tolerances' scale)
    NOMINALS: tuple[float, ...] = ()
    #: output name -> the states it depends on (ModelStructure); absent: all states
    STATE_DEPENDS: dict[str, tuple[str, ...]] = {}
    #: an output that cannot be computed at a point: its last value (True) or NaN (False:
    #: Model Exchange, so that the host's solver rejects that trial point)
    HOLD_ON_FAILURE = False
    author = "pmlm_model"
    license = "MIT"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        iface = self.INTERFACE
        if self.modelName != iface.MODEL_NAME:
            raise TypeError(f"class {self.modelName} implements {iface.MODEL_NAME}")
        self.author, self.license = type(self).author, type(self).license
        self.description = iface.DESCRIPTION
        self.time = 0.0
        self.VARIABLES: tuple[Var, ...] = iface.VARIABLES
        self._val: dict[str, object] = {}
        self._bad: dict[str, str] = {}
        self._po = None
        self._initialized = False
        self._cache: tuple | None = None
        outs = [v for v in self.VARIABLES if v.causality == OUTPUT]
        self._out_index = {v.name: i for i, v in enumerate(outs)}
        self._last = [_PLACEHOLDER[v.type] for v in outs]
        self._x = [0.0] * len(self.STATES)
        self._by_vr: dict[int, Var] = {}
        for vr, var in enumerate(self.VARIABLES):
            if var.causality != OUTPUT:
                self._val[var.name] = var.start
            cls = (Enumeration if var.enumeration is not None else
                   {REAL: Float64, INTEGER: Int32, BOOLEAN: Boolean, STRING: String}[var.type])
            causality = {INPUT: Fmi3Causality.input, OUTPUT: Fmi3Causality.output}.get(
                var.causality, Fmi3Causality.parameter)
            sv = cls(var.name, causality=causality, variability=Fmi3Variability.continuous
                     if var.type == REAL and var.causality != "parameter"
                     else Fmi3Variability.discrete, getter=lambda: None, setter=None)
            self.register_variable(sv, nested=False)
            if sv.value_reference != vr:  # pragma: no cover - registration order
                raise TypeError("value references must follow the interface table")
            self._by_vr[vr] = var
        # FMI 3.0's independent variable, after the table (value reference len(VARIABLES))
        self._time_vr = len(self.VARIABLES)
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous,
                                       getter=lambda: self.time), nested=False)

    # -- values ----------------------------------------------------------------

    def _error(self, what: object) -> str:
        msg = f"{self.modelName} '{self.instance_name}' at t = {self.time!r} s: {what}"
        self.log(msg, Fmi3Status.error, "logStatusError")
        return msg

    def _fail(self, what: object, call: str):
        self._error(what)
        raise FmiError(f"{self.modelName} '{self.instance_name}': {call} failed") from None

    def _params(self):
        po = self._po
        if po is None:
            po = self._po = self._parameters()
        return po

    def _parameters(self):
        raise NotImplementedError

    def _compute_all(self) -> tuple:
        raise NotImplementedError

    def _derivatives(self) -> list[float]:
        return []

    def _state_values(self) -> list[float]:
        """The states at this point: y0-style parameters before initialisation."""
        return list(self._x)

    def _outputs(self) -> tuple:
        """Every output at the current point (computed once per point)."""
        cache = self._cache
        if cache is None:
            try:
                cache = tuple(self._compute_all())
            except core.PMLMError as exc:
                return self._failed(exc)
            except Exception as exc:  # noqa: BLE001 - never let pythonfmu3 see an exception
                return self._failed(f"computing the outputs failed: {exc!r}")
            for i, x in enumerate(cache):
                if isinstance(x, float) and not math.isfinite(x):
                    return self._failed(f"output {self._out_names()[i]} = {x!r} is not finite")
            self._last = list(cache)
            self._cache = cache
        return cache

    def _failed(self, what: object) -> tuple:
        """The outputs at a point where they cannot be computed (logged as fmi3Error)."""
        self._error(what)
        if self.HOLD_ON_FAILURE:
            return tuple(self._last)
        return tuple(math.nan if isinstance(x, float) else x for x in self._last)

    def _out_names(self) -> tuple[str, ...]:
        return tuple(self._out_index)

    def _get(self, kind: str, vrs) -> list:
        out = []
        for vr in vrs:
            if vr == self._time_vr and kind == "float64":
                out.append(self.time)
                continue
            var = self._by_vr.get(vr) if isinstance(vr, int) else None
            if var is None or family(var) != kind:
                what = (f"variable {var.name} (value reference {vr}) is not {kind}" if var
                        else f"no variable has value reference {vr!r}")
                self._error(f"fmi3Get{kind.capitalize()}: {what}")
                out.append(_PLACEHOLDER[REAL if kind == "float64" else INTEGER
                                        if kind.startswith("int") else BOOLEAN
                                        if kind == "boolean" else STRING])
            elif var.causality == OUTPUT:
                out.append(self._outputs()[self._out_index[var.name]])
            else:
                out.append(self._val[var.name])
        return out

    def _set(self, kind: str, vrs, values) -> None:
        for vr, value in zip(vrs, values):
            var = self._by_vr.get(vr) if isinstance(vr, int) else None
            if var is None or family(var) != kind:
                what = (f"variable {var.name} (value reference {vr}) is not {kind}" if var
                        else f"no variable has value reference {vr!r}")
                self._error(f"fmi3Set{kind.capitalize()}: {what}")
                continue
            if var.causality == OUTPUT:
                self._error(f"output {var.name} cannot be set (value {value!r} refused)")
                continue
            if var.causality != INPUT and self._initialized:
                self._error(f"parameter {var.name} is fixed: it cannot be set after "
                            f"exitInitializationMode (value {value!r} refused)")
                continue
            try:
                value = _check(var, value)
            except (TypeError, ValueError) as exc:
                self._bad[var.name] = self._error(f"{var.causality} {exc} (refused, "
                                                  f"{var.name} stays {self._val[var.name]!r})")
                continue
            self._bad.pop(var.name, None)
            self._val[var.name] = value
            self._cache = None
            if var.causality != INPUT:
                self._po = None

    def get_float64(self, vrs):
        return self._get("float64", vrs)

    def get_int32(self, vrs):
        return self._get("int32", vrs)

    def get_int64(self, vrs):
        return self._get("int64", vrs)

    def get_boolean(self, vrs):
        return self._get("boolean", vrs)

    def get_string(self, vrs):
        return self._get("string", vrs)

    def set_float64(self, vrs, values):
        self._set("float64", vrs, values)

    def set_int32(self, vrs, values):
        self._set("int32", vrs, values)

    def set_int64(self, vrs, values):
        self._set("int64", vrs, values)

    def set_boolean(self, vrs, values):
        self._set("boolean", vrs, values)

    def set_string(self, vrs, values):
        self._set("string", vrs, values)

    # -- life cycle --------------------------------------------------------------

    def setup_experiment(self, start_time):
        """fmi3EnterInitializationMode's startTime: the slave's time from now on."""
        t = float(start_time)
        if not math.isfinite(t):
            self._error(f"fmi3EnterInitializationMode(startTime = {t!r}): not a finite time "
                        f"(refused, the time stays {self.time!r} s)")
            return
        self.time = t
        self._cache = None

    def enter_initialization_mode(self):
        self._initialized = False

    def _initialize(self) -> None:
        """Validate the parameters and set the initial state (raise core.PMLMError)."""
        self._params()

    def exit_initialization_mode(self):
        self._po = None
        self._cache = None
        if self._bad:
            self._fail(f"exitInitializationMode refused: {next(iter(self._bad.values()))}",
                       "exitInitializationMode")
        try:
            self._initialize()
        except core.PMLMError as exc:
            self._fail(exc, "exitInitializationMode")
        self._initialized = True

    def set_time(self, time):
        t = float(time)
        if not math.isfinite(t):
            self._error(f"fmi3SetTime({t!r}): not a finite time (refused)")
            return
        if t != self.time:
            self.time = t
            self._cache = None

    # -- Model Exchange ------------------------------------------------------------

    def get_number_of_continuous_states(self) -> int:
        return len(self.STATES)

    def get_continuous_states(self) -> list[float]:
        return self._state_values()

    def set_continuous_states(self, values):
        x = [float(v) for v in values]
        if len(x) != len(self.STATES) or not all(math.isfinite(v) for v in x):
            self._error(f"fmi3SetContinuousStates({x!r}) refused: {len(self.STATES)} finite "
                        "values expected")
            return
        self._x = x
        self._cache = None

    def get_continuous_state_derivatives(self) -> list[float]:
        if not self.STATES:
            return []
        try:
            dx = [float(d) for d in self._derivatives()]
        except core.PMLMError as exc:
            self._fail(exc, "fmi3GetContinuousStateDerivatives")
        if not all(math.isfinite(d) for d in dx):
            self._fail(f"the state derivatives {dx!r} are not finite",
                       "fmi3GetContinuousStateDerivatives")
        return dx

    def get_nominals_of_continuous_states(self, size: int) -> list[float]:
        return list(self.NOMINALS) if self.NOMINALS else [1.0] * size

    def _next_event(self, t: float) -> float | None:
        """The first time event after ``t`` (a discontinuity in time), None if none."""
        return None

    def update_discrete_states(self):
        nxt = self._next_event(self.time) if self._initialized else None
        return Fmi3UpdateDiscreteStatesResult(nextEventTimeDefined=nxt is not None,
                                              nextEventTime=nxt if nxt is not None else 0.0)

    # -- co-simulation -------------------------------------------------------------

    def _step(self, t: float, h: float) -> None:
        """Advance the slave from t to t + h (raise core.PMLMError; state unchanged then)."""

    def do_step(self, current_time, step_size):
        """fmi3DoStep: fmi3Error (logged, nothing moves) for a step that cannot run."""
        t, h = float(current_time), float(step_size)
        why = None
        if not self._initialized:
            why = "doStep called before exitInitializationMode"
        elif not (math.isfinite(h) and h > 0.0):
            why = f"communicationStepSize = {h!r} s is not a finite value > 0"
        elif not abs(t - self.time) <= TIME_TOLERANCE * max(1.0, abs(self.time)):
            why = (f"currentCommunicationPoint = {t!r} s is not the FMU's current time "
                   f"{self.time!r} s")
        elif self._bad:
            why = next(iter(self._bad.values()))
        if why is None:
            self.time = t
            try:
                self._step(t, h)
            except core.PMLMError as exc:
                why = str(exc)
            except Exception as exc:  # noqa: BLE001 - never let pythonfmu3 see an exception
                why = f"doStep failed: {exc!r}"
        if why is not None:
            self._error(f"doStep({t!r}, {h!r}) refused: {why}")
            return Fmi3StepResult(status=Fmi3Status.error)
        self.time = t + h
        self._cache = None
        return Fmi3StepResult(status=Fmi3Status.ok)

    def _extra_state(self) -> dict:
        return {}

    def _restore(self, extra: dict) -> None:
        pass

    # -- FMU state -------------------------------------------------------------------

    def _get_fmu_state(self):
        return {"model": self.modelName, "build": BUILD_STAMP, "format": STATE_FORMAT,
                "t": self.time, "values": dict(self._val), "bad": dict(self._bad),
                "initialized": self._initialized, "x": list(self._x),
                "extra": self._extra_state()}

    def _set_fmu_state(self, state):
        ok = (isinstance(state, dict) and state.get("model") == self.modelName
              and state.get("build") == BUILD_STAMP and state.get("format") == STATE_FORMAT
              and isinstance(state.get("values"), dict)
              and set(state["values"]) == set(self._val)
              and len(state.get("x", ())) == len(self.STATES))
        if not ok:
            what = (f"{state.get('model')!r} build {state.get('build')!r}"
                    if isinstance(state, dict) else type(state).__name__)
            self._error(f"fmi3SetFMUState refused, the state is unchanged: it is a state of "
                        f"{what}, this is {self.modelName!r} build {BUILD_STAMP!r}")
            return
        self.time = float(state["t"])
        self._val = dict(state["values"])
        self._bad = dict(state["bad"])
        self._initialized = bool(state["initialized"])
        self._x = [float(v) for v in state["x"]]
        self._po = None
        self._cache = None
        self._restore(state.get("extra") or {})

    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        return json.dumps(state).encode("utf-8")

    @staticmethod
    def _fmu_state_from_bytes(data: bytes):
        try:
            return json.loads(data.decode("utf-8"))
        except (UnicodeDecodeError, ValueError):
            return {"model": None}  # refused (logged) by fmi3SetFMUState


def next_breakpoint(points, t: float) -> float | None:
    """The first of ``points`` after ``t`` (beyond a relative 1e-12), None if none."""
    later = [p for p in points if p > t + 1e-12 * max(1.0, abs(t))]
    return min(later) if later else None
