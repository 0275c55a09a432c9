"""Macro-steps per second: the paper loop, the same loop of no-op FMUs, fmpy's simulate_fmu.

    python benchmarks/master_overhead.py [--stop 0.5] [--step 1e-4] [--repeats 5]

Each case runs ``--repeats`` times; the table gives the median rate.

1. the paper loop (paper_exp_sine_constrained: plant, controller, trajectory,
   disturbance) through the master;
2. the same four-FMU loop with no-op pythonfmu FMUs (same variables, no computation,
   built into a temp dir): the floor that pythonfmu + the master allow;
3. fmpy.simulate_fmu on the plant FMU alone, and on the no-op plant.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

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


def build_noop(dest: Path) -> dict[str, Path]:
    """No-op FMUs with the inputs/outputs of the four types (no parameters)."""
    from pythonfmu import FmuBuilder

    from pmlm_model.cosim.catalog import FMU_TYPES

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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stop", type=float, default=0.5)
    ap.add_argument("--step", type=float, default=1e-4)
    ap.add_argument("--repeats", type=int, default=5, help="runs per case (median)")
    args = ap.parse_args()

    from fmpy import simulate_fmu

    from pmlm_model.cosim.master import run_scenario
    from pmlm_model.cosim.scenario import load_scenario
    from pmlm_model.fmus.builder import ensure_fmus

    fmus = ensure_fmus()
    sc = load_scenario(ROOT / "scenarios" / "paper_exp_sine_constrained.toml")
    sc = sc.with_overrides(step=args.step, stop=args.stop)
    n = sc.experiment.n_steps
    rows = []

    def median_rate(run) -> float:
        return statistics.median(n / run() for _ in range(args.repeats))

    rows.append(("master, paper loop (4 FMUs)",
                 median_rate(lambda: run_scenario(sc, fmus, progress=False).wall_time_s)))

    with tempfile.TemporaryDirectory() as tmp:
        noop = build_noop(Path(tmp))
        bare = replace(sc, fmus={k: replace(f, parameters={}) for k, f in sc.fmus.items()},
                       checks=replace(sc.checks, y_bounds=None))
        r0 = run_scenario(bare, noop, progress=False)
        assert r0.error is None, r0.error
        rows.append(("master, no-op loop (4 FMUs)",
                     median_rate(lambda: run_scenario(bare, noop, progress=False).wall_time_s)))
        for label, path in (("simulate_fmu, plant alone", fmus["PMLMPlant"]),
                            ("simulate_fmu, no-op plant alone", noop["PMLMPlant"])):
            def simulate(path: Path = path) -> float:
                t = time.perf_counter()
                simulate_fmu(str(path), stop_time=args.stop, step_size=args.step,
                             output_interval=args.step * 10, fmi_type="CoSimulation")
                return time.perf_counter() - t

            rows.append((label, median_rate(simulate)))

    base = rows[0][1]
    print(f"{n} macro steps of {args.step:g} s ({args.stop:g} s simulated), "
          f"median of {args.repeats} runs")
    print(f"{'case':34s} {'steps/s':>10s} {'us/step':>9s} {'x paper loop':>12s}")
    for label, rate in rows:
        print(f"{label:34s} {rate:10.0f} {1e6 / rate:9.1f} {rate / base:12.2f}")
    print(f"master overhead floor vs paper loop: {rows[1][1] / base:.1f}x faster with no-op FMUs; "
          f"no-op loop / simulate_fmu no-op plant: {rows[1][1] / rows[3][1]:.2f}")


if __name__ == "__main__":
    main()
