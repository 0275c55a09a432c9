"""The folders of ``pmlm campaign``, ``pmlm sweep`` and ``pmlm report --work`` are pmlm's
own, as those of ``pmlm run`` (cosim/output/output_folder.py): a user's folder or file in the way is
never overwritten or deleted (exit 2 naming it, unless --force), a symlink inside is
never written through, a second campaign into a folder one is writing is refused, and
``--resume`` continues the folder it recognises as its own.
"""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import pytest

from pmlm_model.cli import main
from pmlm_model.cosim.output.output_folder import MARKER, OutputFolder

ROOT = Path(__file__).resolve().parents[1]
CAMPAIGN = str(ROOT / "scenarios" / "paper_exp_sine_constrained.toml")
QUICK = str(ROOT / "scenarios" / "quickstart.toml")
#: two short samples, in-process
SMALL = ["--samples", "2", "--stop", "5.505", "--workers", "0", "--no-plots", "--quiet",
         "--versus", "none"]
SWEEP = ["--param", "plant.m=1.2,1.6", "--stop", "0.002", "--workers", "0", "--no-plots",
         "--quiet"]


@pytest.fixture(scope="module")
def fmu_dir(fmus) -> str:
    return str(Path(next(iter(fmus.values()))).parent)


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _without_wall(text: str) -> list[dict[str, str]]:
    return [{k: v for k, v in r.items() if k != "wall_s"}
            for r in csv.DictReader(text.splitlines())]


def test_a_users_folder_is_never_written_into(tmp_path, fmu_dir, capsys) -> None:
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("my notes")
    (out / "samples.csv").write_text("my own table")
    for cmd in (["campaign", CAMPAIGN, *SMALL], ["sweep", QUICK, *SWEEP]):
        rc = main([*cmd, "--out", str(out), "--fmu-dir", fmu_dir])
        err = capsys.readouterr().err
        assert rc == 2 and "is not pmlm output" in err and "--force" in err, err
        assert sorted(os.listdir(out)) == ["notes.txt", "samples.csv"]
        assert (out / "samples.csv").read_text() == "my own table"
    # --force replaces the folder as a whole
    rc = main(["sweep", QUICK, *SWEEP, "--out", str(out), "--fmu-dir", fmu_dir, "--force"])
    assert rc == 0
    assert sorted(os.listdir(out)) == [MARKER, "sweep.csv", "sweep.json"]


def test_a_campaign_replaces_its_own_folder_and_resumes_it(tmp_path, fmu_dir,
                                                           capsys) -> None:
    out = tmp_path / "c"
    assert main(["campaign", CAMPAIGN, *SMALL, "--out", str(out), "--fmu-dir", fmu_dir]) == 0
    first = (out / "samples.csv").read_text()
    assert len(_rows(out / "samples.csv")) == 2
    listed = (out / MARKER).read_text().splitlines()
    assert {"samples.csv", "campaign.json", "margin_hist.png"} <= set(listed)
    # a killed writer's temporary file is recognised as pmlm's and removed
    (out / ".campaign.json.4242.tmp").write_text("{")
    assert main(["campaign", CAMPAIGN, *SMALL, "--out", str(out), "--fmu-dir", fmu_dir]) == 0
    second = (out / "samples.csv").read_text()
    assert _without_wall(second) == _without_wall(first)  # the same seed, the same rows
    assert not (out / ".campaign.json.4242.tmp").exists()
    # --resume with more samples keeps the two rows and adds the third
    capsys.readouterr()
    assert main(["campaign", "--resume", str(out), "--samples", "3", "--workers", "0",
                 "--no-plots", "--quiet", "--fmu-dir", fmu_dir]) == 0
    lines = (out / "samples.csv").read_text().splitlines()
    assert len(lines) == 4 and lines[:3] == second.splitlines()  # kept byte for byte


def test_a_symlink_in_a_campaign_folder_is_never_followed(tmp_path, fmu_dir, capsys) -> None:
    out = tmp_path / "c"
    assert main(["campaign", CAMPAIGN, *SMALL, "--out", str(out), "--fmu-dir", fmu_dir]) == 0
    victim = tmp_path / "victim.txt"
    victim.write_text("keep me")
    (out / "samples.csv").unlink()
    (out / "samples.csv").symlink_to(victim)
    for extra in ([CAMPAIGN, *SMALL, "--out", str(out)],
                  ["--resume", str(out), "--workers", "0", "--no-plots", "--quiet"]):
        rc = main(["campaign", *extra, "--fmu-dir", fmu_dir])
        err = capsys.readouterr().err
        assert rc == 2 and "is a symbolic link" in err, err
        assert victim.read_text() == "keep me"


