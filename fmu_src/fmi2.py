"""The FMI 2.0 adapter of the PMLM FMUs (pythonfmu): variables from the interface table,
status codes, the life cycle, FMU state; co-simulation and Model Exchange.

``slave_base(model, interface)`` puts a model of this folder (plant.py, ...) over the
adapter ``Fmi2Slave``; an FMU's slave module (written by pmlm_model.fmus.builder) is
``Fmi2Slave = slave_base(Plant, "cs")`` and ``class PMLMPlant(Fmi2Slave):`` (the line
pythonfmu's own binary looks for). The model's behaviour is model.py's and its own;
nothing here knows a model.

This file is bundled into every FMI 2.0 FMU under a private, content-stamped module
name; the ``from pythonfmu...``, ``from model import``, ``from pmlm_model import core``
and ``from pmlm_model.interfaces...`` imports below are rewritten to the stamped copies
at build time, and ``BUILD_STAMP`` is set to the build's hash, so an FMU never uses
whatever ``pmlm_model`` or ``pythonfmu`` the host process imported first.

No module-level mutable state: everything below is a constant, a function or a class.

The FMI 2.0 boundary, within what pythonfmu 0.7.0 allows (see docs/fmus.md,
"Errors"): ``do_step`` returning False is fmi2Discard, and a Python exception in
any callback is fmi2Error with the binary these FMUs carry on linux64, their own
(pmlm_model/fmus/native: the instance stays usable, so FMI 2.0's
recovery by fmi2SetFMUstate, fmi2Reset or fmi2FreeInstance works),
and fmi2Fatal with pythonfmu's own binary (win64: the instance is released and
unusable).
Every fault is first logged with status fmi2Error (category ``logStatusError``)
in a message naming the model, instance, time, variable and value. A call that
can never succeed raises ``FmiError`` after logging (fmi2Error); only a doStep
that a shorter step may still complete returns fmi2Discard (the master's
adaptive retry, docs/design.md "Co-simulation algorithms"):

- a non-finite input or parameter value, or one outside the table's min/max:
  the setter logs it and keeps the previous value (fmi2OK: pythonfmu's setters
  cannot fail selectively); exitInitializationMode and every doStep return
  fmi2Error until it is corrected; likewise an invalid parameter set, found by
  the core at exitInitializationMode (which returns fmi2Error);
- a call the FMU cannot honour (a fixed parameter or an output set after
  initialisation, an unknown value reference, an FMU state of another model or
  build): nothing changes and the next doStep returns fmi2Error;
- a doStep before exitInitializationMode, after terminate, with a step size
  that is not finite and > 0, or from a communication point that is not the
  FMU's current time: fmi2Error, nothing moves;
- m(t) <= 0 within the step, or an output that cannot be computed (an
  exception in the core, or a non-finite value): fmi2Error, the outputs keep
  their last finite values (never NaN; Model Exchange: NaN, so that the host's
  solver rejects that trial point);
- a doStep that a shorter step may complete (``_shorter_step_may_succeed``: the
  controller's measured y outside (y_min, y_max) after a trial step that left
  the bound, the plant's integrator giving up over a long step): fmi2Discard,
  nothing moves.

Model Exchange (``FMI_INTERFACES`` = ("ModelExchange",)): the continuous-time calls
are model.py's (set_time, the continuous states and their derivatives, the time
events of update_discrete_states), the rest is as for co-simulation.

Input and output derivatives (FMI 2.0 section 4.2.1), where the interface table's
``CAPABILITIES`` declares them: ``set_real_input_derivatives`` (canInterpolateInputs;
order 1 only: linear interpolation) keeps the rates of Real inputs for the next doStep,
which then uses and drops them (they are defined with respect to the beginning of a
communication step: after the step the inputs are held again unless set anew);
``get_real_output_derivatives`` (maxOutputDerivativeOrder) returns the rates of Real
outputs at the current point. A refused call (not declared, an unknown or wrong kind of
variable, an order not supported, a non-finite value) logs why and returns fmi2Error,
nothing changed.
"""

from __future__ import annotations

