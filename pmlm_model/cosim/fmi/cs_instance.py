"""The FMI 2.0 binding of the master: one FMU instance (``CSInstance``) and the log.

``CSInstance`` is the only module that calls fmpy's raw FMI functions; the macro-step
calls it binds to the instance (fmi2SetReal, fmi2DoStep, fmi2GetReal: no per-call
Python wrapper, no allocation, as FMPy's own ``simulateCS``) are what the coupling
plan (plan.py) binds to its buffers. ``FmuLog`` is the logger callback of every instance: it keeps
the last messages of each instance (for error texts) and aggregates warnings and
errors per (instance, kind) with a count, first/last time and worst value, so a
run that logs the same warning thousands of times yields one entry.

FMI status handling: pythonfmu FMUs return fmi2Discard from a doStep that failed
and fmi2Error (our FMUs' own linux64 binary) or fmi2Fatal (pythonfmu's binary) from
a call that raised, so any status >= fmi2Discard stops the run.
"""

from __future__ import annotations

import ctypes
import itertools
import math
import re
import weakref
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

from fmpy import calloc, free
from fmpy import platform as fmpy_platform
from fmpy import sharedLibraryExtension as shared_library_extension
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.fmi2 import printLogMessage as _fmpy_print

from ...fmus.native import is_native_binary
from ..errors import FMUCallError, FmuFileError, RunFailure
from .unpacked import model_description

STATUS = ("ok", "warning", "discard", "error", "fatal", "pending")
#: Distinct (instance, status, kind) entries kept; further kinds are only counted.
MAX_KINDS = 20
#: Messages kept per instance for error texts.
KEEP_MESSAGES = 20

_NUMBER = re.compile(r"[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?|[-+]?\b(?:nan|inf)\b")
_PREFIX = re.compile(r"^\S+ '[^']*' at t = (\S+) s: ")
_H_STEP = re.compile(r"step (\S+) s exceeds h_stable = (\S+) s")


def _float(text: str) -> float | None:
    try:
        return float(text)
    except ValueError:
        return None


@dataclass
class LogEntry:
    """One kind of message of one instance, aggregated over a run."""

    instance: str
    status: str
    kind: str  #: the message with its numbers replaced by '#'
    count: int = 0
    first_time: float | None = None
    last_time: float | None = None
    first_message: str = ""
    last_message: str = ""
    #: for "step exceeds h_stable": the largest step / h_stable ratio seen
    worst_ratio: float | None = None
    expected: str | None = None  #: why this message is harmless under the algorithm used

    def add(self, t: float | None, message: str) -> None:
        self.count += 1
        if self.count == 1:
            self.first_time, self.first_message = t, message
        self.last_time, self.last_message = t, message
        m = _H_STEP.search(message)
        if m:
            h, hs = _float(m.group(1)), _float(m.group(2))
            if h is not None and hs is not None:
                ratio = h / hs if hs > 0 else math.inf
                if self.worst_ratio is None or ratio > self.worst_ratio:
                    self.worst_ratio = ratio

    def as_dict(self) -> dict[str, Any]:
        out = {k: getattr(self, k) for k in ("instance", "status", "count", "first_time",
                                             "last_time", "first_message", "last_message")}
        if self.worst_ratio is not None:
            out["worst_step_over_h_stable"] = (self.worst_ratio if math.isfinite(self.worst_ratio)
                                               else None)
        out["expected"] = self.expected is not None
        if self.expected:
            out["why_expected"] = self.expected
        return out


#: componentEnvironment -> the FmuLog of the system whose instances log with it
_LOGS: dict[int, weakref.ref[FmuLog]] = {}
_ENV = itertools.count(1)


