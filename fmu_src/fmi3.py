"""The FMI 3.0 adapter of the PMLM FMUs (pythonfmu3): variables from the interface table,
status codes, the life cycle, FMU state; co-simulation and Model Exchange.

``slave_base(model, interface)`` puts a model of this folder (plant.py, ...) over the
adapter ``Fmi3SlaveBase`` and pythonfmu3's ``CoSimulation`` or ``ModelExchange``; an
FMU's slave module (written by pmlm_model.fmus.builder) is
``Fmi3SlaveBase = slave_base(Plant, "me")`` and ``class PMLMPlant(Fmi3SlaveBase):``.
The model's behaviour is model.py's and its own; nothing here knows a model.

Bundled into every FMI 3.0 FMU under a private, content-stamped module name by
``pmlm_model/fmus/builder.py``, which rewrites the ``from pythonfmu3...``, ``from model
import``, ``from pmlm_model import core`` and ``from pmlm_model.interfaces...`` imports
below to the stamped copies and sets ``BUILD_STAMP``. The modelDescription.xml is written
by the builder from the same interface table (value reference = row of the table),
not by pythonfmu3.

The FMI 3.0 boundary (docs/fmus.md, "FMI 3.0"): with the FMUs' x86_64-linux binary
(pmlm_model/fmus/native) a Python exception in a callback is fmi3Error
with its text logged and the instance stays usable; pythonfmu3 0.3.4's x86_64-windows
DLL makes it fmi3Fatal and drops the instance. So nothing here raises in normal use.
fmi3EnterInitializationMode's startTime arrives as ``setup_experiment(start_time)``
(the native binary; pythonfmu3's DLL does not call it): the slave starts there.
A non-finite input or parameter, or one outside the table's min/max, is logged with
status fmi3Error (category ``logStatusError``) and refused: the previous value stays. A call that
cannot be honoured (an unknown value reference, a parameter set after
initialisation, an output set) is logged the same way and changes nothing. Outputs
that cannot be computed at a point (the controller's measured y outside the bounds
at a solver's trial point) are logged, held in co-simulation (and the doStep refused)
and NaN in Model Exchange, so the host's solver rejects the point. A doStep that a
shorter step may complete (the model's ``_shorter_step_may_succeed``) returns
fmi3Discard, as FMI 2.0's fmi2Discard. Only what cannot be computed at all (m(t) <= 0
in the plant's derivatives, an invalid parameter set at exitInitializationMode) raises
after logging its reason, so the call returns fmi3Error (fmi3Fatal with pythonfmu3's
DLL) instead of the host integrating garbage.
"""

from __future__ import annotations

import json
import math

from model import FmiError, SlaveFailure, fixed_parameter, state_values_problem
from pythonfmu3.cosimulation import CoSimulation
from pythonfmu3.enums import Fmi3Causality, Fmi3Status, Fmi3Variability
from pythonfmu3.fmi3slave import Fmi3SlaveBase as _PythonFmu3Base
from pythonfmu3.fmi3slave import Fmi3StepResult
from pythonfmu3.modelexchange import ModelExchange
from pythonfmu3.variables import Boolean, Enumeration, Float64, Int32, String

from pmlm_model import core
from pmlm_model.interfaces.var import BOOLEAN, INPUT, INTEGER, OUTPUT, REAL, STRING, Var

#: The build's content hash (set by pmlm_model.fmus.builder when it bundles this file).
BUILD_STAMP = "unbundled"
#: Version of the FMU-state layout below.
STATE_FORMAT = 1
#: Relative tolerance on currentCommunicationPoint against the FMU's time.
TIME_TOLERANCE = 1e-9

_PLACEHOLDER = {REAL: 0.0, INTEGER: 0, BOOLEAN: False, STRING: ""}
#: FMI 3.0 getter/setter family of each table type ("int64" serves Enumerations).
_FAMILY = {REAL: "float64", INTEGER: "int32", BOOLEAN: "boolean", STRING: "string"}


def family(var: Var) -> str:
    """The FMI 3.0 type family of a table variable (float64, int32, int64, boolean, string)."""
    return "int64" if var.enumeration is not None else _FAMILY[var.type]


