"""Campaigns on a real dask.distributed cluster whose workers share no file with the
client (the FMUs travel as bytes, the scenario as data), and what they do when the
cluster fails under them.

The scheduler and the workers are the ``dask`` command-line programs of this
environment, started as separate processes (tests/daemons.py: they die with the
test run, however it ends). A worker runs under ``unshare -m`` with an empty tmpfs
mounted over the test's temporary folder (the client's working directory, FMU
folder, scenario file and FMU cache), the user FMU cache and the checkout's
fmu_src/, scenarios/ and build/ folders: it can neither read the client's files nor
build FMUs itself. A campaign's rows must equal those of an in-process run
(``--workers 0``) with the same seed, whatever happens to its workers.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import daemons
import pytest

from pmlm_model.fmus.cache import cache_root

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
SCENARIO = "paper_exp_sine_constrained"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _can_mask(tmp: Path) -> str | None:
    """None if ``unshare -m`` + ``mount -t tmpfs`` work here, else why not."""
    if shutil.which("unshare") is None:
        return "unshare (util-linux) not found"
    probe = tmp / "probe"
    probe.mkdir()
    r = subprocess.run(["unshare", "-m", "--propagation", "private", "sh", "-c",
                        f"mount -t tmpfs pmlm-probe '{probe}'"],
                       capture_output=True, text=True, timeout=30)
    if r.returncode != 0:
        return f"unshare -m / mount -t tmpfs not permitted here: {r.stderr.strip()[:200]}"
    return None


def _env() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if k != "PMLM_CACHE_DIR"}


class Cluster:
    """A ``dask scheduler`` and masked ``dask worker`` processes of one test."""

    def __init__(self, tmp: Path) -> None:
        self.tmp, self.port = tmp, _free_port()
        self.address = f"tcp://127.0.0.1:{self.port}"
        self.logs = tmp / "logs"
        self.logs.mkdir()
        self.procs: list[subprocess.Popen] = []
        self.masked = [tmp, *(p for p in (cache_root(), ROOT / "fmu_src",
                                          ROOT / "scenarios", ROOT / "build") if p.is_dir())]

    def _log(self, name: str):
        return open(self.logs / f"{name}.log", "w")  # noqa: SIM115 - the process keeps it

    def scheduler(self, **config: str) -> subprocess.Popen:
        """The scheduler (``config``: DASK_* settings of its environment)."""
        proc = daemons.start([str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port",
                              str(self.port), "--no-dashboard"],
                             stdout=self._log(f"scheduler-{len(self.procs)}"),
                             stderr=subprocess.STDOUT, env={**_env(), **config})
        self.procs.append(proc)
        deadline = time.monotonic() + 30
        while True:
            try:
                with socket.create_connection(("127.0.0.1", self.port), timeout=1):
                    return proc
            except OSError:
                if time.monotonic() > deadline or proc.poll() is not None:
                    pytest.fail("the scheduler did not start:\n" + self.log_text())
                time.sleep(0.2)

    def worker(self, *extra: str, python: list[str] | None = None,
               env: dict[str, str] | None = None) -> subprocess.Popen:
        """A worker that sees none of the client's files (``python``: run the worker
        module with this interpreter command instead of the ``dask`` program)."""
        n = len(self.procs)
        mounts = " && ".join(f"mount -t tmpfs pmlm-masked '{p}'" for p in self.masked)
        work = self.tmp / f"worker{n}"  # created inside the worker's namespace, on the tmpfs
        prog = " ".join(f"'{a}'" for a in (python or [str(BIN / "dask"), "worker"]))
        script = (f"{mounts} && mkdir -p '{work}' && cd '{work}' && TMPDIR='{work}' exec "
                  f"{prog} {self.address} --nthreads 1 --no-dashboard "
                  f"--local-directory '{work}' --death-timeout 60 {' '.join(extra)}")
        proc = daemons.start(["unshare", "-m", "--propagation", "private", "sh", "-c", script],
                             stdout=self._log(f"worker-{n}"), stderr=subprocess.STDOUT,
                             env=env or _env())
        self.procs.append(proc)
        return proc

    def client(self):
        from distributed import Client

        return Client(self.address, timeout=30)

    def wait_for_workers(self, n: int) -> None:
        with self.client() as client:
            try:
                client.wait_for_workers(n, timeout=60)
            except TimeoutError:
                pytest.fail("the workers did not join:\n" + self.log_text())

    def log_text(self) -> str:
        return "\n".join(f"--- {p.name}\n{p.read_text()[-3000:]}"
                         for p in sorted(self.logs.iterdir()))

    def stop(self) -> None:
        for p in reversed(self.procs):
            daemons.stop(p)


def _skip_unless_clusters(tmp_path: Path) -> None:
    if not sys.platform.startswith("linux"):
        pytest.skip("needs Linux mount namespaces")
    why = _can_mask(tmp_path)
    if why:
        pytest.skip(why)
    if not (BIN / "dask").exists():
        pytest.skip(f"{BIN / 'dask'} not found (distributed's command-line programs)")


@pytest.fixture()
def cluster(tmp_path, request) -> Cluster:
    """A scheduler (not yet any worker) of this test; stopped at its end."""
    _skip_unless_clusters(tmp_path)
    c = Cluster(tmp_path)
    request.addfinalizer(c.stop)
    c.scheduler()
    return c


@pytest.fixture()
def one_worker(cluster) -> Cluster:
    cluster.worker("--nworkers", "1")
    cluster.wait_for_workers(1)
    with cluster.client() as client:  # the worker really cannot see the client's files
        seen = client.run(os.path.exists, str(cluster.tmp / "client"))
        assert list(seen.values()) == [False], seen
        seen = client.run(os.path.exists, str(ROOT / "fmu_src" / "plant.py"))
        assert list(seen.values()) == [False], seen
    return cluster


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    for r in rows:
        r.pop("wall_s")
    return rows


def _client_dir(tmp_path: Path, fmus) -> tuple[Path, Path]:
    """The client's folder with the scenario, and its FMU folder (both masked)."""
    client_dir = tmp_path / "client"
    (client_dir / "scenarios").mkdir(parents=True)
    shutil.copy(ROOT / "scenarios" / f"{SCENARIO}.toml", client_dir / "scenarios")
    fmu_dir = tmp_path / "client-fmus"
    fmu_dir.mkdir()
    for p in fmus.values():
        shutil.copy(p, fmu_dir)
    return client_dir, fmu_dir


