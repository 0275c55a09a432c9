"""What a user reads: the paper's claims in the verdict, findings as failure texts, calm notes
for expected warnings, the guarantee's verdict, did-you-mean and kind as an Enumeration.

Each test drives the command line the way a user types it.
"""

from __future__ import annotations

import json
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from pmlm_model.cli import main
from pmlm_model.cosim.output.run_files import read_csv

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"


@pytest.fixture(scope="module")
def fmu_dir(fmus) -> str:
    return str(Path(next(iter(fmus.values()))).parent)


def _summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


# -- the paper's claims ----------------------------------------------------------------------


def test_sine_run_leads_with_the_claims_and_records_the_ultimate_error(tmp_path, fmu_dir,
                                                                       capsys) -> None:
    """The constrained sine (first 4 s): bound kept with its margin, the ultimate error over
    the last 20 % with its window, the settling time; in summary.json and junit.xml too."""
    out = tmp_path / "sine"
    rc = main(["run", "paper_sim_sine_constrained", "--stop", "4", "--out", str(out),
               "--fmu-dir", fmu_dir, "--quiet", "--no-plots"])
    assert rc == 0
    lines = capsys.readouterr().out.splitlines()
    s = _summary(out)
    m = s["metrics"]
    t, cols, _ = read_csv(out / "timeseries.csv")
    y, yr = cols["plant.y"], cols["trajectory.y_ref"]
    head = lines[0].split("  |  ")
    assert head[0] == "PASS paper_sim_sine_constrained"
    assert head[1] == f"bounds kept, margin {m['bound_margin'] * 1e3:.3f} mm"
    assert head[2] == f"ultimate error {m['ultimate_error'] * 1e3:.3g} mm (t >= 3.2 s)"
    assert head[3] == f"settled at {m['settling_time']:.3f} s"
    # the numbers are what they say
    assert m["bound_margin"] == pytest.approx(0.101 - max(m["y_max"], -m["y_min"]))
    assert m["final_window_start"] == pytest.approx(3.2)
    w = t >= 3.2 - 1e-9
    assert m["ultimate_error"] == pytest.approx(np.max(np.abs(y[w] - yr[w])), rel=1e-6)
    after = t >= m["settling_time"] - 1e-12
    assert m["error_after_settling"] == pytest.approx(np.max(np.abs(y[after] - yr[after])),
                                                      rel=1e-6)
    # the check the paper's "+-0.02 mm" motivates, as a finding
    (ult,) = [c for c in s["checks"] if c["name"] == "ultimate_error"]
    assert ult["limit"] == 5e-5 and ult["passed"]
    assert re.fullmatch(r"ultimate error \(t >= 3\.2 s\) [\d.]+ mm, within 0\.05 mm",
                        ult["text"]), ult["text"]
    junit = ET.parse(out / "junit.xml")
    assert "ultimate_error" in [c.get("name") for c in junit.iter("testcase")]
    props = {p.get("name"): float(p.get("value")) for p in junit.iter("property")}
    for k in ("bound_margin", "ultimate_error", "final_window_start", "settling_time"):
        assert props[k] == m[k], k
    # an expected warning is one short note
    notes = [ln for ln in lines[1:] if ln.strip()]
    assert all(ln.startswith("  note: ") for ln in notes), notes
    for ln in notes:
        assert re.fullmatch(r"  note: controller step above h_stable (for [\d.]+ s|at t = "
                            r"[\d.e-]+ s), as expected with the implicit2? coupling", ln), ln
    warned = [w for w in s["warnings"] if w["expected"]]
    assert len(warned) == len(notes) and all("h_stable" in w["last_message"] for w in warned)


def test_failed_bound_reads_as_a_finding(tmp_path, fmu_dir, capsys) -> None:
    """A check bound below the reference: "y_max 50.000 mm exceeds 40.000 mm"."""
    text = (SCENARIOS / "quickstart.toml").read_text()
    text = re.sub(r"y_bounds = \[[^\]]*\]", "y_bounds = [-0.101, 0.04]", text)
    assert "y_bounds = [-0.101, 0.04]" in text
    src = tmp_path / "tight.toml"
    src.write_text(text)
    rc = main(["run", str(src), "--out", str(tmp_path / "o"), "--fmu-dir", fmu_dir,
               "--quiet", "--no-plots"])
    assert rc == 1
    line = capsys.readouterr().out.splitlines()[0]
    s = _summary(tmp_path / "o")
    y_max = s["metrics"]["y_max"]
    assert 0.0499 < y_max < 0.0501
    assert line.startswith(f"FAIL tight  |  bound crossed by {(y_max - 0.04) * 1e3:.3f} mm  |  ")
    assert line.endswith(f"failed: y_max {y_max * 1e3:.3f} mm exceeds 40.000 mm"), line
    (c,) = [c for c in s["checks"] if c["name"] == "y_max"]
    assert c["text"] == f"y_max {y_max * 1e3:.3f} mm exceeds 40.000 mm"


