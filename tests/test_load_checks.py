"""What the core cannot run is refused at load: exit 2, the key named once, nothing run.

Each case is what a user types (``pmlm run`` with a scenario file or ``--set``); a
refused case leaves no output folder behind. Combinations that are legal but likely
a slip (a controller's bounds that differ from ``checks.y_bounds``) give one warning
line and run.
"""

from __future__ import annotations

import csv
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from pmlm_model.cli import main
from pmlm_model.cosim.scenario.scenario_file import load_scenario

ROOT = Path(__file__).resolve().parents[1]
QUICK = str(ROOT / "scenarios" / "quickstart.toml")

BASE = """
[scenario]
description = "load checks"
[experiment]
stop = 0.002
step = 1e-4
[fmus.plant]
type = "PMLMPlant"
{plant}
[fmus.controller]
type = "RobustBoundedController"
{controller}
[fmus.trajectory]
type = "Trajectory"
parameters = {{ kind = 2, amplitude = 0.01, rise_time = 0.5 }}
[checks]
y_bounds = [-0.101, 0.101]
"""


def _file(tmp_path: Path, plant: str = "", controller: str = "", name: str = "case") -> str:
    p = tmp_path / f"{name}.toml"
    p.write_text(BASE.format(plant=plant, controller=controller), encoding="utf-8")
    return str(p)


@pytest.fixture(scope="module")
def fmu_dir(fmus) -> str:
    return str(Path(next(iter(fmus.values()))).parent)


#: --set cases on quickstart: label -> (overrides, key named, words of the reason)
SET_CASES = {
    "y0 above y_max": (["--set", "plant.y0=5"], "--set plant.y0", "outside"),
    "y0 on the bound": (["--set", "plant.y0=0.101"], "--set plant.y0", "open interval"),
    "y_max below y0": (["--set", "controller.y_max=-0.05", "--set", "controller.y_min=-0.1"],
                       "--set controller.y_min", "initial position"),
    "y_min >= y_max": (["--set", "controller.y_min=0.2"], "--set controller.y_max",
                       "y_max > y_min (y_min = 0.2)"),
    "trajectory beyond y_max": (["--set", "trajectory.amplitude=0.2"],
                                "--set trajectory.amplitude", "values from 0.0 to 0.2 m"),
    "bounds that cut the trajectory": (["--set", "controller.y_max=0.02"],
                                       "--set controller.y_max", "a trajectory inside"),
    "mass through zero": (["--set", "plant.dm_amp=-2", "--stop", "200"],
                          "--set plant.dm_amp", "m(t) > 0 over the run [0.0, 200.0] s"),
    "mass through zero (m)": (["--set", "plant.m=0.5", "--set", "plant.dm_freq=10"],
                              "--set plant.m", "m(t) = -4.5 kg"),
    "h_int zero": (["--set", "plant.h_int=0"], "--set plant.h_int", "a finite value > 0"),
    "tolerance 1": (["--set", "plant.tolerance=1.0"], "--set plant.tolerance", "(0, 1)"),
    "integrator 2": (["--set", "plant.integrator=2"], "--set plant.integrator", "integrator"),
    "gain negative": (["--set", "controller.Kp=-1"], "--set controller.Kp", "a value >= 0"),
    "nominal mass zero": (["--set", "controller.m_n=0"], "--set controller.m_n", "> 0"),
    "unknown trajectory kind": (["--set", "trajectory.kind=7"], "--set trajectory.kind",
                                "one of"),
    "a sine whose phase overflows": (["--set", "trajectory.kind=1", "--set",
                                      "trajectory.omega=1e308", "--stop", "10"],
                                     "--set trajectory.omega", "math domain error"),
    "a rise time whose square underflows": (["--set", "trajectory.rise_time=1e-320", "--set",
                                             "trajectory.t0=0.5"], "--set trajectory.rise_time",
                                            "division by zero"),
    "an interval whose width overflows": (["--set", "controller.y_min=-1e308", "--set",
                                           "controller.y_max=1e308"], "--set controller.y_min",
                                          "v = nan"),
}


