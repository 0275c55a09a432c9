"""Speed ratios, each pair measured side by side in one run (medians of --repeat runs).

    python benchmarks/speed.py [--repeat 3] [--skip-campaign] [--coupling-only]

1. co-simulation / monolithic reference wall time on the paper's constrained sine and
   step (``pmlm run`` against ``pmlm reference`` of the same scenario), with max |dy|,
   for the first-order ("implicit") and the second-order ("implicit2") coupling, and the
   CPU seconds of one stress-campaign sample (stress_sine_02mm_constrained) under each,
   and the sine through the FMI 3.0 Model Exchange FMUs (``--algorithm model-exchange``);
2. the paper loop at a fixed 0.1 ms step against the same loop of no-op FMUs (the
   floor that the binary and the master allow), each on the shipped binary and on
   pythonfmu 0.7.0's own, from benchmarks/master_overhead.py;
3. our Jacobi master against libcosim on quickstart (same FMUs, same steps);
4. campaign samples per second on 1 and 2 local Dask workers.

Timings on a shared machine are noisy: the ratios, measured in one sitting, are the
figures to compare.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent



def _median(values: list[float]) -> float:
    return statistics.median(values)


def cosim_vs_reference(fmus, name: str, repeat: int, algorithms: list[str]
                       ) -> tuple[float, dict[str, tuple[float, float, int, bool]]]:
    """(reference s, {algorithm: (co-simulation s, max |dy| m, accepted steps, y inside
    the bounds)}), medians, each repeat running the reference and every algorithm
    (model-exchange: the FMI 3.0 Model Exchange FMUs, ``fmus`` None)."""
    from pmlm_model.cosim.run.master import run_scenario
    from pmlm_model.cosim.run.reference_run import attach_reference_dy, run_reference
    from pmlm_model.cosim.scenario.scenario_file import load_scenario, resolve_scenario

    sc = load_scenario(resolve_scenario(name))
    ref_t: list[float] = []
    cos_t: dict[str, list[float]] = {a: [] for a in algorithms}
    last = {}
    for _ in range(repeat):
        t = time.perf_counter()
        ref = run_reference(sc)
        ref_t.append(time.perf_counter() - t)
        for alg in algorithms:
            t = time.perf_counter()
            last[alg] = run_scenario(sc.with_overrides(algorithm=alg), fmus, progress=False)
            cos_t[alg].append(time.perf_counter() - t)
    out = {}
    for alg, cos in last.items():
        attach_reference_dy(cos, ref)
        lo, hi = sc.checks.y_bounds or (-float("inf"), float("inf"))
        inside = lo < cos.metrics.y_min and cos.metrics.y_max < hi
        out[alg] = (_median(cos_t[alg]), cos.extra["reference_max_abs_dy"], cos.steps, inside)
    return _median(ref_t), out


def stress_sample(fmus, repeat: int, algorithm: str, index: int = 0
                  ) -> tuple[float, int, float]:
    """(CPU s, steps, margin to the bound m) of one sample of the stress campaign
    (stress_sine_02mm_constrained, drawn as ``pmlm campaign --replay INDEX`` draws it),
    median CPU time of ``repeat`` runs in this process."""
    from pmlm_model.campaign.spec import campaign_scenario, draw_sample, load_campaign, to_sets
    from pmlm_model.campaign.tasks import result_row
    from pmlm_model.cosim.run.master import run_scenario
    from pmlm_model.cosim.scenario.scenario_file import resolve_scenario

    sc0, spec = load_campaign(resolve_scenario("stress_sine_02mm_constrained"))
    sc = campaign_scenario(sc0, spec)
    s = sc.with_overrides(to_sets(draw_sample(sc, spec, spec.seed or 0, index)),
                          algorithm=algorithm)
    cpu = []
    for _ in range(repeat):
        t = time.process_time()
        res = run_scenario(s, fmus, progress=False)
        cpu.append(time.process_time() - t)
    return _median(cpu), res.steps, result_row(s, res, spec.settle)["margin"]


def loop_vs_noop(fmus, repeat: int) -> tuple[int, dict[str, tuple[float, float]]]:
    """The paper loop at a fixed 0.1 ms step and the no-op loop, each on the shipped binary
    and on pythonfmu's: (steps, case -> (wall, CPU) us/step), from master_overhead."""
    from master_overhead import loop_figures

    return loop_figures(repeat, stop=0.5, step=1e-4, fmus=fmus)


def libcosim_settable(sc):
    """``sc`` without the Enumeration parameters (trajectory kind, pulse shape): libcosim
    ignores Enumeration variables, so both masters run the FMUs' default for them."""
    from dataclasses import replace

    from pmlm_model.interfaces import enum_items, variables

    def keep(inst):
        enums = {v.name for v in variables(inst.type) if enum_items(v)}
        return replace(inst, parameters={k: v for k, v in inst.parameters.items()
                                         if k not in enums})

    return replace(sc, fmus={k: keep(f) for k, f in sc.fmus.items()})


