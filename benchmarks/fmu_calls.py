#!/usr/bin/env python3
"""Per-call cost of fmi2SetReal, fmi2DoStep and fmi2GetReal of each PMLM FMU, as the master calls.

    python benchmarks/fmu_calls.py [--n 2000] [--repeats 5] [--no-pythonfmu] [DIR ...]

For each FMU folder given (default: the current build, pmlm_model.fmus.builder.ensure_fmus;
folders given are used as they are, never rebuilt) and, unless ``--no-pythonfmu``, a copy
of it with pythonfmu 0.7.0's own linux64 binary in place of the shipped one (what the
win64 FMUs run on), each FMU is initialised and called through the master's binding
(cosim/fmi/cs_instance.py ``CSInstance``: the raw fmi2 functions bound to the instance) with
preallocated ctypes buffers, as the coupling calls them:

- ``setReal``: every input the standard loop connects (a new value each call);
- ``doStep``: h = 1e-4 s (the plant's includes its RODAS3 sub-steps);
- ``getReal``: every output the standard loop reads (the same point again: the call's
  cost; the first read at a new point also computes what is not computed yet);
- ``floor``: fmi2GetRealStatus, a call that does not reach Python (ctypes alone);
- ``step``: setReal + doStep + getReal in turn, a master's per-step work on this FMU.

A folder of compiled FMUs (``pmlm build --native --dest DIR``) and one of Python FMUs,
given with ``--no-pythonfmu``, compare the two kinds (benchmarks/native_speed.py, part 1).

Microseconds of process CPU time per call (less disturbed than wall time by other load on
a shared machine), median of ``--repeats``; in each repeat every (folder, FMU) is measured
in turn, so that the columns are side by side.
"""

from __future__ import annotations

import argparse
import ctypes
import statistics
import sys
import tempfile
import time
from pathlib import Path

from fmpy import extract

sys.path.insert(0, str(Path(__file__).resolve().parent))

NAMES = ("PMLMPlant", "RobustBoundedController", "Trajectory", "Disturbance")
CALLS = ("setReal", "doStep", "getReal", "floor", "step")
H = 1e-4


def loop_variables(name: str) -> tuple[list[str], list[str]]:
    """(inputs set, outputs read) of FMU type ``name`` in the standard closed loop."""
    from pmlm_model.cosim.scenario.fmu_types import STANDARD_LOOP

    ins = [i for _, _, dst, i in STANDARD_LOOP if dst == name]
    outs = list(dict.fromkeys(o for src, o, _, _ in STANDARD_LOOP if src == name))
    return ins, outs


class Calls:
    """One initialised instance, its raw functions and ctypes buffers."""

    def __init__(self, path: Path, name: str) -> None:
        from pmlm_model.cosim.fmi.cs_instance import CSInstance
        from pmlm_model.cosim.fmi.fmu_log import FmuLog

        self.slave = CSInstance("bench", name, path, extract(str(path)), FmuLog())
        self.slave.instantiate()
        self.slave.initialize(0.0, 1e9)
        vr = {n: v.valueReference for n, v in self.slave.vars.items()}
        self.set, self.do, self.get = self.slave.set_real, self.slave.do_step, \
            self.slave.get_real
        self.c = self.slave._c
        self.status = self.slave._functions["fmi2GetRealStatus"]
        ins, outs = loop_variables(name)
        self.n_in, self.n_out = len(ins), len(outs)
        self.in_vr = (ctypes.c_uint * self.n_in)(*(vr[n] for n in ins))
        self.in_buf = (ctypes.c_double * self.n_in)()
        self.out_vr = (ctypes.c_uint * self.n_out)(*(vr[n] for n in outs))
        self.out_buf = (ctypes.c_double * self.n_out)()
        self.t = 0.0

    def setReal(self, n: int) -> float:  # noqa: N802 - the FMI name
        if not self.n_in:
            return float("nan")
        set_, vr, k, buf = self.set, self.in_vr, self.n_in, self.in_buf
        t0 = time.process_time()
        for i in range(n):
            buf[0] = 1e-3 * (i % 7)
            set_(vr, k, buf)
        return time.process_time() - t0

    def doStep(self, n: int) -> float:  # noqa: N802
        do, t = self.do, self.t
        t0 = time.process_time()
        for _ in range(n):
            do(t, H, 1)
            t += H
        cpu = time.process_time() - t0
        self.t = t
        return cpu

    def getReal(self, n: int) -> float:  # noqa: N802
        get, vr, k, buf = self.get, self.out_vr, self.n_out, self.out_buf
        t0 = time.process_time()
        for _ in range(n):
            get(vr, k, buf)
        return time.process_time() - t0

    def step(self, n: int) -> float:
        set_, do, get, t = self.set, self.do, self.get, self.t
        in_vr, n_in, in_buf = self.in_vr, self.n_in, self.in_buf
        vr, k, buf = self.out_vr, self.n_out, self.out_buf
        t0 = time.process_time()
        for i in range(n):
            if n_in:
                in_buf[0] = 1e-3 * (i % 7)
                set_(in_vr, n_in, in_buf)
            do(t, H, 1)
            t += H
            get(vr, k, buf)
        cpu = time.process_time() - t0
        self.t = t
        return cpu

    def floor(self, n: int) -> float:
        status, c = self.status, self.c
        value = ctypes.c_double()
        ref = ctypes.byref(value)
        t0 = time.process_time()
        for _ in range(n):
            status(c, 2, ref)  # fmi2LastSuccessfulTime
        return time.process_time() - t0

    def close(self) -> None:
        self.slave.close()


