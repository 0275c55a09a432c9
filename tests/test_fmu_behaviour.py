"""Each FMU alone gives the core's numbers; FMU state, reset and instances."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmu_util import Slave

from pmlm_model import core

PLANT_OUT = ("y", "y_dot", "y_ddot", "F_fric", "F_ripple", "m_actual")
CTRL_IN = ("y", "y_dot", "y_ref", "y_ref_dot", "y_ref_ddot")
CTRL_OUT = ("v", "e", "x", "x_ref", "rho", "h_stable")


def voltage(t: float) -> float:
    return 12.0 * math.sin(25.0 * t) + 6.0


TOL = 1e-8  # the plant's default RODAS3 tolerance


def core_open_loop(p, dt, n, h_int, y0=0.0, yd0=0.0, integrator=0):
    """The core's integration the FMU must reproduce: RK4 (0) or RODAS3 (1), whose
    first sub-step of a doStep is the one the previous doStep suggested."""
    s = core.PlantState(0.0, y0, yd0)
    out = [s]
    h_next = None
    for i in range(n):
        start = core.PlantState(i * dt, s.y, s.y_dot)
        if integrator == 1:
            s, stats = core.integrate_adaptive(p, start, voltage(i * dt), 0.0, dt, h_int, TOL,
                                               0.01 * TOL, TOL, h_next)
            h_next = stats.h_next
        else:
            s = core.integrate(p, start, voltage(i * dt), 0.0, dt, h_int)
        out.append(s)
    return out


@pytest.mark.parametrize("integrator,h_int", [(0, 1e-5), (1, 1e-3)])
def test_plant_low_level_matches_core(fmus, integrator, h_int):
    p = core.PlantParams(dm_amp=0.5, dm_freq=2.0)
    dt, n = 2e-3, 150
    ref = core_open_loop(p, dt, n, h_int, y0=0.01, integrator=integrator)
    s = Slave(fmus["PMLMPlant"], params={"dm_amp": 0.5, "dm_freq": 2.0, "y0": 0.01,
                                         "h_int": h_int, "integrator": integrator}).init()
    try:
        assert s.get("y") == 0.01
        for i in range(n):
            s.t = i * dt
            s.set("v", voltage(i * dt))
            if i == 7:
                y, yd = ref[i].y, ref[i].y_dot
                assert s.get("y_ddot") == core.acceleration(p, i * dt, y, yd, voltage(i * dt), 0.0)
                assert s.get("F_fric") == core.friction_force(p, yd)
                assert s.get("F_ripple") == core.ripple_force(p, y)
                assert s.get("m_actual") == core.mass(p, i * dt)
            s.step(dt)
            assert abs(s.get("y") - ref[i + 1].y) <= 1e-9
            assert abs(s.get("y_dot") - ref[i + 1].y_dot) <= 1e-9
        assert abs(ref[-1].y) > 1e-3  # it moved
    finally:
        s.close()


def test_plant_simulate_fmu_matches_core(fmus):
    """With its defaults (RODAS3) the FMU gives the core's RODAS3 numbers, and they are
    within 1e-8 m of fine RK4 (h_int 1e-5) through the stick and the reversals."""
    p = core.PlantParams()
    dt, n = 1e-3, 200
    t = np.arange(n + 1) * dt
    signal = np.array([(ti, voltage(ti)) for ti in t], dtype=[("time", float), ("v", float)])
    res = simulate_fmu(str(fmus["PMLMPlant"]), stop_time=n * dt, step_size=dt, input=signal,
                       output=["y", "y_dot"], output_interval=dt)
    ref = core_open_loop(p, dt, n, 1e-3, integrator=1)
    rk4 = core_open_loop(p, dt, n, 1e-5)
    assert len(res) == n + 1
    assert np.max(np.abs(res["y"] - [s.y for s in ref])) <= 1e-12
    assert np.max(np.abs(res["y_dot"] - [s.y_dot for s in ref])) <= 1e-12
    assert np.max(np.abs(res["y"] - [s.y for s in rk4])) <= 1e-8


def test_plant_substeps_bound_h_int(fmus):
    """One long doStep equals the core with ceil(dt/h_int) sub-steps."""
    p = core.PlantParams()
    s = Slave(fmus["PMLMPlant"], params={"h_int": 1e-4, "integrator": 0}).init()
    try:
        s.set("v", 20.0)
        s.step(0.0537)
        ref = core.integrate(p, core.PlantState(0.0, 0.0, 0.0), 20.0, 0.0, 0.0537, 1e-4)
        assert s.get("y") == ref.y and s.get("y_dot") == ref.y_dot
    finally:
        s.close()


CTRL_CASES = [
    ({}, (0.05, 0.2, 0.06, 0.01, -0.3)),
    ({}, (-0.1005, -0.4, -0.09, 0.0, 0.0)),
    ({"constrained": False}, (0.05, 0.2, 0.06, 0.01, -0.3)),
    ({"Kp": 120.0, "v_max": 50.0, "F_max": 2.0, "y_min": -0.2, "y_max": 0.2},
     (0.15, -0.1, 0.1, 0.02, 0.1)),
]


@pytest.mark.parametrize("params,inputs", CTRL_CASES)
def test_controller_equals_core_exactly(fmus, params, inputs):
    cp = core.ControllerParams(**params)
    expected = core.control(cp, *inputs)
    s = Slave(fmus["RobustBoundedController"], params=params).init()
    try:
        for name, value in zip(CTRL_IN, inputs):
            s.set(name, value)
        # read before any doStep: direct feedthrough
        got = s.gets(CTRL_OUT)
        assert got == [expected.v, expected.e, expected.x, expected.x_ref, expected.rho,
                       expected.h_stable]
        s.step(1e-6)
        assert s.gets(CTRL_OUT) == got
        s.set("y", inputs[0] * 0.5)
        assert s.get("v") == core.control(cp, inputs[0] * 0.5, *inputs[1:]).v
    finally:
        s.close()


def test_controller_warns_once_per_crossing(fmus):
    s = Slave(fmus["RobustBoundedController"]).init()
    try:
        def warnings():
            return [m for m in s.messages if m[0] == 1 and "h_stable" in m[2]]

        s.set("y", 0.1)  # near the bound: h_stable ~ 8e-6 s
        h_st = s.get("h_stable")
        assert h_st < 1e-4
        for _ in range(3):
            assert s.status_step(1e-4) == 0
        assert len(warnings()) == 1
        assert "exceeds h_stable" in warnings()[0][2] and warnings()[0][1] == "logStatusWarning"
        assert s.status_step(h_st / 2) == 0  # below: re-arms
        s.status_step(1e-4)
        assert len(warnings()) == 2
        s.set("y", 0.0)  # mid-range: large h_stable
        assert s.status_step(1e-4) == 0
        assert len(warnings()) == 2
    finally:
        s.close()


@pytest.mark.parametrize("params", [
    {"kind": 1, "amplitude": 0.095, "omega": 0.25},
    {"kind": 2, "amplitude": 0.1, "t0": 0.01, "rise_time": 0.05},
    {"kind": 0, "amplitude": 0.1, "offset": -0.02, "t0": 0.03},
])
def test_trajectory_equals_core(fmus, params):
    ref = core.Trajectory(**params)
    s = Slave(fmus["Trajectory"], params=params, start_time=0.0).init()
    try:
        t_fmu = 0.0  # the FMU's time: the last communication point + step
        for i in range(80):
            assert s.gets(("y_ref", "y_ref_dot", "y_ref_ddot")) == list(ref.evaluate(t_fmu))
            s.t = i * 1e-3
            s.step(1e-3)
            t_fmu = i * 1e-3 + 1e-3
    finally:
        s.close()


def test_trajectory_honours_start_time(fmus):
    s = Slave(fmus["Trajectory"], start_time=2.0).init()
    try:
        assert s.get("y_ref") == core.Trajectory().evaluate(2.0)[0]
    finally:
        s.close()


def test_disturbance_equals_core(fmus):
    params = {"start_times": "0.01, 0.05 0.07", "width": 0.015, "amplitude": 4.0,
              "alternate": True, "shape": 1}
    d = core.PulseTrain((0.01, 0.05, 0.07), 0.015, 4.0, True, 1)
    s = Slave(fmus["Disturbance"], params=params).init()
    try:
        assert s.get("start_times") == "0.01, 0.05 0.07"
        seen = []
        t_fmu = 0.0
        for i in range(100):
            seen.append(s.get("F_ext"))
            assert seen[-1] == d.force(t_fmu)
            s.t = i * 1e-3
            s.step(1e-3)
            t_fmu = i * 1e-3 + 1e-3
        assert max(seen) > 3.0 and min(seen) < -3.0
    finally:
        s.close()


def _run(s, n, dt, names, set_input=None):
    out = []
    for i in range(n):
        if set_input:
            set_input(s, i)
        s.step(dt)
        out.append(tuple(s.gets(names)))
    return out


def _plant_input(s, i):
    s.set("v", voltage(s.t) + 0.1 * i)


@pytest.mark.parametrize("serialize", [False, True])
def test_plant_state_round_trip(fmus, serialize):
    s = Slave(fmus["PMLMPlant"], params={"dm_amp": 0.3, "dm_freq": 3.0}).init()
    other = Slave(fmus["PMLMPlant"], name="other").init()
    try:
        _run(s, 5, 1e-3, PLANT_OUT, _plant_input)
        t_saved = s.t
        state = s.fmu.getFMUstate()
        first = _run(s, 20, 1e-3, PLANT_OUT, _plant_input)
        target = s
        if serialize:
            blob = s.fmu.serializeFMUstate(state)
            s.fmu.freeFMUstate(state)
            target = other  # restore into another instance, with other parameters
            state = target.fmu.deSerializeFMUstate(blob)
        target.fmu.setFMUstate(state)
        target.t = t_saved
        second = _run(target, 20, 1e-3, PLANT_OUT, _plant_input)
        assert second == first
    finally:
        s.close()
        other.close()


def test_controller_state_round_trip(fmus):
    s = Slave(fmus["RobustBoundedController"], params={"Kp": 120.0}).init()
    try:
        s.set("y", 0.1)
        s.step(1e-3)  # warns, flag set
        state = s.fmu.getFMUstate()
        t_saved = s.t
        blob = s.fmu.serializeFMUstate(state)
        s.set("y", 0.02)
        s.step(1e-3)
        a = s.gets(CTRL_OUT)
        s.fmu.setFMUstate(s.fmu.deSerializeFMUstate(blob))
        s.t = t_saved  # the restored state's time
        assert s.get("y") == 0.1 and s.get("Kp") == 120.0
        n_warn = len(s.messages)
        s.step(1e-3)
        assert len(s.messages) == n_warn  # the warned-flag was restored too
        s.set("y", 0.02)
        s.step(1e-3)
        assert s.gets(CTRL_OUT) == a
    finally:
        s.close()


def test_reset_gives_a_fresh_run(fmus):
    s = Slave(fmus["PMLMPlant"]).init()
    try:
        first = _run(s, 10, 1e-3, PLANT_OUT, _plant_input)
        s.fmu.reset()
        s.t = 0.0
        assert s.get("y") == 0.0 and s.get("v") == 0.0
        s.fmu.setupExperiment(startTime=0.0)
        s.fmu.enterInitializationMode()
        s.fmu.exitInitializationMode()
        assert _run(s, 10, 1e-3, PLANT_OUT, _plant_input) == first
    finally:
        s.close()


def test_instances_do_not_share_state(fmus):
    a = Slave(fmus["PMLMPlant"], name="a", params={"h_int": 1e-5, "integrator": 0}).init()
    b = Slave(fmus["PMLMPlant"], name="b", params={"y0": 0.02}).init()
    c = Slave(fmus["PMLMPlant"], name="c").init()
    try:
        a.set("v", 30.0)
        b.set("v", -30.0)
        for _ in range(10):
            a.step(1e-3)
            b.step(1e-3)
        assert a.get("y") > 0.0 > b.get("y") - 0.02
        assert c.get("y") == 0.0 and c.get("v") == 0.0
        ref = core.integrate(core.PlantParams(), core.PlantState(0, 0, 0), 30.0, 0.0, 1e-3,
                             1e-5)
        assert abs(a.get("y") - _ten_steps(30.0, 0.0)) < 1e-15 and ref.y > 0
    finally:
        a.close()
        b.close()
        c.close()


def _ten_steps(v, y0):
    p = core.PlantParams()
    s = core.PlantState(0.0, y0, 0.0)
    for i in range(10):
        s = core.integrate(p, core.PlantState(i * 1e-3, s.y, s.y_dot), v, 0.0, 1e-3, 1e-5)
    return s.y


# -- cost model: built once, computed once (counted in the FMU's private core) -----------


def _private_core(fmu_path):
    """The FMU's bundled core package as loaded in this process (by its stamped name)."""
    import sys
    import zipfile

    with zipfile.ZipFile(fmu_path) as zf:
        module = zf.read("resources/slavemodule.txt").decode()
    return sys.modules[f"_pmlm_core_{module.rsplit('_', 1)[1]}"]


