"""Running samples: one task per sample (run_one), on Dask or in-process (execute).

What a task needs travels with it, so a worker shares no file with the client: the
scenario as data (a picklable ``Scenario``) and the FMUs as bytes (``FmuBundle``,
content-addressed by the SHA-256 of their bytes). Every task carries the bundle
(about 0.5 MB), so nothing a task needs lives only on a worker: a worker that dies
and is restarted (by its nanny, or a new one) gets it with its next task. Each
worker process writes the FMUs once into its own temporary folder and reuses them
for every task (``FmuBundle.paths``). The workers need pmlm-model installed,
nothing else.

Lost workers: a task whose worker died is run again by the scheduler on another (or
the restarted) worker, up to ``distributed.scheduler.allowed-failures`` times (3 by
default), so its row is that of an uninterrupted run; a sample that killed its
workers that often (it passes the memory limit each time, say) is a failed row
whose error says so. A lost scheduler raises ``ClusterError`` after the rows
finished by then were handed over (``--resume`` continues).

``stream`` hands each row to its caller as the sample finishes (the campaign
appends it to samples.csv at once) and keeps only a few tasks in flight, so the
number of samples costs no memory up front. A stop request (SIGINT/SIGTERM:
``cosim.engine.interrupt.REQUESTED``) is seen within a fraction of a second: no new
task starts, the tasks still running are cancelled (on a local cluster Ctrl-C
also reaches the worker processes) and are not reported, as they did not finish.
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
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..analysis.metrics import ultimate_error
from ..cosim.engine.interrupt import REQUESTED
from ..cosim.errors import OptionError, ScenarioError
from ..cosim.scenario.fmu_types import CONTROLLER
from ..cosim.scenario.scenario_file import Scenario
from ..fmus.cache import private_tmpdir

#: Seconds between looks at the stop request while waiting for Dask tasks.
POLL_S = 0.2
#: Seconds between looks at the number of workers (a cluster without any is said once).
WORKERS_S = 2.0
#: Seconds to wait for a scheduler to answer (a closed port is refused at once; a
#: scheduler that went away is given up after this long).
CONNECT_S = 5.0


class ClusterError(RuntimeError):
    """The Dask cluster cannot go on (its scheduler is gone): the message says which."""

    #: samples finished before (set by the campaign that stopped)
    finished: int = 0


#: Columns of every result row after the sampled parameters.
RESULT_KEYS = ("passed", "completed", "y_max", "y_min", "margin", "maxe", "rmse",
               "ultimate_error", "h_stable_min", "steps", "wall_s", "error")


#: This process's copies of the bundles it was given: bundle key -> FMU name -> path.
_LOCAL: dict[str, dict[str, Path]] = {}
_LOCAL_LOCK = threading.Lock()
_LOCAL_DIR: list[Path] = []


def _local_dir() -> Path:
    """This process's own temporary folder for FMU copies (removed at exit)."""
    if not _LOCAL_DIR:
        d = Path(tempfile.mkdtemp(prefix="pmlm-worker-fmus-", dir=private_tmpdir()))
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
            settle: float | None = None) -> dict[str, Any] | None:
    """Run ``sc`` with the overrides ``sets``; one result row (never raises), or None if
    a stop was requested during the run (in-process: the sample did not finish).

    Runs on a Dask worker: ``fmus`` is FMU name -> path, or an ``FmuBundle`` (then
    this process's copies are used); ``run_scenario`` extracts the FMUs and
    instantiates them in this process. ``ultimate_error`` is the run's ultimate error
    (analysis/metrics.py: max |y - y_ref| over the final window, from ``settle`` if
    given, else the last 20 % of the run, as ``pmlm run`` reports it); ``margin`` the
    distance of y to the nearest bound (m, negative = violated).
    """
    wall = time.perf_counter()
    row = _failed_row("")
    try:
        from ..cosim.run.master import run_scenario

        s = sc.with_overrides(sets)
        paths = fmus.paths() if isinstance(fmus, FmuBundle) else {
            k: Path(p) for k, p in fmus.items()}
        res = run_scenario(s, paths, progress=False)
        if res.error is not None and res.error.status == "interrupted":
            return None
        row = result_row(s, res, settle)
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
        if res.completed:
            row["ultimate_error"] = m.ultimate_error
            y, yr = res.columns.get(s.checks.signal), res.columns.get(s.checks.trajectory)
            if settle is not None and y is not None and yr is not None:
                e = y - yr
                ok = np.isfinite(e)
                row["ultimate_error"] = ultimate_error(res.time[ok], e[ok], start=settle)[0]
    ctrl = s.instance_of(CONTROLLER)
    h = res.columns.get(f"{ctrl}.h_stable") if ctrl else None
    if h is not None and np.any(np.isfinite(h)):
        row["h_stable_min"] = float(np.nanmin(h))
    return row


