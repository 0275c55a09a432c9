"""The FMI 2.0 boundary of the FMUs, driven through the raw FMI functions (ctypes).

Each test asserts the fmi2Status a call returns, that the logged fmi2Error message
names the variable (or argument) at fault, and that the FMU state did not move
(its serialisation is byte-identical before and after). The setters and
fmi2SetFMUstate return fmi2OK (pythonfmu's setters cannot fail one value of a
batch), so a refused set is signalled by a logged error plus fmi2Error on the next
doStep (docs/fmus.md, "Errors"); fmi2Discard only for a step a shorter one may pass.
What destroys the instance (fmi2Fatal) runs in a subprocess.
"""

from __future__ import annotations

import ctypes
import json
import math
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from fmu_util import Slave
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pmlm_model import core, interfaces

OK, WARNING, DISCARD, ERROR, FATAL = 0, 1, 2, 3, 4
REPO = Path(__file__).resolve().parent.parent
FAST = settings(max_examples=25, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture])

NON_FINITE = st.sampled_from([math.nan, math.inf, -math.inf])
HUGE = st.floats(min_value=1e150, max_value=1.7e308).flatmap(
    lambda x: st.sampled_from([x, -x]))


def _outputs(s):
    return [s.get(u.variable.name) for u in s.md.outputs]


def _stepped(fmus, name, params=None, steps=2, h=1e-3):
    """An initialised instance after a few good steps (so that its state is not the start)."""
    s = Slave(fmus[name], name="b", params=params).init()
    if name == "PMLMPlant":
        s.set("v", 2.0)
    for _ in range(steps):
        assert s.raw_step(s.t, h) == OK
        s.t += h
    s.messages.clear()
    return s


def _refused_step(s, h=1e-3):
    """doStep is refused (fmi2Error), logs an error, and nothing moves."""
    before, outs = s.state_bytes(), _outputs(s)
    n = len(s.errors())
    assert s.raw_step(s.t, h) == ERROR
    assert len(s.errors()) == n + 1 and "doStep(" in s.errors()[-1]
    assert s.state_bytes() == before and _outputs(s) == outs
    return s.errors()[-1]


# -- doStep arguments ------------------------------------------------------------------


@pytest.mark.parametrize("name", interfaces.INTERFACES)
def test_do_step_before_exit_initialization_is_refused(fmus, name):
    s = Slave(fmus[name])  # in initialisation mode
    try:
        assert s.raw_step(0.0, 1e-3) == ERROR
        (msg,) = s.errors()
        assert "before exitInitializationMode" in msg and name in msg
        s.init()
        assert s.raw_step(0.0, 1e-3) == OK
    finally:
        s.close()


@FAST
@given(h=st.one_of(NON_FINITE, st.just(0.0), st.just(-0.0),
                   st.floats(max_value=-1e-300, allow_infinity=False)))
def test_bad_step_size_is_refused(fmus, h):
    s = _stepped(fmus, "PMLMPlant")
    try:
        msg = _refused_step(s, h)
        assert f"communicationStepSize = {h!r} s is not a finite value > 0" in msg
        assert s.raw_step(s.t, 1e-3) == OK  # not sticky
    finally:
        s.close()


@FAST
@given(name=st.sampled_from(list(interfaces.INTERFACES)),
       delta=st.one_of(NON_FINITE, st.floats(min_value=1e-6, max_value=1e6).flatmap(
           lambda x: st.sampled_from([x, -x]))))
def test_communication_point_other_than_the_fmu_time_is_refused(fmus, name, delta):
    s = _stepped(fmus, name)
    try:
        before = s.state_bytes()
        t_bad = s.t + delta
        assert s.raw_step(t_bad, 1e-3) == ERROR
        assert f"currentCommunicationPoint = {t_bad!r} s is not the FMU's current time" in \
            s.errors()[-1]
        assert s.state_bytes() == before
        # within the relative tolerance: accepted (a master's t = k*h against t += h)
        assert s.raw_step(s.t * (1 + 1e-12), 1e-3) == OK
    finally:
        s.close()


# -- set after initialisation, outputs, value references ---------------------------------


