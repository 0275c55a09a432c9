"""``pmlm crosscheck --fmi3``: the FMI 3.0 trees, which ``pmlm verify`` runs with fmpy."""

from __future__ import annotations

import pytest

pytest.importorskip("pythonfmu3")

import fmpy  # noqa: E402
import numpy as np  # noqa: E402

from pmlm_model.cli import main  # noqa: E402
from pmlm_model.verification.crosscheck import PLANT_ME_STEPS, model_dir  # noqa: E402
from pmlm_model.verification.verify import verify  # noqa: E402


def test_crosscheck_fmi3_trees_pass_verify(tmp_path, capsys):
    root = tmp_path / "xc"
    assert main(["crosscheck", str(root), "--fmi3"]) == 0
    three = root / "fmus" / "3.0"
    found = sorted((d.parent.parent.parent.parent.name, d.name)
                   for d in three.rglob("*") if d.is_dir() and (d / f"{d.name}.fmu").exists())
    assert found == [("cs", "Disturbance"), ("cs", "PMLMPlant"),
                     ("cs", "RobustBoundedController"), ("cs", "Trajectory"),
                     ("me", "Disturbance"), ("me", "PMLMPlant"),
                     ("me", "RobustBoundedController"), ("me", "Trajectory")]
    d = model_dir(root, "PMLMPlant", fmi_version="3.0", fmi_type="cs")
    assert d.parts[-6:-2] == ("3.0", "cs", fmpy.platform_tuple, "pmlm-model")
    assert (d / "README.md").read_text().startswith("# PMLMPlant\n\nFMI 3.0 co-simulation")
    report = verify(three)
    assert report.passed, [m.verdict for m in report.models if not m.passed]
    assert len(report.models) == 8
    me = next(m for m in report.models if m.fmu.parent.parts[-5] == "me"
              and m.model == "PMLMPlant")
    worst = {v.name: v.max_abs_diff for v in me.variables}
    # the band is 10 % of the range (16 mm for y): the host's solver matches far closer
    assert worst["y"] <= 1e-7 and worst["y_dot"] <= 1e-6, worst
    assert worst["F_fric"] <= 1e-3 and worst["F_ripple"] <= 1e-3, worst
    _check_me_plant_events(model_dir(root, "PMLMPlant", fmi_version="3.0", fmi_type="me"))


def _check_me_plant_events(d):
    """The Model Exchange plant's inputs step at input events (a repeated time stamp);
    fmpy records y_ddot before and after each: after it, and at every other output
    point, it is the reference's (eq (1) with the level of [t_k, t_k+1))."""
    from fmpy import read_model_description, simulate_fmu
    from fmpy.cross_check.validate_vendor_repo import read_csv

    fmu = d / "PMLMPlant.fmu"
    names = [v.name for v in read_model_description(str(fmu)).modelVariables]
    sig = read_csv(str(d / "PMLMPlant_in.csv"), variable_names=names)
    ref = read_csv(str(d / "PMLMPlant_ref.csv"), variable_names=names)
    repeated = sig["time"][1:][np.diff(sig["time"]) == 0]
    assert list(repeated) == pytest.approx([a for a, _, _ in PLANT_ME_STEPS[1:]], abs=1e-12)
    r = simulate_fmu(str(fmu), stop_time=1.0, output_interval=1e-3, input=sig,
                     relative_tolerance=1e-10, output=["y_ddot"], fmi_type="ModelExchange")
    after = np.concatenate((np.diff(r["time"]) > 0, [True]))  # the last row of each time
    assert after.sum() == len(ref) == 1001 and len(r) == 1001 + repeated.size
    got, want = r["y_ddot"][after], ref["y_ddot"]
    assert np.max(np.abs(got - want)) <= 1e-4 * np.max(np.abs(want)), np.max(np.abs(got - want))
