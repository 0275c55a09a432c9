"""The Python half of the FMUs' native binaries (``src/pmlm_host.c`` runs it).

``build_wrapper`` embeds this file's text in both binaries. The binary runs it once per
process in a module of its own, ``_pmlm_fmu_adapter_<content digest>`` in
``sys.modules`` (a binary loaded again after ``dlclose`` finds it there and reuses its
classes), and makes one :class:`Fmi2Instance` or :class:`Fmi3Instance` per FMU instance:
it finds the slave class, converts values to and from bytes, filters and drains the
slave's log queue. Standard library only: the interpreter the binary finds needs no
package of ours.

The Model Exchange calls are the same in both standards (:class:`Instance`): pythonfmu3's
``ModelExchange`` method names (set_time, get_continuous_states, ...,
update_discrete_states), plus ``enter_event_mode()``, ``enter_continuous_time_mode()`` and
``completed_integrator_step()`` where the slave has them.
"""

from __future__ import annotations

import array
import importlib
import os
import sys
from typing import Any

#: the FMI interface types, as fmi2Type (fmi2ModelExchange = 0, fmi2CoSimulation = 1)
#: and the two fmi3Instantiate* functions number them
KINDS = {0: "ModelExchange", 1: "CoSimulation"}


def slave_class(resources: str, bases: tuple[str, ...]) -> type:
    """The slave class of the module named by ``resources/slavemodule.txt``: of the
    classes in it whose MRO has one of ``bases``, one defined in that module first, then
    the one that reaches such a base deepest (the first of equals)."""
    with open(os.path.join(resources, "slavemodule.txt"), encoding="utf-8") as f:
        name = f.readline().strip()
    if resources not in sys.path:
        sys.path.insert(0, resources)
    mod = importlib.import_module(name)
    best, key = None, (0, 0)
    for obj in list(vars(mod).values()):
        if not isinstance(obj, type):
            continue
        names = [c.__name__ for c in obj.__mro__]
        depth = max((i for i, n in enumerate(names) if n in bases), default=0)
        k = (int(obj.__module__ == mod.__name__), depth)
        if depth > 0 and k > key:
            best, key = obj, k
    if best is None:
        raise ImportError(f"module {name} (resources/slavemodule.txt) defines no "
                          f"{bases[0]} subclass")
    return best


def _vrs(vr: bytes) -> list[int]:
    return list(array.array("I", vr))


def _floats(v: Any) -> bytes:
    return array.array("d", [float(x) for x in v]).tobytes()


def _flag(r: Any, *names: str) -> bool:
    """The first of the attributes ``names`` that ``r`` has, as a bool (False if none)."""
    for n in names:
        if hasattr(r, n):
            return bool(getattr(r, n))
    return False


