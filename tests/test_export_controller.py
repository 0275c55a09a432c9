"""``pmlm export-controller DIR``: the controller's C twin as firmware sources, built as
a user would (``cc -std=c99 -Wall -Wextra -Werror -pedantic``) and held to the core:
the example main's numbers and pmlm_control at random points (errors included) equal
core.control bit for bit in double; the single-precision build compiles too."""

from __future__ import annotations

import ctypes
import math
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pmlm_model import core
from pmlm_model.core import c as twins
from pmlm_model.core.params import ControllerParams

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler (cc)")
STRICT = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic")


def pmlm(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    env = {**os.environ, "PMLM_CACHE_DIR": os.environ.get("PMLM_CACHE_DIR", "")}
    return subprocess.run([sys.executable, "-m", "pmlm_model.cli", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=120)


@pytest.fixture(scope="module")
def exported(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("fw") / "controller"
    r = pmlm("export-controller", str(out))
    assert r.returncode == 0, r.stderr
    assert "pmlm_controller.h" in r.stdout and not r.stderr
    return out


def test_writes_the_three_files_without_globals_or_allocation(exported) -> None:
    names = sorted(p.name for p in exported.iterdir() if not p.name.startswith("."))
    assert names == ["main.c", "pmlm_controller.c", "pmlm_controller.h"]
    src = (exported / "pmlm_controller.c").read_text()
    for word in ("malloc", "calloc", "free(", "printf(", "FILE", "fopen", "stdout"):
        assert word not in src.replace("snprintf(", ""), word
    # no variable at file scope but constant tables
    assert not re.findall(r"^(?!static const )(?:static )?[a-z_]+ \**\w+(?:\[\w*\])* *[=;]",
                          src, re.M)


def test_example_main_builds_strict_and_prints_the_core_numbers(exported, tmp_path) -> None:
    exe = tmp_path / "main"
    subprocess.run(["cc", *STRICT, *twins.CFLAGS, str(exported / "main.c"),
                    str(exported / "pmlm_controller.c"), "-o", str(exe), "-lm"], check=True)
    lines = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout
    rows = [list(map(float, line.split())) for line in lines.splitlines()]
    assert len(rows) == 21
    cp = ControllerParams()
    for t, y, v, rho, h in rows:
        y_ref = 0.1 * math.sin(0.25 * t)
        out = core.control(cp, y_ref - 0.001, 0.025 * math.cos(0.25 * t), y_ref,
                           0.025 * math.cos(0.25 * t), -0.00625 * math.sin(0.25 * t))
        assert (y, v, rho, h) == (y_ref - 0.001, out.v, out.rho, out.h_stable)


def test_single_precision_build_compiles_strict(exported, tmp_path) -> None:
    exe = tmp_path / "main_float"
    subprocess.run(["cc", *STRICT, "-O2", "-DPMLM_REAL=float", str(exported / "main.c"),
                    str(exported / "pmlm_controller.c"), "-o", str(exe), "-lm"], check=True)
    rows = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout
    assert len(rows.splitlines()) == 21


class Params(ctypes.Structure):
    _fields_ = [("constrained", ctypes.c_int)] + [
        (f, ctypes.c_double) for f in ("y_min", "y_max", "Kp", "Kv", "S", "gamma", "m_n", "R_n",
                                       "kf_n", "ke_n", "fv_n", "fs_n", "fc_n", "vs_n", "A1_n",
                                       "A2_n", "A3_n", "w_n", "v_eps_n", "dM_max", "F_max",
                                       "v_max")]


class Output(ctypes.Structure):
    _fields_ = [(f, ctypes.c_double) for f in core.ControlOutput._fields]


class Error(ctypes.Structure):
    _fields_ = [("status", ctypes.c_int), ("message", ctypes.c_char * 512)]


def test_pmlm_control_equals_the_core_bit_for_bit(exported, tmp_path) -> None:
    so = tmp_path / "ctl.so"
    subprocess.run(["cc", *STRICT, *twins.CFLAGS, "-fPIC", "-shared",
                    str(exported / "pmlm_controller.c"), "-o", str(so), "-lm"], check=True)
    lib = ctypes.CDLL(str(so))
    r = np.random.default_rng(7)
    dbl = [ctypes.c_double] * 5
    lib.pmlm_control.argtypes = [ctypes.POINTER(Params), *dbl, ctypes.POINTER(Output),
                                 ctypes.POINTER(Error)]
    lib.pmlm_controller_params_check.argtypes = [ctypes.POINTER(Params), ctypes.POINTER(Error)]
    checked = errors = 0
    for k in range(40):
        cp = ControllerParams(constrained=k % 4 != 3, v_max=0.0 if k % 2 else 30.0,
                              y_max=0.101 * (1 + k / 10), Kp=100.0 + k, gamma=0.6954 * k / 10)
        p = Params(int(cp.constrained), *(getattr(cp, n) for n, _ in Params._fields_[1:]))
        err = Error()
        assert lib.pmlm_controller_params_check(ctypes.byref(p), ctypes.byref(err)) == 0
        u = np.r_[r.uniform(0, 1, 400), 1 - 10.0 ** r.uniform(-15, -1, 80), [0.0, 1.0, 1.5]]
        for y, yd, yr in zip((cp.y_min + u * cp.L).tolist(), r.normal(0, 0.3, u.size).tolist(),
                             r.uniform(-0.1, 0.1, u.size).tolist()):
            yrd, yrdd = float(r.normal(0, 0.1)), float(r.normal(0, 1))
            out = Output()
            st = lib.pmlm_control(ctypes.byref(p), y, yd, yr, yrd, yrdd, ctypes.byref(out),
                                  ctypes.byref(err))
            try:
                want = core.control(cp, y, yd, yr, yrd, yrdd)
            except core.BoundError as exc:
                assert (st, err.message.decode()) == (3, str(exc))
                errors += 1
                continue
            assert st == 0
            got = tuple(getattr(out, f) for f in core.ControlOutput._fields)
            assert np.array_equal(np.array(got).view(np.uint64),
                                  np.array(want, dtype=float).view(np.uint64)), (y, yd, yr)
            checked += 1
    assert checked > 10_000 and errors > 40
    bad = Params(1, *(getattr(ControllerParams(), n) for n, _ in Params._fields_[1:]))
    bad.Kv = -1.0
    err = Error()
    assert lib.pmlm_controller_params_check(ctypes.byref(bad), ctypes.byref(err)) == 1
    with pytest.raises(core.ParameterError) as exc:
        ControllerParams(Kv=-1.0)
    assert err.message.decode() == str(exc.value)


def test_a_second_export_replaces_its_own_folder(exported) -> None:
    r = pmlm("export-controller", str(exported))
    assert r.returncode == 0, r.stderr


def test_refuses_a_folder_it_did_not_write(tmp_path) -> None:
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep")
    r = pmlm("export-controller", str(foreign))
    assert r.returncode == 2
    assert "DIR" in r.stderr and "Traceback" not in r.stderr and len(r.stderr.splitlines()) == 1
    assert (foreign / "notes.txt").read_text() == "keep"
    file = tmp_path / "a_file"
    file.write_text("x")
    r = pmlm("export-controller", str(file))
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert file.read_text() == "x"


def test_float_controller_keeps_the_constrained_sine_inside(tmp_path) -> None:
    """benchmarks/firmware: the float32 controller on the double plant twins, the paper's
    bounds, over the first crest of the sine (7 s): y stays strictly inside, tracking."""
    import importlib.util

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "firmware" / "run.py"
    spec = importlib.util.spec_from_file_location("pmlm_bench_firmware_run", path)
    firmware_run = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(firmware_run)
    exe = firmware_run.build(tmp_path, "float")
    out = subprocess.run([str(exe), "7", "1e-3"], check=True, capture_output=True, text=True,
                         timeout=300).stdout.split()
    gap, near_hi, near_lo, e_max, _, verdict = out
    assert verdict == "inside"
    assert 0.0 < float(near_hi) < 2e-3 and float(near_lo) > 0.05  # it came near y_max
    assert float(e_max) < 1e-4
