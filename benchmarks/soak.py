#!/usr/bin/env python3
"""Process-exit soak and valgrind check of the FMUs' native wrapper.

    python benchmarks/soak.py [--n 300] [--jobs 2] [--binary native|pythonfmu]
    python benchmarks/soak.py --valgrind [--binary native|pythonfmu]

Builds the four FMUs (``pmlm_model.fmus.builder.build_fmus``) into a temporary folder with
the chosen linux64 wrapper in them (``native``: the binary shipped in
pmlm_model/fmus/native/; ``pythonfmu``: the installed pythonfmu's prebuilt one), plus the
quickstart container FMU (``pmlm_model.interop.container``), then:

- soak: runs N short processes, round-robin over the kinds below, and counts the
  abnormal exits (non-zero status, a signal such as SIGABRT, or a glibc heap
  message on stderr) per kind;
- ``--valgrind``: runs each kind once under ``PYTHONMALLOC=malloc valgrind`` and
  counts the invalid reads, writes and frees in which the FMU binary takes part
  (on the faulting stack or on the stack that freed the block).

Kinds: ``simulate:<FMU>`` (a plain script: fmpy.simulate_fmu with its inputs, write
a CSV, end), ``run`` (``pmlm run scenarios/quickstart.toml --fmu-dir DIR``, the
closed loop through our master), ``container`` (simulate_fmu of the container FMU).
"""

from __future__ import annotations

import argparse
import collections
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from xml.etree import ElementTree as ET

REPO = Path(__file__).resolve().parent.parent
NAMES = ("PMLMPlant", "RobustBoundedController", "Trajectory", "Disturbance")
KINDS = (*(f"simulate:{n}" for n in NAMES), "run", "container")
STOP = 0.05
#: what glibc prints when it detects heap corruption (then it aborts)
HEAP_MESSAGE = re.compile(r"corrupted|double free|free\(\): |malloc\(\): |munmap_chunk")
INVALID = ("InvalidRead", "InvalidWrite", "InvalidFree", "MismatchedFree")


# -- FMUs with a chosen wrapper binary ------------------------------------------------


def wrapper_binary(which: str) -> Path:
    """The linux64 wrapper: ``native`` (pmlm_model/fmus/native) or ``pythonfmu`` (prebuilt)."""
    if which == "native":
        from pythonfmu import __version__

        from pmlm_model.fmus.native import wrapper_binaries

        found = [f for f, plat, _ in wrapper_binaries(__version__) if plat == "linux64"]
        if not found:
            raise RuntimeError(f"pmlm_model/fmus/native has no linux64 wrapper for pythonfmu "
                               f"{__version__}: rebuild it "
                               f"(python -m pmlm_model.fmus.native.build_wrapper)")
        return found[0]
    import pythonfmu

    return Path(pythonfmu.__file__).parent / "resources/binaries/linux64/libpythonfmu-export.so"


def with_wrapper(fmu: Path, binary: Path, dest: Path) -> Path:
    """``fmu`` copied to ``dest`` with binaries/linux64/<id>.so = ``binary`` (as pythonfmu
    ships the wrapper: renamed to the model identifier). A plain copy if it already is."""
    name = fmu.stem
    member = f"binaries/linux64/{name}.so"
    data = binary.read_bytes()
    out = dest / fmu.name
    with zipfile.ZipFile(fmu) as zi:
        if zi.read(member) == data:
            shutil.copyfile(fmu, out)
            return out
        with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zo:
            for info in zi.infolist():
                zo.writestr(info, data if info.filename == member else zi.read(info))
    return out


def check_wrapper(paths: dict[str, Path], binary: Path) -> None:
    """Raise unless every FMU still holds ``binary`` (``pmlm run`` rebuilds stale FMUs in
    its --fmu-dir with the build's own wrapper, e.g. if fmu_src/ changed meanwhile)."""
    data = binary.read_bytes()
    for name in NAMES:
        with zipfile.ZipFile(paths[name]) as zf:
            if zf.read(f"binaries/linux64/{name}.so") != data:
                raise SystemExit(f"{paths[name]} no longer holds {binary}: rebuilt meanwhile?")