def _fixed_parameters():
    return [(n, v.name) for n, m in interfaces.INTERFACES.items() for v in m.VARIABLES
            if v.causality == "parameter"]


@FAST
@given(target=st.sampled_from(_fixed_parameters()), data=st.data())
def test_fixed_parameter_set_after_initialisation_is_refused(fmus, target, data):
    name, pname = target
    s = _stepped(fmus, name)
    try:
        kind = s.types[pname]
        value = {
            "Real": st.floats(allow_nan=True, allow_infinity=True),
            "Integer": st.integers(-5, 5),
            "Enumeration": st.integers(-5, 5),
            "Boolean": st.booleans(),
            "String": st.sampled_from(["1, 2", "x"]),
        }[kind]
        value = data.draw(value)
        old, before = s.get(pname), s.state_bytes()
        assert s.raw_set(pname, value) == OK  # pythonfmu: setters cannot return an error
        (msg,) = s.errors()
        assert f"parameter {pname} is fixed" in msg and "refused" in msg and name in msg
        assert s.get(pname) == old and s.state_bytes() == before
        assert f"parameter {pname} is fixed" in _refused_step(s)
        assert s.raw_step(s.t, 1e-3) == OK  # refused once: the value never took effect
    finally:
        s.close()


@pytest.mark.parametrize("name", interfaces.INTERFACES)
def test_setting_an_output_is_refused(fmus, name):
    s = _stepped(fmus, name)
    try:
        out = interfaces.outputs(name)[0]
        before = s.state_bytes()
        assert s.raw_set(out, 1.5) == OK
        assert f"output {out} cannot be set (value 1.5 refused)" in s.errors()[-1]
        assert s.state_bytes() == before
        assert f"output {out} cannot be set" in _refused_step(s)
    finally:
        s.close()


def test_unknown_and_mistyped_value_references_are_refused(fmus):
    s = _stepped(fmus, "RobustBoundedController")
    try:
        before = s.state_bytes()
        assert s.raw_get_real(999) == (OK, 0.0)
        assert "fmi2GetReal: no variable has value reference 999" in s.errors()[-1]
        assert s.raw_set("y", 0.01, vr=4711) == OK
        assert "fmi2SetReal: no variable has value reference 4711" in s.errors()[-1]
        assert s.raw_set("y", 1, kind="Integer") == OK
        assert f"variable y (value reference {s.vr['y']}) is Real, not Integer" in \
            s.errors()[-1]
        assert s.state_bytes() == before
        assert "is Real, not Integer" in _refused_step(s)
    finally:
        s.close()


# -- input and parameter values ----------------------------------------------------------


@FAST
@given(target=st.sampled_from([(n, i) for n in interfaces.INTERFACES
                               for i in interfaces.inputs(n)]), bad=NON_FINITE)
def test_non_finite_input_is_refused_until_corrected(fmus, target, bad):
    name, inp = target
    s = _stepped(fmus, name)
    try:
        old, before = s.get(inp), s.state_bytes()
        assert s.raw_set(inp, bad) == OK
        assert f"input {inp} = {bad!r} is not a finite number" in s.errors()[-1]
        assert s.get(inp) == old and all(math.isfinite(x) for x in _outputs(s))
        for _ in range(2):  # refused until corrected
            assert f"input {inp} = {bad!r}" in _refused_step(s)
        assert s.raw_set(inp, old) == OK and s.raw_step(s.t, 1e-3) == OK
        assert s.state_bytes() != before
    finally:
        s.close()


def _set_reals(s, names, values):
    """fmi2SetReal of several variables in one array (as a master sets its inputs)."""
    n = len(names)
    return s.raw("fmi2SetReal", (ctypes.c_uint * n)(*(s.vr[k] for k in names)), n,
                 (ctypes.c_double * n)(*values))