def _count(monkeypatch, owner, name, calls):
    real = getattr(owner, name)

    def counted(*args, **kwargs):
        calls[name] = calls.get(name, 0) + 1
        return real(*args, **kwargs)

    monkeypatch.setattr(owner, name, counted)


def test_rollback_does_not_rebuild_the_parameters(fmus, monkeypatch):
    s = Slave(fmus["PMLMPlant"], params={"dm_amp": 0.3}).init()
    c = Slave(fmus["RobustBoundedController"], params={"Kp": 120.0}).init()
    try:
        built = {}
        pcore = _private_core(fmus["PMLMPlant"])
        for cls in (pcore.PlantParams, pcore.ControllerParams):
            _count(monkeypatch, cls, "__post_init__", built)
        s.set("v", 3.0)
        c.set("y", 0.05)
        s.step(1e-3)
        c.step(1e-3)
        first = (s.gets(PLANT_OUT), c.gets(CTRL_OUT))
        for _ in range(3):  # rollback loop of a variable-step master
            states = [x.fmu.getFMUstate() for x in (s, c)]
            t = s.t
            s.step(1e-3)
            c.step(1e-3)
            for x, st in zip((s, c), states):
                x.fmu.setFMUstate(st)
                x.fmu.freeFMUstate(st)
                x.t = t
            assert (s.gets(PLANT_OUT), c.gets(CTRL_OUT)) == first
        assert built == {}  # neither PlantParams nor ControllerParams was constructed again
        # a deserialised state is checked and rebuilt once
        blob = s.fmu.serializeFMUstate(s.fmu.getFMUstate())
        s.fmu.setFMUstate(s.fmu.deSerializeFMUstate(blob))
        assert s.gets(PLANT_OUT) == first[0] and built == {"__post_init__": 1}
    finally:
        s.close()
        c.close()