def test_stopped_run_states_each_fmu_message_once(tmp_path, fmu_dir, capsys) -> None:
    rc = main(["run", "quickstart", "--step", "1e-3", "--algorithm", "jacobi", "--out",
               str(tmp_path / "e"), "--fmu-dir", fmu_dir, "--quiet", "--no-plots"])
    assert rc == 1
    out = capsys.readouterr().out
    line = out.splitlines()[0]
    assert line.count("is outside the open interval") == 1, line
    assert "failed: error: controller: fmi2DoStep returned " in line
    assert "RobustBoundedController 'controller' at t" not in line  # the master names it
    assert "bounds kept" not in line  # no claims for a run that stopped
    (done,) = [c for c in _summary(tmp_path / "e")["checks"] if c["name"] == "completed"]
    assert done["text"].count("is outside the open interval") == 1
    # summary.json keeps the FMU's full text
    assert "outside the open interval" in _summary(tmp_path / "e")["error"]["message"]


# -- the guarantee's verdict ---------------------------------------------------------------


@pytest.mark.parametrize(("scenario", "rc", "head"), [
    ("paper_sim_sine_constrained", 1, "VACUOUS paper_sim_sine_constrained: T(d_bar, r) = 233.7 "
                                      "s exceeds the run (25 s)"),
    ("paper_sim_sine_unconstrained", 0, "HOLDS paper_sim_sine_unconstrained: the run is inside "
                                        "the ultimate bound over t = 20 .. 25 s"),
    ("stress_sine_1mm_constrained", 1, "ASSUMPTION FAILS stress_sine_1mm_constrained: "
                                       "rho >= |Phi| (eq 22) fails at t = 1.5"),
])
def test_guarantee_verdict_line_and_exit_code(tmp_path, capsys, scenario, rc, head) -> None:
    out = tmp_path / "g.json"
    assert main(["guarantee", scenario, "--json", str(out)]) == rc
    text = capsys.readouterr().out
    first = text.splitlines()[0]
    assert first.startswith(head), first
    assert "quantity" in text and "assumptions of the proof along the run" in text  # the table
    v = json.loads(out.read_text())["verdict"]
    assert v["holds"] is (rc == 0) and v["reasons"]
    assert v["kind"] == {"VACUOUS": "vacuous", "HOLDS": "holds"}.get(
        first.split()[0], "assumption fails")


def test_guarantee_refuses_gamma_zero_before_running(tmp_path, capsys) -> None:
    """eq (38)-(43) divide by gamma: gamma = 0 is bad input (exit 2, the key named)."""
    out = tmp_path / "g.json"
    assert main(["guarantee", "paper_sim_step_constrained", "--set", "controller.gamma=0",
                 "--json", str(out)]) == 2
    err = capsys.readouterr().err
    assert "fmus.controller.parameters.gamma" in err and "> 0" in err
    assert "unexpected" not in err and not out.exists()


def test_vacuous_guarantee_says_the_bound_is_as_wide_as_the_feasible_range(tmp_path,
                                                                           capsys) -> None:
    assert main(["guarantee", "paper_sim_step_constrained", "--json",
                 str(tmp_path / "g.json")]) == 1
    first = capsys.readouterr().out.splitlines()[0]
    assert "the ultimate bound in y ([200.6, 200.6] mm) is as wide as the feasible range" in first
    assert "outside the region [0, 60.72] on which H was bounded below" in first


# -- did you mean, the real option names -------------------------------------------------------


@pytest.mark.parametrize(("args", "said"), [
    (["run", "quickstrat"], "got 'quickstrat'; did you mean 'quickstart'?"),
    (["run", "quickstart", "--set", "trajectry.kind=1"], "did you mean 'trajectory'?"),
    (["run", "quickstart", "--set", "trajectory.amplitud=0.01"], "did you mean 'amplitude'?"),
    (["run", "quickstart", "--set", "trajectory.kind=sinus"], "did you mean 'sine'?"),
    (["run", "quickstart", "--algorithm", "implicitt"], "did you mean 'implicit'?"),
])
def test_did_you_mean_on_the_command_line(capsys, args, said) -> None:
    assert main([*args, "--quiet", "--no-plots"]) == 2
    err = capsys.readouterr().err
    assert said in err, err
    if args[1] == "quickstrat":  # with a close match the 17 names are not listed
        assert "paper_exp_sine_constrained" not in err


