"""The FMI 2.0 co-simulation binding of the master: one FMU instance (``CSInstance``).

``CSInstance`` is the only module that calls fmpy's raw FMI functions; the macro-step
calls it binds to the instance (fmi2SetReal, fmi2DoStep, fmi2GetReal: no per-call
Python wrapper, no allocation, as FMPy's own ``simulateCS``) are what the coupling
plan (plan.py) binds to its buffers. Its messages go to the system's ``FmuLog``
(fmu_log.py).

FMI status handling: pythonfmu FMUs return fmi2Discard from a doStep that failed
and fmi2Error (our FMUs' own linux64 binary) or fmi2Fatal (pythonfmu's binary) from
a call that raised, so any status >= fmi2Discard stops the run.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

from fmpy import platform as fmpy_platform
from fmpy import sharedLibraryExtension as shared_library_extension
from fmpy.fmi2 import FMU2Slave

from ...fmus.native import is_native_binary
from ..errors import FMUCallError, FmuFileError, RunFailure
from .fmu_log import STATUS, FmuLog
from .unpacked import model_description


class CSInstance:
    """One FMU instance: the FMI 2.0 co-simulation calls, nothing else.

    After ``instantiate`` the three calls of a macro step are bound to the
    instance (``set_real``, ``do_step``, ``get_real``: fmpy's raw ctypes functions,
    for a pythonfmu FMU the same C functions called with the GIL kept (``_hot``),
    with the fmi2Component bound, no Python wrapper between): they return the
    FMI status, and ``raise_on_error`` turns a status >= fmi2Discard into FMUCallError at
    the time the caller passes. Every other call checks its status itself.
    ``bind`` fixes the buffers of the array calls as well (the plan's inputs, outputs and
    input rates), converted once instead of at every call.
    """

    def __init__(self, name: str, type_name: str, fmu_path: Path, unzip_dir: str,
                 log: FmuLog) -> None:
        self.name, self.type, self.path = name, type_name, fmu_path
        self.md = model_description(fmu_path)
        self.vars = {v.name: v for v in self.md.modelVariables}
        self._fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=unzip_dir,
                              modelIdentifier=self.md.coSimulation.modelIdentifier,
                              instanceName=name)
        self._functions = self._fmu._functions
        self._log = log
        self._c: Any = None
        #: True once a call returned fmi2Fatal: no further FMI call (FMI 2.0 sec. 2.1.3);
        #: freeing such a pythonfmu 0.7.0 instance crashes the process at exit.
        self.fatal = False
        #: Real outputs and inputs, in modelDescription order
        self.outputs = [v.name for v in self.md.modelVariables
                        if v.causality == "output" and v.type == "Real"]
        self.inputs = [v.name for v in self.md.modelVariables if v.causality == "input"]
        self.set_real: Callable[..., int] = _not_instantiated
        self.do_step: Callable[..., int] = _not_instantiated
        self.get_real: Callable[..., int] = _not_instantiated
        cs = self.md.coSimulation
        #: FMI 2.0 capabilities: fmi2SetRealInputDerivatives has an effect; the highest
        #: order fmi2GetRealOutputDerivatives provides (0: none)
        self.can_interpolate = bool(cs is not None and cs.canInterpolateInputs)
        self.max_output_order = int(cs.maxOutputDerivativeOrder) if cs is not None else 0
        #: fmi2SetRealInputDerivatives(vr, n, order, value) and
        #: fmi2GetRealOutputDerivatives(vr, n, order, value), bound like the step calls
        self.set_input_derivatives: Callable[..., int] = _not_instantiated
        self.get_output_derivatives: Callable[..., int] = _not_instantiated
        #: True for an FMU built by pythonfmu (ours, or its own binary): each call runs the
        #: slave's Python code in the calling thread, so the per-step calls keep the GIL
        #: (``_hot``); any other FMU's calls release it, as fmpy's do
        self.python_binary = (self.md.generationTool or "").startswith("PythonFMU")
        #: True when fmi2GetFMUstate may be given a state of this instance to update in
        #: place (FMI 2.0 section 2.1.8): our own binary (pmlm_model/fmus/native) only.
        #: pythonfmu 0.7.0's binary overwrites the pointer and leaks the old state, and
        #: other FMUs are not relied on for it: their states are freed one by one.
        self.reuse_states = is_native_binary(
            Path(unzip_dir, "binaries", fmpy_platform,
                 self.md.coSimulation.modelIdentifier + shared_library_extension))
        #: every FMU state of this instance not freed yet (fmi2FreeFMUstate at close,
        #: whatever happened to the run) and, with ``reuse_states``, those handed back by
        #: ``free_state``: the next ``get_state`` updates one of them
        self._held: dict[int, Any] = {}
        self._spare: list[Any] = []
        self._get_state = self._set_state = self._free_state = _not_instantiated

    def raise_on_error(self, call: str, status: int, t: float) -> None:
        """Raise FMUCallError naming ``call`` and ``t`` for a status >= fmi2Discard."""
        if status >= 2:
            self.fatal = self.fatal or status >= 4
            raise FMUCallError(RunFailure(self.name, call, t, STATUS[status],
                                        self._log.text(self.name)))

    def vr(self, name: str) -> int:
        return self.vars[name].valueReference

    def unit(self, name: str) -> str:
        v = self.vars[name]
        declared = v.declaredType.unit if v.declaredType is not None else None
        return v.unit or declared or "1"

    def instantiate(self) -> None:
        """fmi2Instantiate (logging on, the log's callbacks); binds the step calls."""
        try:
            self._fmu.instantiate(callbacks=self._log.callbacks, loggingOn=True)
        except Exception as exc:  # noqa: BLE001 - fmpy raises plain Exception
            logged = self._log.text(self.name, min_status=0)
            raise FmuFileError(self.path, f"fmi2Instantiate of {self.name} failed: {exc}"
                               + (f"; it logged: {logged}" if logged else "")) from None
        self._c = self._fmu.component
        f = self._functions
        # the instance as a c_void_p: ctypes passes it as it is (an int is converted per call)
        c = ctypes.c_void_p(self._c)
        hot = partial(_hot, keep_gil=self.python_binary)
        self.set_real = partial(hot(f["fmi2SetReal"]), c)
        self.do_step = partial(hot(f["fmi2DoStep"]), c)
        self.get_real = partial(hot(f["fmi2GetReal"]), c)
        # the FMU-state calls take the instance and a state (or a pointer to one), which
        # the methods below pass as ctypes objects: no argtypes to convert them by
        raw = partial(_raw, keep_gil=self.python_binary)
        self._get_state = partial(raw(f["fmi2GetFMUstate"]), c)
        self._set_state = partial(raw(f["fmi2SetFMUstate"]), c)
        self._free_state = partial(raw(f["fmi2FreeFMUstate"]), c)
        if self.can_interpolate:
            self.set_input_derivatives = partial(hot(f["fmi2SetRealInputDerivatives"]), c)
        if self.max_output_order:
            self.get_output_derivatives = partial(hot(f["fmi2GetRealOutputDerivatives"]), c)

    #: The calls ``bind`` may fix: they take fixed buffers (after the instance: value
    #: references, their number, [orders,] values).
    BINDABLE = ("fmi2SetReal", "fmi2GetReal", "fmi2SetRealInputDerivatives")

    def bind(self, call: str, *args: Any) -> Callable[[], int]:
        """``call`` of this instance with ``args`` (ctypes arrays of the FMI types, and
        their length) fixed: a call of no arguments returning the FMI status, as the
        bound step calls are, for a master's buffers. The arguments are checked against
        the function's argtypes (TypeError) and converted once here; the call then
        passes them as they are, without ctypes' per-call conversion (the bound step
        calls convert theirs at every call)."""
        if call not in self.BINDABLE:
            raise ValueError(f"{call} cannot be bound to fixed buffers (only "
                             f"{', '.join(self.BINDABLE)})")
        if self._c is None:
            raise RuntimeError(f"{call} of {self.name}: the instance is not instantiated")
        fn = self._functions[call]
        types = fn.argtypes[1:]
        if len(args) != len(types):
            raise TypeError(f"{call} takes {len(types)} arguments after the instance, "
                            f"not {len(args)}")
        fixed = []
        for t, a in zip(types, args):
            if isinstance(a, ctypes.Array):
                t.from_param(a)  # the check ctypes makes at every call: TypeError
                fixed.append(a)
            elif isinstance(a, int) and a >= 0 and all(
                    len(b) >= a for b in args if isinstance(b, ctypes.Array)):
                fixed.append(t(a))  # the count, within every array
            else:
                raise TypeError(f"{call}: {a!r} is not a count within the buffers")
        return partial(_raw(fn, self.python_binary), ctypes.c_void_p(self._c), *fixed)

    def set_value(self, name: str, value: Any, t: float) -> None:
        """Set one variable of any type (parameters, start values)."""
        var = self.vars[name]
        vr = (ctypes.c_uint * 1)(var.valueReference)
        fn = self._functions
        if var.type == "Real":
            st = fn["fmi2SetReal"](self._c, vr, 1, (ctypes.c_double * 1)(float(value)))
        elif var.type in ("Integer", "Enumeration"):
            st = fn["fmi2SetInteger"](self._c, vr, 1, (ctypes.c_int * 1)(int(value)))
        elif var.type == "Boolean":
            st = fn["fmi2SetBoolean"](self._c, vr, 1, (ctypes.c_int * 1)(1 if value else 0))
        else:
            st = fn["fmi2SetString"](self._c, vr, 1,
                                     (ctypes.c_char_p * 1)(str(value).encode()))
        self.raise_on_error(f"fmi2Set{var.type}({name})", st, t)

    def initialize(self, start: float, stop: float) -> None:
        """fmi2SetupExperiment (start, stop defined), enter and exit initialisation mode."""
        fn, c = self._functions, self._c
        self.raise_on_error("fmi2SetupExperiment",
                            fn["fmi2SetupExperiment"](c, 0, 0.0, start, 1, stop), start)
        for call in ("fmi2EnterInitializationMode", "fmi2ExitInitializationMode"):
            self.raise_on_error(call, fn[call](c), start)

    def get_state(self, t: float) -> Any:
        """fmi2GetFMUstate; hand it back with free_state(). With ``reuse_states`` a state
        handed back before is updated (FMI 2.0 section 2.1.8) instead of a new one made."""
        spare = self._spare
        if spare:  # a state of this instance (held already): updated, or as it was
            st = spare.pop()
            if (status := self._get_state(ctypes.byref(st))) > 1:
                spare.append(st)
                self.raise_on_error("fmi2GetFMUstate", status, t)
            return st
        st = ctypes.c_void_p()
        status = self._get_state(ctypes.byref(st))
        if st:
            self._held[id(st)] = st
        if status > 1:
            if st:
                self.free_state(st)
            self.raise_on_error("fmi2GetFMUstate", status, t)
        return st

    def set_state(self, state: Any, t: float) -> None:
        """fmi2SetFMUstate to a state of time ``t``."""
        if (status := self._set_state(state)) > 1:
            self.raise_on_error("fmi2SetFMUstate", status, t)

    def free_state(self, state: Any) -> None:
        """fmi2FreeFMUstate, or (``reuse_states``) keep the state for the next get_state;
        ``close`` frees what is kept."""
        if self.reuse_states and self._c is not None and state:
            self._spare.append(state)
            return
        self._held.pop(id(state), None)
        if self._c is not None and state:
            self._free_state(ctypes.byref(state))

    def _free_states(self) -> None:
        """fmi2FreeFMUstate of every state of this instance not freed yet."""
        held, self._held, self._spare = self._held, {}, []
        for st in held.values():
            if st:
                self._free_state(ctypes.byref(st))

    def close(self) -> None:
        """fmi2Terminate and fmi2FreeInstance (errors ignored); an instance that returned
        fmi2Fatal is left alone (never freed), as FMI 2.0 says."""
        if self._c is None:
            return
        if self.fatal:
            _LEAKED.append(self._fmu)
        else:
            try:
                self._free_states()
                self._functions["fmi2Terminate"](self._c)
                self._fmu.freeInstance()
            except Exception:  # pragma: no cover - best effort on the way out
                pass
        self._c = None
        self.set_real = self.do_step = self.get_real = _not_instantiated
        self.set_input_derivatives = self.get_output_derivatives = _not_instantiated
        self._get_state = self._set_state = self._free_state = _not_instantiated
        self._held, self._spare = {}, []


def _hot(fn: Any, keep_gil: bool) -> Any:
    """The raw ctypes function ``fn`` (fmpy's, with its argtypes), or (``keep_gil``) the
    same C function called without releasing the GIL (ctypes.PYFUNCTYPE).

    fmpy loads a binary with CDLL: ctypes releases the GIL around every call, and a
    pythonfmu binary takes it back at once (PyGILState_Ensure) to run the slave's Python
    code, then both hand it back: two lock round trips per call for nothing. Keeping it
    is safe for such a binary only: it runs Python in this thread (PyGILState_Ensure is
    re-entrant), returns with no Python exception set (both wrappers clear what they
    log; ctypes would raise a leftover one here) and calls the logger from this thread
    (fmpy's logger callback takes the GIL re-entrantly too). An FMU that logs from a
    thread of its own while the caller waits would deadlock, hence only pythonfmu FMUs.
    Signals are handled as before: between bytecodes of the main thread, whether in the
    master or in the slave's code."""
    if not keep_gil:
        return fn
    proto = ctypes.PYFUNCTYPE(fn.restype, *fn.argtypes)
    return proto(ctypes.cast(fn, ctypes.c_void_p).value)


def _raw(fn: Any, keep_gil: bool) -> Any:
    """The C function of ``fmpy``'s ``fn`` without argtypes (``keep_gil`` as for ``_hot``):
    ctypes passes ctypes objects as they are and converts no argument; for callers that
    pass nothing else."""
    proto = (ctypes.PYFUNCTYPE if keep_gil else ctypes.CFUNCTYPE)(fn.restype)
    return proto(ctypes.cast(fn, ctypes.c_void_p).value)


#: FMU objects of instances that returned fmi2Fatal; kept alive, never freed.
_LEAKED: list[Any] = []


def _not_instantiated(*args: Any) -> int:
    raise RuntimeError("FMI call on an instance that is not instantiated (or freed)")