def ours_vs_libcosim(fmus, repeat: int) -> tuple[float, float, str]:
    """(ours Jacobi s, libcosim s, note) on quickstart, medians."""
    from pmlm_model.cosim.scenario.scenario_file import load_scenario, resolve_scenario
    from pmlm_model.interop.crossrun import run_libcosim, run_ours
    from pmlm_model.interop.ssp import enumerations_set, export_ssp

    sc = load_scenario(resolve_scenario("quickstart"))
    dropped = enumerations_set(sc)
    sc = libcosim_settable(sc)
    note = f" (both without {', '.join(dropped)}: libcosim cannot set it)" if dropped else ""
    ours, theirs = [], []
    with tempfile.TemporaryDirectory() as tmp:
        ssp = export_ssp(sc, fmus, Path(tmp) / "quickstart.ssp")
        for _ in range(repeat):
            ours.append(run_ours(sc, fmus, "jacobi").wall_s)
            lc = run_libcosim(sc, ssp)
            if lc.skipped:
                return _median(ours), float("nan"), f" (libcosim not run: {lc.skipped})"
            theirs.append(lc.wall_s)
    return _median(ours), _median(theirs), note


def campaign_rate(fmus, workers: int, samples: int) -> float:
    """Samples per second of the experiment's campaign on ``workers`` local workers."""
    from pmlm_model.campaign.runs import run_campaign
    from pmlm_model.campaign.spec import campaign_scenario, load_campaign
    from pmlm_model.cosim.scenario.scenario_file import resolve_scenario

    sc0, spec = load_campaign(resolve_scenario("paper_exp_sine_constrained"))
    sc = campaign_scenario(sc0, spec)
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        run_campaign(sc, spec, samples, 0, fmus, Path(tmp), workers=workers, plots=False)
        return samples / (time.perf_counter() - t)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--samples", type=int, default=8, help="campaign samples per measurement")
    ap.add_argument("--skip-campaign", action="store_true")
    ap.add_argument("--coupling-only", action="store_true",
                    help="only the co-simulation/reference ratios and the stress sample")
    ap.add_argument("--algorithms", default="implicit,implicit2",
                    help="variable-step algorithms compared (comma-separated)")
    args = ap.parse_args()
    algorithms = args.algorithms.split(",")

    from pmlm_model.fmus.builder import ensure_fmus

    fmus = ensure_fmus()
    print(f"medians of {args.repeat} runs")
    print(f"{'scenario':30s} {'algorithm':>9s} {'cosim s':>8s} {'reference s':>11s} "
          f"{'ratio':>6s} {'steps':>7s} {'max |dy| m':>11s} inside")
    for name in ("paper_sim_sine_constrained", "paper_sim_step_constrained"):
        r, runs = cosim_vs_reference(fmus, name, args.repeat, algorithms)
        for alg, (c, dy, steps, inside) in runs.items():
            print(f"{name:30s} {alg:>9s} {c:8.2f} {r:11.2f} {c / r:6.2f} {steps:7d} "
                  f"{dy:11.2e} {'yes' if inside else 'NO'}")
    try:
        import pythonfmu3  # noqa: F401 - the FMI 3.0 build needs it
    except ImportError:
        print("model-exchange: skipped (pip install pythonfmu3, the fmi3 extra)")
    else:
        name = "paper_sim_sine_constrained"
        r, runs = cosim_vs_reference(None, name, args.repeat, ["model-exchange"])
        c, dy, steps, inside = runs["model-exchange"]
        print(f"{name:30s} {'ME':>9s} {c:8.2f} {r:11.2f} {c / r:6.2f} {steps:7d} "
              f"{dy:11.2e} {'yes' if inside else 'NO'}")
    for alg in algorithms:
        cpu, steps, margin = stress_sample(fmus, args.repeat, alg)
        print(f"stress sample 0 (stress_sine_02mm_constrained) {alg:>9s}: {cpu:.2f} s of a "
              f"core, {steps} steps, margin {margin * 1e3:.4f} mm")
    if args.coupling_only:
        return
    from master_overhead import summary

    n, loops = loop_vs_noop(fmus, args.repeat)
    print(f"fixed 0.1 ms loops, {n} steps: " + ", ".join(
        f"{label} {wall:.1f} us/step ({cpu:.1f} CPU)" for label, (wall, cpu) in loops.items()))
    for line in summary(loops):
        print(line)
    ours, lc, note = ours_vs_libcosim(fmus, args.repeat)
    print(f"quickstart: ours (Jacobi) {ours:.2f} s, libcosim {lc:.2f} s: ours/libcosim "
          f"{ours / lc:.2f}{note}")
    if not args.skip_campaign:
        r1 = campaign_rate(fmus, 1, args.samples)
        r2 = campaign_rate(fmus, 2, args.samples)
        print(f"campaign samples/s: 1 worker {r1:.2f}, 2 workers {r2:.2f} (x{r2 / r1:.2f})")


if __name__ == "__main__":
    main()
