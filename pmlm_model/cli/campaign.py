"""``pmlm campaign`` and ``pmlm sweep``: Monte Carlo campaigns and parameter grids on Dask."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..cosim.errors import OptionError, ScenarioError
from ..cosim.output.output_folder import OutputFolder
from ..cosim.scenario.memory_budget import check_rows
from .common import (
    EXIT_FAIL,
    EXIT_OK,
    add_fmu_dir,
    add_force,
    add_overrides,
    bad_input,
    error,
    file_name,
    fmu_paths,
    overridden,
    writable_dir,
)


def _overridden(sc, args: argparse.Namespace):
    return overridden(sc, args)


def _fmus(args: argparse.Namespace, sc, vs=None) -> dict[str, Path]:
    """The FMUs of the campaign's kind (SCENARIO's and a versus scenario's, one kind)."""
    if vs is not None and vs.experiment.fmus != sc.experiment.fmus:
        raise OptionError("--fmus", f"one kind of FMUs for {sc.name} and its versus "
                          f"scenario {vs.name} (give --fmus)",
                          f"{sc.experiment.fmus} and {vs.experiment.fmus}")
    return fmu_paths(args, sc.experiment.fmus)


def _show_progress(args: argparse.Namespace) -> bool:
    from ..campaign.tasks import _show_progress

    return _show_progress(args.quiet)


def _check_workers(args: argparse.Namespace) -> None:
    """--workers >= 0; a --scheduler that answers and whose workers have pmlm-model."""
    if args.workers < 0:
        raise OptionError("--workers", "an integer >= 0", args.workers)
    if args.scheduler:
        from ..campaign.tasks import check_scheduler

        check_scheduler(args.scheduler)


def _cmd_campaign(args: argparse.Namespace) -> int:
    """Exit 0 if every sample of SCENARIO passed, 1 otherwise, 2 on bad input.

    With a versus scenario (``--versus`` or the table's ``versus``) both run on the
    same samples and the exit code is SCENARIO's: the other is the comparison.
    """
    from ..campaign.spec import (
        campaign_scenario,
        check_sample,
        draw_sample,
        load_campaign,
        load_versus,
        versus_path,
    )
    from ..cosim.scenario.scenario_file import resolve_scenario

    folder, record = None, None
    try:
        if args.resume is not None:
            record = _resume_args(args)
        elif args.scenario is None:
            raise OptionError("SCENARIO", "a scenario (or --resume OUT)")
        path = resolve_scenario(args.scenario)
        sc0, spec = load_campaign(path)
        sc = _overridden(campaign_scenario(sc0, spec), args)
        _check_workers(args)
        if args.samples is not None and args.samples < 1:
            raise OptionError("--samples", "an integer >= 1", args.samples)
        seed = args.seed if args.seed is not None else (spec.seed or 0)
        first = draw_sample(sc, spec, seed, args.replay if args.replay is not None else 0)
        check_sample(sc, first)
        other = args.versus if args.versus is not None else spec.versus
        vs = None
        if other and other.lower() != "none":
            vs = _overridden(load_versus(sc, spec, versus_path(path, other), first), args)
        n = args.samples or spec.samples or 100
        check_rows(*(("command line", "--samples") if args.samples else
                     (str(path), "campaign.samples")), n * (2 if vs else 1),
                   "campaign samples" + (" x 2 scenarios" if vs else ""),
                   sc.experiment.max_memory)
        kind = ("versus" if vs else "campaign") if args.replay is None else \
            f"replay-{args.replay}"
        out = Path(args.out) if args.out else Path("results") / f"{file_name(sc.name)}-{kind}"
        if args.replay is None:  # claimed before anything runs (a replay: its own)
            folder = OutputFolder(out, "--resume" if args.resume is not None else "--out",
                                  args.force).claim()
        fmus = _fmus(args, sc, vs)
        digests = _digests(sc, spec, fmus)
        if record is not None:
            _check_record(record, digests, n, path, out)
    except ScenarioError as exc:
        if folder is not None:
            folder.release()
        return bad_input(exc)
    if args.replay is not None:
        return _replay(args, sc, vs, spec, seed, fmus, out)
    if vs is not None:
        from ..campaign.tasks import ClusterError

        try:
            return _versus(args, sc, vs, spec, n, seed, fmus, out, folder)
        except ClusterError as exc:
            error(f"{exc}: the finished samples of both scenarios are in {out}/*/samples.csv;"
                  " no comparison written")
            return EXIT_FAIL
        finally:
            folder.release()
    from ..campaign.journal import JournalError
    from ..campaign.runs import run_campaign
    from ..campaign.tasks import ClusterError

    invocation = {"scenario": str(Path(path).resolve()), "set": list(args.set),
                  "step": args.step, "stop": args.stop, "algorithm": args.algorithm,
                  "max_steps": args.max_steps, "max_memory": args.max_memory,
                  "fmus": args.fmus, "seed": seed, "samples": n, **digests}
    try:
        summ = run_campaign(sc, spec, n, seed, fmus, folder, args.workers, args.scheduler,
                            _show_progress(args), plots=not args.no_plots,
                            resume=args.resume is not None, invocation=invocation)
    except JournalError as exc:
        return bad_input(f"--resume: {exc}")
    except ClusterError as exc:  # the finished rows are in samples.csv, summarised
        error(f"{exc}: {exc.finished} of {n} samples finished, their rows are in "
              f"{out / 'samples.csv'}; continue with: pmlm campaign --resume {out}")
        return EXIT_FAIL
    finally:
        folder.release()
    done = summ["samples"]
    print(_campaign_line(sc.name, summ, done) + f"; {summ['wall_time_s']:.1f} s wall -> {out}")
    if done:
        print(_bound_line(summ))
    _error_line(out)
    if summ["interrupted"]:
        print(f"  interrupted: {done} of {n} samples finished, their rows are in "
              f"{out / 'samples.csv'} and the statistics above are over those {done}; "
              f"continue with: pmlm campaign --resume {out}")
        return EXIT_FAIL
    _worst_line(out, summ, args.scenario)
    return EXIT_OK if summ["passed"] == n else EXIT_FAIL