@pytest.mark.parametrize("label", list(SET_CASES))
def test_a_combination_the_core_cannot_run_is_refused_at_load(label, tmp_path, capsys) -> None:
    extra, key, words = SET_CASES[label]
    out = tmp_path / "out"
    rc = main(["run", QUICK, "--out", str(out), "--quiet", "--no-plots", *extra])
    err = capsys.readouterr().err
    assert rc == 2, (label, err)
    assert err.count("pmlm: error:") == 1 and f"command line: {key}:" in err, (label, err)
    assert words in err, (label, err)
    assert "Traceback" not in err
    assert not out.exists()  # nothing ran, nothing was written


@pytest.mark.parametrize(("plant", "controller", "key"), [
    ("parameters = { y0 = 0.2 }", "", "fmus.plant.parameters.y0"),
    ("parameters = { y0 = -0.101 }", "", "fmus.plant.parameters.y0"),
    ("parameters = { y0 = 0.03 }", "parameters = { y_min = 0.02, y_max = 0.2 }",
     "fmus.trajectory.parameters.amplitude"),
    ("parameters = { dm_amp = -2.0, dm_freq = 1000.0 }", "", "fmus.plant.parameters.dm_amp"),
    ("parameters = { tolerance = 0.0 }", "", "fmus.plant.parameters.tolerance"),
])
def test_the_same_in_a_scenario_file_names_its_key(plant, controller, key, tmp_path,
                                                   capsys) -> None:
    rc = main(["run", _file(tmp_path, plant, controller), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and f": {key}:" in err and err.count("pmlm: error:") == 1, err
    assert not (tmp_path / "o").exists()


def test_an_unconstrained_controller_takes_any_y0(tmp_path) -> None:
    """The baseline (x = y) has no interval: y0 outside (y_min, y_max) is a legal start."""
    path = _file(tmp_path, "parameters = { y0 = 0.2 }", "parameters = { constrained = false }")
    sc = load_scenario(path)
    assert sc.fmus["plant"].parameters["y0"] == 0.2
    assert sc.with_overrides(["plant.y0=5"]).fmus["plant"].parameters["y0"] == 5.0


def test_a_stop_that_takes_the_mass_through_zero_is_refused(tmp_path) -> None:
    """m + dm_amp sin(dm_freq t) with m = 1.4, dm_amp = -2: positive until t ~ 77.5 s."""
    sc = load_scenario(_file(tmp_path, "parameters = { dm_amp = -2.0 }"))
    assert sc.with_overrides(stop=70.0).experiment.stop == 70.0
    with pytest.raises(ValueError, match="m\\(t\\) > 0 over the run \\[0.0, 80.0\\] s"):
        sc.with_overrides(stop=80.0)


def test_bounds_that_differ_from_the_checks_warn_once_and_run(tmp_path, fmu_dir,
                                                              capsys) -> None:
    path = _file(tmp_path, controller="parameters = { y_min = -0.2, y_max = 0.2 }")
    out = tmp_path / "o"
    rc = main(["run", path, "--out", str(out), "--fmu-dir", fmu_dir, "--quiet", "--no-plots"])
    err = capsys.readouterr().err
    assert rc == 0, err
    lines = [ln for ln in err.splitlines() if ln.startswith("pmlm: warning:")]
    assert len(lines) == 1 and "(-0.2, 0.2) m differ from checks.y_bounds" in lines[0], err
    assert (out / "summary.json").is_file()
    assert load_scenario(QUICK).warnings() == []


def _toml_escaped(text: str) -> str:
    return "".join(c if c.isprintable() else f"\\u{ord(c):04x}" for c in text)


@pytest.mark.parametrize("name", ["bad\x1b[31mred", "tab\there", "nl\nx", "bell\x07", " ", ""])
def test_a_scenario_name_must_be_printable(name, tmp_path, capsys) -> None:
    p = tmp_path / "named.toml"
    text = BASE.format(plant="", controller="").replace(
        'description = "load checks"', f'name = "{_toml_escaped(name)}"')
    p.write_text(text, encoding="utf-8")
    rc = main(["run", str(p), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and ("scenario.name: expected a plain file name: 1 to 100 bytes (UTF-8) "
                        "of printable characters") in err, err
    assert "\x1b" not in err and "\x07" not in err  # shown escaped, never raw
    assert not (tmp_path / "o").exists()


def test_a_file_name_with_control_characters_is_refused(tmp_path, capsys) -> None:
    p = Path(_file(tmp_path, name="esc\x1b]0;title\x07"))
    rc = main(["run", str(p), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and "scenario.name (from the file name)" in err, err
    assert "\x07" not in err and "\x1b" not in err  # the path too is shown escaped


@pytest.mark.parametrize("name", ['"pl [x]"', '"a.b"', '"9lives"', '"pl x"', '"p-1"',
                                  '"\\u00e9t\\u00e9"', '"x\\u0000"'])
def test_instance_names_are_identifier_like(name, tmp_path, capsys) -> None:
    p = tmp_path / "inst.toml"
    p.write_text(BASE.format(plant="", controller="").replace("[fmus.plant]", f"[fmus.{name}]"),
                 encoding="utf-8")
    rc = main(["run", str(p), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and "fmus: expected an instance name of letters, digits and _" in err, err


def test_odd_but_printable_names_run_and_read_back(tmp_path, fmu_dir) -> None:
    """A printable non-ASCII scenario name and identifier-like instance names with digits
    and _ run; junit.xml parses and the CSV header reads back as written."""
    text = (BASE.format(plant="", controller="")
            .replace('description = "load checks"', 'name = "Δ résumé <&> \\"q\\""')
            .replace("[fmus.plant]", "[fmus.Plant_2]"))
    p = tmp_path / "odd.toml"
    p.write_text(text, encoding="utf-8")
    out = tmp_path / "o"
    rc = main(["run", str(p), "--out", str(out), "--fmu-dir", fmu_dir, "--quiet",
               "--no-plots"])
    assert rc == 0
    suite = ET.parse(out / "junit.xml").getroot()
    assert 'Δ résumé <&> "q"' in ET.tostring(suite, encoding="unicode").replace(
        "&lt;", "<").replace("&gt;", ">").replace("&amp;", "&").replace("&quot;", '"')
    with (out / "timeseries.csv").open(encoding="utf-8") as fh:
        header = next(csv.reader(fh))
    assert "Plant_2.y [m]" in header


# -- bounded work: the memory budget, checked before anything runs ----------------------

LONG = ["--stop", "1e4", "--step", "1e-3", "--set", "plant.dm_amp=0"]  # 1e7 samples


def test_a_recording_beyond_the_memory_budget_is_refused(tmp_path, capsys) -> None:
    out = tmp_path / "o"
    rc = main(["run", QUICK, "--out", str(out), *LONG])
    err = capsys.readouterr().err
    assert rc == 2 and "experiment.output_interval" in err, err
    assert "1e+07 samples x 16 columns" in err and "--max-memory" in err and "GiB" in err
    assert not out.exists()
    # --max-memory raises the budget: the next limit met is the number of steps
    rc = main(["run", QUICK, "--out", str(out), *LONG, "--max-memory", "64",
               "--max-steps", "100"])
    err = capsys.readouterr().err
    assert rc == 2 and "--max-steps" in err and "memory" not in err, err
    rc = main(["run", QUICK, "--out", str(out), "--max-memory", "-1"])
    assert rc == 2 and "--max-memory: expected a number > 0" in capsys.readouterr().err


def test_the_budget_key_of_a_scenario_file(tmp_path, capsys) -> None:
    p = tmp_path / "tiny.toml"
    p.write_text(BASE.format(plant="", controller="").replace(
        "step = 1e-4", "step = 1e-4\nmax_memory = 1e-6"), encoding="utf-8")
    rc = main(["run", str(p), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and "within the memory budget of 1e-06 GiB" in err, err
    p.write_text(BASE.format(plant="", controller="").replace(
        "step = 1e-4", "step = 1e-4\nmax_memory = 0"), encoding="utf-8")
    assert main(["run", str(p), "--out", str(tmp_path / "o")]) == 2
    assert "experiment.max_memory: expected a number > 0" in capsys.readouterr().err


def test_a_campaign_or_sweep_beyond_the_budget_is_refused(tmp_path, capsys) -> None:
    campaign = str(ROOT / "scenarios" / "paper_exp_sine_constrained.toml")
    out = tmp_path / "c"
    rc = main(["campaign", campaign, "--samples", "1000000000", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and "--samples: expected 1e+09 campaign samples within the memory" in err
    assert not out.exists()
    grid = ",".join(str(v) for v in range(1, 11))
    params = [a for k in ("m", "fs", "fc", "fv", "vs", "R")
              for a in ("--param", f"plant.{k}={grid}")]
    rc = main(["sweep", QUICK, *params, "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and "--param: expected 1e+06 sweep grid points" in err, err
    assert not out.exists()


def test_a_grid_point_the_core_cannot_run_is_a_failed_row(tmp_path, fmu_dir, capsys) -> None:
    """In a sweep (or a campaign) one point's bad combination fails that point only."""
    import json

    out = tmp_path / "s"
    rc = main(["sweep", QUICK, "--param", "controller.y_max=0.03,0.2", "--stop", "0.3",
               "--workers", "0", "--no-plots", "--quiet", "--out", str(out),
               "--fmu-dir", fmu_dir])
    assert rc == 1, capsys.readouterr().err
    bad, good = json.loads((out / "sweep.json").read_text())["points"]
    assert not bad["passed"] and "--set controller.y_max: expected a trajectory" in bad["error"]
    assert good["passed"] and good["error"] == ""


def test_the_budget_counts_the_instances(tmp_path, capsys) -> None:
    """Each FMU instance holds memory too: past the budget, the key named is fmus."""
    text = "[experiment]\nstop = 0.001\nstep = 1e-4\nmax_memory = 0.001\n" + "".join(
        f'[fmus.p{i}]\ntype = "PMLMPlant"\n' for i in range(8))
    p = tmp_path / "many.toml"
    p.write_text(text, encoding="utf-8")
    rc = main(["run", str(p), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and f"{p}: fmus: expected 8 FMU instances and a recording" in err, err
    assert not (tmp_path / "o").exists()


def test_descriptions_hold_no_control_characters(tmp_path, capsys) -> None:
    """Free texts may have line breaks and tabs; an escape sequence is refused."""
    p = tmp_path / "d.toml"
    ok = BASE.format(plant="", controller="").replace(
        'description = "load checks"', 'description = "two\\nlines\\tand a tab, é"')
    p.write_text(ok, encoding="utf-8")
    assert load_scenario(p).description == "two\nlines\tand a tab, é"
    for key in ("description", "known_issue", "paper_says"):
        p.write_text(BASE.format(plant="", controller="").replace(
            'description = "load checks"', f'{key} = "red \\u001b[31m text"'), encoding="utf-8")
        rc = main(["run", str(p), "--out", str(tmp_path / "o")])
        err = capsys.readouterr().err
        assert rc == 2 and f"scenario.{key}: expected printable text" in err, err
        assert "\x1b" not in err


def test_a_fifo_or_device_by_name_never_blocks(tmp_path) -> None:
    """``./scenarios/NAME.toml`` a FIFO or a /dev/zero symlink: every command that reads a
    scenario by name or path says what it is (exit 2) instead of blocking or reading
    without end."""
    import os
    import subprocess
    import sys

    (tmp_path / "scenarios").mkdir()
    os.mkfifo(tmp_path / "scenarios" / "fifo.toml")
    (tmp_path / "scenarios" / "zero.toml").symlink_to("/dev/zero")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get(
        "PYTHONPATH", "")])}
    for args in (["scenario", "show", "fifo"], ["scenario", "show", "scenarios/zero.toml"],
                 ["run", "fifo"], ["check", "zero"], ["sweep", "fifo", "--param", "plant.m=1"]):
        p = subprocess.run([sys.executable, "-m", "pmlm_model.cli", *args], cwd=tmp_path,
                           env=env, capture_output=True, text=True, timeout=60)
        assert p.returncode == 2, (args, p.stderr)
        assert "expected a regular file, got 'a " in p.stderr, (args, p.stderr)


#: Integer and Enumeration values outside what the FMU declares (or beyond fmi2Integer,
#: which ctypes would truncate to its low 32 bits: 2**32 arrived as 0, a step):
#: label -> (plant parameters, trajectory kind, key, words)
RANGE_CASES = {
    "kind 2**32": ("", "4294967296", "fmus.trajectory.parameters.kind",
                   'one of "step" (0), "sine" (1), "smooth_step" (2), got 4294967296'),
    "kind -2**32 + 2": ("", "-4294967294", "fmus.trajectory.parameters.kind", "one of"),
    "integrator 2**32 + 1": ("parameters = { integrator = 4294967297 }", "2",
                             "fmus.plant.parameters.integrator",
                             "an integer from 0 to 1, got 4294967297"),
    "integrator -1": ("parameters = { integrator = -1 }", "2",
                      "fmus.plant.parameters.integrator", "an integer from 0 to 1"),
    "a mass beyond the float range": (f"parameters = {{ m = 1{'0' * 400} }}", "2",
                                      "fmus.plant.parameters.m", "a finite number"),
    "an integer of 5000 digits": (f"parameters = {{ m = 1{'0' * 5000} }}", "2", "toml",
                                  "numbers Python can read"),
}


@pytest.mark.parametrize("label", list(RANGE_CASES))
def test_an_integer_out_of_its_range_is_refused_at_load(label, tmp_path, capsys) -> None:
    plant, kind, key, words = RANGE_CASES[label]
    p = Path(_file(tmp_path, plant))
    p.write_text(p.read_text(encoding="utf-8").replace("kind = 2,", f"kind = {kind},"),
                 encoding="utf-8")
    rc = main(["run", str(p), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and f": {key}: expected" in err and words in err, (label, err)
    assert err.count("\n") == 1 and not (tmp_path / "o").exists()


@pytest.mark.parametrize(("item", "words"), [
    ("trajectory.kind=4294967296", 'one of "step" (0)'),
    ("plant.integrator=4294967297", "an integer from 0 to 1, got 4294967297"),
    ("disturbance.shape=4294967297", 'one of "rectangular" (0)'),
    (f"plant.integrator=1{'0' * 5000}", "an integer from 0 to 1, got '1000"),
    (f"plant.m=1{'0' * 400}", "a finite number"),
])
def test_the_same_with_set(item, words, tmp_path, capsys) -> None:
    scenario = str(ROOT / "scenarios" / "paper_exp_sine_constrained.toml")
    rc = main(["run", scenario, "--out", str(tmp_path / "o"), "--set", item])
    err = capsys.readouterr().err
    key = item.partition("=")[0]
    assert rc == 2 and f"command line: --set {key}: expected" in err and words in err, err
    assert not (tmp_path / "o").exists()


def test_an_integer_without_declared_bounds_is_an_fmi2_integer(monkeypatch) -> None:
    """An Integer parameter that declares no min/max takes what fmi2Integer holds."""
    import pmlm_model.interfaces as interfaces
    from pmlm_model.cosim.scenario.scenario_file import INT32_RANGE, _integer_range

    var = next(v for v in interfaces.variables("PMLMPlant") if v.name == "integrator")
    monkeypatch.setattr(interfaces, "variables",
                        lambda model: (var._replace(min=None, max=None),))
    assert _integer_range("PMLMPlant", "integrator") == INT32_RANGE == (-2**31, 2**31 - 1)


def test_the_ranges_checked_are_those_the_fmus_declare(fmus) -> None:
    """Every Integer parameter's range at load is its modelDescription.xml min/max, and
    an Enumeration's values are its declared items."""
    from fmpy import read_model_description

    from pmlm_model.cosim.scenario.scenario_file import _enum_items, _integer_range

    seen = 0
    for name, path in fmus.items():
        md = read_model_description(str(path))
        for v in md.modelVariables:
            if v.causality != "parameter" or v.type not in ("Integer", "Enumeration"):
                continue
            seen += 1
            if v.type == "Enumeration":
                items = [i.name for i in v.declaredType.items]
                assert list(_enum_items(name, v.name)) == items, (name, v.name)
                assert [int(i.value) for i in v.declaredType.items] == list(range(len(items)))
            else:
                assert _integer_range(name, v.name) == (int(v.min), int(v.max)), (name, v.name)
    assert seen == 3  # the plant's integrator, the trajectory's kind, the pulse shape
