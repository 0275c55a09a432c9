"""An FMU on the native binaries does not leak per instantiate/free cycle in plain fmpy.

fmpy loads the FMU's library for every instance and unloads it at freeInstance: the
binaries used to run their Python adapter again after every load and keep each adapter
class (+20 KiB per cycle for the FMI 2.0 binary, +39 KiB for the FMI 3.0 one, one class
alive per cycle after gc.collect(): benchmarks/native_leak.py with --binary of the older
build). Now the adapter's module stays in sys.modules and each load reuses it. The bound
here is generous (the benchmark measures 0.3 to 0.8 KiB per cycle over 1,000 cycles);
the class count is exact.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="the linux binaries only")


@pytest.mark.parametrize("fmi", ["2", "3"])
def test_instantiate_free_cycles_keep_one_adapter(fmi, tmp_path):
    if fmi == "3":
        pytest.importorskip("pythonfmu3")
    p = subprocess.run([sys.executable, str(REPO / "benchmarks" / "native_leak.py"), "--n",
                        "200", "--fmi", fmi], capture_output=True, text=True, timeout=600,
                       cwd=tmp_path, env={**os.environ, "PMLM_CACHE_DIR": str(tmp_path)})
    assert p.returncode == 0, p.stderr[-2000:]
    m = re.search(r"RSS ([-+][0-9.]+) KiB per .* adapter classes alive: (\d+)", p.stdout)
    assert m, p.stdout
    growth, classes = float(m.group(1)), int(m.group(2))
    assert classes == 3, p.stdout  # Instance, Fmi2Instance, Fmi3Instance: once
    assert growth <= 8.0, p.stdout


def test_pmlm_runs_in_one_process_do_not_grow(tmp_path):
    """Per ``pmlm run`` in one process (the benchmark measures about 0.1 to 0.6 KiB per run
    after its warm-up; the bound is generous)."""
    p = subprocess.run([sys.executable, str(REPO / "benchmarks" / "native_leak.py"), "--runs",
                        "--n", "60"], capture_output=True, text=True, timeout=600,
                       cwd=tmp_path, env={**os.environ, "PMLM_CACHE_DIR": str(tmp_path)})
    assert p.returncode == 0, p.stderr[-2000:]
    m = re.search(r"RSS ([-+][0-9.]+) KiB per run", p.stdout)
    assert m, p.stdout
    assert float(m.group(1)) <= 16.0, p.stdout

