"""FMU files unpacked once per process (pmlm_model/cosim/fmi/unpacked.py): reused while the
file is the same, unpacked anew when it changes, removed at exit, orphans of dead
processes swept, and runs in one process load each binary once."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from pmlm_model.cosim.fmi import unpacked
from pmlm_model.cosim.run.master import run_scenario
from pmlm_model.cosim.scenario.scenario_file import load_scenario, resolve_scenario
from pmlm_model.fmus.builder import ensure_fmus


def _maps(fragment: str) -> set[str]:
    """Paths of this process's mapped files that contain ``fragment``."""
    out = set()
    for line in Path("/proc/self/maps").read_text().splitlines():
        parts = line.split(maxsplit=5)
        if len(parts) == 6 and fragment in parts[5]:
            out.add(parts[5])
    return out


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/self/maps")
def test_runs_in_one_process_load_each_binary_once() -> None:
    fmus = ensure_fmus()
    sc = load_scenario(resolve_scenario("quickstart")).with_overrides(stop=0.01)
    first = run_scenario(sc, fmus, progress=False)
    assert first.completed, first.error
    loaded = _maps("PMLMPlant.so")
    path_len = len(sys.path)
    for _ in range(3):
        again = run_scenario(sc, fmus, progress=False)
        assert again.completed, again.error
        assert list(again.time) == list(first.time)
    assert _maps("PMLMPlant.so") == loaded  # no new copy of the binary
    assert len(sys.path) == path_len  # no new resources folder on the search path


def test_a_changed_file_is_unpacked_anew(tmp_path: Path) -> None:
    src = ensure_fmus()["Trajectory"]
    fmu = tmp_path / "T.fmu"
    shutil.copyfile(src, fmu)
    a = unpacked.unpacked(fmu)
    assert unpacked.unpacked(fmu) == a
    shutil.copyfile(ensure_fmus()["Disturbance"], tmp_path / "D.fmu")
    os.replace(tmp_path / "D.fmu", fmu)  # another FMU under the same name
    b = unpacked.unpacked(fmu)
    assert b != a
    assert "Disturbance" in (Path(b) / "modelDescription.xml").read_text(encoding="utf-8")
    assert unpacked.model_description(fmu).modelName == "Disturbance"


def test_the_folder_goes_at_exit_and_orphans_are_swept(tmp_path: Path) -> None:
    env = dict(os.environ, TMPDIR=str(tmp_path))
    env["PYTHONPATH"] = os.pathsep.join([str(Path(__file__).resolve().parent.parent),
                                         env.get("PYTHONPATH", "")])
    fmu = ensure_fmus()["Trajectory"]
    code = textwrap.dedent(f"""
        import os, sys
        from pmlm_model.cosim.fmi import unpacked
        d = unpacked.unpacked({str(fmu)!r})
        print(d, flush=True)
        if sys.argv[1] == "die":
            os._exit(0)  # as SIGKILL would: no exit handlers
    """)
    out = subprocess.run([sys.executable, "-c", code, "exit"], env=env, check=True,
                         capture_output=True, text=True).stdout.strip()
    assert Path(out).parent.parent == tmp_path and not Path(out).exists()
    left = subprocess.run([sys.executable, "-c", code, "die"], env=env, check=True,
                          capture_output=True, text=True).stdout.strip()
    orphan = Path(left).parent
    assert orphan.is_dir()  # its owner died without exiting
    # another container's folder (another PID namespace) and a user's folder stay
    dead = (orphan / "pmlm-owner").read_text(encoding="utf-8").split()[0]
    foreign = tmp_path / f"pmlm-fmus-{dead}-foreign"
    foreign.mkdir()
    (foreign / "pmlm-owner").write_text(f"{dead} pid:[1]", encoding="utf-8")
    users = tmp_path / "pmlm-fmus-mine"
    users.mkdir()
    (users / "notes.txt").write_text("mine", encoding="utf-8")
    out = subprocess.run([sys.executable, "-c", code, "exit"], env=env, check=True,
                         capture_output=True, text=True).stdout.strip()
    if unpacked._me()[1]:  # (where no PID namespace can be read, nothing is swept)
        assert not orphan.exists()
    assert foreign.is_dir() and (users / "notes.txt").read_text(encoding="utf-8") == "mine"
    assert not Path(out).exists()


def test_threads_share_one_folder_and_a_forked_child_unpacks_its_own(tmp_path: Path) -> None:
    from concurrent.futures import ThreadPoolExecutor

    fmu = tmp_path / "T.fmu"
    shutil.copyfile(ensure_fmus()["Trajectory"], fmu)
    with ThreadPoolExecutor(4) as pool:
        folders = set(pool.map(lambda _: unpacked.unpacked(fmu), range(8)))
    assert len(folders) == 1
    if not hasattr(os, "fork"):
        return
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: its own folder (the parent removes its own at exit)
        try:
            os.write(w, unpacked.unpacked(fmu).encode())
        except BaseException as exc:  # noqa: BLE001 - reported to the parent
            os.write(w, f"error: {exc!r}".encode())
        finally:
            os._exit(0)
    os.close(w)
    child = os.read(r, 4096).decode()
    os.waitpid(pid, 0)
    assert child and not child.startswith("error") and child not in folders, child
    shutil.rmtree(Path(child).parent, ignore_errors=True)  # the child died without exiting


def test_files_removed_from_the_folder_meanwhile_are_unpacked_anew() -> None:
    """A cleaner of old temporary files (systemd-tmpfiles, tmpreaper) may remove some
    files of a long-lived process's folder: the next run unpacks the FMU anew instead
    of failing to load a binary that is gone."""
    fmus = ensure_fmus()
    sc = load_scenario(resolve_scenario("quickstart")).with_overrides(stop=0.01)
    first = run_scenario(sc, fmus, progress=False)
    assert first.completed, first.error
    d = unpacked.unpacked(fmus["PMLMPlant"])
    shutil.rmtree(Path(d) / "binaries")  # modelDescription.xml is still there
    again = run_scenario(sc, fmus, progress=False)
    assert again.completed, again.error
    assert list(again.time) == list(first.time)
    d2 = unpacked.unpacked(fmus["PMLMPlant"])
    assert any((Path(d2) / "binaries").rglob("PMLMPlant.*"))