def _show_progress(quiet: bool) -> bool:
    return not quiet and sys.stderr.isatty() and not os.environ.get("CI")


def _worker_version() -> str:
    """pmlm-model's version on a worker, after importing what every task imports."""
    from .. import __version__
    from ..cosim.run import master  # noqa: F401 - fmpy, numpy...: a missing one is named

    return __version__


def _check_workers(client: Any, scheduler: str | None) -> bool:
    """Wait for a worker (False if a stop was requested meanwhile); refuse a worker
    without pmlm-model (ScenarioError naming it), warn (stderr) about workers with
    another pmlm-model version."""
    if not client.scheduler_info().get("workers"):
        print(f"pmlm: waiting for a worker to join {scheduler} (dask worker {scheduler})",
              file=sys.stderr, flush=True)
        while not REQUESTED.is_set():
            try:
                client.wait_for_workers(1, timeout=1)
                break
            except TimeoutError:
                if _lost(client):
                    raise ClusterError(f"lost the scheduler {scheduler}") from None
        else:
            return False
    check_packages(client, scheduler)
    return True


def check_packages(client: Any, scheduler: str | None) -> None:
    """ScenarioError naming the first worker that cannot import pmlm-model (a task
    could not even be read there); a warning for workers of another version."""
    from .. import __version__

    versions = client.run(_worker_version, on_error="return")
    bad = {w: v for w, v in versions.items() if isinstance(v, BaseException)}
    if bad:
        w, exc = sorted(bad.items())[0]
        why = str(exc) if type(exc) is Exception else f"{type(exc).__name__}: {exc}"
        raise OptionError(f"--scheduler {scheduler}",
                            f"workers with pmlm-model {__version__} and its dependencies "
                            f"installed; worker {w} cannot import them: {why}")
    other = {w: v for w, v in versions.items() if v != __version__}
    if other:
        print(f"pmlm: warning: workers with another pmlm-model version than {__version__}: "
              + ", ".join(f"{w} ({v})" for w, v in sorted(other.items())), file=sys.stderr)


def connect(scheduler: str) -> Any:
    """A dask.distributed Client of ``scheduler``; ScenarioError (one line naming the
    address) if nothing answers there within CONNECT_S seconds."""
    import socket

    from distributed import Client
    from distributed.comm import parse_address, parse_host_port

    try:
        proto, loc = parse_address(scheduler)
        if proto == "tcp":  # a closed port is refused at once: say so without retrying
            socket.create_connection(parse_host_port(loc), timeout=CONNECT_S).close()
        return Client(scheduler, timeout=CONNECT_S)
    except Exception as exc:  # OSError, TimeoutError, ValueError of a malformed address
        why = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise OptionError("--scheduler", "the address of a running dask "
                            "scheduler (tcp://HOST:PORT)",
                            f"{scheduler} ({why[:200]})") from None


def check_scheduler(scheduler: str) -> None:
    """Before anything runs: the scheduler answers and its workers have pmlm-model
    (ScenarioError otherwise)."""
    with _quiet_dask():
        client = connect(scheduler)
        try:
            if client.scheduler_info().get("workers"):
                check_packages(client, scheduler)
        finally:
            client.close(timeout=2)


