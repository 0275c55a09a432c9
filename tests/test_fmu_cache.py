"""The per-user FMU cache (corrupt, stale or changed-since-built files rebuilt, FMI 2.0
and 3.0; concurrent builds) and the documentation/ folder each FMU carries (what it
needs, its variables), with the Python versions externalDependencies.txt claims run
through a C host."""

from __future__ import annotations

import glob
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from html.parser import HTMLParser
from pathlib import Path

import pytest
from fmpy import read_model_description

from pmlm_model.fmus import builder as build
from pmlm_model.fmus import docs as fmu_docs
from pmlm_model.interfaces import INTERFACES

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture()
def cache(tmp_path, monkeypatch) -> Path:
    monkeypatch.setenv("PMLM_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache"


def _flip_member_byte(path: Path, member: str) -> None:
    """Corrupt one byte of a member's compressed data (the zip structure stays valid)."""
    with zipfile.ZipFile(path) as zf:
        info = zf.getinfo(member)
    data = bytearray(path.read_bytes())
    header = info.header_offset + 30 + len(info.filename.encode()) + len(info.extra)
    data[header + info.compress_size // 2] ^= 0xFF
    path.write_bytes(bytes(data))


def test_corrupt_and_stale_cached_fmus_are_rebuilt(fmus, cache, capsys) -> None:
    got = build.ensure_fmus()
    assert got["PMLMPlant"].parent == cache / "fmus" / build.source_stamp()[:16]
    assert "rebuilding" not in capsys.readouterr().err
    for n, p in got.items():
        assert p.read_bytes() == fmus[n].read_bytes(), n
    got["PMLMPlant"].write_bytes(got["PMLMPlant"].read_bytes()[:5000])  # truncated
    _flip_member_byte(got["Trajectory"], "modelDescription.xml")
    _flip_member_byte(got["Disturbance"], "binaries/linux64/Disturbance.so")
    got["RobustBoundedController"].write_bytes(fmus["Trajectory"].read_bytes())  # other GUID
    again = build.ensure_fmus()
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 4, err
    for n in build.FMU_NAMES:
        assert again[n].read_bytes() == fmus[n].read_bytes(), n
        assert sum(f"{n}.fmu" in line for line in err) == 1
    assert any("Trajectory" in e and "corrupt" in e for e in err)
    assert any("Disturbance" in e and "corrupt" in e for e in err)
    assert any("RobustBoundedController" in e and "stale" in e for e in err)
    build.ensure_fmus()
    assert capsys.readouterr().err == ""


def _rezip(path: Path, member: str, extra: bytes) -> None:
    """Rewrite ``path`` with ``extra`` appended to ``member``: valid CRCs, the same GUID."""
    with zipfile.ZipFile(path) as zf:
        members = [(i, zf.read(i)) for i in zf.infolist()]
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for info, data in members:
            zf.writestr(info, data + extra if info.filename == member else data)


def test_an_fmu_changed_since_its_build_or_without_a_digest_is_rebuilt(fmus, cache,
                                                                        capsys) -> None:
    got = build.ensure_fmus()
    digests = cache / "sha256" / got["PMLMPlant"].parent.relative_to(cache)
    assert sorted(os.listdir(digests)) == sorted(f"{n}.fmu" for n in build.FMU_NAMES)
    _rezip(got["PMLMPlant"], "resources/slavemodule.txt", b"\n")
    (digests / "Trajectory.fmu").unlink()  # e.g. an older pmlm-model's cache
    got["Disturbance"].chmod(0o666)
    assert build.ensure_fmus() == got
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 3, err
    for n, says in (("PMLMPlant", "modified since it was built"),
                    ("Trajectory", "no SHA-256 recorded at build"),
                    ("Disturbance", "writable by others (mode 0666)")):
        assert any(f"{n}.fmu" in e and says in e for e in err), (n, err)
    for n in build.FMU_NAMES:
        assert got[n].read_bytes() == fmus[n].read_bytes(), n
    build.ensure_fmus()
    assert capsys.readouterr().err == ""


def test_an_fmi3_fmu_changed_since_its_build_is_rebuilt(cache) -> None:
    pytest.importorskip("pythonfmu3")
    got = build.ensure_fmus(fmi="3.0")
    fresh = {n: p.read_bytes() for n, p in got.items()}
    with zipfile.ZipFile(got["Trajectory"]) as zf:
        member = next(n for n in zf.namelist() if n.startswith("resources/") and n.endswith(".py"))
    _rezip(got["Trajectory"], member, b"\n")
    assert build.ensure_fmus(fmi="3.0") == got
    assert {n: p.read_bytes() for n, p in got.items()} == fresh


def test_two_processes_building_the_cache_at_once(fmus, cache) -> None:
    env = {**os.environ, "PMLM_CACHE_DIR": str(cache)}
    code = "from pmlm_model.fmus.builder import build_fmus; build_fmus()"
    procs = [subprocess.Popen([sys.executable, "-c", code], env=env, cwd=ROOT,
                              stderr=subprocess.PIPE, text=True) for _ in range(2)]
    for p in procs:
        _, err = p.communicate(timeout=300)
        assert p.returncode == 0, err
    folder = cache / "fmus" / build.source_stamp()[:16]
    assert sorted(os.listdir(folder)) == sorted(f"{n}.fmu" for n in build.FMU_NAMES)
    for n in build.FMU_NAMES:
        assert (folder / f"{n}.fmu").read_bytes() == fmus[n].read_bytes(), n


def test_nothing_is_written_to_the_current_directory(cache, tmp_path, monkeypatch) -> None:
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    paths = build.ensure_fmus()
    assert all(p.is_relative_to(cache) for p in paths.values())
    assert list(work.iterdir()) == []


# -- documentation/ ------------------------------------------------------------------


class _Table(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.rows: list[list[str]] = []
        self._cell: list[str] | None = None

    def handle_starttag(self, tag, attrs) -> None:
        if tag == "tr":
            self.rows.append([])
        elif tag in ("td", "th"):
            self._cell = []

    def handle_endtag(self, tag) -> None:
        if tag in ("td", "th") and self._cell is not None:
            self.rows[-1].append("".join(self._cell))
            self._cell = None

    def handle_data(self, data) -> None:
        if self._cell is not None:
            self._cell.append(data)


@pytest.mark.parametrize("name", build.FMU_NAMES)
def test_each_fmu_documents_its_needs_and_variables(fmus, name) -> None:
    with zipfile.ZipFile(fmus[name]) as zf:
        deps = zf.read("documentation/externalDependencies.txt").decode()
        page = zf.read("documentation/index.html").decode()
        md_xml = zf.read("modelDescription.xml").decode()
    assert 'needsExecutionTool="true"' in md_xml
    for text in (f"version {fmu_docs.MIN_PYTHON} or newer", "standard library",
                 "LD_PRELOAD=/path/to/libpython3.X.so", "python3.dll", "python3X.dll", "PATH",
                 *fmu_docs.TESTED_PYTHONS):
        assert text in deps, text
    md = read_model_description(str(fmus[name]))
    assert md.guid in page
    parser = _Table()
    parser.feed(page)
    header, *rows = parser.rows
    assert header[:2] == ["value reference", "name"]
    by_name = {v.name: v for v in md.modelVariables}
    table = INTERFACES[name].VARIABLES
    assert [r[1] for r in rows] == [v.name for v in table]
    for r, v in zip(rows, table):
        sv = by_name[v.name]
        assert int(r[0]) == sv.valueReference
        assert (r[2], r[3], r[4]) == (sv.causality, sv.type, sv.unit or "")
        assert r[8] == sv.description


def test_documentation_is_reproducible(fmus, tmp_path) -> None:
    again = build.build_fmus(["Trajectory"], dest=tmp_path)[0]
    assert again.read_bytes() == fmus["Trajectory"].read_bytes()


# -- the Python versions externalDependencies.txt names ------------------------------


def _libpython(version: str) -> Path | None:
    """A shared libpython of CPython ``version`` on this machine, or None."""
    if f"{sys.version_info[0]}.{sys.version_info[1]}" == version and sysconfig.get_config_var(
            "Py_ENABLE_SHARED"):
        p = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("INSTSONAME")
        if p.exists():
            return p
    pyenv = os.environ.get("PYENV_ROOT", os.path.expanduser("~/.pyenv"))
    for pattern in (f"{pyenv}/versions/{version}.*/lib/libpython{version}.so.1.0",
                    f"/usr/lib/*/libpython{version}.so.1.0",
                    f"/usr/local/lib/libpython{version}.so.1.0"):
        found = sorted(glob.glob(pattern))
        if found:
            return Path(found[-1])
    return None


@pytest.fixture(scope="module")
def c_host(fmus, tmp_path_factory) -> list[str]:
    if shutil.which("gcc") is None or not sys.platform.startswith("linux"):
        pytest.skip("needs gcc on Linux")
    import fmpy

    d = tmp_path_factory.mktemp("host")
    exe = d / "pmlm_host"
    subprocess.run(["gcc", "-std=c99", f"-I{Path(fmpy.__file__).parent / 'c-code'}",
                    str(ROOT / "pmlm_model" / "interop" / "c" / "pmlm_host.c"), "-ldl", "-lm",
                    "-o", str(exe)], check=True, timeout=120)
    with zipfile.ZipFile(fmus["PMLMPlant"]) as zf:
        zf.extractall(d / "PMLMPlant")
    md = read_model_description(str(fmus["PMLMPlant"]))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    return [str(exe), str(d / "PMLMPlant"), "PMLMPlant", md.guid, "uri", "200", "1e-3",
            str(vr["v"]), str(vr["y"]), "10", "5"]


def _run_host(host: list[str], lib: Path) -> str:
    """The C host with an empty environment but PMLM_LIBPYTHON naming the Python to use."""
    r = subprocess.run(host, env={"PMLM_LIBPYTHON": str(lib)}, capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    return r.stdout


@pytest.mark.parametrize("version", fmu_docs.TESTED_PYTHONS)
def test_the_tested_pythons_run_the_plant_bit_for_bit(c_host, version) -> None:
    lib, mine = _libpython(version), _libpython(f"{sys.version_info[0]}.{sys.version_info[1]}")
    if lib is None or mine is None:
        pytest.skip(f"no shared libpython{version} (or of this Python) on this machine")
    out = _run_host(c_host, lib)
    assert len(out.splitlines()) == 201 and re.search(r"[1-9]", out.splitlines()[-1].split()[2])
    assert out == _run_host(c_host, mine)