#: The options that define a campaign's samples besides SCENARIO, --set and --seed:
#: --resume takes them from the folder's record (given, they must equal it).
SAMPLE_OPTIONS = ("step", "stop", "algorithm", "max_steps", "fmus")


def _resume_args(args: argparse.Namespace) -> dict:
    """``--resume OUT``: the scenario, overrides, seed and sample count OUT's
    campaign.json recorded (``--samples`` may raise the count); returns the record."""
    from ..campaign.runs import read_invocation

    for opt, given in (("SCENARIO", args.scenario is not None),
                       ("--replay", args.replay is not None),
                       ("--versus", args.versus not in (None, "none")), ("--set", args.set),
                       ("--seed", args.seed is not None), ("--out", args.out is not None)):
        if given:
            raise OptionError(f"--resume with {opt}",
                                "no SCENARIO, --replay, --versus, --set, --seed or --out: "
                                "the campaign folder records them")
    try:
        inv = read_invocation(Path(args.resume))
    except ValueError as exc:
        raise OptionError("--resume", "a folder of an interrupted "
                            "pmlm campaign", str(exc)) from None
    args.scenario, args.set, args.seed = inv["scenario"], list(inv.get("set") or []), \
        inv.get("seed")
    changed = []
    for key in SAMPLE_OPTIONS:
        given, recorded = getattr(args, key), inv.get(key)
        opt = "--" + key.replace("_", "-")
        if given is not None and given != recorded:
            changed.append((f"{opt} {given}", f"{opt} {recorded}" if recorded is not None
                            else f"no {opt}"))
        setattr(args, key, recorded)
    if changed:
        raise OptionError(f"--resume {args.resume} with "
                            + ", ".join(g for g, _ in changed),
                            "none of them, or what the campaign ran with ("
                            + ", ".join(r for _, r in changed)
                            + "): --resume cannot change its samples")
    if args.max_memory is None:  # --max-memory may raise it
        args.max_memory = inv.get("max_memory")
    if args.samples is None:
        args.samples = inv.get("samples")
    args.versus, args.out = "none", args.resume
    return inv


def _digests(sc, spec, fmus: dict[str, Path]) -> dict[str, str]:
    """SHA-256 of what the samples run: the scenario (spec.scenario_digest) and the FMUs."""
    from ..campaign.spec import scenario_digest
    from ..campaign.tasks import FmuBundle

    return {"scenario_sha256": scenario_digest(sc, spec),
            "fmus_sha256": FmuBundle.from_paths(fmus).key}


