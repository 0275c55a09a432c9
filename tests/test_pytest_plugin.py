"""The pytest plugin as a user runs it: ``pytest -p pmlm_model.pytest_plugin --pmlm-scenarios``."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path
from xml.etree import ElementTree as ET

from pmlm_model.cosim.scenario.scenario_file import load_scenario
from pmlm_model.pytest_plugin import expected_checks

REPO = Path(__file__).resolve().parent.parent
QUICKSTART = REPO / "scenarios" / "quickstart.toml"


def test_scenario_checks_as_items(fmus, tmp_path):
    text = QUICKSTART.read_text(encoding="utf-8")
    bad_text, n = re.subn(r"(?m)^maxe = .*$", "maxe = 1e-12", text)
    assert n == 1
    bad = tmp_path / "cases" / "quickstart_impossible_maxe.toml"
    bad.parent.mkdir()
    bad.write_text(bad_text, encoding="utf-8")
    junit = tmp_path / "junit.xml"
    # one file and one folder; the session's FMUs; no cache written into the repository
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", "-p", "pmlm_model.pytest_plugin", "-p",
         "no:cacheprovider", "--rootdir", str(tmp_path), "--pmlm-scenarios", str(QUICKSTART),
         str(bad.parent), "--pmlm-fmu-dir", str(fmus["PMLMPlant"].parent),
         f"--junitxml={junit}", "-q"],
        cwd=tmp_path, capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 1, proc.stdout + proc.stderr  # a test failed
    cases = {}
    for c in ET.parse(junit).iter("testcase"):
        props = {p.get("name"): p.get("value") for p in c.iter("property")}
        cases[(props["scenario"], c.get("name"))] = c
    names = expected_checks(load_scenario(QUICKSTART))
    assert {"completed", "y_max", "y_min", "maxe", "rmse", "settling_time"} <= set(names)
    good = {n: c for (sc, n), c in cases.items() if sc == "quickstart"}
    worse = {n: c for (sc, n), c in cases.items() if sc == "quickstart_impossible_maxe"}
    # one item per check, for each file; only the impossible MAXE fails
    assert list(good) == names and list(worse) == names
    assert all(c.find("failure") is None for c in good.values())
    assert [n for n, c in worse.items() if c.find("failure") is not None] == ["maxe"]
    msg = worse["maxe"].find("failure").get("message")
    assert re.search(r"check maxe failed: value \d\.\d+e-0\d, limit 1e-12, at t = [\d.]+ s",
                     msg), msg
    assert len(cases) == 2 * len(names)  # the project's own tests were not collected


def test_inactive_unless_asked(tmp_path):
    """Loaded but not asked, the plugin collects nothing of its own."""
    (tmp_path / "test_x.py").write_text("def test_x():\n    pass\n", encoding="utf-8")
    (tmp_path / "s.toml").write_text(QUICKSTART.read_text(encoding="utf-8"), encoding="utf-8")
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", "-p", "pmlm_model.pytest_plugin", "-p",
         "no:cacheprovider", "--rootdir", str(tmp_path), str(tmp_path), "-q"],
        cwd=tmp_path, capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "1 passed" in proc.stdout


def test_checks_after_a_stopped_run_are_skipped_not_passed(fmus, tmp_path):
    """A variable-step run with a limit of 50 steps stops at t ~ 4 ms: "completed" fails
    and the checks the rest of the run would decide (rmse, settling time) are skipped,
    not passed."""
    limit = 'algorithm = "adaptive"\nmax_steps = 50'
    text = QUICKSTART.read_text(encoding="utf-8").replace('algorithm = "gauss-seidel"', limit)
    assert limit in text
    case = tmp_path / "quickstart_step_limit.toml"
    case.write_text(text, encoding="utf-8")
    junit = tmp_path / "junit.xml"
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", "-p", "pmlm_model.pytest_plugin", "-p",
         "no:cacheprovider", "--rootdir", str(tmp_path), "--pmlm-scenarios", str(case),
         "--pmlm-fmu-dir", str(fmus["PMLMPlant"].parent), f"--junitxml={junit}", "-q"],
        cwd=tmp_path, capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 1, proc.stdout + proc.stderr
    outcome = {}
    for c in ET.parse(junit).iter("testcase"):
        outcome[c.get("name")] = ("failed" if c.find("failure") is not None else
                                  "skipped" if c.find("skipped") is not None else "passed")
    assert outcome["completed"] == "failed"
    assert outcome["rmse"] == "skipped" and outcome["settling_time"] == "skipped", outcome
    skipped = next(c for c in ET.parse(junit).iter("testcase") if c.get("name") == "rmse")
    assert "not evaluated" in skipped.find("skipped").get("message")
