"""The FMI 3.0 co-simulation FMUs (pmlm_model.fmus.builder, fmi="3.0"): the FMI 2.0 FMUs' twins."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pythonfmu3")

from fmpy import extract, read_model_description, simulate_fmu  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi3 import FMU3Slave  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

from pmlm_model.cli import main  # noqa: E402
from pmlm_model.fmus.builder import build_fmus  # noqa: E402
from pmlm_model.interfaces import INTERFACES  # noqa: E402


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