def _check_record(record: dict, digests: dict[str, str], n: int, path, out: Path) -> None:
    """--resume continues only the campaign OUT holds (ScenarioError naming what changed):
    the same scenario content and FMUs, and at least as many samples as it finished."""
    import csv
    import os
    import stat

    what = {"scenario_sha256": f"the content of {path} (or of the [campaign] table)",
            "fmus_sha256": "the FMUs (another build or --fmu-dir)"}
    for key, text in what.items():
        if record.get(key) != digests[key]:
            if record.get(key) is None:
                raise OptionError(f"--resume {out}", "a campaign folder "
                                    "written by this pmlm-model version (it records no "
                                    f"{key}): run the campaign anew")
            raise OptionError(f"--resume {out}", "the scenario and FMUs "
                                f"the campaign ran with: {text} changed since (SHA-256 "
                                f"{digests[key][:12]}, recorded {record[key][:12]}); run "
                                "it anew into another --out")
    table = out / "samples.csv"
    try:  # a regular file only (the journal refuses anything else, and says why)
        if not stat.S_ISREG(os.lstat(table).st_mode):
            return
        with table.open(encoding="utf-8", newline="") as fh:
            done = sorted(int(r["sample"]) for r in csv.DictReader(fh))
    except (OSError, KeyError, ValueError, csv.Error):
        return  # nothing readable: the journal says what is wrong with it
    if done and done[-1] >= n:
        raise OptionError(f"--resume {out} with --samples",
                            f"at least {done[-1] + 1}: {table} holds "
                            f"{len(done)} finished samples (up to sample {done[-1]}), "
                            "which --resume keeps", n)


def _sets(sample):
    from ..campaign.spec import to_sets

    return to_sets(sample)


def _campaign_line(name: str, summ: dict, n: int) -> str:
    w = summ["worst_margin"]
    worst = f"{w['margin'] * 1e3:.3f} mm (sample {w['sample']})" if w else "n/a"
    q = summ["quantiles"]["maxe"]
    maxe = f"{q['q50'] * 1e3:.3f} / {q['q100'] * 1e3:.3f} mm" if q["q50"] is not None else "n/a"
    win = summ["window"]
    return (f"{name}: {n} samples over {win['start']:g}-{win['stop']:g} s, "
            f"{summ['passed']} passed, {summ['violations']} bound "
            f"violations, {summ['failed']} failed; worst margin {worst}; MAXE median/max {maxe}; "
            f"most influential: {summ['most_influential']}")


def _bound_line(summ: dict) -> str:
    b = summ["bound"]
    v, s = b["violations"], b["not_shown_inside"]
    return (f"  violation probability: {v['k']} of {v['n']} violated, one-sided 95 % "
            f"Clopper-Pearson upper bound {v['upper']:.4g}; not shown inside (violated or "
            f"stopped early): {s['k']}, upper bound {s['upper']:.4g}")


def _error_line(out: Path) -> None:
    """The first sample that stopped with an error, and how many did (a full TMPDIR, a
    removed FMU: every sample fails the same way, and the summary alone would not say
    why)."""
    import csv

    try:
        with (out / "samples.csv").open(encoding="utf-8") as fh:
            bad = [r for r in csv.DictReader(fh) if r.get("error")]
    except OSError:
        return
    if bad:
        print(f"  {len(bad)} sample{'s' if len(bad) > 1 else ''} stopped with an error "
              f"(column error of {out / 'samples.csv'}), the first: sample "
              f"{bad[0]['sample']}: {bad[0]['error']}")


def _worst_line(out: Path, summ: dict, scenario: str) -> None:
    """The worst sample's row, as --replay prints it, and the command that replays it."""
    import csv

    from ..campaign.journal import parse_value
    from ..campaign.replay import row_line

    w = summ["worst_margin"]
    if w is None:
        return
    with (out / "samples.csv").open(encoding="utf-8") as fh:
        row = next(r for r in csv.DictReader(fh) if r["sample"] == str(w["sample"]))
    parsed = {k: parse_value(v) for k, v in row.items()}
    win = summ["window"]
    print(f"  worst {row_line(parsed, (win['start'], win['stop'], win['final_window_start']))}")
    print(f"  replay it alone: pmlm campaign {scenario} --replay {w['sample']}")


