#!/usr/bin/env python3
"""The compiled FMUs (``pmlm build --native``) against their Python twins, side by side.

    python benchmarks/native_speed.py [--repeats 3] [--parts P,...] [--stop 25]
        [--chost-python] [--n 2000] [--samples 50] [--campaign-repeats 1]

Both kinds are built into a temp folder first (``pmlm build --native --dest`` and
``pmlm build --dest``, what a user does), then, each part alternating native and Python
in every repeat (medians), in one sitting:

- ``calls``: fmu_calls.py's raw-FMI per-call costs (setReal, doStep, getReal, the ctypes
  floor, a master's step) of each native FMU against its Python twin;
- ``chost``: the paper's loop (paper_exp_sine_constrained, the Sec. V-B experiment the
  board ran at 0.1 ms: plant, controller, trajectory, disturbance in the standard loop;
  0.1 ms fixed step, Jacobi, ``--stop`` s: 250,000 steps for 25 s) in a plain C host on the
  native FMUs (benchmarks/paper_loop.c, no Python in the process), as a real-time factor
  (simulated s / wall s); with ``--chost-python`` the same host on the Python FMUs too.
  (paper_sim_sine_constrained, whose sine peaks 1 mm from the bound, leaves the bound at
  5.18 s at a fixed 0.1 ms step, Jacobi or Gauss-Seidel: its step is below h_stable only
  with the variable-step algorithms, docs/design.md 'Sampled-data stability near the
  bound');
- ``master``: the same loop through ``pmlm run --algorithm jacobi --step 1e-4 --stop S
  --fmu-dir DIR``, native against Python: the master's run time (summary.json's
  wall_time_s, the monolithic reference's time not included), the command's wall, and
  the CPU time of the same run in this process (``run_scenario``, what ``pmlm run``
  calls); timeseries.csv of the two compared byte for byte;
- ``campaign``: one stress sample (``pmlm campaign stress_sine_02mm_constrained --replay
  0``) and a ``--samples`` stress pair (the scenario and its versus,
  stress_sine_02mm_unconstrained) through ``pmlm campaign --workers 0`` (one process, one
  core), native against Python: wall time of the command, per-sample cost, and the rows
  of samples.csv and versus.csv compared (all columns but ``wall_s``); ``--samples 1000``
  is the 1,000-sample pair (about 30 min on the Python FMUs here).

Timings on a shared machine are noisy: the ratios of one sitting are the figures to
compare; the process CPU time (``--workers 0``: all in one process) is printed beside
the wall time.
"""

from __future__ import annotations

import argparse
import csv
import json
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
LOOP_C = Path(__file__).resolve().parent / "paper_loop.c"
sys.path.insert(0, str(Path(__file__).resolve().parent))

PAPER = "paper_exp_sine_constrained"
STRESS = "stress_sine_02mm_constrained"
KINDS = ("native", "python")
PARTS = ("calls", "chost", "master", "campaign")


def pmlm(*args) -> list[str]:
    return [sys.executable, "-m", "pmlm_model.cli", *map(str, args)]


def build(dest: Path) -> dict[str, Path]:
    """kind -> folder of the four FMUs of that kind, built with ``pmlm build``."""
    out = {"native": dest / "native", "python": dest / "python"}
    for kind, folder in out.items():
        cmd = pmlm("build", *(["--native"] if kind == "native" else []), "--dest", folder)
        subprocess.run(cmd, check=True, capture_output=True, cwd=ROOT, timeout=600)
    return out


def compile_loop(dest: Path) -> Path:
    """benchmarks/paper_loop.c built with the compiler of the compiled FMUs (-O2)."""
    import fmpy

    from pmlm_model.fmus import compiled

    cc = compiled.compiler()
    if cc is None:
        raise SystemExit("native_speed: no C compiler (set CC, or install ziglang, cc or gcc)")
    exe = dest / "paper_loop"
    inc = Path(fmpy.__file__).parent / "c-code"
    subprocess.run([*cc, "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", f"-I{inc}",
                    str(LOOP_C), "-ldl", "-lm", "-o", str(exe)], check=True, timeout=300)
    return exe


