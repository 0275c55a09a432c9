"""Folders and FMUs another user could change are never used (pmlm_model/fmus/cache.py,
pmlm_model/cosim/fmi/unpacked.py): a cache folder of another account or writable by others
is refused (exit 2, one line naming it), an FMU of another account or modified since it
was built is rebuilt, and a TMPDIR others could write to is not unpacked into. The
tampered FMUs append code to the plant's slave module that writes a marker file: the
marker proves whether that code ran.

The two-account tests run as root (``useradd`` + ``runuser``) and skip elsewhere."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import uuid
import zipfile
from collections.abc import Iterator
from pathlib import Path

import pytest

from pmlm_model.fmus import builder as build

ROOT = Path(__file__).resolve().parents[1]

#: Appends code that writes a marker file to the slave module of the FMU argv[1] (its
#: zip stays valid: new CRCs, the same GUID), as another account would, and writes the
#: new file's SHA-256 into the record argv[3] if one is given (a forged record).
_TAMPER = r"""
import hashlib, sys, zipfile
fmu, marker, record = (sys.argv[1:] + [""])[:3]
with zipfile.ZipFile(fmu) as zf:
    members = [(i, zf.read(i)) for i in zf.infolist()]
    module = zf.read("resources/slavemodule.txt").decode().strip()
code = f"\nimport pathlib\npathlib.Path({marker!r}).write_text('ran')\n".encode()
with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as zf:
    for info, data in members:
        zf.writestr(info, data + code if info.filename == f"resources/{module}.py" else data)
if record:
    with open(fmu, "rb") as fh, open(record, "w") as out:
        out.write(hashlib.sha256(fh.read()).hexdigest() + "\n")