def _dispatch(env: int | None, instance: bytes, status: int, category: bytes,
              message: bytes) -> None:
    """The one Python logger behind fmpy's formatting proxy. The proxy (fmpy.logging,
    which formats the printf arguments ctypes cannot pass) forwards to a single,
    process-wide logger: each system's messages go to its FmuLog by componentEnvironment,
    and fmpy's own default callbacks (componentEnvironment NULL) are printed as fmpy
    prints them, so a plain ``fmpy.simulate_fmu`` after a run of ours still reports."""
    ref = _LOGS.get(env or 0)
    log = ref() if ref is not None else None
    if log is not None:
        name = instance.decode("utf-8", "replace") if instance else "?"
        log.add(name, int(status), message.decode("utf-8", "replace") if message else "")
    elif not env:
        _fmpy_print(env, instance, status, category, message)


_DISPATCH = fmi2CallbackLoggerTYPE(_dispatch)  # never freed: the proxy may call it any time
_PROXY_SLOT = fmi2CallbackFunctions()


def _proxied_logger() -> Any:
    """fmpy's formatting proxy, pointed at ``_dispatch`` (again on every call:
    ``fmpy.simulate_fmu`` with a logger of its own re-points the process-wide slot), or
    ``_dispatch`` itself if fmpy has no proxy (messages then arrive unformatted)."""
    try:
        from fmpy.logging import addLoggerProxy
    except Exception:  # pragma: no cover - fmpy without its logging proxy
        return _DISPATCH
    _PROXY_SLOT.logger = _DISPATCH
    addLoggerProxy(ctypes.byref(_PROXY_SLOT))
    return _PROXY_SLOT.logger


class FmuLog:
    """The logger callback of every FMU instance of a system."""

    def __init__(self) -> None:
        self.recent: dict[str, deque[tuple[int, str]]] = {}
        self.entries: dict[tuple[str, int, str], LogEntry] = {}
        self.other = 0  #: warnings/errors beyond MAX_KINDS distinct kinds
        self.env = next(_ENV)
        _LOGS[self.env] = weakref.ref(self, lambda _ref, env=self.env: _LOGS.pop(env, None))
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = _proxied_logger()
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self.callbacks.componentEnvironment = self.env

    def add(self, instance: str, status: int, text: str) -> None:
        """Record one message (called by the logger callback)."""
        self.recent.setdefault(instance, deque(maxlen=KEEP_MESSAGES)).append((status, text))
        if status < 1 or status >= len(STATUS):
            return
        m = _PREFIX.match(text)
        t = _float(m.group(1)) if m else None
        body = text[m.end():] if m else text
        key = (instance, status, _NUMBER.sub("#", body))
        entry = self.entries.get(key)
        if entry is None:
            if len(self.entries) >= MAX_KINDS:
                self.other += 1
                return
            entry = self.entries[key] = LogEntry(instance, STATUS[status], key[2])
        entry.add(t, text)

    def text(self, instance: str, min_status: int = 2) -> str:
        """The last messages of ``instance`` with at least ``min_status`` (else its last one),
        without the wrapper's echo of an FMU's own error (``Python exception in ...``)."""
        msgs = list(self.recent.get(instance, ()))
        sel = [m for s, m in msgs if s >= min_status] or [m for _, m in msgs[-1:]]
        sel = [m for m in sel if not m.startswith("Python exception in ")] or sel
        return " | ".join(sel[-3:])

    def summary(self) -> list[LogEntry]:
        """The aggregated warnings and errors, errors first, then by count."""
        return sorted(self.entries.values(), key=lambda e: (e.status != "error", -e.count))


class CSInstance:
    """One FMU instance: the FMI 2.0 co-simulation calls, nothing else.

    After ``instantiate`` the three calls of a macro step are bound to the
    instance (``set_real``, ``do_step``, ``get_real``: fmpy's raw ctypes functions,
    for a pythonfmu FMU the same C functions called with the GIL kept (``_hot``),
    with the fmi2Component bound, no Python wrapper between): they return the
    FMI status, and ``check`` turns a status >= fmi2Discard into FMUCallError at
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
