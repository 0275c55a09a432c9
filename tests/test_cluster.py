"""A campaign on a real dask.distributed cluster whose worker shares no file with the
client: the FMUs travel as bytes and the scenario as data.

The scheduler and the worker are the ``dask`` command-line programs of this
environment, started as separate processes. The worker runs under ``unshare -m``
with an empty tmpfs mounted over the test's temporary folder (the client's working
directory, FMU folder, scenario file and FMU cache), the user FMU cache and the
checkout's fmu_src/, scenarios/ and build/ folders: it can neither read the
client's files nor build FMUs itself. The campaign's rows must equal those of an
in-process run (``--workers 0``) with the same seed.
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


def _stop(proc: subprocess.Popen) -> None:
    """End a process group this test started (its own session): TERM, then KILL."""
    if proc.poll() is not None:
        return
    try:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=10)
    except (ProcessLookupError, subprocess.TimeoutExpired):
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait(timeout=10)


@pytest.fixture()
def cluster(tmp_path, request):
    """(scheduler address, masked folders) of a scheduler and one masked worker."""
    if not sys.platform.startswith("linux"):
        pytest.skip("needs Linux mount namespaces")
    why = _can_mask(tmp_path)
    if why:
        pytest.skip(why)
    dask = BIN / "dask"
    if not dask.exists():
        pytest.skip(f"{dask} not found (distributed's command-line programs)")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    logs = tmp_path / "logs"
    logs.mkdir()
    procs: list[subprocess.Popen] = []
    files = [open(logs / "scheduler.log", "w"), open(tmp_path / "worker.log", "w")]

    def finish() -> None:
        for p in reversed(procs):
            _stop(p)
        for f in files:
            f.close()

    request.addfinalizer(finish)
    env = {k: v for k, v in os.environ.items() if k not in ("PMLM_CACHE_DIR",)}
    procs.append(subprocess.Popen(
        [str(dask), "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
        stdout=files[0], stderr=subprocess.STDOUT, env=env,
        start_new_session=True))
    masked = [tmp_path, *(p for p in (cache_root(), ROOT / "fmu_src", ROOT / "scenarios",
                                      ROOT / "build") if p.is_dir())]
    mounts = " && ".join(f"mount -t tmpfs pmlm-masked '{p}'" for p in masked)
    work = tmp_path / "worker"  # created inside the worker's namespace, on the tmpfs
    script = (f"{mounts} && mkdir -p '{work}' && cd '{work}' && TMPDIR='{work}' exec "
              f"'{dask}' worker {address} --nworkers 1 --nthreads 1 --no-dashboard "
              f"--local-directory '{work}' --death-timeout 60")
    procs.append(subprocess.Popen(
        ["unshare", "-m", "--propagation", "private", "sh", "-c", script],
        stdout=files[1], stderr=subprocess.STDOUT, env=env,
        start_new_session=True))

    from distributed import Client

    deadline = time.monotonic() + 30
    while True:
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=1):
                break
        except OSError:
            if time.monotonic() > deadline or procs[0].poll() is not None:
                pytest.fail("the scheduler did not start:\n"
                            + (logs / "scheduler.log").read_text()[-2000:])
            time.sleep(0.2)
    with Client(address, timeout=30) as client:
        try:
            client.wait_for_workers(1, timeout=60)
        except TimeoutError:
            pytest.fail("the worker did not join:\n" + (tmp_path / "worker.log").read_text())
        # the worker really cannot see the client's files
        seen = client.run(os.path.exists, str(tmp_path / "client"))
        assert list(seen.values()) == [False], seen
        seen = client.run(os.path.exists, str(ROOT / "fmu_src" / "plant.py"))
        assert list(seen.values()) == [False], seen
    return address, masked


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    for r in rows:
        r.pop("wall_s")
    return rows


def test_campaign_on_a_cluster_that_shares_no_files(cluster, tmp_path, fmus) -> None:
    address, _ = cluster
    client_dir = tmp_path / "client"
    (client_dir / "scenarios").mkdir(parents=True)
    shutil.copy(ROOT / "scenarios" / f"{SCENARIO}.toml", client_dir / "scenarios")
    fmu_dir = tmp_path / "client-fmus"
    fmu_dir.mkdir()
    for p in fmus.values():
        shutil.copy(p, fmu_dir)
    env = {k: v for k, v in os.environ.items() if k != "PMLM_CACHE_DIR"}
    env.update(XDG_CACHE_HOME=str(tmp_path / "cache"), CI="1", MPLBACKEND="Agg")
    common = [str(BIN / "pmlm"), "campaign", f"scenarios/{SCENARIO}.toml", "--samples", "2",
              "--seed", "5", "--stop", "5.6", "--fmu-dir", str(fmu_dir), "--no-plots"]
    runs = {}
    for name, extra in (("cluster", ["--scheduler", address]), ("local", ["--workers", "0"])):
        r = subprocess.run([*common, *extra, "--out", str(tmp_path / name)], cwd=client_dir,
                           env=env, capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stdout + r.stderr + (tmp_path / "worker.log").read_text()
        assert "2 passed" in r.stdout and "0 failed" in r.stdout, r.stdout
        runs[name] = _rows(tmp_path / name / "samples.csv")
    assert len(runs["cluster"]) == 2
    assert all(r["error"] == "" and r["passed"] == "True" for r in runs["cluster"])
    assert runs["cluster"] == runs["local"]


def test_interrupted_campaign_on_a_cluster_keeps_its_rows(cluster, tmp_path, fmus) -> None:
    """SIGINT to the client of a remote cluster: the finished samples are written, the
    tasks left are cancelled on the cluster, exit 1 (--resume: tests/test_interrupt.py)."""
    address, _ = cluster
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