def loop_scenario(stop: float | None = None, name: str = PAPER):
    """The scenario ``name`` with a 0.1 ms fixed step, Jacobi (and ``stop``)."""
    from pmlm_model.cosim.scenario.scenario_file import load_scenario, resolve_scenario

    over = {"step": 1e-4, "algorithm": "jacobi"}
    if stop is not None:
        over["stop"] = stop
    return load_scenario(resolve_scenario(name)).with_overrides(**over)


def loop_spec(sc, folder: Path, unzip: Path) -> str:
    """paper_loop.c's SPEC text of scenario ``sc`` on the FMUs in ``folder`` (unzipped
    under ``unzip``): the master's instances, parameters, stepping order (its
    Gauss-Seidel order, as jacobi_step uses it), links and, as printed columns, every
    Real output in timeseries.csv's column order."""
    from pmlm_model.cosim.engine.plan import gauss_seidel_order
    from pmlm_model.cosim.engine.system import System

    types = {inst.type for inst in sc.fmus.values()}
    system = System(sc, {t: folder / f"{t}.fmu" for t in types})
    inst = system.instances
    names = list(inst)
    lines = []
    for name, s in inst.items():
        d = unzip / s.type
        if not d.exists():
            with zipfile.ZipFile(s.path) as zf:
                zf.extractall(d)
        if any(c.isspace() for c in str(d)):
            raise SystemExit(f"native_speed: paper_loop needs a folder without spaces: {d}")
        md = s.md
        lines.append(f"fmu {name} {d} {md.coSimulation.modelIdentifier} {md.guid}")
        for p, v in sc.fmus[name].parameters.items():
            var = s.vars[p]
            if var.type == "Real":
                lines.append(f"real {var.valueReference} {float(v)!r}")
            elif var.type in ("Integer", "Enumeration"):
                lines.append(f"integer {var.valueReference} {int(v)}")
            elif var.type == "Boolean":
                lines.append(f"boolean {var.valueReference} {1 if v else 0}")
            else:
                lines.append(f"string {var.valueReference} {v}")
    lines.append("order " + " ".join(str(names.index(n))
                                     for n in gauss_seidel_order(sc, inst)))
    for c in sc.connections:
        lines.append(f"link {names.index(c.dst)} {inst[c.dst].vr(c.dst_var)} "
                     f"{names.index(c.src)} {inst[c.src].vr(c.src_var)}")
    for i, s in enumerate(inst.values()):
        lines += [f"record {i} {s.vr(o)}" for o in s.outputs]
    ex = sc.experiment
    lines.append(f"experiment {ex.start!r} {ex.stop!r} {ex.step!r} {ex.n_steps} "
                 f"{ex.decimation}")
    return "\n".join(lines) + "\n"


def run_loop(exe: Path, spec: Path) -> tuple[str, dict[str, float]]:
    """(stdout rows, {wall, cpu, rtf, us_step}) of one paper_loop run."""
    p = subprocess.run([str(exe), str(spec)], capture_output=True, text=True, timeout=3600)
    if p.returncode != 0:
        raise SystemExit(f"native_speed: paper_loop exited {p.returncode}: {p.stderr[-2000:]}")
    last = p.stderr.strip().splitlines()[-1]
    words = last.replace(",", " ").replace("(", " ").replace(")", " ").split()
    fig = {"wall": float(words[words.index("wall") + 1]),
           "cpu": float(words[words.index("CPU") + 1]),
           "rtf": float(words[words.index("factor") + 1]),
           "us_step": float(words[words.index("us") - 1])}
    return p.stdout, fig


def part_calls(folders: dict[str, Path], n: int, repeats: int) -> None:
    import fmu_calls

    res = fmu_calls.measure({k: {m: folders[k] / f"{m}.fmu" for m in fmu_calls.NAMES}
                             for k in KINDS}, n, repeats)
    print(f"\n1. raw FMI, us of CPU per call, median of {repeats} x {n} calls "
          f"(benchmarks/fmu_calls.py)")
    print(f"{'FMU':<25}{'kind':<8}" + "".join(f"{c:>9}" for c in fmu_calls.CALLS))
    for name in fmu_calls.NAMES:
        for k in KINDS:
            row = [res[(k, name, c)] for c in fmu_calls.CALLS]
            print(f"{name:<25}{k:<8}" + "".join(f"{x:>9.2f}" if x == x else f"{'-':>9}"
                                             for x in row))
        a, b = res[("python", name, "step")], res[("native", name, "step")]
        print(f"{'':<25}{'':<8}step: Python / native {a / b:.2f}x")