import json
import math

from model import (
    FmiError,
    ShorterStep,
    SlaveFailure,
    fixed_parameter,
    state_values_problem,
)
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability
from pythonfmu.fmi2slave import Fmi2Slave as _PythonFmuSlave
from pythonfmu.variables import Boolean, Integer, Real, String

from pmlm_model import core
from pmlm_model.interfaces.var import BOOLEAN, INPUT, INTEGER, OUTPUT, REAL, STRING, Var

#: The build's content hash (set by pmlm_model.fmus.builder when it bundles this file).
BUILD_STAMP = "unbundled"
#: Version of the FMU-state layout below.
STATE_FORMAT = 1

_TYPES = {REAL: Real, INTEGER: Integer, BOOLEAN: Boolean, STRING: String}
_PLACEHOLDER = {REAL: 0.0, INTEGER: 0, BOOLEAN: False, STRING: ""}
_STATE_KEYS = ("model", "build", "format", "t", "mode", "values", "bad", "init_error", "extra")
#: The fields of a state tuple made by ``Fmi2Slave._get_fmu_state``, after the slave's class.
_TUPLE_FIELDS = ("class", "model", "build", "format", "t", "mode", "values", "bad",
                 "init_error", "extra", "derivatives", "_po", "_vals", "_out_error",
                 "_out_retry")

#: Modes of an instance (FMI 2.0 co-simulation state machine, as far as it matters here).
INSTANTIATED, INITIALIZATION, STEP, TERMINATED = "instantiated", "initialization", "step", \
    "terminated"
#: Relative tolerance on currentCommunicationPoint against the FMU's time.
TIME_TOLERANCE = 1e-9
_INF = math.inf


def _state_dict(state: tuple) -> dict:
    """A state tuple of ``Fmi2Slave._get_fmu_state`` as the dict that is serialised (the
    keys of ``_STATE_KEYS`` and "derivatives")."""
    f = dict(zip(_TUPLE_FIELDS, state))
    out = {k: f[k] for k in _STATE_KEYS}
    out["bad"] = f["bad"] or {}
    out["derivatives"] = f["derivatives"] or {}
    return out


