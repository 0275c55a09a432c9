"""The FMI Cross-Check export, validated with FMPy's own cross-check functions."""

from __future__ import annotations

import warnings

import fmpy
import numpy as np
import pytest
from crosscheck_util import exported_tree
from fmpy import simulate_fmu
from fmpy.cross_check import validate_result
from fmpy.cross_check.validate_vendor_repo import read_csv, validate_repo, validate_test_fmu
from fmpy.util import read_ref_opt_file

import pmlm_model
from pmlm_model import core
from pmlm_model.analysis.sampled import PlantNumerics, zoh_loop
from pmlm_model.cosim.run.reference_run import closed_loop
from pmlm_model.cosim.scenario.scenario_file import load_scenario, resolve_scenario
from pmlm_model.verification.crosscheck import CrossCheckError, container_case, model_dir

MODELS = ["PMLMPlant", "RobustBoundedController", "Trajectory", "Disturbance",
          "quickstart_closed_loop"]


@pytest.fixture(scope="module")
def tree(tmp_path_factory, fmus):
    return exported_tree(tmp_path_factory, fmus)


def _files(d):
    m = d.name
    inp = d / f"{m}_in.csv"
    return (read_ref_opt_file(str(d / f"{m}_ref.opt")), read_csv(str(d / f"{m}_ref.csv")),
            read_csv(str(inp)) if inp.exists() else None)


def test_layout_and_validate_test_fmu(tree):
    root, dirs = tree
    assert [d.name for d in dirs] == MODELS
    for d in dirs:
        assert d == model_dir(root, d.name)
        assert d.parts[-7:-1] == ("fmus", "2.0", "cs", fmpy.platform, "pmlm-model",
                                  pmlm_model.__version__)
        assert validate_test_fmu(str(d)) == [], d.name
        assert (d / "README.md").read_text().startswith(f"# {d.name}\n")
        has_inputs = d.name in ("PMLMPlant", "RobustBoundedController")
        assert (d / f"{d.name}_in.csv").exists() == has_inputs
    # fmpy's check of a whole vendor repository finds the five FMUs and no problem
    assert validate_repo(str(root)) == (5, 0, [])


@pytest.mark.parametrize("model", MODELS)
def test_fmpy_run_passes_validate_result(tree, model):
    d = model_dir(tree[0], model)
    opt, ref, inp = _files(d)
    res = simulate_fmu(str(d / f"{model}.fmu"), start_time=opt["StartTime"],
                       stop_time=opt["StopTime"], output_interval=opt["StepSize"], input=inp,
                       output=list(ref.dtype.names[1:]))
    assert res.size == ref.size <= 1001
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        assert validate_result(res, ref, opt["StartTime"], opt["StopTime"]) is None


def test_inputs_exercise_the_models(tree):
    _, ref, inp = _files(model_dir(tree[0], "PMLMPlant"))
    p = core.PlantParams()
    # the voltage reverses, the velocity passes through zero, the push exceeds stiction
    assert inp["v"].min() < -p.R * p.fs / p.kf and inp["v"].max() > p.R * p.fs / p.kf
    assert ref["y_dot"].min() < 0.0 < ref["y_dot"].max()
    assert inp["F_ext"].max() > p.fs
    _, _, inp = _files(model_dir(tree[0], "RobustBoundedController"))
    cp = core.ControllerParams()
    assert 0.0 < cp.y_max - inp["y"].max() < 1e-3
    assert 0.0 < inp["y"].min() - cp.y_min < 1e-3


def test_expected_outputs_are_not_the_fmus_output(tree):
    """The plant's expected outputs are Radau's: the FMU's RODAS3 differs from it, by little."""
    d = model_dir(tree[0], "PMLMPlant")
    opt, ref, inp = _files(d)
    res = simulate_fmu(str(d / "PMLMPlant.fmu"), stop_time=opt["StopTime"],
                       output_interval=opt["StepSize"], input=inp, output=["y", "y_dot"])
    dy = np.max(np.abs(res["y"] - ref["y"]))
    assert 0.0 < dy < 1e-4


def test_container_band_and_unstable_scenario(tree):
    d = model_dir(tree[0], "quickstart_closed_loop")
    text = (d / "README.md").read_text()
    assert "| `plant.y` |" in text and "Left out: `controller.e`" in text
    # at a 1 ms step the quickstart loop is unstable: no expected outputs can be justified
    sc = load_scenario(resolve_scenario("quickstart")).with_overrides(step=1e-3)
    with pytest.raises(CrossCheckError, match="fixed step 0.001 s fails"):
        container_case(d / "quickstart_closed_loop.fmu", sc)


def test_the_coupling_replay_is_what_the_container_computes(tree):
    """coupling_error's replay (the sampled loop on the core, the plant stepped as the
    plant FMU steps it, RODAS3 by default) is the container FMU's run: the same
    computation in another process (seen: 7e-18 m apart; RK4 sub-steps would be 2.5e-7 m
    apart, the coupling error itself is larger still)."""
    d = model_dir(tree[0], "quickstart_closed_loop")
    opt, ref, _ = _files(d)
    res = simulate_fmu(str(d / "quickstart_closed_loop.fmu"), stop_time=opt["StopTime"],
                       output_interval=opt["StepSize"], output=["plant.y", "controller.x"])
    sc = load_scenario(resolve_scenario("quickstart"))
    h = sc.experiment.step
    per_out = round(opt["StepSize"] / h)
    samples = list(zoh_loop(closed_loop(sc), h, (res.size - 1) * per_out, plant=PlantNumerics()))
    y = np.array([s.y for s, _ in samples[::per_out]])
    assert np.max(np.abs(y - res["plant.y"])) < 1e-9
    assert np.max(np.abs(res["plant.y"] - ref["plant.y"])) > 1e-6  # the coupling error
