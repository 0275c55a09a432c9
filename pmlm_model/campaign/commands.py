"""The ``pmlm campaign`` and ``pmlm sweep`` commands."""

from __future__ import annotations

import itertools
import json
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

from ..cosim.scenario import Scenario, ScenarioError, load_scenario
from .outputs import _json, campaign_summary, plot_campaign, plot_sweep, write_table
from .spec import (
    _settle_time,
    campaign_scenario,
    deviations,
    draw_samples,
    flatten,
    load_campaign,
    to_sets,
)
from .tasks import RESULT_KEYS, _show_progress, execute


def _fmu_paths(args) -> dict[str, str]:
    from ..build import ensure_fmus

    return {k: str(Path(p).resolve()) for k, p in ensure_fmus(args.fmu_dir).items()}


def _overridden(sc: Scenario, args) -> Scenario:
    return sc.with_overrides(args.set, args.step, args.stop, args.algorithm)


def cmd_campaign(args) -> int:
    """``pmlm campaign``: exit 0 if every sample passed, 1 otherwise, 2 on bad input."""
    from ..cli import EXIT_BAD_INPUT, EXIT_FAIL, EXIT_OK, resolve

    try:
        sc0, spec = load_campaign(resolve(args.scenario))
        sc = _overridden(campaign_scenario(sc0, spec), args)
        if args.workers < 0:
            raise ScenarioError("command line", "--workers", "an integer >= 0", args.workers)
    except ScenarioError as exc:
        print(f"pmlm: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    n = args.samples or spec.samples or 100
    seed = args.seed if args.seed is not None else (spec.seed or 0)
    samples = draw_samples(sc, spec, n, seed)
    fmus = _fmu_paths(args)
    wall = time.perf_counter()
    rows_out = execute([to_sets(s) for s in samples], sc, fmus, args.workers, args.scheduler,
                       _show_progress(args.quiet), spec.settle, desc=sc.name)
    wall = time.perf_counter() - wall
    rows = [{"sample": i, **flatten(s), **deviations(s, sc, spec), **r}
            for i, (s, r) in enumerate(zip(samples, rows_out))]
    params = [k for k in rows[0] if k not in RESULT_KEYS and k != "sample"] if rows else []
    out = Path(args.out) if args.out else Path("results") / f"{sc.name}-campaign"
    out.mkdir(parents=True, exist_ok=True)
    write_table(out / "samples.csv", rows)
    summ = campaign_summary(sc, spec, rows, params, seed, args.workers, args.scheduler, wall)
    (out / "campaign.json").write_text(json.dumps(summ, indent=2) + "\n", encoding="utf-8")
    if not args.no_plots:
        plot_campaign(rows, summ, out)
    w = summ["worst_margin"]
    worst = f"{w['margin'] * 1e3:.3f} mm (sample {w['sample']})" if w else "n/a"
    q = summ["quantiles"]["maxe"]
    maxe = f"{q['q50'] * 1e3:.3f} / {q['q100'] * 1e3:.3f} mm" if q["q50"] is not None else "n/a"
    print(f"{sc.name}: {n} samples, {summ['passed']} passed, {summ['violations']} bound "
          f"violations, {summ['failed']} failed; worst margin {worst}; MAXE median/max {maxe}; "
          f"most influential: {summ['most_influential']}; {wall:.1f} s wall -> {out}")
    return EXIT_OK if summ["passed"] == n else EXIT_FAIL


def parse_grid(items: list[str]) -> dict[str, list[float]]:
    """``--param INSTANCE.PARAMETER=v1,v2,...`` items -> key -> values."""
    grid: dict[str, list[float]] = {}
    for item in items:
        key, sep, text = item.partition("=")
        try:
            values = [float(v) for v in text.split(",") if v.strip()]
        except ValueError:
            values = []
        if not sep or "." not in key or not values:
            raise ScenarioError("command line", f"--param {item}",
                                "INSTANCE.PARAMETER=v1,v2,... (numbers)")
        grid[key.strip()] = values
    return grid


def cmd_sweep(args) -> int:
    """``pmlm sweep``: exit 0 if every grid point passed, 1 otherwise, 2 on bad input."""
    from ..cli import EXIT_BAD_INPUT, EXIT_FAIL, EXIT_OK, resolve

    try:
        sc = _overridden(load_scenario(resolve(args.scenario)), args)
        sc = replace(sc, checks=replace(sc.checks, max_dy=None))
        grid = parse_grid(args.param)
        if not grid:
            raise ScenarioError("command line", "--param", "at least one INSTANCE.PARAMETER=...")
        keys = list(grid)
        points = [dict(zip(keys, vals)) for vals in itertools.product(*grid.values())]
        for p in points[:1]:  # validate the keys before starting workers
            sc.with_overrides(to_sets(p))
    except ScenarioError as exc:
        print(f"pmlm: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    fmus = _fmu_paths(args)
    wall = time.perf_counter()
    rows_out = execute([to_sets(p) for p in points], sc, fmus, args.workers, args.scheduler,
                       _show_progress(args.quiet), args.settle, desc=f"{sc.name} sweep")
    wall = time.perf_counter() - wall
    rows = [{**p, **r} for p, r in zip(points, rows_out)]
    out = Path(args.out) if args.out else Path("results") / f"{sc.name}-sweep"
    out.mkdir(parents=True, exist_ok=True)
    write_table(out / "sweep.csv", rows)
    settle = _settle_time(sc, args.settle)
    ex = sc.experiment
    (out / "sweep.json").write_text(json.dumps(_json({
        "scenario": sc.name, "source": sc.source, "grid": grid, "settle": settle,
        "experiment": {"start": ex.start, "stop": ex.stop, "step": ex.step,
                       "algorithm": ex.algorithm},
        "points": rows, "wall_time_s": wall}), indent=2) + "\n", encoding="utf-8")
    if not args.no_plots:
        plot_sweep([r for r in rows if math.isfinite(r["ultimate_e"])] or rows, keys, sc.name, out)
    print(f"{sc.name}: ultimate error = max |e| for t >= {settle:g} s ({ex.algorithm}, "
          f"step {ex.step:g} s)")
    print("  ".join(f"{k:>18s}" for k in keys) + f"  {'ult. e mm':>10s} {'MAXE mm':>9s} "
          f"{'RMSE mm':>9s} {'y_max mm':>9s} {'y_min mm':>9s}  error")
    for r in rows:
        print("  ".join(f"{r[k]:18g}" for k in keys)
              + f"  {r['ultimate_e'] * 1e3:10.4f} {r['maxe'] * 1e3:9.4f} {r['rmse'] * 1e3:9.4f} "
              f"{r['y_max'] * 1e3:9.3f} {r['y_min'] * 1e3:9.3f}  {r['error'][:80]}")
    print(f"{len(rows)} points, {wall:.1f} s wall -> {out}")
    return EXIT_OK if all(r["passed"] for r in rows) else EXIT_FAIL
