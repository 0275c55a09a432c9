"""The Model Exchange FMUs, FMI 2.0 and 3.0 alike: built, validated, their slave classes
driven through the ME calls, run by fmpy.

Parametrised over the standard as FMPy's tests are over fmi_version. The slave-class
tests import the FMU's own bundled slave module (as its binary does) and make the calls
the binary maps the ME functions to (``set_time``, ``set_continuous_states``,
``get_continuous_state_derivatives``, ``update_discrete_states``, ...); the fmpy tests
need the FMU's binary to serve the standard's ME entry points and are skipped where it
does not (FMI 2.0 before pmlm_model/fmus/native has them).
"""

from __future__ import annotations

import ctypes
import importlib
import json
import math
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.validation import validate_fmu
from scipy.integrate import solve_ivp

from pmlm_model import core
from pmlm_model.fmus.builder import build_fmus
from pmlm_model.interfaces import INTERFACES

STANDARDS = ("2.0", "3.0")


def _needs(fmi: str) -> None:
    if fmi == "3.0":
        pytest.importorskip("pythonfmu3")


@pytest.fixture(scope="module", params=STANDARDS)
def me(request, tmp_path_factory) -> tuple[str, dict[str, Path]]:
    """(FMI version, name -> path) of the four Model Exchange FMUs of one standard."""
    fmi = request.param
    _needs(fmi)
    dest = tmp_path_factory.mktemp(f"me{fmi[0]}")
    return fmi, {p.stem: p for p in build_fmus(dest=dest, fmi=fmi, interface="me")}


def test_four_me_fmus_validate_and_rebuild_byte_identical(me, tmp_path):
    fmi, fmus = me
    assert sorted(fmus) == sorted(INTERFACES)
    for path in fmus.values():
        assert validate_fmu(str(path)) == []
        md = read_model_description(str(path))
        assert md.fmiVersion == fmi and md.modelExchange is not None
        assert md.coSimulation is None
    again = {p.stem: p for p in build_fmus(dest=tmp_path, fmi=fmi, interface="me")}
    for name, path in fmus.items():
        assert again[name].read_bytes() == path.read_bytes()


def test_plant_states_and_derivatives_declared(me):
    _, fmus = me
    md = read_model_description(str(fmus["PMLMPlant"]))
    ders = [(d.variable.name, d.variable.derivative.name) for d in md.derivatives]
    assert ders == [("y_dot", "y"), ("y_ddot", "y_dot")]
    assert md.numberOfContinuousStates == 2
    for name in ("RobustBoundedController", "Trajectory", "Disturbance"):
        assert read_model_description(str(fmus[name])).numberOfContinuousStates == 0
    # y and y_dot do not depend on the inputs: no algebraic loop through the controller
    outs = {o.variable.name: {d.name for d in o.dependencies} for o in md.outputs}
    assert outs["y"] == {"y"} and outs["y_dot"] == {"y_dot"}
    assert {"v", "F_ext"} <= outs["y_ddot"]


# -- the slave classes through the ME calls (what the binary maps the C functions to) ---


class Slave:
    """One instance of an FMU's bundled slave class, set and read by variable name."""

    def __init__(self, fmi: str, path: Path, tmp: Path) -> None:
        with zipfile.ZipFile(path) as zf:
            zf.extractall(tmp)
            module = zf.read("resources/slavemodule.txt").decode().strip()
        resources = str(tmp / "resources")
        sys.path.insert(0, resources)
        try:
            cls = getattr(importlib.import_module(module), path.stem)
        finally:
            sys.path.remove(resources)
        self.cls = cls
        self.s = cls(instance_name="t", resources=resources)
        self.fmi = fmi
        self.vr = {v.name: i for i, v in enumerate(INTERFACES[path.stem].VARIABLES)}
        if fmi == "2.0":  # pythonfmu numbers the variables in registration order too
            self.vr = {v.name: v.value_reference for v in self.s.vars.values()}

    def set(self, **values) -> None:
        for name, x in values.items():
            vr = [self.vr[name]]
            if isinstance(x, str):
                self.s.set_string(vr, [x])
            elif isinstance(x, bool) or isinstance(x, int):
                kind = "integer" if self.fmi == "2.0" else "int64"
                getattr(self.s, f"set_{kind}")(vr, [x])
            else:
                getattr(self.s, "set_real" if self.fmi == "2.0" else "set_float64")(vr, [x])

    def get(self, *names) -> list[float]:
        read = self.s.get_real if self.fmi == "2.0" else self.s.get_float64
        return list(read([self.vr[n] for n in names]))

    def init(self, start: float = 0.0):
        self.s.setup_experiment(start)
        self.s.enter_initialization_mode()
        self.s.exit_initialization_mode()
        return self

    def errors(self) -> list[str]:
        return [str(m.msg) for m in self.s.log_queue if int(m.status) >= 3]