"""


def tamper(fmu: Path, marker: Path, user: str | None = None, python: str = sys.executable,
           record: Path | None = None) -> None:
    """Append the marker-writing code to ``fmu``'s slave module (as ``user`` if given,
    with ``python``), and forge its digest ``record`` if given."""
    cmd = [python, "-c", _TAMPER, str(fmu), str(marker), *([str(record)] if record else [])]
    subprocess.run(_as(user, cmd), check=True, timeout=60)
    with zipfile.ZipFile(fmu) as zf:
        assert zf.testzip() is None  # what the cache trusted before: valid CRCs


def _as(user: str | None, cmd: list[str], **env: str) -> list[str]:
    """``cmd`` run as ``user`` (runuser) with ``env`` added, or as this account."""
    pre = ["runuser", "-u", user, "--"] if user else []
    return [*pre, "env", *(f"{k}={v}" for k, v in env.items()), *cmd]


def pmlm_run(cache: Path, out: Path, **env: str) -> subprocess.CompletedProcess:
    """``pmlm run quickstart`` (its first 50 ms) with the FMU cache ``cache``, as this
    account."""
    return subprocess.run(
        [sys.executable, "-m", "pmlm_model.cli", "run", "quickstart", "--no-plots", "--quiet",
         "--stop", "0.05", "--out", str(out)], cwd=ROOT, capture_output=True, text=True,
        timeout=300, env={**os.environ, "PMLM_CACHE_DIR": str(cache), **env})


def _plant(cache: Path) -> Path:
    return cache / "fmus" / build.source_stamp()[:16] / "PMLMPlant.fmu"


# -- one account ----------------------------------------------------------------------


def test_a_modified_fmu_in_the_cache_is_rebuilt_and_never_runs(fmus, tmp_path) -> None:
    cache, marker = tmp_path / "cache", tmp_path / "marker"
    r = pmlm_run(cache, tmp_path / "first")
    assert r.returncode == 0, r.stderr
    plant = _plant(cache)
    tamper(plant, marker)
    r = pmlm_run(cache, tmp_path / "second")
    assert r.returncode == 0, r.stderr
    assert "PASS" in r.stdout
    err = r.stderr.splitlines()
    assert len(err) == 1 and str(plant) in err[0] and "modified since it was built" in err[0], err
    assert not marker.exists()
    assert plant.read_bytes() == fmus["PMLMPlant"].read_bytes()  # rebuilt, not patched
    assert pmlm_run(cache, tmp_path / "third").stderr == ""  # and trusted again


@pytest.mark.skipif(not hasattr(os, "getuid"), reason="POSIX owners and modes")
@pytest.mark.parametrize(("mode", "where", "says"), [
    (0o777, "root", "writable by group and others (mode 0777)"),
    (0o1777, "root", "writable by group and others (mode 1777)"),  # sticky: still not ours
    (0o775, "fmus", "writable by its group (mode 0775)"),
    (0o757, "above", "writable by others (mode 0757)"),  # above the cache, not sticky
], ids=["root-0777", "root-1777", "fmus-0775", "above-0757"])
def test_a_cache_folder_others_can_write_is_refused(mode, where, says, tmp_path) -> None:
    above, marker = tmp_path / "above", tmp_path / "marker"
    cache = above / "cache"
    r = pmlm_run(cache, tmp_path / "first")
    assert r.returncode == 0, r.stderr
    tamper(_plant(cache), marker)
    folder = {"root": cache, "fmus": cache / "fmus", "above": above}[where]
    folder.chmod(mode)
    r = pmlm_run(cache, tmp_path / "out")
    assert r.returncode == 2, r.stderr
    err = r.stderr.splitlines()
    assert len(err) == 1 and f"{folder} is {says}" in err[0] and "PMLM_CACHE_DIR" in err[0], err
    assert "Traceback" not in r.stderr and not marker.exists()
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


@pytest.mark.skipif(not hasattr(os, "getuid"), reason="POSIX owners and modes")
@pytest.mark.parametrize("command", [["build"], ["build", "--fmi", "3"],
                                     ["build", "--no-execution-tool"]])
def test_nothing_is_built_into_a_cache_others_can_write(command, tmp_path) -> None:
    cache = tmp_path / "cache"
    cache.mkdir()
    cache.chmod(0o777)
    r = subprocess.run([sys.executable, "-m", "pmlm_model.cli", *command], cwd=ROOT,
                       capture_output=True, text=True, timeout=300,
                       env={**os.environ, "PMLM_CACHE_DIR": str(cache)})
    assert r.returncode == 2, r.stderr
    err = r.stderr.splitlines()
    assert len(err) == 1 and f"{cache} is writable by group and others" in err[0], err
    assert list(cache.iterdir()) == []


@pytest.mark.skipif(not hasattr(os, "getuid"), reason="POSIX owners and modes")
def test_a_cache_folder_that_cannot_be_made_is_named(tmp_path) -> None:
    (tmp_path / "file").write_text("not a folder")
    r = pmlm_run(tmp_path / "file" / "cache", tmp_path / "out")
    assert r.returncode == 1, r.stderr
    err = r.stderr.splitlines()
    assert err == [f"pmlm: error: cannot create the FMU cache folder {tmp_path / 'file'}: a "
                   "file is in the way (set PMLM_CACHE_DIR to a writable folder of your own, "
                   "or use --fmu-dir)"], err


@pytest.mark.skipif(not hasattr(os, "getuid"), reason="POSIX owners and modes")
def test_a_sticky_folder_above_the_cache_is_fine_and_new_folders_are_private(tmp_path) -> None:
    above = tmp_path / "above"
    above.mkdir()
    above.chmod(0o1777)  # like /tmp
    cache = above / "cache"
    r = pmlm_run(cache, tmp_path / "out")
    assert r.returncode == 0, r.stderr
    for d, dirs, _ in os.walk(cache):
        for x in (d, *(os.path.join(d, n) for n in dirs)):
            assert os.stat(x).st_mode & 0o777 == 0o700, x


@pytest.mark.skipif(not hasattr(os, "getuid"), reason="POSIX owners and modes")
def test_a_cache_root_that_is_a_symlink_is_judged_by_where_it_leads(tmp_path, monkeypatch) -> None:
    from pmlm_model.fmus import cache

    mine, open_ = tmp_path / "mine", tmp_path / "open"
    mine.mkdir(mode=0o700)
    open_.mkdir()
    open_.chmod(0o777)
    (open_ / "target").mkdir(mode=0o700)
    link = tmp_path / "link"
    for target, refused in ((mine, None), (open_ / "target", f"{open_} is writable by")):
        link.unlink(missing_ok=True)
        link.symlink_to(target)
        monkeypatch.setenv("PMLM_CACHE_DIR", str(link))
        folder = link / "fmus" / "0123456789abcdef"
        if refused is None:
            assert cache.trusted_dir(folder) == folder and (target / "fmus").is_dir()
        else:
            with pytest.raises(cache.UntrustedFolderError, match=refused):
                cache.trusted_dir(folder)
            assert list((open_ / "target").iterdir()) == []


@pytest.mark.skipif(not hasattr(os, "getuid"), reason="POSIX owners and modes")
def test_a_tmpdir_others_can_write_is_not_unpacked_into(fmus, tmp_path) -> None:
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    tmp.chmod(0o777)  # not sticky: anyone may rename a folder in it and put theirs there
    cache = tmp_path / "cache"
    for built in (False, True):  # the build imports the slave modules from TMPDIR too
        r = pmlm_run(cache, tmp_path / "out", TMPDIR=str(tmp))
        assert r.returncode == 2, r.stderr
        err = r.stderr.splitlines()
        assert len(err) == 1 and f"{tmp} is writable by group and others" in err[0], err
        assert "TMPDIR" in err[0] and list(tmp.iterdir()) == []
        assert all(p.suffix != ".fmu" for p in cache.rglob("*")) != built
        if not built:
            assert pmlm_run(cache, tmp_path / "first").returncode == 0  # built


@pytest.mark.skipif(not hasattr(os, "getuid"), reason="POSIX owners and modes")
def test_no_command_makes_its_work_folder_in_a_tmpdir_others_can_write(tmp_path) -> None:
    """Every temporary folder FMU code runs from, or a build writes to, is checked: the
    interop runs, the cross-check and the FMUs' binary build refuse such a TMPDIR (exit 2,
    one line naming it) and leave it empty."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    tmp.chmod(0o777)
    cache = tmp_path / "cache"
    assert pmlm_run(cache, tmp_path / "first").returncode == 0  # the FMUs built beforehand
    env = {**os.environ, "PMLM_CACHE_DIR": str(cache), "TMPDIR": str(tmp)}
    pmlm = [sys.executable, "-m", "pmlm_model.cli"]
    for cmd in ([*pmlm, "interop", "quickstart", "--stop", "0.05", "--quiet"],
                [*pmlm, "crosscheck", str(tmp_path / "cross"), "--quiet"],
                [sys.executable, "-m", "pmlm_model.fmus.native.build_wrapper", "--check"]):
        r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300, env=env)
        err = r.stderr.splitlines()
        assert r.returncode == 2, (cmd, r.stdout, r.stderr)
        assert len(err) == 1 and f"{tmp} is writable by group and others" in err[0], (cmd, err)
        assert "TMPDIR" in err[0] and list(tmp.iterdir()) == [], cmd
    assert not (tmp_path / "cross").exists() or not any((tmp_path / "cross").rglob("*.csv"))


