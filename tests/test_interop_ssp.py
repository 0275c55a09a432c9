"""SSP export: schema-valid, each importer (libcosim, fmpy.ssp, ecos) reads what it is
written for and runs it as our master does, or the export refuses (docs/interop.md)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from pmlm_model.cli import main
from pmlm_model.cosim.scenario.scenario_file import load_scenario
from pmlm_model.interop import crossrun
from pmlm_model.interop.ssp import build_ssp, export_ssp, validate_ssp

REPO = Path(__file__).resolve().parent.parent

QUICKSTART = REPO / "scenarios" / "quickstart.toml"


def _pmlm(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    """The CLI as a user runs it (same FMU cache as the session)."""
    return subprocess.run([sys.executable, "-m", "pmlm_model.cli", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=600, env=os.environ.copy())


def _need_ecos() -> None:
    try:
        import ecospy  # noqa: F401
    except (ImportError, OSError) as exc:  # OSError: its library without libtbb.so.12
        pytest.skip(f"ecospy cannot be loaded ({exc}): pip install ecospy, "
                    "apt-get install libtbb12")


def _kind_element(ssp: Path) -> str:
    with zipfile.ZipFile(ssp) as zf:
        text = zf.read("resources/trajectory.ssv").decode()
    return re.search(r'<ssv:Parameter name="kind">\s*(<ssv:\w+ value="[^"]*" />)', text)[1]


def test_export_is_valid_and_complete(fmus, tmp_path, capsys):
    out = tmp_path / "quickstart.ssp"
    assert main(["export-ssp", "quickstart", "-o", str(out), "--quiet",
                 "--fmu-dir", str(fmus["PMLMPlant"].parent)]) == 0
    text = capsys.readouterr().out
    assert "valid against fmpy's SSP 1.0 schemas" in text
    assert text.splitlines()[-1] == (
        "note: trajectory.kind written as ssv:Enumeration (SSP 1.0), which libcosim, ecos, "
        "fmpy.ssp do not read; for fmpy.ssp export with --for fmpy; libcosim, ecos cannot run "
        "quickstart (--for libcosim, --for ecos says why)")
    assert validate_ssp(out) == []
    sc = load_scenario(QUICKSTART)
    from fmpy.ssp.ssd import read_ssd

    ssd = read_ssd(str(out))  # fmpy's reader validates against the schema too
    comps = {c.name: c for c in ssd.system.elements}
    assert set(comps) == set(sc.fmus)
    assert {(c.startElement, c.startConnector, c.endElement, c.endConnector)
            for c in ssd.system.connections} == {
        (c.src, c.src_var, c.dst, c.dst_var) for c in sc.connections}
    pset, unsupported = crossrun.fmpy_parameter_set(out)
    got = {p.name: p.value for p in pset.parameters}
    want = {f"{i.name}.{k}": v for i in sc.fmus.values() for k, v in i.parameters.items()}
    assert set(got) == set(want) and not unsupported
    want["trajectory.kind"] = "smooth_step"  # an Enumeration by its item's name (SSP 1.0)
    for k, v in want.items():
        assert (float(got[k]) if not isinstance(v, (bool, str)) else got[k]) == v, k
    assert _kind_element(out) == '<ssv:Enumeration value="smooth_step" />'
    with zipfile.ZipFile(out) as zf:
        text = zf.read("SystemStructure.ssd").decode()
        assert {"resources/PMLMPlant.fmu", "resources/plant.ssv"} <= set(zf.namelist())
    assert re.search(r'<ssd:Connector name="y" kind="output">\s*<ssc:Real unit="m"', text)
    assert '<ssd:DefaultExperiment startTime="0.0" stopTime="1.0">' in text


def test_export_for_an_importer_writes_what_it_reads_or_refuses(fmus, tmp_path):
    """--for fmpy writes the Enumeration's value (ssv:Integer); --for libcosim / ecos
    refuse a scenario that sets an Enumeration (exit 2, one line, nothing written) and
    write one that keeps the FMU's start; --for fmpy refuses a String parameter."""
    fmu_dir = ("--fmu-dir", str(fmus["PMLMPlant"].parent))
    r = _pmlm("export-ssp", "quickstart", "--for", "fmpy", "-o", "q.ssp", *fmu_dir, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert _kind_element(tmp_path / "q.ssp") == '<ssv:Integer value="2" />'
    assert validate_ssp(tmp_path / "q.ssp") == []
    for tool, name in (("libcosim", "libcosim (libcosimpy 0.0.6)"),
                       ("ecos", "ecos (ecospy 0.7.2)")):
        r = _pmlm("export-ssp", "quickstart", "--for", tool, "-o", f"{tool}.ssp", *fmu_dir,
                  cwd=tmp_path)
        assert r.returncode == 2 and len(r.stderr.splitlines()) == 1, r.stderr
        assert r.stderr.startswith(f"pmlm: error: {QUICKSTART}: --for {tool}: {name} cannot "
                                   "set trajectory.kind = smooth_step (the FMU's start: sine)")
        assert "Traceback" not in r.stderr and not (tmp_path / f"{tool}.ssp").exists()
        r = _pmlm("export-ssp", "quickstart", "--for", tool, "--set", "trajectory.kind=sine",
                  "-o", f"{tool}.ssp", *fmu_dir, cwd=tmp_path)
        assert r.returncode == 0, r.stderr
        assert _kind_element(tmp_path / f"{tool}.ssp") == '<ssv:Integer value="1" />'
    r = _pmlm("export-ssp", "paper_exp_sine_constrained", "--for", "fmpy", *fmu_dir,
              cwd=tmp_path)
    assert r.returncode == 2 and "disturbance.start_times" in r.stderr, r.stderr
    assert list(tmp_path.glob("paper_exp*")) == []


_LIBCOSIM_RUN = """
import sys
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
log_output_level(CosimLogLevel.ERROR)
CosimExecution.from_ssp_file(sys.argv[1], step_size=100_000).step(10)
print("ran")
"""


def test_what_each_importer_does_with_an_enumeration(fmus, tmp_path):
    """The facts behind ssp.IMPORTERS, quickstart to 0.2 s: the SSP 1.0 export
    (ssv:Enumeration) aborts libcosim, is refused by ecos and makes fmpy.ssp raise; the
    ssv:Integer export runs in fmpy.ssp as our master does, and libcosim and ecos run the
    sine (the FMU's start) on it instead of the smooth step."""
    pytest.importorskip("libcosimpy")
    _need_ecos()
    from ecospy import EcosSimulation
    from fmpy.ssp.simulation import simulate_ssp

    sc = load_scenario(QUICKSTART).with_overrides(stop=0.2)
    sine = sc.with_overrides(sets=["trajectory.kind=sine"])
    std = export_ssp(sc, fmus, tmp_path / "std.ssp")
    as_int = tmp_path / "int.ssp"
    with zipfile.ZipFile(as_int, "w") as zf:  # every connector, kind as ssv:Integer
        for n, b in build_ssp(sc, fmus, enum_as_integer=True).items():
            zf.writestr(n, b)
    assert _kind_element(as_int) == '<ssv:Integer value="2" />'

    tmp = tmp_path / "tmp"  # the aborted libcosim leaves its unpacked copy there
    tmp.mkdir()
    r = subprocess.run([sys.executable, "-c", _LIBCOSIM_RUN, str(std)], capture_output=True,
                       text=True, timeout=300, env={**os.environ, "TMPDIR": str(tmp)})
    assert r.returncode != 0 and "ran" not in r.stdout and "Internal error" in r.stderr
    with pytest.raises(Exception, match="Unknown XML node in ssv:Parameter"):
        EcosSimulation(step_size=1e-4, ssp_path=str(std))
    pset, _ = crossrun.fmpy_parameter_set(std)
    with pytest.raises(ValueError, match="invalid literal for int"):
        simulate_ssp(str(std), stop_time=1e-3, step_size=1e-4, parameter_set=pset)

    ours, ours_sine = crossrun.run_ours(sc, fmus, "jacobi"), crossrun.run_ours(sine, fmus,
                                                                              "jacobi")
    fm = crossrun.run_fmpy_ssp(sc, export_ssp(sc, fmus, tmp_path / "f.ssp", importer="fmpy"))
    assert crossrun.compare(ours, fm)[0] <= 1e-9
    for name in ("libcosim", "ecos"):
        # the adapters refuse quickstart; run the integer export as a user would, on the sine
        got = crossrun.IMPORTER_RUNS[name](sine, as_int)
        assert crossrun.compare(ours_sine, got)[0] <= 1e-9, name
        assert crossrun.compare(ours, got)[0] > 1e-3, name
        assert crossrun.IMPORTER_RUNS[name](sc, as_int).cannot
        assert "export it with --for" in crossrun.IMPORTER_RUNS[name](sine, std).skipped


def test_validation_reports_a_broken_archive(fmus, tmp_path):
    members = build_ssp(load_scenario(QUICKSTART), fmus)
    members["SystemStructure.ssd"] = members["SystemStructure.ssd"].replace(
        b' kind="output"', b' kind="sideways"', 1)
    del members["resources/plant.ssv"]
    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(bad, "w") as zf:
        for k, v in members.items():
            zf.writestr(k, v)
    problems = validate_ssp(bad)
    assert any("sideways" in p for p in problems)
    assert any("resources/plant.ssv" in p and "not in the archive" in p for p in problems)


def _table(text: str) -> dict[str, float]:
    out = {}
    for line in text.splitlines():
        m = re.match(r"\s+(.+?) vs (.+?)\s+([-0-9.e+]+|-)\s+(\d+)$", line)
        if m:
            out[f"{m[1]} vs {m[2]}"] = float("nan") if m[3] == "-" else float(m[3])
    return out


@pytest.fixture(scope="module")
def quickstart_interop(fmus, tmp_path_factory):
    pytest.importorskip("libcosimpy")
    _need_ecos()
    import contextlib
    import io

    keep = tmp_path_factory.mktemp("interop")
    buf, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(err):
        rc = main(["interop", "quickstart", "--keep", str(keep), "--quiet",
                   "--fmu-dir", str(fmus["PMLMPlant"].parent)])
    return rc, buf.getvalue(), err.getvalue(), keep


def test_quickstart_fmpy_agrees_and_libcosim_and_ecos_say_why_they_cannot(quickstart_interop):
    """Same coupling (Jacobi), same step: within 1e-9 m at each of the 10000 points.
    libcosim and ecos cannot set an FMI 2.0 Enumeration, so not quickstart's
    kind = smooth_step: the table says so instead of comparing a sine, and exit 1."""
    rc, text, err, keep = quickstart_interop
    assert rc == 1, text
    assert "10000 communication points" in text
    t = _table(text)
    assert t["ours (jacobi) vs fmpy.ssp"] <= 1e-9
    for tool in ("libcosim (libcosimpy 0.0.6)", "ecos (ecospy 0.7.2)"):
        assert (f"not run: {tool} cannot set trajectory.kind = smooth_step "
                "(the FMU's start: sine)") in text
    assert "ours (jacobi) vs libcosim" in t and t["ours (jacobi) vs libcosim"] != 0.0
    assert err.strip() == ("pmlm: error: quickstart: libcosim, ecos cannot run it as our "
                           "master does (see 'not run' above)")
    # Gauss-Seidel (our default) lets the controller see y(t+h): a one-step coupling
    # difference of O(h * dy/dt), here ~2.7 um, and not a bug.
    assert 1e-7 < t["ours (jacobi) vs ours (gauss-seidel)"] < 1e-5
    assert {p.name for p in keep.iterdir()} == {"quickstart.ssp", "quickstart-fmpy.ssp"}


def test_libcosim_and_ecos_agree_with_our_jacobi_where_they_can_set_every_parameter(
        fmus, capsys):
    """quickstart with the trajectory's default kind (sine), which they need not set."""
    pytest.importorskip("libcosimpy")
    _need_ecos()
    rc = main(["interop", "quickstart", "--set", "trajectory.kind=sine", "--quiet",
               "--importers", "libcosim,ecos", "--fmu-dir", str(fmus["PMLMPlant"].parent)])
    text = capsys.readouterr().out
    t = _table(text)
    assert rc == 0, text
    assert t["ours (jacobi) vs libcosim"] <= 1e-9 and t["ours (jacobi) vs ecos"] <= 1e-9, text
    assert "fmpy.ssp" not in text


def test_fmpy_ssp_starts_connectors_at_zero(fmus, capsys):
    """fmpy.ssp starts every connector at 0: y_ref_dot(0) of the sine is not 0."""
    rc = main(["interop", "quickstart", "--set", "trajectory.kind=sine", "--quiet",
               "--stop", "0.05", "--importers", "fmpy",
               "--fmu-dir", str(fmus["PMLMPlant"].parent)])
    text = capsys.readouterr().out
    assert rc == 1 and _table(text)["ours (jacobi) vs fmpy.ssp"] > 1e-9, text


def test_libcosim_and_ecos_set_a_string_a_false_boolean_and_an_integer(fmus, tmp_path):
    """String, Boolean and Integer parameters reach libcosim and ecos: the unconstrained
    experiment (constrained = false) with its pushes moved to 0.1 and 0.3 s (start_times,
    a String) and the plant's RK4 (integrator = 0) gives our Jacobi y within 1e-9 m, not
    the y without pushes, with constraints or with RODAS3."""
    pytest.importorskip("libcosimpy")
    _need_ecos()
    sc = load_scenario(REPO / "scenarios" / "paper_exp_sine_unconstrained.toml").with_overrides(
        stop=0.5, sets=["disturbance.start_times=0.1, 0.3", "plant.integrator=0"])
    ours = crossrun.run_ours(sc, fmus, "jacobi")
    for other, by in (("disturbance.start_times=7, 9", 1e-6),
                      ("controller.constrained=true", 1e-6), ("plant.integrator=1", 1e-8)):
        assert crossrun.compare(ours, crossrun.run_ours(sc.with_overrides(sets=[other]), fmus,
                                                        "jacobi"))[0] > by, other
    for name in ("libcosim", "ecos"):
        got = crossrun.run_importer(sc, fmus, name, tmp_path)
        assert crossrun.compare(ours, got) == (pytest.approx(0.0, abs=1e-9), 5000), name


def test_a_late_start_runs_in_libcosim_and_ecos_refuses_it(fmus, tmp_path, capsys):
    """quickstart (sine) from 0.2 s to 0.5 s: libcosim starts its clock at the SSD's
    startTime and agrees; ecos starts at 0 whatever init() is given, so it is not run."""
    pytest.importorskip("libcosimpy")
    _need_ecos()
    text = QUICKSTART.read_text().replace("start = 0.0", "start = 0.2").replace(
        "stop = 1.0", "stop = 0.5").replace("[scenario]", '[scenario]\nname = "late"')
    (tmp_path / "late.toml").write_text(text)
    rc = main(["interop", str(tmp_path / "late.toml"), "--set", "trajectory.kind=sine",
               "--quiet", "--importers", "libcosim,ecos",
               "--fmu-dir", str(fmus["PMLMPlant"].parent)])
    out = capsys.readouterr().out
    assert rc == 1 and "0.2..0.5 s (3000 communication points)" in out, out
    assert _table(out)["ours (jacobi) vs libcosim"] <= 1e-9, out
    assert "ecos                   not run: ecos (ecospy 0.7.2) cannot start at 0.2 s" in out


def test_an_ecos_run_that_fails_says_why(fmus, tmp_path):
    """ecospy raises a bare Exception; the series says what ecos said and counts as cannot."""
    _need_ecos()
    sc = load_scenario(QUICKSTART).with_overrides(stop=0.01, sets=["trajectory.kind=sine"])
    members = build_ssp(sc, fmus, enum_as_integer=True)
    del members["resources/Trajectory.fmu"]
    broken = tmp_path / "broken.ssp"
    with zipfile.ZipFile(broken, "w") as zf:
        for n, b in members.items():
            zf.writestr(n, b)
    s = crossrun.run_ecos(sc, broken)
    assert s.y is None and s.cannot and s.skipped.startswith("failed to load: "), s.skipped
    assert "Trajectory.fmu" in s.skipped


def test_interop_names_an_unknown_importer(tmp_path):
    r = _pmlm("interop", "quickstart", "--importers", "libcosim,ecoss", cwd=tmp_path)
    assert r.returncode == 2 and r.stderr.splitlines()[-1] == (
        "pmlm interop: error: argument --importers: expected a comma-separated list of "
        "libcosim, ecos, fmpy, got 'libcosim,ecoss'"), r.stderr


def test_libcosim_loads_the_ssp_with_its_default_experiment(fmus, tmp_path):
    """Without a step argument libcosim takes the OSP FixedStepAlgorithm annotation."""
    pytest.importorskip("libcosimpy")
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    sine = load_scenario(QUICKSTART).with_overrides(sets=["trajectory.kind=sine"])
    ssp = export_ssp(sine, fmus, tmp_path / "q.ssp", importer="libcosim")
    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_ssp_file(str(ssp))
    names = sorted(s.name.decode() for s in ex.slave_infos())
    assert names == ["controller", "plant", "trajectory"]
    assert ex.step(3)
    assert ex.status().current_time == 300_000  # 3 steps of 1e-4 s, in ns


def test_fmpy_ssp_limits_are_real(fmus, tmp_path):
    """What fmpy.ssp cannot do, each shown (FMPY_SSP_LIMITS)."""
    from fmpy.ssp.simulation import add_path
    from fmpy.ssp.ssd import get_connections, read_ssd

    sc = load_scenario(QUICKSTART)
    full = export_ssp(sc, fmus, tmp_path / "full.ssp")
    ssd = read_ssd(str(full))
    add_path(ssd.system)
    wired = {(a.path, b.path) for a, b in get_connections(ssd.system)}
    assert ("controller.v", "plant.F_ext") in wired  # the unconnected input, miswired
    lean = tmp_path / "lean.ssp"
    assert main(["export-ssp", "quickstart", "--connected-inputs-only", "-o", str(lean),
                 "--fmu-dir", str(fmus["PMLMPlant"].parent)]) == 0
    ssd = read_ssd(str(lean))
    add_path(ssd.system)
    assert {b.path for _, b in get_connections(ssd.system)} == {
        f"{c.dst}.{c.dst_var}" for c in sc.connections}

    dist = load_scenario(REPO / "scenarios" / "paper_exp_sine_constrained.toml")
    s = crossrun.run_fmpy_ssp(dist, export_ssp(dist, fmus, tmp_path / "d.ssp",
                                               unconnected_inputs=False))
    assert s.y is None and "disturbance.start_times" in s.skipped

    # zero initial connectors: with y0 = 0.05 the first step's v differs (0 vs v(0))
    sine = load_scenario(REPO / "scenarios" / "paper_sim_sine_constrained.toml").with_overrides(
        stop=0.01)
    ssp = export_ssp(sine, fmus, tmp_path / "s.ssp", importer="libcosim")
    ours = crossrun.run_ours(sine, fmus, "jacobi")
    lc = crossrun.run_libcosim(sine, ssp)
    fm = crossrun.run_fmpy_ssp(sine, export_ssp(sine, fmus, tmp_path / "s2.ssp",
                                                importer="fmpy"))
    assert crossrun.compare(ours, lc)[0] <= 1e-9
    assert crossrun.compare(ours, fm)[0] > 1e-9