@pytest.fixture
def slave(me, tmp_path):
    fmi, fmus = me
    return lambda name: Slave(fmi, fmus[name], tmp_path / name)


def test_slave_class_serves_model_exchange_only(slave):
    s = slave("PMLMPlant")
    assert s.cls.FMI_INTERFACES == ("ModelExchange",)
    assert s.s.get_number_of_continuous_states() == 2
    assert s.s.get_nominals_of_continuous_states(2) == [0.01, 1.0]
    assert s.s.get_number_of_event_indicators() == 0


def test_plant_derivatives_through_the_slave_equal_the_core(slave):
    """The host's loop, made in Python: set_time, set_continuous_states, the derivatives;
    scipy's Radau through the slave equals Radau of core.acceleration to 1e-9 m."""
    s = slave("PMLMPlant")
    s.set(y0=0.001, dm_freq=3.0, dm_amp=0.5)
    s.init()
    s.set(v=100.0, F_ext=-1.5)
    assert s.s.get_continuous_states() == [0.001, 0.0]

    def rhs(t, x):
        s.s.set_time(t)
        s.s.set_continuous_states(list(x))
        return s.s.get_continuous_state_derivatives()

    p = core.PlantParams(dm_freq=3.0, dm_amp=0.5)
    kw = dict(method="Radau", rtol=1e-10, atol=1e-12, t_eval=np.linspace(0.0, 1.0, 21))
    got = solve_ivp(rhs, (0.0, 1.0), [0.001, 0.0], **kw)
    ref = solve_ivp(lambda t, x: [x[1], core.acceleration(p, t, x[0], x[1], 100.0, -1.5)],
                    (0.0, 1.0), [0.001, 0.0], **kw)
    assert got.success and ref.success
    assert ref.y[0][-1] > 0.1  # it moved
    assert np.max(np.abs(got.y[0] - ref.y[0])) <= 1e-9
    # the outputs at the host's state and time
    s.s.set_time(0.5)
    s.s.set_continuous_states([0.02, 0.3])
    assert s.get("y", "y_dot", "m_actual") == [0.02, 0.3, core.mass(p, 0.5)]
    assert s.get("y_ddot") == [core.acceleration(p, 0.5, 0.02, 0.3, 100.0, -1.5)]


def test_plant_refusals_and_fmu_state(slave):
    s = slave("PMLMPlant")
    s.init()
    s.s.set_continuous_states([0.01])  # one value for two states
    s.s.set_continuous_states([0.01, math.nan])
    assert s.s.get_continuous_states() == [0.0, 0.0]
    assert any("2 finite values expected" in e for e in s.errors())
    s.s.set_continuous_states([0.01, 0.2])
    s.s.set_time(0.25)
    state = s.s._get_fmu_state()
    blob = s.cls._fmu_state_to_bytes(state)
    s.s.set_continuous_states([0.05, -1.0])
    s.s.set_time(0.75)
    s.s._set_fmu_state(s.cls._fmu_state_from_bytes(blob))
    assert s.s.get_continuous_states() == [0.01, 0.2] and s.s._t == 0.25
    # the same parameter checks as the co-simulation plant (core.check_numerics)
    bad = slave("PMLMPlant")
    bad.set(tolerance=2.0)
    bad.s.setup_experiment(0.0)
    bad.s.enter_initialization_mode()
    with pytest.raises(Exception, match="exitInitializationMode"):
        bad.s.exit_initialization_mode()
    assert any("tolerance" in e for e in bad.errors())


