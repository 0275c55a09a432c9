"""Running samples: one task per sample (run_one), on Dask or in-process (execute)."""

from __future__ import annotations

import math
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..cosim.catalog import CONTROLLER
from ..cosim.scenario import Scenario
from .spec import _settle_time

#: Columns of every result row after the sampled parameters.
RESULT_KEYS = ("passed", "completed", "y_max", "y_min", "margin", "maxe", "rmse",
               "ultimate_e", "h_stable_min", "steps", "wall_s", "error")


def run_one(sets: list[str], sc: Scenario, fmu_paths: dict[str, str],
            settle: float | None = None) -> dict[str, Any]:
    """Run ``sc`` with the overrides ``sets``; one result row (never raises).

    Runs on a Dask worker: ``run_scenario`` extracts the FMUs and instantiates them
    in this process. ``ultimate_e`` is max |y - y_ref| for t >= settle (default: the
    last half of the run); ``margin`` the distance of y to the nearest bound (m,
    negative = violated).
    """
    wall = time.perf_counter()
    row: dict[str, Any] = {k: math.nan for k in RESULT_KEYS}
    row.update(passed=False, completed=False, steps=0, error="")
    try:
        from ..cosim.master import run_scenario

        s = sc.with_overrides(sets)
        res = run_scenario(s, {k: Path(p) for k, p in fmu_paths.items()}, progress=False)
        row.update(passed=bool(res.passed), completed=bool(res.completed), steps=int(res.steps),
                   error="" if res.error is None else str(res.error))
        m = res.metrics
        if m is not None:
            row.update(y_max=m.y_max, y_min=m.y_min, maxe=m.maxe, rmse=m.rmse)
            if s.checks.y_bounds is not None:
                lo, hi = s.checks.y_bounds
                row["margin"] = min(hi - m.y_max, m.y_min - lo)
            y, yr = res.columns.get(s.checks.signal), res.columns.get(s.checks.reference)
            sel = res.time >= _settle_time(s, settle) - 1e-12
            if y is not None and yr is not None and np.any(sel) and res.completed:
                row["ultimate_e"] = float(np.max(np.abs(y[sel] - yr[sel])))
        ctrl = s.instance_of(CONTROLLER)
        h = res.columns.get(f"{ctrl}.h_stable") if ctrl else None
        if h is not None and np.any(np.isfinite(h)):
            row["h_stable_min"] = float(np.nanmin(h))
    except Exception as exc:  # a sample that cannot even start is a failed sample
        row["error"] = f"{type(exc).__name__}: {exc}"
    row["wall_s"] = time.perf_counter() - wall
    return row


def _show_progress(quiet: bool) -> bool:
    return not quiet and sys.stderr.isatty() and not os.environ.get("CI")


def execute(items: list[list[str]], sc: Scenario, fmu_paths: dict[str, str],
            workers: int = 2, scheduler: str | None = None, progress: bool = False,
            settle: float | None = None, desc: str = "samples") -> list[dict[str, Any]]:
    """Run every item (a set list); rows in the items' order.

    ``scheduler``: address of an existing dask.distributed scheduler; else a local
    cluster of ``workers`` processes with one thread each; ``workers=0`` runs
    in-process without Dask (debugging). A task that raised or whose worker died
    becomes a failed row with the error.
    """
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(items), desc=desc, unit="run", mininterval=0.5)
    try:
        if not scheduler and workers == 0:
            rows = []
            for it in items:
                rows.append(run_one(it, sc, fmu_paths, settle))
                if bar is not None:
                    bar.update(1)
            return rows
        import logging

        from distributed import Client, LocalCluster, as_completed

        if scheduler:
            cluster, client = None, Client(scheduler)
        else:
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=":0", silence_logs=logging.ERROR)
            client = Client(cluster)
        try:
            futures = client.map(run_one, items, sc=sc, fmu_paths=fmu_paths, settle=settle,
                                 pure=False)
            for _ in as_completed(futures):
                if bar is not None:
                    bar.update(1)
            rows = []
            for fut in futures:
                if fut.status == "finished":
                    rows.append(fut.result())
                else:
                    row = {k: math.nan for k in RESULT_KEYS}
                    row.update(passed=False, completed=False, steps=0,
                               error=f"task failed: {fut.exception()!r}")
                    rows.append(row)
            return rows
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    finally:
        if bar is not None:
            bar.close()
