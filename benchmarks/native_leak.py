#!/usr/bin/env python3
"""Memory per instantiate/free cycle of an FMU on the native binaries, in plain fmpy,
and per ``pmlm run`` in one process.

    python benchmarks/native_leak.py [--n 1000] [--fmu Trajectory] [--fmi 2|3]
        [--binary FILE]
    python benchmarks/native_leak.py --runs [--n 1000]

Each cycle is what fmpy does for one instance: load the FMU's library, fmi2Instantiate
(fmi3InstantiateCoSimulation), set up, initialise, one step, terminate, free the instance
and unload the library (``freeInstance`` calls ``dlclose``). The FMU is extracted once;
``--binary`` puts another build of the binary into it (e.g. an older one, to compare).
Prints the resident set size growth per cycle over the last ``--n`` cycles (after 50 to
warm up) and how many adapter classes are alive after ``gc.collect()``: with the adapter
kept in ``sys.modules`` (one module per adapter text) that is one per standard, whatever
the number of loads.

``--runs``: the whole command instead, ``pmlm run quickstart --stop 0.01 --no-plots``
through ``pmlm_model.cli.main`` in this process (the FMUs unpacked and loaded, the
co-simulation, the result folder written and replaced), ``--n`` times after 50 to warm
up: the RSS growth per run.
"""

from __future__ import annotations

import argparse
import gc
import os
import shutil
import sys
import tempfile
import zipfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

WARMUP = 50


def rss_kib() -> float:
    """The resident set size of this process (KiB), after glibc's malloc_trim(0) has given
    back what the allocator keeps of freed memory (free memory held is not a leak)."""
    if sys.platform == "linux":
        import ctypes

        ctypes.CDLL(None).malloc_trim(0)
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1024


def adapter_classes() -> int:
    """The adapter's instance classes alive (after gc.collect()): those named Instance,
    Fmi2Instance or Fmi3Instance with a ``drain`` method (older binaries ran the adapter in
    a bare namespace, so its module name says nothing)."""
    gc.collect()
    return sum(1 for o in gc.get_objects() if isinstance(o, type)
               and o.__name__ in ("Instance", "Fmi2Instance", "Fmi3Instance")
               and hasattr(o, "drain"))


def growth(one, n: int) -> float:
    """Call ``one`` WARMUP + n times; the RSS growth per call over the n (KiB)."""
    for _ in range(WARMUP):
        one()
    gc.collect()
    before = rss_kib()
    for _ in range(n):
        one()
    gc.collect()
    return (rss_kib() - before) / n


def build(fmi: str, dest: Path) -> dict[str, Path]:
    from pmlm_model.fmus.builder import FMU_NAMES, build_fmus

    return dict(zip(FMU_NAMES, build_fmus(dest=dest, fmi=f"{fmi}.0")))


def cycles(where: Path, fmi: str, n: int) -> tuple[float, int]:
    """Run WARMUP + n cycles; (RSS growth per cycle over the n in KiB, adapter classes)."""
    from fmpy import read_model_description

    md = read_model_description(str(where))
    ident = md.coSimulation.modelIdentifier
    if fmi == "3":
        from fmpy.fmi3 import FMU3Slave as Cls
    else:
        from fmpy.fmi2 import FMU2Slave as Cls

    def one() -> None:
        s = Cls(guid=md.guid, unzipDirectory=str(where), modelIdentifier=ident,
                instanceName="leak")
        s.instantiate()
        if fmi == "3":
            s.enterInitializationMode(startTime=0.0)
        else:
            s.setupExperiment(startTime=0.0)
            s.enterInitializationMode()
        s.exitInitializationMode()
        s.doStep(0.0, 1e-3)
        s.terminate()
        s.freeInstance()

    return growth(one, n), adapter_classes()


def runs(n: int, out: Path) -> float:
    """WARMUP + n in-process ``pmlm run``s; the RSS growth per run over the n (KiB)."""
    from pmlm_model.cli import main as pmlm

    argv = ["run", "quickstart", "--stop", "0.01", "--no-plots", "--quiet", "--out", str(out)]

    def one() -> None:
        if pmlm(argv) != 0:
            raise SystemExit(f"pmlm {' '.join(argv)} failed")

    return growth(one, n)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--runs", action="store_true", help="per pmlm run in one process")
    ap.add_argument("--fmu", default="Trajectory")
    ap.add_argument("--fmi", choices=("2", "3"), default="2")
    ap.add_argument("--binary", type=Path, help="another build of the native binary")
    args = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="pmlm_leak_"))
    if args.runs:
        try:
            growth = runs(args.n, tmp / "quickstart")
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        print(f"pmlm run quickstart --stop 0.01: RSS {growth:+.2f} KiB per run over {args.n} "
              f"runs in one process (after {WARMUP})")
        return 0
    try:
        fmus = build(args.fmi, tmp / "fmus")
        fmu = next(p for name, p in fmus.items() if name.endswith(args.fmu))
        where = tmp / "x"
        with zipfile.ZipFile(fmu) as zf:
            zf.extractall(where)
        if args.binary is not None:
            plat = "x86_64-linux" if args.fmi == "3" else "linux64"
            shutil.copyfile(args.binary, where / "binaries" / plat / f"{fmu.stem}.so")
        growth, classes = cycles(where, args.fmi, args.n)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"FMI {args.fmi}.0 {fmu.stem}: RSS {growth:+.2f} KiB per instantiate/free cycle "
          f"over {args.n} cycles (after {WARMUP}); adapter classes alive: {classes}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
