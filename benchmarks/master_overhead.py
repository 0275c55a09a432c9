"""Macro-step cost of the paper loop and of the same loop of no-op FMUs, on either binary.

    python benchmarks/master_overhead.py [--stop 0.5] [--step 1e-4] [--repeats 5]

Each case runs ``--repeats`` times, the cases in turn in every round (side by side on a
shared machine); the table gives medians of wall time and of process CPU time per step:

1. the paper loop (paper_exp_sine_constrained: plant, controller, trajectory,
   disturbance) through the master, the FMUs with their shipped linux64 binary
   (pmlm_model/fmus/native), then the same FMUs on pythonfmu 0.7.0's own binary (what
   the win64 FMUs run on: the same numbers, the runs are checked equal);
2. the same four-FMU loop of no-op pythonfmu FMUs (same variables, nothing computed,
   built into a temp dir) on the shipped binary and on pythonfmu's: the floor that the
   binary and the master allow;
3. fmpy.simulate_fmu on the plant FMU alone, and on the no-op plant (pythonfmu's binary);
4. the model work alone: the same loop on the core functions the FMUs call, no FMI
   (pmlm_model.analysis.sampled.zoh_loop, what a fixed-step Gauss-Seidel co-simulation
   of the four FMUs computes), measured in the same rounds: what the paper loop costs
   at the very least, whatever the binary and the master.

The goal printed last: the paper loop on the shipped binary no slower than the no-op
loop on pythonfmu's binary.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))

NOOP_TEMPLATE = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class {name}(Fmi2Slave):
    """No-op {name}: the variables of the real FMU, nothing computed."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
{fields}

    def do_step(self, current_time, step_size):
        return True