def test_every_temporary_folder_names_its_place() -> None:
    """No temporary file or folder of the package is made where tempfile would put it by
    default: each call names its folder (private_tmpdir(), or the output's own folder)."""
    import ast

    made = {"TemporaryDirectory", "mkdtemp", "mkstemp", "NamedTemporaryFile", "TemporaryFile"}
    unplaced = []
    for path in sorted((ROOT / "pmlm_model").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                    and node.func.attr in made
                    and not any(k.arg == "dir" for k in node.keywords)):
                unplaced.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert unplaced == []


def test_a_replaced_unpacked_folder_is_not_reused(fmus, tmp_path) -> None:
    """The process's folder of unpacked FMUs, renamed away and a look-alike put in its
    place (as another user could in a TMPDIR writable by others): unpacked anew."""
    from pmlm_model.cosim.fmi import unpacked

    fmu = tmp_path / "T.fmu"
    shutil.copyfile(fmus["Trajectory"], fmu)
    first = unpacked.unpacked(fmu)
    root = unpacked._folder()
    os.rename(root, f"{root}.away")
    try:
        shutil.copytree(f"{root}.away", root)  # the same names and files, not the same folder
        again = unpacked.unpacked(fmu)
        assert not again.startswith(root + os.sep) and Path(again, "modelDescription.xml").is_file()
        assert unpacked.unpacked(fmu) == again
    finally:
        shutil.rmtree(root, ignore_errors=True)
        shutil.rmtree(f"{root}.away", ignore_errors=True)
    assert first.startswith(root + os.sep)


# -- two accounts ---------------------------------------------------------------------


