#!/usr/bin/env python3
"""Per-call cost of doStep, setReal and getReal of each PMLM FMU through fmpy's FMU2Slave.

    python benchmarks/fmu_calls.py [--n 2000] [--dest DIR]

Builds the FMUs if needed (pmlm_model.fmus.builder.ensure_fmus) and prints a table of
microseconds per call (best of 5 repeats), using fmpy's list-based wrappers.
"""

from __future__ import annotations

import argparse
import math
import time

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from pmlm_model.core import PlantParams, stable_substep
from pmlm_model.fmus.builder import FMU_NAMES, ensure_fmus

# (input to set, output to get, communication step) per FMU
CASES = {
    "PMLMPlant": ("v", "y", 1e-4),
    "RobustBoundedController": ("y", "v", 1e-4),
    "Trajectory": (None, "y_ref", 1e-4),
    "Disturbance": (None, "F_ext", 1e-4),
}


def _best(fn, n: int, repeats: int = 5) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(n)
        best = min(best, (time.perf_counter() - t0) / n)
    return best * 1e6


def measure(path, n: int) -> dict[str, float]:
    name = path.stem
    d = extract(str(path))
    md = read_model_description(d)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=name, instanceName="bench")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    inp, out, h = CASES[name]
    state = {"t": 0.0}

    def do_step(k):
        t = state["t"]
        for _ in range(k):
            fmu.doStep(t, h)
            t += h
        state["t"] = t

    def set_real(k):
        ref = [vr[inp]]
        for i in range(k):
            fmu.setReal(ref, [0.001 * (i % 7)])

    def get_real(k):
        ref = [vr[out]]
        for _ in range(k):
            fmu.getReal(ref)

    res = {"doStep": _best(do_step, n), "getReal": _best(get_real, n)}
    res["setReal"] = _best(set_real, n) if inp else float("nan")
    fmu.terminate()
    fmu.freeInstance()
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=2000, help="calls per repeat")
    ap.add_argument("--dest", default=None, help="FMU folder (default: the per-user cache)")
    args = ap.parse_args(argv)
    fmus = ensure_fmus(args.dest)
    print(f"{'FMU':<26}{'doStep us':>12}{'setReal us':>12}{'getReal us':>12}   (h = 1e-4 s)")
    for name in FMU_NAMES:
        r = measure(fmus[name], args.n)
        set_txt = "-" if r["setReal"] != r["setReal"] else f"{r['setReal']:.1f}"
        print(f"{name:<26}{r['doStep']:>12.1f}{set_txt:>12}{r['getReal']:>12.1f}")
    h_int = next(v.start for v in read_model_description(str(fmus["PMLMPlant"])).modelVariables
                 if v.name == "h_int")
    sub = min(float(h_int), stable_substep(PlantParams(), 0.0))
    print(f"PMLMPlant doStep includes ceil(h/{sub:.3g} s) = {math.ceil(1e-4 / sub)} RK4 sub-steps "
          f"(h_int = {h_int} s, capped at core.stable_substep).")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
