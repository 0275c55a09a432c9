"""The FMU log of the master: the logger callback of every FMU instance, FMI 2.0 and 3.0.

``FmuLog`` keeps the last messages of each instance (for error texts) and aggregates
warnings and errors per (instance, kind) with a count, first/last time and worst value,
so a run that logs the same warning thousands of times yields one entry.
"""

from __future__ import annotations

import ctypes
import itertools
import math
import re
import weakref
from collections import deque
from dataclasses import dataclass
from typing import Any

from fmpy import calloc, free
from fmpy.fmi2 import (
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.fmi2 import printLogMessage as _fmpy_print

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
