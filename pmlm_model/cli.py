"""The ``pmlm`` command line. Exit codes: 0 passed, 1 a check failed, 2 bad input."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

#: The four paper simulation scenarios `pmlm reference` tabulates without arguments.
PAPER_SIM = ("paper_sim_step_unconstrained", "paper_sim_step_constrained",
             "paper_sim_sine_unconstrained", "paper_sim_sine_constrained")

EXIT_OK, EXIT_FAIL, EXIT_BAD_INPUT = 0, 1, 2


def scenario_dirs() -> list[Path]:
    """Where bare scenario names are looked up: ./scenarios, then the repository's."""
    repo = Path(__file__).resolve().parents[1] / "scenarios"
    return [Path("scenarios"), repo]


def resolve(name: str) -> Path:
    """A scenario argument: a path to a .toml file, or a name in scenarios/."""
    p = Path(name)
    if p.suffix == ".toml" or p.exists():
        return p
    for d in scenario_dirs():
        if (d / f"{name}.toml").exists():
            return d / f"{name}.toml"
    return p


def _load_all(args: argparse.Namespace, overrides: bool = True):
    """Load and validate every scenario argument (ScenarioError propagates)."""
    from .cosim.scenario import load_scenario

    out = []
    for name in args.scenarios:
        sc = load_scenario(resolve(name))
        if overrides:
            sc = sc.with_overrides(args.set, args.step, args.stop, args.algorithm)
        out.append(sc)
    return out


def _out_dir(args: argparse.Namespace, name: str, n: int, suffix: str = "") -> Path:
    if args.out:
        return Path(args.out) / name if n > 1 else Path(args.out)
    return Path("results") / f"{name}{suffix}"


def _bad_input(exc: Exception) -> int:
    print(f"pmlm: error: {exc}", file=sys.stderr)
    return EXIT_BAD_INPUT


def _run(args: argparse.Namespace, plots: bool) -> int:
    from .cosim.master import run_scenario
    from .cosim.results import verdict_line, write_outputs
    from .cosim.scenario import ScenarioError

    try:
        scenarios = _load_all(args)
        fmus = None
        if args.fmu_dir:
            from .build import ensure_fmus

            fmus = ensure_fmus(args.fmu_dir)
        passed = 0
        for sc in scenarios:
            if fmus is None:
                from .build import ensure_fmus

                fmus = ensure_fmus()
            res = run_scenario(sc, fmus, progress=not args.quiet)
            if sc.checks.max_dy is not None:
                from .cosim.reference import attach_reference_dy, run_reference

                attach_reference_dy(res, run_reference(sc))
            out = _out_dir(args, sc.name, len(scenarios))
            write_outputs(res, out, plots=plots)
            passed += res.passed
            print(verdict_line(res), flush=True)
    except ScenarioError as exc:
        return _bad_input(exc)
    total = len(scenarios)
    if total > 1:
        print(f"total: {passed}/{total} passed, {total - passed} failed")
    return EXIT_OK if passed == total else EXIT_FAIL


def _cmd_run(args: argparse.Namespace) -> int:
    return _run(args, plots=not args.no_plots)


def _cmd_check(args: argparse.Namespace) -> int:
    return _run(args, plots=args.plots)


def _cmd_list(args: argparse.Namespace) -> int:
    from .cosim.scenario import ScenarioError, find_scenarios, load_scenario

    folder = Path(args.dir) if args.dir else next(
        (d for d in scenario_dirs() if d.is_dir()), Path("scenarios"))
    files = find_scenarios(folder)
    width = max((len(f.stem) for f in files), default=10)
    for f in files:
        try:
            sc = load_scenario(f)
            note = "  [known issue]" if sc.known_issue else ""
            print(f"{sc.name:{width}s}  {sc.description.splitlines()[0] if sc.description else ''}"
                  f"{note}")
        except ScenarioError as exc:
            print(f"{f.stem:{width}s}  INVALID: {exc}")
    return EXIT_OK


def _cmd_reference(args: argparse.Namespace) -> int:
    from .cosim.reference import run_reference
    from .cosim.results import verdict_line, write_outputs
    from .cosim.scenario import ScenarioError

    table = not args.scenarios
    if table:
        args.scenarios = list(PAPER_SIM)
    try:
        scenarios = _load_all(args, overrides=False)
        results = [run_reference(sc) for sc in scenarios]
    except ScenarioError as exc:
        return _bad_input(exc)
    if table:
        print(f"{'scenario':30s} {'y_max mm':>9s} {'y_min mm':>9s} {'MAXE mm':>8s} "
              f"{'RMSE mm':>8s} {'over mm':>8s} {'t_s s':>7s} {'out s':>6s} {'|v| V':>10s} "
              f"{'wall s':>6s}  paper says")
        for r in results:
            m = r.metrics
            if m is None:
                print(f"{r.scenario.name:30s} failed: {r.error}")
                continue
            print(f"{r.scenario.name:30s} {m.y_max*1e3:9.3f} {m.y_min*1e3:9.3f} "
                  f"{m.maxe*1e3:8.3f} {m.rmse*1e3:8.3f} {m.overshoot*1e3:8.3f} "
                  f"{m.settling_time:7.3f} {m.time_outside_bounds:6.3f} {m.v_peak:10.1f} "
                  f"{r.wall_time_s:6.2f}  {r.scenario.paper_says}")
        return EXIT_OK
    for r in results:
        write_outputs(r, _out_dir(args, r.scenario.name, len(results), "-reference"))
        print(verdict_line(r))
    return EXIT_OK if all(r.passed for r in results) else EXIT_FAIL