def prepare(work: Path, which: str) -> dict[str, Path]:
    """Build the four FMUs with the chosen wrapper and the quickstart container into work/."""
    from pmlm_model.cosim.scenario.scenario_file import load_scenario
    from pmlm_model.fmus.builder import build_fmus
    from pmlm_model.interop.container import build_container

    built = work / "built"
    fmus_dir = work / "fmus"
    fmus_dir.mkdir(parents=True, exist_ok=True)
    binary = wrapper_binary(which)
    paths = {p.stem: with_wrapper(p, binary, fmus_dir) for p in build_fmus(dest=built)}
    sc = load_scenario(REPO / "scenarios" / "quickstart.toml").with_overrides(stop=STOP)
    paths["container"] = build_container(sc, paths, work / "quickstart_closed_loop.fmu")
    return paths


# -- the child processes ------------------------------------------------------------------


def child_simulate(fmu: str, out_csv: str) -> None:
    """What a user's script does: simulate_fmu with every input driven, write a CSV, end."""
    import numpy as np
    from fmpy import read_model_description, simulate_fmu
    from fmpy.util import write_csv

    md = read_model_description(fmu)
    inputs = [v.name for v in md.modelVariables if v.causality == "input"]
    t = np.linspace(0.0, STOP, 51)
    signal = None
    if inputs:
        signal = np.zeros(t.size, dtype=[("time", float)] + [(n, float) for n in inputs])
        signal["time"] = t
        for k, n in enumerate(inputs):  # v = 10 sin(2 pi 5 t) V for the plant
            signal[n] = (10.0 if n == "v" else 0.01) * np.sin(2 * math.pi * 5 * t + k)
    res = simulate_fmu(fmu, stop_time=STOP, step_size=1e-3, input=signal, output_interval=1e-3)
    write_csv(out_csv, res)


def command(kind: str, paths: dict[str, Path], out: Path) -> list[str]:
    py = sys.executable
    if kind == "run":
        pmlm = shutil.which("pmlm", path=str(Path(py).parent)) or shutil.which("pmlm")
        return [pmlm, "run", str(REPO / "scenarios" / "quickstart.toml"),
                "--fmu-dir", str(paths["PMLMPlant"].parent), "--out", str(out), "--stop",
                str(STOP), "--quiet", "--no-plots"]
    fmu = paths["container"] if kind == "container" else paths[kind.split(":", 1)[1]]
    return [py, str(Path(__file__).resolve()), "--child", str(fmu), str(out / "result.csv")]


def classify(rc: int, stderr: str) -> str:
    """ok, or why the process ended abnormally."""
    if rc < 0:
        return f"signal {-rc}"
    if rc != 0:
        return f"exit {rc}"
    if HEAP_MESSAGE.search(stderr):
        return "heap message"
    return "ok"


def run_one(kind: str, paths: dict[str, Path], work: Path, i: int,
            prefix: tuple[str, ...] = (), env: dict | None = None) -> tuple[str, str, str]:
    out = work / "out" / f"{i:05d}"
    out.mkdir(parents=True, exist_ok=True)
    p = subprocess.run([*prefix, *command(kind, paths, out)], capture_output=True, text=True,
                       cwd=out, env=env, timeout=1800)
    verdict = classify(p.returncode, p.stderr)
    if verdict == "ok" and kind != "run" and not (out / "result.csv").is_file():
        verdict = "no result"
    if verdict == "ok":
        shutil.rmtree(out, ignore_errors=True)
    return kind, verdict, p.stderr[-400:]


def soak(paths: dict[str, Path], work: Path, n: int, jobs: int) -> dict[str, collections.Counter]:
    """Run n processes round-robin over KINDS; verdict counts per kind."""
    counts = {k: collections.Counter() for k in KINDS}
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        futures = [pool.submit(run_one, KINDS[i % len(KINDS)], paths, work, i) for i in range(n)]
        for f in futures:
            kind, verdict, err = f.result()
            counts[kind][verdict] += 1
            if verdict != "ok":
                print(f"  {kind}: {verdict}: {err.strip().splitlines()[-1:]}", flush=True)
    return counts


