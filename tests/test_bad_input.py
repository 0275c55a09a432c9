"""Bad input at the master and the CLI: every case ends with a clean answer.

Exit codes (one rule for every command): 2 for bad input found before anything
ran, 1 for a run that started and stopped or a failed check; never a traceback,
never a signal. Cases that could crash the process (corrupt FMU files, signals)
run in a subprocess. The FMU-level cases (raw FMI calls) are in
tests/test_fmu_boundary.py.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

from pmlm_model.cli import main

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
QUICK = str(SCENARIOS / "quickstart.toml")
CAMPAIGN = str(SCENARIOS / "paper_exp_sine_constrained.toml")

GOOD = """
[scenario]
description = "ok"
[experiment]
stop = 0.05
step = 1e-4
[fmus.plant]
type = "PMLMPlant"
[fmus.controller]
type = "RobustBoundedController"
[fmus.trajectory]
type = "Trajectory"
parameters = { kind = 2, amplitude = 0.01, rise_time = 0.5 }
[checks]
y_bounds = [-0.101, 0.101]
"""


@pytest.fixture(scope="module")
def fmu_dir(fmus) -> str:
    return str(Path(next(iter(fmus.values()))).parent)


def _scenario(tmp_path: Path, text: str, name: str = "case.toml") -> str:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return str(p)


def _bad_scenarios(tmp: Path) -> dict[str, tuple[list[str], str]]:
    """Scenario-file cases: name -> (arguments after the command, words in the message)."""
    latin1 = tmp / "latin1.toml"
    latin1.write_bytes(GOOD.replace('"ok"', '"caf\xe9"').encode("latin-1"))
    return {
        "missing file": ([str(tmp / "nope.toml")], "readable scenario file"),
        "not UTF-8": ([str(latin1)], "UTF-8"),
        "invalid TOML": ([_scenario(tmp, "[experiment\nstop = 1", "t1.toml")], "valid TOML"),
        "unknown table": ([_scenario(tmp, GOOD + "[nonsense]\n", "t2.toml")], "unknown key"),
        "step zero": ([_scenario(tmp, GOOD.replace("step = 1e-4", "step = 0.0"), "t3.toml")],
                      "experiment.step"),
        "step 1e-300": ([_scenario(tmp, GOOD.replace("step = 1e-4", "step = 1e-300"),
                                   "t4.toml")], "--max-steps"),
        "stop before start": ([_scenario(tmp, GOOD.replace("stop = 0.05", "stop = -1.0"),
                                         "t5.toml")], "experiment.stop"),
        "negative mass": ([_scenario(tmp, GOOD.replace(
            'type = "PMLMPlant"', 'type = "PMLMPlant"\nparameters = { m = -1.0 }'), "t6.toml")],
            "parameters.m"),
        "bounds inverted": ([_scenario(tmp, GOOD.replace(
            'type = "RobustBoundedController"',
            'type = "RobustBoundedController"\nparameters = { y_min = 0.2 }'), "t7.toml")],
            "y_min"),
        "unknown FMU type": ([_scenario(tmp, GOOD.replace('"Trajectory"', '"Trajectry"'),
                                        "t8.toml")], "fmus.trajectory.type"),
        "h_int zero": ([_scenario(tmp, GOOD.replace(
            'type = "PMLMPlant"', 'type = "PMLMPlant"\nparameters = { h_int = 0.0 }'),
            "t9.toml")], "h_int"),
        "string for a number": ([_scenario(tmp, GOOD.replace("stop = 0.05", 'stop = "1"'),
                                           "t10.toml")], "a finite number"),
    }


OPTION_CASES = {
    "--set negative mass": (["--set", "plant.m=-1"], "plant.m"),
    "--set unknown instance": (["--set", "nosuch.m=1"], "an FMU instance"),
    "--set unknown parameter": (["--set", "plant.nosuch=1"], "a parameter of PMLMPlant"),
    "--set without =": (["--set", "plant.m"], "INSTANCE.PARAMETER=VALUE"),
    "--algorithm unknown": (["--algorithm", "newton"], "--algorithm"),
    "--stop 1e308": (["--stop", "1e308"], "--max-steps"),
    "--stop nan": (["--stop", "nan"], "a finite number"),
    "--step negative": (["--step=-1e-4"], "a number > 0"),
    "--step not a number": (["--step", "fast"], "invalid float value"),
    "--max-steps 0": (["--max-steps", "0"], "--max-steps"),
    "--max-steps too small": (["--max-steps", "10"], "at most 10 steps"),
}


def test_bad_scenario_files_exit_2_naming_the_key(tmp_path, capsys) -> None:
    cases = _bad_scenarios(tmp_path)
    for cmd in ("run", "reference"):
        for label, (args, words) in cases.items():
            rc = main([cmd, *args, "--out", str(tmp_path / "out")])
            err = capsys.readouterr().err
            assert rc == 2, (cmd, label, err)
            assert err.startswith("pmlm: error: ") and words in err, (cmd, label, err)
            assert "Traceback" not in err


@pytest.mark.parametrize("label", list(OPTION_CASES))
def test_bad_options_exit_2_before_anything_runs(label, tmp_path, fmu_dir, capsys) -> None:
    extra, words = OPTION_CASES[label]
    out = tmp_path / "out"
    rc = main(["run", QUICK, "--out", str(out), "--fmu-dir", fmu_dir, "--quiet", *extra])
    err = capsys.readouterr().err
    assert rc == 2 and words in err, err
    assert not (out / "summary.json").exists()  # refused before running


def test_unwritable_and_wrong_paths_exit_2_before_the_run(tmp_path, fmu_dir, capsys) -> None:
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    cases = [
        (["run", QUICK, "--out", str(a_file), "--fmu-dir", fmu_dir], "--out"),
        (["run", QUICK, "--out", "/proc/forbidden", "--fmu-dir", fmu_dir], "--out"),
        (["run", QUICK, "--out", str(tmp_path / "ok"), "--fmu-dir", "/proc/forbidden"],
         "--fmu-dir"),
        (["run", QUICK, "--out", str(tmp_path / "ok"), "--fmu-dir", str(a_file)], "--fmu-dir"),
        (["reference", QUICK, "--out", "/proc/forbidden"], "--out"),
        (["compare", QUICK, "--out", "/proc/forbidden", "--fmu-dir", fmu_dir], "--out"),
        (["export-ssp", QUICK, "-o", "/proc/forbidden/x.ssp", "--fmu-dir", fmu_dir],
         "--output"),
        (["export-ssp", QUICK, "-o", str(tmp_path), "--fmu-dir", fmu_dir], "--output"),
        (["guarantee", QUICK, "--json", "/proc/forbidden/g.json"], "--json"),
        (["build", "NoSuchFMU"], "NAMES"),
        (["build", "--dest", "/proc/forbidden"], "--dest"),
        (["campaign", CAMPAIGN, "--samples", "-3", "--workers", "0"], "--samples"),
        (["campaign", CAMPAIGN, "--samples", "0", "--workers", "0"], "--samples"),
        (["campaign", CAMPAIGN, "--samples", "1", "--workers", "-1"], "--workers"),
        (["campaign", CAMPAIGN, "--samples", "1", "--out", "/proc/forbidden"], "--out"),
        (["sweep", QUICK, "--param", "controller.gamma=a,b"], "--param"),
        (["sweep", QUICK], "--param"),
    ]
    if os.geteuid() != 0:  # root writes anywhere
        cases.append((["run", QUICK, "--out", str(ro / "x"), "--fmu-dir", fmu_dir], "--out"))
    for args, words in cases:
        rc = main(args)
        err = capsys.readouterr().err
        assert rc == 2 and words in err and "Traceback" not in err, (args, err)
    ro.chmod(0o700)


def test_exit_codes_agree_between_run_and_reference(tmp_path, fmu_dir, capsys) -> None:
    bad = _scenario(tmp_path, GOOD.replace(
        'type = "PMLMPlant"', 'type = "PMLMPlant"\nparameters = { m = -1.0 }'))
    assert main(["run", bad, "--fmu-dir", fmu_dir, "--out", str(tmp_path / "a")]) == 2
    assert main(["reference", bad, "--out", str(tmp_path / "b")]) == 2
    assert main(["check", QUICK, "--set", "plant.m=-1", "--fmu-dir", fmu_dir]) == 2
    capsys.readouterr()


def test_a_scenario_name_cannot_escape_the_results_folder(tmp_path, fmu_dir, capsys,
                                                          monkeypatch) -> None:
    sc = _scenario(tmp_path, GOOD.replace('description = "ok"',
                                          'name = "../../escaped"\ndescription = "ok"'))
    work = tmp_path / "work" / "deep"
    work.mkdir(parents=True)
    monkeypatch.chdir(work)
    assert main(["run", sc, "--fmu-dir", fmu_dir, "--quiet", "--no-plots"]) == 2
    assert "scenario.name: expected a plain file name" in capsys.readouterr().err
    assert not list(tmp_path.rglob("*escaped*"))  # every command: tests/test_names.py


def test_huge_output_interval_is_one_sample_at_the_end(tmp_path, fmu_dir, capsys) -> None:
    sc = _scenario(tmp_path, GOOD.replace("step = 1e-4", "step = 1e-4\noutput_interval = 1.7e308"))
    out = tmp_path / "out"
    assert main(["run", sc, "--out", str(out), "--fmu-dir", fmu_dir, "--quiet",
                 "--no-plots"]) == 0
    capsys.readouterr()
    s = json.loads((out / "summary.json").read_text())
    assert s["samples"] == 2 and s["completed"]


def test_step_limit_stops_a_variable_step_run_with_its_results(tmp_path, fmu_dir,
                                                               capsys) -> None:
    out = tmp_path / "out"
    rc = main(["run", str(SCENARIOS / "paper_sim_step_constrained.toml"), "--out", str(out),
               "--fmu-dir", fmu_dir, "--quiet", "--no-plots", "--max-steps", "50"])
    capsys.readouterr()
    s = json.loads((out / "summary.json").read_text())
    assert rc == 1 and not s["completed"]
    assert "--max-steps" in s["error"]["message"] and s["samples"] >= 1


def test_unexpected_errors_are_one_line_unless_debug(tmp_path, fmu_dir, capsys,
                                                     monkeypatch) -> None:
    import pmlm_model.cosim.run.checked_run as run_module

    def broken(*args, **kwargs):
        raise RuntimeError("something inside broke")

    monkeypatch.setattr(run_module, "run_scenario", broken)
    rc = main(["run", QUICK, "--fmu-dir", fmu_dir, "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 1 and "unexpected RuntimeError: something inside broke" in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    with pytest.raises(RuntimeError):
        main(["--debug", "run", QUICK, "--fmu-dir", fmu_dir, "--out", str(tmp_path / "o")])


# -- corrupt FMU files: the master refuses them before any native code runs ---------------

def _rewrite(src: Path, dest: Path, change) -> Path:
    """Copy FMU ``src`` to ``dest`` with ``change(name, data) -> data | None`` applied."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w") as zout:
        for info in zin.infolist():
            data = change(info.filename, zin.read(info.filename))
            if data is not None:
                zout.writestr(info, data)
    return dest