@FAST
@given(k=st.integers(0, 4), bad=NON_FINITE)
def test_a_non_finite_value_in_an_input_array_is_refused_alone(fmus, k, bad):
    """The array path of fmi2SetReal: the finite values of the array are set, the
    non-finite one is refused and logged, doStep is refused until it is corrected, and
    the same array with finite values is then taken whole."""
    s = _stepped(fmus, "RobustBoundedController")
    names = ["y_ref", "y_ref_dot", "y_ref_ddot", "y", "y_dot"]
    try:
        good = [0.002, 0.01, -0.003, 0.001, 0.02]
        assert _set_reals(s, names, good) == OK and s.gets(names) == good
        old = s.get(names[k])
        values = [0.003, 0.02, -0.001, 0.004, 0.03]
        values[k] = bad
        assert _set_reals(s, names, values) == OK
        assert f"input {names[k]} = {bad!r} is not a finite number" in s.errors()[-1]
        assert s.gets(names) == [old if j == k else x for j, x in enumerate(values)]
        assert f"input {names[k]} = {bad!r}" in _refused_step(s)
        values[k] = 0.005
        assert _set_reals(s, names, values) == OK and s.gets(names) == values
        assert s.raw_step(s.t, 1e-3) == OK
    finally:
        s.close()


def _bounded_parameters():
    return [(n, v) for n, m in interfaces.INTERFACES.items() for v in m.VARIABLES
            if v.causality == "parameter" and v.min is not None]


@FAST
@given(target=st.sampled_from(_bounded_parameters()), data=st.data())
def test_parameter_outside_its_declared_range_is_refused(fmus, target, data):
    name, var = target
    if var.type == "Real":
        below = st.floats(max_value=var.min, allow_infinity=False).filter(lambda x: x < var.min)
        bad = data.draw(st.one_of(NON_FINITE, below))
    else:
        bad = data.draw(st.one_of(st.integers(-2**31, int(var.min) - 1),
                                  st.integers(int(var.max) + 1, 2**31 - 1)))
    s = Slave(fmus[name], name="b")
    try:
        assert s.raw_set(var.name, bad) == OK
        (msg,) = s.errors()
        assert f"parameter {var.name} = {bad!r}" in msg
        assert s.get(var.name) == var.start  # refused: the default stays
        s.init(status=ERROR)  # exitInitializationMode says so at once
        assert f"parameter {var.name} = {bad!r}" in _refused_step(s)
        assert s.raw_step(s.t, 1e-3) == ERROR  # until corrected
    finally:
        s.close()


@FAST
@given(v=HUGE)
def test_huge_input_either_steps_or_is_refused_without_moving(fmus, v):
    s = _stepped(fmus, "PMLMPlant")
    try:
        s.set("v", v)
        for _ in range(3):
            before = s.state_bytes()
            st_ = s.raw_step(s.t, 0.05)
            if st_ == OK:
                s.t += 0.05
            else:
                assert st_ in (DISCARD, ERROR) and s.errors()
                assert s.state_bytes() == before
            assert all(math.isfinite(x) for x in _outputs(s))
    finally:
        s.close()


# -- outputs that cannot be computed -------------------------------------------------------


@FAST
@given(y=st.floats(-0.1, 0.1), y_dot=HUGE, constrained=st.booleans())
def test_controller_output_overflow_is_an_error_and_h_stable_is_zero(fmus, y, y_dot,
                                                                     constrained):
    cp = core.ControllerParams(constrained=constrained)
    expected = core.control(cp, y, y_dot, 0.0, 0.0, 0.0)
    assert expected.h_stable == 0.0 or math.isfinite(expected.v)  # core: the safe side
    s = _stepped(fmus, "RobustBoundedController", params={"constrained": constrained})
    try:
        good = _outputs(s)
        s.set("y", y)
        s.set("y_dot", y_dot)
        got = dict(zip(interfaces.outputs("RobustBoundedController"), _outputs(s)))
        assert all(math.isfinite(x) for x in got.values())  # never NaN or inf
        if math.isfinite(expected.v) and math.isfinite(expected.rho):
            assert got["v"] == expected.v
            assert s.raw_step(s.t, 1e-9) in (OK, WARNING)
            return
        (msg,) = s.errors()  # logged once, however often the outputs are read
        assert "is not a finite number" in msg and "output " in msg
        assert got["h_stable"] == 0.0 and got["v"] == good[0]
        assert "is not a finite number" in _refused_step(s)
        s.set("y_dot", 0.0)
        assert s.raw_step(s.t, 1e-4) == OK
    finally:
        s.close()