# -- valgrind -----------------------------------------------------------------------------


def valgrind_errors(xml_file: Path) -> list[dict]:
    """Invalid accesses/frees in a valgrind XML log in which an FMU binary takes part."""
    found = []
    for err in ET.parse(xml_file).getroot().iter("error"):
        if err.findtext("kind") not in INVALID:
            continue
        stacks = [[(fr.findtext("fn") or "?", fr.findtext("obj") or "")
                   for fr in st.iter("frame")] for st in err.findall("stack")]
        if any("/binaries/linux64/" in obj for st in stacks for _, obj in st):
            what = err.findtext("what") or err.findtext("xwhat/text") or ""
            found.append({"kind": err.findtext("kind"), "what": what,
                          "at": [fn for fn, _ in stacks[0][:4]],
                          "freed_by": [fn for fn, _ in stacks[1][:6]] if len(stacks) > 1 else []})
    return found


def run_valgrind(kind: str, paths: dict[str, Path], work: Path, i: int) -> tuple[str, list]:
    """One process of ``kind`` under valgrind; (exit verdict, FMU-related invalid accesses)."""
    valgrind = shutil.which("valgrind")
    if valgrind is None:
        raise SystemExit("valgrind is not installed (apt-get install valgrind)")
    xml = work / f"valgrind_{i:03d}.xml"
    env = {**os.environ, "PYTHONMALLOC": "malloc"}
    # addressability only (invalid reads, writes and frees): no leak search, no
    # definedness tracking, which would only slow down the Python process a lot
    prefix = (valgrind, "--xml=yes", f"--xml-file={xml}", "--num-callers=40",
              "--leak-check=no", "--undef-value-errors=no", "--child-silent-after-fork=yes")
    _, verdict, err = run_one(kind, paths, work, i, prefix, env)
    if verdict != "ok":
        print(f"  {kind} under valgrind: {verdict}: {err.strip()[-300:]}", flush=True)
    return verdict, valgrind_errors(xml)


# -- command line ---------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=300, help="number of processes (soak)")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--binary", choices=("native", "pythonfmu"), default="native")
    ap.add_argument("--valgrind", action="store_true", help="one valgrind run per kind")
    ap.add_argument("--child", nargs=2, metavar=("FMU", "CSV"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        child_simulate(*args.child)
        return 0
    with tempfile.TemporaryDirectory(prefix="pmlm_soak_") as tmp:
        work = Path(tmp)
        paths = prepare(work, args.binary)
        print(f"wrapper: {args.binary} ({wrapper_binary(args.binary)})")
        if args.valgrind:
            bad = 0
            for i, kind in enumerate(KINDS):
                t0 = time.perf_counter()
                verdict, errs = run_valgrind(kind, paths, work, i)
                check_wrapper(paths, wrapper_binary(args.binary))
                bad += len(errs)
                print(f"{kind:34s} exit {verdict:10s} FMU invalid accesses {len(errs)} "
                      f"({time.perf_counter() - t0:.0f} s)")
                for e in errs[:3]:
                    print(f"    {e['kind']}: {e['what']} at {e['at']} freed by {e['freed_by']}")
            return 1 if bad else 0
        t0 = time.perf_counter()
        counts = soak(paths, work, args.n, args.jobs)
        check_wrapper(paths, wrapper_binary(args.binary))
        total = sum(sum(c.values()) - c["ok"] for c in counts.values())
        print(f"{args.n} processes in {time.perf_counter() - t0:.0f} s, {args.jobs} at a time; "
              f"abnormal exits: {total}")
        for kind, c in counts.items():
            rest = ", ".join(f"{v} {k}" for k, v in sorted(c.items()) if k != "ok")
            print(f"  {kind:34s} {c['ok']:4d} ok  {rest}")
        return 1 if total else 0


if __name__ == "__main__":
    raise SystemExit(main())