def _cmd_compare(args: argparse.Namespace) -> int:
    import numpy as np

    from .cosim.master import run_scenario
    from .cosim.plots import plot_compare
    from .cosim.reference import attach_reference_dy, run_reference
    from .cosim.results import write_outputs
    from .cosim.scenario import ScenarioError

    args.scenarios = [args.scenario]
    try:
        (sc,) = _load_all(args)
        ref = run_reference(sc)
        fmus = None
        if args.fmu_dir:
            from .build import ensure_fmus

            fmus = ensure_fmus(args.fmu_dir)
        cos = run_scenario(sc, fmus, progress=not args.quiet)
    except ScenarioError as exc:
        return _bad_input(exc)
    out = Path(args.out) if args.out else Path("results") / f"{sc.name}-compare"
    attach_reference_dy(cos, ref)
    write_outputs(cos, out / "cosimulation")
    write_outputs(ref, out / "reference")
    sig = sc.checks.signal
    dy_max, t_at = cos.extra["reference_max_abs_dy"], cos.extra["reference_max_abs_dy_time"]
    if not np.isfinite(dy_max):
        print(f"{sc.name}: nothing to compare (cosimulation: {cos.error}, reference: {ref.error})")
        return EXIT_FAIL
    plot_compare(cos.time, cos.columns[sig], np.interp(cos.time, ref.time, ref.columns[sig]),
                 sc.name, out)
    data = {"scenario": sc.name, "signal": sig, "max_abs_dy": dy_max, "at_time": t_at,
            "step": sc.experiment.step, "algorithm": sc.experiment.algorithm,
            "cosimulation_completed": cos.completed,
            "cosimulation_error": None if cos.error is None else str(cos.error),
            "t_end": cos.t_end}
    (out / "compare.json").write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    print(f"{sc.name}: max |dy| = {dy_max*1e3:.6f} mm at t = {t_at:.4f} s "
          f"({sc.experiment.algorithm}, step {sc.experiment.step:g} s"
          f"{'' if cos.completed else ', co-simulation stopped: ' + str(cos.error)})")
    if args.tol is not None:
        return EXIT_OK if cos.completed and dy_max <= args.tol else EXIT_FAIL
    return EXIT_OK if cos.completed else EXIT_FAIL


def _cmd_report(args: argparse.Namespace) -> int:
    from .report import write_report

    md = write_report(Path(args.docs), Path(args.work),
                      compare_algorithms=not args.no_comparison, stability=not args.no_stability)
    print(f"wrote {md}")
    return EXIT_OK


def _cmd_stability(args: argparse.Namespace) -> int:
    from .stability import study_markdown

    print(study_markdown(), end="")
    return EXIT_OK


def _cmd_build(args: argparse.Namespace) -> int:
    from .build import build_fmus

    paths = build_fmus(args.names or None, dest=args.dest)
    for p in paths:
        print(p)
    return EXIT_OK


