"""A non-Python host (C, dlopen) runs the plant FMU with libpython preloaded, as
docs/interop.md says, and fails without the preload with the documented message."""

from __future__ import annotations

import math
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
HOST_C = REPO / "pmlm_model" / "interop" / "c" / "pmlm_host.c"
STEPS, H, AMP, FREQ = 200, 1e-3, 10.0, 5.0


def libpython() -> Path | None:
    """The shared libpython of this interpreter (None if Python was built static)."""
    if not sysconfig.get_config_var("Py_ENABLE_SHARED"):
        return None
    name = sysconfig.get_config_var("INSTSONAME") or sysconfig.get_config_var("LDLIBRARY")
    p = Path(sysconfig.get_config_var("LIBDIR")) / name
    return p if p.exists() else None


@pytest.fixture(scope="module")
def host(fmus, tmp_path_factory):
    if shutil.which("gcc") is None:
        pytest.skip("gcc not available")
    import fmpy
    from fmpy import read_model_description

    d = tmp_path_factory.mktemp("chost")
    exe = d / "pmlm_host"
    inc = Path(fmpy.__file__).parent / "c-code"
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Werror", f"-I{inc}", str(HOST_C), "-ldl",
                    "-lm", "-o", str(exe)], check=True, timeout=120)
    unz = d / "PMLMPlant"
    with zipfile.ZipFile(fmus["PMLMPlant"]) as zf:
        zf.extractall(unz)
    md = read_model_description(str(fmus["PMLMPlant"]))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    args = [str(exe), str(unz), md.guid, str(vr["v"]), str(vr["y"]), str(STEPS), repr(H),
            repr(AMP), repr(FREQ)]
    return args


def _env(preload: Path | None) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "LD_PRELOAD"}
    if preload is not None:
        env["LD_PRELOAD"] = str(preload)
    return env


def test_c_host_runs_the_plant_with_libpython_preloaded(host, fmus):
    lib = libpython()
    if lib is None:
        pytest.skip("this Python has no shared libpython (Py_ENABLE_SHARED=0): a C host "
                    "must link or load a shared libpython of the same version instead")
    out = subprocess.run(host, capture_output=True, text=True, timeout=120, env=_env(lib))
    assert out.returncode == 0, out.stderr[-2000:]
    rows = [tuple(map(float, ln.split())) for ln in out.stdout.splitlines()]
    assert len(rows) == STEPS + 1
    sys.path.insert(0, str(REPO / "tests"))
    from fmu_util import Slave

    s = Slave(fmus["PMLMPlant"]).init()
    try:
        assert rows[0][2] == s.get("y")
        for k in range(STEPS):
            t = k * H
            tk, vk, yk = rows[k + 1]
            # the host's v(t) is C arithmetic (its compiler may contract or reorder it):
            # the same profile to rounding, and the plant here gets the value the host applied
            assert vk == pytest.approx(AMP * math.sin(2.0 * math.pi * FREQ * t), rel=1e-12,
                                       abs=1e-12)
            assert abs(tk - (t + H)) < 1e-15
            s.set("v", vk)
            s.t = t
            s.step(H)
            assert abs(yk - s.get("y")) <= 1e-15, (k, yk, s.get("y"))
    finally:
        s.close()
    assert rows[-1][2] != 0.0


def test_c_host_without_the_preload_fails_with_undefined_python_symbols(host):
    out = subprocess.run(host, capture_output=True, text=True, timeout=60, env=_env(None))
    assert out.returncode == 3, (out.returncode, out.stderr)
    assert "dlopen failed" in out.stderr, out.stderr
    assert re.search(r"undefined symbol: _?Py\w+", out.stderr), out.stderr
