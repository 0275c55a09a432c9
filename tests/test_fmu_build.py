"""The FMUs: validation, the interface contract, the interface tables, reproducibility, docs."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from pmlm_model import interfaces
from pmlm_model.fmus import builder as build

DOCS = Path(__file__).resolve().parent.parent / "docs" / "fmus.md"

# The contract (names are part of it): name -> (causality, unit); None: no unit.
CONTRACT = {
    "PMLMPlant": {
        "v": ("input", "V"), "F_ext": ("input", "N"),
        "y": ("output", "m"), "y_dot": ("output", "m/s"), "y_ddot": ("output", "m/s2"),
        "F_fric": ("output", "N"), "F_ripple": ("output", "N"), "m_actual": ("output", "kg"),
        **{k: ("parameter", u) for k, u in {
            "m": "kg", "dm_amp": "kg", "dm_freq": "rad/s", "R": "Ohm", "kf": "N/A",
            "ke": "V.s/m", "fv": "N.s/m", "fs": "N", "fc": "N", "vs": "m/s", "A1": "N",
            "A2": "N", "A3": "N", "w": "rad/m", "v_eps": "m/s", "y0": "m", "y_dot0": "m/s",
            "h_int": "s", "integrator": None, "tolerance": "1"}.items()},
    },
    "RobustBoundedController": {
        **{k: ("input", u) for k, u in {
            "y": "m", "y_dot": "m/s", "y_ref": "m", "y_ref_dot": "m/s",
            "y_ref_ddot": "m/s2"}.items()},
        "v": ("output", "V"), "e": ("output", "m"), "x": ("output", "1"),
        "x_ref": ("output", "1"), "rho": ("output", "V"), "h_stable": ("output", "s"),
        **{k: ("parameter", u) for k, u in {
            "constrained": None, "y_min": "m", "y_max": "m", "Kp": None, "Kv": None,
            "S": "1/s", "gamma": None, "m_n": "kg", "R_n": "Ohm", "kf_n": "N/A",
            "ke_n": "V.s/m", "fv_n": "N.s/m", "fs_n": "N", "fc_n": "N", "vs_n": "m/s",
            "A1_n": "N", "A2_n": "N", "A3_n": "N", "w_n": "rad/m", "v_eps_n": "m/s",
            "dM_max": "kg", "F_max": "N", "v_max": "V"}.items()},
    },
    "Trajectory": {
        "y_ref": ("output", "m"), "y_ref_dot": ("output", "m/s"),
        "y_ref_ddot": ("output", "m/s2"), "kind": ("parameter", None),
        "amplitude": ("parameter", "m"), "omega": ("parameter", "rad/s"),
        "offset": ("parameter", "m"), "t0": ("parameter", "s"),
        "rise_time": ("parameter", "s"),
    },
    "Disturbance": {
        "F_ext": ("output", "N"), "start_times": ("parameter", None),
        "width": ("parameter", "s"), "amplitude": ("parameter", "N"),
        "alternate": ("parameter", None), "shape": ("parameter", None),
    },
}
TYPES = {"constrained": "Boolean", "kind": "Enumeration", "shape": "Enumeration",
         "integrator": "Integer",
         "alternate": "Boolean", "start_times": "String"}


@pytest.mark.parametrize("name", build.FMU_NAMES)
def test_fmpy_validation_has_zero_problems(fmus, name):
    assert validate_fmu(str(fmus[name])) == []


@pytest.mark.parametrize("name", build.FMU_NAMES)
def test_interface_contract(fmus, name):
    md = read_model_description(str(fmus[name]))
    got = {v.name: v for v in md.modelVariables}
    assert set(got) == set(CONTRACT[name])
    for vname, (causality, unit) in CONTRACT[name].items():
        v = got[vname]
        assert v.causality == causality, vname
        assert v.unit == unit, vname
        assert v.type == TYPES.get(vname, "Real"), vname
        assert v.description, vname
    assert md.coSimulation.canGetAndSetFMUstate
    assert md.coSimulation.canSerializeFMUstate
    assert md.defaultExperiment is not None
    assert md.generationDateAndTime is None
    outputs = {u.variable.name for u in md.outputs}
    assert outputs == {n for n, (c, _) in CONTRACT[name].items() if c == "output"}
    assert {u.variable.name for u in md.initialUnknowns} == outputs


def test_direct_feedthrough_declared(fmus):
    md = read_model_description(str(fmus["PMLMPlant"]))
    deps = {u.variable.name: {d.name for d in u.dependencies} for u in md.outputs}
    assert deps["y_ddot"] == {"v", "F_ext"}
    assert deps["y"] == set()
    md = read_model_description(str(fmus["RobustBoundedController"]))
    deps = {u.variable.name: {d.name for d in u.dependencies} for u in md.outputs}
    assert deps["v"] == {"y", "y_dot", "y_ref", "y_ref_dot", "y_ref_ddot"}


def test_core_is_bundled_under_private_names(fmus):
    stamp = build.source_stamp()[:12]
    with zipfile.ZipFile(fmus["PMLMPlant"]) as zf:
        names = zf.namelist()
        module = zf.read("resources/slavemodule.txt").decode()
        slave = zf.read(f"resources/_pmlm_fmu_plant_{stamp}.py").decode()
        iface = zf.read(f"resources/_pmlm_interfaces_{stamp}/plant.py").decode()
    assert module == f"_pmlm_pmlmplant_cs_{stamp}"
    assert f"resources/_pmlm_core_{stamp}/plant.py" in names
    assert not any(n.startswith("resources/pmlm_model") for n in names)
    assert "import pmlm_model" not in slave and "from pmlm_model" not in slave
    assert "from pythonfmu" not in slave
    assert f"from _pmlm_interfaces_{stamp} import plant" in slave
    assert f"from _pmlm_core_{stamp} import PlantParams" in iface and "from .." not in iface


def test_build_is_byte_reproducible(fmus, tmp_path):
    again = build.build_fmus(dest=tmp_path)
    for path in again:
        assert path.read_bytes() == fmus[path.stem].read_bytes(), path.name


def _file_ids(folder: Path) -> dict[str, tuple[int, int]]:
    return {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in folder.iterdir()}


def _with_guid(fmu: Path, guid: str) -> bytes:
    """A copy of ``fmu`` whose modelDescription carries another GUID (a stale build)."""
    import io

    out = io.BytesIO()
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(out, "w") as zout:
        for info in zin.infolist():
            data = zin.read(info)
            if info.filename == "modelDescription.xml":
                old = read_model_description(str(fmu)).guid
                data = data.replace(old.encode(), guid.encode())
            zout.writestr(info, data)
    return out.getvalue()


def test_ensure_fmus_builds_only_when_needed(fmus, tmp_path):
    for path in fmus.values():
        (tmp_path / path.name).write_bytes(path.read_bytes())
    before = _file_ids(tmp_path)
    got = build.ensure_fmus(tmp_path)
    # up to date: no file was rewritten (os.replace of a rebuild gives a new inode)
    assert _file_ids(tmp_path) == before
    assert {p.name for p in got.values()} == set(before)
    (tmp_path / "Trajectory.fmu").unlink()
    (tmp_path / "Disturbance.fmu").write_bytes(b"not a zip")
    stale = _with_guid(fmus["RobustBoundedController"], "{00000000-0000-0000-0000-000000000000}")
    (tmp_path / "RobustBoundedController.fmu").write_bytes(stale)
    # a file in a user's folder that is not recognisably ours is never rebuilt over
    with pytest.raises(build.ForeignFmuError, match="Disturbance.fmu is not an FMU built"):
        build.ensure_fmus(tmp_path)
    assert (tmp_path / "Disturbance.fmu").read_bytes() == b"not a zip"
    assert not (tmp_path / "Trajectory.fmu").exists()
    (tmp_path / "Disturbance.fmu").unlink()
    before = _file_ids(tmp_path)
    got = build.ensure_fmus(tmp_path)
    for n in ("Trajectory", "Disturbance", "RobustBoundedController"):
        assert got[n].read_bytes() == fmus[n].read_bytes(), n
    after = _file_ids(tmp_path)
    assert after["PMLMPlant.fmu"] == before["PMLMPlant.fmu"]
    assert after["RobustBoundedController.fmu"] != before["RobustBoundedController.fmu"]


def test_unknown_name_is_rejected(tmp_path):
    with pytest.raises(ValueError, match="unknown FMU"):
        build.build_fmus(["NoSuchFMU"], dest=tmp_path)


def test_units_are_defined(fmus):
    for path in fmus.values():
        with zipfile.ZipFile(path) as zf:
            root = ET.fromstring(zf.read("modelDescription.xml"))
        defined = {u.get("name") for u in root.iter("Unit")}
        used = {e.get("unit") for e in root.iter("Real") if e.get("unit")}
        assert used <= defined


def _xml_start(v) -> str | None:
    if v.start is None:
        return None
    if v.type == "Real":
        return f"{v.start:.16g}"
    return str(v.start).lower() if v.type == "Boolean" else str(v.start)


@pytest.mark.parametrize("name", build.FMU_NAMES)
def test_model_description_is_the_interface_table(fmus, name):
    """Every attribute of every variable, and the value-reference order, from one table."""
    md = read_model_description(str(fmus[name]))
    iface = interfaces.INTERFACES[name]
    assert md.modelName == name == md.coSimulation.modelIdentifier
    assert md.description == iface.DESCRIPTION
    de = md.defaultExperiment
    assert (float(de.startTime), float(de.stopTime), float(de.stepSize)) == \
        iface.DEFAULT_EXPERIMENT
    assert [v.name for v in md.modelVariables] == [v.name for v in iface.VARIABLES]
    for vr, (sv, v) in enumerate(zip(md.modelVariables, iface.VARIABLES)):
        assert sv.valueReference == vr
        fmi_type = v.type if v.enumeration is None else "Enumeration"
        assert (sv.type, sv.causality, sv.unit, sv.description) == \
            (fmi_type, v.causality, v.unit, v.description), v.name
        if v.enumeration is not None:  # named items, value = index, in TypeDefinitions
            assert sv.declaredType.name == v.enumeration[0]
            assert [(i.name, int(i.value)) for i in sv.declaredType.items] == [
                (n, k) for k, (n, _) in enumerate(v.enumeration[1])]
        assert sv.start == _xml_start(v), v.name
        assert sv.min == (None if v.min is None else str(v.min) if v.type != "Real"
                          else f"{v.min:.16g}"), v.name
    for u in md.outputs:
        v = next(x for x in iface.VARIABLES if x.name == u.variable.name)
        assert {d.name for d in u.dependencies} == set(v.depends)
    units = {u.name: u.baseUnit for u in md.unitDefinitions}
    for uname, bu in units.items():
        exps = {k: getattr(bu, k) for k in interfaces.BASE_UNITS if getattr(bu, k)}
        assert exps == interfaces.UNIT_DEFINITIONS[uname], uname


def test_catalog_and_reference_units_derive_from_the_tables():
    from pmlm_model.analysis import monolithic
    from pmlm_model.cosim.scenario import fmu_types

    for name, ft in fmu_types.FMU_TYPES.items():
        table = interfaces.variables(name)
        assert ft.outputs == tuple(v.name for v in table if v.causality == "output")
        assert ft.inputs == tuple(v.name for v in table if v.causality == "input")
        assert list(ft.parameters) == [v.name for v in table if v.causality == "parameter"]
    assert fmu_types.UNITS == monolithic.UNITS
    assert fmu_types.UNITS["rho"] == "V" and fmu_types.UNITS["x"] == "1"


def test_docs_tables_match_the_interfaces():
    assert build.generated_docs_section(DOCS) == build.docs_markdown(), (
        "docs/fmus.md is out of date: run `python build_fmus.py --docs`"
    )



# -- the standard and the interface as data ----------------------------------------------


def _pmlm(*args: str, env_dir: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PMLM_CACHE_DIR": str(env_dir)}
    return subprocess.run([sys.executable, "-m", "pmlm_model.cli", *args], capture_output=True,
                          text=True, env=env, timeout=300)


def test_pmlm_build_interface_me_writes_model_exchange_fmus(tmp_path):
    p = _pmlm("build", "Trajectory", "--interface", "me", "--dest", str(tmp_path / "me"),
              env_dir=tmp_path / "cache")
    assert p.returncode == 0, p.stderr
    path = Path(p.stdout.strip())
    assert path == tmp_path / "me" / "Trajectory.fmu"
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    assert md.fmiVersion == "2.0" and md.modelExchange is not None and md.coSimulation is None
    # the native linux64 binary only: pythonfmu's win64 DLL is co-simulation only
    with zipfile.ZipFile(path) as zf:
        binaries = [n for n in zf.namelist() if n.startswith("binaries/")]
        deps = zf.read("documentation/externalDependencies.txt").decode()
    assert binaries == ["binaries/linux64/Trajectory.so"]
    assert "No win64 binary" in deps and "Loading it on Windows" not in deps
    # its own GUID: not the co-simulation FMU's
    cs = build.build_fmus(["Trajectory"], dest=tmp_path / "cs")[0]
    assert read_model_description(str(cs)).guid != md.guid


@pytest.mark.parametrize("args,words", [
    (["--interface", "me", "--no-execution-tool"], ["--no-execution-tool",
                                                    "--fmi 2 --interface cs only"]),
    (["--interface", "mx"], ["--interface", "'cs'", "'me'"]),
    (["--fmi", "4"], ["--fmi", "'2'", "'3'"]),
])
def test_pmlm_build_refuses_a_variant_it_has_not(tmp_path, args, words):
    p = _pmlm("build", *args, "--dest", str(tmp_path / "out"), env_dir=tmp_path / "cache")
    assert p.returncode == 2
    assert "Traceback" not in p.stderr
    line = p.stderr.strip().splitlines()[-1]  # (argparse's usage lines before it)
    for w in words:
        assert w in line, (w, p.stderr)
    assert not (tmp_path / "out").exists()


def test_build_fmus_names_an_unknown_standard_or_interface(tmp_path):
    with pytest.raises(ValueError, match=r"unknown FMI version '4.0'; known: 2.0, 3.0"):
        build.build_fmus(dest=tmp_path, fmi="4.0")
    with pytest.raises(ValueError, match=r"unknown FMI interface 'sc'; known: cs, me"):
        build.ensure_fmus(tmp_path, interface="sc")


def test_each_variant_has_its_own_cache_folder_and_guids(tmp_path, monkeypatch):
    monkeypatch.setenv("PMLM_CACHE_DIR", str(tmp_path))
    cs, me = build.default_dest(), build.default_dest("2.0", "me")
    assert me == cs / "fmi2" / "me"
    digest = build.source_stamp()
    guids = {build.fmu_guid(digest, "PMLMPlant", "2.0", i) for i in build.INTERFACE_TYPES}
    assert len(guids) == 2
    first = build.ensure_fmus(interface="me")
    assert first["PMLMPlant"].parent == me
    stamp = {n: p.stat().st_mtime_ns for n, p in first.items()}
    assert {n: p.stat().st_mtime_ns for n, p in build.ensure_fmus(interface="me").items()} \
        == stamp  # up to date: nothing rebuilt
    assert not (cs / "PMLMPlant.fmu").exists()  # the co-simulation FMUs are not touched


@pytest.mark.parametrize("interface", build.INTERFACE_TYPES)
def test_slave_module_is_the_model_over_the_adapter(interface):
    """Two lines and the class pythonfmu's binary looks for (``class X(Fmi2Slave):``)."""
    text = build.slave_module_text("PMLMPlant", "2.0", interface, "0123456789ab")
    assert re.search(r"^class (\w+)\(\s*Fmi2Slave\s*\)\s*:", text, re.M).group(1) == "PMLMPlant"
    assert f'Fmi2Slave = slave_base(Plant, "{interface}")' in text
    assert "from _pmlm_fmu_plant_0123456789ab import Plant" in text


