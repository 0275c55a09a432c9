"""``pmlm run``, ``check``, ``reference`` and ``compare``: scenarios with their checks."""

from __future__ import annotations

import argparse
import contextlib
import json
from pathlib import Path

from ..cosim.errors import OptionError, ScenarioError
from ..cosim.output.output_folder import OutputWriteError
from .common import (
    EXIT_FAIL,
    EXIT_OK,
    add_fmu_dir,
    add_force,
    add_overrides,
    bad_input,
    claim_folders,
    error,
    fmu_paths,
    fmus_of,
    load_all,
    load_one,
    out_dir,
    overridden,
)

#: The four paper simulation scenarios `pmlm reference` tabulates without arguments.
PAPER_SIM = ("paper_sim_step_unconstrained", "paper_sim_step_constrained",
             "paper_sim_sine_unconstrained", "paper_sim_sine_constrained")


def _run(args: argparse.Namespace, plots: bool) -> int:
    with contextlib.ExitStack() as stack:
        return _run_locked(args, plots, stack)


def _twins(args: argparse.Namespace, scenarios: list, plots: bool) -> list:
    """The twin of each scenario, run beside it and overlaid in its figures: ``--versus``
    (``none``: no twin), else its ``[plots] versus``; one Scenario per distinct twin file,
    with the command line's overrides (ScenarioError)."""
    from ..campaign.versus import twin_scenario

    if not plots:
        return [None] * len(scenarios)
    primaries = {Path(sc.source).resolve() for sc in scenarios}
    seen: dict[Path, object] = {}
    out = []
    for sc in scenarios:
        name = getattr(args, "versus", None)
        name = sc.plots.versus if name is None else name
        if not name or name.strip().lower() == "none":
            out.append(None)
            continue
        twin = twin_scenario(sc, name.strip())
        key = Path(twin.source).resolve()
        if key in primaries:
            raise OptionError("--versus", "a scenario that is not also "
                                "a SCENARIO argument", name)
        if key not in seen:
            seen[key] = overridden(twin, args)
        out.append(seen[key])
    return out


def _bound(sc, res, plots: bool):
    """The guarantee's bound for the run's error figure (verification/guarantee.py)."""
    if not (plots and sc.plots.guarantee):
        return None
    from ..verification.guarantee import plot_bound

    return plot_bound(sc, res)


def _run_locked(args: argparse.Namespace, plots: bool, stack: contextlib.ExitStack) -> int:
    from ..cosim.engine.results import message_lines, verdict_line
    from ..cosim.output.run_files import write_result
    from ..cosim.run.checked_run import run_checked
    try:
        scenarios = load_all(args)
        twins = _twins(args, scenarios, plots)
        extra = list({id(t): t for t in twins if t is not None}.values())
        runs = scenarios + extra
        # the input file drives every run, a --versus twin too (a like-for-like overlay)
        feeds = {id(sc): feed for sc, feed in zip(runs, _input_files(args, runs))}
        folders = claim_folders(stack, [(sc.source, out_dir(args, sc.name, len(runs)))
                                        for sc in runs], "--out", args.force)
        fmus = fmus_of(args, runs)
    except ScenarioError as exc:
        return bad_input(exc)
    folder_of = {id(sc): f for sc, f in zip(runs, folders)}
    done: dict[int, object] = {}
    passed = 0

    def run_one(sc, twin=None, prefix: str = "") -> tuple[object, int | None]:
        """Run, write and print one scenario; (its result, an exit code to stop with)."""
        folder = folder_of[id(sc)]
        try:
            res = run_checked(sc, fmus[sc.experiment.fmus], progress=not args.quiet,
                              inputs=feeds[id(sc)])
        except ScenarioError as exc:
            return None, bad_input(exc)
        try:
            write_result(res, folder, plots=plots, twin=twin, bound=_bound(sc, res, plots),
                         fmt=args.format)
        except OutputWriteError as exc:
            print(prefix + verdict_line(res), flush=True)
            error(exc)
            return res, EXIT_FAIL
        folder.release()
        print(prefix + verdict_line(res), flush=True)
        for line in message_lines(res) + _input_notes(res):
            print(line)
        if res.error is not None and res.error.status == "interrupted":
            print(f"stopped: results up to t = {res.t_end:.6g} s are in {folder.target}")
            return res, EXIT_FAIL
        return res, None

    for sc, twin in zip(scenarios, twins):
        twin_res = None
        if twin is not None and id(twin) not in done:
            # the twin first, so that the scenario's figures can overlay it; its own
            # folder and verdict as any run's, and it does not set the exit code
            done[id(twin)], stop = run_one(twin, prefix="versus: ")
            if stop is not None:
                return stop
        if twin is not None:
            twin_res = done[id(twin)]
        res, stop = run_one(sc, twin_res)
        if stop is not None:
            return stop
        passed += res.passed
    total = len(scenarios)
    if total > 1:
        print(f"total: {passed}/{total} passed, {total - passed} failed")
    return EXIT_OK if passed == total else EXIT_FAIL