@pytest.mark.parametrize(("old", "new", "said"), [
    ("[checks]", "[checks]\nultimate_eror = 1e-4", "checks.ultimate_eror: expected one of the "
     "keys"),
    ("[checks]", "[checks]\nultimate_eror = 1e-4", "did you mean 'ultimate_error'?"),
    ('type = "PMLMPlant"', 'type = "PMLMPlnt"', "did you mean 'PMLMPlant'?"),
    ("[checks]", '[[connections]]\nfrom = "plnat.y"\nto = "controller.y"\n[checks]',
     "did you mean 'plant.y'?"),
    ("[experiment]", "[experment]\n[experiment]", "did you mean 'experiment'?"),
])
def test_did_you_mean_in_a_scenario_file(tmp_path, capsys, old, new, said) -> None:
    text = (SCENARIOS / "quickstart.toml").read_text()
    assert old in text
    src = tmp_path / "typo.toml"
    src.write_text(text.replace(old, new, 1))
    assert main(["check", str(src), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert said in err and "Traceback" not in err, err


def test_verify_names_its_own_options(tmp_path, fmus, capsys) -> None:
    assert main(["verify", str(fmus["Trajectory"])]) == 2
    err = capsys.readouterr().err
    assert "give the expected-outputs CSV with --expected" in err and "expected=" not in err, err
    assert main(["verify", str(tmp_path), "--expected", "x.csv", "--in", "u.csv"]) == 2
    err = capsys.readouterr().err
    assert "--expected and --in go with an FMU file, not a directory" in err, err
    assert main(["verify", str(tmp_path), "--ref", "x.csv"]) == 2  # the old name of --expected
    assert "--expected goes with an FMU file" in capsys.readouterr().err


# -- kind as an FMI Enumeration ----------------------------------------------------------------


def test_kind_and_shape_are_enumerations_with_named_items(fmus) -> None:
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    for name, var, items in (("Trajectory", "kind", ["step", "sine", "smooth_step"]),
                             ("Disturbance", "shape", ["rectangular", "raised_cosine"])):
        assert validate_fmu(str(fmus[name])) == []
        md = read_model_description(str(fmus[name]))
        (v,) = [v for v in md.modelVariables if v.name == var]
        assert v.type == "Enumeration"
        assert [(i.name, int(i.value)) for i in v.declaredType.items] == [
            (n, k) for k, n in enumerate(items)]


def test_enumeration_is_set_by_value_in_plain_fmpy(fmus) -> None:
    """fmpy sets an Enumeration with fmi2SetInteger: kind = 0 (step) gives the step."""
    from fmpy import simulate_fmu

    res = simulate_fmu(str(fmus["Trajectory"]), stop_time=0.1, output_interval=0.01,
                       start_values={"kind": 0, "amplitude": 0.02, "t0": 0.05},
                       output=["y_ref"])
    assert res["y_ref"][0] == 0.0 and res["y_ref"][-1] == pytest.approx(0.02)


def test_kind_by_name_in_a_scenario_runs_as_its_value(tmp_path, fmu_dir) -> None:
    """kind = "smooth_step" and kind = 2 give byte-identical time series."""
    text = (SCENARIOS / "quickstart.toml").read_text()
    assert 'kind = "smooth_step"' in text
    (tmp_path / "n.toml").write_text(text)
    (tmp_path / "v.toml").write_text(text.replace('kind = "smooth_step"', "kind = 2"))
    for n in ("n", "v"):
        assert main(["run", str(tmp_path / f"{n}.toml"), "--stop", "0.2", "--out",
                     str(tmp_path / f"o{n}"), "--fmu-dir", fmu_dir, "--quiet",
                     "--no-plots"]) == 0
    assert (tmp_path / "on" / "timeseries.csv").read_bytes() == \
        (tmp_path / "ov" / "timeseries.csv").read_bytes()
    # kind=step: the scenario's settling checks fail on the 50 mm jump, but it runs a step
    assert main(["run", str(tmp_path / "n.toml"), "--stop", "0.2", "--set",
                 "trajectory.kind=step", "--out", str(tmp_path / "os"), "--fmu-dir", fmu_dir,
                 "--quiet", "--no-plots"]) == 1
    assert _summary(tmp_path / "os")["metrics"]["maxe"] == pytest.approx(0.05)
    assert (tmp_path / "os" / "timeseries.csv").read_bytes() != \
        (tmp_path / "on" / "timeseries.csv").read_bytes()