def _versus(args, sc, vs, spec, n: int, seed: int, fmus, out: Path, folder) -> int:
    from ..campaign.versus import run_versus

    data, _ = run_versus(sc, vs, spec, n, seed, fmus, folder, args.workers, args.scheduler,
                      _show_progress(args), plots=not args.no_plots, replay_hint=args.scenario)
    if data.get("interrupted"):
        done = ", ".join(f"{k}: {v}" for k, v in data["finished"].items())
        print(f"interrupted: finished samples of {n} ({done}) are in {out}/*/samples.csv; "
              "no comparison written")
        return EXIT_FAIL
    w = data["window"]
    print(f"{data['samples']} samples (seed {seed}) over {w['start']:g}-{w['stop']:g} s, "
          "the same for both; "
          f"{data['wall_time_s']:.1f} s wall -> {out}")
    head = (f"{'scenario':40s} {'violated':>9s} {'share':>7s} {'95% upper':>9s} "
            f"{'failed':>6s} {'margin min mm':>13s} {'median mm':>10s}  worst sample")
    print(head)
    for c in data["controllers"]:
        v = c["bound"]["violations"]
        q = c["margin_mm"]["quantiles"]
        w = c["worst"]
        lo = "n/a" if q["q0"] is None else f"{q['q0']:.4f}"
        med = "n/a" if q["q50"] is None else f"{q['q50']:.4f}"
        print(f"{c['scenario']:40s} {v['k']:>5d}/{v['n']:<3d} {v['share']:7.3f} "
              f"{v['upper']:9.4f} {c['failed']:6d} {lo:>13s} {med:>10s}  "
              f"{'-' if w is None else w['sample']}")
    print(f"most influential on the margin: {data['most_influential_margin']}")
    a = data["controllers"][0]
    return EXIT_OK if a["passed"] == data["samples"] else EXIT_FAIL


def _replay(args, sc, vs, spec, seed: int, fmus, out: Path) -> int:
    from ..campaign.replay import replay, row_line, row_window
    from ..cosim.output.output_folder import OutputFolder, OutputWriteError

    ok = True
    sides = [sc] + ([vs] if vs is not None else [])
    folders = [OutputFolder(out / file_name(s.name) if vs is not None else out, "--out")
               for s in sides]
    try:
        for f in folders:
            f.claim()
    except ScenarioError as exc:  # a foreign or busy folder: nothing ran
        for f in folders:
            f.release()
        return bad_input(exc)
    try:
        for i, (s, folder) in enumerate(zip(sides, folders)):
            where = folder.target
            try:
                row, _ = replay(s, spec, seed, args.replay, fmus, folder, plots=not args.no_plots)
            except OutputWriteError as exc:  # a full disk...: the previous content is kept
                error(exc)
                return EXIT_FAIL
            print(f"{s.name} (seed {seed}) {row_line(row, row_window(s, spec))} -> {where}")
            ok = ok and (i > 0 or bool(row["passed"]))
    finally:
        for f in folders:
            f.release()
    return EXIT_OK if ok else EXIT_FAIL


def _cmd_sweep(args: argparse.Namespace) -> int:
    """Exit 0 if every grid point passed, 1 otherwise, 2 on bad input."""
    from ..campaign.runs import parse_grid, run_sweep, sweep_points
    from ..cosim.scenario.scenario_file import load_scenario, resolve_scenario

    try:
        sc = _overridden(load_scenario(resolve_scenario(args.scenario)), args)
        grid = parse_grid(args.param)
        sweep_points(sc, grid)
        _check_workers(args)
        out = Path(args.out) if args.out else Path("results") / f"{file_name(sc.name)}-sweep"
        folder = OutputFolder(out, "--out", args.force).claim()  # before anything runs
        fmus = _fmus(args, sc)
    except ScenarioError as exc:
        return bad_input(exc)
    from ..campaign.tasks import ClusterError
    from ..cosim.output.output_folder import OutputWriteError

    try:
        data = run_sweep(sc, grid, fmus, folder, args.workers, args.scheduler,
                         _show_progress(args), args.settle, plots=not args.no_plots)
    except OutputWriteError as exc:  # a full disk...: the previous content is kept
        error(exc)
        return EXIT_FAIL
    except ClusterError as exc:  # nothing written: a sweep's folder is replaced whole
        error(f"{exc}: the sweep stopped; nothing was written to {out} (a sweep is written "
              "when all its points ran)")
        return EXIT_FAIL
    finally:
        folder.release()
    if data["interrupted"]:
        print(f"{sc.name}: interrupted: {len(data['points'])} of {data['points_requested']} "
              f"points finished, written to {out}")
        return EXIT_FAIL
    keys, rows, ex = list(grid), data["points"], sc.experiment
    print(f"{sc.name} over {ex.start:g}-{ex.stop:g} s: ultimate error = max |e| for t >= "
          f"{data['final_window_start']:g} s ({ex.algorithm}, step {ex.step:g} s)")
    print("  ".join(f"{k:>18s}" for k in keys) + f"  {'ult. e mm':>10s} {'MAXE mm':>9s} "
          f"{'RMSE mm':>9s} {'y_max mm':>9s} {'y_min mm':>9s}  error")
    nan = float("nan")
    for r in rows:
        def mm(key: str, r: dict = r) -> float:
            v = r.get(key)
            return nan if v is None else v * 1e3
        print("  ".join(f"{r[k]:18g}" for k in keys)
              + f"  {mm('ultimate_error'):10.4f} {mm('maxe'):9.4f} {mm('rmse'):9.4f} "
              f"{mm('y_max'):9.3f} {mm('y_min'):9.3f}  {r['error'][:80]}")
    print(f"{len(rows)} points, {data['wall_time_s']:.1f} s wall -> {out}")
    return EXIT_OK if all(r["passed"] for r in rows) else EXIT_FAIL