def folders_to_measure(dirs: list[str], pythonfmu: bool, tmp: Path) -> dict[str, dict]:
    """label -> {FMU name -> path}: the folders, and their copies on pythonfmu's binary."""
    if dirs:
        folders = {Path(d).name: {n: Path(d) / f"{n}.fmu" for n in NAMES} for d in dirs}
    else:
        from pmlm_model.fmus.builder import ensure_fmus

        folders = {"shipped": ensure_fmus()}
    if pythonfmu:
        import soak

        stock = soak.wrapper_binary("pythonfmu")
        for label, paths in list(folders.items()):
            dest = tmp / f"{label}_pythonfmu"
            dest.mkdir()
            folders[f"{label}, pythonfmu bin"] = {
                n: soak.with_wrapper(p, stock, dest) for n, p in paths.items()}
    return folders


def measure(folders: dict[str, dict], n: int, repeats: int) -> dict[tuple, float]:
    """(folder, FMU, call) -> median us of CPU per call."""
    insts = {(f, name): Calls(paths[name], name) for f, paths in folders.items()
             for name in NAMES}
    samples: dict[tuple, list[float]] = {}
    for _ in range(repeats):
        for (f, name), inst in insts.items():
            for call in CALLS:
                us = getattr(inst, call)(n) / n * 1e6
                samples.setdefault((f, name, call), []).append(us)
    for inst in insts.values():
        inst.close()
    return {k: statistics.median(v) for k, v in samples.items()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=2000, help="calls per repeat")
    ap.add_argument("--repeats", type=int, default=5, help="repeats (median)")
    ap.add_argument("--no-pythonfmu", action="store_true",
                    help="do not measure copies on pythonfmu's own binary")
    ap.add_argument("dirs", nargs="*", help="FMU folders (default: the current build)")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="pmlm_fmu_calls_") as tmp:
        folders = folders_to_measure(args.dirs, not args.no_pythonfmu, Path(tmp))
        res = measure(folders, args.n, args.repeats)
    width = max(len(f) for f in folders) + 2
    print(f"us of CPU per call, median of {args.repeats} x {args.n} calls (h = {H:g} s)")
    print(f"{'FMU':<25}{'folder':<{width}}" + "".join(f"{c:>9}" for c in CALLS))
    for name in NAMES:
        for f in folders:
            row = [res[(f, name, c)] for c in CALLS]
            print(f"{name:<25}{f:<{width}}"
                  + "".join(f"{x:>9.2f}" if x == x else f"{'-':>9}" for x in row))

    def total(f: str, call: str) -> float:
        return sum(x for n in NAMES if (x := res[(f, n, call)]) == x)

    for f in folders:
        print(f"{'all four (sum)':<25}{f:<{width}}"
              + "".join(f"{total(f, c):>9.2f}" for c in CALLS))
    base = next(iter(folders))
    for f in list(folders)[1:]:
        print(f"{f} / {base}: " + ", ".join(f"{c} {total(f, c) / total(base, c):.2f}x"
                                             for c in ("setReal", "doStep", "getReal", "step")))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
