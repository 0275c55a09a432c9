"""benchmarks/paper_loop.c, the plain C host of the native-speed benchmark
(benchmarks/native_speed.py): it builds, and on the compiled FMUs its first steps of the
paper loop (paper_exp_sine_constrained at its 0.1 ms fixed step, Jacobi: four FMUs, a String
and an Enumeration parameter) are the master's, every recorded output bit for bit. No
timing here."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import pytest

from pmlm_model.fmus import compiled

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "benchmarks"))

pytestmark = [
    pytest.mark.skipif(sys.platform != "linux", reason="the linux64 binaries only"),
    pytest.mark.skipif(compiled.compiler() is None, reason="no C compiler"),
]


def test_c_loop_host_equals_the_master(tmp_path):
    import native_speed

    folder = tmp_path / "native"
    compiled.build_native_fmus(dest=folder)
    exe = native_speed.compile_loop(tmp_path)
    sc = native_speed.loop_scenario(stop=0.05)  # 500 steps, a row every 10
    spec = tmp_path / "loop.spec"
    spec.write_text(native_speed.loop_spec(sc, folder, tmp_path / "unzip"))
    rows, fig = native_speed.run_loop(exe, spec)
    assert fig["wall"] > 0 and fig["rtf"] > 0

    out = tmp_path / "run"
    run = subprocess.run([sys.executable, "-m", "pmlm_model.cli", "run", native_speed.PAPER,
                          "--algorithm", "jacobi", "--step", "1e-4", "--stop", "0.05",
                          "--fmu-dir", str(folder), "--no-plots", "--quiet", "--out", str(out)],
                         capture_output=True, text=True, cwd=REPO, timeout=300)
    assert run.returncode in (0, 1), run.stderr  # 1: a check fails at 0.05 s
    assert "rebuilding" not in run.stderr
    with (out / "timeseries.csv").open(newline="") as f:
        master = [[float(x) for x in row] for row in list(csv.reader(f))[1:]]
    host = [[float(x) for x in ln.split()] for ln in rows.splitlines()]
    assert len(host) == len(master) == 51
    assert len(host[0]) == len(master[0]) == 17  # time and the 16 Real outputs
    assert host == master
    assert native_speed.same_rows(rows, out / "timeseries.csv")
    assert not native_speed.same_rows(rows.replace("\n", " 0\n", 1), out / "timeseries.csv")
    assert len({r[1] for r in host}) > 40  # y moved


def test_c_loop_host_refuses_a_bad_spec(tmp_path):
    import native_speed

    exe = native_speed.compile_loop(tmp_path)
    spec = tmp_path / "bad.spec"
    spec.write_text("fmu a /nowhere M G\nlink 0 1 7 2\n")
    p = subprocess.run([str(exe), str(spec)], capture_output=True, text=True, timeout=60)
    assert p.returncode == 2
    assert p.stderr == (f"paper_loop: {spec} line 2: expected: link DST VR_IN SRC VR_OUT "
                        "(instances)\n")
