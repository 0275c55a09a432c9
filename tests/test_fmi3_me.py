"""The FMI 3.0 Model Exchange FMUs (pmlm_model.fmus.builder): built, validated, run by fmpy."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("pythonfmu3")

from fmpy import extract, read_model_description, simulate_fmu  # noqa: E402
from fmpy.fmi3 import FMU3Model  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402

from pmlm_model import core  # noqa: E402
from pmlm_model.fmus.builder import build_fmus  # noqa: E402
from pmlm_model.interfaces import INTERFACES  # noqa: E402


@pytest.fixture(scope="module")
def me_fmus(tmp_path_factory):
    dest = tmp_path_factory.mktemp("fmi3_me")
    return {p.stem: p for p in build_fmus(dest=dest, fmi="3.0", interface="me")}


def test_four_me_fmus_validate_and_rebuild_byte_identical(me_fmus, tmp_path):
    assert sorted(me_fmus) == sorted(INTERFACES)
    for path in me_fmus.values():
        assert validate_fmu(str(path)) == []
        md = read_model_description(str(path))
        assert md.fmiVersion == "3.0" and md.modelExchange is not None
        assert md.coSimulation is None
    again = {p.stem: p for p in build_fmus(dest=tmp_path, fmi="3.0", interface="me")}
    for name, path in me_fmus.items():
        assert again[name].read_bytes() == path.read_bytes()


def test_plant_states_and_derivatives_declared(me_fmus):
    md = read_model_description(str(me_fmus["PMLMPlant"]))
    by_vr = {v.valueReference: v for v in md.modelVariables}
    ders = [(by_vr[d.variable.valueReference].name, d.variable.derivative.name)
            for d in md.derivatives]
    assert ders == [("y_dot", "y"), ("y_ddot", "y_dot")]
    assert md.numberOfContinuousStates == 2
    for name in ("RobustBoundedController", "Trajectory", "Disturbance"):
        assert read_model_description(str(me_fmus[name])).numberOfContinuousStates == 0
    # y and y_dot do not depend on the inputs: no algebraic loop through the controller
    outs = {o.variable.name: {d.name for d in o.dependencies} for o in md.outputs}
    assert outs["y"] == {"y"} and outs["y_dot"] == {"y_dot"}
    assert {"v", "F_ext"} <= outs["y_ddot"]


def test_plant_under_fmpy_cvode_equals_radau_of_core(me_fmus):
    """fmpy's own ME simulation (CVode BDF) of the plant against scipy Radau of the core.

    Constant inputs: fmpy's CVode right-hand side does not re-apply a time-varying input
    (inputs are set at output points only), so a varying input would test fmpy's input
    handling, not the FMU."""
    start = {"y0": 0.001, "v": 100.0, "F_ext": -1.5, "dm_freq": 3.0, "dm_amp": 0.5}
    res = simulate_fmu(str(me_fmus["PMLMPlant"]), stop_time=2.0, output=["y", "y_dot"],
                       output_interval=0.01, relative_tolerance=1e-8, start_values=start)
    p = core.PlantParams(dm_freq=3.0, dm_amp=0.5)
    ref = solve_ivp(lambda t, x: [x[1], core.acceleration(p, t, x[0], x[1], 100.0, -1.5)],
                    (0.0, 2.0), [0.001, 0.0], method="Radau", rtol=1e-11, atol=1e-13,
                    t_eval=res["time"])
    assert ref.success
    assert res["y"][-1] > 1.0  # it moved (past the stiction)
    assert np.max(np.abs(ref.y[0] - res["y"])) <= 1e-6


def _model(path, name="inst"):
    d = extract(str(path))
    md = read_model_description(d)
    fmu = FMU3Model(guid=md.guid, unzipDirectory=d,
                    modelIdentifier=md.modelExchange.modelIdentifier, instanceName=name)
    messages = []
    fmu.instantiate(logMessage=lambda env, status, cat, msg: messages.append((status, msg)))
    return fmu, {v.name: v.valueReference for v in md.modelVariables}, messages


def test_disturbance_pulse_edges_are_time_events(me_fmus):
    fmu, vr, _ = _model(me_fmus["Disturbance"])
    fmu.setString([vr["start_times"]], ["0.5, 2"])
    fmu.setFloat64([vr["width"], vr["amplitude"]], [0.25, 3.0])
    fmu.setInt64([vr["shape"]], [0])
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    events = []
    t = 0.0
    while True:
        *_, defined, nxt = fmu.updateDiscreteStates()
        if not defined:
            break
        events.append(nxt)
        t = nxt
        fmu.setTime(t)
    assert events == [0.5, 0.75, 2.0, 2.25]
    fmu.setTime(0.6)
    assert fmu.getFloat64([vr["F_ext"]]) == [3.0]
    fmu.terminate()
    fmu.freeInstance()


def test_trajectory_and_controller_are_algebraic(me_fmus):
    fmu, vr, _ = _model(me_fmus["Trajectory"])
    fmu.setInt64([vr["kind"]], [1])
    fmu.setFloat64([vr["amplitude"], vr["omega"], vr["t0"]], [0.02, 2.0, 0.1])
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    *_, defined, nxt = fmu.updateDiscreteStates()
    assert defined and nxt == 0.1
    fmu.setTime(1.3)
    ref = core.Trajectory(kind=core.TrajectoryKind.SINE, amplitude=0.02, omega=2.0, t0=0.1)
    got = fmu.getFloat64([vr["y_ref"], vr["y_ref_dot"], vr["y_ref_ddot"]])
    assert got == list(ref.evaluate(1.3))
    fmu.terminate()
    fmu.freeInstance()

    fmu, vr, messages = _model(me_fmus["RobustBoundedController"])
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    x = (0.004, 0.01, 0.005, 0.0, 0.0)
    fmu.setFloat64([vr[n] for n in ("y", "y_dot", "y_ref", "y_ref_dot", "y_ref_ddot")], x)
    out = core.control(core.ControllerParams(), *x)
    assert fmu.getFloat64([vr["v"], vr["rho"]]) == [out.v, out.rho]
    # a non-finite input is refused with an fmi3Error message; the previous value stays
    fmu.setFloat64([vr["y"]], [math.nan])
    assert fmu.getFloat64([vr["y"]]) == [0.004]
    assert any(status == 3 and "y = nan is not a finite number" in msg.decode()
               for status, msg in messages)
    fmu.terminate()
    fmu.freeInstance()