def _flip_byte_in_binary(src: Path, dest: Path) -> Path:
    """Flip one byte inside the stored (uncompressed or compressed) binary: a CRC error."""
    shutil.copy(src, dest)
    with zipfile.ZipFile(dest) as zf:
        info = next(i for i in zf.infolist() if i.filename.endswith(".so"))
    raw = bytearray(dest.read_bytes())
    pos = info.header_offset + 30 + len(info.filename) + len(info.extra) + info.compress_size // 2
    raw[pos] ^= 0xFF
    dest.write_bytes(bytes(raw))
    return dest


def _corrupt_fmus(plant: Path, tmp: Path) -> dict[str, tuple[Path, str]]:
    with zipfile.ZipFile(plant) as zf:
        slave = "resources/" + zf.read("resources/slavemodule.txt").decode().strip() + ".py"
        support = next(n for n in zf.namelist() if n.startswith("resources/_pmlm_fmu_"))

    def drop(name):
        return lambda n, d: None if n == name else d

    return {
        "not a zip": (tmp / "text.fmu", "not a readable zip"),
        "flipped byte": (_flip_byte_in_binary(plant, tmp / "crc.fmu"), "corrupt"),
        "garbage binary": (_rewrite(plant, tmp / "garbage.fmu", lambda n, d: b"garbage" * 100
                                    if n.endswith(".so") else d), "not a linux64 shared"),
        "no binary": (_rewrite(plant, tmp / "nobin.fmu", lambda n, d: None
                               if n.startswith("binaries/") else d), "no binary"),
        "no modelDescription": (_rewrite(plant, tmp / "nomd.fmu", drop("modelDescription.xml")),
                                "no modelDescription.xml"),
        "garbage modelDescription": (_rewrite(plant, tmp / "badmd.fmu", lambda n, d: b"<fmi"
                                              if n == "modelDescription.xml" else d),
                                     "modelDescription.xml is invalid"),
        "slave module missing": (_rewrite(plant, tmp / "noslave.fmu", drop(slave)),
                                 "not in resources/"),
        "slave syntax error": (_rewrite(plant, tmp / "syntax.fmu", lambda n, d: d + b"\ndef (:\n"
                                        if n == slave else d), "does not compile"),
        "support module missing": (_rewrite(plant, tmp / "nosupport.fmu", drop(support)),
                                   "neither in resources/ nor installed"),
    }


