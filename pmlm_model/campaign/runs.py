"""Campaigns and sweeps as library calls: samples -> tasks -> tables, JSON and plots."""

from __future__ import annotations

import itertools
import json
import math
import os
import threading
import time
from collections.abc import Iterable
from dataclasses import replace
from pathlib import Path
from typing import Any

from ..cosim.errors import OptionError
from ..cosim.output.output_folder import OutputFolder
from ..cosim.scenario.bounded_read import read_text
from ..cosim.scenario.load_checks import CombinationError
from ..cosim.scenario.memory_budget import check_rows
from ..cosim.scenario.scenario_file import Scenario
from ..fmus.kinds import kind_of
from .campaign_files import _json, campaign_summary, plot_campaign, plot_sweep, write_table
from .journal import SampleJournal
from .spec import (
    CampaignSpec,
    deviations,
    draw_sample,
    flatten,
    iter_samples,
    to_sets,
    ultimate_window_start,
)
from .tasks import RESULT_KEYS, ClusterError, execute, stream


def _paths(fmus: dict[str, Path]) -> dict[str, str]:
    return {k: str(Path(p).resolve()) for k, p in fmus.items()}


def write_json(path: Path, data: Any) -> None:
    """A JSON file replaced in one rename (never half written)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with tmp.open("w", encoding="utf-8") as fh:
        fh.write(json.dumps(data, indent=2) + "\n")
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


#: Every file a campaign may write into its folder (the folder's marker lists them first).
CAMPAIGN_FILES = ("samples.csv", "campaign.json", "margin_hist.png", "maxe_scatter.png")


def output_folder(out: Path | OutputFolder) -> tuple[OutputFolder, bool]:
    """``out`` as a claimed OutputFolder, and whether the caller must release it (a
    path given: claimed here; a foreign or busy folder raises ScenarioError)."""
    if isinstance(out, OutputFolder):
        return out.claim(), False
    return OutputFolder(out).claim(), True


def read_invocation(out: Path) -> dict[str, Any]:
    """What ``pmlm campaign`` recorded in OUT/campaign.json to continue it (ValueError)."""
    path = out / "campaign.json"
    try:  # bounded, a regular file only (a FIFO or /dev/zero must not block or fill memory)
        data = json.loads(read_text(path, str(path), limit=1 << 24))
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: not a campaign's campaign.json ({exc})") from None
    inv = data.get("invocation") if isinstance(data, dict) else None
    if not isinstance(inv, dict) or not isinstance(inv.get("scenario"), str):
        raise ValueError(f"{path}: records no campaign invocation to continue")
    return inv


def run_campaign(sc: Scenario, spec: CampaignSpec, samples: int, seed: int,
                 fmus: dict[str, Path], out: Path | OutputFolder, workers: int = 2,
                 scheduler: str | None = None, progress: bool = False,
                 plots: bool = True, resume: bool = False,
                 invocation: dict[str, Any] | None = None) -> dict[str, Any]:
    """Draw ``samples`` samples of ``spec`` (``sc`` already windowed by
    ``campaign_scenario``), run them, write samples.csv (row by row, as they finish),
    campaign.json and the plots into ``out``; returns the summary (campaign.json's
    content). ``resume``: keep the rows of out/samples.csv and run the others. ``out``
    is a pmlm output folder written in place (``OutputFolder.live``): a foreign folder
    or one another campaign is writing is refused (ScenarioError) before anything runs.

    A stop request (SIGINT/SIGTERM) ends it after the samples finished by then:
    their rows are kept, the summary covers them only (``interrupted``: true,
    ``samples`` of ``samples_requested``), no plots.
    """
    folder, own = output_folder(out)
    try:
        target = folder.live(CAMPAIGN_FILES, keep=resume)
        draws = itertools.islice(enumerate(iter_samples(sc, spec, seed)), samples)
        return run_drawn(sc, spec, draws, seed, fmus, target, workers, scheduler, progress,
                         plots, total=samples, resume=resume, invocation=invocation)[0]
    finally:
        if own:
            folder.release()


def _prefetch_statistics() -> None:
    """Import scipy.stats (the summary's rank correlations and bounds) in the background
    while the samples run: a stopped campaign then writes its summary at once instead of
    after a multi-second import."""
    def load() -> None:
        try:
            import scipy.stats  # noqa: F401
        except Exception:  # noqa: BLE001 - the summary imports it again and reports
            pass

    threading.Thread(target=load, name="pmlm-prefetch-scipy", daemon=True).start()


def _header(sc: Scenario, spec: CampaignSpec, seed: int) -> list[str]:
    first = draw_sample(sc, spec, seed, 0)
    return ["sample", *flatten(first), *deviations(first, sc, spec), *RESULT_KEYS]


def run_drawn(sc: Scenario, spec: CampaignSpec, drawn: Iterable, seed: int,
              fmus: dict[str, Path], out: Path, workers: int = 2,
              scheduler: str | None = None, progress: bool = False,
              plots: bool = True, total: int | None = None, resume: bool = False,
              invocation: dict[str, Any] | None = None
              ) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Run drawn samples: a list (``pmlm campaign --versus`` runs one draw on two
    scenarios) or ``(index, sample)`` pairs; write samples.csv, campaign.json and the
    plots; (summary, rows of the finished samples). ``out`` is written in place: the
    caller claims it (``OutputFolder.live``: run_campaign, run_versus)."""
    if isinstance(drawn, list):
        total, drawn = len(drawn), enumerate(drawn)
    _prefetch_statistics()
    out.mkdir(parents=True, exist_ok=True)
    journal = SampleJournal(out / "samples.csv", _header(sc, spec, seed), resume)
    base = {"invocation": invocation} if invocation else {}
    try:
        have = set(journal.rows)
        if invocation:
            write_json(out / "campaign.json", {"scenario": sc.name, "running": True,
                                               "samples_requested": total, **base})
        waiting: dict[int, dict[str, Any]] = {}

        def items():
            for i, s in drawn:
                if i not in have:
                    waiting[i] = s
                    yield i, to_sets(s)

        def add(i: int, r: dict[str, Any]) -> None:
            s = waiting.pop(i)
            journal.add({"sample": i, **flatten(s), **deviations(s, sc, spec), **r})

        wall = time.perf_counter()
        lost = None
        try:
            complete = stream(items(), sc, _paths(fmus), add, workers, scheduler, progress,
                              spec.settle, desc=sc.name, total=total)
        except ClusterError as exc:  # the finished rows are summarised, then it is said
            complete, lost = False, exc
        wall = time.perf_counter() - wall
    except BaseException as exc:
        journal.close()  # what was appended stays: --resume continues from it
        if invocation:  # no longer running; the record --resume reads kept
            write_json(out / "campaign.json", {
                "scenario": sc.name, "samples": len(journal.rows), "samples_requested": total,
                "interrupted": True, "stopped_by": f"{type(exc).__name__}: {exc}", **base})
        raise
    journal.finish()
    rows = journal.sorted_rows()
    params = [k for k in journal.header if k not in RESULT_KEYS and k != "sample"]
    summ = campaign_summary(sc, spec, rows, params, seed, workers, scheduler, wall)
    summ.update(samples_requested=total, interrupted=not complete, fmus=kind_of(fmus), **base)
    if lost is not None:
        summ["stopped_by"], lost.finished = str(lost), len(rows)
    write_json(out / "campaign.json", summ)
    if lost is not None:
        raise lost
    if plots and complete:
        plot_campaign(rows, summ, out)
    return summ, rows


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
            raise OptionError(f"--param {item}",
                                "INSTANCE.PARAMETER=v1,v2,... (numbers)")
        grid[key.strip()] = values
    return grid


def sweep_points(sc: Scenario, grid: dict[str, list[float]]) -> list[dict[str, float]]:
    """The grid's Cartesian product, its keys validated against ``sc`` (ScenarioError)."""
    if not grid:
        raise OptionError("--param", "at least one INSTANCE.PARAMETER=...")
    check_rows("command line", "--param", math.prod(len(v) for v in grid.values()),
               "sweep grid points", sc.experiment.max_memory)
    keys = list(grid)
    points = [dict(zip(keys, vals)) for vals in itertools.product(*grid.values())]
    try:  # the keys and values are checked on the first point
        sc.with_overrides(to_sets(points[0]))
    except CombinationError:  # a point the core cannot run is a failed row, as any other
        pass
    return points


def run_sweep(sc: Scenario, grid: dict[str, list[float]], fmus: dict[str, Path],
              out: Path | OutputFolder,
              workers: int = 2, scheduler: str | None = None, progress: bool = False,
              settle: float | None = None, plots: bool = True) -> dict[str, Any]:
    """Run every grid point (without the reference comparison), write sweep.csv,
    sweep.json and the plot into ``out`` (a pmlm output folder, claimed before the run and
    replaced whole: output_folder.py); returns sweep.json's content."""
    sc = replace(sc, checks=replace(sc.checks, max_dy=None))
    points = sweep_points(sc, grid)
    folder, own = output_folder(out)
    try:
        return _sweep(sc, grid, points, fmus, folder, workers, scheduler, progress, settle,
                      plots)
    finally:
        if own:
            folder.release()


def _sweep(sc: Scenario, grid: dict[str, list[float]], points: list[dict[str, float]],
           fmus: dict[str, Path], folder: OutputFolder, workers: int, scheduler: str | None,
           progress: bool, settle: float | None, plots: bool) -> dict[str, Any]:
    wall = time.perf_counter()
    rows_out = execute([to_sets(p) for p in points], sc, _paths(fmus), workers, scheduler,
                       progress, settle, desc=f"{sc.name} sweep")
    wall = time.perf_counter() - wall
    rows = [{**p, **r} for p, r in zip(points, rows_out) if r is not None]
    interrupted = len(rows) < len(points)
    with folder.write() as out:
        return _write_sweep(sc, grid, settle, rows, points, interrupted, wall, plots, out,
                            kind_of(fmus))


def _write_sweep(sc: Scenario, grid: dict[str, list[float]], settle: float | None,
                 rows: list[dict[str, Any]], points: list[dict[str, float]],
                 interrupted: bool, wall: float, plots: bool, out: Path,
                 fmus: str) -> dict[str, Any]:
    write_table(out / "sweep.csv", rows)
    ex = sc.experiment
    data = _json({
        "scenario": sc.name, "source": sc.source, "grid": grid,
        "final_window_start": ultimate_window_start(sc, settle),
        "experiment": {"start": ex.start, "stop": ex.stop, "step": ex.step,
                       "algorithm": ex.algorithm},
        "fmus": fmus,
        "points": rows, "points_requested": len(points), "interrupted": interrupted,
        "wall_time_s": wall})
    write_json(out / "sweep.json", data)
    if plots and rows and not interrupted:
        plot_sweep([r for r in rows if math.isfinite(r["ultimate_error"])] or rows, list(grid),
                   sc.name, out, (data["final_window_start"], ex.stop))
    return data
