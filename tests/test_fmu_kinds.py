"""The two kinds of FMUs (``--fmus python|native``, ``[experiment] fmus``), as a user runs
them: the compiled FMUs of the cache reused while their SHA-256 is the recorded one, the
same timeseries.csv and campaign rows as the Python FMUs, crosscheck/verify and the
pytest plugin on them, and every bad kind refused with exit 2 and one line."""

from __future__ import annotations

import csv
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path
from xml.etree import ElementTree as ET

import pytest

from pmlm_model.cli import main, make_parser
from pmlm_model.fmus import compiled
from pmlm_model.fmus.builder import ForeignFmuError, is_compiled
from pmlm_model.fmus.kinds import FMU_KINDS, kind_of

pytestmark = [
    pytest.mark.skipif(sys.platform != "linux", reason="the linux64 binaries only"),
    pytest.mark.skipif(compiled.compiler() is None, reason="no C compiler"),
]

REPO = Path(__file__).resolve().parent.parent
QUICK = REPO / "scenarios" / "quickstart.toml"


@pytest.fixture(scope="module")
def cache(tmp_path_factory) -> Path:
    """A cache root of this module's own (PMLM_CACHE_DIR of its subprocesses)."""
    return tmp_path_factory.mktemp("kinds_cache")


def _pmlm(cache: Path, *args, env: dict | None = None, cwd: Path = REPO):
    return subprocess.run([sys.executable, "-m", "pmlm_model.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd, timeout=600,
                          env={**os.environ, "PMLM_CACHE_DIR": str(cache), **(env or {})})


def _with_key(tmp: Path, value: str, name: str = "quickstart_native") -> Path:
    """quickstart with ``fmus = VALUE`` in its [experiment] table."""
    text, n = re.subn(r"(?m)^\[experiment\]$", f"[experiment]\nfmus = {value}",
                      QUICK.read_text(encoding="utf-8"))
    assert n == 1
    path = tmp / f"{name}.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_ensure_native_fmus_reuses_and_rebuilds(cache, monkeypatch, capsys):
    """Built once into the cache's native/ with their SHA-256 recorded; reused untouched
    (no compiler needed then); a tampered FMU is rebuilt with one line naming why; a
    missing one without a compiler is CompilerMissingError."""
    monkeypatch.setenv("PMLM_CACHE_DIR", str(cache))
    paths = compiled.ensure_native_fmus()
    assert sorted(paths) == sorted(compiled.NATIVE_MODELS)
    assert all(p.parent.name == "native" and is_compiled(p) for p in paths.values())
    assert kind_of(paths) == "native"
    before = {n: (p.stat().st_mtime_ns, p.read_bytes()) for n, p in paths.items()}
    capsys.readouterr()
    monkeypatch.setenv("CC", "/nonexistent/cc")  # nothing to build: no compiler asked for
    assert compiled.ensure_native_fmus() == paths
    assert {n: p.stat().st_mtime_ns for n, p in paths.items()} == {
        n: m for n, (m, _) in before.items()}
    assert capsys.readouterr().err == ""
    plant = paths["PMLMPlant"]
    plant.write_bytes(before["PMLMPlant"][1] + b"\0")  # still a zip, another SHA-256
    with pytest.raises(compiled.CompilerMissingError, match="CC='/nonexistent/cc'"):
        compiled.ensure_native_fmus()
    monkeypatch.delenv("CC")
    compiled.ensure_native_fmus()
    err = capsys.readouterr().err
    assert f"pmlm: rebuilding {plant}: modified since it was built" in err, err
    assert plant.read_bytes() == before["PMLMPlant"][1]  # the same bytes again


def test_a_python_fmu_in_a_folder_is_never_replaced(fmus, tmp_path):
    folder = tmp_path / "mine"
    folder.mkdir()
    shutil.copy(fmus["Trajectory"], folder / "Trajectory.fmu")
    before = (folder / "Trajectory.fmu").read_bytes()
    with pytest.raises(ForeignFmuError, match="is a Python FMU of pmlm-model"):
        compiled.ensure_native_fmus(folder)
    assert (folder / "Trajectory.fmu").read_bytes() == before
    assert sorted(p.name for p in folder.iterdir()) == ["Trajectory.fmu"]  # nothing built


def _run_both(cache: Path, tmp: Path, scenario: str | Path, *native_args) -> dict:
    """timeseries.csv and summary.json of SCENARIO on the Python FMUs (default) and with
    ``native_args``."""
    out = {}
    for kind, extra in (("python", ()), ("native", native_args)):
        run = _pmlm(cache, "run", scenario, *extra, "--no-plots", "--out", tmp / kind)
        assert run.returncode == 0, run.stderr
        out[kind] = ((tmp / kind / "timeseries.csv").read_bytes(),
                     json.loads((tmp / kind / "summary.json").read_text(encoding="utf-8")))
    return out


def test_run_quickstart_native_byte_identical(cache, tmp_path):
    """``pmlm run quickstart --fmus native`` and the scenario key: the Python FMUs'
    timeseries.csv byte for byte; summary.json says which FMUs ran; --fmus overrides the
    file's key."""
    out = _run_both(cache, tmp_path / "option", "quickstart", "--fmus", "native")
    assert out["native"][0] == out["python"][0]
    assert (out["python"][1]["fmus"], out["native"][1]["fmus"]) == ("python", "native")
    keyed = _with_key(tmp_path, '"native"')
    run = _pmlm(cache, "run", keyed, "--no-plots", "--out", tmp_path / "key")
    assert run.returncode == 0, run.stderr
    assert (tmp_path / "key" / "timeseries.csv").read_bytes() == out["python"][0]
    summary = json.loads((tmp_path / "key" / "summary.json").read_text(encoding="utf-8"))
    assert summary["fmus"] == "native"
    run = _pmlm(cache, "run", keyed, "--fmus", "python", "--no-plots", "--out",
                tmp_path / "over")
    assert run.returncode == 0, run.stderr
    summary = json.loads((tmp_path / "over" / "summary.json").read_text(encoding="utf-8"))
    assert summary["fmus"] == "python"


def test_one_run_of_two_kinds(cache, tmp_path):
    """Two scenarios of two kinds in one ``pmlm run``: each on its own kind; one --fmu-dir
    for both is refused before anything runs."""
    keyed = _with_key(tmp_path, '"native"')
    run = _pmlm(cache, "run", QUICK, keyed, "--no-plots", "--out", tmp_path / "both")
    assert run.returncode == 0, run.stderr
    kinds = {name: json.loads((tmp_path / "both" / name / "summary.json").read_text(
        encoding="utf-8"))["fmus"] for name in ("quickstart", "quickstart_native")}
    assert kinds == {"quickstart": "python", "quickstart_native": "native"}
    run = _pmlm(cache, "run", QUICK, keyed, "--fmu-dir", tmp_path / "fmus", "--no-plots",
                "--out", tmp_path / "never")
    assert run.returncode == 2, run.stderr
    assert "--fmu-dir: expected one kind of FMUs for every scenario" in run.stderr
    assert not list((tmp_path / "never").rglob("*.csv")) and not (tmp_path / "fmus").exists()


@pytest.mark.parametrize("scenario", ["paper_exp_step_constrained",
                                      "paper_sim_sine_constrained"])
def test_paper_scenarios_native_byte_identical(cache, tmp_path, scenario):
    out = _run_both(cache, tmp_path, scenario, "--fmus", "native")
    assert out["native"][0] == out["python"][0]
    assert out["native"][1]["fmus"] == "native"


def test_fmu_dir_holds_the_kind_asked_for(cache, fmus, tmp_path, monkeypatch):
    """--fmus native --fmu-dir DIR builds the missing compiled FMUs there; a folder of the
    other kind is refused (exit 2, nothing replaced); without --fmus, compiled FMUs there
    run as they are."""
    monkeypatch.setenv("PMLM_CACHE_DIR", str(cache))
    native_dir = tmp_path / "native"
    native_dir.mkdir()
    for n, p in compiled.ensure_native_fmus().items():
        if n != "Trajectory":  # that one is built there
            shutil.copy(p, native_dir)
    run = _pmlm(cache, "run", QUICK, "--fmus", "native", "--fmu-dir", native_dir,
                "--no-plots", "--out", tmp_path / "a")
    assert run.returncode == 0, run.stderr
    assert all(is_compiled(native_dir / f"{n}.fmu") for n in compiled.NATIVE_MODELS)
    run = _pmlm(cache, "run", QUICK, "--fmu-dir", native_dir, "--no-plots", "--out",
                tmp_path / "b")
    assert run.returncode == 0, run.stderr
    summary = json.loads((tmp_path / "b" / "summary.json").read_text(encoding="utf-8"))
    assert summary["fmus"] == "native"
    run = _pmlm(cache, "run", QUICK, "--fmus", "python", "--fmu-dir", native_dir,
                "--no-plots", "--out", tmp_path / "c")
    assert run.returncode == 2
    assert "--fmu-dir" in run.stderr and "holds compiled FMUs" in run.stderr
    python_dir = Path(fmus["PMLMPlant"]).parent
    before = {p.name: p.read_bytes() for p in python_dir.glob("*.fmu")}
    run = _pmlm(cache, "run", QUICK, "--fmus", "native", "--fmu-dir", python_dir,
                "--no-plots", "--out", tmp_path / "d")
    assert run.returncode == 2
    assert "--fmu-dir" in run.stderr and "is a Python FMU of pmlm-model" in run.stderr
    assert {p.name: p.read_bytes() for p in python_dir.glob("*.fmu")} == before
    for r in (run,):
        assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1


def _campaign_rows(folder: Path) -> list[dict[str, str]]:
    with (folder / "samples.csv").open(encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    for r in rows:
        r.pop("wall_s")
    return rows


def test_campaign_native_rows_equal_python(cache, tmp_path):
    """A campaign of three samples on one Dask worker (the compiled FMUs sent as the
    bundle): the rows of the Python FMUs' in-process run; campaign.json records the kind;
    --resume refuses another kind."""
    base = (REPO / "scenarios" / "paper_exp_sine_constrained.toml").read_text()
    sc = tmp_path / "small.toml"
    sc.write_text(base[: base.index("[campaign]")] + """
[campaign]
samples = 3
seed = 7
start = 5.5
stop = 5.52
initial_state = "reference"

[campaign.vary]
"plant.dm_amp" = { uniform = [-5.0, 5.0] }
"plant.fs" = { percent = 20 }
""", encoding="utf-8")
    outs = {}
    for kind, workers in zip(FMU_KINDS, ("0", "1")):  # python in-process, native on Dask
        outs[kind] = tmp_path / kind
        run = _pmlm(cache, "campaign", sc, "--fmus", kind, "--workers", workers,
                    "--no-plots", "--quiet", "--out", outs[kind])
        assert run.returncode == 0, run.stderr
    rows = {k: _campaign_rows(v) for k, v in outs.items()}
    assert len(rows["native"]) == 3 and rows["native"] == rows["python"]
    for kind, folder in outs.items():
        record = json.loads((folder / "campaign.json").read_text(encoding="utf-8"))
        assert record["fmus"] == record["invocation"]["fmus"] == kind
    run = _pmlm(cache, "campaign", "--resume", outs["native"], "--fmus", "python")
    assert run.returncode == 2 and "--fmus python" in run.stderr, run.stderr
    assert "Traceback" not in run.stderr


def test_guarantee_and_sweep_record_the_kind(cache, tmp_path):
    """guarantee --cosimulation's JSON and sweep.json say which FMUs ran."""
    report = tmp_path / "g.json"
    run = _pmlm(cache, "guarantee", "quickstart", "--cosimulation", "--fmus", "native",
                "--json", report, "--quiet")
    assert run.returncode in (0, 1) and "Traceback" not in run.stderr, run.stderr
    assert json.loads(report.read_text(encoding="utf-8"))["fmus"] == "native"
    run = _pmlm(cache, "sweep", "quickstart", "--param", "controller.gamma=0.3,3", "--stop",
                "0.05", "--fmus", "native", "--workers", "0", "--no-plots", "--quiet",
                "--out", tmp_path / "sweep")
    assert run.returncode == 0, run.stderr
    data = json.loads((tmp_path / "sweep" / "sweep.json").read_text(encoding="utf-8"))
    assert data["fmus"] == "native" and len(data["points"]) == 2


def test_crosscheck_and_verify_native(cache, tmp_path):
    """``pmlm crosscheck --fmus native --verify`` exports the compiled FMUs and passes;
    ``pmlm verify`` on the exported compiled plant passes."""
    dest = tmp_path / "xc"
    run = _pmlm(cache, "crosscheck", dest, "--fmus", "native", "--verify", "--quiet")
    assert run.returncode == 0, run.stdout + run.stderr
    plant = next(dest.rglob("PMLMPlant/PMLMPlant.fmu"))
    assert is_compiled(plant)
    assert "5/5 models passed" in run.stdout
    run = _pmlm(cache, "verify", plant.parent, "--quiet")
    assert run.returncode == 0, run.stdout + run.stderr
    assert "PASS PMLMPlant" in run.stdout


def test_pytest_plugin_native(cache, tmp_path):
    """``--pmlm-fmus native``: every check item ran on the compiled FMUs (the junit
    property fmus); a bad kind is a usage error naming the option and the choices."""
    junit = tmp_path / "junit.xml"
    cmd = [sys.executable, "-m", "pytest", "-p", "pmlm_model.pytest_plugin", "-p",
           "no:cacheprovider", "--rootdir", str(tmp_path), "--pmlm-scenarios", str(QUICK),
           "-q"]
    env = {**os.environ, "PMLM_CACHE_DIR": str(cache)}
    proc = subprocess.run([*cmd, "--pmlm-fmus", "native", f"--junitxml={junit}"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    kinds = [{p.get("name"): p.get("value") for p in c.iter("property")}["fmus"]
             for c in ET.parse(junit).iter("testcase")]
    assert len(kinds) >= 5 and set(kinds) == {"native"}
    proc = subprocess.run([*cmd, "--pmlm-fmus", "cpython"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 4  # pytest's usage error
    assert "--pmlm-fmus" in proc.stderr and "'python', 'native'" in proc.stderr


def _commands_with_fmus() -> list[str]:
    sub = next(a for a in make_parser()._actions if a.dest == "command")
    return sorted({name for name, p in sub.choices.items()
                   if any("--fmus" in a.option_strings for a in p._actions)})


def test_every_command_that_runs_fmus_takes_fmus():
    """--fmus wherever --fmu-dir is (one helper adds both)."""
    sub = next(a for a in make_parser()._actions if a.dest == "command")
    with_dir = sorted({name for name, p in sub.choices.items()
                       if any("--fmu-dir" in a.option_strings for a in p._actions)})
    assert _commands_with_fmus() == with_dir
    assert {"run", "check", "compare", "guarantee", "campaign", "sweep", "crosscheck",
            "interop", "export-ssp", "container"} <= set(with_dir)


@pytest.mark.parametrize("command", _commands_with_fmus())
def test_a_bad_kind_exits_2_naming_the_option(command, capsys):
    args = {"crosscheck": ["DEST"], "export-crosscheck": ["DEST"], "campaign-report": []}
    code = main([command, *args.get(command, [str(QUICK)]), "--fmus", "cpython"])
    err = capsys.readouterr().err
    assert code == 2
    assert "--fmus: invalid choice: 'cpython' (choose from 'python', 'native')" in err, err
    assert "Traceback" not in err


def test_a_bad_scenario_key_exits_2_naming_the_key(cache, tmp_path):
    for value, got in (('"cpython"', "'cpython'; did you mean 'python'?"), ("3", "3")):
        run = _pmlm(cache, "run", _with_key(tmp_path, value), "--no-plots", "--out",
                    tmp_path / "never")
        assert run.returncode == 2
        assert "experiment.fmus: expected " in run.stderr and got in run.stderr, run.stderr
        assert "Traceback" not in run.stderr and len(run.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "never").exists()


def test_native_without_a_compiler_is_one_line(tmp_path):
    """Nothing compiled in this cache and no compiler: exit 2, one line naming --fmus
    native and CC, nothing run."""
    run = _pmlm(tmp_path / "empty_cache", "run", QUICK, "--fmus", "native", "--no-plots",
                "--out", tmp_path / "never", env={"CC": "/nonexistent/cc"})
    assert run.returncode == 2
    assert "--fmus native: expected a C compiler" in run.stderr
    assert "CC='/nonexistent/cc'" in run.stderr
    assert "Traceback" not in run.stderr and len(run.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "never" / "timeseries.csv").exists()
