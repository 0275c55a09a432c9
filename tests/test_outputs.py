"""Result folders that are whole or absent, and the user's files left alone.

Driven as a user would: ``main([...])`` in this process, or ``python -m pmlm_model.cli``
/ a small driver script in a subprocess where a second process, a SIGKILL or a full
disk is the point. Every check looks at what the user gets: exit code, message, and
the folder (its summary.json agrees with its CSV and lists every file in it).
"""

from __future__ import annotations

import csv
import json
import os
import re
import shutil
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest

from pmlm_model.cli import main

ROOT = Path(__file__).resolve().parents[1]
QUICKSTART = str(ROOT / "scenarios" / "quickstart.toml")
MARKER = ".pmlm-output"
RUN = ["run", QUICKSTART, "--quiet", "--no-plots"]


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def whole(out: Path) -> dict:
    """summary.json of ``out`` after checking the folder is one run's, whole: its files are
    exactly those summary.json and the marker list, and the CSV has summary's samples."""
    s = json.loads((out / "summary.json").read_text())
    assert set(os.listdir(out)) == set(s["files"].values()), (os.listdir(out), s["files"])
    marker = (out / MARKER).read_text().splitlines()
    assert marker[0].startswith("pmlm-model output folder")
    assert set(marker[1:]) == set(s["files"].values()) - {MARKER}
    with (out / "timeseries.csv").open() as fh:
        rows = list(csv.reader(fh))
    assert len(rows) - 1 == s["samples"]
    assert all(len(r) == len(rows[0]) for r in rows)
    return s


def leftovers(parent: Path) -> list[str]:
    return sorted(p.name for p in parent.iterdir() if ".pmlm-new-" in p.name
                  or ".pmlm-old-" in p.name)


def tree(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file() and not p.name.endswith(".pmlm-lock")}


def test_rerun_replaces_the_folder_whole(tmp_path, capsys) -> None:
    """A --no-plots run over a run with plots leaves no old PNG; nothing beside it."""
    out = tmp_path / "q"
    assert main(["run", QUICKSTART, "--quiet", "--out", str(out), "--stop", "0.05"]) == 0
    s = whole(out)
    assert {"position.png", "error.png", "voltage.png"} <= set(os.listdir(out))
    assert s["files"]["marker"] == MARKER
    assert main([*RUN, "--out", str(out), "--stop", "0.1"]) == 0
    s = whole(out)
    assert not any(n.endswith(".png") for n in os.listdir(out))
    assert s["experiment"]["stop"] == 0.1
    assert sorted(os.listdir(tmp_path)) == [".q.pmlm-lock", "q"]


def test_foreign_folder_is_refused_unless_force(tmp_path, capsys) -> None:
    """A user's folder holding its own summary.json/timeseries.csv: exit 2 naming a file,
    nothing changed; --force replaces the folder as a whole."""
    out = tmp_path / "mine"
    out.mkdir()
    (out / "summary.json").write_text('{"mine": true}')
    (out / "timeseries.csv").write_text("my,data\n1,2\n")
    before = tree(out)
    assert main([*RUN, "--out", str(out), "--stop", "0.05"]) == 2
    std = capsys.readouterr()
    assert "is not pmlm output" in std.err and str(out) in std.err and "--force" in std.err
    assert "quickstart" not in std.out  # refused before the run
    assert tree(out) == before
    assert main([*RUN, "--out", str(out), "--stop", "0.05", "--force"]) == 0
    whole(out)
    # a file of the user's where the folder would go
    f = tmp_path / "afile"
    f.write_text("keep")
    assert main([*RUN, "--out", str(f)]) == 2
    assert "is a file" in capsys.readouterr().err and f.read_text() == "keep"
    # an empty folder holds nothing of anyone's: used
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main([*RUN, "--out", str(empty), "--stop", "0.05"]) == 0
    whole(empty)


def test_user_file_inside_a_result_folder(tmp_path, capsys) -> None:
    """Notes a user put into a result folder are never deleted by the next run."""
    out = tmp_path / "q"
    assert main([*RUN, "--out", str(out), "--stop", "0.05"]) == 0
    (out / "notes.txt").write_text("my notes")
    old = tree(out)
    assert main([*RUN, "--out", str(out), "--stop", "0.1"]) == 2
    err = capsys.readouterr().err
    assert f"{out / 'notes.txt'} was not written by pmlm" in err
    assert tree(out) == old