def _pmlm_env(tmp_path: Path) -> dict[str, str]:
    env = _env()
    env.update(XDG_CACHE_HOME=str(tmp_path / "cache"), CI="1", MPLBACKEND="Agg")
    return env


def test_campaign_on_a_cluster_that_shares_no_files(one_worker, tmp_path, fmus) -> None:
    address = one_worker.address
    client_dir, fmu_dir = _client_dir(tmp_path, fmus)
    env = _pmlm_env(tmp_path)
    common = [str(BIN / "pmlm"), "campaign", f"scenarios/{SCENARIO}.toml", "--samples", "2",
              "--seed", "5", "--stop", "5.6", "--fmu-dir", str(fmu_dir), "--no-plots"]
    runs = {}
    for name, extra in (("cluster", ["--scheduler", address]), ("local", ["--workers", "0"])):
        r = subprocess.run([*common, *extra, "--out", str(tmp_path / name)], cwd=client_dir,
                           env=env, capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stdout + r.stderr + one_worker.log_text()
        assert "2 passed" in r.stdout and "0 failed" in r.stdout, r.stdout
        runs[name] = _rows(tmp_path / name / "samples.csv")
    assert len(runs["cluster"]) == 2
    assert all(r["error"] == "" and r["passed"] == "True" for r in runs["cluster"])
    assert runs["cluster"] == runs["local"]


def test_interrupted_campaign_on_a_cluster_keeps_its_rows(one_worker, tmp_path,
                                                          fmus) -> None:
    """SIGINT to the client of a remote cluster: the finished samples are written, the
    tasks left are cancelled on the cluster, exit 1 (--resume: tests/test_interrupt.py)."""
    address = one_worker.address
    client_dir = tmp_path / "client"
    (client_dir / "scenarios").mkdir(parents=True)
    shutil.copy(ROOT / "scenarios" / f"{SCENARIO}.toml", client_dir / "scenarios")
    fmu_dir = str(Path(next(iter(fmus.values()))).parent)
    env = {k: v for k, v in os.environ.items() if k != "PMLM_CACHE_DIR"}
    env.update(CI="1", MPLBACKEND="Agg")
    cmd = [sys.executable, "-m", "pmlm_model.cli", "campaign", f"scenarios/{SCENARIO}.toml",
           "--samples", "5", "--seed", "5", "--stop", "5.6", "--fmu-dir", fmu_dir,
           "--no-plots", "--scheduler", address, "--out", str(tmp_path / "cut")]
    proc = subprocess.Popen(cmd, cwd=client_dir, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    samples = tmp_path / "cut" / "samples.csv"
    deadline = time.monotonic() + 120
    while not (samples.exists() and samples.read_bytes().count(b"\n") >= 2):
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 1, out + err
    assert "Traceback" not in err and "task failed" not in out, out + err
    kept = _rows(samples)
    assert 1 <= len(kept) < 5 and "interrupted:" in out
    summ = json.loads((tmp_path / "cut" / "campaign.json").read_text())
    assert summ["interrupted"] is True and summ["samples"] == len(kept)
    assert summ["bound"]["violations"]["n"] == len(kept)  # over the finished samples only


#: The fault tests' campaign: 4 samples of 0.2 s (about 1.2 s each), seed 5.
FAULT = ["--samples", "4", "--seed", "5", "--stop", "5.7", "--no-plots"]


def _campaign(tmp_path: Path, fmus, *extra: str) -> list[str]:
    client_dir, fmu_dir = _client_dir(tmp_path, fmus)
    return [str(BIN / "pmlm"), "campaign", str(client_dir / "scenarios" / f"{SCENARIO}.toml"),
            *FAULT, "--fmu-dir", str(fmu_dir), *extra]


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory, fmus) -> list[dict[str, str]]:
    """The fault campaign's rows, in-process."""
    tmp = tmp_path_factory.mktemp("uninterrupted")
    r = subprocess.run(_campaign(tmp, fmus, "--workers", "0", "--out", str(tmp / "out")),
                       env=_pmlm_env(tmp), capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    rows = _rows(tmp / "out" / "samples.csv")
    assert len(rows) == 4
    return rows


def _run_and(tmp_path: Path, fmus, cluster: Cluster, fault, out: Path,
             rows_before: int = 1) -> subprocess.CompletedProcess:
    """Run the fault campaign on ``cluster``; call ``fault()`` once ``rows_before`` rows
    are written (samples still running); the finished process."""
    proc = subprocess.Popen(_campaign(tmp_path, fmus, "--scheduler", cluster.address, "--out",
                                      str(out)), env=_pmlm_env(tmp_path),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    samples = out / "samples.csv"
    deadline = time.monotonic() + 120
    while not (samples.exists() and samples.read_bytes().count(b"\n") >= 1 + rows_before):
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            pytest.fail("no row written: " + "".join(proc.communicate())
                        + cluster.log_text())
        time.sleep(0.05)
    fault()
    try:
        out_, err = proc.communicate(timeout=180)
    except subprocess.TimeoutExpired:
        proc.kill()
        pytest.fail("the campaign did not finish: " + "".join(proc.communicate())
                    + cluster.log_text())
    return subprocess.CompletedProcess(proc.args, proc.returncode, out_, err)


def _finished_as_uninterrupted(r: subprocess.CompletedProcess, out: Path,
                               uninterrupted: list[dict[str, str]], cluster: Cluster) -> None:
    what = r.stdout + r.stderr + cluster.log_text()
    assert r.returncode == 0, what
    assert "Traceback" not in r.stderr and "unexpected" not in r.stderr, what
    assert "4 passed" in r.stdout and "0 failed" in r.stdout, what
    assert _rows(out / "samples.csv") == uninterrupted
    summ = json.loads((out / "campaign.json").read_text())
    assert summ["samples"] == 4 and summ["interrupted"] is False and "running" not in summ


def _worker_pids(cluster: Cluster) -> dict[str, int]:
    with cluster.client() as client:
        return client.run(os.getpid)


def test_one_of_two_workers_killed_mid_run(cluster, tmp_path, fmus, uninterrupted) -> None:
    """Its samples run again on the other worker: every row as in an uninterrupted run."""
    doomed = cluster.worker("--nworkers", "1", "--no-nanny")
    cluster.worker("--nworkers", "1")
    cluster.wait_for_workers(2)
    out = tmp_path / "out"
    r = _run_and(tmp_path, fmus, cluster, lambda: daemons.kill(doomed), out)
    assert doomed.poll() is not None
    _finished_as_uninterrupted(r, out, uninterrupted, cluster)


def test_only_worker_killed_and_restarted_by_its_nanny(cluster, tmp_path, fmus,
                                                       uninterrupted) -> None:
    """The restarted worker process has none of the FMUs: the tasks bring them again."""
    cluster.worker("--nworkers", "1")
    cluster.wait_for_workers(1)
    (before,) = _worker_pids(cluster).values()
    out = tmp_path / "out"
    r = _run_and(tmp_path, fmus, cluster, lambda: os.kill(before, signal.SIGKILL), out)
    (after,) = _worker_pids(cluster).values()
    assert after != before  # it was restarted
    _finished_as_uninterrupted(r, out, uninterrupted, cluster)


def test_worker_past_its_memory_limit(cluster, tmp_path, fmus, uninterrupted) -> None:
    """The nanny ends a worker past its memory limit (1 GiB allocated in it, the limit
    800 MB) and starts another; the samples it ran go to the new one."""
    cluster.worker("--nworkers", "1", "--memory-limit", "800MB")
    cluster.wait_for_workers(1)
    (before,) = _worker_pids(cluster).values()

    def hog() -> None:
        with cluster.client() as client:
            client.run(exec, "import builtins, threading; threading.Thread(target=lambda: "
                             "setattr(builtins, 'pmlm_hog', b'x' * (1 << 30))).start()",
                       on_error="ignore")  # it may die before it answers

    out = tmp_path / "out"
    r = _run_and(tmp_path, fmus, cluster, hog, out)
    (after,) = _worker_pids(cluster).values()
    assert after != before, cluster.log_text()
    _finished_as_uninterrupted(r, out, uninterrupted, cluster)


def test_all_workers_lost_then_one_joins(cluster, tmp_path, fmus, uninterrupted) -> None:
    """No worker left (no nanny to restart it): the client says it waits; a worker that
    joins later runs the rest, FMUs included."""
    doomed = cluster.worker("--nworkers", "1", "--no-nanny")
    cluster.wait_for_workers(1)

    def replace_worker() -> None:
        daemons.kill(doomed)
        time.sleep(5)  # the client sees the empty cluster (its view is refreshed every 2 s)
        cluster.worker("--nworkers", "1")

    out = tmp_path / "out"
    r = _run_and(tmp_path, fmus, cluster, replace_worker, out)
    assert f"pmlm: no worker left on {cluster.address}: waiting" in r.stderr, r.stderr
    _finished_as_uninterrupted(r, out, uninterrupted, cluster)


def test_a_sample_that_keeps_killing_workers_is_a_failed_row(tmp_path, fmus,
                                                             uninterrupted) -> None:
    """With allowed-failures = 0 the first worker death while a sample runs is its last:
    its row is failed with the reason, the others are as uninterrupted, exit 1."""
    _skip_unless_clusters(tmp_path)
    c = Cluster(tmp_path)
    try:
        c.scheduler(DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES="0")
        c.worker("--nworkers", "1")
        c.wait_for_workers(1)
        (pid,) = _worker_pids(c).values()
        out = tmp_path / "out"
        r = _run_and(tmp_path, fmus, c, lambda: os.kill(pid, signal.SIGKILL), out)
    finally:
        c.stop()
    assert r.returncode == 1, r.stdout + r.stderr
    assert "Traceback" not in r.stderr and "unexpected" not in r.stderr, r.stderr
    rows = _rows(out / "samples.csv")
    assert len(rows) == 4
    lost = [r for r in rows if r["error"]]
    assert lost and all(r["error"].startswith("worker lost: ") and r["passed"] == "False"
                        for r in lost), lost
    assert f"{len(lost)} failed" in r.stdout
    for row, ref in zip(rows, uninterrupted):
        if not row["error"]:
            assert row == ref


def test_scheduler_lost_stops_with_one_line_and_resumes(cluster, tmp_path, fmus,
                                                        uninterrupted) -> None:
    cluster.worker("--nworkers", "1")
    cluster.wait_for_workers(1)
    out = tmp_path / "out"
    r = _run_and(tmp_path, fmus, cluster, lambda: daemons.kill(cluster.procs[0]), out)
    what = r.stdout + r.stderr
    assert r.returncode == 1, what
    assert len(r.stderr.splitlines()) == 1, what  # one line, no traceback
    line = r.stderr.strip()
    assert line.startswith(f"pmlm: error: lost the scheduler {cluster.address}: "), line
    assert line.endswith(f"continue with: pmlm campaign --resume {out}"), line
    kept = _rows(out / "samples.csv")
    assert 1 <= len(kept) < 4 and f"{len(kept)} of 4 samples finished" in line
    summ = json.loads((out / "campaign.json").read_text())
    assert "running" not in summ and summ["interrupted"] is True
    assert summ["samples"] == len(kept) and "lost the scheduler" in summ["stopped_by"]
    resumed = subprocess.run([str(BIN / "pmlm"), "campaign", "--resume", str(out), "--workers",
                              "0", "--no-plots", "--fmu-dir", str(tmp_path / "client-fmus")],
                             env=_pmlm_env(tmp_path), capture_output=True, text=True,
                             timeout=120)
    assert resumed.returncode == 0, resumed.stdout + resumed.stderr
    assert _rows(out / "samples.csv") == uninterrupted


def test_scheduler_at_a_closed_port(tmp_path, fmus) -> None:
    """Nothing listens there: one line naming --scheduler and the address, exit 2, fast,
    and no folder written."""
    address = f"tcp://127.0.0.1:{_free_port()}"
    out = tmp_path / "out"
    t0 = time.monotonic()
    r = subprocess.run(_campaign(tmp_path, fmus, "--scheduler", address, "--out", str(out)),
                       env=_pmlm_env(tmp_path), capture_output=True, text=True, timeout=60)
    wall = time.monotonic() - t0
    assert r.returncode == 2, r.stdout + r.stderr
    (line,) = r.stderr.splitlines()
    assert "--scheduler" in line and address in line, line
    assert wall < 20, wall  # the connect timeout, not distributed's 30 s
    assert not out.exists()


@pytest.mark.parametrize("missing", ["pmlm_model", "fmpy"])
def test_worker_without_the_package(cluster, tmp_path, fmus, missing) -> None:
    """A worker whose Python cannot import pmlm_model, or a module its tasks need: one
    line naming the worker and the missing module, exit 2, before anything runs."""
    import tempfile

    if missing == "pmlm_model":  # -S: no .pth files, so no editable pmlm_model
        site = next(p for p in sys.path if p.endswith("site-packages"))
        python = [sys.executable, "-S", "-m", "distributed.cli.dask_worker"]
        env = {**_env(), "PYTHONPATH": site}
    else:  # a package of that name that fails to import shadows the real one
        blocker = Path(tempfile.mkdtemp(prefix="pmlm-blocker-"))  # outside the masks
        (blocker / missing).mkdir()
        (blocker / missing / "__init__.py").write_text(
            f'raise ModuleNotFoundError("No module named {missing!r}")\n')
        python = [sys.executable, "-m", "distributed.cli.dask_worker"]
        env = {**_env(), "PYTHONPATH": str(blocker)}
    cluster.worker("--no-nanny", python=python, env=env)
    cluster.wait_for_workers(1)
    (worker,) = _worker_pids(cluster)
    out = tmp_path / "out"
    r = subprocess.run(_campaign(tmp_path, fmus, "--scheduler", cluster.address, "--out",
                                 str(out)), env=_pmlm_env(tmp_path), capture_output=True,
                       text=True, timeout=60)
    if missing != "pmlm_model":
        shutil.rmtree(blocker)
    assert r.returncode == 2, r.stdout + r.stderr
    (line,) = r.stderr.splitlines()
    assert f"worker {worker} cannot import them" in line and f"'{missing}'" in line, line
    assert not out.exists()


HOLDER = '''
import sys, time
sys.path.insert(0, {tests!r})
import daemons, psutil

def test_hold():
    addr = "tcp://127.0.0.1:{port}"
    s = daemons.start([{dask!r}, "scheduler", "--host", "127.0.0.1", "--port", "{port}",
                       "--no-dashboard"])
    w = daemons.start([{dask!r}, "worker", addr, "--nworkers", "1", "--no-dashboard"])
    from distributed import Client
    with Client(addr, timeout=30) as c:
        c.wait_for_workers(1, timeout=60)
    pids = [s.pid, w.pid] + [p.pid for p in psutil.Process(w.pid).children(recursive=True)]
    with open({pids!r} + ".tmp", "w") as fh:
        fh.write(" ".join(map(str, pids)))
    import os
    os.replace({pids!r} + ".tmp", {pids!r})
    time.sleep(300)
'''


def test_daemons_die_with_a_killed_test_run(tmp_path) -> None:
    """SIGKILL to a pytest whose test started a dask scheduler and a worker (with its
    nanny's worker process): none of them is left running."""
    import psutil

    if not sys.platform.startswith("linux"):
        pytest.skip("PR_SET_PDEATHSIG is Linux's")
    if not (BIN / "dask").exists():
        pytest.skip(f"{BIN / 'dask'} not found (distributed's command-line programs)")
    pids = tmp_path / "pids"
    (tmp_path / "test_hold.py").write_text(HOLDER.format(
        tests=str(Path(__file__).parent), port=_free_port(), dask=str(BIN / "dask"),
        pids=str(pids)))
    proc = subprocess.Popen([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                             "--rootdir", str(tmp_path), str(tmp_path / "test_hold.py")],
                            cwd=tmp_path, env=_env(), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 90
        while not pids.exists():
            assert proc.poll() is None and time.monotonic() < deadline, "no daemons started"
            time.sleep(0.1)
        started = [int(p) for p in pids.read_text().split()]
        assert len(started) >= 3  # scheduler, nanny, its worker process
        assert all(psutil.pid_exists(p) for p in started)
    finally:
        proc.kill()  # SIGKILL: no finalizer, no atexit of the test run
        proc.wait(timeout=30)

    def alive(pid: int) -> bool:
        try:
            return psutil.Process(pid).status() != psutil.STATUS_ZOMBIE
        except psutil.NoSuchProcess:
            return False

    deadline = time.monotonic() + 20
    while any(map(alive, started)) and time.monotonic() < deadline:
        time.sleep(0.1)
    left = [p for p in started if alive(p)]
    for p in left:  # not to leave them to the next test either
        psutil.Process(p).kill()
    assert not left, f"left running after the test run was killed: {left}"
