"""SSP export: schema-valid, loads in libcosim, and three masters agree (docs/interop.md)."""

from __future__ import annotations

import re
import zipfile
from pathlib import Path

import pytest

from pmlm_model.cli import main
from pmlm_model.cosim.scenario import load_scenario
from pmlm_model.interop import crossrun
from pmlm_model.interop.ssp import build_ssp, export_ssp, validate_ssp

REPO = Path(__file__).resolve().parent.parent

QUICKSTART = REPO / "scenarios" / "quickstart.toml"


def test_export_is_valid_and_complete(fmus, tmp_path, capsys):
    out = tmp_path / "quickstart.ssp"
    assert main(["export-ssp", "quickstart", "-o", str(out), "--quiet",
                 "--fmu-dir", str(fmus["PMLMPlant"].parent)]) == 0
    assert "valid against fmpy's SSP 1.0 schemas" in capsys.readouterr().out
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
    for k, v in want.items():
        assert (float(got[k]) if not isinstance(v, bool) else got[k]) == v, k
    with zipfile.ZipFile(out) as zf:
        text = zf.read("SystemStructure.ssd").decode()
        assert {"resources/PMLMPlant.fmu", "resources/plant.ssv"} <= set(zf.namelist())
    assert re.search(r'<ssd:Connector name="y" kind="output">\s*<ssc:Real unit="m"', text)
    assert '<ssd:DefaultExperiment startTime="0.0" stopTime="1.0">' in text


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
    import contextlib
    import io

    keep = tmp_path_factory.mktemp("interop")
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["interop", "quickstart", "--keep", str(keep), "--quiet",
                   "--fmu-dir", str(fmus["PMLMPlant"].parent)])
    return rc, buf.getvalue(), keep


def test_quickstart_fmpy_agrees_with_our_jacobi_and_libcosim_says_why_it_cannot(
        quickstart_interop):
    """Same coupling (Jacobi), same step: within 1e-9 m at each of the 10000 points.
    libcosim ignores FMI 2.0 Enumeration variables, so it cannot set quickstart's
    kind = smooth_step: the table says so instead of comparing a sine."""
    rc, text, keep = quickstart_interop
    assert rc == 0, text
    assert "10000 communication points" in text
    t = _table(text)
    assert t["ours (jacobi) vs fmpy.ssp"] <= 1e-9
    assert ("libcosim               not run: libcosim ignores FMI 2.0 Enumeration variables, "
            "so trajectory.kind = smooth_step would not be applied") in text
    # Gauss-Seidel (our default) lets the controller see y(t+h): a one-step coupling
    # difference of O(h * dy/dt), here ~2.7 um, and not a bug.
    assert 1e-7 < t["ours (jacobi) vs ours (gauss-seidel)"] < 1e-5
    assert (keep / "quickstart.ssp").exists()


def test_libcosim_agrees_with_our_jacobi_where_it_can_set_every_parameter(fmus, capsys):
    """quickstart with the trajectory's default kind (sine), which libcosim need not set."""
    pytest.importorskip("libcosimpy")
    rc = main(["interop", "quickstart", "--set", "trajectory.kind=sine", "--quiet",
               "--fmu-dir", str(fmus["PMLMPlant"].parent)])
    text = capsys.readouterr().out
    assert _table(text)["ours (jacobi) vs libcosim"] <= 1e-9, text
    # fmpy.ssp starts every connector at 0: y_ref_dot(0) of the sine is not 0
    assert rc == 1 and _table(text)["ours (jacobi) vs fmpy.ssp"] > 1e-9


def test_libcosim_loads_the_ssp_with_its_default_experiment(quickstart_interop):
    """Without a step argument libcosim takes the OSP FixedStepAlgorithm annotation."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_ssp_file(str(quickstart_interop[2] / "quickstart.ssp"))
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
    ssp = export_ssp(sine, fmus, tmp_path / "s.ssp")
    ours = crossrun.run_ours(sine, fmus, "jacobi")
    lc = crossrun.run_libcosim(sine, ssp)
    fm = crossrun.run_fmpy_ssp(sine, export_ssp(sine, fmus, tmp_path / "s2.ssp",
                                                unconnected_inputs=False))
    assert crossrun.compare(ours, lc)[0] <= 1e-9
    assert crossrun.compare(ours, fm)[0] > 1e-9
