"""Bad inputs and parameters: a clean logged message, an error status, no NaN, no crash.

The setters return fmi2OK (pythonfmu's cannot fail one value of a batch): the
message is logged with status fmi2Error and the bad value is refused; then
exitInitializationMode and doStep return fmi2Error until it is corrected (the
FMUs' own binary (pmlm_model/fmus/native) turns the FMU's FmiError into fmi2Error
and keeps the instance usable). fmi2Discard only where a shorter step may pass.
Every test here frees its instances, so a crash would show.
"""

from __future__ import annotations

import math

import pytest
from fmu_util import WRAPPER_ECHO, Slave

FMI_ERROR, FMI_DISCARD = 3, 2


def _error_messages(s):
    """The FMU's own error messages (not the wrapper's echo after each fmi2Error)."""
    return [m for m in s.messages if m[0] == FMI_ERROR and m[1] == "logStatusError"
            and not m[2].startswith(WRAPPER_ECHO)]


@pytest.mark.parametrize("fmu,var", [
    ("PMLMPlant", "v"), ("PMLMPlant", "F_ext"), ("RobustBoundedController", "y"),
    ("RobustBoundedController", "y_ref_ddot"),
])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_input(fmus, fmu, var, bad):
    s = Slave(fmus[fmu]).init()
    try:
        s.set(var, bad)  # fmi2OK, but refused and logged
        (msg,) = _error_messages(s)
        assert f"input {var} = {bad!r} is not a finite number" in msg[2]
        assert "at t = 0.0 s" in msg[2] and fmu in msg[2] and "'inst'" in msg[2]
        # the bad value was not taken, outputs stay finite, doStep is refused
        assert s.get(var) == 0.0
        assert all(math.isfinite(s.get(u.variable.name)) for u in s.md.outputs)
        assert s.status_step(1e-3) == FMI_ERROR
        assert f"input {var} = {bad!r}" in _error_messages(s)[-1][2]
        s.set(var, 0.001)  # corrected: runs again
        assert s.status_step(1e-3) == 0
    finally:
        s.close()


def test_a_failed_call_logs_one_line(fmus):
    """The reason is the only line: the binary adds no echo of the FmiError after it."""
    s = Slave(fmus["PMLMPlant"]).init()
    try:
        before = len(s.messages)
        s.set("v", math.nan)  # refused: one line
        assert len(s.messages) == before + 1
        assert s.status_step(1e-3) == FMI_ERROR  # the refusal again: one more line
        assert len(s.messages) == before + 2 and not s.echoes()
        assert s.messages[-1][0] == FMI_ERROR and "input v = nan" in s.messages[-1][2]
    finally:
        s.close()


@pytest.mark.parametrize("fmu,params,text", [
    ("PMLMPlant", {"m": -1.0}, "parameter m = -1.0 is invalid"),
    ("PMLMPlant", {"h_int": 0.0}, "parameter h_int = 0.0 is invalid"),
    ("PMLMPlant", {"R": math.nan}, "parameter R = nan is not a finite number"),
    ("PMLMPlant", {"dm_amp": -2.0}, "mass m(t) = -0.6"),
    ("RobustBoundedController", {"y_min": 0.2}, "parameter y_max = 0.101 is invalid"),
    ("RobustBoundedController", {"Kv": -1.0}, "parameter Kv = -1.0 is invalid"),
    ("Trajectory", {"kind": 7}, "parameter kind = 7 is invalid"),
    ("Trajectory", {"kind": 2, "rise_time": 0.0}, "parameter rise_time = 0.0 is invalid"),
    ("Disturbance", {"start_times": "7, nine"}, "parameter start_times = '7, nine' is invalid"),
    ("Disturbance", {"width": -0.1}, "parameter width = -0.1 is invalid"),
    ("Disturbance", {"shape": 3}, "parameter shape = 3 is invalid"),
])
def test_invalid_parameter(fmus, fmu, params, text):
    s = Slave(fmus[fmu], start_time=math.pi / 2 / 0.01 if "dm_amp" in params else 0.0)
    try:
        for k, v in params.items():
            s.set(k, v)
        s.init(status=FMI_ERROR)
        msgs = _error_messages(s)
        assert len(msgs) == 1 and text in msgs[0][2], s.messages
        assert all(math.isfinite(s.get(u.variable.name)) for u in s.md.outputs
                   if u.variable.type == "Real")
        assert s.status_step(1e-3) == FMI_ERROR
        assert text in _error_messages(s)[-1][2]
    finally:
        s.close()


def test_mass_turning_negative_during_a_run(fmus):
    s = Slave(fmus["PMLMPlant"], params={"dm_amp": 2.0, "dm_freq": 1.0}).init()
    try:
        s.set("v", 3.0)
        for _ in range(100):
            y_before = s.get("y")
            status = s.status_step(0.05)
            if status != 0:
                assert status == FMI_ERROR  # no shorter step gets past m(t) <= 0
                break
        else:
            pytest.fail("m(t) never turned negative")
        (msg,) = _error_messages(s)
        assert "mass m(t) = " in msg[2] and "is not positive" in msg[2]
        assert s.get("y") == y_before
        # nothing moved on the failed step, outputs are finite
        assert all(math.isfinite(s.get(n)) for n in ("y", "y_dot"))
    finally:
        s.close()


def test_constrained_controller_outside_the_bounds(fmus):
    s = Slave(fmus["RobustBoundedController"]).init()
    try:
        v_ok = s.get("v")
        s.set("y", 0.2)
        assert s.get("v") == v_ok and s.get("x") == 0.0  # last finite values, never NaN
        assert s.status_step(1e-4) == FMI_DISCARD  # a trial step that left the bound
        msgs = _error_messages(s)
        assert len(msgs) == 2  # one for the reads (not repeated), one for doStep
        assert all("y = 0.2 m is outside the open interval (y_min, y_max)" in m[2] for m in msgs)
        s.set("y", 0.05)  # recovers
        assert math.isfinite(s.get("v")) and s.status_step(1e-4) == 0
        s.set("y_ref", -0.101)
        assert s.status_step(1e-4) == FMI_ERROR  # the reference outside: no step helps
        assert "y_ref = -0.101 m is outside" in _error_messages(s)[-1][2]
    finally:
        s.close()


def test_baseline_controller_accepts_any_position(fmus):
    s = Slave(fmus["RobustBoundedController"], params={"constrained": False}).init()
    try:
        s.set("y", 0.2)
        assert math.isfinite(s.get("v")) and s.status_step(1e-4) == 0
    finally:
        s.close()


def test_overflowing_plant_is_an_error_not_a_nan(fmus):
    s = Slave(fmus["PMLMPlant"]).init()
    try:
        s.set("v", 1e308)
        statuses = [s.status_step(0.5) for _ in range(5)]
        assert FMI_DISCARD in statuses  # the integrator gave up: a shorter step may pass
        msg = _error_messages(s)[-1][2]
        assert any(words in msg for words in ("non-finite state", "doStep failed",
                                              "the plant sub-step fell below"))
        assert all(math.isfinite(s.get(n)) for n in ("y", "y_dot", "F_fric", "F_ripple"))
    finally:
        s.close()