def part_chost(folders: dict[str, Path], stop: float, repeats: int, python: bool,
               tmp: Path) -> str:
    """Part 2; returns the host's rows on the native FMUs."""
    exe = compile_loop(tmp)
    sc = loop_scenario(stop)
    kinds = KINDS if python else ("native",)
    specs = {}
    for k in kinds:
        specs[k] = tmp / f"loop_{k}.spec"
        specs[k].write_text(loop_spec(sc, folders[k], tmp / f"unzip_{k}"))
    figs: dict[str, list[dict]] = {k: [] for k in kinds}
    rows = {}
    for _ in range(repeats):
        for k in kinds:
            rows[k], fig = run_loop(exe, specs[k])
            figs[k].append(fig)
    n = sc.experiment.n_steps
    print(f"\n2. {PAPER}, 0.1 ms fixed step (Jacobi), {stop:g} s = {n} steps, in the C host "
          f"benchmarks/paper_loop.c, median of {repeats}")
    for k in kinds:
        med = {f: statistics.median(x[f] for x in figs[k]) for f in figs[k][0]}
        print(f"  {k:<7} wall {med['wall']:.3f} s ({med['us_step']:.3f} us/step), CPU "
              f"{med['cpu']:.3f} s: real-time factor {med['rtf']:.1f} "
              f"(CPU {stop / med['cpu']:.1f}) (target >= 20)" if k == "native" else
              f"  {k:<7} wall {med['wall']:.3f} s ({med['us_step']:.3f} us/step), CPU "
              f"{med['cpu']:.3f} s: real-time factor {med['rtf']:.2f}")
    if python:
        print(f"  rows native == Python: {rows['native'] == rows['python']}")
    return rows["native"]


def _pmlm_timed(args: list) -> tuple[float, float, subprocess.CompletedProcess]:
    """(wall s, CPU s of the child) of one pmlm command."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    p = subprocess.run(pmlm(*args), capture_output=True, text=True, cwd=ROOT, timeout=36000)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime
    return wall, cpu, p


def same_rows(host_rows: str, timeseries: Path) -> bool:
    """True if paper_loop's rows are the numbers of a timeseries.csv, bit for bit."""
    with timeseries.open(newline="") as f:
        master = [[float(x) for x in row] for row in list(csv.reader(f))[1:]]
    return [[float(x) for x in ln.split()] for ln in host_rows.splitlines()] == master


def master_cpu(sc, folder: Path) -> float:
    """CPU seconds of this process for ``run_scenario`` (what ``pmlm run`` calls, without
    the monolithic reference and the output files) of ``sc`` on the FMUs in ``folder``."""
    from pmlm_model.cosim.run.master import run_scenario

    paths = {t: folder / f"{t}.fmu" for t in {i.type for i in sc.fmus.values()}}
    c0 = time.process_time()
    res = run_scenario(sc, paths, progress=False)
    cpu = time.process_time() - c0
    if res.error is not None:
        raise SystemExit(f"native_speed: run_scenario on {folder} stopped: {res.error}")
    return cpu