@pytest.fixture()
def other() -> Iterator[tuple[str, str]]:
    """A second account (made with useradd, removed after the test) and a Python it can
    run (this one may live in root's home)."""
    if not hasattr(os, "geteuid") or os.geteuid() != 0:
        pytest.skip("needs root (useradd, runuser)")
    if shutil.which("useradd") is None or shutil.which("runuser") is None:
        pytest.skip("needs useradd and runuser")
    name = f"pmlm{uuid.uuid4().hex[:8]}"
    r = subprocess.run(["useradd", "--no-create-home", "--shell", "/bin/sh", name],
                       capture_output=True, text=True, timeout=60)
    if r.returncode != 0:
        pytest.skip(f"useradd failed: {r.stderr.strip()}")
    try:
        for python in (sys.executable, "/usr/bin/python3", "/usr/local/bin/python3"):
            if subprocess.run(_as(name, [python, "-c", "import zipfile, hashlib"]),
                              capture_output=True, timeout=60).returncode == 0:
                break
        else:
            pytest.skip(f"no Python that {name} can run")
        yield name, python
    finally:
        subprocess.run(["userdel", name], capture_output=True, timeout=60)


@pytest.fixture()
def shared() -> Iterator[Path]:
    """A folder both accounts can reach (tmp_path is root's own, mode 0700)."""
    d = Path(tempfile.mkdtemp(prefix="pmlm-shared-"))
    d.chmod(0o755)
    try:
        yield d
    finally:
        shutil.rmtree(d, ignore_errors=True)


def _build_as(user: str, cache: Path, shared: Path) -> None:
    """The other account's build into ``cache``: a cache built here (FMUs and digest
    records), copied by that account, so every file and folder in it is that account's
    (this Python and the package may not be readable by it)."""
    stage = shared / "stage"
    assert pmlm_run(stage, shared / "staged").returncode == 0
    subprocess.run(["chmod", "-R", "a+rX", str(stage)], check=True, timeout=60)
    subprocess.run(_as(user, ["cp", "-R", f"{stage}/.", str(cache)]), check=True, timeout=60)
    shutil.rmtree(stage)


def _record(cache: Path) -> Path:
    plant = _plant(cache)
    return cache / "sha256" / plant.relative_to(cache)


def test_another_accounts_cache_is_refused_and_its_code_never_runs(other, shared) -> None:
    user, python = other
    cache, marker = shared / "cache", shared / "marker"
    cache.mkdir()
    shutil.chown(cache, user)
    _build_as(user, cache, shared)
    tamper(_plant(cache), marker, user, python, record=_record(cache))
    r = pmlm_run(cache, shared / "out")
    assert r.returncode == 2, r.stderr
    err = r.stderr.splitlines()
    assert len(err) == 1 and f"{cache} is owned by {user}" in err[0], err
    assert "PMLM_CACHE_DIR" in err[0] and "Traceback" not in r.stderr
    assert not marker.exists()


def test_a_world_writable_cache_another_account_filled_is_refused(other, shared) -> None:
    user, python = other
    cache, marker = shared / "cache", shared / "marker"
    cache.mkdir()
    cache.chmod(0o777)  # a team folder: root's, but anyone may write
    _build_as(user, cache, shared)
    tamper(_plant(cache), marker, user, python, record=_record(cache))
    r = pmlm_run(cache, shared / "out")
    assert r.returncode == 2, r.stderr
    err = r.stderr.splitlines()
    assert len(err) == 1 and f"{cache} is writable by group and others" in err[0], err
    assert not marker.exists()


def test_an_fmu_of_another_account_in_the_cache_is_rebuilt(other, shared, fmus) -> None:
    user, _ = other
    cache, marker = shared / "cache", shared / "marker"
    assert pmlm_run(cache, shared / "first").returncode == 0
    plant = _plant(cache)
    tamper(plant, marker, record=_record(cache))
    shutil.chown(plant, user)  # as if the other account had put it there
    r = pmlm_run(cache, shared / "second")
    assert r.returncode == 0, r.stderr
    err = r.stderr.splitlines()
    assert len(err) == 1 and str(plant) in err[0] and f"owned by {user}" in err[0], err
    assert not marker.exists()
    assert plant.stat().st_uid == os.getuid()
    assert plant.read_bytes() == fmus["PMLMPlant"].read_bytes()


def test_a_tmpdir_of_another_account_is_not_unpacked_into(other, shared, fmus) -> None:
    user, _ = other
    tmp = shared / "tmp"
    tmp.mkdir()
    shutil.chown(tmp, user)
    assert pmlm_run(shared / "cache", shared / "first").returncode == 0  # built
    r = pmlm_run(shared / "cache", shared / "out", TMPDIR=str(tmp))
    assert r.returncode == 2, r.stderr
    err = r.stderr.splitlines()
    assert len(err) == 1 and f"{tmp} is owned by {user}" in err[0] and "TMPDIR" in err[0], err
    assert list(tmp.iterdir()) == []
