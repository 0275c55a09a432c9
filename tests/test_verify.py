"""pmlm_model.verification.verify: passes on the cross-check tree, fails on a changed FMU."""

from __future__ import annotations

import re
import shutil
import zipfile
from xml.etree import ElementTree as ET

import pytest
from crosscheck_util import exported_tree

from pmlm_model.verification.crosscheck import model_dir
from pmlm_model.verification.verify import VerifyError, render, verify


@pytest.fixture(scope="module")
def tree(tmp_path_factory, fmus):
    return exported_tree(tmp_path_factory, fmus)


def _plant_with_mass(src, dest, mass: float):
    """A copy of the plant FMU whose default moving mass ``m`` is ``mass``, as a rebuild.

    The start value changes in modelDescription.xml and in the bundled variable table.
    The private modules' content stamp changes too, as a build from changed sources
    would change it: a host shares modules by name, so with the old stamp the patched
    module would not be loaded where the original FMU ran before.
    """
    with zipfile.ZipFile(src) as zf:
        members = [(i, zf.read(i.filename)) for i in zf.infolist()]
        slave = zf.read("resources/slavemodule.txt").decode()
    stamp = re.search(r"_([0-9a-f]{12})$", slave).group(1).encode()
    new_stamp = bytes(reversed(stamp)) if bytes(reversed(stamp)) != stamp else b"0" * 12
    out = []
    patched = 0
    for info, data in members:
        if info.filename == "modelDescription.xml":
            data, n = re.subn(rb'(<ScalarVariable name="m" [^>]*>\s*<Real [^>]*start=")1\.4"',
                              rb"\g<1>" + repr(mass).encode() + b'"', data)
            patched += n
        elif info.filename.startswith("resources/") and info.filename.endswith(".py"):
            data, n = re.subn(rb'Var\("m", REAL, PARAMETER, _P\.m,',
                              b'Var("m", REAL, PARAMETER, ' + repr(mass).encode() + b",", data)
            patched += n
        if info.filename.startswith("resources/"):
            data = data.replace(stamp, new_stamp)
            info.filename = info.filename.replace(stamp.decode(), new_stamp.decode())
        out.append((info, data))
    assert patched == 2, "the plant FMU's layout changed; update this test"
    with zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as zf:
        for info, data in out:
            zf.writestr(info, data)
    return dest


def test_exported_tree_passes(tree, tmp_path):
    root, dirs = tree
    junit = tmp_path / "junit.xml"
    report = verify(root, junit=junit)
    assert report.passed
    assert [m.model for m in report.models] == sorted(d.name for d in dirs)
    plant = next(m for m in report.models if m.model == "PMLMPlant")
    y = next(v for v in plant.variables if v.name == "y")
    assert 0.0 < y.max_abs_diff < y.band / 100  # RK4 against Radau, far inside the band
    text = render(report)
    assert "5/5 models passed" in text and "PASS PMLMPlant" in text
    suites = ET.parse(junit).getroot()
    assert suites.get("failures") == "0" and int(suites.get("tests")) == sum(
        len(m.variables) for m in report.models)


def test_changed_mass_fails_naming_the_variables(tree, tmp_path):
    d = model_dir(tree[0], "PMLMPlant")
    fmu = _plant_with_mass(d / "PMLMPlant.fmu", tmp_path / "PMLMPlant.fmu", 2.8)
    # an FMU from anywhere, with the expected outputs, inputs and options given explicitly
    junit = tmp_path / "junit.xml"
    report = verify(fmu, expected=d / "PMLMPlant_ref.csv", inputs=d / "PMLMPlant_in.csv",
                    opt=d / "PMLMPlant_ref.opt", junit=junit)
    assert not report.passed
    (m,) = report.models
    assert {"y", "m_actual"} <= set(m.failing)
    assert "outside the band" in m.message() and "y:" in m.message()
    assert "FAIL PMLMPlant" in render(report)
    failures = [c for c in ET.parse(junit).getroot().iter("testcase")
                if c.find("failure") is not None]
    assert {"y", "m_actual"} <= {c.get("name") for c in failures}


def test_model_directory_with_a_rebuilt_fmu(tree, tmp_path):
    """A copy of a model directory whose FMU was replaced is verified on its own."""
    src = model_dir(tree[0], "PMLMPlant")
    d = tmp_path / "PMLMPlant"
    shutil.copytree(src, d)
    _plant_with_mass(src / "PMLMPlant.fmu", d / "PMLMPlant.fmu", 2.8)
    report = verify(d)
    assert [m.model for m in report.models] == ["PMLMPlant"] and not report.passed


def test_nothing_to_verify(tmp_path):
    with pytest.raises(VerifyError, match="no model directory"):
        verify(tmp_path)
    (tmp_path / "a.fmu").write_bytes(b"")
    with pytest.raises(VerifyError, match="no expected outputs"):
        verify(tmp_path / "a.fmu")


def _cli(argv):
    """Run a command module of the ``pmlm`` CLI as ``pmlm`` would."""
    import argparse

    from pmlm_model.cli import crosscheck, verify

    parser = argparse.ArgumentParser(prog="pmlm")
    sub = parser.add_subparsers(dest="command", required=True)
    verify.register(sub)
    crosscheck.register(sub)
    args = parser.parse_args(argv)
    return args.func(args)


def test_cli_verify_exit_codes(tree, tmp_path, capsys):
    root, _ = tree
    assert _cli(["verify", str(root), "--junit", str(tmp_path / "j.xml")]) == 0
    assert "5/5 models passed" in capsys.readouterr().out
    d = model_dir(root, "PMLMPlant")
    fmu = _plant_with_mass(d / "PMLMPlant.fmu", tmp_path / "PMLMPlant.fmu", 2.8)
    assert _cli(["verify", str(fmu), "--expected", str(d / "PMLMPlant_ref.csv"),
                 "--in", str(d / "PMLMPlant_in.csv"), "--opt", str(d / "PMLMPlant_ref.opt")]) == 1
    assert "FAIL PMLMPlant" in capsys.readouterr().out
    assert _cli(["verify", str(tmp_path / "missing")]) == 2


def test_cli_export_refuses_an_unknown_scenario(fmus, tmp_path, capsys):
    argv = ["export-crosscheck", str(tmp_path / "xc"), "--scenario", "no_such_scenario",
            "--fmu-dir", str(fmus["PMLMPlant"].parent)]
    assert _cli(argv) == 2
    assert "no_such_scenario" in capsys.readouterr().err
    assert not (tmp_path / "xc").exists()
