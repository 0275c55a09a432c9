"""Scenario paths that are not a small regular TOML file: exit 2 naming the file, at once.

A FIFO must not block (no writer ever comes), a device or a symlink to /dev/zero must
not be read without end, an oversized file is refused before it is parsed, and TOML
nested beyond the parser's recursion is an error about the file, not a crash.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from pmlm_model.cli import main
from pmlm_model.cosim.scenario.bounded_read import MAX_BYTES

ROOT = Path(__file__).resolve().parents[1]


def _bad(capsys, path, needle: str) -> None:
    assert main(["run", str(path), "--out", str(Path(path).parent / "out"), "--no-plots",
                 "--quiet"]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and needle in err and "Traceback" not in err, err


def test_fifo_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, "-m", "pmlm_model.cli", "run", str(fifo),
                           "--no-plots", "--out", str(tmp_path / "o")],
                          capture_output=True, text=True, timeout=60, env=env)
    assert proc.returncode == 2 and "a FIFO" in proc.stderr and str(fifo) in proc.stderr


def test_symlink_to_dev_zero_is_refused(tmp_path, capsys):
    link = tmp_path / "zero.toml"
    link.symlink_to("/dev/zero")
    _bad(capsys, link, "a character device")


def test_directory_is_refused(tmp_path, capsys):
    d = tmp_path / "dir.toml"
    d.mkdir()
    _bad(capsys, d, "a directory")


def test_oversized_file_is_refused(tmp_path, capsys):
    big = tmp_path / "big.toml"
    big.write_bytes(b"# " + b"x" * MAX_BYTES + b"\n")
    _bad(capsys, big, f"at most {MAX_BYTES} bytes")


@pytest.mark.parametrize("text", ["v = " + "[" * 5000 + "]" * 5000 + "\n",
                                  "v = " + "{a = " * 3000 + "1" + "}" * 3000 + "\n"])
def test_deep_nesting_is_bad_input(tmp_path, capsys, text):
    deep = tmp_path / "deep.toml"
    deep.write_text(text, encoding="utf-8")
    _bad(capsys, deep, "nested less deep")
