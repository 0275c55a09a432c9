"""The co-simulation FMUs of both standards: FMI 3.0 (pmlm_model.fmus.builder, fmi="3.0")
as the FMI 2.0 FMUs' twins, and the behaviour both share, parametrised over the standard
(the same model in fmu_src/ under each adapter: the same refusals and warnings)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pythonfmu3")

from fmpy import extract, read_model_description, simulate_fmu  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi3 import FMU3Slave  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

from pmlm_model import core  # noqa: E402
from pmlm_model.cli import main  # noqa: E402
from pmlm_model.fmus.builder import build_fmus  # noqa: E402
from pmlm_model.interfaces import INTERFACES  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from fmu_util import Slave as Slave2  # noqa: E402


@pytest.fixture(scope="module")
def fmi3_dir(tmp_path_factory):
    """``pmlm build --fmi 3 --interface me|cs --dest DIR/me|cs``."""
    dest = tmp_path_factory.mktemp("fmi3")
    for kind in ("me", "cs"):
        assert main(["build", "--fmi", "3", "--interface", kind, "--dest",
                     str(dest / kind)]) == 0
    return dest


def test_pmlm_build_fmi3_writes_eight_valid_fmus(fmi3_dir):
    for kind in ("me", "cs"):
        names = sorted(p.stem for p in (fmi3_dir / kind).glob("*.fmu"))
        assert names == sorted(INTERFACES)
        for name in names:
            path = fmi3_dir / kind / f"{name}.fmu"
            assert validate_fmu(str(path)) == []
            md = read_model_description(str(path))
            assert md.fmiVersion == "3.0" and md.instantiationToken
            assert (md.coSimulation is not None) == (kind == "cs")
            assert (md.modelExchange is not None) == (kind == "me")


def test_cs_plant_equals_the_fmi2_plant(fmi3_dir, tmp_path):
    """fmpy.simulate_fmu of both plants on the same varying input, both integrators."""
    fmi2 = build_fmus(["PMLMPlant"], dest=tmp_path)[0]
    ts = np.linspace(0.0, 1.0, 101)
    sig = np.array(list(zip(ts, 80.0 * np.sin(2 * np.pi * ts), np.full(ts.size, 0.5))),
                   dtype=[("time", float), ("v", float), ("F_ext", float)])
    for integrator in (1, 0):
        runs = [simulate_fmu(str(p), stop_time=1.0, step_size=1e-3, output_interval=1e-3,
                             input=sig, output=["y", "y_dot"],
                             start_values={"y0": 0.001, "integrator": integrator})
                for p in (fmi3_dir / "cs" / "PMLMPlant.fmu", fmi2)]
        assert runs[0]["y"].size == runs[1]["y"].size == 1001
        assert abs(runs[0]["y"][-1] - 0.001) > 1e-3  # it moved
        assert np.max(np.abs(runs[0]["y"] - runs[1]["y"])) <= 1e-12


def _slave(path):
    d = extract(str(path))
    md = read_model_description(d)
    fmu = FMU3Slave(guid=md.guid, unzipDirectory=d,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="p")
    messages = []
    fmu.instantiate(loggingOn=True,
                    logMessage=lambda env, status, cat, msg: messages.append((status,
                                                                              msg.decode())))
    return fmu, {v.name: v.valueReference for v in md.modelVariables}, messages


def test_cs_plant_state_get_set_serialize_and_refusals(fmi3_dir):
    fmu, vr, messages = _slave(fmi3_dir / "cs" / "PMLMPlant.fmu")
    fmu.setFloat64([vr["y0"]], [0.002])
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.setFloat64([vr["v"]], [60.0])
    fmu.doStep(0.0, 0.01)
    state = fmu.getFMUState()
    blob = fmu.serializeFMUState(state)
    fmu.doStep(0.01, 0.01)
    after = fmu.getFloat64([vr["y"], vr["y_dot"]])
    fmu.setFMUState(state)
    fmu.doStep(0.01, 0.01)
    assert fmu.getFloat64([vr["y"], vr["y_dot"]]) == after
    fmu.setFMUState(fmu.deserializeFMUState(blob))
    fmu.doStep(0.01, 0.01)
    assert fmu.getFloat64([vr["y"], vr["y_dot"]]) == after
    # refusals: fmi3Error with a message, nothing moves, the instance stays usable
    with pytest.raises(FMICallException, match="error"):
        fmu.doStep(0.5, 0.01)
    assert any(s == 3 and "is not the FMU's current time" in m for s, m in messages)
    with pytest.raises(FMICallException, match="error"):
        fmu.doStep(0.02, -1.0)
    assert fmu.getFloat64([vr["y"], vr["y_dot"]]) == after
    fmu.setFloat64([vr["m"]], [2.0])  # a fixed parameter after initialisation: refused
    assert fmu.getFloat64([vr["m"]]) == [1.4]
    assert any(s == 3 and "parameter m is fixed" in m for s, m in messages)
    fmu.doStep(0.02, 0.01)
    fmu.terminate()
    fmu.freeInstance()


# -- the same model under both adapters --------------------------------------------------


class Slave3:
    """An FMU3Slave with Slave2's (tests/fmu_util.py) calls: set/get by name, init with
    the expected status, status_step, the (status, category, message) log."""

    def __init__(self, path, params=None):
        d = extract(str(path))
        md = read_model_description(d)
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.types = {v.name: v.type for v in md.modelVariables}
        self.messages: list[tuple[int, str, str]] = []
        self.fmu = FMU3Slave(guid=md.guid, unzipDirectory=d,
                             modelIdentifier=md.coSimulation.modelIdentifier,
                             instanceName="inst")
        self.fmu.instantiate(loggingOn=True, logMessage=lambda env, status, cat, msg:
                             self.messages.append((status, (cat or b"").decode(),
                                                   msg.decode())))
        self.t = 0.0
        self.fmu.enterInitializationMode(startTime=0.0)
        for k, v in (params or {}).items():
            self.set(k, v)

    def init(self, status=0):
        try:
            self.fmu.exitInitializationMode()
            got = 0
        except FMICallException as exc:
            got = exc.status
        assert got == status, (got, self.messages)
        return self

    def set(self, name, value):
        vr, kind = [self.vr[name]], self.types[name]
        {"Float64": lambda: self.fmu.setFloat64(vr, [float(value)]),
         "Int32": lambda: self.fmu.setInt32(vr, [int(value)]),
         "Enumeration": lambda: self.fmu.setInt64(vr, [int(value)]),
         "Boolean": lambda: self.fmu.setBoolean(vr, [bool(value)]),
         "String": lambda: self.fmu.setString(vr, [str(value)])}[kind]()

    def get(self, name):
        return self.fmu.getFloat64([self.vr[name]])[0]

    def status_step(self, h):
        try:
            self.fmu.doStep(self.t, h)
            status = 0
        except FMICallException as exc:
            status = exc.status
        if status <= 1:
            self.t += h
        return status

    def errors(self):
        return [m for s, _, m in self.messages if s == 3]


@pytest.fixture(scope="module", params=["2.0", "3.0"])
def cs(request, tmp_path_factory):
    """(Slave class, name -> path) of the co-simulation FMUs of one standard."""
    fmi = request.param
    dest = tmp_path_factory.mktemp(f"cs{fmi[0]}")
    fmus = {p.stem: p for p in build_fmus(dest=dest, fmi=fmi)}
    return (Slave2 if fmi == "2.0" else Slave3), fmus


@pytest.mark.parametrize("param,value", [("h_int", 0.0), ("tolerance", 2.0)])
def test_plant_refuses_what_core_check_numerics_refuses(cs, param, value):
    Slave, fmus = cs
    s = Slave(fmus["PMLMPlant"], params={param: value}).init(status=3)
    args = {"h_int": 1e-3, "integrator": 1, "tolerance": 1e-8, param: value}
    with pytest.raises(core.ParameterError) as why:
        core.check_numerics(args["h_int"], args["integrator"], args["tolerance"])
    assert any(str(why.value) in e for e in s.errors()), s.messages


#: (FMU, parameter or input, refused value, the message: the same in every variant)
REFUSED = [
    ("PMLMPlant", "integrator", 5,
     "parameter integrator = 5 is invalid: expected a value <= 1 (its max)"),
    ("PMLMPlant", "m", float("nan"), "parameter m = nan is not a finite number"),
    ("Trajectory", "kind", 7, "parameter kind = 7 is invalid: expected a value <= 2 (its max)"),
    ("RobustBoundedController", "y", float("inf"), "input y = inf is not a finite number"),
]


@pytest.mark.parametrize("name,var,value,message", REFUSED, ids=[r[1] for r in REFUSED])
def test_a_refused_value_has_the_same_message_in_every_variant(cs, name, var, value, message):
    Slave, fmus = cs
    s = Slave(fmus[name], params={var: value}).init(status=3)
    assert f"{name} 'inst' at t = 0.0 s: {message}" in s.errors(), s.messages


def test_controller_warns_above_h_stable_once_per_crossing(cs):
    Slave, fmus = cs
    s = Slave(fmus["RobustBoundedController"]).init()
    s.set("y", 0.099)  # 2 mm from the bound: h_stable ~ 31 us
    h_stable = s.get("h_stable")
    assert 0.0 < h_stable < 1e-4

    def warnings():
        return [m for st, _, m in s.messages if st == 1 and "exceeds h_stable" in m]

    for h in (10 * h_stable, 10 * h_stable, h_stable / 10, 10 * h_stable):
        assert s.status_step(h) == 0
    assert len(warnings()) == 2  # the first crossing, then again after a step below
    assert "zero-order-hold loop is unstable" in warnings()[0]


def test_controller_asks_for_a_shorter_step_when_y_left_the_bound(cs):
    """y outside (y_min, y_max): a trial step that left the bound, Discard (2), nothing
    moves; inside again, the step passes."""
    Slave, fmus = cs
    s = Slave(fmus["RobustBoundedController"]).init()
    s.set("y", 0.2)
    assert s.status_step(1e-4) == 2
    assert s.t == 0.0
    s.set("y", 0.001)
    assert s.status_step(1e-4) == 0