def part_master(folders: dict[str, Path], stop: float, repeats: int, tmp: Path,
                host_rows: str | None = None) -> None:
    """Part 3; ``host_rows``: part 2's rows, compared with the master's on the native FMUs."""
    runs: dict[str, list[tuple[float, float, float, float]]] = {k: [] for k in KINDS}
    sc = loop_scenario(stop)
    for k in KINDS:  # warm-up: the imports and the unpacking of the FMUs, not measured
        master_cpu(loop_scenario(0.01), folders[k])
    for r in range(repeats):
        for k in KINDS:
            out = tmp / f"run_{k}_{r}"
            wall, cpu, p = _pmlm_timed(["run", PAPER, "--algorithm", "jacobi", "--step", "1e-4",
                                        "--stop", stop, "--fmu-dir", folders[k], "--no-plots",
                                        "--quiet", "--out", out])
            summary = json.loads((out / "summary.json").read_text())
            if not summary["completed"]:
                raise SystemExit(f"native_speed: pmlm run on {k} stopped: {p.stderr[-2000:]}")
            runs[k].append((summary["wall_time_s"], master_cpu(sc, folders[k]), wall, cpu))
    same = all((tmp / f"run_native_{r}" / "timeseries.csv").read_bytes()
               == (tmp / f"run_python_{r}" / "timeseries.csv").read_bytes()
               for r in range(repeats))
    n = sc.experiment.n_steps
    med = {k: [statistics.median(x[i] for x in runs[k]) for i in range(4)] for k in KINDS}
    print(f"\n3. pmlm run {PAPER} --algorithm jacobi --step 1e-4 --stop {stop:g} "
          f"({n} steps), median of {repeats}")
    for k in KINDS:
        m = med[k]
        print(f"  {k:<7} master {m[0]:.2f} s wall ({m[0] / n * 1e6:.1f} us/step, real-time "
              f"factor {stop / m[0]:.2f}), {m[1]:.2f} s CPU in process ({m[1] / n * 1e6:.1f} "
              f"us/step); the command {m[2]:.2f} s wall, {m[3]:.2f} s CPU")
    r = [med["python"][i] / med["native"][i] for i in range(4)]
    print(f"  Python / native: master {r[0]:.2f}x wall, {r[1]:.2f}x CPU (target >= 3), the "
          f"command {r[2]:.2f}x wall; timeseries.csv identical: {same}")
    if host_rows is not None:
        print("  the C host's rows (part 2) == pmlm run's on the native FMUs: "
              f"{same_rows(host_rows, tmp / 'run_native_0' / 'timeseries.csv')}")


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return [{k: v for k, v in row.items() if k != "wall_s"} for row in csv.DictReader(f)]


def _campaign_rows(out: Path) -> list:
    files = sorted(out.rglob("*.csv"))
    return [(f.relative_to(out).as_posix(), _rows(f)) for f in files]


def _campaign_wall(out: Path) -> float:
    """Seconds the campaign's samples took (campaign.json's wall_time_s of the scenario and
    of its versus: the command without its start-up)."""
    return sum(json.loads(f.read_text())["wall_time_s"] for f in out.glob("*/campaign.json"))


def _replay(out: Path, p: subprocess.CompletedProcess) -> tuple[float, float, tuple]:
    """(run seconds of the pair and of the sample of STRESS alone: summary.json's
    wall_time_s, (printed rows without the output folder, timeseries.csv bytes)) of one
    ``--replay``."""
    lines = tuple(ln.split(" -> ")[0] for ln in p.stdout.splitlines())
    runs = sorted(out.glob("*/summary.json"))
    walls = {f.parent.name: json.loads(f.read_text())["wall_time_s"] for f in runs}
    series = tuple((f.parent / "timeseries.csv").read_bytes() for f in runs)
    return sum(walls.values()), walls[STRESS], (lines, series)