def test_a_second_campaign_into_a_busy_folder_is_refused(tmp_path, fmu_dir, capsys) -> None:
    out = tmp_path / "c"
    with OutputFolder(out):  # what a running campaign holds
        for cmd in (["campaign", CAMPAIGN, *SMALL], ["sweep", QUICK, *SWEEP]):
            rc = main([*cmd, "--out", str(out), "--fmu-dir", fmu_dir])
            err = capsys.readouterr().err
            assert rc == 2 and "being written by another pmlm process" in err, err
    assert not out.exists()


def test_resume_never_blocks_on_a_fifo_or_reads_a_device(tmp_path, fmu_dir) -> None:
    """A campaign.json or samples.csv that is a FIFO or /dev/zero: exit 2 at once."""
    cases = []
    for name, make in (("campaign.json", "fifo"), ("campaign.json", "zero"),
                       ("samples.csv", "fifo")):
        out = tmp_path / f"{name}-{make}"
        if name == "samples.csv":
            assert main(["campaign", CAMPAIGN, *SMALL, "--out", str(out),
                         "--fmu-dir", fmu_dir]) == 0
            (out / name).unlink()
        else:
            out.mkdir()
        if make == "fifo":
            os.mkfifo(out / name)
        else:
            (out / name).symlink_to("/dev/zero")
        cases.append(out)
    for out in cases:
        p = subprocess.run([sys.executable, "-m", "pmlm_model.cli", "campaign", "--resume",
                            str(out), "--workers", "0", "--no-plots", "--fmu-dir", fmu_dir],
                           capture_output=True, text=True, timeout=120)
        assert p.returncode == 2 and "Traceback" not in p.stderr, (out, p.stderr)
        assert "regular file" in p.stderr or "symbolic link" in p.stderr, p.stderr


def test_report_work_folders_are_claimed_before_anything_runs(tmp_path) -> None:
    from pmlm_model.cosim.errors import ScenarioError
    from pmlm_model.verification.report import case_folders

    work = tmp_path / "work"
    folders = case_folders(work)
    assert "paper_sim_step_constrained-adaptive" in folders
    for f in folders.values():
        f.release()
    mine = work / "paper_sim_sine_constrained-implicit"
    mine.mkdir(parents=True)
    (mine / "timeseries.csv").write_text("my data")
    with pytest.raises(ScenarioError, match="--work .*is not pmlm output"):
        case_folders(work)
    assert (mine / "timeseries.csv").read_text() == "my data"
    # and none of the others stays locked
    with OutputFolder(work / "paper_sim_step_constrained-adaptive"):
        pass


def test_a_versus_scenario_of_the_same_name_is_refused(tmp_path, fmu_dir, capsys) -> None:
    """Both sides would write OUT/<name>/: the second would replace the first's rows."""
    out = tmp_path / "v"
    rc = main(["campaign", CAMPAIGN, *SMALL[:-1], CAMPAIGN, "--out", str(out),
               "--fmu-dir", fmu_dir])
    err = capsys.readouterr().err
    assert rc == 2 and "--versus: expected a scenario whose name differs" in err, err
    assert not out.exists()


def test_campaign_report_work_folders_are_claimed_before_anything_runs(tmp_path) -> None:
    from pmlm_model.campaign.page import PAIRS, collect
    from pmlm_model.cosim.errors import ScenarioError

    tag = next(iter(PAIRS))
    mine = tmp_path / "work" / tag
    mine.mkdir(parents=True)
    (mine / "notes.txt").write_text("mine")
    with pytest.raises(ScenarioError, match="--work .*notes.txt is not pmlm output"):
        collect(tmp_path / "docs", tmp_path / "work", samples={tag: 1}, log=None)
    assert not (tmp_path / "docs").exists()  # nothing ran, nothing written
    assert (mine / "notes.txt").read_text() == "mine"


