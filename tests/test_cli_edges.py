"""The command line's own edges: its current directory, paths longer than the system
allows, and every way its own output can fail (the terminal's encoding, a closed pipe,
a full stdout). Each ends as a Unix tool ends: one line on stderr (or, for a reader that
left, nothing) and a defined exit code, never a traceback."""

from __future__ import annotations

import io
import os
import subprocess
import sys
from pathlib import Path

import pytest

from pmlm_model.cli import EXIT_PIPE, main

ROOT = Path(__file__).resolve().parents[1]
QUICK = ROOT / "scenarios" / "quickstart.toml"


def _env(tmp_path: Path, **extra: str) -> dict[str, str]:
    return {**os.environ, "PMLM_CACHE_DIR": str(tmp_path / "cache"), **extra}


def _pmlm(*args: str) -> list[str]:
    return [sys.executable, "-m", "pmlm_model.cli", *args]


def test_a_removed_current_directory_is_named(tmp_path) -> None:
    gone = tmp_path / "gone"
    script = f'mkdir "{gone}" && cd "{gone}" && rmdir "{gone}" && exec "$@"'
    for args in (["run", "quickstart", "--no-plots"], ["list"],
                 ["run", str(QUICK), "--out", str(tmp_path / "o")]):
        proc = subprocess.run(["bash", "-c", script, "bash", *_pmlm(*args)],
                              env=_env(tmp_path), capture_output=True, text=True, timeout=120)
        assert proc.returncode == 2, (args, proc.stderr)
        assert proc.stderr == (f"pmlm: error: the current directory {gone} no longer exists; "
                               "change to an existing folder and run again\n"), proc.stderr
        assert proc.stdout == ""
    assert not (tmp_path / "o").exists() and not (tmp_path / "cache").exists()


def _long(tmp_path: Path, kind: str) -> str:
    if kind == "name":
        return str(tmp_path / ("x" * 300))
    return str(tmp_path / "/".join(["x"] * 2100))


@pytest.mark.parametrize("kind", ["name", "path"])
@pytest.mark.parametrize("argv, option", [
    (["run", str(QUICK), "--out"], "--out"),
    (["reference", str(QUICK), "--out"], "--out"),
    (["export-ssp", str(QUICK), "-o"], "--output"),
    (["guarantee", str(QUICK), "--json"], "--json"),
    (["run", str(QUICK), "--fmu-dir"], "--fmu-dir"),
    (["crosscheck"], "DEST"),
    (["interop", str(QUICK), "--keep"], "--keep"),
])
def test_a_path_longer_than_the_system_allows_is_bad_input(argv, option, kind, tmp_path,
                                                            capsys) -> None:
    rc = main([*argv, _long(tmp_path, kind)])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert err.count("\n") == 1 and f"pmlm: error: command line: {option}: expected a " in err
    assert ("a name of at most" if kind == "name" else "a path of at most") in err, err
    assert "bytes)" in err and "..." in err  # the path, shortened in its middle
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # nothing was made


@pytest.mark.parametrize("argv", [["run"], ["verify"], ["container", str(QUICK), "-o"],
                                  ["list", "--dir"]])
def test_any_other_path_too_long_is_one_line(argv, tmp_path, capsys) -> None:
    path = _long(tmp_path, "path")
    rc = main([*argv, path])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1, err
    assert err.startswith(f"pmlm: error: {path[:60]}...") and "File name too long" in err
    assert "the system allows 255 bytes per name" in err


@pytest.fixture
def unicode_dir(tmp_path) -> Path:
    """A folder whose ./scenarios has a scenario with a non-ASCII description."""
    (tmp_path / "scenarios").mkdir()
    text = QUICK.read_text(encoding="utf-8").replace(
        "[scenario]\n", '[scenario]\nname = "uni"\ndescription = "Δ résumé ±"\n', 1)
    text = "\n".join(ln for ln in text.splitlines() if not (
        ln.startswith("description =") and "Δ" not in ln)) + "\n"
    (tmp_path / "scenarios" / "uni.toml").write_text(text, encoding="utf-8")
    return tmp_path


@pytest.mark.parametrize("env", [{"PYTHONIOENCODING": "ascii"},
                                 {"LC_ALL": "C", "PYTHONIOENCODING": "latin-1"}])