class Instance:
    """What both standards do with a slave: make it, log, strings, FMU state, Model
    Exchange. ``kind`` is 0 (Model Exchange) or 1 (co-simulation)."""

    #: the names of the slave base classes (see slave_class)
    BASES: tuple[str, ...] = ()

    def __init__(self, name: str, resources: str, visible: int, kind: int) -> None:
        self.kwargs = dict(instance_name=name, resources=resources, logger=0,
                           visible=bool(visible))
        self.cls = slave_class(resources, self.BASES)
        self.check_kind(KINDS[kind])
        self.logging_on, self.categories = False, ()
        self.slave = self.cls(**self.kwargs)

    def check_kind(self, kind: str) -> None:
        """Raise TypeError unless the slave class serves the interface type ``kind``."""
        raise NotImplementedError

    def reset(self) -> None:
        self.slave = None
        self.slave = self.cls(**self.kwargs)

    def set_logging(self, on: int, categories: tuple[bytes, ...]) -> None:
        self.logging_on = bool(on)
        self.categories = tuple(c.decode("utf-8", "replace") for c in categories)

    def drain(self) -> tuple[tuple[int, bytes, bytes], ...]:
        """The queued messages to pass on, as (status, category, text); empties the queue.
        Error and fatal messages always, the others while logging is on for their
        category (all categories when none was named)."""
        s = self.slave
        q = getattr(s, "log_queue", None) if s is not None else None
        if not q:
            return ()
        out = []
        for m in list(q):
            status = int(m.status)
            cat = m.category
            if status >= 3 or (self.logging_on and (not self.categories
                                                    or cat in self.categories)):
                out.append((status, b"" if cat is None else str(cat).encode(),
                            str(m.msg).encode("utf-8", "replace")))
        del q[:]
        return tuple(out)

    def enter(self) -> None:
        self.slave.enter_initialization_mode()

    def exit(self) -> None:
        self.slave.exit_initialization_mode()

    def terminate(self) -> None:
        self.slave.terminate()

    def get_string(self, vr: bytes) -> tuple[bytes, ...]:
        return tuple(str(x).encode("utf-8", "surrogateescape")
                     for x in self.slave.get_string(_vrs(vr)))

    def set_string(self, vr: bytes, values: tuple[bytes, ...]) -> None:
        self.slave.set_string(_vrs(vr), [v.decode("utf-8", "surrogateescape") for v in values])

    # -- FMU state: a 1-tuple, the object the binary hands out -------------------------

    def get_state(self) -> tuple:
        return (self.slave._get_fmu_state(),)

    def set_state(self, state: tuple) -> None:
        self.slave._set_fmu_state(state[0])

    def state_to_bytes(self, state: tuple) -> bytes:
        return bytes(self.cls._fmu_state_to_bytes(state[0]))

    def state_from_bytes(self, data: bytes) -> tuple:
        return (self.cls._fmu_state_from_bytes(data),)

    # -- Model Exchange (set_time and the states themselves: the binary calls the slave) --

    def n_states(self) -> int:
        return int(self.slave.get_number_of_continuous_states())

    def n_indicators(self) -> int:
        return int(self.slave.get_number_of_event_indicators())

    def nominals(self, n: int) -> bytes:
        return _floats(self.slave.get_nominals_of_continuous_states(n))

    def indicators(self) -> bytes:
        return _floats(self.slave.get_event_indicators())

    def update(self) -> tuple[bool, bool, bool, bool, bool, float]:
        """update_discrete_states(): (discreteStatesNeedUpdate, terminateSimulation,
        nominalsOfContinuousStatesChanged, valuesOfContinuousStatesChanged,
        nextEventTimeDefined, nextEventTime), from a tuple of these six or from an
        object with these attributes (pythonfmu3 spells two of them
        discreteStateNeedsUpdate and nominalContinuousStatesChanged too)."""
        r = self.slave.update_discrete_states()
        if isinstance(r, tuple) and not hasattr(r, "_fields"):
            need, term, nominals, values, defined, t = r
            return (bool(need), bool(term), bool(nominals), bool(values), bool(defined),
                    float(t) if defined else 0.0)
        defined = _flag(r, "nextEventTimeDefined")
        return (_flag(r, "discreteStatesNeedUpdate", "discreteStateNeedsUpdate"),
                _flag(r, "terminateSimulation"),
                _flag(r, "nominalsOfContinuousStatesChanged", "nominalContinuousStatesChanged"),
                _flag(r, "valuesOfContinuousStatesChanged"), defined,
                float(r.nextEventTime) if defined else 0.0)

    def event_mode(self) -> None:
        f = getattr(self.slave, "enter_event_mode", None)
        if f is not None:
            f()

    def continuous_time_mode(self) -> None:
        f = getattr(self.slave, "enter_continuous_time_mode", None)
        if f is not None:
            f()

    def completed_step(self) -> tuple[bool, bool]:
        """completed_integrator_step() if the slave has it: (enterEventMode,
        terminateSimulation) from the pair it returns (None: neither)."""
        f = getattr(self.slave, "completed_integrator_step", None)
        r = f() if f is not None else None
        if r is None:
            return (False, False)
        enter, term = r
        return (bool(enter), bool(term))


