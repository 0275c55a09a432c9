"""A full temporary folder (TMPDIR, where FMUs are built and unpacked) and a full FMU
cache: `pmlm run` exits 1 with one line naming the folder and what to do (never an
"unexpected" error), leaves no result folder, no half-built FMU and no half-unpacked
folder. Each case runs under ``unshare -m`` with a small tmpfs, nearly filled."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: Runs `pmlm run quickstart` in a mount namespace where DISK is a 256 KiB tmpfs with
#: 16 KiB free; prints the exit code, stderr and what is left on DISK and in the cache.
_DRIVER = r"""
import json, os, subprocess, sys
disk, mode, fmu_dir, cache, out = sys.argv[1:6]
with open(os.path.join(disk, "fill"), "wb") as fh:
    fh.write(b"\0" * (240 * 1024))
env = dict(os.environ)
cmd = [sys.executable, "-m", "pmlm_model.cli", "run", "quickstart", "--out", out,
       "--no-plots", "--quiet"]
if mode == "tmpdir-build":        # FMUs to build (fresh cache), TMPDIR full
    env["TMPDIR"], env["PMLM_CACHE_DIR"] = disk, cache
elif mode == "tmpdir-unpack":     # FMUs built, TMPDIR full
    env["TMPDIR"] = disk
    cmd += ["--fmu-dir", fmu_dir]
else:                             # the FMU cache on the full disk
    env["PMLM_CACHE_DIR"] = os.path.join(disk, "cache")
r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=240)
left = sorted(os.path.relpath(os.path.join(d, f), disk)
              for d, _, fs in os.walk(disk) for f in fs if f != "fill")
built = sorted(f for d, _, fs in os.walk(cache) for f in fs) if os.path.isdir(cache) else []
print(json.dumps({"rc": r.returncode, "err": r.stderr, "left": left, "built": built}))
"""


def _can_mount(tmp: Path) -> str | None:
    if shutil.which("unshare") is None:
        return "unshare (util-linux) not found"
    probe = tmp / "probe"
    probe.mkdir()
    r = subprocess.run(["unshare", "-m", "--propagation", "private", "sh", "-c",
                        f"mount -t tmpfs -o size=256k pmlm-test '{probe}'"],
                       capture_output=True, text=True, timeout=30)
    return None if r.returncode == 0 else f"unshare -m / mount -t tmpfs: {r.stderr[:200]}"


@pytest.mark.parametrize(("mode", "says"), [
    ("tmpdir-build", "cannot write the build's temporary files in"),
    ("tmpdir-unpack", "cannot unpack"),
    ("cache", "cannot write"),
])
def test_a_full_tmpdir_or_cache_is_named_and_leaves_nothing(mode, says, tmp_path,
                                                             fmus) -> None:
    why = _can_mount(tmp_path)
    if why:
        pytest.skip(why)
    disk = tmp_path / "disk"
    disk.mkdir()
    driver = tmp_path / "driver.py"
    driver.write_text(_DRIVER)
    fmu_dir = Path(next(iter(fmus.values()))).parent
    cache, out = tmp_path / "cache", tmp_path / "out"
    script = (f"mount -t tmpfs -o size=256k pmlm-test '{disk}' && exec '{sys.executable}' "
              f"'{driver}' '{disk}' '{mode}' '{fmu_dir}' '{cache}' '{out}'")
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    r = subprocess.run(["unshare", "-m", "--propagation", "private", "sh", "-c", script],
                       env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout)
    assert got["rc"] == 1, got
    err = got["err"].strip().splitlines()
    assert len(err) == 1 and err[0].startswith("pmlm: error: "), got["err"]
    assert says in err[0] and str(disk) in err[0], err[0]
    assert "No space left on device" in err[0] and "unexpected" not in err[0], err[0]
    assert "Traceback" not in got["err"]
    assert not out.exists()  # no result folder
    assert got["left"] == [], got["left"]  # no half-built FMU, no half-unpacked folder
    assert got["built"] == [], got["built"]  # (fresh cache: nothing built before the error)
