"""What every PMLM FMU model has, whatever the FMI standard and interface.

The four models (plant.py, controller.py, trajectory.py, disturbance.py) subclass
``Model``; the standards' adapters (fmi2.py over pythonfmu, fmi3.py over pythonfmu3)
hold the variables, the status codes, the FMU-state plumbing and the life cycle. The
slave class of one FMU is the model over an adapter, in that order (``slave_base`` of
fmi2.py / fmi3.py; the builder writes the two lines of each FMU's slave module), so a
model's hooks below come before anything of the adapter's.

No FMI library is imported here and no equation lives here: the models call ``core``.

What a model may use of its adapter: ``self._val`` (the value of each input and
parameter by name), ``self._t`` (the FMU's time), ``self._initialized``,
``self._params()`` (the parameter object of ``_parameters``, built once),
``self._der`` (the rates of Real inputs for the next step, input derivatives),
``self._vals = None`` (a new point: the outputs are computed anew),
``self._output_value(i)`` (output ``i`` at the current point; raise
``core.PMLMError`` if the outputs cannot be computed there), ``self._error(what)``
(log an error, return the message), ``self._fail(what, call)`` (log, then make
``call`` fail) and ``self._warning(msg)``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from pmlm_model import core
from pmlm_model.interfaces.var import BOOLEAN, INPUT, INTEGER, REAL, STRING, Var


class FmiError(Exception):
    """Raised from an FMI callback once its reason is logged: the call returns fmi2Error /
    fmi3Error (pythonfmu's prebuilt binaries: Fatal). ``reason_logged`` tells the
    project's native binary to log nothing more; pythonfmu's binaries log the repr after
    the reason, so it is short."""

    reason_logged = True

    def __repr__(self) -> str:
        return f"{self.args[0]} (the reason is the error message logged before this one)"


class SlaveFailure(core.PMLMError):
    """A failure found by the FMU itself (a non-finite input, state or result)."""


class ShorterStep(SlaveFailure):
    """A step failure that a shorter communication step may avoid (fmi2Discard /
    fmi3Discard)."""


class DiscreteStates(NamedTuple):
    """The result of an event update (fmi2NewDiscreteStates / fmi3UpdateDiscreteStates),
    with pythonfmu3's field names and order."""

    discreteStateNeedsUpdate: bool = False
    terminateSimulation: bool = False
    nominalsOfContinuousStatesChanged: bool = False
    valuesOfContinuousStatesChanged: bool = False
    nextEventTimeDefined: bool = False
    nextEventTime: float = 0.0


_CONVERT = {REAL: float, INTEGER: int, BOOLEAN: bool, STRING: str}


def checked_value(var: Var, value):
    """``value`` for input or parameter ``var``, converted to its type and checked: finite
    (Real) and within the table's min/max (declared in modelDescription.xml). Raise
    SlaveFailure, core.ParameterError, TypeError or ValueError, with the same message in
    every variant."""
    if var.type == REAL:
        value = float(value)
        if not math.isfinite(value):
            kind = "input" if var.causality == INPUT else "parameter"
            raise SlaveFailure(f"{kind} {var.name} = {value!r} is not a finite number")
    else:
        value = _CONVERT[var.type](value)
    if var.min is not None and value < var.min:
        raise core.ParameterError(var.name, value, f"a value >= {var.min!r} (its min)")
    if var.max is not None and value > var.max:
        raise core.ParameterError(var.name, value, f"a value <= {var.max!r} (its max)")
    return value


def state_values_problem(variables, t, values: dict) -> str | None:
    """Why the time and the input and parameter ``values`` of an FMU state to restore are
    refused (None: they pass the setters' checks, ``checked_value``, as every value an
    instance holds does)."""
    if not (isinstance(t, (int, float)) and math.isfinite(t)):
        return f"its time {t!r} is not a finite number"
    for var in variables:
        if var.name in values:
            try:
                checked_value(var, values[var.name])
            except (core.PMLMError, TypeError, ValueError) as exc:
                return f"its {exc}"
    return None


def fixed_parameter(name: str, value, current) -> str:
    """Why a parameter set after initialisation is refused."""
    return (f"parameter {name} is fixed: it cannot be set after exitInitializationMode "
            f"(value {value!r} refused, {name} stays {current!r})")


def next_breakpoint(points, t: float) -> float | None:
    """The first of ``points`` after ``t`` (beyond a relative 1e-12), None if none."""
    later = [p for p in points if p > t + 1e-12 * max(1.0, abs(t))]
    return min(later) if later else None


class Model:
    """The behaviour of one FMU: parameters, initialisation, step, outputs, states, events.

    A model sets ``INTERFACE`` (a module of pmlm_model.interfaces: MODEL_NAME,
    DESCRIPTION, DEFAULT_EXPERIMENT, VARIABLES) and implements ``_parameters()`` and
    ``_compute_all()``; the rest has defaults.
    """

    INTERFACE = None  #: the interface module of pmlm_model.interfaces
    #: the FMI interface types the slave class serves (set by the adapters' slave_base)
    FMI_INTERFACES: tuple[str, ...] = ("CoSimulation",)
    author = "pmlm_model"
    license = "MIT"
    #: False if the outputs depend on the inputs and parameters only (not on time or state)
    TIME_DEPENDENT_OUTPUTS = True
    #: (state output, its derivative output) pairs, in state order (Model Exchange)
    STATES: tuple[tuple[str, str], ...] = ()
    #: nominal magnitude of each state (the tolerances' scale)
    NOMINALS: tuple[float, ...] = ()
    #: output name -> the states it depends on (ModelStructure); absent: all states
    STATE_DEPENDS: dict[str, tuple[str, ...]] = {}

    def _interface(self):
        """The interface module, checked against the slave class's name (the FMU's)."""
        iface = self.INTERFACE
        if self.modelName != iface.MODEL_NAME:
            raise TypeError(f"class {self.modelName} implements {iface.MODEL_NAME}")
        return iface

    def _params(self):
        """The core's parameter object of ``_parameters``, built and validated once per
        parameter set (raise core.PMLMError)."""
        po = self._po
        if po is None:
            po = self._po = self._parameters()
        return po

    def _set_value(self, var: Var, value) -> None:
        """Set input or parameter ``var`` (the adapters' setters, once it may be set): a
        value ``checked_value`` refuses is logged and kept in ``_bad`` (the previous value
        stays; initialisation and steps are refused while it is there)."""
        try:
            value = checked_value(var, value)
        except (core.PMLMError, TypeError, ValueError) as exc:
            self._bad[var.name] = self._error(exc)
            return
        self._bad.pop(var.name, None)
        self._val[var.name] = value
        self._vals = None  # a new point
        if var.causality != INPUT:
            self._po = None  # the parameter object is built anew

    # -- hooks -------------------------------------------------------------------------

    def _parameters(self):
        """Build and validate the core's parameter object from ``self._val``."""
        raise NotImplementedError

    def _initialize(self) -> None:
        """Validate the parameters and set the initial state (raise core.PMLMError)."""
        self._params()

    def _step(self, t: float, h: float) -> None:
        """Advance from t to t + h (co-simulation; raise core.PMLMError and leave the state
        unchanged then)."""

    def _shorter_step_may_succeed(self, exc: Exception) -> bool:
        """True if the failure ``exc`` of a step or of an output may pass with a shorter
        communication step from the same state (Discard), False if no step can (Error)."""
        return isinstance(exc, ShorterStep)

    def _compute_all(self) -> tuple:
        """Every output at the current point, in table order (raise core.PMLMError)."""
        raise NotImplementedError

    def _fresh_outputs(self) -> list:
        """The outputs of a new point known before any is computed (None: not yet)."""
        return [None] * len(self._out_names)

    def _output_rates(self) -> tuple:
        """The time derivative of every output at the current point, in table order
        (maxOutputDerivativeOrder >= 1; raise core.PMLMError)."""
        raise NotImplementedError

    def _output_rates_of(self, names: list[str]) -> list[float]:
        """The time derivatives of the outputs ``names`` at the current point (default:
        picked from ``_output_rates``; a model may compute fewer)."""
        rates = self._output_rates()
        position = self._out_position
        return [rates[position[n]] for n in names]

    def _rate(self, name: str, default: float = 0.0) -> float:
        """The rate of input ``name`` for the next step (``default`` if none was set)."""
        return self._der.get(name, default)

    def _state_values(self) -> list[float]:
        """The continuous states at this point (STATES order)."""
        return []

    def _derivatives(self) -> list[float]:
        """The derivatives of the continuous states at this point (raise core.PMLMError)."""
        return []

    def _next_event(self, t: float) -> float | None:
        """The first time event after ``t`` (a discontinuity in time), None if none."""
        return None

    def _extra_state(self) -> dict:
        """What an FMU state carries besides the variables (JSON-able)."""
        return {}

    def _restore(self, extra: dict) -> None:
        """Take back what ``_extra_state`` gave."""

    # -- Model Exchange: the continuous-time calls, the same in FMI 2.0 and 3.0 -------

    def set_time(self, time) -> None:
        """fmi2SetTime / fmi3SetTime: the time of the next evaluations."""
        t = float(time)
        if not math.isfinite(t):
            self._error(f"setTime({t!r}) refused: not a finite time")
            return
        if t != self._t:
            self._t = t
            self._vals = None

    def get_number_of_continuous_states(self) -> int:
        return len(self.STATES)

    def get_continuous_states(self) -> list[float]:
        return list(self._state_values())

    def set_continuous_states(self, values) -> None:
        """The host's states (a wrong count or a non-finite value: refused, logged)."""
        x = [float(v) for v in values]
        if len(x) != len(self.STATES) or not all(math.isfinite(v) for v in x):
            self._error(f"setContinuousStates({x!r}) refused: {len(self.STATES)} finite "
                        "values expected")
            return
        self._x = x
        self._vals = None

    def get_continuous_state_derivatives(self) -> list[float]:
        """The states' derivatives; the call fails (logged) where they cannot be computed."""
        call = "getting the state derivatives"
        if not self.STATES:
            return []
        try:
            dx = [float(d) for d in self._derivatives()]
        except core.PMLMError as exc:
            self._fail(exc, call)
        if not all(math.isfinite(d) for d in dx):
            self._fail(f"the state derivatives {dx!r} are not finite", call)
        return dx

    def get_nominals_of_continuous_states(self, size: int | None = None) -> list[float]:
        n = len(self.STATES) if size is None else size
        return list(self.NOMINALS) if self.NOMINALS else [1.0] * n

    def get_number_of_event_indicators(self) -> int:
        return 0

    def get_event_indicators(self) -> list[float]:
        return []

    def update_discrete_states(self) -> DiscreteStates:
        """An event update: nothing jumps; the next time event, if any."""
        nxt = self._next_event(self._t) if self._initialized else None
        return DiscreteStates(nextEventTimeDefined=nxt is not None,
                              nextEventTime=nxt if nxt is not None else 0.0)