def _add_overrides(p: argparse.ArgumentParser) -> None:
    p.add_argument("--step", type=float, default=None, help="communication step (s)")
    p.add_argument("--stop", type=float, default=None, help="stop time (s)")
    p.add_argument("--algorithm", default=None,
                   help="gauss-seidel, jacobi, adaptive or implicit (default: the scenario's)")
    p.add_argument("--set", action="append", default=[], metavar="FMU.PARAM=VALUE",
                   help="override an FMU parameter (repeatable)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def make_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="pmlm", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    for name, func, text in (("run", _cmd_run, "run scenarios through the FMUs"),
                             ("check", _cmd_check, "run scenarios; exit 1 if a check fails")):
        p = sub.add_parser(name, help=text)
        p.add_argument("scenarios", nargs="+", metavar="SCENARIO",
                       help="scenario file or name in scenarios/")
        p.add_argument("--out", default=None,
                       help="output folder (default results/<scenario>/; DIR/<scenario>/ "
                            "for several)")
        p.add_argument("--fmu-dir", default=None, help="where the FMUs are (built if missing)")
        _add_overrides(p)
        if name == "run":
            p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
        else:
            p.add_argument("--plots", action="store_true", help="also write the PNG plots")
        p.set_defaults(func=func)

    p = sub.add_parser("list", help="list the scenarios with one-line descriptions")
    p.add_argument("--dir", default=None, help="scenario folder (default scenarios/)")
    p.set_defaults(func=_cmd_list)

    p = sub.add_parser("reference", help="the monolithic continuous-time reference of scenarios")
    p.add_argument("scenarios", nargs="*", metavar="SCENARIO",
                   help="scenario files (default: table of the four paper simulation scenarios)")
    p.add_argument("--out", default=None,
                   help="output folder (default results/<scenario>-reference/)")
    p.set_defaults(func=_cmd_reference)

    p = sub.add_parser("compare", help="co-simulation against the monolithic reference")
    p.add_argument("scenario", metavar="SCENARIO")
    p.add_argument("--out", default=None,
                   help="output folder (default results/<scenario>-compare/)")
    p.add_argument("--tol", type=float, default=None, help="exit 1 if max |dy| > TOL (m)")
    p.add_argument("--fmu-dir", default=None, help="where the FMUs are (built if missing)")
    _add_overrides(p)
    p.set_defaults(func=_cmd_compare)

    p = sub.add_parser("report", help="run the paper scenarios, write docs/reproduction.md")
    p.add_argument("--docs", default="docs", help="folder of the report (default docs/)")
    p.add_argument("--work", default="results/report", help="where the runs' files go")
    p.add_argument("--no-comparison", action="store_true",
                   help="skip the explicit-vs-implicit comparison (saves ~10 minutes)")
    p.add_argument("--no-stability", action="store_true", help="skip the stability study")
    p.set_defaults(func=_cmd_report)

    p = sub.add_parser("stability", help="largest stable fixed step near the bound (DESIGN 5)")
    p.set_defaults(func=_cmd_stability)

    p = sub.add_parser("build", help="build the FMUs into build/fmus/")
    p.add_argument("names", nargs="*", help="FMU names (default: all)")
    p.add_argument("--dest", default=None, help="output folder (default build/fmus)")
    p.set_defaults(func=_cmd_build)

    # -- interoperability (issue 6): commands live in pmlm_model/interop/ (lazy imports) --
    def _lazy(module: str, name: str):
        def run(args: argparse.Namespace) -> int:
            from importlib import import_module

            return getattr(import_module(f"pmlm_model.interop.{module}"), name)(args)
        return run

    p = sub.add_parser("export-ssp", help="write the scenario as an SSP 1.0 archive")
    p.add_argument("scenario", metavar="SCENARIO")
    p.add_argument("-o", "--output", default=None, help="archive (default <scenario>.ssp)")
    p.add_argument("--connected-inputs-only", action="store_true",
                   help="no connectors for undriven inputs (for fmpy.ssp)")
    p.add_argument("--fmu-dir", default=None, help="where the FMUs are (built if missing)")
    _add_overrides(p)
    p.set_defaults(func=_lazy("ssp", "cmd_export_ssp"))
    p = sub.add_parser("interop", help="our master vs libcosim vs fmpy.ssp: max |dy| per pair")
    p.add_argument("scenario", metavar="SCENARIO")
    p.add_argument("--tol", type=float, default=1e-9,
                   help="exit 1 if a same-coupling (Jacobi) pair differs by more (m)")
    p.add_argument("--keep", default=None, metavar="DIR", help="keep the exported .ssp files")
    p.add_argument("--fmu-dir", default=None, help="where the FMUs are (built if missing)")
    _add_overrides(p)
    p.set_defaults(func=_lazy("crossrun", "cmd_interop"))

    # -- Monte Carlo campaigns and sweeps on Dask (issue 7): pmlm_model/campaign/ (lazy) --
    def _campaign(name: str):
        def run(args: argparse.Namespace) -> int:
            from . import campaign

            return getattr(campaign, name)(args)
        return run

    for name, text in (("campaign", "Monte Carlo campaign over the scenario's [campaign] table"),
                       ("sweep", "grid over FMU parameters: ultimate tracking error per point")):
        p = sub.add_parser(name, help=text)
        p.add_argument("scenario", metavar="SCENARIO")
        if name == "campaign":
            p.add_argument("--samples", type=int, default=None,
                           help="number of samples (default: [campaign] samples, else 100)")
            p.add_argument("--seed", type=int, default=None,
                           help="random seed (default: [campaign] seed, else 0)")
        else:
            p.add_argument("--param", action="append", default=[], metavar="FMU.PARAM=V1,V2,..",
                           help="grid values of a parameter (repeatable: Cartesian product)")
            p.add_argument("--settle", type=float, default=None,
                           help="ultimate error = max |e| for t >= SETTLE s "
                                "(default: the last half of the run)")
        p.add_argument("--workers", type=int, default=2,
                       help="local Dask worker processes, 1 thread each (0: in-process)")
        p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="an existing dask.distributed scheduler instead of a local cluster")
        p.add_argument("--out", default=None,
                       help=f"output folder (default results/<scenario>-{name}/)")
        p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
        p.add_argument("--fmu-dir", default=None, help="where the FMUs are (built if missing)")
        _add_overrides(p)
        p.set_defaults(func=_campaign(f"cmd_{name}"))
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = make_parser().parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