def part_campaign(folders: dict[str, Path], samples: int, repeats: int, tmp: Path) -> None:
    """Part 4; the CPU per further sample pair is the figure least disturbed by other load
    (the command's start-up and the campaign's fixed costs taken out)."""
    one: dict[str, list[tuple[float, float, float, float]]] = {k: [] for k in KINDS}
    pair: dict[str, list[tuple[float, float, float]]] = {k: [] for k in KINDS}
    rows: dict[str, list] = {}
    replay: dict[str, tuple] = {}
    for r in range(repeats):
        for k in KINDS:
            out = tmp / f"replay_{k}_{r}"
            wall, cpu, p = _pmlm_timed(["campaign", STRESS, "--replay", "0", "--workers", "0",
                                      "--fmu-dir", folders[k], "--no-plots", "--quiet",
                                      "--out", out])
            if p.returncode not in (0, 1):
                raise SystemExit(f"native_speed: pmlm campaign --replay: {p.stderr[-2000:]}")
            run_s, alone, replay[k] = _replay(out, p)
            one[k].append((run_s, wall, cpu, alone))
    for r in range(repeats):
        for k in KINDS:
            out = tmp / f"campaign_{k}_{r}"
            wall, cpu, p = _pmlm_timed(["campaign", STRESS, "--samples", samples, "--workers", "0",
                                        "--fmu-dir", folders[k], "--no-plots", "--quiet",
                                        "--out", out])
            if p.returncode not in (0, 1):
                raise SystemExit(f"native_speed: pmlm campaign: {p.stderr[-2000:]}")
            pair[k].append((_campaign_wall(out), wall, cpu))
            rows[k] = _campaign_rows(out)
    same = rows["native"] == rows["python"] and len(rows["native"]) == 3
    print(f"\n4. pmlm campaign {STRESS} (versus stress_sine_02mm_unconstrained), "
          f"--workers 0 (one process), median of {repeats}")
    o = {k: [statistics.median(x[i] for x in one[k]) for i in range(4)] for k in KINDS}
    print(f"  one sample of {STRESS} (--replay 0): native {o['native'][3]:.3f} s, Python "
          f"{o['python'][3]:.3f} s: {o['python'][3] / o['native'][3]:.2f}x")
    print(f"  one sample pair (--replay 0): native {o['native'][0]:.3f} s, Python "
          f"{o['python'][0]:.3f} s of runs: {o['python'][0] / o['native'][0]:.2f}x (the "
          f"commands: {o['native'][1]:.2f} s, {o['python'][1]:.2f} s wall); printed rows and "
          f"timeseries.csv identical: {replay['native'] == replay['python']}")
    m = {k: [statistics.median(x[i] for x in pair[k]) for i in range(3)] for k in KINDS}
    #: CPU of one more sample pair: (the N-pair command - the one-pair --replay) / (N - 1)
    marginal = {k: (m[k][2] - o[k][2]) / max(1, samples - 1) for k in KINDS}
    for k in KINDS:
        c, w, cpu = m[k]
        print(f"  {samples} sample pairs, {k:<7} campaign {c:.2f} s ({c / samples:.3f} s per "
              f"pair); the command {w:.2f} s wall, {cpu:.2f} s CPU; CPU per further pair "
              f"{marginal[k]:.3f} s: 1,000 pairs ~ {marginal[k] * 1000 / 60:.1f} min of a core")
    print(f"  Python / native: campaign {m['python'][0] / m['native'][0]:.2f}x, CPU per pair "
          f"{marginal['python'] / marginal['native']:.2f}x (target >= 3), the command "
          f"{m['python'][1] / m['native'][1]:.2f}x wall; rows identical (samples.csv x 2, "
          f"versus.csv; every column but wall_s): {same}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3, help="runs per case (median)")
    ap.add_argument("--parts", default=",".join(PARTS),
                    help=f"comma-separated, of {', '.join(PARTS)} (default: all)")
    ap.add_argument("--stop", type=float, default=25.0,
                    help="simulated seconds of the paper loop (chost, master)")
    ap.add_argument("--samples", type=int, default=50,
                    help="stress campaign samples (each run on both scenarios of the pair)")
    ap.add_argument("--campaign-repeats", type=int, default=1,
                    help="repeats of the campaign part (its runs are long)")
    ap.add_argument("--n", type=int, default=2000, help="calls per repeat (calls)")
    ap.add_argument("--chost-python", action="store_true",
                    help="also run the C host on the Python FMUs (slow: ~100 us/step)")
    args = ap.parse_args(argv)
    parts = args.parts.split(",")
    for name, value, least in (("--repeats", args.repeats, 1), ("--samples", args.samples, 2),
                               ("--campaign-repeats", args.campaign_repeats, 1),
                               ("--n", args.n, 1)):
        if value < least:
            ap.error(f"{name}: expected an integer >= {least}, got {value}")
    if not args.stop > 0:
        ap.error(f"--stop: expected a positive number of seconds, got {args.stop}")
    for p in parts:
        if p not in PARTS:
            ap.error(f"--parts: {p!r} is not one of {', '.join(PARTS)}")
    tmp = Path(tempfile.mkdtemp(prefix="pmlm_native_speed_"))
    try:
        folders = build(tmp)
        host_rows = None
        print(f"native vs Python FMUs, one sitting (load average "
              f"{' '.join(f'{x:.2f}' for x in __import__('os').getloadavg())})")
        if "calls" in parts:
            part_calls(folders, args.n, args.repeats)
        if "chost" in parts:
            host_rows = part_chost(folders, args.stop, args.repeats, args.chost_python, tmp)
        if "master" in parts:
            part_master(folders, args.stop, args.repeats, tmp, host_rows)
        if "campaign" in parts:
            part_campaign(folders, args.samples, args.campaign_repeats, tmp)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