class Fmi2Slave(_PythonFmuSlave):
    """pythonfmu's Fmi2Slave plus the table-driven plumbing common to all PMLM FMUs.

    It keeps pythonfmu's name on purpose: pythonfmu's binary finds the model class by
    the regular expression ``class X(Fmi2Slave):`` in the slave module, the native one
    by the deepest class named Fmi2Slave in its MRO.

    The model (a ``model.Model`` before this class in the MRO, see ``slave_base``)
    gives the behaviour: ``INTERFACE``, ``_parameters()`` (read through ``_params()``,
    which builds it once), ``_initialize()``, ``_step(t, h)``, ``_compute_all()``,
    ``_fresh_outputs()``, ``_extra_state()`` / ``_restore(extra)`` and the rest.

    Cost model: the parameter object is built once (parameters are fixed after
    initialisation) and an FMU state keeps a reference to it, so a rollback
    (get/set of a state) neither rebuilds nor re-validates it. Each output is
    computed at most once per point (a doStep, an input change or a state
    restore makes a new point), together when the first of them is read (one core
    call for all), and a state keeps the
    outputs computed so far. ``get_real`` / ``set_real`` answer a whole array at
    once (value reference -> output slot / input name), without a Python call per
    variable; the per-variable getters and setters serve the other types and the
    rare cases (parameters, bounded inputs, unknown references).
    """

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        iface = self._interface()
        self.VARIABLES: tuple[Var, ...] = iface.VARIABLES
        start, stop, step = iface.DEFAULT_EXPERIMENT
        self.default_experiment = DefaultExperiment(start, stop, step)
        self.description = iface.DESCRIPTION
        self._val: dict[str, object] = {}
        self._bad: dict[str, str] = {}  # refused inputs/parameters -> message
        self._init_error: str | None = None
        self._refused: str | None = None  # a refused call: the next doStep is discarded
        outs = tuple(v for v in self.VARIABLES if v.causality == OUTPUT)
        n_out = self._n_out = len(outs)
        self._out_names = tuple(v.name for v in outs)
        self._out_real = tuple(v.type == REAL for v in outs)
        self._all_real = all(self._out_real)
        self._last = [_PLACEHOLDER[v.type] for v in outs]  # last finite value of each output
        #: the outputs at the current point (None: none computed; an entry None: not yet)
        self._vals: list | None = None
        self._out_error: str | None = None  # why an output at this point failed
        self._out_retry = False  # that failure may pass with a shorter step (fmi2Discard)
        self._last_error: str | None = None
        self._t = 0.0
        self._mode = INSTANTIATED
        self._initialized = False
        self._po = None  # the core's parameter object (built by _params())
        # value reference -> getter / setter, per FMI type
        self._get: dict[str, dict[int, object]] = {t: {} for t in _TYPES}
        self._set: dict[str, dict[int, object]] = {t: {} for t in _TYPES}
        self._names: dict[int, tuple[str, str]] = {}  # vr -> (name, type)
        # the array paths of get_real / set_real (one Python call per fmi2GetReal /
        # fmi2SetReal array, no per-variable call): value reference -> output slot in
        # _vals; -> the name of each Real input without min/max
        self._real_slot: dict[int, int] = {}
        self._real_input: dict[int, str] = {}
        i_out = 0
        for var in self.VARIABLES:
            cls = _TYPES[var.type]
            slot = i_out if var.causality == OUTPUT and var.type == REAL else None
            if var.causality == OUTPUT:
                getter = self._output_getter(i_out)
                setter = self._output_setter(var)
                i_out += 1
                sv = cls(
                    var.name,
                    causality=Fmi2Causality.output,
                    variability=Fmi2Variability.continuous
                    if var.type == REAL
                    else Fmi2Variability.discrete,
                    description=var.description,
                    getter=getter,
                    setter=setter,
                )
            else:
                self._val[var.name] = var.start
                getter = self._value_getter(var.name)
                setter = self._value_setter(var)
                if var.causality == INPUT:
                    causality = Fmi2Causality.input
                    variability = (
                        Fmi2Variability.continuous if var.type == REAL
                        else Fmi2Variability.discrete
                    )
                    initial = None
                else:
                    causality = Fmi2Causality.parameter
                    variability = Fmi2Variability.fixed
                    initial = Fmi2Initial.exact
                sv = cls(
                    var.name,
                    causality=causality,
                    variability=variability,
                    initial=initial,
                    description=var.description,
                    getter=getter,
                    setter=setter,
                )
            self.register_variable(sv, nested=False)
            vr = sv.value_reference
            self._get[var.type][vr] = getter
            self._set[var.type][vr] = setter
            self._names[vr] = (var.name, var.type)
            if slot is not None:
                self._real_slot[vr] = slot
            elif (var.causality == INPUT and var.type == REAL and var.min is None
                  and var.max is None):
                self._real_input[vr] = var.name
        assert i_out == n_out
        self._set_real = self._set[REAL]
        caps = getattr(iface, "CAPABILITIES", {})
        self._interpolates = bool(caps.get("canInterpolateInputs", False))
        self._max_order = int(caps.get("maxOutputDerivativeOrder", 0))
        #: Real input name -> its rate for the next doStep (set_real_input_derivatives)
        self._der: dict[str, float] = {}
        self._real_inputs = {v.name for v in self.VARIABLES
                             if v.causality == INPUT and v.type == REAL}
        self._out_position = {name: j for j, name in enumerate(self._out_names)}
        #: an output that cannot be computed: its last finite value (co-simulation) or NaN
        #: (Model Exchange: the host's solver rejects that trial point)
        self._hold = "ModelExchange" not in self.FMI_INTERFACES
        self._invalidate()

    # -- variable access -------------------------------------------------------

    def _value_getter(self, name: str):
        return lambda: self._val[name]


    def _value_setter(self, var: Var):
        is_input = var.causality == INPUT

        def setter(value):
            if not is_input and self._mode in (STEP, TERMINATED):
                self._refuse(fixed_parameter(var.name, value, self._val[var.name]))
                return
            self._set_value(var, value)

        return setter

    def _output_getter(self, i: int):
        def getter():
            vals = self._vals
            if vals is not None:
                v = vals[i]
                if v is not None:
                    return v
            return self._output(i)

        return getter

    def _output_setter(self, var: Var):
        def setter(value):
            self._refuse(f"output {var.name} cannot be set (value {value!r} refused)")

        return setter

    def _output(self, i: int):
        """Output ``i`` at the current point, computed now with the others not yet
        computed (once per point).

        A failure (an exception or a non-finite value) is logged once; the
        outputs keep their last finite values and doStep is refused at this point.
        """
        vals = self._vals
        if vals is None:
            vals = self._new_point()
        if vals[i] is not None:
            return vals[i]
        try:
            new = self._compute_all()
        except core.PMLMError as exc:
            self._out_retry = self._shorter_step_may_succeed(exc)
            return self._fail_output(vals, i, str(exc))
        except Exception as exc:  # noqa: BLE001 - never let pythonfmu see an exception
            self._out_retry = False
            return self._fail_output(
                vals, i, f"computing output {self._out_names[i]} failed: {exc!r}")
        last = self._last
        if (self._all_real and len(new) == self._n_out and vals.count(None) == self._n_out
                and math.isfinite(sum(new))):
            # the common case: none computed yet, every value finite (a finite sum: no NaN,
            # no infinity among them), as the loop below would find
            vals[:] = new
            last[:] = new
            return vals[i]
        bad = None
        real = self._out_real
        for j, x in enumerate(new):
            if vals[j] is not None:
                continue
            if real[j] and not math.isfinite(x):
                bad = bad or f"output {self._out_names[j]} = {x!r} is not a finite number"
                x = last[j] if self._hold else math.nan
            else:
                last[j] = x
            vals[j] = x
        if bad is not None:
            self._out_retry = False
            self._out_error = self._error(bad)
        return vals[i]

    def _new_point(self) -> list:
        """The outputs of a new point, none computed but what ``_fresh_outputs`` knows."""
        vals = self._vals = self._fresh_outputs()
        self._out_error = None
        self._out_retry = False
        return vals

    def _fail_output(self, vals: list, i: int, msg: str):
        for j in range(self._n_out):
            if vals[j] is None:
                vals[j] = self._last[j] if self._hold or not self._out_real[j] else math.nan
        self._out_error = self._error(msg)
        return vals[i]

    def _output_now(self, i: int):
        """Output ``i`` at the current point (held where it cannot be computed)."""
        vals = self._vals
        v = vals[i] if vals is not None else None
        return v if v is not None else self._output(i)

    def _output_value(self, i: int):
        """Output ``i`` at the current point; raise ShorterStep (a shorter step may pass)
        or SlaveFailure if the outputs cannot be computed there."""
        x = self._output_now(i)
        if self._out_error is not None:
            raise (ShorterStep if self._out_retry else SlaveFailure)(
                f"the outputs cannot be computed: {self._out_error}")
        return x

    def _error(self, exc: object) -> str:
        """Log an fmi2Error message naming the model, instance, time and the fault."""
        msg = f"{self.modelName} '{self.instance_name}' at t = {self._t!r} s: {exc}"
        self.log(msg, Fmi2Status.error, "logStatusError")
        self._last_error = msg
        return msg

    def _fail(self, what: object, call: str = "doStep") -> None:
        """Log ``what`` as an fmi2Error message and raise FmiError: ``call`` returns
        fmi2Error."""
        self._error(what)
        raise FmiError(f"{self.modelName} '{self.instance_name}': {call} failed") from None

    def _refuse(self, what: str) -> None:
        """Log a refused call; the next doStep returns fmi2Discard."""
        self._refused = self._error(what)

    def _warning(self, msg: str) -> None:
        self.log(
            f"{self.modelName} '{self.instance_name}' at t = {self._t!r} s: {msg}",
            Fmi2Status.warning,
            "logStatusWarning",
        )

    # -- FMI get/set by value reference (unknown or mistyped references refused) --

    def _unknown(self, call: str, vr: int, kind: str) -> None:
        known = self._names.get(vr)
        what = (f"variable {known[0]} (value reference {vr}) is {known[1]}, not {kind}"
                if known else f"no variable has value reference {vr!r}")
        self._refuse(f"fmi2{call}{kind}: {what}")

    def _getter(self, kind: str, vrs):
        table = self._get[kind]
        try:
            return [table[vr]() for vr in vrs]
        except (KeyError, TypeError):
            out = []
            for vr in vrs:
                g = table.get(vr) if isinstance(vr, int) else None
                if g is None:
                    self._unknown("Get", vr, kind)
                    out.append(_PLACEHOLDER[kind])
                else:
                    out.append(g())
            return out

    def _setter(self, kind: str, vrs, values) -> None:
        table = self._set[kind]
        for vr, value in zip(vrs, values):
            s = table.get(vr) if isinstance(vr, int) else None
            if s is None:
                self._unknown("Set", vr, kind)
            else:
                s(value)

    def get_real(self, vrs):
        vals = self._vals
        if vals is None:
            vals = self._new_point()
        slot = self._real_slot
        try:  # the per-step path: Real outputs only, by slot
            out = [vals[slot[vr]] for vr in vrs]
        except (KeyError, TypeError):  # an input, a parameter or not a Real
            return self._getter(REAL, vrs)
        if None in out:  # not computed yet at this point: the first computes (or fills) all
            self._output(slot[vrs[out.index(None)]])
            vals = self._vals
            return [vals[slot[vr]] for vr in vrs]
        return out

    def get_integer(self, vrs):
        return self._getter(INTEGER, vrs)

    def get_boolean(self, vrs):
        return self._getter(BOOLEAN, vrs)

    def get_string(self, vrs):
        return self._getter(STRING, vrs)

    def set_real(self, vrs, values):
        fast = self._real_input
        val = self._val
        bad = self._bad
        isfinite = math.isfinite
        for vr, value in zip(vrs, values):
            entry = fast.get(vr) if type(vr) is int else None
            if entry is None:  # a parameter, a bounded input, an output or unknown
                s = self._set_real.get(vr) if isinstance(vr, int) else None
                if s is None:
                    self._unknown("Set", vr, REAL)
                else:
                    s(value)
                continue
            name = entry  # the per-step path: what _value_setter's setter does
            if type(value) is not float:
                try:
                    value = float(value)
                except (TypeError, ValueError):
                    self._set_real[vr](value)  # logged as refused there
                    continue
            if not isfinite(value):
                bad[name] = self._error(f"input {name} = {value!r} is not a finite number")
                continue
            if bad:
                bad.pop(name, None)
            val[name] = value
            self._vals = None  # a new point

    def set_integer(self, vrs, values):
        self._setter(INTEGER, vrs, values)

    def set_boolean(self, vrs, values):
        self._setter(BOOLEAN, vrs, values)

    def set_string(self, vrs, values):
        self._setter(STRING, vrs, values)

    # -- input and output derivatives (FMI 2.0 section 4.2.1) ---------------------

    def _derivative_refs(self, call: str, vrs, orders, allowed, max_order: int) -> list[str]:
        """The variable names of ``vrs``, each in ``allowed`` with an order in
        1..max_order; otherwise log why and raise FmiError (``call`` returns fmi2Error)."""
        names = []
        for vr, order in zip(vrs, orders):
            known = self._names.get(vr) if isinstance(vr, int) else None
            if known is None or known[0] not in allowed:
                what = (f"variable {known[0]} (value reference {vr}) is not a Real "
                        f"{'input' if allowed is self._real_inputs else 'output'}" if known
                        else f"no variable has value reference {vr!r}")
                self._fail(f"{call}: {what}", call)
            if not (isinstance(order, int) and 1 <= order <= max_order):
                self._fail(f"{call}: order {order!r} of {known[0]} is not supported (this FMU "
                           f"provides order 1{f' to {max_order}' if max_order > 1 else ''})",
                           call)
            names.append(known[0])
        if len(names) != len(vrs) or len(orders) != len(vrs):
            self._fail(f"{call}: {len(vrs)} value references, {len(orders)} orders", call)
        return names

    def set_real_input_derivatives(self, vrs, orders, values):
        """fmi2SetRealInputDerivatives: the rates of Real inputs over the next doStep."""
        call = "fmi2SetRealInputDerivatives"
        if not self._interpolates:
            self._fail(f"{call}: this FMU does not interpolate its inputs "
                       "(canInterpolateInputs is false)", call)
        if self._mode not in (INITIALIZATION, STEP):
            when = "after terminate" if self._mode == TERMINATED else "before initialisation"
            self._fail(f"{call} called {when}", call)
        names = self._derivative_refs(call, vrs, orders, self._real_inputs, 1)
        rates = []
        for name, value in zip(names, values):
            value = float(value)
            if not math.isfinite(value):
                self._fail(f"{call}: the rate of input {name} = {value!r} is not a finite "
                           "number", call)
            rates.append(value)
        der = self._der
        for name, value in zip(names, rates):
            if value == 0.0:
                der.pop(name, None)
            else:
                der[name] = value

    def get_real_output_derivatives(self, vrs, orders) -> list[float]:
        """fmi2GetRealOutputDerivatives: the rates of Real outputs at the current point."""
        call = "fmi2GetRealOutputDerivatives"
        if self._max_order < 1:
            self._fail(f"{call}: this FMU provides no output derivatives "
                       "(maxOutputDerivativeOrder is 0)", call)
        if self._mode != STEP:
            when = ("after terminate" if self._mode == TERMINATED
                    else "before exitInitializationMode")
            self._fail(f"{call} called {when}", call)
        names = self._derivative_refs(call, vrs, orders, self._out_position, self._max_order)
        if self._vals is not None and self._out_error is not None:
            self._fail(f"{call}: the outputs cannot be computed: {self._out_error}", call)
        try:
            rates = self._output_rates_of(names)
        except core.PMLMError as exc:
            self._fail(f"{call}: {exc}", call)
        except Exception as exc:  # noqa: BLE001 - never let pythonfmu see an exception
            self._fail(f"{call} failed: {exc!r}", call)
        out = []
        for name, x in zip(names, rates):
            if not math.isfinite(x):
                self._fail(f"{call}: the rate of output {name} = {x!r} is not a finite number",
                           call)
            out.append(x)
        return out

    # -- what the models use -------------------------------------------------------

    def _invalidate(self) -> None:
        """A parameter changed: drop the parameter object (rebuilt on next use)."""
        self._po = None

    # -- FMI callbacks -----------------------------------------------------------

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self._t = float(start_time)
        self._vals = None
        if not math.isfinite(self._t):
            self._bad["startTime"] = self._error(f"startTime = {self._t!r} is not finite")
            self._t = 0.0

    def enter_initialization_mode(self):
        if self._mode == INSTANTIATED:
            self._set_mode(INITIALIZATION)

    def exit_initialization_mode(self):
        self._init_error = None
        self._vals = None
        try:
            self._invalidate()
            self._initialize()
        except core.PMLMError as exc:
            self._init_error = self._error(exc)
        except Exception as exc:  # noqa: BLE001 - never let pythonfmu see an exception
            self._init_error = self._error(f"initialisation failed: {exc!r}")
        self._set_mode(STEP)
        if self._init_error is not None or self._bad:
            raise FmiError(f"{self.modelName} '{self.instance_name}': exitInitializationMode "
                           "failed")

    def terminate(self):
        self._set_mode(TERMINATED)

    def _set_mode(self, mode: str) -> None:
        self._mode = mode
        #: initialised successfully: the state is the one _initialize set up
        self._initialized = mode in (STEP, TERMINATED) and self._init_error is None

    def _step_refusal(self, t: float, h: float) -> str | None:
        """Why this doStep cannot run (None: it can); ``_out_retry`` says whether a
        shorter step may (an output failure only)."""
        if self._mode != STEP:
            return ("doStep called before exitInitializationMode" if self._mode != TERMINATED
                    else "doStep called after terminate")
        if not (math.isfinite(h) and h > 0.0):
            return f"communicationStepSize = {h!r} s is not a finite value > 0"
        now = self._t
        if not abs(t - now) <= TIME_TOLERANCE * max(1.0, abs(now)):
            return (f"currentCommunicationPoint = {t!r} s is not the FMU's current time "
                    f"{now!r} s")
        if self._refused is not None:
            msg, self._refused = self._refused, None
            return msg
        pending = self._init_error or next(iter(self._bad.values()), None)
        if pending is not None:
            return pending
        if self._vals is not None and self._out_error is not None:
            return self._out_error
        return None

    def do_step(self, current_time, step_size):
        t = current_time if type(current_time) is float else float(current_time)
        h = step_size if type(step_size) is float else float(step_size)
        now = self._t
        a_now = -now if now < 0.0 else now  # abs(now), max(1.0, .) without builtin calls
        d = t - now
        if not (self._mode == STEP and 0.0 < h < _INF and self._refused is None
                and self._init_error is None and not self._bad and self._out_error is None
                and (-d if d < 0.0 else d) <= TIME_TOLERANCE * (a_now if a_now > 1.0 else 1.0)):
            refusal = self._step_refusal(t, h)  # the slow path: find out why
            if refusal is not None:
                if refusal is self._out_error and self._out_retry:
                    self._error(f"doStep({t!r}, {h!r}) discarded: {refusal}")
                    return False
                self._fail(f"doStep({t!r}, {h!r}) refused: {refusal}")
        self._t = t
        try:
            self._step(t, h)
        except core.PMLMError as exc:
            if self._shorter_step_may_succeed(exc):
                self._error(f"doStep({t!r}, {h!r}) discarded: {exc}")
                return False
            self._fail(exc)
        except Exception as exc:  # noqa: BLE001 - never let pythonfmu see an exception
            self._fail(f"doStep failed: {exc!r}")
        self._t = t + h
        if self._der:  # the rates held for this step only (FMI 2.0 section 4.2.1)
            self._der = {}
        if self.TIME_DEPENDENT_OUTPUTS:
            self._vals = self._out_error = None
        self._last_error = None
        return True

    # -- FMU state --------------------------------------------------------------
    #
    # A state made here is a tuple (``_get_fmu_state``; its fields are ``_TUPLE_FIELDS``):
    # the slave's class (the model of this build in this process), the plain JSON-able
    # values, and, never serialised, the parameter object and the outputs at that
    # point, so restoring it neither rebuilds the parameter object nor recomputes the
    # outputs, and copies only what the instance changes in place (the variables'
    # values, the refused ones, the outputs, the input rates). Serialised, it is the
    # dict of ``_STATE_KEYS`` (and "derivatives"); a deserialised state is checked and
    # rebuilt.

    def _get_fmu_state(self):
        vals = self._vals
        bad, der = self._bad, self._der
        return (self.__class__, self.modelName, BUILD_STAMP, STATE_FORMAT, self._t, self._mode,
                {**self._val}, {**bad} if bad else None, self._init_error, self._extra_state(),
                {**der} if der else None, self._po, None if vals is None else [*vals],
                self._out_error, self._out_retry)

    def _state_problem(self, state) -> str | None:
        """Why ``state`` cannot be restored into this instance (None: it can)."""
        if type(state) is tuple and len(state) == len(_TUPLE_FIELDS):
            # made in this process by another model, build or copy of the class
            fields = dict(zip(_TUPLE_FIELDS, state))
            return self._other_build(fields) or (
                "it was made by another copy of this FMU's slave class")
        if not isinstance(state, dict) or any(k not in state for k in _STATE_KEYS):
            return "it is not an FMU state of this FMU (keys missing)"
        other = self._other_build(state)
        if other is not None:
            return other
        if "_po" in state and isinstance(state.get("_out"), tuple):
            return None  # made by _get_fmu_state of this build in this process
        values = state["values"]
        if not isinstance(values, dict) or set(values) != set(self._val):
            return "its variables are not this FMU's"
        if state["mode"] not in (INSTANTIATED, INITIALIZATION, STEP, TERMINATED):
            return f"its mode {state['mode']!r} is unknown"
        return state_values_problem(self.VARIABLES, state["t"], values)

    def _other_build(self, state: dict) -> str | None:
        """Why a state (by its model, build and format) is not this FMU's (None: it is)."""
        if (state["model"], state["build"], state["format"]) != (
                self.modelName, BUILD_STAMP, STATE_FORMAT):
            return (f"it is an FMU state of {state['model']!r} build {state['build']!r} "
                    f"(format {state['format']!r}), this is {self.modelName!r} build "
                    f"{BUILD_STAMP!r} (format {STATE_FORMAT})")
        return None

    def _set_fmu_state(self, state):
        if type(state) is tuple and state[0] is self.__class__:
            # the rollback path: a state this model of this build made in this process
            (_, _, _, _, self._t, mode, values, bad, init_error, extra, der, self._po, vals,
             self._out_error, self._out_retry) = state
            self._val = {**values}
            self._bad = {**bad} if bad else {}
            self._init_error = init_error
            self._set_mode(mode)
            self._last_error = None
            self._vals = None if vals is None else [*vals]
            self._der = {**der} if der else {}
            self._restore(extra)
            return
        problem = self._state_problem(state)
        if problem is not None:
            self._refuse(f"fmi2SetFMUstate refused, the state is unchanged: {problem}")
            return
        saved = (self._t, self._mode, self._val, self._bad, self._init_error, self._po,
                 self._vals, self._out_error, self._out_retry, self._der)
        saved_extra = self._extra_state()
        try:
            self._t = float(state["t"])
            self._val = dict(state["values"])
            self._bad = dict(state["bad"])
            self._init_error = state["init_error"]
            self._set_mode(state["mode"])
            self._last_error = None
            der = state.get("derivatives", {})  # absent in states of earlier builds
            if not (isinstance(der, dict) and set(der) <= self._real_inputs):
                raise ValueError(f"its input derivatives {der!r} are not this FMU's")
            self._der = {k: float(x) for k, x in der.items()}
            if isinstance(state.get("_out"), tuple):
                self._po = state["_po"]
                vals, self._out_error, self._out_retry = state["_out"]
                self._vals = None if vals is None else list(vals)
            else:
                self._po = None
                self._vals = self._out_error = None
                self._out_retry = False
            self._restore(state["extra"])
        except Exception as exc:  # noqa: BLE001 - never let pythonfmu see an exception
            (self._t, mode, self._val, self._bad, self._init_error, self._po, self._vals,
             self._out_error, self._out_retry, self._der) = saved
            self._set_mode(mode)
            self._restore(saved_extra)
            self._refuse(f"fmi2SetFMUstate refused, the state is unchanged: {exc!r}")

    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        if type(state) is tuple:
            state = _state_dict(state)
        return json.dumps({k: v for k, v in state.items() if not k.startswith("_")}).encode(
            "utf-8")

    @staticmethod
    def _fmu_state_from_bytes(data: bytes):
        """Parse a serialised state; bytes that are not one raise (pythonfmu: fmi2Fatal)."""
        try:
            return json.loads(data.decode("utf-8"))
        except (UnicodeDecodeError, ValueError) as exc:
            raise ValueError(f"these {len(data)} bytes are not a serialized PMLM FMU state: "
                             f"{exc}") from None


def slave_base(model: type, interface: str) -> type:
    """The base of one FMU's slave class: ``model`` (a model.Model) over ``Fmi2Slave``,
    serving the FMI 2.0 ``interface`` "cs" (CoSimulation) or "me" (ModelExchange)."""
    served = {"cs": ("CoSimulation",), "me": ("ModelExchange",)}[interface]

    class Base(model, Fmi2Slave):
        FMI_INTERFACES = served

    Base.__name__ = Base.__qualname__ = f"{model.__name__}Fmi2{interface.capitalize()}"
    return Base