def _input_files(args: argparse.Namespace, scenarios: list) -> list:
    """``--input FILE.csv`` read once and bound to each scenario (ScenarioError), else
    None for each."""
    if not args.input:
        return [None] * len(scenarios)
    from ..cosim.engine.inputs import bind_inputs, read_input_csv

    table = read_input_csv(args.input)
    return [bind_inputs(table, sc) for sc in scenarios]


def _input_notes(res) -> list[str]:
    """One line per part of the run an input file does not cover (its end rows held)."""
    info = res.extra.get("input")
    if not info:
        return []
    out = []
    for key, which in (("held_before", "first"), ("held_after", "last")):
        if info[key]:
            a, b = info[key]
            out.append(f"note: {info['file']} covers {info['time_range'][0]:g} to "
                       f"{info['time_range'][1]:g} s; its {which} row is held over {a:g} to "
                       f"{b:g} s")
    return out


def _cmd_run(args: argparse.Namespace) -> int:
    return _run(args, plots=not args.no_plots)


def _cmd_check(args: argparse.Namespace) -> int:
    return _run(args, plots=args.plots)


def _cmd_reference(args: argparse.Namespace) -> int:
    with contextlib.ExitStack() as stack:
        return _reference(args, stack)


def _reference(args: argparse.Namespace, stack: contextlib.ExitStack) -> int:
    from ..cosim.engine.results import verdict_line
    from ..cosim.output.run_files import write_result
    from ..cosim.run.reference_run import run_reference

    table = not args.scenarios
    if table:
        args.scenarios = list(PAPER_SIM)
    try:
        scenarios = load_all(args, overrides=False)
        folders = [] if table else claim_folders(
            stack, [(sc.source, out_dir(args, sc.name, len(scenarios), "-reference"))
                    for sc in scenarios], "--out", args.force)
        results = [run_reference(sc, progress=True) for sc in scenarios]
    except ScenarioError as exc:
        return bad_input(exc)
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
        return EXIT_OK if all(r.completed for r in results) else EXIT_FAIL
    for r, folder in zip(results, folders):
        try:
            write_result(r, folder, fmt=args.format)
        except OutputWriteError as exc:
            error(exc)
            return EXIT_FAIL
        print(verdict_line(r))
    return EXIT_OK if all(r.passed for r in results) else EXIT_FAIL


def _cmd_compare(args: argparse.Namespace) -> int:
    with contextlib.ExitStack() as stack:
        return _compare(args, stack)


