"""A non-Python host (C, dlopen) runs the plant FMU as a Simulink-style tool would: no
LD_PRELOAD, no Python variable, an empty environment; the numbers equal fmpy's.
(tests/test_any_host.py runs every FMU, every resource URI form and each way of
finding Python.)"""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
HOST_C = REPO / "pmlm_model" / "interop" / "c" / "pmlm_host.c"
STEPS, H, AMP, FREQ = 200, 1e-3, 10.0, 5.0

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="the linux64 binary only")


def compile_host(dest: Path) -> Path:
    """pmlm_host.c compiled with the system C compiler (skip if there is none)."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler (cc) available")
    import fmpy

    exe = dest / "pmlm_host"
    inc = Path(fmpy.__file__).parent / "c-code"
    subprocess.run([cc, "-std=c99", "-Wall", "-Werror", f"-I{inc}", str(HOST_C), "-ldl",
                    "-lm", "-o", str(exe)], check=True, timeout=120)
    return exe


@pytest.fixture(scope="module")
def host(fmus, tmp_path_factory):
    from fmpy import read_model_description

    d = tmp_path_factory.mktemp("chost")
    exe = compile_host(d)
    unz = d / "PMLMPlant"
    with zipfile.ZipFile(fmus["PMLMPlant"]) as zf:
        zf.extractall(unz)
    md = read_model_description(str(fmus["PMLMPlant"]))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    return [str(exe), str(unz), "PMLMPlant", md.guid, "uri", str(STEPS), repr(H),
            str(vr["v"]), str(vr["y"]), repr(AMP), repr(FREQ)]


def _rows(out: subprocess.CompletedProcess) -> list[tuple[float, ...]]:
    assert out.returncode == 0, out.stderr[-2000:]
    return [tuple(map(float, ln.split())) for ln in out.stdout.splitlines()]


def test_c_host_runs_the_plant_with_an_empty_environment(host, fmus):
    rows = _rows(subprocess.run(host, capture_output=True, text=True, timeout=120, env={}))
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


def test_c_host_with_libpython_preloaded_still_works(host):
    """The old way (LD_PRELOAD of libpython) is a fallback: the binary then uses the
    preloaded interpreter, and gives the same numbers."""
    from pmlm_model.fmus.native import libpython

    lib = libpython()
    if lib is None:
        pytest.skip("this Python has no shared libpython")
    plain = _rows(subprocess.run(host, capture_output=True, text=True, timeout=120, env={}))
    pre = subprocess.run([host[0], "-l", *host[1:]], capture_output=True, text=True,
                         timeout=120, env={"LD_PRELOAD": str(lib)})
    assert _rows(pre) == plain
    assert "Python: the interpreter in this process" in pre.stderr, pre.stderr
