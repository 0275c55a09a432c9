"""The Model Exchange bindings of the master: one FMU instance, FMI 3.0 (``MEInstance``)
or FMI 2.0 (``ME2Instance``, the same calls by their FMI 2.0 names).

Beside cs_instance.py (FMI 2.0 co-simulation). fmpy's ``FMU3Model`` / ``FMU2Model`` wrappers
check every status and raise ``FMICallException`` on an Error or worse; the instance
turns that into FMUCallError naming the instance, the call, the time and the FMU's last
logged messages (its logger callback feeds the system's FmuLog, fmu_log.py).
"""

from __future__ import annotations

import ctypes
import math
from pathlib import Path
from typing import Any

from fmpy.fmi2 import FMU2Model
from fmpy.fmi3 import FMU3Model

from ..errors import FMUCallError, FmuFileError, RunFailure
from .fmu_log import STATUS, FmuLog
from .unpacked import model_description


class MEInstance:
    """One FMI 3.0 Model Exchange instance: the calls the model-exchange algorithm makes.

    ``outputs``/``inputs``: Float64 outputs and the inputs, in modelDescription order;
    ``n_states``: its continuous states.
    """

    FMI_VERSION = "3.0"
    #: the standard's Real type in modelDescription.xml
    REAL = "Float64"
    #: the names of the calls (in error messages)
    CALLS = {"get_x": "fmi3GetContinuousStates", "nominals": "fmi3GetNominalsOfContinuousStates",
             "set_x": "fmi3SetContinuousStates", "get_dx": "fmi3GetContinuousStateDerivatives",
             "set_real": "fmi3SetFloat64", "get_real": "fmi3GetFloat64"}
    MODEL = FMU3Model

    def __init__(self, name: str, type_name: str, fmu_path: Path, unzip_dir: str,
                 log: FmuLog) -> None:
        self.name, self.type, self.path = name, type_name, fmu_path
        self.md = model_description(fmu_path)
        if self.md.fmiVersion != self.FMI_VERSION or self.md.modelExchange is None:
            raise FmuFileError(fmu_path, f"it is not an FMI {self.FMI_VERSION} Model Exchange "
                               "FMU")
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.outputs = [v.name for v in self.md.modelVariables
                        if v.causality == "output" and v.type == self.REAL]
        self.inputs = [v.name for v in self.md.modelVariables if v.causality == "input"]
        self.n_states = self.md.numberOfContinuousStates
        self._fmu = self.MODEL(guid=self.md.guid, unzipDirectory=unzip_dir,
                               modelIdentifier=self.md.modelExchange.modelIdentifier,
                               instanceName=name)
        self._log = log
        self._callback = None
        self.next_event: float | None = None

    def vr(self, name: str) -> int:
        return self.vars[name].valueReference

    def unit(self, name: str) -> str:
        v = self.vars[name]
        declared = v.declaredType.unit if v.declaredType is not None else None
        return v.unit or declared or "1"

    def _error(self, call: str, t: float, exc: Exception) -> FMUCallError:
        what = str(exc)
        status = 4 if "(fatal)" in what else 2 if "(discard)" in what else 3
        text = self._log.text(self.name) or what
        return FMUCallError(RunFailure(self.name, call, t, STATUS[status], text))

    def call(self, call: str, t: float, fn, *args) -> Any:
        """fmpy's wrapper ``fn(*args)``; FMUCallError on fmi3Error or worse."""
        try:
            return fn(*args)
        except Exception as exc:  # noqa: BLE001 - fmpy raises FMICallException / Exception
            raise self._error(call, t, exc) from None

    def instantiate(self) -> None:
        """fmi3InstantiateModelExchange, its messages into the system's log."""
        log, name = self._log, self.name

        def message(_env, status, _category, text):
            log.add(name, int(status), text.decode("utf-8", "replace") if text else "")

        self._callback = message
        try:
            self._fmu.instantiate(loggingOn=True, logMessage=message)
        except Exception as exc:  # noqa: BLE001 - fmpy raises plain Exception
            logged = log.text(name, min_status=0)
            raise FmuFileError(self.path, f"fmi3InstantiateModelExchange of {name} failed: "
                               f"{exc}" + (f"; it logged: {logged}" if logged else "")) from None
        c, f = self._fmu.component, self._fmu
        self._vr1 = (ctypes.c_uint32 * 1)()
        self.set_time = f.setTime
        self._set_f64 = f.fmi3SetFloat64
        self._get_f64 = f.fmi3GetFloat64
        self._set_x = f.fmi3SetContinuousStates
        self._get_dx = f.fmi3GetContinuousStateDerivatives
        self._c = c

    def set_value(self, name: str, value: Any, t: float) -> None:
        """Set one variable of any type (parameters, start values)."""
        var = self.vars[name]
        f, vr = self._fmu, [var.valueReference]
        setter = {"Float64": lambda: f.setFloat64(vr, [float(value)]),
                  "Int32": lambda: f.setInt32(vr, [int(value)]),
                  "Int64": lambda: f.setInt64(vr, [int(value)]),
                  "Enumeration": lambda: f.setInt64(vr, [int(value)]),
                  "Boolean": lambda: f.setBoolean(vr, [bool(value)]),
                  "String": lambda: f.setString(vr, [str(value)])}[var.type]
        before = len(self._log.recent.get(self.name, ()))
        self.call(f"fmi3Set{var.type}({name})", t, setter)
        new = list(self._log.recent.get(self.name, ()))[before:]
        if any(status >= 3 for status, _ in new):  # refused (logged): the value did not change
            raise FMUCallError(RunFailure(self.name, f"fmi3Set{var.type}({name})", t, "error",
                                        self._log.text(self.name)))

    def _discrete_update(self, t: float) -> None:
        f = self._fmu
        need = True
        while need:
            need, terminate, _, _, defined, nxt = self.call("fmi3UpdateDiscreteStates", t,
                                                            f.updateDiscreteStates)
            if terminate:
                raise FMUCallError(RunFailure(self.name, "fmi3UpdateDiscreteStates", t, "error",
                                            "the FMU asked to terminate the simulation"))
        self.next_event = nxt if defined and math.isfinite(nxt) else None

    def initialize(self, start: float, stop: float) -> None:
        """Initialisation mode, the first discrete update, then continuous-time mode."""
        f = self._fmu
        self.call("fmi3EnterInitializationMode", start, f.enterInitializationMode, None, start,
                  stop)
        self.call("fmi3SetTime", start, f.setTime, start)
        self.call("fmi3ExitInitializationMode", start, f.exitInitializationMode)
        self._discrete_update(start)
        self.call("fmi3EnterContinuousTimeMode", start, f.enterContinuousTimeMode)

    def event(self, t: float) -> None:
        """A time event at ``t``: event mode, discrete update, back to continuous time."""
        f = self._fmu
        self.call("fmi3SetTime", t, f.setTime, t)
        self.call("fmi3EnterEventMode", t, f.enterEventMode)
        self._discrete_update(t)
        self.call("fmi3EnterContinuousTimeMode", t, f.enterContinuousTimeMode)

    def get_states(self, t: float) -> list[float]:
        buf = (ctypes.c_double * self.n_states)()
        self.call(self.CALLS["get_x"], t, self._fmu.getContinuousStates, buf, self.n_states)
        return list(buf)

    def nominals(self, t: float) -> list[float]:
        buf = (ctypes.c_double * self.n_states)()
        self.call(self.CALLS["nominals"], t, self._fmu.getNominalsOfContinuousStates, buf,
                  self.n_states)
        return list(buf)

    def set_states(self, buf: Any, t: float) -> None:
        self.call(self.CALLS["set_x"], t, self._set_x, self._c, buf, self.n_states)

    def derivatives(self, buf: Any, t: float) -> None:
        self.call(self.CALLS["get_dx"], t, self._get_dx, self._c, buf, self.n_states)

    def set_float64(self, vrs: Any, buf: Any, n: int, t: float) -> None:
        self.call(self.CALLS["set_real"], t, self._set_f64, self._c, vrs, n, buf, n)

    def get_float64(self, vrs: Any, buf: Any, n: int, t: float) -> None:
        self.call(self.CALLS["get_real"], t, self._get_f64, self._c, vrs, n, buf, n)

    def close(self) -> None:
        """fmi3Terminate and fmi3FreeInstance (errors ignored)."""
        if getattr(self, "_c", None) is None:
            return
        try:
            self._fmu.terminate()
        except Exception:  # noqa: BLE001 - best effort on the way out
            pass
        try:
            self._fmu.freeInstance()
        except Exception:  # noqa: BLE001
            pass
        self._c = None