class Fmi3SlaveBase(_PythonFmu3Base):
    """pythonfmu3's Fmi3SlaveBase plus the table-driven plumbing of the PMLM FMUs.

    It keeps pythonfmu3's name on purpose: pythonfmu3's binary finds the model
    class by the regular expression ``class X(... Fmi3SlaveBase ...):``.

    The model (a ``model.Model`` before this class in the MRO, see ``slave_base``) gives
    the behaviour: ``INTERFACE``, ``_parameters()``, ``_compute_all()`` (every output at
    the current time, state and inputs, in table order), the states and the rest.
    """

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        iface = self._interface()
        self.author, self.license = type(self).author, type(self).license
        self.description = iface.DESCRIPTION
        self.time = 0.0
        self.VARIABLES: tuple[Var, ...] = iface.VARIABLES
        self._val: dict[str, object] = {}
        self._bad: dict[str, str] = {}
        self._po = None
        self._initialized = False
        self._vals: tuple | None = None  # the outputs at the current point (None: not yet)
        self._der: dict[str, float] = {}  # input derivatives: none reach an FMI 3.0 slave
        #: an output that cannot be computed: its last value (co-simulation) or NaN (Model
        #: Exchange, so that the host's solver rejects that trial point)
        self._hold = "ModelExchange" not in self.FMI_INTERFACES
        outs = [v for v in self.VARIABLES if v.causality == OUTPUT]
        self._out_index = {v.name: i for i, v in enumerate(outs)}
        self._out_names = tuple(self._out_index)
        self._last = [_PLACEHOLDER[v.type] for v in outs]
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

    def _warning(self, msg: str) -> None:
        self.log(f"{self.modelName} '{self.instance_name}' at t = {self.time!r} s: {msg}",
                 Fmi3Status.warning, "logStatusWarning")

    @property
    def _t(self) -> float:
        """The FMU's time (pythonfmu3's ``time``), by the name the models use."""
        return self.time

    @_t.setter
    def _t(self, t: float) -> None:
        self.time = t

    def _checked_outputs(self) -> tuple:
        """Every output at the current point, computed once per point (raise
        core.PMLMError, SlaveFailure for a non-finite value)."""
        vals = self._vals
        if vals is None:
            vals = tuple(self._compute_all())
            for i, x in enumerate(vals):
                if isinstance(x, float) and not math.isfinite(x):
                    raise SlaveFailure(f"output {self._out_names[i]} = {x!r} is not finite")
            self._last = list(vals)
            self._vals = vals
        return vals

    def _output_value(self, i: int):
        """Output ``i`` at the current point (raise core.PMLMError if it cannot be computed)."""
        return self._checked_outputs()[i]

    def _outputs(self) -> tuple:
        """Every output at the current point; where they cannot be computed, logged and
        held (co-simulation) or NaN (Model Exchange)."""
        try:
            return self._checked_outputs()
        except core.PMLMError as exc:
            self._error(exc)
        except Exception as exc:  # noqa: BLE001 - never let pythonfmu3 see an exception
            self._error(f"computing the outputs failed: {exc!r}")
        if self._hold:
            return tuple(self._last)
        return tuple(math.nan if isinstance(x, float) else x for x in self._last)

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
                self._error(fixed_parameter(var.name, value, self._val[var.name]))
                continue
            self._set_value(var, value)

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
        self._vals = None

    def enter_initialization_mode(self):
        self._initialized = False

    def exit_initialization_mode(self):
        self._po = None
        self._vals = None
        if self._bad:
            self._fail(f"exitInitializationMode refused: {next(iter(self._bad.values()))}",
                       "exitInitializationMode")
        try:
            self._initialize()
        except core.PMLMError as exc:
            self._fail(exc, "exitInitializationMode")
        self._initialized = True

    # -- co-simulation -------------------------------------------------------------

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
                if self._shorter_step_may_succeed(exc):
                    self._error(f"doStep({t!r}, {h!r}) discarded: {exc}")
                    return Fmi3StepResult(status=Fmi3Status.discard)
                why = str(exc)
            except Exception as exc:  # noqa: BLE001 - never let pythonfmu3 see an exception
                why = f"doStep failed: {exc!r}"
        if why is not None:
            self._error(f"doStep({t!r}, {h!r}) refused: {why}")
            return Fmi3StepResult(status=Fmi3Status.error)
        self.time = t + h
        self._vals = None
        return Fmi3StepResult(status=Fmi3Status.ok)

    # -- FMU state -------------------------------------------------------------------

    def _get_fmu_state(self):
        return {"model": self.modelName, "build": BUILD_STAMP, "format": STATE_FORMAT,
                "t": self.time, "values": dict(self._val), "bad": dict(self._bad),
                "initialized": self._initialized, "extra": self._extra_state()}

    def _set_fmu_state(self, state):
        ok = (isinstance(state, dict) and state.get("model") == self.modelName
              and state.get("build") == BUILD_STAMP and state.get("format") == STATE_FORMAT
              and isinstance(state.get("values"), dict)
              and set(state["values"]) == set(self._val))
        if not ok:
            what = (f"{state.get('model')!r} build {state.get('build')!r}"
                    if isinstance(state, dict) else type(state).__name__)
            self._error(f"fmi3SetFMUState refused, the state is unchanged: it is a state of "
                        f"{what}, this is {self.modelName!r} build {BUILD_STAMP!r}")
            return
        problem = state_values_problem(self.VARIABLES, state.get("t"), state["values"])
        if problem is not None:
            self._error(f"fmi3SetFMUState refused, the state is unchanged: {problem}")
            return
        saved = (self.time, self._val, self._bad, self._initialized, self._extra_state())
        self._po = None
        self._vals = None
        try:
            self.time = float(state["t"])
            self._val = dict(state["values"])
            self._bad = dict(state["bad"])
            self._initialized = bool(state["initialized"])
            self._restore(state.get("extra") or {})
        except Exception as exc:  # noqa: BLE001 - never let pythonfmu3 see an exception
            self.time, self._val, self._bad, self._initialized, extra = saved
            self._restore(extra)
            self._error(f"fmi3SetFMUState refused, the state is unchanged: {exc}")

    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        return json.dumps(state).encode("utf-8")

    @staticmethod
    def _fmu_state_from_bytes(data: bytes):
        try:
            return json.loads(data.decode("utf-8"))
        except (UnicodeDecodeError, ValueError):
            return {"model": None}  # refused (logged) by fmi3SetFMUState


def slave_base(model: type, interface: str) -> type:
    """The base of one FMU's slave class: ``model`` (a model.Model) over
    ``Fmi3SlaveBase`` and pythonfmu3's ``CoSimulation`` ("cs") or ``ModelExchange``
    ("me")."""
    kind = {"cs": CoSimulation, "me": ModelExchange}[interface]

    class Base(model, Fmi3SlaveBase, kind):
        FMI_INTERFACES = (kind.__name__,)

    Base.__name__ = Base.__qualname__ = f"{model.__name__}Fmi3{interface.capitalize()}"
    return Base
