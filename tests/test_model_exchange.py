"""The model-exchange algorithm: the paper loop through the Model Exchange FMUs, FMI 3.0
(the default) and FMI 2.0 (``experiment.model_exchange_fmi = "2.0"``)."""

from __future__ import annotations

import ctypes
import json
import sys
from pathlib import Path

import pytest
from fmpy import extract

from pmlm_model.bundled import scenarios_dir
from pmlm_model.cli import main
from pmlm_model.cosim.algorithms.registry import ALGORITHMS
from pmlm_model.fmus.builder import build_fmus


def test_registered() -> None:
    a = ALGORITHMS["model-exchange"]
    assert a.model_exchange and a.variable_step


def _scenario(fmi: str, tmp_path: Path) -> str:
    """paper_sim_sine_constrained, its Model Exchange FMUs of FMI version ``fmi``."""
    if fmi == "3.0":
        pytest.importorskip("pythonfmu3")
        return "paper_sim_sine_constrained"
    plant = build_fmus(["PMLMPlant"], dest=tmp_path / "me2", interface="me")[0]
    lib = Path(extract(str(plant)), "binaries", "linux64", "PMLMPlant.so")
    if sys.platform != "linux" or not hasattr(ctypes.CDLL(str(lib)), "fmi2GetDerivatives"):
        pytest.skip("this FMI 2.0 binary has no Model Exchange entry points")
    text = (scenarios_dir() / "paper_sim_sine_constrained.toml").read_text(encoding="utf-8")
    path = tmp_path / "paper_sim_sine_constrained.toml"
    path.write_text(text.replace("[experiment]\n", '[experiment]\nmodel_exchange_fmi = "2.0"\n',
                                 1), encoding="utf-8")
    return str(path)


@pytest.mark.parametrize("fmi", ["3.0", "2.0"])
def test_paper_sine_constrained_equals_the_reference(fmi, tmp_path) -> None:
    """``pmlm run paper_sim_sine_constrained --algorithm model-exchange``: no coupling
    error, so the FMUs give the monolithic reference's answer to 1e-7 m over 25 s."""
    out = tmp_path / "me"
    code = main(["run", _scenario(fmi, tmp_path), "--algorithm", "model-exchange",
                 "--out", str(out), "--no-plots", "--quiet"])
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["passed"] and summary["completed"]
    assert summary["experiment"]["algorithm"] == "model-exchange"
    assert summary["reference_max_abs_dy"] <= 1e-7
    y = summary["metrics"]
    assert -0.101 < y["y_min"] and y["y_max"] < 0.101
    header = (out / "timeseries.csv").read_text().splitlines()[0]
    assert "plant.y [m]" in header and "controller.v [V]" in header
