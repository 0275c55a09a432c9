"""The exported controller in single precision near the bound (docs/firmware.md).

Exports the controller (pmlm export-controller), builds benchmarks/firmware/loop.c with the
plant twins in double and ctl.c + pmlm_controller.c in float (-DPMLM_REAL=float
-fsingle-precision-constant: every operation in float32) and in double, and runs the
constrained sine with the bounds +-(0.1 m + gap) for each gap: how close to the
reference's crest the bound can come while y stays strictly inside.

    .venv/bin/python benchmarks/firmware/run.py [GAP ...]
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

from pmlm_model.core import c as twins
from pmlm_model.core.c.firmware import controller_sources

HERE = Path(__file__).resolve().parent
GAPS = ("1e-3", "1e-4", "1e-5", "1e-6", "3e-7", "1e-7", "3e-8", "1e-8")


def build(tmp: Path, real: str) -> Path:
    fw = tmp / "fw"
    fw.mkdir(exist_ok=True)
    for name, text in controller_sources("benchmarks/firmware/run.py").items():
        (fw / name).write_text(text)
    flags = ["-DPMLM_REAL=float", "-fsingle-precision-constant"] if real == "float" else []
    ctl = tmp / f"ctl_{real}.o"
    subprocess.run(["cc", *twins.CFLAGS, *flags, "-I", str(fw), "-c", str(HERE / "ctl.c"),
                    "-o", str(ctl)], check=True)
    lib = tmp / f"fw_{real}.o"
    subprocess.run(["cc", *twins.CFLAGS, *flags, "-c", str(fw / "pmlm_controller.c"), "-o",
                    str(lib)], check=True)
    exe = tmp / f"loop_{real}"
    plant = [str(twins.HERE / f"{m}.c") for m in ("errors", "plant", "integrator", "trajectory")]
    subprocess.run(["cc", *twins.CFLAGS, "-I", str(twins.HERE), str(HERE / "loop.c"), *plant,
                    str(ctl), str(lib), "-o", str(exe), "-lm"], check=True)
    return exe


def main(gaps: list[str]) -> None:
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        print("controller gap(m) min(y_max-y) min(y-y_min) max|e|(t>=20s) samples verdict")
        for real in ("double", "float"):
            exe = build(tmp, real)
            for gap in gaps:
                line = subprocess.run([str(exe), "25", gap], check=True, capture_output=True,
                                      text=True).stdout.strip()
                print(f"{real:6} {line}", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:] or list(GAPS))