SCRIPT = """
import json, sys
from pathlib import Path
from pmlm_model.cosim.scenario.scenario_file import load_scenario
from pmlm_model.cosim.run.master import run_scenario
from pmlm_model.cosim.errors import FmuFileError
fmus = json.loads(sys.argv[1])
try:
    run_scenario(load_scenario(sys.argv[2]), {k: Path(v) for k, v in fmus.items()},
                 progress=False)
except FmuFileError as exc:
    print("REFUSED", exc)
    sys.exit(2)
print("RAN")
"""


def test_corrupt_fmu_files_are_refused_not_crashed_on(tmp_path, fmus) -> None:
    (tmp_path / "text.fmu").write_text("this is not an FMU")
    for label, (path, words) in _corrupt_fmus(Path(fmus["PMLMPlant"]), tmp_path).items():
        paths = {k: str(v) for k, v in fmus.items()} | {"PMLMPlant": str(path)}
        r = subprocess.run([sys.executable, "-c", SCRIPT, json.dumps(paths), QUICK],
                           capture_output=True, text=True, timeout=60)
        assert r.returncode == 2, (label, r.returncode, r.stdout, r.stderr[-2000:])
        assert "REFUSED" in r.stdout and str(path) in r.stdout and words in r.stdout, \
            (label, r.stdout)


