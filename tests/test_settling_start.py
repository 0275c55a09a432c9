"""The settling time counts from the run's start, not from t = 0: a scenario that starts
at 0.7 s and the same scenario shifted to start at 0 settle after the same time."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from pmlm_model.analysis.metrics import compute_metrics
from pmlm_model.cli import main

ROOT = Path(__file__).resolve().parents[1]
QUICK = ROOT / "scenarios" / "quickstart.toml"


def test_compute_metrics_counts_from_the_start() -> None:
    t = np.linspace(0.7, 2.7, 2001)
    e = np.where(t < 1.2, 0.01, 0.0)  # inside the band from t = 1.2 s on
    y_ref = np.full_like(t, 0.05)
    m = compute_metrics(t, y_ref + e, y_ref, np.zeros_like(t), -1.0, 1.0, start=0.7)
    assert m.settling_time == pytest.approx(0.5, abs=1e-3)
    assert m.error_after_settling == 0.0  # from t = 1.2 s on, as a time stamp
    assert compute_metrics(t, y_ref + e, y_ref, np.zeros_like(t), -1.0, 1.0).settling_time \
        == m.settling_time  # the default start: the first sample's time
    m0 = compute_metrics(t - 0.7, y_ref + e, y_ref, np.zeros_like(t), -1.0, 1.0, start=0.0)
    assert m0.settling_time == pytest.approx(m.settling_time, abs=1e-12)


def _shifted(tmp_path: Path, start: float) -> Path:
    """quickstart over [start, start + 1] s with its step starting at ``start``, the
    carriage 3 mm off at the start (the error leaves the 1 mm band; no MAXE limit)."""
    text = QUICK.read_text(encoding="utf-8")
    text = text.replace("parameters = { y0 = 0.0 }", "parameters = { y0 = 0.003 }")
    text = text.replace("maxe = 1e-3\nrmse = 5e-4\n", "")
    text = text.replace("start = 0.0\nstop = 1.0", f"start = {start!r}\nstop = {start + 1.0!r}")
    text = text.replace("rise_time = 0.5 }", f"rise_time = 0.5, t0 = {start!r} }}")
    text = text.replace("[scenario]\n", f'[scenario]\nname = "shift{int(start * 10)}"\n', 1)
    p = tmp_path / f"shift{int(start * 10)}.toml"
    p.write_text(text, encoding="utf-8")
    return p


def test_a_run_that_starts_at_0_7_s_reports_the_time_after_its_start(tmp_path, fmus,
                                                                       capsys) -> None:
    fmu_dir = str(Path(next(iter(fmus.values()))).parent)
    out = {}
    for start in (0.0, 0.7):
        folder = tmp_path / f"o{start}"
        rc = main(["run", str(_shifted(tmp_path, start)), "--out", str(folder), "--fmu-dir",
                   fmu_dir, "--no-plots", "--quiet"])
        line = capsys.readouterr().out.splitlines()[0]
        assert rc == 0, line  # the check settling_time = 0.6 passes for both
        out[start] = (json.loads((folder / "summary.json").read_text()), line)
    (s0, line0), (s7, line7) = out[0.0], out[0.7]
    t0, t7 = s0["metrics"]["settling_time"], s7["metrics"]["settling_time"]
    assert 0.3 < t0 < 0.6 and t7 == pytest.approx(t0, abs=2e-3)  # not 0.7 s later
    assert f"settled at {t0:.3f} s" in line0
    assert f"settled {t7:.3f} s after the start (t = {0.7 + t7:.6g} s)" in line7
    check = next(c for c in s7["checks"] if c["name"] == "settling_time")
    assert check["passed"] and check["value"] == t7
    props = {p.get("name"): p.get("value") for p in
             ET.parse(tmp_path / "o0.7" / "junit.xml").getroot().iter("property")}
    assert float(props["settling_time"]) == pytest.approx(t7)
