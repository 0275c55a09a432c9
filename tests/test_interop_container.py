"""The closed-loop container FMU: passes fmpy validation and reproduces our master."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

from pmlm_model.cosim.scenario.scenario_file import load_scenario
from pmlm_model.interop import crossrun

REPO = Path(__file__).resolve().parent.parent


def test_container_validates_and_matches_gauss_seidel(fmus, tmp_path):
    out = tmp_path / "quickstart_closed_loop.fmu"
    # the command docs/interop.md gives (with the test's FMUs)
    from pmlm_model.interop.container import main

    assert main(["quickstart", "-o", str(out), "--fmu-dir", str(fmus["PMLMPlant"].parent)]) == 0
    sc = load_scenario(REPO / "scenarios" / "quickstart.toml")
    v = subprocess.run([sys.executable, "-m", "fmpy", "validate", str(out)],
                       capture_output=True, text=True, timeout=60)
    assert v.returncode == 0 and "No problems found" in v.stdout, v.stdout + v.stderr

    from fmpy import simulate_fmu

    r = simulate_fmu(str(out), stop_time=1.0, output_interval=1e-4, output=["plant.y"])
    gs = crossrun.run_ours(sc, fmus, "gauss-seidel")
    jac = crossrun.run_ours(sc, fmus, "jacobi")
    assert r.size == gs.y.size + 1
    assert np.max(np.abs(r["time"][1:] - gs.t)) < 1e-12
    # the container resolves the controller's feedthrough within the step, in the
    # connection order, which is our Gauss-Seidel order (container.py docstring)
    assert np.max(np.abs(r["plant.y"][1:] - gs.y)) <= 1e-12
    assert np.max(np.abs(r["plant.y"][1:] - jac.y)) > 1e-7  # so not Jacobi


def test_container_parameters_are_tunable(fmus, tmp_path):
    """Parameters are exposed as <instance>.<name>; a tool can override them."""
    from fmpy import read_model_description, simulate_fmu

    from pmlm_model.interop.container import build_container

    sc = load_scenario(REPO / "scenarios" / "quickstart.toml").with_overrides(stop=0.05)
    out = build_container(sc, fmus, tmp_path / "c.fmu")
    md = read_model_description(str(out))
    params = {v.name: v.start for v in md.modelVariables if v.causality == "parameter"}
    assert params["controller.Kp"] == "100.0" and params["trajectory.kind"] == "2"
    a = simulate_fmu(str(out), stop_time=0.05, output_interval=1e-4, output=["plant.y"])
    b = simulate_fmu(str(out), stop_time=0.05, output_interval=1e-4, output=["plant.y"],
                     start_values={"trajectory.amplitude": 0.02})
    assert abs(a["plant.y"][-1] / b["plant.y"][-1] - 2.5) < 0.05