def test_disturbance_pulse_edges_are_time_events(slave):
    s = slave("Disturbance")
    s.set(start_times="0.5, 2", width=0.25, amplitude=3.0, shape=0)
    s.init()
    events = []
    while True:
        r = s.s.update_discrete_states()
        if not r.nextEventTimeDefined:
            break
        events.append(r.nextEventTime)
        s.s.set_time(r.nextEventTime)
    assert events == [0.5, 0.75, 2.0, 2.25]
    s.s.set_time(0.6)
    assert s.get("F_ext") == [3.0]


def test_trajectory_and_controller_are_algebraic(slave):
    s = slave("Trajectory")
    s.set(kind=1, amplitude=0.02, omega=2.0, t0=0.1)
    s.init()
    r = s.s.update_discrete_states()
    assert tuple(r)[4:] == (True, 0.1)  # the tuple the binary reads: ..., defined, time
    s.s.set_time(1.3)
    ref = core.Trajectory(kind=core.TrajectoryKind.SINE, amplitude=0.02, omega=2.0, t0=0.1)
    assert s.get("y_ref", "y_ref_dot", "y_ref_ddot") == list(ref.evaluate(1.3))

    c = slave("RobustBoundedController").init()
    x = (0.004, 0.01, 0.005, 0.0, 0.0)
    c.set(**dict(zip(("y", "y_dot", "y_ref", "y_ref_dot", "y_ref_ddot"), x)))
    out = core.control(core.ControllerParams(), *x)
    assert c.get("v", "rho") == [out.v, out.rho]
    # a non-finite input is refused with an error message; the previous value stays
    c.set(y=math.nan)
    assert c.get("y") == [0.004]
    assert any("y = nan is not a finite number" in e for e in c.errors())
    # y outside the bound at a solver's trial point: NaN, so that the solver rejects it
    c.set(y=0.5)
    assert math.isnan(c.get("v")[0])


# -- fmpy runs the FMUs (their binary must serve the standard's ME entry points) ---------


def _binary_serves_me(fmi: str, path: Path) -> bool:
    d = extract(str(path))
    plat = "linux64" if fmi == "2.0" else "x86_64-linux"
    lib = Path(d, "binaries", plat, f"{path.stem}.so")
    if sys.platform != "linux" or not lib.is_file():
        return False
    symbol = "fmi2GetDerivatives" if fmi == "2.0" else "fmi3GetContinuousStateDerivatives"
    return hasattr(ctypes.CDLL(str(lib)), symbol)


@pytest.fixture
def running(me):
    fmi, fmus = me
    if not _binary_serves_me(fmi, fmus["PMLMPlant"]):
        pytest.skip(f"this FMI {fmi} binary has no Model Exchange entry points")
    return me


def test_plant_under_fmpy_cvode_equals_radau_of_core(running):
    """fmpy's own ME simulation (CVode BDF) of the plant against scipy Radau of the core.

    Constant inputs: fmpy's CVode right-hand side does not re-apply a time-varying input
    (inputs are set at output points only), so a varying input would test fmpy's input
    handling, not the FMU."""
    _, fmus = running
    start = {"y0": 0.001, "v": 100.0, "F_ext": -1.5, "dm_freq": 3.0, "dm_amp": 0.5}
    res = simulate_fmu(str(fmus["PMLMPlant"]), stop_time=2.0, output=["y", "y_dot"],
                       output_interval=0.01, relative_tolerance=1e-8, start_values=start)
    p = core.PlantParams(dm_freq=3.0, dm_amp=0.5)
    ref = solve_ivp(lambda t, x: [x[1], core.acceleration(p, t, x[0], x[1], 100.0, -1.5)],
                    (0.0, 2.0), [0.001, 0.0], method="Radau", rtol=1e-11, atol=1e-13,
                    t_eval=res["time"])
    assert ref.success
    assert res["y"][-1] > 1.0  # it moved (past the stiction)
    assert np.max(np.abs(ref.y[0] - res["y"])) <= 1e-6