def test_outputs_are_computed_once_per_point(fmus, monkeypatch):
    s = Slave(fmus["PMLMPlant"]).init()
    c = Slave(fmus["RobustBoundedController"]).init()
    try:
        calls = {}
        pcore = _private_core(fmus["PMLMPlant"])
        for name in ("friction_force", "ripple_force", "acceleration", "mass", "control"):
            _count(monkeypatch, pcore, name, calls)
        s.set("v", 3.0)
        s.step(1e-3)
        for _ in range(3):
            s.gets(PLANT_OUT)
        assert calls == {"friction_force": 1, "ripple_force": 1, "acceleration": 1, "mass": 1}
        s.set("v", 4.0)  # an input change: a new point (computed together, once)
        for _ in range(2):
            s.gets(PLANT_OUT)
        assert calls == {"friction_force": 2, "ripple_force": 2, "acceleration": 2, "mass": 2}
        s.step(1e-3)  # a step: a new point for all
        s.gets(["y", "y_dot"])  # the state: nothing to compute
        assert calls["acceleration"] == 2
        s.gets(PLANT_OUT)
        assert calls == {"friction_force": 3, "ripple_force": 3, "acceleration": 3, "mass": 3}
        c.set("y", 0.05)
        for _ in range(3):
            c.gets(CTRL_OUT)
        c.step(1e-4)  # the controller's outputs do not depend on time
        c.gets(CTRL_OUT)
        assert calls["control"] == 1
        c.set("y_ref", 0.01)
        c.gets(CTRL_OUT)
        assert calls["control"] == 2
    finally:
        s.close()
        c.close()
