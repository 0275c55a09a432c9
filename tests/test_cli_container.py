"""``pmlm container SCENARIO -o FILE.fmu``, then the FMU in plain fmpy.simulate_fmu."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pmlm_model.cli import main
from pmlm_model.cosim.output.run_files import read_csv


@pytest.fixture(scope="module")
def fmu_dir(fmus) -> str:
    return str(Path(next(iter(fmus.values()))).parent)


def test_container_command_builds_an_fmu_fmpy_runs_as_our_master(tmp_path, fmu_dir, capsys):
    from fmpy import read_model_description, simulate_fmu

    fmu = tmp_path / "loop.fmu"
    assert main(["container", "quickstart", "-o", str(fmu), "--stop", "0.2",
                 "--set", "trajectory.amplitude=0.02", "--fmu-dir", fmu_dir]) == 0
    printed = capsys.readouterr().out
    assert printed.startswith(f"{fmu}: container FMU of quickstart: 3 components")
    md = read_model_description(str(fmu))
    assert md.defaultExperiment.stopTime == "0.2"
    start = {v.name: v.start for v in md.modelVariables if v.causality == "parameter"}
    assert start["trajectory.amplitude"] == "0.02"
    r = simulate_fmu(str(fmu), output=["plant.y", "controller.v"])  # its default experiment
    ours = tmp_path / "ours"
    main(["run", "quickstart", "--stop", "0.2", "--set", "trajectory.amplitude=0.02",
          "--no-plots", "--out", str(ours), "--fmu-dir", fmu_dir])
    t, cols, _ = read_csv(ours / "timeseries.csv")
    y = np.interp(t, r["time"], r["plant.y"])
    assert r["time"][-1] == pytest.approx(0.2) and 0.004 < cols["plant.y"].max() < 0.03
    assert np.max(np.abs(y - cols["plant.y"])) <= 1e-12  # Gauss-Seidel, as ours


def test_container_never_replaces_a_file_it_did_not_write(tmp_path, fmu_dir, capsys):
    mine = tmp_path / "mine.fmu"
    mine.write_bytes(b"my own notes")
    args = ["container", "quickstart", "-o", str(mine), "--stop", "0.01", "--fmu-dir", fmu_dir]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("pmlm: error: command line: -o: ") and str(mine) in err
    assert mine.read_bytes() == b"my own notes"
    assert list(tmp_path.iterdir()) == [mine]  # no temporary file left
    assert main([*args, "--force"]) == 0 and mine.read_bytes()[:2] == b"PK"
    capsys.readouterr()
    assert main(args) == 0  # ours now: replaced without --force
    assert main(["container", "quickstart", "-o", str(tmp_path), "--fmu-dir", fmu_dir]) == 2
    assert "is a folder" in capsys.readouterr().err
    assert main(["container", "quikstart", "-o", str(tmp_path / "x.fmu")]) == 2
    assert "did you mean 'quickstart'" in capsys.readouterr().err
