"""Running samples: one task per sample (run_one), on Dask or in-process (execute).

What a task needs travels with it, so a worker shares no file with the client: the
scenario as data (a picklable ``Scenario``) and the FMUs as bytes (``FmuBundle``,
content-addressed by the SHA-256 of their bytes). ``execute`` scatters the bundle
once to every worker (``client.scatter(broadcast=True)``); each worker process
writes the FMUs once into its own temporary folder and reuses them for every task
(``FmuBundle.paths``). The workers need pmlm-model installed, nothing else.
"""

from __future__ import annotations

import atexit
import hashlib
import math
import os
import shutil
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..cosim.catalog import CONTROLLER
from ..cosim.scenario import Scenario
from .spec import _settle_time

#: Columns of every result row after the sampled parameters.
RESULT_KEYS = ("passed", "completed", "y_max", "y_min", "margin", "maxe", "rmse",
               "ultimate_e", "h_stable_min", "steps", "wall_s", "error")


#: This process's copies of the bundles it was given: bundle key -> FMU name -> path.
_LOCAL: dict[str, dict[str, Path]] = {}
_LOCAL_LOCK = threading.Lock()
_LOCAL_DIR: list[Path] = []


def _local_dir() -> Path:
    """This process's own temporary folder for FMU copies (removed at exit)."""
    if not _LOCAL_DIR:
        d = Path(tempfile.mkdtemp(prefix="pmlm-worker-fmus-"))
        atexit.register(shutil.rmtree, d, ignore_errors=True)
        _LOCAL_DIR.append(d)
    return _LOCAL_DIR[0]


@dataclass(frozen=True)
class FmuBundle:
    """The FMUs a task needs, as bytes: FMU name -> content, and the SHA-256 of it all."""

    key: str
    data: dict[str, bytes]

    @classmethod
    def from_paths(cls, paths: dict[str, str | Path]) -> FmuBundle:
        data = {k: Path(p).read_bytes() for k, p in sorted(paths.items())}
        h = hashlib.sha256()
        for k, b in data.items():
            h.update(f"{k}\0{len(b)}\0".encode())
            h.update(b)
        return cls(h.hexdigest(), data)

    def paths(self) -> dict[str, Path]:
        """The FMUs as files of this process, written once per bundle and reused."""
        with _LOCAL_LOCK:
            if self.key not in _LOCAL:
                d = _local_dir() / self.key[:16]
                d.mkdir(parents=True, exist_ok=True)
                out = {}
                for name, blob in self.data.items():
                    path = d / f"{name}.fmu"
                    tmp = d / f".{name}.fmu.{os.getpid()}.tmp"
                    tmp.write_bytes(blob)
                    os.replace(tmp, path)
                    out[name] = path
                _LOCAL[self.key] = out
            return dict(_LOCAL[self.key])


def run_one(sets: list[str], sc: Scenario, fmus: dict[str, str] | FmuBundle,
            settle: float | None = None) -> dict[str, Any]:
    """Run ``sc`` with the overrides ``sets``; one result row (never raises).

    Runs on a Dask worker: ``fmus`` is FMU name -> path, or an ``FmuBundle`` (then
    this process's copies are used); ``run_scenario`` extracts the FMUs and
    instantiates them in this process. ``ultimate_e`` is max |y - y_ref| for t >=
    settle (default: the last half of the run); ``margin`` the distance of y to the
    nearest bound (m, negative = violated).
    """
    wall = time.perf_counter()
    row = _failed_row("")
    try:
        from ..cosim.master import run_scenario

        s = sc.with_overrides(sets)
        paths = fmus.paths() if isinstance(fmus, FmuBundle) else {
            k: Path(p) for k, p in fmus.items()}
        row = result_row(s, run_scenario(s, paths, progress=False), settle)
    except Exception as exc:  # a sample that cannot even start is a failed sample
        row["error"] = f"{type(exc).__name__}: {exc}"
    row["wall_s"] = time.perf_counter() - wall
    return row