def test_result_of_an_older_version_is_recognised(tmp_path, capsys) -> None:
    """A result folder written before markers existed (its summary.json of ours lists
    every file) is replaced; with a file of the user's beside it, it is refused."""
    out = tmp_path / "q"
    assert main([*RUN, "--out", str(out), "--stop", "0.05"]) == 0
    (out / MARKER).unlink()
    s = json.loads((out / "summary.json").read_text())
    del s["files"]["marker"]
    (out / "summary.json").write_text(json.dumps(s))
    (out / "mine.csv").write_text("1,2\n")
    assert main([*RUN, "--out", str(out), "--stop", "0.1"]) == 2
    assert f"{out / 'mine.csv'} was not written by pmlm" in capsys.readouterr().err
    (out / "mine.csv").unlink()
    assert main([*RUN, "--out", str(out), "--stop", "0.1"]) == 0
    assert whole(out)["experiment"]["stop"] == 0.1


def test_compare_folder_is_one_output_folder(tmp_path, capsys) -> None:
    """`pmlm compare` writes one marked folder: cosimulation/, reference/, compare.json
    and compare.png, every file listed by the marker."""
    out = tmp_path / "cmp"
    assert main(["compare", QUICKSTART, "--quiet", "--out", str(out), "--stop", "0.05"]) == 0
    listed = set((out / MARKER).read_text().splitlines()[1:])
    found = {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()}
    assert found == listed | {MARKER}
    assert {"compare.json", "compare.png", "cosimulation/summary.json",
            "reference/timeseries.csv"} <= listed


def test_symlinks_are_never_written_through(tmp_path, capsys) -> None:
    """A symlink junit.xml inside the folder, or the folder itself a symlink: exit 2; with
    --force the link is replaced, the file it points to is untouched."""
    out = tmp_path / "q"
    outside = tmp_path / "outside.xml"
    outside.write_text("precious")
    assert main([*RUN, "--out", str(out), "--stop", "0.05"]) == 0
    (out / "junit.xml").unlink()
    (out / "junit.xml").symlink_to(outside)
    assert main([*RUN, "--out", str(out), "--stop", "0.05"]) == 2
    assert "junit.xml is a symbolic link" in capsys.readouterr().err
    assert main([*RUN, "--out", str(out), "--stop", "0.05", "--force"]) == 0
    whole(out)
    assert not (out / "junit.xml").is_symlink() and outside.read_text() == "precious"

    theirs = tmp_path / "theirs"
    theirs.mkdir()
    (theirs / "data.txt").write_text("theirs")
    link = tmp_path / "link"
    link.symlink_to(theirs, target_is_directory=True)
    assert main([*RUN, "--out", str(link)]) == 2
    assert "is a symbolic link" in capsys.readouterr().err
    assert main([*RUN, "--out", str(link), "--stop", "0.05", "--force"]) == 0
    assert not link.is_symlink() and whole(link)
    assert os.listdir(theirs) == ["data.txt"]