class _quiet_dask:
    """Silence dask.distributed's own log lines in this process (a lost scheduler logs
    tracebacks): the campaign says what happened in its own words."""

    NAMES = ("distributed", "tornado", "asyncio")

    def __enter__(self) -> None:
        import logging

        import distributed  # noqa: F401 - its loggers (dask's config sets their levels)

        names = [n for n in list(logging.root.manager.loggerDict)
                 if n.partition(".")[0] in self.NAMES] + list(self.NAMES)
        self.levels = [(lg, lg.level) for lg in map(logging.getLogger, set(names))]
        for lg, _ in self.levels:
            lg.setLevel(logging.CRITICAL + 1)

    def __exit__(self, *exc: object) -> None:
        for lg, level in self.levels:
            lg.setLevel(level)


def _failed_row(message: str) -> dict[str, Any]:
    row = {k: math.nan for k in RESULT_KEYS}
    row.update(passed=False, completed=False, steps=0, error=message)
    return row


def execute(items: list[list[str]], sc: Scenario, fmu_paths: dict[str, str],
            workers: int = 2, scheduler: str | None = None, progress: bool = False,
            settle: float | None = None, desc: str = "samples") -> list[dict[str, Any] | None]:
    """Run every item (a set list); rows in the items' order, None for an item that did
    not finish because a stop was requested (see ``stream``)."""
    rows: list[dict[str, Any] | None] = [None] * len(items)

    def keep(i: int, row: dict[str, Any]) -> None:
        rows[i] = row

    stream(enumerate(items), sc, fmu_paths, keep, workers, scheduler, progress, settle, desc,
           total=len(items))
    return rows


def stream(items: Iterable[tuple[int, list[str]]], sc: Scenario, fmu_paths: dict[str, str],
           on_row: Callable[[int, dict[str, Any]], None], workers: int = 2,
           scheduler: str | None = None, progress: bool = False,
           settle: float | None = None, desc: str = "samples",
           total: int | None = None) -> bool:
    """Run each ``(index, sets)`` item; ``on_row(index, row)`` as each finishes (in the
    order they finish). True if every item ran, False if a stop was requested.

    ``scheduler``: address of an existing dask.distributed scheduler (its workers
    may share no file with this process); else a local cluster of ``workers``
    processes with one thread each; ``workers=0`` runs in-process without Dask
    (debugging). On Dask the FMUs are read here and scattered once to every worker
    as an ``FmuBundle``; at most two tasks per worker thread are in flight. A task
    that raised or whose worker died becomes a failed row with the error, unless a
    stop was requested (then it is one of the samples that did not finish).
    """
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=total, desc=desc, unit="run", mininterval=0.5)

    def done(i: int, row: dict[str, Any]) -> None:
        on_row(i, row)
        if bar is not None:
            bar.update(1)

    try:
        if not scheduler and workers == 0:
            for i, it in items:
                if REQUESTED.is_set():
                    return False
                row = run_one(it, sc, fmu_paths, settle)
                if row is None:
                    return False
                done(i, row)
            return True
        return _stream_dask(items, sc, fmu_paths, done, workers, scheduler, settle)
    finally:
        if bar is not None:
            bar.close()


def _stream_dask(items: Iterable[tuple[int, list[str]]], sc: Scenario,
                 fmu_paths: dict[str, str], done: Callable[[int, dict[str, Any]], None],
                 workers: int, scheduler: str | None, settle: float | None) -> bool:
    with _quiet_dask():
        return _stream_on(items, sc, fmu_paths, done, workers, scheduler, settle)


def _lost(client: Any) -> bool:
    """Whether the client lost its scheduler (it reconnects, or gave up)."""
    return client.status not in ("running", "newly-created")