def result_row(s: Scenario, res: Any, settle: float | None = None) -> dict[str, Any]:
    """The result columns (RESULT_KEYS) of one run ``res`` of the scenario ``s``.

    The single place a row is made: a campaign's tasks and ``pmlm campaign --replay``
    both call it, so a replayed sample prints the numbers of its campaign row.
    ``wall_s`` is the run's own wall time here; ``run_one`` puts the task's instead.
    """
    row = _failed_row("")
    row.update(passed=bool(res.passed), completed=bool(res.completed), steps=int(res.steps),
               error="" if res.error is None else str(res.error), wall_s=res.wall_time_s)
    m = res.metrics
    if m is not None:
        row.update(y_max=m.y_max, y_min=m.y_min, maxe=m.maxe, rmse=m.rmse)
        if s.checks.y_bounds is not None:
            lo, hi = s.checks.y_bounds
            row["margin"] = min(hi - m.y_max, m.y_min - lo)
        y, yr = res.columns.get(s.checks.signal), res.columns.get(s.checks.trajectory)
        sel = res.time >= _settle_time(s, settle) - 1e-12
        if y is not None and yr is not None and np.any(sel) and res.completed:
            row["ultimate_e"] = float(np.max(np.abs(y[sel] - yr[sel])))
    ctrl = s.instance_of(CONTROLLER)
    h = res.columns.get(f"{ctrl}.h_stable") if ctrl else None
    if h is not None and np.any(np.isfinite(h)):
        row["h_stable_min"] = float(np.nanmin(h))
    return row


def _show_progress(quiet: bool) -> bool:
    return not quiet and sys.stderr.isatty() and not os.environ.get("CI")


def _worker_version() -> str:
    from .. import __version__

    return __version__


def _check_workers(client: Any, scheduler: str | None) -> None:
    """Wait for a worker; warn (stderr) about workers with another pmlm-model version."""
    if not client.scheduler_info().get("workers"):
        print(f"pmlm: waiting for a worker to join {scheduler} (dask worker {scheduler})",
              file=sys.stderr, flush=True)
        client.wait_for_workers(1)
    from .. import __version__

    try:
        versions = client.run(_worker_version)
    except Exception as exc:  # e.g. pmlm_model not importable on a worker
        print(f"pmlm: warning: cannot ask the workers for their pmlm-model version "
              f"({type(exc).__name__}: {exc}); every worker needs pmlm-model installed",
              file=sys.stderr)
        return
    other = {w: v for w, v in versions.items() if v != __version__}
    if other:
        print(f"pmlm: warning: workers with another pmlm-model version than {__version__}: "
              + ", ".join(f"{w} ({v})" for w, v in sorted(other.items())), file=sys.stderr)


def _failed_row(message: str) -> dict[str, Any]:
    row = {k: math.nan for k in RESULT_KEYS}
    row.update(passed=False, completed=False, steps=0, error=message)
    return row


def execute(items: list[list[str]], sc: Scenario, fmu_paths: dict[str, str],
            workers: int = 2, scheduler: str | None = None, progress: bool = False,
            settle: float | None = None, desc: str = "samples") -> list[dict[str, Any]]:
    """Run every item (a set list); rows in the items' order.

    ``scheduler``: address of an existing dask.distributed scheduler (its workers
    may share no file with this process); else a local cluster of ``workers``
    processes with one thread each; ``workers=0`` runs in-process without Dask
    (debugging). On Dask the FMUs are read here and scattered once to every worker
    as an ``FmuBundle``. A task that raised or whose worker died becomes a failed
    row with the error.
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

        bundle = FmuBundle.from_paths(fmu_paths)
        if scheduler:
            cluster, client = None, Client(scheduler)
        else:
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=":0", silence_logs=logging.ERROR)
            client = Client(cluster)
        try:
            _check_workers(client, scheduler)
            shared = client.scatter(bundle, broadcast=True)
            futures = client.map(run_one, items, sc=sc, fmus=shared, settle=settle,
                                 pure=False)
            for _ in as_completed(futures):
                if bar is not None:
                    bar.update(1)
            rows = []
            for fut in futures:
                if fut.status == "finished":
                    rows.append(fut.result())
                else:
                    rows.append(_failed_row(f"task failed: {fut.exception()!r}"))
            return rows
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    finally:
        if bar is not None:
            bar.close()