'''

PAPER, PAPER_STOCK = "paper loop, shipped binary", "paper loop, pythonfmu binary"
NOOP, NOOP_STOCK = "no-op loop, shipped binary", "no-op loop, pythonfmu binary"
MODEL = "model work alone (core, no FMI)"


def build_noop(dest: Path) -> dict[str, Path]:
    """No-op FMUs with the inputs/outputs of the four types (no parameters), as pythonfmu
    builds them (its own binary)."""
    from pythonfmu import FmuBuilder

    from pmlm_model.cosim.scenario.fmu_types import FMU_TYPES

    out = {}
    for name, ft in FMU_TYPES.items():
        lines = []
        for var, caus in [*((v, "input") for v in ft.inputs), *((v, "output") for v in ft.outputs)]:
            lines.append(f"        self.{var} = 0.0")
            lines.append(f"        self.register_variable(Real({var!r}, "
                         f"causality=Fmi2Causality.{caus}))")
        src = dest / f"{name}.py"
        src.write_text(NOOP_TEMPLATE.format(name=name, fields="\n".join(lines)))
        out[name] = Path(FmuBuilder.build_FMU(src, dest=dest))
    return out


def on_binary(fmus: dict[str, Path], which: str, dest: Path) -> dict[str, Path]:
    """Copies of ``fmus`` in ``dest`` whose linux64 binary is ``which`` ("native": the
    shipped one, "pythonfmu": pythonfmu's own)."""
    import soak

    dest.mkdir(parents=True, exist_ok=True)
    binary = soak.wrapper_binary(which)
    return {n: soak.with_wrapper(p, binary, dest) for n, p in fmus.items()}


def loop_figures(repeats: int, stop: float = 0.5, step: float = 1e-4,
                 fmus: dict[str, Path] | None = None) -> tuple[int, dict[str, tuple]]:
    """(macro steps, case -> (median wall us/step, median CPU us/step)) of the four loops."""
    from pmlm_model.cosim.run.master import run_scenario
    from pmlm_model.cosim.scenario.scenario_file import load_scenario
    from pmlm_model.fmus.builder import ensure_fmus

    fmus = fmus or ensure_fmus()
    sc = load_scenario(ROOT / "scenarios" / "paper_exp_sine_constrained.toml")
    sc = sc.with_overrides(step=step, stop=stop)
    n = sc.experiment.n_steps
    bare = replace(sc, fmus={k: replace(f, parameters={}) for k, f in sc.fmus.items()},
                   checks=replace(sc.checks, y_bounds=None))
    with tempfile.TemporaryDirectory(prefix="pmlm_overhead_") as tmp:
        noop = build_noop(Path(tmp))
        cases = {
            PAPER: (sc, on_binary(fmus, "native", Path(tmp) / "paper_native")),
            PAPER_STOCK: (sc, on_binary(fmus, "pythonfmu", Path(tmp) / "paper_stock")),
            NOOP: (bare, on_binary(noop, "native", Path(tmp) / "noop_native")),
            NOOP_STOCK: (bare, noop),
        }
        first = {}
        for label, (scen, paths) in cases.items():
            r = run_scenario(scen, paths, progress=False)
            assert r.error is None, (label, r.error)
            first[label] = r
        for a, b in ((PAPER, PAPER_STOCK), (NOOP, NOOP_STOCK)):
            ra, rb = first[a], first[b]
            assert all((ra.columns[k] == rb.columns[k]).all() for k in ra.columns), \
                f"{a} and {b} differ"
        wall: dict[str, list[float]] = {k: [] for k in [*cases, MODEL]}
        cpu: dict[str, list[float]] = {k: [] for k in [*cases, MODEL]}
        for _ in range(repeats):
            for label, (scen, paths) in cases.items():
                c0 = time.process_time()
                r = run_scenario(scen, paths, progress=False)
                cpu[label].append((time.process_time() - c0) / n * 1e6)
                wall[label].append(r.wall_time_s / n * 1e6)
            w, c = model_work(sc)
            wall[MODEL].append(w / n * 1e6)
            cpu[MODEL].append(c / n * 1e6)
    return n, {k: (statistics.median(wall[k]), statistics.median(cpu[k])) for k in wall}


def model_work(sc) -> tuple[float, float]:
    """(wall s, CPU s) of the scenario's fixed-step loop on the core functions alone: the
    plant step, the control law, the trajectory and the disturbance of every step, as
    the FMUs compute them (pmlm_model.analysis.sampled.zoh_loop)."""
    from pmlm_model.analysis.sampled import PlantNumerics, zoh_loop
    from pmlm_model.cosim.run.reference_run import closed_loop

    plant = sc.fmus["plant"].parameters
    numerics = PlantNumerics(**{k: plant[k] for k in ("integrator", "h_int", "tolerance")
                                if k in plant})
    loop = closed_loop(sc)
    ex = sc.experiment
    w0, c0 = time.perf_counter(), time.process_time()
    for _ in zoh_loop(loop, ex.step, ex.n_steps, ex.start, numerics):
        pass
    return time.perf_counter() - w0, time.process_time() - c0


def simulate_figures(repeats: int, stop: float, step: float) -> dict[str, float]:
    """fmpy.simulate_fmu on the plant alone and on the no-op plant: median wall us/step."""
    from fmpy import simulate_fmu

    from pmlm_model.fmus.builder import ensure_fmus

    n = round(stop / step)
    out = {}
    with tempfile.TemporaryDirectory(prefix="pmlm_overhead_") as tmp:
        noop = build_noop(Path(tmp))
        for label, path in (("simulate_fmu, plant alone", ensure_fmus()["PMLMPlant"]),
                            ("simulate_fmu, no-op plant alone", noop["PMLMPlant"])):
            runs = []
            for _ in range(repeats):
                t = time.perf_counter()
                simulate_fmu(str(path), stop_time=stop, step_size=step,
                             output_interval=step * 10, fmi_type="CoSimulation")
                runs.append((time.perf_counter() - t) / n * 1e6)
            out[label] = statistics.median(runs)
    return out


def summary(fig: dict[str, tuple]) -> list[str]:
    """The lines that compare the loops (CPU medians, wall in brackets)."""
    def ratio(a: str, b: str) -> str:
        return f"{fig[a][1] / fig[b][1]:.2f} (wall {fig[a][0] / fig[b][0]:.2f})"

    drop = 100 * (1 - fig[NOOP][1] / fig[NOOP_STOCK][1])
    return [
        f"no-op floor: shipped binary {fig[NOOP][1]:.1f} us/step, pythonfmu's "
        f"{fig[NOOP_STOCK][1]:.1f} us/step of CPU: {drop:.0f} % lower, ratio "
        f"{ratio(NOOP, NOOP_STOCK)}",
        f"paper loop: shipped binary / pythonfmu's: {ratio(PAPER, PAPER_STOCK)}",
        f"paper loop (shipped) / no-op loop (pythonfmu's binary): {ratio(PAPER, NOOP_STOCK)} "
        "(goal <= 1.00)",
        f"model work alone {fig[MODEL][1]:.1f} us/step of CPU = {ratio(MODEL, NOOP_STOCK)} "
        f"of the pythonfmu no-op floor; with the shipped no-op loop's calls "
        f"{fig[MODEL][1] + fig[NOOP][1]:.1f} us/step against the floor's "
        f"{fig[NOOP_STOCK][1]:.1f}: the paper loop's lower bound on this binary and master",
    ]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stop", type=float, default=0.5)
    ap.add_argument("--step", type=float, default=1e-4)
    ap.add_argument("--repeats", type=int, default=5, help="runs per case (median)")
    args = ap.parse_args()

    n, fig = loop_figures(args.repeats, args.stop, args.step)
    sim = simulate_figures(args.repeats, args.stop, args.step)
    base = fig[PAPER][0]
    print(f"{n} macro steps of {args.step:g} s ({args.stop:g} s simulated), "
          f"median of {args.repeats} runs")
    print(f"{'case':34s} {'us/step':>9s} {'CPU us/step':>12s} {'x paper loop':>12s}")
    for label, (wall, cpu) in fig.items():
        print(f"{label:34s} {wall:9.1f} {cpu:12.1f} {base / wall:12.2f}")
    for label, wall in sim.items():
        print(f"{label:34s} {wall:9.1f} {'':>12s} {base / wall:12.2f}")
    for line in summary(fig):
        print(line)


if __name__ == "__main__":
    main()