class Fmi2Instance(Instance):
    """A pythonfmu ``Fmi2Slave``: setup_experiment, Integer and 4-byte Boolean values. Its
    class attribute ``FMI_INTERFACES`` names the interface types it serves (absent:
    ("CoSimulation",))."""

    BASES = ("Fmi2Slave",)

    def check_kind(self, kind: str) -> None:
        served = tuple(getattr(self.cls, "FMI_INTERFACES", ("CoSimulation",)))
        if kind not in served:
            raise TypeError(f"{self.cls.__name__} serves {' and '.join(served) or 'nothing'}"
                            f", not {kind} (its FMI_INTERFACES): this FMU does not support "
                            "that interface type")

    def setup(self, tol_defined: int, tol: float, start: float, stop_defined: int,
              stop: float) -> None:
        self.slave.setup_experiment(start, stop if stop_defined else None,
                                    tol if tol_defined else None)

    def get_integer(self, vr: bytes) -> bytes:
        return array.array("i", [int(x) for x in self.slave.get_integer(_vrs(vr))]).tobytes()

    def get_boolean(self, vr: bytes) -> bytes:
        return array.array("i", [1 if x else 0
                                 for x in self.slave.get_boolean(_vrs(vr))]).tobytes()

    def set_integer(self, vr: bytes, values: bytes) -> None:
        self.slave.set_integer(_vrs(vr), list(array.array("i", values)))

    def set_boolean(self, vr: bytes, values: bytes) -> None:
        self.slave.set_boolean(_vrs(vr), [bool(x) for x in array.array("i", values)])


class Fmi3Instance(Instance):
    """A pythonfmu3 ``Fmi3SlaveBase``: the interface types are its ``ModelExchange`` /
    ``CoSimulation`` bases; Int32, Int64, UInt64 and 1-byte Boolean values; do_step's
    ``Fmi3StepResult``."""

    BASES = ("Fmi3SlaveBase", "Fmi3Slave")

    def check_kind(self, kind: str) -> None:
        if kind not in [c.__name__ for c in self.cls.__mro__]:
            raise TypeError(f"{self.cls.__name__} is not a {kind} slave (no {kind} in its "
                            "bases): this FMU does not support that interface type")

    def setup(self, tol_defined: int, tol: float, start: float, stop_defined: int,
              stop: float) -> None:
        """At fmi3EnterInitializationMode, before enter(): pythonfmu3's setup_experiment
        takes the start time only."""
        self.slave.setup_experiment(start)

    def get_int32(self, vr: bytes) -> bytes:
        return array.array("i", [int(x) for x in self.slave.get_int32(_vrs(vr))]).tobytes()

    def get_int64(self, vr: bytes) -> bytes:
        return array.array("q", [int(x) for x in self.slave.get_int64(_vrs(vr))]).tobytes()

    def get_uint64(self, vr: bytes) -> bytes:
        return array.array("Q", [int(getattr(x, "value", x))
                                 for x in self.slave.get_uint64(_vrs(vr))]).tobytes()

    def get_boolean(self, vr: bytes) -> bytes:
        return bytes(1 if x else 0 for x in self.slave.get_boolean(_vrs(vr)))

    def set_int32(self, vr: bytes, values: bytes) -> None:
        self.slave.set_int32(_vrs(vr), list(array.array("i", values)))

    def set_int64(self, vr: bytes, values: bytes) -> None:
        self.slave.set_int64(_vrs(vr), list(array.array("q", values)))

    def set_uint64(self, vr: bytes, values: bytes) -> None:
        self.slave.set_uint64(_vrs(vr), list(array.array("Q", values)))

    def set_boolean(self, vr: bytes, values: bytes) -> None:
        self.slave.set_boolean(_vrs(vr), [x != 0 for x in values])

    def step(self, t: float, h: float) -> tuple[int, bool, bool, bool]:
        """do_step(t, h) -> (status, eventHandlingNeeded, terminateSimulation,
        earlyReturn); a bool result: True is fmi3OK, False fmi3Discard."""
        r = self.slave.do_step(t, h)
        status = int(r.status) if hasattr(r, "status") else (0 if r else 2)
        return (status, _flag(r, "eventHandlingNeeded"), _flag(r, "terminateSimulation"),
                _flag(r, "earlyReturn"))