class ME2Instance(MEInstance):
    """One FMI 2.0 Model Exchange instance: MEInstance's calls by their FMI 2.0 names
    (fmi2SetReal, fmi2GetDerivatives, fmi2NewDiscreteStates, ...)."""

    FMI_VERSION = "2.0"
    REAL = "Real"
    CALLS = {"get_x": "fmi2GetContinuousStates", "nominals": "fmi2GetNominalsOfContinuousStates",
             "set_x": "fmi2SetContinuousStates", "get_dx": "fmi2GetDerivatives",
             "set_real": "fmi2SetReal", "get_real": "fmi2GetReal"}
    MODEL = FMU2Model

    def instantiate(self) -> None:
        """fmi2Instantiate(fmi2ModelExchange), its messages into the system's log."""
        try:
            self._fmu.instantiate(callbacks=self._log.callbacks, loggingOn=True)
        except Exception as exc:  # noqa: BLE001 - fmpy raises plain Exception
            logged = self._log.text(self.name, min_status=0)
            raise FmuFileError(self.path, f"fmi2Instantiate(fmi2ModelExchange) of {self.name} "
                               f"failed: {exc}" + (f"; it logged: {logged}" if logged else "")
                               ) from None
        f = self._fmu
        self.set_time = f.setTime
        self._set_f64 = f.fmi2SetReal
        self._get_f64 = f.fmi2GetReal
        self._set_x = f.fmi2SetContinuousStates
        self._get_dx = f.fmi2GetDerivatives
        self._c = f.component

    def set_value(self, name: str, value: Any, t: float) -> None:
        """Set one variable of any type (parameters, start values)."""
        var = self.vars[name]
        f, vr = self._fmu, [var.valueReference]
        setter = {"Real": lambda: f.setReal(vr, [float(value)]),
                  "Integer": lambda: f.setInteger(vr, [int(value)]),
                  "Enumeration": lambda: f.setInteger(vr, [int(value)]),
                  "Boolean": lambda: f.setBoolean(vr, [bool(value)]),
                  "String": lambda: f.setString(vr, [str(value)])}[var.type]
        call = f"fmi2Set{'Integer' if var.type == 'Enumeration' else var.type}({name})"
        before = len(self._log.recent.get(self.name, ()))
        self.call(call, t, setter)
        new = list(self._log.recent.get(self.name, ()))[before:]
        if any(status >= 3 for status, _ in new):  # refused (logged): the value did not change
            raise FMUCallError(RunFailure(self.name, call, t, "error", self._log.text(self.name)))

    def _discrete_update(self, t: float) -> None:
        need = True
        while need:
            need, terminate, _, _, defined, nxt = self.call("fmi2NewDiscreteStates", t,
                                                            self._fmu.newDiscreteStates)
            if terminate:
                raise FMUCallError(RunFailure(self.name, "fmi2NewDiscreteStates", t, "error",
                                            "the FMU asked to terminate the simulation"))
        self.next_event = nxt if defined and math.isfinite(nxt) else None

    def initialize(self, start: float, stop: float) -> None:
        """Initialisation mode, the first discrete update (event mode), then continuous-time
        mode."""
        f = self._fmu
        self.call("fmi2SetupExperiment", start, f.setupExperiment, None, start, stop)
        self.call("fmi2EnterInitializationMode", start, f.enterInitializationMode)
        self.call("fmi2ExitInitializationMode", start, f.exitInitializationMode)
        self._discrete_update(start)
        self.call("fmi2EnterContinuousTimeMode", start, f.enterContinuousTimeMode)

    def event(self, t: float) -> None:
        """A time event at ``t``: event mode, discrete update, back to continuous time."""
        f = self._fmu
        self.call("fmi2SetTime", t, f.setTime, t)
        self.call("fmi2EnterEventMode", t, f.enterEventMode)
        self._discrete_update(t)
        self.call("fmi2EnterContinuousTimeMode", t, f.enterContinuousTimeMode)

    def set_float64(self, vrs: Any, buf: Any, n: int, t: float) -> None:
        self.call(self.CALLS["set_real"], t, self._set_f64, self._c, vrs, n, buf)

    def get_float64(self, vrs: Any, buf: Any, n: int, t: float) -> None:
        self.call(self.CALLS["get_real"], t, self._get_f64, self._c, vrs, n, buf)


#: FMI version -> the binding of its Model Exchange FMUs
ME_INSTANCES = {"2.0": ME2Instance, "3.0": MEInstance}