def test_disturbance_events_under_fmpy(running):
    """fmpy's ME loop stops at the pulse edges (time events): the force is exact on both
    sides of each edge."""
    _, fmus = running
    res = simulate_fmu(str(fmus["Disturbance"]), stop_time=3.0, output_interval=0.05,
                       output=["F_ext"], start_values={"start_times": "0.5, 2",
                                                       "width": 0.25, "amplitude": 3.0,
                                                       "shape": 0})
    pulse = core.PulseTrain(start_times=(0.5, 2.0), width=0.25, amplitude=3.0, shape=0)
    want = [pulse.force(t) for t in res["time"]]
    assert np.max(np.abs(np.array(want) - res["F_ext"])) == 0.0
    assert 3.0 in res["F_ext"]


def test_plain_c_host_runs_each_fmi2_me_fmu_with_no_environment(running, tmp_path):
    """A non-Python host (tests/data/me_host.c: dlopen, fmi2Instantiate(fmi2ModelExchange),
    initialise, event update, states and derivatives) under ``env -i``: the FMU finds its
    Python by itself; the numbers are the core's."""
    fmi, fmus = running
    if fmi != "2.0":
        pytest.skip("an FMI 2.0 host")
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler (cc) available")
    import fmpy

    exe = tmp_path / "me_host"
    subprocess.run([cc, "-std=c99", "-Wall", "-Werror",
                    f"-I{Path(fmpy.__file__).parent / 'c-code'}",
                    str(Path(__file__).parent / "data" / "me_host.c"), "-ldl", "-o", str(exe)],
                   check=True, timeout=120)
    sets = {"PMLMPlant": {"y0": 0.002, "v": 50.0}, "Trajectory": {"t0": 0.25},
            "RobustBoundedController": {}, "Disturbance": {}}
    for name, path in fmus.items():
        d = tmp_path / name
        with zipfile.ZipFile(path) as zf:
            zf.extractall(d)
        md = read_model_description(str(path))
        vr = {v.name: v.valueReference for v in md.modelVariables}
        p = subprocess.run([str(exe), str(d), name, md.guid, str(md.numberOfContinuousStates),
                            *(f"{vr[k]}={x!r}" for k, x in sets[name].items())],
                           capture_output=True, text=True, timeout=120, env={})
        assert p.returncode == 0, (name, p.returncode, p.stderr[-2000:])
        out = p.stdout.split()
        if name == "PMLMPlant":
            a = core.acceleration(core.PlantParams(), 0.0, 0.002, 0.0, 50.0, 0.0)
            assert out[:1] == ["2"] and [float(x) for x in out[1:5]] == [0.002, 0.0, 0.0, a]
        else:
            assert out[0] == "0"
        if name == "Trajectory":
            assert out[1] == "0.25"  # the step at t0: a time event


@pytest.mark.parametrize("field,value,words", [
    ("values", ("h_int", math.nan), "parameter h_int = nan is not a finite number"),
    ("values", ("kind", 7), None),
    ("t", (None, math.inf), "its time inf is not a finite number"),
    ("extra", ("y", math.nan), "is not finite"),
])
def test_a_deserialized_state_with_a_refused_value_is_refused(slave, field, value, words):
    """A serialized FMU state edited to hold what a setter refuses (a NaN parameter, an
    out-of-range Enumeration value, a non-finite time or state): refused with a message,
    the instance unchanged. The same check as the setters' (model.checked_value)."""
    name = "Trajectory" if value[0] == "kind" else "PMLMPlant"
    s = slave(name).init()
    if name == "PMLMPlant":
        s.s.set_continuous_states([0.01, 0.2])
    blob = json.loads(s.cls._fmu_state_to_bytes(s.s._get_fmu_state()))
    if field == "t":
        blob["t"] = value[1]
    else:
        blob[field][value[0]] = value[1]
    before = s.cls._fmu_state_to_bytes(s.s._get_fmu_state())
    s.s._set_fmu_state(s.cls._fmu_state_from_bytes(json.dumps(blob).encode()))
    assert s.cls._fmu_state_to_bytes(s.s._get_fmu_state()) == before
    expected = words or "parameter kind = 7 is invalid: expected a value <= 2 (its max)"
    assert any("refused" in e and expected in e for e in s.errors()), s.errors()
