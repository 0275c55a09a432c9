#!/usr/bin/env python3
"""Cost of a rollback and of a whole communication step of each PMLM FMU, raw ctypes.

    python benchmarks/fmu_state_calls.py [--n 1000] [DIR ...]

For each FMU folder given (default: the current build, pmlm_model.fmus.builder.ensure_fmus;
folders given are used as they are, never rebuilt) and each FMU, in microseconds of
process CPU time per call (best of 5 repeats, folders interleaved so that they are
measured side by side on a shared machine):

- ``rollback``: fmi2GetFMUstate + fmi2SetFMUstate + fmi2FreeFMUstate, what a
  variable-step or iterating master does per attempt;
- ``reuse``: fmi2GetFMUstate into the state of the attempt before (updated in place,
  FMI 2.0 section 2.1.8) + fmi2SetFMUstate, no free: what pmlm's master does per attempt
  with the FMUs' own binary (``-`` for another binary: pythonfmu 0.7.0's leaks the old
  state);
- ``restore``: fmi2SetFMUstate of one saved state, then fmi2GetReal of every
  output (a rejected step re-reads the outputs);
- ``step``: fmi2SetReal of every input (a new value each time), fmi2DoStep
  (h = 1e-4 s) and fmi2GetReal of every Real output, a master's per-step work.
"""

from __future__ import annotations

import argparse
import ctypes
import time
from pathlib import Path

from fmpy import extract, platform, read_model_description, sharedLibraryExtension
from fmpy.fmi2 import FMU2Slave

NAMES = ("PMLMPlant", "RobustBoundedController", "Trajectory", "Disturbance")
COLUMNS = ("rollback", "reuse", "restore", "step")
H = 1e-4


class Bench:
    """One initialised instance with its raw functions and ctypes buffers."""

    def __init__(self, path: Path) -> None:
        d = extract(str(path))
        md = read_model_description(d)
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=d,
                             modelIdentifier=md.coSimulation.modelIdentifier,
                             instanceName="bench")
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self.c = self.fmu.component
        f = self.fmu._functions
        self.get_state, self.set_state = f["fmi2GetFMUstate"], f["fmi2SetFMUstate"]
        self.free_state, self.do = f["fmi2FreeFMUstate"], f["fmi2DoStep"]
        self.get, self.set = f["fmi2GetReal"], f["fmi2SetReal"]
        ins = [v.valueReference for v in md.modelVariables if v.causality == "input"]
        outs = [v.valueReference for v in md.modelVariables
                if v.causality == "output" and v.type == "Real"]
        self.n_in, self.n_out = len(ins), len(outs)
        self.in_vr = (ctypes.c_uint * self.n_in)(*ins)
        self.in_buf = (ctypes.c_double * self.n_in)()
        self.out_vr = (ctypes.c_uint * self.n_out)(*outs)
        self.out_buf = (ctypes.c_double * self.n_out)()
        self.t = 0.0
        from pmlm_model.fmus.native import is_native_binary

        self.native = is_native_binary(Path(d, "binaries", platform,
                                            md.coSimulation.modelIdentifier
                                            + sharedLibraryExtension))

    def rollback(self, n: int) -> None:
        st = ctypes.c_void_p()
        for _ in range(n):
            self.get_state(self.c, ctypes.byref(st))
            self.set_state(self.c, st)
            self.free_state(self.c, ctypes.byref(st))

    def reuse(self, n: int) -> None:
        st = ctypes.c_void_p()
        ref = ctypes.byref(st)
        for _ in range(n):
            self.get_state(self.c, ref)
            self.set_state(self.c, st)
        self.free_state(self.c, ref)

    def restore(self, n: int) -> None:
        st = ctypes.c_void_p()
        self.get_state(self.c, ctypes.byref(st))
        for _ in range(n):
            self.set_state(self.c, st)
            self.get(self.c, self.out_vr, self.n_out, self.out_buf)
        self.free_state(self.c, ctypes.byref(st))

    def step(self, n: int) -> None:
        t, buf = self.t, self.in_buf
        for i in range(n):
            for j in range(self.n_in):
                buf[j] = 1e-3 * (i % 7)
            if self.n_in:
                self.set(self.c, self.in_vr, self.n_in, buf)
            self.do(self.c, t, H, 1)
            t += H
            self.get(self.c, self.out_vr, self.n_out, self.out_buf)
        self.t = t

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()


def _time(fn, n: int) -> float:
    """CPU time of this process per call (less disturbed by other load than wall time)."""
    t0 = time.process_time()
    fn(n)
    return (time.process_time() - t0) / n * 1e6


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000, help="calls per repeat")
    ap.add_argument("dirs", nargs="*", help="FMU folders (default: the current build)")
    args = ap.parse_args(argv)
    if args.dirs:
        folders = {Path(d).name: {n: Path(d) / f"{n}.fmu" for n in NAMES} for d in args.dirs}
    else:
        from pmlm_model.fmus.builder import ensure_fmus

        folders = {"current": ensure_fmus()}
    benches = {(f, n): Bench(p[n]) for f, p in folders.items() for n in NAMES}
    best: dict[tuple[str, str, str], float] = {}
    for _ in range(5):
        for key, b in benches.items():
            for what in COLUMNS:
                if what == "reuse" and not b.native:
                    continue
                us = _time(getattr(b, what), args.n)
                k = (*key, what)
                best[k] = min(best.get(k, us), us)
    print(f"{'FMU':<25}{'folder':<18}" + "".join(f"{w:>10}" for w in COLUMNS)
          + "   (us of CPU per call, best of 5)")
    for n in NAMES:
        for f in folders:
            row = [best.get((f, n, w)) for w in COLUMNS]
            print(f"{n:<25}{f:<18}" + "".join(f"{'-':>10}" if x is None else f"{x:>10.1f}"
                                              for x in row))
    for b in benches.values():
        b.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