def test_same_stem_scenarios_refused_before_anything_runs(tmp_path, capsys) -> None:
    """Two scenario files with one stem would write one folder: exit 2, nothing written."""
    for d in ("a", "b"):
        (tmp_path / d).mkdir()
        shutil.copy(QUICKSTART, tmp_path / d / "quickstart.toml")
    out = tmp_path / "out"
    rc = main(["run", str(tmp_path / "a" / "quickstart.toml"),
               str(tmp_path / "b" / "quickstart.toml"), "--out", str(out), "--quiet"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "a/quickstart.toml" in err and "b/quickstart.toml" in err and "nothing ran" in err
    assert not out.exists()


def test_checks_after_a_stopped_run_are_not_evaluated(tmp_path, capsys) -> None:
    """A run stopped early: settling_time and rmse are "not evaluated" (junit <skipped/>,
    summary passed null), never passed; the verdict is FAIL."""
    out = tmp_path / "e"
    rc = main([*RUN, "--algorithm", "adaptive", "--max-steps", "50", "--out", str(out)])
    assert rc == 1
    assert "FAIL quickstart" in capsys.readouterr().out
    s = whole(out)
    assert s["passed"] is False and s["completed"] is False
    checks = {c["name"]: c for c in s["checks"]}
    assert checks["completed"]["passed"] is False
    for name in ("settling_time", "rmse", "maxe", "y_max", "y_min"):
        assert checks[name]["passed"] is None and checks[name]["status"] == "not evaluated"
    suite = ET.parse(out / "junit.xml").getroot().find("testsuite")
    assert suite.get("skipped") == "5" and suite.get("failures") == "1"
    cases = {c.get("name"): c for c in suite.findall("testcase")}
    assert cases["settling_time"].find("skipped") is not None
    assert cases["settling_time"].find("failure") is None
    assert cases["completed"].find("failure") is not None


def test_broken_check_of_a_stopped_run_still_fails(tmp_path, capsys) -> None:
    """A running maximum already past its limit when the run stopped is a failure, not
    "not evaluated"; the others are not evaluated."""
    src = tmp_path / "tight.toml"
    src.write_text(Path(QUICKSTART).read_text().replace("maxe = 1e-3", "maxe = 1e-9"))
    out = tmp_path / "e"
    assert main(["run", str(src), "--quiet", "--no-plots", "--step", "1e-3", "--algorithm",
                 "jacobi", "--out", str(out)]) == 1
    checks = {c["name"]: c for c in whole(out)["checks"]}
    assert checks["maxe"]["passed"] is False and checks["maxe"]["status"] == "failed"
    assert checks["settling_time"]["passed"] is None
    # named in the verdict line, as a finding against the limit
    assert re.search(r"MAXE [\d.]+ mm exceeds 1e-06 mm", capsys.readouterr().out)


# -- another process, a kill, a full disk ---------------------------------------------

_SLOW_DRIVER = """
import sys, time
from pathlib import Path
import pmlm_model.cosim.run.checked_run as run
go, orig = Path(sys.argv[1]), run.run_checked
def held(*a, **k):
    while not go.exists():
        time.sleep(0.02)
    return orig(*a, **k)
run.run_checked = held
from pmlm_model.cli import main
sys.exit(main(sys.argv[2:]))
"""


def _locked(lock: Path) -> bool:
    import fcntl

    if not lock.exists():
        return False
    with lock.open("rb") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            return True
        fcntl.flock(fh, fcntl.LOCK_UN)
    return False


@pytest.mark.skipif(sys.platform == "win32", reason="fcntl")
def test_two_concurrent_runs_into_one_folder(tmp_path, capsys) -> None:
    """While one run holds the folder, a second run into it fails at once (exit 2, the
    holder's pid named, nothing written); the first then writes its result, whole."""
    out, go = tmp_path / "q", tmp_path / "go"
    driver = tmp_path / "slow.py"
    driver.write_text(_SLOW_DRIVER)
    a = subprocess.Popen([sys.executable, str(driver), str(go), *RUN, "--out", str(out),
                          "--stop", "0.1"], env=_env(), stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not _locked(tmp_path / ".q.pmlm-lock"):
            assert a.poll() is None, a.communicate()
            assert time.monotonic() < deadline
            time.sleep(0.05)
        assert main([*RUN, "--out", str(out), "--stop", "0.05"]) == 2
        err = capsys.readouterr().err
        assert "being written by another pmlm process" in err and f"pid {a.pid}" in err
        assert not out.exists()
        go.touch()
        stdout, stderr = a.communicate(timeout=120)
    finally:
        if a.poll() is None:
            a.kill()
            a.wait()
    assert a.returncode == 0, stderr
    assert whole(out)["experiment"]["stop"] == 0.1


_KILL_DRIVER = """
import json, os, signal, sys
from pathlib import Path
from pmlm_model.cli import main
from pmlm_model.cosim.output import output_folder as folder
from pmlm_model.cosim.output import run_files as outputs

out, scenario = Path(sys.argv[1]), sys.argv[2]
POINTS = [("outputs", "write_csv", "before"), ("outputs", "write_csv", "torn"),
          ("outputs", "write_csv", "after"), ("outputs", "write_junit", "after"),
          ("outputs", "write_summary", "after"), ("folder", "_write_marker", "after"),
          ("folder", "_exchange", "before"), ("folder", "_exchange", "after"),
          ("folder", "_remove", "before")]


def kill():
    os.kill(os.getpid(), signal.SIGKILL)


def patch(module, name, when):
    mod = {"outputs": outputs, "folder": folder}[module]
    orig = getattr(mod, name)
    def wrapper(*a, **k):
        if when == "before":
            kill()
        r = orig(*a, **k)
        if when == "torn":  # the file half written
            os.truncate(a[1], a[1].stat().st_size // 2)
        kill()
        return r
    setattr(mod, name, wrapper)


def child(stop, point=None):
    pid = os.fork()
    if pid == 0:
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, 1)
        os.dup2(null, 2)
        if point:
            patch(*point)
        os._exit(main(["run", scenario, "--out", str(out), "--stop", str(stop), "--quiet",
                       "--no-plots"]))
    _, status = os.waitpid(pid, 0)
    return "killed" if os.WIFSIGNALED(status) else os.WEXITSTATUS(status)


def state():
    try:
        s = json.loads((out / "summary.json").read_text())
        names = set(os.listdir(out))
        rows = (out / "timeseries.csv").read_text().splitlines()
        whole = names == set(s["files"].values()) and len(rows) - 1 == s["samples"]
        return {"stop": s["experiment"]["stop"], "whole": whole}
    except (OSError, ValueError, KeyError) as exc:
        return {"error": repr(exc)}


import fmpy.fmi2  # noqa: F401  (warm: what every child would import again)
import pmlm_model.cosim.run.checked_run  # noqa: F401
from pmlm_model.fmus.builder import ensure_fmus
ensure_fmus()
def left():
    return sorted(p.name for p in out.parent.iterdir()
                  if ".pmlm-" in p.name and not p.name.endswith("-lock"))


report = []
assert child(0.05) == 0
for point in POINTS:
    rc = child(0.1, point)
    entry = {"point": list(point), "rc": rc, "after_kill": state(), "leftovers": left()}
    if entry["after_kill"].get("stop") != 0.05:  # back to the old result for the next
        entry["rc_again"] = child(0.05)
    report.append(entry)
final = {"rc": child(0.05), "state": state(), "leftovers": left()}
report.append(final)
print(json.dumps(report))
"""


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs fork")
def test_sigkill_at_each_write(tmp_path) -> None:
    """A run killed (SIGKILL) at each write of its results in turn, over an older result:
    the folder is the old result or the new one, whole, never a mix; the next run cleans
    what the killed one left and writes its own result."""
    driver = tmp_path / "kill.py"
    driver.write_text(_KILL_DRIVER)
    out = tmp_path / "work" / "q"
    r = subprocess.run([sys.executable, str(driver), str(out), QUICKSTART], env=_env(),
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    *report, final = json.loads(r.stdout)
    assert len(report) == 9
    for entry in report:
        point = tuple(entry["point"])
        assert entry["rc"] == "killed", entry
        # the new result is in place once the exchange happened
        new = point in (("folder", "_exchange", "after"), ("folder", "_remove", "before"))
        assert entry["after_kill"] == {"stop": 0.1 if new else 0.05, "whole": True}, entry
        assert entry.get("rc_again", 0) == 0
    # a kill leaves the unfinished temporary folder; the next run removes it
    assert any(e["leftovers"] for e in report)
    assert final == {"rc": 0, "state": {"stop": 0.05, "whole": True}, "leftovers": []}


_DISK_DRIVER = """
import contextlib, io, json, subprocess, sys
from pathlib import Path
from pmlm_model.cli import main

disk, scenario = Path(sys.argv[1]), sys.argv[2]
out = disk / "q"
def run(*extra):
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = main(["run", scenario, "--out", str(out), "--quiet", "--no-plots", *extra])
    s = json.loads((out / "summary.json").read_text()) if (out / "summary.json").exists() \\
        else None
    rows = len((out / "timeseries.csv").read_text().splitlines()) - 1 if s else None
    return {"rc": rc, "err": err.getvalue(), "stop": s and s["experiment"]["stop"],
            "samples": s and s["samples"], "rows": rows,
            "names": sorted(p.name for p in disk.iterdir())}
report = [run("--stop", "0.1"), run()]
subprocess.run(["mount", "-o", "remount,ro", str(disk)], check=True)
report.append(run("--stop", "0.2"))
print(json.dumps(report))
"""


def test_full_disk_keeps_the_previous_result(tmp_path) -> None:
    """A 256 KiB tmpfs (``unshare -m``): a run whose results do not fit exits 1 naming the
    file and the folder, and the previous result stays, whole, with nothing beside it;
    a read-only folder is refused before the run (exit 2, the path named)."""
    if shutil.which("unshare") is None:
        pytest.skip("unshare (util-linux) not found")
    disk = tmp_path / "disk"
    disk.mkdir()
    probe = subprocess.run(["unshare", "-m", "--propagation", "private", "sh", "-c",
                            f"mount -t tmpfs -o size=256k pmlm-test '{disk}'"],
                           capture_output=True, text=True, timeout=30)
    if probe.returncode != 0:
        pytest.skip(f"unshare -m / mount -t tmpfs not permitted here: {probe.stderr[:200]}")
    driver = tmp_path / "disk.py"
    driver.write_text(_DISK_DRIVER)
    script = (f"mount -t tmpfs -o size=256k pmlm-test '{disk}' && "
              f"exec '{sys.executable}' '{driver}' '{disk}' '{QUICKSTART}'")
    r = subprocess.run(["unshare", "-m", "--propagation", "private", "sh", "-c", script],
                       env=_env(), capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    first, full, readonly = json.loads(r.stdout)
    assert first["rc"] == 0 and first["samples"] == first["rows"] == 101
    assert full["rc"] == 1
    assert "No space left on device" in full["err"]
    assert f"cannot write {disk / 'q' / 'timeseries.csv'}" in full["err"]
    assert "unexpected" not in full["err"] and "is unchanged" in full["err"]
    assert (full["stop"], full["samples"], full["rows"]) == (0.1, 101, 101)
    assert full["names"] == [".q.pmlm-lock", "q"]
    assert readonly["rc"] == 2 and "Read-only file system" in readonly["err"]
    assert str(disk) in readonly["err"] and readonly["stop"] == 0.1


# -- FMU folders and cross-check exports ----------------------------------------------


def _foreign_fmu(path: Path) -> None:
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("modelDescription.xml", '<?xml version="1.0"?>\n<fmiModelDescription '
                    'fmiVersion="2.0" modelName="PMLMPlant" guid="{mine}" '
                    'generationTool="MyTool 1.0"/>\n')


def test_fmu_dir_with_a_users_fmu_is_never_rebuilt_over(tmp_path, capsys) -> None:
    """--fmu-dir / build --dest holding the user's own PMLMPlant.fmu: exit 2 naming it,
    the file unchanged, nothing built beside it."""
    d = tmp_path / "fmus"
    d.mkdir()
    _foreign_fmu(d / "PMLMPlant.fmu")
    data = (d / "PMLMPlant.fmu").read_bytes()
    assert main([*RUN, "--out", str(tmp_path / "q"), "--fmu-dir", str(d)]) == 2
    err = capsys.readouterr().err
    assert f"{d / 'PMLMPlant.fmu'} is not an FMU built by pmlm-model" in err
    assert main(["build", "--dest", str(d)]) == 2
    assert "never rebuilt over" in capsys.readouterr().err
    assert (d / "PMLMPlant.fmu").read_bytes() == data
    assert sorted(os.listdir(d)) == ["PMLMPlant.fmu"]
    assert not (tmp_path / "q").exists()


def _unstable(tmp_path: Path) -> Path:
    """quickstart at a communication step the fixed-step container cannot hold."""
    text = Path(QUICKSTART).read_text().replace("step = 1e-4", "step = 2e-2")
    p = tmp_path / "unstable.toml"
    p.write_text(text)
    return p


def test_failing_crosscheck_leaves_a_good_export(tmp_path, tmp_path_factory, fmus,
                                                 capsys) -> None:
    """A failing `pmlm crosscheck DEST` over an earlier good export leaves it untouched;
    a user's notes inside a model folder stop a later export (exit 2, nothing changed)."""
    from crosscheck_util import exported_tree

    fmu_dir = str(Path(fmus["PMLMPlant"]).parent)
    dest = tmp_path / "xc"
    shutil.copytree(exported_tree(tmp_path_factory, fmus)[0], dest, symlinks=True)
    good = tree(dest)
    assert len([p for p in dest.rglob(MARKER)]) == 5
    assert main(["crosscheck", str(dest), "--fmu-dir", fmu_dir, "--scenario",
                 str(_unstable(tmp_path))]) == 2
    capsys.readouterr()
    assert tree(dest) == good
    plant = next(p for p in dest.rglob("PMLMPlant") if p.is_dir())
    (plant / "notes.md").write_text("my notes")
    good = tree(dest)
    assert main(["crosscheck", str(dest), "--fmu-dir", fmu_dir]) == 2
    assert f"{plant / 'notes.md'} was not written by pmlm" in capsys.readouterr().err
    assert tree(dest) == good
    leftover = [p.name for p in dest.rglob("*") if ".pmlm-new-" in p.name]
    assert leftover == []

