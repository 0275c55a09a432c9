"""``--format mat``: timeseries.mat (MATLAB v5 through scipy.io), read back with loadmat."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.io import loadmat

from pmlm_model.cli import main
from pmlm_model.cosim.output.output_folder import MARKER
from pmlm_model.cosim.output.run_files import mat_names, read_csv, read_mat


@pytest.fixture(scope="module")
def fmu_dir(fmus) -> str:
    return str(Path(next(iter(fmus.values()))).parent)


def test_run_as_mat_holds_the_numbers_of_the_csv(tmp_path, fmu_dir, capsys):
    csv_out, mat_out = tmp_path / "csv", tmp_path / "mat"
    common = ["quickstart", "--stop", "0.2", "--no-plots", "--fmu-dir", fmu_dir]
    main(["run", *common, "--out", str(csv_out)])
    main(["run", *common, "--out", str(mat_out), "--format", "mat"])
    capsys.readouterr()
    t, cols, units = read_csv(csv_out / "timeseries.csv")
    m = loadmat(str(mat_out / "timeseries.mat"))
    names = [str(x[0]) for x in m["names"].ravel()]
    variables = [str(x[0]) for x in m["variables"].ravel()]
    unit_cells = [str(x[0]) for x in m["units"].ravel()]
    assert names == ["time", *cols] and variables[:3] == ["time", "plant_y", "plant_y_dot"]
    assert unit_cells == ["s", *(units[n] for n in cols)]
    assert m["plant_y"].shape == (t.size, 1)  # column vectors, as MATLAB keeps signals
    np.testing.assert_allclose(m["time"].ravel(), t, rtol=0, atol=1e-15)
    for n, v in zip(names[1:], variables[1:]):
        np.testing.assert_allclose(m[v].ravel(), cols[n], rtol=1e-12, atol=1e-300, err_msg=n)
    # the folder: whole, marked, and summary.json's "files" lists the .mat
    s = json.loads((mat_out / "summary.json").read_text())
    assert s["files"]["timeseries"] == "timeseries.mat"
    assert sorted(p.name for p in mat_out.iterdir()) == sorted(
        [MARKER, "junit.xml", "summary.json", "timeseries.mat"])
    assert "timeseries.mat" in (mat_out / MARKER).read_text().split()
    # a second run replaces it whole (a pmlm folder), now as CSV: no .mat left behind
    main(["run", *common, "--out", str(mat_out)])
    assert not (mat_out / "timeseries.mat").exists() and (mat_out / "timeseries.csv").exists()


def test_mat_and_csv_writers_hold_the_same_values(fmus, tmp_path):
    """Both writers from one result: read back, the same numbers, bit for bit."""
    from pmlm_model.cosim.output.run_files import write_csv, write_mat
    from pmlm_model.cosim.run.master import run_scenario
    from pmlm_model.cosim.scenario.scenario_file import load_scenario, resolve_scenario

    sc = load_scenario(resolve_scenario("quickstart")).with_overrides(stop=0.05)
    res = run_scenario(sc, fmus, progress=False)
    write_csv(res, tmp_path / "t.csv")
    write_mat(res, tmp_path / "t.mat")
    a, b = read_csv(tmp_path / "t.csv"), read_mat(tmp_path / "t.mat")
    assert np.array_equal(a[0], b[0]) and a[2] == b[2] and list(a[1]) == list(b[1])
    assert all(np.array_equal(a[1][n], b[1][n]) for n in a[1])


def test_reference_writes_mat_too(tmp_path, capsys):
    out = tmp_path / "ref"
    assert main(["reference", "quickstart", "--out", str(out), "--format", "mat"]) == 0
    t, cols, units = read_mat(out / "timeseries.mat")
    assert t[0] == 0.0 and "plant.y" in cols and units["plant.y"] == "m"


def test_mat_names_are_valid_and_distinct():
    got = mat_names(["time", "plant.y", "plant_y", "2nd.x", "a" * 80, "names", "ü.v"])
    assert got[:3] == ["time", "plant_y", "plant_y_2"]
    assert got[3] == "x2nd_x" and len(got[4]) == 63 and got[5] == "names_2"
    assert len(set(got)) == len(got)
    assert all(n[0].isalpha() and n.isascii() and n.replace("_", "").isalnum() for n in got)