def test_text_the_terminal_cannot_show_is_escaped(env, unicode_dir) -> None:
    proc = subprocess.run(_pmlm("list"), cwd=unicode_dir, env=_env(unicode_dir, **env),
                          capture_output=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    line = next(ln for ln in proc.stdout.decode("ascii", "replace").splitlines()
                if ln.startswith("uni "))
    assert "\\u0394 r" in line and "Traceback" not in proc.stderr.decode()
    proc = subprocess.run(_pmlm("scenario", "show", "uni"), cwd=unicode_dir,
                          env=_env(unicode_dir, **env), capture_output=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == (unicode_dir / "scenarios" / "uni.toml").read_bytes()  # as cat


def test_a_reader_that_left_ends_the_command_quietly(tmp_path) -> None:
    """`pmlm list | head -1`: the reader closed the pipe before pmlm wrote; pmlm ends
    with 141 (128 + SIGPIPE, as a shell reports a tool SIGPIPE ended) and says nothing."""
    r, w = os.pipe()
    os.close(r)  # the reader has gone before the first write
    try:
        proc = subprocess.run(_pmlm("list"), stdout=w, stderr=subprocess.PIPE,
                              env=_env(tmp_path), timeout=120)
    finally:
        os.close(w)
    assert proc.returncode == EXIT_PIPE == 141, proc.stderr
    assert proc.stderr == b""


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
@pytest.mark.parametrize("args", [["list"], ["scenario", "show", "quickstart"]])
def test_a_full_stdout_is_one_line_and_exit_1(args, tmp_path) -> None:
    with open("/dev/full", "w") as full:
        proc = subprocess.run(_pmlm(*args), stdout=full, stderr=subprocess.PIPE, text=True,
                              env=_env(tmp_path), timeout=120)
    assert proc.returncode == 1
    assert proc.stderr == ("pmlm: error: cannot write the output to stdout (/dev/full): "
                           "No space left on device\n")


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
def test_a_full_stderr_too_ends_with_the_code(tmp_path) -> None:
    with open("/dev/full", "w") as full:
        proc = subprocess.run(_pmlm("run", "no-such-scenario"), stdout=subprocess.PIPE,
                              stderr=full, env=_env(tmp_path), timeout=120)
    assert proc.returncode == 2 and proc.stdout == b""


class _Failing(io.StringIO):
    def __init__(self, exc: OSError) -> None:
        super().__init__()
        self.exc = exc

    def write(self, text: str) -> int:
        raise self.exc


@pytest.mark.parametrize("exc, code", [(BrokenPipeError(32, "Broken pipe"), EXIT_PIPE),
                                       (OSError(28, "No space left on device"), 1)])
def test_a_failing_stdout_in_process(exc, code, monkeypatch, capsys) -> None:
    monkeypatch.setattr(sys, "stdout", _Failing(exc))
    assert main(["list"]) == code
    err = capsys.readouterr().err
    if code == EXIT_PIPE:
        assert err == ""
    else:  # "stdout (FILE)" where /proc names the file
        assert err.startswith("pmlm: error: cannot write the output to stdout")
        assert err.endswith(": No space left on device\n") and err.count("\n") == 1


def test_a_broken_pipe_that_is_not_stdout_is_not_hidden(monkeypatch, capsys) -> None:
    """A BrokenPipeError from elsewhere (a socket) is an unexpected error, said once."""
    from pmlm_model.cli import scenarios

    def broken(args) -> int:
        raise BrokenPipeError(32, "Broken pipe")

    monkeypatch.setattr(scenarios, "_cmd_list", broken)
    assert main(["list"]) == 1
    assert "unexpected BrokenPipeError" in capsys.readouterr().err


def test_a_closed_stdout_or_stderr(tmp_path) -> None:
    """Started with stdout closed (`pmlm list >&-`): one line and exit 1, as for a full
    stdout; with stderr closed, the messages go nowhere and the exit code stays; no file
    pmlm opens becomes descriptor 1 or 2."""
    closed_out = subprocess.run(["bash", "-c", 'exec "$@" >&-', "bash", *_pmlm("list")],
                                capture_output=True, text=True, env=_env(tmp_path),
                                timeout=120)
    assert closed_out.returncode == 1
    assert closed_out.stderr == ("pmlm: error: cannot write the output to stdout: Bad file "
                                 "descriptor\n")
    closed_err = subprocess.run(["bash", "-c", 'exec "$@" 2>&-', "bash",
                                 *_pmlm("run", "no-such-scenario")],
                                capture_output=True, text=True, env=_env(tmp_path),
                                timeout=120)
    assert closed_err.returncode == 2 and closed_err.stdout == ""


@pytest.mark.parametrize("argv, name", [
    (["run", str(QUICK), "--out", ""], "--out"),
    (["export-ssp", str(QUICK), "-o", " "], "--output"),
    (["guarantee", str(QUICK), "--json", ""], "--json"),
    (["run", ""], "SCENARIO"),
    (["scenario", "show", ""], "SCENARIO"),
    (["run", str(QUICK), "--set", ""], "--set"),
    (["crosscheck", ""], "DEST"),
])
def test_an_empty_value_is_bad_input(argv, name, tmp_path, monkeypatch, capsys) -> None:
    """`--out ''` is not the default folder: exit 2 naming the option, nothing written."""
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"pmlm: error: command line: {name}: expected a value, not an "
                          "empty string") and err.count("\n") == 1, err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("argv, words", [
    (["run", str(QUICK), "--fmu-dir", "/dev/null"], "--fmu-dir: expected a folder of "
     "buildable FMUs, got '/dev/null, which is not a folder'"),
    (["verify", "/dev/null"], "/dev/null is not an FMU file or a folder"),
])
def test_a_device_where_a_folder_goes_is_named(argv, words, capsys) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert words in err and err.count("\n") == 1, err