def _compare(args: argparse.Namespace, stack: contextlib.ExitStack) -> int:
    import numpy as np

    from ..cosim.output.plots import plot_compare
    from ..cosim.output.run_files import write_outputs
    from ..cosim.run.checked_run import compare

    try:
        sc = load_one(args)
        out = Path(args.out) if args.out else out_dir(args, sc.name, 1, "-compare")
        (folder,) = claim_folders(stack, [(sc.source, out)], "--out", args.force)
        cos, ref = compare(sc, fmu_paths(args, sc.experiment.fmus), progress=not args.quiet)
    except ScenarioError as exc:
        return bad_input(exc)
    sig = sc.checks.signal
    dy_max, t_at = cos.extra["reference_max_abs_dy"], cos.extra["reference_max_abs_dy_time"]
    try:
        with folder.write() as tmp:
            write_outputs(cos, tmp / "cosimulation")
            write_outputs(ref, tmp / "reference")
            if np.isfinite(dy_max):
                plot_compare(cos.time, cos.columns[sig],
                             np.interp(cos.time, ref.time, ref.columns[sig]), sc.name, tmp)
            data = {"scenario": sc.name, "signal": sig, "max_abs_dy": dy_max, "at_time": t_at,
                    "step": sc.experiment.step, "algorithm": sc.experiment.algorithm,
                    "cosimulation_completed": cos.completed,
                    "cosimulation_error": None if cos.error is None else str(cos.error),
                    "t_end": cos.t_end}
            (tmp / "compare.json").write_text(json.dumps(data, indent=2) + "\n",
                                              encoding="utf-8")
    except OutputWriteError as exc:
        error(exc)
        return EXIT_FAIL
    if not np.isfinite(dy_max):
        print(f"{sc.name}: nothing to compare (cosimulation: {cos.error}, reference: {ref.error})")
        return EXIT_FAIL
    print(f"{sc.name}: max |dy| = {dy_max*1e3:.6f} mm at t = {t_at:.4f} s "
          f"({sc.experiment.algorithm}, step {sc.experiment.step:g} s"
          f"{'' if cos.completed else ', co-simulation stopped: ' + str(cos.error)})")
    if args.tol is not None:
        return EXIT_OK if cos.completed and dy_max <= args.tol else EXIT_FAIL
    return EXIT_OK if cos.completed else EXIT_FAIL


def add_format(p: argparse.ArgumentParser) -> None:
    p.add_argument("--format", choices=("csv", "mat"), default="csv",
                   help="the time series as timeseries.csv (default) or timeseries.mat "
                        "(MATLAB v5: one variable per signal, with the names and units)")


def register(sub: argparse._SubParsersAction) -> None:
    for name, func, text in (("run", _cmd_run, "run scenarios through the FMUs"),
                             ("check", _cmd_check, "run scenarios; exit 1 if a check fails")):
        p = sub.add_parser(name, help=text)
        p.add_argument("scenarios", nargs="+", metavar="SCENARIO",
                       help="scenario file or name in scenarios/")
        p.add_argument("--out", default=None,
                       help="output folder (default results/<scenario>/; DIR/<scenario>/ "
                            "for several)")
        add_fmu_dir(p)
        add_overrides(p)
        add_force(p)
        add_format(p)
        p.add_argument("--input", default=None, metavar="FILE.csv",
                       help="drive unconnected FMU inputs from a CSV file (fmpy's convention: "
                            "a time column, then INSTANCE.INPUT columns; linear for continuous "
                            "inputs, held for discrete ones; docs/interop.md, 'Input files')")
        if name == "run":
            p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
            p.add_argument("--versus", default=None, metavar="OTHER",
                           help="also run OTHER (a scenario name or file, looked up next to "
                                "SCENARIO first) into its own folder and overlay it in "
                                "SCENARIO's figures; OTHER does not set the exit code "
                                "(default: the scenario's [plots] versus; none: no twin)")
        else:
            p.add_argument("--plots", action="store_true", help="also write the PNG plots")
        p.set_defaults(func=func)

    p = sub.add_parser("reference", help="the monolithic continuous-time reference of scenarios")
    p.add_argument("scenarios", nargs="*", metavar="SCENARIO",
                   help="scenario files (default: table of the four paper simulation scenarios)")
    p.add_argument("--out", default=None,
                   help="output folder (default results/<scenario>-reference/)")
    add_format(p)
    add_force(p)
    p.set_defaults(func=_cmd_reference)

    p = sub.add_parser("compare", help="co-simulation against the monolithic reference")
    p.add_argument("scenario", metavar="SCENARIO")
    p.add_argument("--out", default=None,
                   help="output folder (default results/<scenario>-compare/)")
    p.add_argument("--tol", type=float, default=None, help="exit 1 if max |dy| > TOL (m)")
    add_fmu_dir(p)
    add_overrides(p)
    add_force(p)
    p.set_defaults(func=_cmd_compare)