def test_a_killed_campaign_folder_is_still_its_own_and_resumes(tmp_path, fmu_dir) -> None:
    """SIGKILL after the first finished sample: the folder is recognised as pmlm's (its
    marker was written first), --resume continues it to the rows of an uninterrupted
    run (all columns but wall time)."""
    import signal
    import time

    args = ["--samples", "3", "--stop", "5.505", "--workers", "0", "--no-plots", "--quiet",
            "--versus", "none", "--fmu-dir", fmu_dir]
    whole = tmp_path / "whole"
    assert main(["campaign", CAMPAIGN, *args, "--out", str(whole)]) == 0
    out = tmp_path / "killed"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get(
        "PYTHONPATH", "")])}
    proc = subprocess.Popen([sys.executable, "-m", "pmlm_model.cli", "campaign", CAMPAIGN,
                             *args, "--out", str(out)], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    t0 = time.monotonic()
    csv_path = out / "samples.csv"
    while not (csv_path.exists() and csv_path.read_bytes().count(b"\n") >= 2):
        assert proc.poll() is None and time.monotonic() - t0 < 240
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)
    assert (out / MARKER).is_file()
    assert main(["campaign", "--resume", str(out), "--workers", "0", "--no-plots",
                 "--quiet", "--fmu-dir", fmu_dir]) == 0
    assert _without_wall((out / "samples.csv").read_text()) == \
        _without_wall((whole / "samples.csv").read_text())


def _resume(out: Path, fmu_dir: str, *extra: str) -> list[str]:
    return ["campaign", "--resume", str(out), "--workers", "0", "--no-plots", "--quiet",
            "--fmu-dir", fmu_dir, *extra]


def test_resume_refuses_what_would_mix_two_campaigns(tmp_path, fmu_dir, capsys) -> None:
    """A changed scenario file, [campaign] table or FMUs, a sample-defining option other
    than the recorded one, fewer samples than done: exit 2 naming it, samples.csv as it
    was; the options equal to the recorded ones are accepted."""
    import json

    sc = tmp_path / "sine.toml"
    text = Path(CAMPAIGN).read_text()
    sc.write_text(text)
    out = tmp_path / "c"
    assert main(["campaign", str(sc), *SMALL, "--out", str(out), "--fmu-dir", fmu_dir]) == 0
    capsys.readouterr()
    before = (out / "samples.csv").read_bytes()

    def refused(*extra: str) -> str:
        assert main(_resume(out, fmu_dir, *extra)) == 2
        err = capsys.readouterr().err
        assert len(err.splitlines()) == 1, err
        assert (out / "samples.csv").read_bytes() == before
        return err

    for old, new in (("Kp = 120.0", "Kp = 150.0"),  # the scenario's content
                     ('"plant.dm_amp" = { uniform = [-5.0, 5.0] }',  # the [campaign] table
                      '"plant.dm_amp" = { uniform = [-4.0, 5.0] }')):
        assert old in text
        sc.write_text(text.replace(old, new))
        err = refused("--samples", "3")
        assert f"the content of {sc}" in err and "changed since" in err, err
    sc.write_text(text)
    for opt, value in (("--stop", "5.6"), ("--algorithm", "jacobi"), ("--step", "0.0002"),
                       ("--max-steps", "7")):
        err = refused(opt, value, "--samples", "3")
        assert f"with {opt} {value}" in err and "cannot change its samples" in err, err
    err = refused("--stop", "5.6", "--algorithm", "jacobi")  # each one named
    assert "with --stop 5.6, --algorithm jacobi" in err and "(--stop 5.505, no --algorithm)" \
        in err, err
    err = refused("--samples", "1")  # 2 done: --resume keeps them
    assert "--samples: expected at least 2" in err and "holds 2 finished samples" in err, err
    record = (out / "campaign.json").read_text()
    summ = json.loads(record)
    summ["invocation"]["fmus_sha256"] = "0" * 64  # as if another build ran the samples
    (out / "campaign.json").write_text(json.dumps(summ))
    err = refused("--samples", "3")
    assert "the FMUs" in err and "changed since" in err, err
    summ["invocation"].pop("fmus_sha256")  # a folder of an older pmlm-model
    (out / "campaign.json").write_text(json.dumps(summ))
    err = refused("--samples", "3")
    assert "records no fmus_sha256" in err, err
    # the recorded values given again change nothing: the third sample runs
    (out / "campaign.json").write_text(record)
    assert json.loads(record)["invocation"]["stop"] == 5.505
    assert main(_resume(out, fmu_dir, "--stop", "5.505", "--samples", "3")) == 0
    lines = (out / "samples.csv").read_bytes().splitlines(keepends=True)
    assert len(lines) == 4 and b"".join(lines[:3]) == before
