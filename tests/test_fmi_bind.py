"""``CSInstance.bind``: an array call of the master's binding with its buffers fixed.

The bound call passes its converted arguments as they are: the same status and the same
numbers as the call through fmpy's argtypes; buffers of the wrong type or a count beyond
them are refused when binding (TypeError), never passed to the FMU.
"""

from __future__ import annotations

import ctypes
import sys

import pytest
from fmpy import extract

from pmlm_model.cosim.fmi.cs_instance import CSInstance
from pmlm_model.cosim.fmi.fmu_log import FmuLog

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="the linux64 binary only")


def _plant(fmus, tmp_path, name):
    path = fmus["PMLMPlant"]
    s = CSInstance(name, "PMLMPlant", path, extract(str(path), str(tmp_path / name)), FmuLog())
    s.instantiate()
    s.initialize(0.0, 1.0)
    return s


def _run(s, set_v, get_out, in_buf, out_buf):
    rows = []
    t = 0.0
    for i in range(20):
        in_buf[0] = 30.0 + i
        assert set_v() == 0
        assert s.do_step(t, 1e-3, 1) == 0
        t += 1e-3
        assert get_out() == 0
        rows.append(list(out_buf))
    return rows


def test_bound_calls_give_the_same_numbers(fmus, tmp_path):
    a, b = _plant(fmus, tmp_path, "a"), _plant(fmus, tmp_path, "b")
    try:
        n = len(a.outputs)
        out_vr = (ctypes.c_uint * n)(*(a.vr(o) for o in a.outputs))
        in_vr = (ctypes.c_uint * 1)(a.vr("v"))
        bufs = [((ctypes.c_double * 1)(), (ctypes.c_double * n)()) for _ in (a, b)]
        (ia, oa), (ib, ob) = bufs
        plain = _run(a, lambda: a.set_real(in_vr, 1, ia), lambda: a.get_real(out_vr, n, oa),
                     ia, oa)
        bound = _run(b, b.bind("fmi2SetReal", in_vr, 1, ib),
                     b.bind("fmi2GetReal", out_vr, n, ob), ib, ob)
        assert bound == plain and len({r[0] for r in bound}) > 1  # y moved
    finally:
        a.close()
        b.close()


def test_wrong_buffers_are_refused_when_binding(fmus, tmp_path):
    s = _plant(fmus, tmp_path, "p")
    try:
        vr = (ctypes.c_uint * 2)(s.vr("y"), s.vr("y_dot"))
        buf = (ctypes.c_double * 2)()
        with pytest.raises(TypeError):
            s.bind("fmi2GetReal", vr, 2, (ctypes.c_float * 2)())  # not fmi2Real
        with pytest.raises(TypeError):
            s.bind("fmi2GetReal", buf, 2, buf)  # values as value references
        with pytest.raises(TypeError, match="not a count within the buffers"):
            s.bind("fmi2GetReal", vr, 3, buf)
        with pytest.raises(TypeError, match="takes 3 arguments"):
            s.bind("fmi2GetReal", vr, 2)
        with pytest.raises(ValueError, match="cannot be bound"):
            s.bind("fmi2DoStep", 0.0, 1e-3, 1)
        assert s.bind("fmi2GetReal", vr, 2, buf)() == 0 and buf[:] == [0.0, 0.0]
    finally:
        s.close()
    with pytest.raises(RuntimeError, match="not instantiated"):
        s.bind("fmi2GetReal", vr, 2, buf)