# -- signals: a run stops cleanly and keeps its results ----------------------------------

def _wait_for_cpu(p: subprocess.Popen, seconds: float, timeout: float = 300.0) -> None:
    """Wait until ``p`` has used ``seconds`` of CPU time: a point in its work that does not
    depend on how loaded the machine is (a fixed sleep does)."""
    tick = os.sysconf("SC_CLK_TCK")
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and p.poll() is None:
        fields = Path(f"/proc/{p.pid}/stat").read_text().rpartition(")")[2].split()
        if (int(fields[11]) + int(fields[12])) / tick >= seconds:  # utime + stime
            return
        time.sleep(0.05)
    raise AssertionError(f"the run did not reach {seconds} s of CPU time (exit {p.poll()})")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_stops_the_run_and_keeps_the_results(sig, tmp_path, fmu_dir) -> None:
    out = tmp_path / "out"
    p = subprocess.Popen(
        [sys.executable, "-m", "pmlm_model.cli", "run",
         str(SCENARIOS / "paper_sim_sine_unconstrained.toml"), "--out", str(out),
         "--fmu-dir", fmu_dir, "--quiet", "--no-plots"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_for_cpu(p, 4.0)  # past start-up (imports, FMU loading), into the 250,000 steps
    p.send_signal(sig)
    stdout, stderr = p.communicate(timeout=120)
    assert p.returncode == 1, (stdout, stderr)
    assert "Traceback" not in stderr and "stopping after the current step" in stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["error"]["status"] == "interrupted" and 0 < s["experiment"]["t_end"] < 25.0
    assert s["samples"] > 10 and (out / "timeseries.csv").exists()