@given(rho=st.one_of(NON_FINITE, HUGE), hn=st.floats(0.0, 1e3), cn=st.floats(0.0, 1e3))
def test_core_h_stable_is_never_its_maximum_on_overflow(rho, hn, cn):
    cp = core.ControllerParams()
    h = core.h_stable(cp, hn, cn, rho)
    assert 0.0 <= h <= core.controller.H_STABLE_MAX
    if not math.isfinite(rho * rho) or hn == 0.0:
        assert h == 0.0


# -- FMU states ----------------------------------------------------------------------------


def _restore_bytes(s, blob):
    state = s.fmu.deSerializeFMUstate(blob)
    try:
        return s.raw("fmi2SetFMUstate", state)
    finally:
        s.fmu.freeFMUstate(state)


@pytest.mark.parametrize("change", ["model", "build", "format", "values", "keys"])
def test_fmu_state_of_another_model_or_build_is_refused(fmus, change):
    s = _stepped(fmus, "PMLMPlant")
    other = _stepped(fmus, "Trajectory")
    try:
        state = json.loads(s.state_bytes())
        if change == "model":
            state = json.loads(other.state_bytes())
        elif change == "build":
            state["build"] = "0123456789ab"
        elif change == "format":
            state["format"] = 99
        elif change == "values":
            del state["values"]["m"]
        else:
            state = [1, 2, 3]
        assert s.raw_step(s.t, 1e-3) == OK
        s.t += 1e-3
        before, outs = s.state_bytes(), _outputs(s)
        assert _restore_bytes(s, json.dumps(state).encode()) == OK
        msg = s.errors()[-1]
        assert "fmi2SetFMUstate refused, the state is unchanged" in msg
        if change == "model":
            assert "'Trajectory'" in msg and "'PMLMPlant'" in msg
        if change == "build":
            assert "'0123456789ab'" in msg
        assert s.state_bytes() == before and _outputs(s) == outs  # no fabricated outputs
        assert "fmi2SetFMUstate refused" in _refused_step(s)
        assert s.raw_step(s.t, 1e-3) == OK
    finally:
        s.close()
        other.close()


def test_fmu_state_pointer_of_another_model_is_refused(fmus):
    s = _stepped(fmus, "RobustBoundedController")
    other = _stepped(fmus, "Disturbance")
    try:
        before = s.state_bytes()
        state = other.fmu.getFMUstate()
        assert s.raw("fmi2SetFMUstate", state) == OK
        other.fmu.freeFMUstate(state)
        assert "'Disturbance'" in s.errors()[-1] and s.state_bytes() == before
        assert "fmi2SetFMUstate refused" in _refused_step(s)
    finally:
        s.close()
        other.close()


GARBAGE = '''
    import os, sys
    sys.path.insert(0, "tests")
    from fmu_util import Slave
    s = Slave(sys.argv[1]).init()
    from fmpy.fmi2 import fmi2FMUstate
    import ctypes
    blob = b"\\x00garbage, not a state"
    buf = ctypes.create_string_buffer(blob, size=len(blob))
    state = fmi2FMUstate()
    status = s.raw("fmi2DeSerializeFMUstate", buf, len(buf), ctypes.byref(state))
    print("STATUS", status)
    for m in s.messages:
        print("MSG", m[0], m[2].replace("\\n", " "))
    # the FMUs' own binary (pmlm_model.fmus.native) keeps the instance usable after fmi2Error
    s.set("v", 1.0)
    print("STEP", s.status_step(1e-3), s.get("y") > 0.0)
    s.close()
    print("FREED")
    sys.stdout.flush()
'''


def test_garbage_fmu_state_bytes_are_an_error_with_a_message(fmus):
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(GARBAGE), str(fmus["PMLMPlant"])],
                         capture_output=True, text=True, timeout=60, cwd=REPO)
    assert out.returncode == 0, out.stderr[-2000:]
    assert f"STATUS {ERROR}" in out.stdout
    assert "are not a serialized PMLM FMU state" in out.stdout
    assert f"STEP {OK} True" in out.stdout and "FREED" in out.stdout
