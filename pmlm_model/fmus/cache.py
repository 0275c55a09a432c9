"""The per-user FMU cache: the FMUs built once per source digest, shared by every run.

``build.ensure_fmus()`` without a folder uses ``cache_dir(build.source_stamp())``:

    <cache root>/fmus/<first 16 hex digits of the source digest>/<Name>.fmu

The cache root is ``$PMLM_CACHE_DIR`` if set, else the platform's user cache folder
(platformdirs): ``$XDG_CACHE_HOME/pmlm-model`` or ``~/.cache/pmlm-model`` on Linux,
``%LOCALAPPDATA%\\pmlm-model\\Cache`` on Windows, ``~/Library/Caches/pmlm-model`` on
macOS. Nothing is written to the current directory unless a folder is asked for
(``pmlm build --dest DIR``, ``--fmu-dir DIR``).

A folder keyed by the digest never holds FMUs of other sources; a file there that
is not a readable zip, fails its CRC check or carries another GUID is rebuilt (with
one line on stderr). The builder writes each FMU to a temporary file in the same
folder and moves it into place with ``os.replace``, so two processes building the
same cache at once each leave a complete, identical file.
"""

from __future__ import annotations

import os
import re
import zipfile
import zlib
from pathlib import Path

__all__ = ["cache_dir", "cache_root", "problem"]

APP_NAME = "pmlm-model"
#: Hex digits of the source digest that name a cache folder.
DIGEST_DIGITS = 16

_GUID_RE = re.compile(rb'\sguid="([^"]*)"')
#: Files found whole with the expected GUID: (path, size, mtime, inode, GUID); a file
#: that has not changed since is not read again in this process.
_SOUND: set[tuple] = set()


def cache_root() -> Path:
    """``$PMLM_CACHE_DIR``, else the platform's user cache folder for pmlm-model."""
    env = os.environ.get("PMLM_CACHE_DIR")
    if env:
        return Path(env).expanduser()
    from platformdirs import user_cache_dir

    return Path(user_cache_dir(APP_NAME, appauthor=False))


def cache_dir(digest: str) -> Path:
    """The cache folder of the FMUs built from the sources with this digest."""
    return cache_root() / "fmus" / digest[:DIGEST_DIGITS]


def problem(path: Path, guid: str) -> str | None:
    """Why ``path`` is not the FMU with this GUID ("missing", a corrupt zip, another
    GUID), or None if it is (every member's CRC checked, once per process while the
    file does not change)."""
    try:
        st = path.stat()
    except OSError:
        return "missing"
    if not path.is_file():
        return "missing"
    key = (str(path.resolve()), st.st_size, st.st_mtime_ns, st.st_ino, guid)
    if key in _SOUND:
        return None
    try:
        with zipfile.ZipFile(path) as zf:
            bad = zf.testzip()
            if bad is not None:
                return f"corrupt (bad CRC in {bad})"
            head = zf.read("modelDescription.xml")[:4000]
    except KeyError:
        return "corrupt (no modelDescription.xml)"
    except (OSError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
        return f"corrupt ({exc})"
    m = _GUID_RE.search(head)
    got = m.group(1).decode(errors="replace") if m else None
    if got != guid:
        return f"stale (GUID {got}, expected {guid} for the current sources)"
    _SOUND.add(key)
    return None