def _cmd_campaign_report(args: argparse.Namespace) -> int:
    """Run the stress campaigns, write docs/campaigns.{json,md} and the figures."""
    from ..campaign.page import MAIN, PAIRS, render_page, write_page

    docs = Path(args.docs)
    if args.render_only:
        try:
            md = render_page(docs)
        except (OSError, ValueError) as exc:
            return bad_input(f"--render-only: cannot read {docs / 'campaigns.json'}: {exc}")
        print(f"wrote {md}")
        return EXIT_OK
    try:
        _check_workers(args)
        for opt, n in (("--samples", args.samples), ("--other-samples", args.other_samples)):
            if n < 0:
                raise OptionError(opt, "an integer >= 0", n)
        writable_dir(docs, "--docs")
        writable_dir(Path(args.work), "--work")
        fmus = fmu_paths(args)
    except ScenarioError as exc:
        return bad_input(exc)
    samples = {tag: args.samples if tag in MAIN else args.other_samples for tag in PAIRS}
    md = write_page(docs, Path(args.work), samples=samples, workers=args.workers,
                    scheduler=args.scheduler, fmus=fmus, progress=_show_progress(args))
    print(f"wrote {md}")
    return EXIT_OK


def register(sub: argparse._SubParsersAction) -> None:
    for name, func, text in (
            ("campaign", _cmd_campaign, "Monte Carlo campaign over the scenario's [campaign] "
                                        "table"),
            ("sweep", _cmd_sweep, "grid over FMU parameters: ultimate tracking error per point")):
        p = sub.add_parser(name, help=text)
        p.add_argument("scenario", metavar="SCENARIO", nargs="?" if name == "campaign" else None)
        if name == "campaign":
            p.add_argument("--resume", default=None, metavar="OUT",
                           help="continue the interrupted campaign in OUT (its scenario, "
                                "overrides, seed and samples are recorded there): the "
                                "finished samples are kept, the others run")
            p.add_argument("--samples", type=int, default=None,
                           help="number of samples (default: [campaign] samples, else 100)")
            p.add_argument("--seed", type=int, default=None,
                           help="random seed (default: [campaign] seed, else 0)")
            p.add_argument("--versus", default=None, metavar="SCENARIO",
                           help="also run this scenario on the same samples and compare "
                                "(default: [campaign] versus; 'none': do not)")
            p.add_argument("--replay", type=int, default=None, metavar="INDEX",
                           help="run sample INDEX alone (and on the versus scenario), write "
                                "its full results, print its campaign row")
        else:
            p.add_argument("--param", action="append", default=[], metavar="FMU.PARAM=V1,V2,..",
                           help="grid values of a parameter (repeatable: Cartesian product)")
            p.add_argument("--settle", type=float, default=None,
                           help="ultimate error = max |e| for t >= SETTLE s "
                                "(default: the last 20 %% of the run, as pmlm run)")
        p.add_argument("--workers", type=int, default=2,
                       help="local Dask worker processes, 1 thread each (0: in-process)")
        p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="an existing dask.distributed scheduler instead of a local cluster")
        p.add_argument("--out", default=None,
                       help=f"output folder (default results/<scenario>-{name}/)")
        p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
        add_force(p)
        add_fmu_dir(p)
        add_overrides(p)
        p.set_defaults(func=func)
    _register_report(sub)


def _register_report(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("campaign-report", help="run the stress campaigns (constrained against "
                                               "unconstrained), write docs/campaigns.md")
    p.add_argument("--samples", type=int, default=100,
                   help="samples of the pairs 0.2 mm from the bound (default 100)")
    p.add_argument("--other-samples", type=int, default=25,
                   help="samples of the pairs 1 mm from the bound (default 25; 0: skip)")
    p.add_argument("--workers", type=int, default=2,
                   help="local Dask worker processes, 1 thread each (0: in-process)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="an existing dask.distributed scheduler instead of a local cluster")
    p.add_argument("--docs", default="docs", help="folder of the page (default docs/)")
    p.add_argument("--work", default="results/campaign-report", help="where the runs' files go")
    p.add_argument("--render-only", action="store_true",
                   help="only render docs/campaigns.md from docs/campaigns.json")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_fmu_dir(p)
    p.set_defaults(func=_cmd_campaign_report)
