"""Test helper: drive one FMU through fmpy's FMU2Slave and capture its log messages."""

from __future__ import annotations

import ctypes

from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    calloc,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    free,
)

_EXTRACTED: dict = {}
#: How the FMUs' own binary (pmlm_model.fmus.native) starts the line it adds after a
#: callback raised (fmi2Error).
WRAPPER_ECHO = "Python exception in "

#: libcosim runs the plant FMU alone (argv: FMU, steps, step size, y0) with v = 10 V and
#: prints ``RESULT {"y": ..., "y_dot": ..., "m_actual": ...}`` at the end.
LIBCOSIM_PLANT = '''
    import json, sys
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave
    path, n, dt, y0 = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4])
    ex = CosimExecution.from_step_size(step_size=int(round(dt * 1e9)))
    idx = ex.add_local_slave(CosimLocalSlave(fmu_path=path, instance_name="plant"))
    refs = {v.name.decode(): v.reference for v in ex.slave_variables(idx)}
    assert ex.real_initial_value(idx, refs["v"], 10.0)
    assert ex.real_initial_value(idx, refs["y0"], y0)
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    assert ex.step(n)
    names = ["y", "y_dot", "m_actual"]
    vals = obs.last_real_values(idx, [refs[k] for k in names])
    print("RESULT " + json.dumps(dict(zip(names, vals))))
'''


def unpack(path):
    """Extract an FMU once per test session; (directory, model description)."""
    key = str(path)
    if key not in _EXTRACTED:
        d = extract(key)
        _EXTRACTED[key] = (d, read_model_description(d))
    return _EXTRACTED[key]


def fmi2_callbacks(log) -> fmi2CallbackFunctions:
    """FMI 2.0 callbacks (fmpy's calloc/free) whose logger calls ``log(status, category,
    message)`` with the texts decoded; keep the result alive as long as the instance."""

    def logger(env, inst, status, category, message):
        log(status, (category or b"").decode(), (message or b"").decode())

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(logger)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    return cb


class Slave:
    """An FMU2Slave instance with name-based get/set and a list of (status, category, msg)."""

    def __init__(self, path, name="inst", start_time=0.0, params=None):
        self.dir, self.md = unpack(path)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.types = {v.name: v.type for v in self.md.modelVariables}
        self.messages: list[tuple[int, str, str]] = []

        cb = self._cb = fmi2_callbacks(lambda *m: self.messages.append(m))
        self.fmu = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=self.dir,
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        self.fmu.instantiate(loggingOn=True, callbacks=cb)
        self.t = start_time
        self.fmu.setupExperiment(startTime=start_time)
        self.fmu.enterInitializationMode()
        for k, v in (params or {}).items():
            self.set(k, v)

    def init(self, status=0):
        """fmi2ExitInitializationMode; its status must be ``status`` (3: fmi2Error)."""
        got = self.raw("fmi2ExitInitializationMode")
        assert got == status, (got, self.messages)
        return self

    def set(self, name, value):
        vr = [self.vr[name]]
        kind = self.types[name]
        if kind == "Real":
            self.fmu.setReal(vr, [float(value)])
        elif kind in ("Integer", "Enumeration"):
            self.fmu.setInteger(vr, [int(value)])
        elif kind == "Boolean":
            self.fmu.setBoolean(vr, [bool(value)])
        else:
            self.fmu.setString(vr, [str(value)])

    def get(self, name):
        vr = [self.vr[name]]
        kind = self.types[name]
        if kind == "Real":
            return self.fmu.getReal(vr)[0]
        if kind in ("Integer", "Enumeration"):
            return self.fmu.getInteger(vr)[0]
        if kind == "Boolean":
            return self.fmu.getBoolean(vr)[0]
        value = self.fmu.getString(vr)[0]
        return value.decode() if isinstance(value, bytes) else value

    def gets(self, names):
        return [self.get(n) for n in names]

    def step(self, h):
        self.fmu.doStep(currentCommunicationPoint=self.t, communicationStepSize=h)
        self.t += h

    def status_step(self, h):
        """doStep through the raw C function; returns the fmi2Status, advances t on OK."""
        try:
            status = self.fmu.fmi2DoStep(self.fmu.component, self.t, h, 1)
        except FMICallException as exc:
            status = exc.status
        if status <= 1:
            self.t += h
        return status

    # -- raw FMI calls: the fmi2Status, never an exception ----------------------

    def raw(self, fname, *args):
        """Call the FMI function ``fname`` of this instance directly; its fmi2Status."""
        return self.fmu._functions[fname](self.fmu.component, *args)

    def raw_set(self, name, value, kind=None, vr=None):
        """fmi2Set<kind> of one variable (default: its own type) through ctypes; the status."""
        kind = kind or self.types[name]
        kind = "Integer" if kind == "Enumeration" else kind  # fmi2SetInteger serves both
        ref = (ctypes.c_uint * 1)(self.vr[name] if vr is None else vr)
        if kind == "Real":
            val = (ctypes.c_double * 1)(float(value))
        elif kind in ("Integer", "Boolean"):
            val = (ctypes.c_int * 1)(int(value))
        else:
            val = (ctypes.c_char_p * 1)(str(value).encode())
        return self.raw(f"fmi2Set{kind}", ref, 1, val)

    def raw_get_real(self, vr):
        """fmi2GetReal of one value reference; (status, value)."""
        out = (ctypes.c_double * 1)()
        status = self.raw("fmi2GetReal", (ctypes.c_uint * 1)(vr), 1, out)
        return status, out[0]

    def raw_step(self, t, h):
        """fmi2DoStep(t, h) through ctypes; the status (self.t is not touched)."""
        return self.raw("fmi2DoStep", ctypes.c_double(t), ctypes.c_double(h), 1)

    def state_bytes(self):
        """The serialised FMU state now (the whole state, for 'nothing moved' checks)."""
        state = self.fmu.getFMUstate()
        try:
            return bytes(self.fmu.serializeFMUstate(state))
        finally:
            self.fmu.freeFMUstate(state)

    def errors(self):
        """The messages the FMU logged with status fmi2Error (without the wrapper's echo of
        the FmiError raised after each of them)."""
        return [m[2] for m in self.messages if m[0] == 3 and not m[2].startswith(WRAPPER_ECHO)]

    def echoes(self):
        """The wrapper's messages for a callback that raised (each call returned fmi2Error)."""
        return [m[2] for m in self.messages if m[2].startswith(WRAPPER_ECHO)]

    def close(self):
        try:
            self.fmu.terminate()
        except Exception:  # noqa: BLE001 - best effort after an error
            pass
        self.fmu.freeInstance()