def _stream_on(items: Iterable[tuple[int, list[str]]], sc: Scenario,
               fmu_paths: dict[str, str], done: Callable[[int, dict[str, Any]], None],
               workers: int, scheduler: str | None, settle: float | None) -> bool:
    import logging

    import dask
    from distributed import Client, LocalCluster, wait

    bundle = FmuBundle.from_paths(fmu_paths)
    if scheduler:
        cluster, client = None, connect(scheduler)
    else:  # never paused for memory (a leak would hold it paused for ever): past its
        # limit the nanny restarts it and its samples run again
        with dask.config.set({"distributed.worker.memory.pause": False}):
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=":0", silence_logs=logging.ERROR,
                                   preload=["pmlm_model.campaign.worker_setup"])
        client = Client(cluster)
    where = scheduler or "the local cluster"
    pending: dict[Any, int] = {}
    try:
        if not _check_workers(client, scheduler) or REQUESTED.is_set():
            return False
        threads = sum(w.get("nthreads", 1) for w in
                      client.scheduler_info().get("workers", {}).values()) or 1
        window = 2 * threads
        source = iter(items)
        exhausted, alone, looked = False, False, time.monotonic()
        while True:
            if _lost(client):
                raise ClusterError(f"lost the scheduler {where}")
            if time.monotonic() - looked > WORKERS_S:
                looked = time.monotonic()
                if alone != (not client.scheduler_info(n_workers=1).get("workers")):
                    alone = not alone
                    if alone:  # its tasks wait on the scheduler and run on the next worker
                        print(f"pmlm: no worker left on {where}: waiting for one to join "
                              "(the unfinished samples run there)", file=sys.stderr,
                              flush=True)
            while not exhausted and len(pending) < window and not REQUESTED.is_set():
                nxt = next(source, None)
                if nxt is None:
                    exhausted = True
                    break
                i, it = nxt
                pending[client.submit(run_one, it, sc=sc, fmus=bundle, settle=settle,
                                      pure=False)] = i
            if REQUESTED.is_set():
                return False
            if not pending:
                return True
            try:
                finished, _ = wait(list(pending), timeout=POLL_S, return_when="FIRST_COMPLETED")
            except TimeoutError:
                continue
            except Exception as exc:  # FuturesCancelledError: the scheduler went away
                if _lost(client) or "connection-lost" in str(exc):
                    raise ClusterError(f"lost the scheduler {where}") from None
                raise
            for fut in finished:
                if fut.status == "finished":
                    row = fut.result()
                    if row is not None:
                        done(pending[fut], row)
                elif REQUESTED.is_set():
                    pass  # stopped by the signal (Ctrl-C reaches local workers too)
                elif fut.status == "error":
                    done(pending[fut], _failed_row(_task_error(fut.exception())))
                else:  # cancelled: the scheduler went away (or forgot the task)
                    raise ClusterError(f"lost the scheduler {where}" if _lost(client) else
                                       f"the scheduler {where} cancelled a task")
                del pending[fut]
    except (ClusterError, ScenarioError):
        raise
    except Exception as exc:  # e.g. an OSError of a submit to a scheduler gone meanwhile
        if not _lost(client):
            raise
        raise ClusterError(f"lost the scheduler {where}") from exc
    finally:
        if pending or REQUESTED.is_set() or _lost(client):  # stopping: close at once
            try:
                if not _lost(client):
                    client.cancel(list(pending))
                client.close(timeout=1)
            except Exception:  # noqa: BLE001 - the cluster may be going down already
                pass
            if cluster is not None:
                _stop_local(cluster)
        else:
            client.close()
            if cluster is not None:
                cluster.close()


def _task_error(exc: BaseException | None) -> str:
    """A failed row's error for a task that raised: a worker lost while running it as
    often as the scheduler allows is said so."""
    if type(exc).__name__ == "KilledWorker":
        return ("worker lost: every worker that ran this sample died during it (killed, or "
                f"past its memory limit) as often as the scheduler allows ({exc})")
    return f"task failed: {exc!r}"


def _stop_local(cluster: Any) -> None:
    """Stop a local cluster at once: its worker processes (ours) are killed, as a task
    inside an FMU call cannot be interrupted and would hold a clean close for as long
    as the sample runs."""
    import signal

    for nanny in list(getattr(cluster, "workers", {}).values()):
        pid = getattr(getattr(getattr(nanny, "process", None), "process", None), "pid", None)
        if pid:
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass
    try:
        cluster.close(timeout=2)
    except Exception:  # noqa: BLE001 - its workers are gone; nothing is left to save
        pass
