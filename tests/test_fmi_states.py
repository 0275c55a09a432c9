"""FMU states through the master's binding (cosim/fmi/cs_instance.py) on the FMUs' own binary.

A state handed back with ``free_state`` is kept and updated by the next ``get_state``
(fmi2GetFMUstate with a state passed in, FMI 2.0 section 2.1.8), which our binary
supports; ``close`` frees every state of the instance, handed back or not (a run stopped
in the middle of a trial step leaks none). A saved state stays what it was however the
instance moves on, and restoring it replays the same numbers, as often as it is restored.
"""

from __future__ import annotations

import ctypes
import gc
import sys

import pytest
from fmpy import extract

from pmlm_model.cosim.fmi.cs_instance import CSInstance
from pmlm_model.cosim.fmi.fmu_log import FmuLog

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="the linux64 binary only")

H = 1e-3


class Plant:
    """The plant FMU behind the master's binding, with its Real outputs read at once."""

    def __init__(self, fmus, tmp_path, name="plant"):
        path = fmus["PMLMPlant"]
        self.log = FmuLog()
        self.s = CSInstance(name, "PMLMPlant", path, extract(str(path), str(tmp_path / name)),
                       self.log)
        self.s.instantiate()
        self.s.initialize(0.0, 1.0)
        self.t = 0.0
        outs = [self.s.vr(n) for n in self.s.outputs]
        self.out_vr = (ctypes.c_uint * len(outs))(*outs)
        self.out_buf = (ctypes.c_double * len(outs))()
        self.in_vr = (ctypes.c_uint * 1)(self.s.vr("v"))
        self.in_buf = (ctypes.c_double * 1)()

    def step(self, v: float) -> list[float]:
        """Set v, one doStep of H (a rollback may follow), read every output."""
        self.in_buf[0] = v
        assert self.s.set_real(self.in_vr, 1, self.in_buf) == 0
        assert self.s.do_step(self.t, H, 0) == 0
        self.t += H
        assert self.s.get_real(self.out_vr, len(self.out_buf), self.out_buf) == 0
        return list(self.out_buf)

    def run(self, n: int, v0: float) -> list[list[float]]:
        return [self.step(v0 + 0.5 * i) for i in range(n)]


def _live_states(model: str) -> int:
    """The plant's FMU states alive in this process (our binary keeps the slave, and its
    states, in the calling interpreter: a state is a tuple whose first item is the class)."""
    return sum(1 for o in gc.get_objects()
               if type(o) is tuple and o and isinstance(o[0], type) and o[0].__name__ == model
               and len(o) > 3 and o[1] == model)


def test_our_binary_reuses_states(fmus, tmp_path):
    p = Plant(fmus, tmp_path)
    try:
        assert p.s.reuse_states
        p.run(3, 10.0)
        t0 = p.t
        st = p.s.get_state(t0)
        first = p.run(5, 20.0)
        p.s.set_state(st, t0)
        p.t = t0
        assert p.run(5, 20.0) == first  # restored: the same numbers
        p.s.free_state(st)
        t1 = p.t
        again = p.s.get_state(t1)
        assert again is st and again.value  # the same handle, updated to t1
        ahead = p.run(4, 30.0)
        p.s.set_state(again, t1)
        p.t = t1
        assert p.run(4, 30.0) == ahead  # the state of t1, not the one of t0
        p.s.free_state(again)
    finally:
        p.s.close()


def test_a_saved_state_stays_what_it_was(fmus, tmp_path):
    """Set the inputs, step, restore: the same outputs each time the state is restored
    (neither fmi2SetReal nor fmi2DoStep after the save, nor a restore, changes it)."""
    p = Plant(fmus, tmp_path)
    try:
        p.run(2, 5.0)
        t0 = p.t
        st = p.s.get_state(t0)
        runs = []
        for v in (40.0, -40.0, 40.0):
            p.s.set_state(st, t0)
            p.t = t0
            runs.append(p.run(6, v))
        assert runs[0] == runs[2] and runs[0] != runs[1]
        blob_size = ctypes.c_size_t()
        f = p.s._functions
        assert f["fmi2SerializedFMUstateSize"](p.s._c, st, ctypes.byref(blob_size)) == 0
        assert blob_size.value > 0  # a kept state serialises as any other
        p.s.free_state(st)
    finally:
        p.s.close()


def test_close_frees_every_state(fmus, tmp_path):
    gc.collect()
    before = _live_states("PMLMPlant")
    p = Plant(fmus, tmp_path)
    try:
        for _ in range(5):  # a trial loop: save, step, hand back
            st = p.s.get_state(p.t)
            p.run(2, 1.0)
            p.s.free_state(st)
        gc.collect()
        assert _live_states("PMLMPlant") - before == 1  # one state, kept for the next save
        held = [p.s.get_state(p.t) for _ in range(3)]  # a run stopped in a trial step
        gc.collect()
        assert _live_states("PMLMPlant") - before == 3
        assert all(held)
    finally:
        p.s.close()
    gc.collect()
    assert _live_states("PMLMPlant") == before
    p.s.free_state(held[0])  # after close: nothing to do, no call on a freed instance
