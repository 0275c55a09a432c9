"""FMI 2.0 input and output derivatives of the plant and the controller FMUs (through fmpy
and the FMUs' own binary): canInterpolateInputs, maxOutputDerivativeOrder = 1."""

from __future__ import annotations

import ctypes

import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu
from fmu_util import Slave

from pmlm_model.core import ControllerParams, PlantParams, PlantState, control_rates, plant_step

PLANT, CONTROLLER = "PMLMPlant", "RobustBoundedController"


def test_capabilities_in_the_model_description(fmus) -> None:
    for name, path in fmus.items():
        cs = read_model_description(str(path)).coSimulation
        declared = name in (PLANT, CONTROLLER)
        assert cs.canInterpolateInputs is declared
        assert cs.maxOutputDerivativeOrder == (1 if declared else 0)
        assert validate_fmu(str(path)) == []


def _plant(fmus, **params) -> Slave:
    return Slave(fmus[PLANT], params={"y0": 0.01, "y_dot0": 0.02, **params}).init()


def test_plant_integrates_the_ramp_of_one_step_then_holds(fmus) -> None:
    s = _plant(fmus)
    try:
        s.set("v", 10.0)
        s.set("F_ext", 0.5)
        s.fmu.setRealInputDerivatives([s.vr["v"], s.vr["F_ext"]], [1, 1], [400.0, -30.0])
        s.step(2e-3)
        p, start = PlantParams(), PlantState(0.0, 0.01, 0.02)
        want, h_next = plant_step(p, start, 10.0, 0.5, 2e-3, 1e-3, 1, 1e-8, None, 400.0, -30.0)
        assert s.gets(["y", "y_dot"]) == [want.y, want.y_dot]
        # the held inputs are now the ramp's end; the next step holds them (rates dropped)
        assert s.gets(["v", "F_ext"]) == pytest.approx([10.8, 0.44], rel=1e-12)
        v1, f1 = s.gets(["v", "F_ext"])
        s.step(1e-3)
        again, _ = plant_step(p, want, v1, f1, 1e-3, 1e-3, 1, 1e-8, h_next)
        assert s.gets(["y", "y_dot"]) == [again.y, again.y_dot]
    finally:
        s.close()


def test_plant_state_keeps_the_rates(fmus) -> None:
    """A state taken after the rates were set replays the ramp exactly (rollback)."""
    s = _plant(fmus)
    try:
        s.set("v", 10.0)
        s.fmu.setRealInputDerivatives([s.vr["v"]], [1], [500.0])
        state = s.fmu.getFMUstate()
        s.step(1e-3)
        first = s.gets(["y", "y_dot"])
        s.fmu.setFMUstate(state)
        s.t = 0.0
        s.step(1e-3)
        assert s.gets(["y", "y_dot"]) == first
        blob = s.fmu.serializeFMUstate(state)
        s.fmu.setFMUstate(s.fmu.deSerializeFMUstate(blob))
        s.t = 0.0
        s.step(1e-3)
        assert s.gets(["y", "y_dot"]) == first
        s.fmu.freeFMUstate(state)
    finally:
        s.close()


def test_plant_output_derivatives(fmus) -> None:
    s = _plant(fmus)
    try:
        s.set("v", 10.0)
        got = s.fmu.getRealOutputDerivatives([s.vr["y"], s.vr["y_dot"]], [1, 1])
        assert list(got) == [0.02, s.get("y_ddot")]
        # the state's rates alone (computed without the rest) are those of the full set
        names = ["y", "y_dot", "y_ddot", "F_fric", "F_ripple", "m_actual"]
        full = s.fmu.getRealOutputDerivatives([s.vr[n] for n in names], [1] * 6)
        assert list(full[:2]) == list(got)
        assert list(s.fmu.getRealOutputDerivatives([s.vr["y_dot"]], [1])) == [got[1]]
    finally:
        s.close()


def _raw(s: Slave, fname: str, vr: int, order: int, value: float) -> int:
    return s.raw(fname, (ctypes.c_uint * 1)(vr), 1, (ctypes.c_int * 1)(order),
                 (ctypes.c_double * 1)(value))


@pytest.mark.parametrize("what, vr_name, order, value, message", [
    ("an output", "y", 1, 1.0, "variable y (value reference"),
    ("a parameter", "m", 1, 1.0, "variable m (value reference"),
    ("order 2", "v", 2, 1.0, "order 2 of v is not supported"),
    ("a NaN rate", "v", 1, float("nan"), "the rate of input v = nan is not a finite number"),
])
def test_plant_refuses_bad_input_derivatives(fmus, what, vr_name, order, value,
                                             message) -> None:
    s = _plant(fmus)
    try:
        before = s.state_bytes()
        status = _raw(s, "fmi2SetRealInputDerivatives", s.vr[vr_name], order, value)
        assert status == 3, what
        assert any(message in m for m in s.errors()), s.errors()
        assert s.state_bytes() == before
    finally:
        s.close()


def test_output_derivatives_of_an_input_or_order_2_are_refused(fmus) -> None:
    s = _plant(fmus)
    try:
        out = (ctypes.c_double * 1)()
        for vr, order in ((s.vr["v"], 1), (s.vr["y"], 2)):
            status = s.raw("fmi2GetRealOutputDerivatives", (ctypes.c_uint * 1)(vr), 1,
                           (ctypes.c_int * 1)(order), out)
            assert status == 3
        assert any("is not a Real output" in m for m in s.errors())
        assert any("order 2 of y is not supported" in m for m in s.errors())
    finally:
        s.close()


def test_trajectory_has_no_derivatives(fmus) -> None:
    s = Slave(fmus["Trajectory"]).init()
    try:
        out = (ctypes.c_double * 1)()
        vr = s.vr["y_ref"]
        status = s.raw("fmi2GetRealOutputDerivatives", (ctypes.c_uint * 1)(vr), 1,
                       (ctypes.c_int * 1)(1), out)
        assert status == 3 and s.errors()
    finally:
        s.close()


def test_controller_rate_by_the_chain_rule(fmus) -> None:
    """dv/dt from core.control_rates: y's rate is the input y_dot unless the master sets
    one; y_dot's rate (the acceleration) only from the master; the rates last until the
    next doStep."""
    s = Slave(fmus[CONTROLLER], params={"constrained": True, "Kp": 100.0}).init()
    u = {"y": 0.05, "y_dot": 0.1, "y_ref": 0.06, "y_ref_dot": 0.02, "y_ref_ddot": -0.3}
    cp = ControllerParams(constrained=True, Kp=100.0)
    names = ["v", "e", "x", "x_ref", "rho", "h_stable"]
    vrs = [s.vr[n] for n in names]
    try:
        for k, x in u.items():
            s.set(k, x)
        args = list(u.values())
        held = control_rates(cp, *args, 0.1, 0.0, 0.02, -0.3, 0.0)
        assert list(s.fmu.getRealOutputDerivatives(vrs, [1] * 6)) == [
            held.v, held.e, held.x, held.x_ref, held.rho, held.h_stable]
        s.fmu.setRealInputDerivatives([s.vr["y_dot"], s.vr["y_ref_ddot"]], [1, 1],
                                      [2.5, 0.7])
        rates = control_rates(cp, *args, 0.1, 2.5, 0.02, -0.3, 0.7)
        assert s.fmu.getRealOutputDerivatives([s.vr["v"]], [1])[0] == rates.v != held.v
        s.step(1e-4)
        assert s.fmu.getRealOutputDerivatives([s.vr["v"]], [1])[0] == held.v
    finally:
        s.close()
