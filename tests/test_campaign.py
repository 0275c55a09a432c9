"""Monte Carlo campaigns and sweeps on Dask, end to end through main([...]).

The scenarios are the paper experiment's with a very short window (20 ms per
sample), so each campaign costs about the start of a local cluster.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import pytest

from pmlm_model.campaign import draw_samples, load_campaign
from pmlm_model.cli import main

ROOT = Path(__file__).resolve().parents[1]
BASE = (ROOT / "scenarios" / "paper_exp_sine_constrained.toml").read_text()
CAMPAIGN = BASE[: BASE.index("[campaign]")]

VARY = """
[campaign]
samples = 8
seed = 7
start = 5.5
stop = 5.52
initial_state = "reference"

[campaign.vary]
"plant.dm_amp" = { uniform = [-5.0, 5.0] }
"plant.fs" = { percent = 20 }
"disturbance.start_times" = { offset = [-0.5, 0.5] }
"plant.y0" = { offset = [-5e-4, 5e-4] }
"""


def _write(tmp_path: Path, name: str, extra: str) -> Path:
    p = tmp_path / f"{name}.toml"
    p.write_text(CAMPAIGN + extra, encoding="utf-8")
    return p


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def fmu_dir(fmus) -> str:
    return str(Path(next(iter(fmus.values()))).parent)


@pytest.fixture(scope="module")
def two_workers(tmp_path_factory, fmu_dir) -> tuple[Path, Path]:
    tmp = tmp_path_factory.mktemp("campaign")
    sc = _write(tmp, "small", VARY)
    out = tmp / "w2"
    assert main(["campaign", str(sc), "--workers", "2", "--out", str(out),
                 "--fmu-dir", fmu_dir]) == 0
    return sc, out


def test_campaign_end_to_end(two_workers) -> None:
    _, out = two_workers
    for f in ("samples.csv", "campaign.json", "margin_hist.png", "maxe_scatter.png"):
        assert (out / f).is_file(), f
    rows = _rows(out / "samples.csv")
    assert len(rows) == 8
    for col in ("plant.dm_amp", "plant.fs", "disturbance.start_times[0]", "plant.y0", "passed",
                "y_max", "y_min", "margin", "maxe", "rmse", "steps", "error"):
        assert col in rows[0], col
    assert all(r["passed"] == "True" and r["error"] == "" for r in rows)
    assert all(int(r["steps"]) == 200 for r in rows)
    s = json.loads((out / "campaign.json").read_text())
    assert s["samples"] == 8 and s["violations"] == 0 and s["failed"] == 0
    assert s["window"]["start"] == 5.5 and s["window"]["stop"] == 5.52
    w = s["worst_margin"]
    assert w["margin"] == min(float(r["margin"]) for r in rows)
    assert float(rows[w["sample"]]["margin"]) == w["margin"]
    assert set(s["quantiles"]["maxe"]) == {"q0", "q5", "q50", "q95", "q100"}
    assert s["most_influential"] in s["rank_correlation_maxe"]
    # how sure: 0 of 8 violated, one-sided 95 % Clopper-Pearson bound 1 - 0.05^(1/8)
    v = s["bound"]["violations"]
    assert (v["k"], v["n"]) == (0, 8) and v["upper"] == pytest.approx(1 - 0.05 ** (1 / 8))
    assert s["bound"]["not_shown_inside"]["k"] == 0
    q = s["margin_mm"]["quantiles"]
    assert q["q0"] == pytest.approx(w["margin"] * 1e3) and q["q0"] <= q["q50"] <= q["q100"]
    assert sum(s["margin_mm"]["histogram"]["counts"]) == 8
    # the sampled values respect the declared bounds (nominal: fs = 8 N, y0 = y_ref(5.5 s))
    y_ref = 0.095 * math.sin(5.5 / 4)
    for r in rows:
        assert -5.0 <= float(r["plant.dm_amp"]) <= 5.0
        assert 6.4 <= float(r["plant.fs"]) <= 9.6
        assert abs(float(r["plant.y0"]) - y_ref) <= 5e-4 + 1e-12
        assert abs(float(r["disturbance.start_times[1]"]) - 9.0) <= 0.5


def test_same_seed_same_results_whatever_the_workers(two_workers, tmp_path, fmu_dir) -> None:
    sc, out2 = two_workers
    out1 = tmp_path / "w1"
    assert main(["campaign", str(sc), "--workers", "1", "--out", str(out1),
                 "--fmu-dir", fmu_dir]) == 0
    r1, r2 = _rows(out1 / "samples.csv"), _rows(out2 / "samples.csv")
    for a, b in zip(r1, r2, strict=True):
        a.pop("wall_s"), b.pop("wall_s")
        assert a == b
    # sample i does not depend on how many are drawn
    scenario, spec = load_campaign(sc)
    assert draw_samples(scenario, spec, 3, 7) == draw_samples(scenario, spec, 8, 7)[:3]
    assert draw_samples(scenario, spec, 3, 8) != draw_samples(scenario, spec, 3, 7)


def test_failed_sample_is_recorded(tmp_path, fmu_dir, capsys) -> None:
    sc = _write(tmp_path, "failing", VARY.replace(
        '"plant.fs"', '"plant.m" = { uniform = [-1.0, 1.4] }\n"plant.fs"'))
    out = tmp_path / "out"
    assert main(["campaign", str(sc), "--workers", "2", "--out", str(out),
                 "--fmu-dir", fmu_dir, "--no-plots"]) == 1
    rows = _rows(out / "samples.csv")
    assert len(rows) == 8
    bad = [r for r in rows if float(r["plant.m"]) <= 0]
    assert bad, "the seed must draw at least one non-positive mass"
    good = [r for r in rows if float(r["plant.m"]) > 0.5]  # m(t) >= m - 0.28 kg stays > 0
    assert good, "the seed must draw masses that run"
    for r in bad:
        assert r["completed"] == "False" and r["passed"] == "False"
        assert "parameter m = " in r["error"] and "expected a value > 0" in r["error"]
    for r in good:
        assert r["completed"] == "True" and r["error"] == ""
    s = json.loads((out / "campaign.json").read_text())
    assert s["failed"] == len(bad)
    assert {f["sample"] for f in s["failures"]} == {int(r["sample"]) for r in bad}
    # a sample that stopped early is not a violation, but it is not shown inside either
    assert s["bound"]["violations"]["k"] == 0
    assert s["bound"]["not_shown_inside"]["k"] == len(bad)
    # the summary says why, not only how many failed
    first = min(bad, key=lambda r: int(r["sample"]))
    said = [ln for ln in capsys.readouterr().out.splitlines() if "stopped with an error" in ln]
    assert len(said) == 1, said
    assert f"{len(bad)} sample" in said[0] and f"sample {first['sample']}: " in said[0]
    assert first["error"] in said[0]


def test_sweep_end_to_end(tmp_path, fmu_dir, capsys) -> None:
    sc = _write(tmp_path, "sweep", VARY)
    out = tmp_path / "sweep"
    assert main(["sweep", str(sc), "--param", "controller.gamma=0.3,3",
                 "--param", "controller.Kp=60,120", "--stop", "0.05", "--settle", "0.02",
                 "--workers", "2", "--out", str(out), "--fmu-dir", fmu_dir]) == 0
    rows = _rows(out / "sweep.csv")
    assert [(float(r["controller.gamma"]), float(r["controller.Kp"])) for r in rows] == [
        (0.3, 60.0), (0.3, 120.0), (3.0, 60.0), (3.0, 120.0)]
    assert all(math.isfinite(float(r["ultimate_error"])) for r in rows)
    assert all(float(r["ultimate_error"]) <= float(r["maxe"]) for r in rows)
    assert (out / "sweep.png").is_file()
    s = json.loads((out / "sweep.json").read_text())
    assert s["final_window_start"] == 0.02 and len(s["points"]) == 4
    printed = capsys.readouterr().out
    assert "ult. e mm" in printed
    # the printout says the span its numbers cover and where the ultimate error starts
    assert "over 0-0.05 s: ultimate error = max |e| for t >= 0.02 s" in printed


def test_campaign_row_has_the_runs_ultimate_error(two_workers, tmp_path, fmu_dir,
                                                  capsys) -> None:
    """One definition (analysis/metrics.py): a campaign row's ultimate_error is the number
    pmlm run writes to summary.json for the same run, over the same final window (the last
    20 % of the campaign's 5.5-5.52 s window), and the printout names that window."""
    sc, out = two_workers
    rep = tmp_path / "rep"
    assert main(["campaign", str(sc), "--replay", "3", "--out", str(rep),
                 "--fmu-dir", fmu_dir, "--no-plots"]) in (0, 1)
    printed = capsys.readouterr().out
    row = json.loads((rep / "sample.json").read_text())
    summ = json.loads((rep / "summary.json").read_text())
    assert row["ultimate_error"] == summ["metrics"]["ultimate_error"]
    assert summ["metrics"]["final_window_start"] == pytest.approx(5.516)
    assert "over 5.5-5.52 s" in printed and "(t >= 5.516 s)" in printed
    # the campaign's own row for that sample is the same number
    (campaign_row,) = [r for r in _rows(out / "samples.csv") if r["sample"] == "3"]
    assert float(campaign_row["ultimate_error"]) == pytest.approx(row["ultimate_error"],
                                                                  rel=1e-9)
    window = json.loads((out / "campaign.json").read_text())["window"]
    assert window["final_window_start"] == pytest.approx(5.516)
    # a campaign's printout: the span of its numbers, and the worst row's final window
    assert main(["campaign", str(sc), "--workers", "0", "--samples", "2", "--out",
                 str(tmp_path / "two"), "--fmu-dir", fmu_dir, "--no-plots"]) in (0, 1)
    first, *rest = capsys.readouterr().out.splitlines()
    assert first.startswith(f"{load_campaign(sc)[0].name}: 2 samples over 5.5-5.52 s, ")
    (worst,) = [line for line in rest if line.startswith("  worst sample ")]
    assert "] over 5.5-5.52 s, MAXE " in worst and "(t >= 5.516 s)" in worst


@pytest.mark.parametrize("extra, needle", [
    (VARY.replace('"plant.fs"', '"plant.nope"'), "plant.nope"),
    (VARY.replace("{ percent = 20 }", "{ normal = [0, 1] }"), "uniform"),
    (VARY.replace("stop = 5.52", "stop = 5.0"), "campaign.stop"),
    (VARY.replace("seed = 7", "seed = 7\nversus = 3"), "campaign.versus"),
    (VARY.replace("seed = 7", 'seed = 7\nversus = "no_such_twin"'), "no_such_twin"),
    ("", "[campaign]"),
])
def test_bad_campaign_table(tmp_path, capsys, extra, needle) -> None:
    sc = _write(tmp_path, "bad", extra)
    assert main(["campaign", str(sc), "--workers", "0"]) == 2
    assert needle in capsys.readouterr().err


def test_local_worker_killed_mid_run(tmp_path, fmu_dir) -> None:
    """The local cluster's only worker process killed after the first row: its nanny
    starts another, the samples it held run there, the rows are an in-process run's."""
    import os
    import signal
    import subprocess
    import sys
    import time

    import psutil

    cmd = [sys.executable, "-m", "pmlm_model.cli", "campaign",
           str(ROOT / "scenarios" / "paper_exp_sine_constrained.toml"), "--samples", "4",
           "--seed", "5", "--stop", "5.7", "--no-plots", "--quiet", "--fmu-dir", fmu_dir]
    env = {**os.environ, "CI": "1", "MPLBACKEND": "Agg"}
    ref = tmp_path / "ref"
    subprocess.run([*cmd, "--workers", "0", "--out", str(ref)], env=env, check=True,
                   capture_output=True, timeout=120)
    out = tmp_path / "out"
    proc = subprocess.Popen([*cmd, "--workers", "1", "--out", str(out)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    samples = out / "samples.csv"
    deadline = time.monotonic() + 120
    while not (samples.exists() and samples.read_bytes().count(b"\n") >= 2):
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.02)
    (worker,) = [c for c in psutil.Process(proc.pid).children()
                 if "spawn_main" in " ".join(c.cmdline())]
    os.kill(worker.pid, signal.SIGKILL)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 0, stdout + stderr
    assert "4 passed" in stdout and "Traceback" not in stderr, stdout + stderr
    drop = [{k: v for k, v in r.items() if k != "wall_s"} for r in _rows(out / "samples.csv")]
    assert drop == [{k: v for k, v in r.items() if k != "wall_s"}
                    for r in _rows(ref / "samples.csv")]


def test_local_workers_are_never_paused_for_memory(tmp_path, fmu_dir) -> None:
    """A local worker past distributed's pause fraction would wait for ever (nothing it
    holds is freed): pmlm's local workers are not paused (here every worker would be,
    at once: the pause fraction 1e-6), they run until the nanny's restart."""
    import os
    import subprocess
    import sys

    env = {**os.environ, "CI": "1", "MPLBACKEND": "Agg",
           "DASK_DISTRIBUTED__WORKER__MEMORY__PAUSE": "0.000001"}
    r = subprocess.run([sys.executable, "-m", "pmlm_model.cli", "campaign",
                        str(_write(tmp_path, "small", VARY)), "--samples", "2", "--workers", "1",
                        "--no-plots", "--quiet", "--fmu-dir", fmu_dir, "--out",
                        str(tmp_path / "out")], env=env, capture_output=True, text=True,
                       timeout=60)  # paused: it would wait for ever
    assert r.returncode == 0, r.stdout + r.stderr
    assert len(_rows(tmp_path / "out" / "samples.csv")) == 2
