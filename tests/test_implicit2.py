"""The second-order implicit coupling "implicit2" (docs/design.md, "Co-simulation
algorithms"): the plant's inputs interpolated over each step, the controller's rate as
predictor, and the per-connection fallback to the first order."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import pytest

from pmlm_model.cli import main
from pmlm_model.cosim.fmi import cs_instance

ROOT = Path(__file__).resolve().parents[1]
FIRST_PEAK = ROOT / "tests" / "data" / "sine_first_peak.toml"
STRESS = ROOT / "scenarios" / "stress_sine_02mm_constrained.toml"


@pytest.fixture(scope="module")
def fmu_dir(fmus) -> str:
    return str(Path(next(iter(fmus.values()))).parent)


def _check(tmp_path: Path, fmu_dir: str, scenario: Path, *extra: str) -> dict:
    out = tmp_path / "run"
    rc = main(["check", str(scenario), "--out", str(out), "--fmu-dir", fmu_dir, "--quiet",
               *extra])
    s = json.loads((out / "summary.json").read_text())
    assert rc == 0 and s["passed"] and s["error"] is None, s["checks"]
    m = s["metrics"]
    assert -0.101 < m["y_min"] and m["y_max"] < 0.101
    return s


@pytest.fixture(scope="module")
def first_peak_implicit(tmp_path_factory, fmu_dir) -> dict:
    return _check(tmp_path_factory.mktemp("implicit"), fmu_dir, FIRST_PEAK)


def test_first_peak_second_order(tmp_path, fmu_dir, first_peak_implicit) -> None:
    """The sine's approach to 0.1 m (h_stable down to ~30 us): as close to the monolithic
    reference as the first-order coupling, in far fewer steps and coupling iterations."""
    s = _check(tmp_path, fmu_dir, FIRST_PEAK, "--algorithm", "implicit2")
    first = first_peak_implicit
    assert s["coupling_order"] == 2 and "coupling_order" not in first
    assert s["metrics"]["y_max"] > 0.0999
    assert s["reference_max_abs_dy"] < 1e-6
    # most steps end on the 1 ms output grid (1500 of them in 1.5 s)
    assert s["steps"] < 0.85 * first["steps"]
    assert s["coupling_iterations"] < 0.85 * first["coupling_iterations"], (
        s["coupling_iterations"], first["coupling_iterations"])


def _without(monkeypatch, model: str, attribute: str, value) -> None:
    """FMUs of ``model`` read as if their modelDescription lacked a capability (a copy:
    the parsed one is shared by every run of the process)."""
    read = cs_instance.model_description

    def patched(path):
        md = read(path)
        if md.modelName == model:
            md = copy.deepcopy(md)
            setattr(md.coSimulation, attribute, value)
        return md

    monkeypatch.setattr(cs_instance, "model_description", patched)


@pytest.mark.parametrize("model, attribute, value", [
    ("PMLMPlant", "canInterpolateInputs", False),
    ("RobustBoundedController", "maxOutputDerivativeOrder", 0),
])
def test_falls_back_to_the_first_order(tmp_path, fmu_dir, first_peak_implicit, monkeypatch,
                                       model, attribute, value) -> None:
    """A plant that cannot interpolate gets the held end value (as implicit), a controller
    without output derivatives a held predictor: the estimate is first order then, and so
    is the step control; the run is as close to the reference."""
    _without(monkeypatch, model, attribute, value)
    s = _check(tmp_path, fmu_dir, FIRST_PEAK, "--algorithm", "implicit2")
    assert s["coupling_order"] == 1
    assert s["reference_max_abs_dy"] < 1e-6
    if model == "PMLMPlant":  # then it is the first-order implicit coupling, exactly
        first = first_peak_implicit
        assert (s["steps"], s["coupling_iterations"]) == (first["steps"],
                                                          first["coupling_iterations"])


def test_stress_window_keeps_the_bound(tmp_path, fmu_dir) -> None:
    """The stress scenario's peak 0.2 mm below the bound with the 3 N pushes on it."""
    s = _check(tmp_path, fmu_dir, STRESS, "--algorithm", "implicit2", "--stop", "1.7")
    assert s["metrics"]["y_max"] > 0.1007 and s["coupling_order"] == 2


def test_holds_where_the_stiff_loop_relaxes_within_a_step(tmp_path, fmu_dir,
                                                          monkeypatch) -> None:
    """The constrained step's start (|v| ~ 1e4 V near the bound): the step-by-step choice
    holds there, as "implicit" would, and takes far fewer steps than ramping throughout,
    as close to the monolithic reference."""
    from pmlm_model.cosim.algorithms.implicit import TrapezoidalStep

    step = ROOT / "scenarios" / "paper_sim_step_constrained.toml"
    args = ("--algorithm", "implicit2", "--stop", "0.1")
    chosen = _check(tmp_path / "chosen", fmu_dir, step, *args)
    monkeypatch.setattr(TrapezoidalStep, "HOLD_PREFERENCE", math.inf)
    ramped = _check(tmp_path / "ramped", fmu_dir, step, *args)
    assert chosen["coupling_order"] == ramped["coupling_order"] == 2
    assert chosen["held_trials"] > 0 and ramped["held_trials"] == 0
    assert chosen["steps"] < 0.8 * ramped["steps"], (chosen["steps"], ramped["steps"])
    assert chosen["reference_max_abs_dy"] < 1e-4