def test_an_fmu_of_another_variant_is_never_rebuilt_over(tmp_path):
    """``pmlm run --fmu-dir DIR`` (ensure_fmus, FMI 2.0 co-simulation) on a folder of
    Model Exchange FMUs: exit 2 naming the file and what it is; the FMUs are untouched."""
    me = build.build_fmus(dest=tmp_path / "me", interface="me")
    before = {p: p.read_bytes() for p in me}
    with pytest.raises(build.ForeignFmuError, match="is an FMI 2.0 ModelExchange FMU, not "
                       "the FMI 2.0 CoSimulation one asked for"):
        build.ensure_fmus(tmp_path / "me")
    p = _pmlm("run", "quickstart", "--fmu-dir", str(tmp_path / "me"), "--no-plots", "--out",
              str(tmp_path / "out"), env_dir=tmp_path / "cache")
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert "--fmu-dir" in p.stderr and "PMLMPlant.fmu is an FMI 2.0 ModelExchange FMU" in \
        p.stderr, p.stderr
    assert {q: q.read_bytes() for q in me} == before
    assert build.ensure_fmus(tmp_path / "me", interface="me").keys() == set(build.FMU_NAMES)


def test_fmi3_without_pythonfmu3_says_what_to_install(tmp_path, monkeypatch, capsys):
    from pmlm_model.cli import main

    monkeypatch.setitem(sys.modules, "pythonfmu3", None)  # as if it were not installed
    assert main(["build", "--fmi", "3", "--dest", str(tmp_path / "out")]) == 1
    err = capsys.readouterr().err
    assert "FMI 3.0 FMUs need pythonfmu3 (pip install 'pmlm-model[fmi3]')" in err, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
