"""Reading a scenario file as bad input can arrive: bounded, regular files only, nesting caught.

A scenario path may name anything: a FIFO (``open`` would block until a writer
comes), a device or a symlink to ``/dev/zero`` (a read without end), a file of
gigabytes, or TOML nested thousands deep (``tomllib`` recurses and raises
RecursionError). Each is a ScenarioError naming the file (exit 2): the file is
opened without blocking, checked to be a regular file by ``fstat`` on the opened
descriptor (no race with a rename), and read up to ``MAX_BYTES``.
"""

from __future__ import annotations

import os
import stat
import sys
from pathlib import Path
from typing import Any

from ..errors import ScenarioError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

#: The largest scenario file read (the bundled ones are a few KiB).
MAX_BYTES = 1 << 20

_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
          (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISSOCK, "a socket"))


def read_text(path: str | Path, source: str, limit: int = MAX_BYTES) -> str:
    """The UTF-8 text of the regular file ``path`` of at most ``limit`` bytes."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) |
                     getattr(os, "O_NOCTTY", 0) | getattr(os, "O_BINARY", 0))
    except OSError as exc:
        raise ScenarioError(source, "file", "a readable scenario file", exc.strerror) from None
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            kind = next((k for test, k in _KINDS if test(mode)), "not a regular file")
            raise ScenarioError(source, "file", "a regular file", kind)
        chunks, size = [], 0
        while size <= limit:
            block = os.read(fd, min(1 << 16, limit + 1 - size))
            if not block:
                break
            chunks.append(block)
            size += len(block)
    except OSError as exc:
        raise ScenarioError(source, "file", "a readable scenario file", exc.strerror) from None
    finally:
        os.close(fd)
    if size > limit:
        raise ScenarioError(source, "file", f"a scenario file of at most {limit} bytes",
                            f"{os.path.getsize(path) if os.path.isfile(path) else size} "
                            "bytes or more")
    try:
        return b"".join(chunks).decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(source, "file", "a UTF-8 text file",
                            f"byte {exc.start}: {exc.reason}") from None


def read_toml(path: str | Path, source: str, limit: int = MAX_BYTES) -> dict[str, Any]:
    """The TOML table of the scenario file ``path`` (ScenarioError on any problem)."""
    text = read_text(path, source, limit)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(source, "toml", f"valid TOML ({exc})") from None
    except ValueError as exc:  # an integer of more digits than Python converts (4300)
        raise ScenarioError(source, "toml", f"numbers Python can read ({exc})") from None
    except RecursionError:
        raise ScenarioError(source, "toml", "TOML nested less deep (arrays or inline tables "
                            "within each other beyond Python's recursion limit)") from None
