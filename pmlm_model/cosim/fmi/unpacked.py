"""FMU files unpacked and parsed once per process.

A run needs each FMU's files on disk (its binary is loaded from there) and its
modelDescription. Unpacking and parsing again for every run would cost a run of a
few hundred steps a good part of its time, and load another copy of the same
binary (and of its Python slave module's search path) into the process every time:
a campaign worker of 1,000 samples would hold 4,000 copies. So a file is unpacked
once, into a folder of this process, and reused while the file is the same
(path, size, modification time, inode): a rebuilt or replaced FMU file is unpacked
anew. The folders are removed when the process exits; folders left by a process
that died without exiting (SIGKILL) are removed by the next process that unpacks,
once their owner is gone.

An FMU must not write into its unpacked folder (its resources are read-only): the
same folder serves every instance and run of that file in this process.

The files unpacked there are run, so only this user may be able to change them: the
temporary folder (TMPDIR) and every folder above it must be this user's or root's and
not writable by others unless sticky (``/tmp``; pmlm_model.fmus.cache.private_tmpdir),
else nothing is unpacked (UntrustedFolderError, one line naming the folder; the CLI
exits 2). The process's folder is made by ``mkdtemp`` (mode 0700) and reused only while
it is the same folder (device, inode), this user's, mode 0700; only this user's folders
are swept as orphans.
"""

from __future__ import annotations

import atexit
import os
import shutil
import stat
import tempfile
import threading
from pathlib import Path
from typing import Any

from fmpy import extract, read_model_description

from ...fmus.cache import private_tmpdir


class UnpackError(OSError):
    """An FMU file could not be unpacked (a full, read-only or removed temporary folder):
    the message names the file, the folder and what to do."""


#: The mark of a folder of unpacked FMUs: its owner's process id and PID namespace.
_OWNER = "pmlm-owner"
_PREFIX = "pmlm-fmus-"

#: file key -> (the process that unpacked it, the folder, the files unpacked there)
_dirs: dict[tuple, tuple[int, str, tuple[str, ...]]] = {}
_descriptions: dict[tuple, Any] = {}
_root: str | None = None
#: (device, inode) of _root when it was made
_root_id: tuple[int, int] | None = None
#: Runs in threads of one process (a Dask worker's) unpack one at a time.
_lock = threading.Lock()


def _key(path: Path) -> tuple:
    st = path.stat()
    return (str(path.resolve()), st.st_size, st.st_mtime_ns, st.st_ino, st.st_dev)


def unpacked(path: str | Path) -> str:
    """The folder that holds the files of the FMU ``path``, unpacked once per process."""
    path = Path(path)
    key = _key(path)
    with _lock:
        pid, d, files = _dirs.get(key, (None, "", ()))
        if pid == os.getpid() and _intact():  # (a forked child unpacks its own)
            if files and all(os.path.isfile(f) for f in files):
                return d
            # files removed meanwhile (a cleaner of old temporary files): unpack anew
            shutil.rmtree(d, ignore_errors=True)
        d = ""
        try:
            d = tempfile.mkdtemp(prefix=path.stem + "-", dir=_folder())
            d = str(extract(str(path), d))
        except OSError as exc:
            if d:
                shutil.rmtree(d, ignore_errors=True)  # no half-unpacked folder kept
            where = d or tempfile.gettempdir()
            raise UnpackError(exc.errno, f"cannot unpack {path} into {where}: "
                              f"{exc.strerror or exc} (free space there, or set TMPDIR "
                              "to a writable folder with room)") from exc
        files = tuple(os.path.join(r, n) for r, _, names in os.walk(d) for n in names)
        _dirs[key] = (os.getpid(), d, files)
        return d


def model_description(path: str | Path) -> Any:
    """fmpy's ``read_model_description`` of the FMU ``path``, parsed once per process
    (treat it as read-only: every run of that file shares it)."""
    path = Path(path)
    key = _key(path)
    with _lock:
        md = _descriptions.get(key)
        if md is None:
            md = _descriptions[key] = read_model_description(str(path))
        return md


def _folder() -> str:
    """This process's folder of unpacked FMUs (created, and registered for removal at
    exit, on first use; again if it was removed meanwhile)."""
    global _root, _root_id
    if _intact() and _owner(_root) == _me():
        return _root
    tmp = private_tmpdir()  # else UntrustedFolderError: nothing is unpacked there
    _remove_orphans()
    _root = tempfile.mkdtemp(prefix=f"{_PREFIX}{os.getpid()}-", dir=tmp)
    st = os.lstat(_root)
    _root_id = (st.st_dev, st.st_ino)
    atexit.register(_remove, _root, os.getpid())  # (also if the owner file cannot be written)
    Path(_root, _OWNER).write_text(" ".join(map(str, _me())), encoding="utf-8")
    _dirs.clear()
    return _root


def _mine(st: os.stat_result) -> bool:
    """A folder of this user that nobody else can enter (mode 0700 as mkdtemp makes it;
    where there are no POSIX owners, any folder)."""
    if not hasattr(os, "getuid"):
        return stat.S_ISDIR(st.st_mode)
    return (stat.S_ISDIR(st.st_mode) and stat.S_IMODE(st.st_mode) & 0o077 == 0
            and st.st_uid == os.getuid())


def _intact() -> bool:
    """This process's folder is still the one it made (not removed, not replaced)."""
    if _root is None:
        return False
    try:
        st = os.lstat(_root)
    except OSError:
        return False
    return _mine(st) and (st.st_dev, st.st_ino) == _root_id


def _me() -> tuple[int, str]:
    """This process: (process id, its PID namespace; "" where there is none to read)."""
    try:
        ns = os.readlink("/proc/self/ns/pid")
    except OSError:
        ns = ""
    return os.getpid(), ns


def _owner(folder: str) -> tuple[int, str] | None:
    try:
        pid, _, ns = Path(folder, _OWNER).read_text(encoding="utf-8").partition(" ")
        return int(pid), ns
    except (OSError, ValueError):
        return None


def _remove(folder: str, pid: int) -> None:
    """Remove ``folder`` at exit, in the process that made it only (a forked child
    that exits normally leaves its parent's folder alone)."""
    if os.getpid() == pid:
        shutil.rmtree(folder, ignore_errors=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # it exists (another user's, or not ours to signal)
        return True
    return True


def _remove_orphans() -> None:
    """Remove folders of unpacked FMUs whose owner process no longer runs: only this
    user's folders this module made (the name and the owner file both say so) by a
    process of this PID namespace (a process of another container sharing the temporary
    folder is left alone: its process ids mean nothing here)."""
    me = _me()
    try:
        candidates = [p for p in Path(tempfile.gettempdir()).glob(f"{_PREFIX}*")
                      if _mine(p.lstat())]
    except OSError:
        return
    for p in candidates:
        owner = _owner(str(p))
        if owner is None or owner == me or owner[1] != me[1] or not me[1]:
            continue
        if p.name.startswith(f"{_PREFIX}{owner[0]}-") and not _alive(owner[0]):
            shutil.rmtree(p, ignore_errors=True)
