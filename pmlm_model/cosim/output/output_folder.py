"""Output folders that are whole or absent, and never hold a user's file.

Every result or export folder pmlm writes (``pmlm run``/``check``/``reference``/
``compare``, each model folder of ``pmlm crosscheck``, ``pmlm sweep``, ``pmlm campaign``,
each case of ``pmlm report --work``) goes through ``OutputFolder``:

- **lock**: ``claim()`` takes an exclusive ``flock`` on ``.<name>.pmlm-lock`` beside the
  folder (created once, never removed: removing a lock file races) before anything runs;
  a second process claiming the same folder fails at once (``OutputInUseError``).
- **ownership**: a folder is pmlm's own when it holds the marker ``.pmlm-output`` (first
  line ``MARKER_FORMAT``, then one line per file pmlm wrote there) and nothing else but
  those files, as regular files (no symlink); a folder of an older pmlm version (no marker,
  a summary.json of ours listing every file) counts too, and so does an empty folder. Any
  other folder, file or symlink at the output path is a ``ForeignOutputError`` naming
  the first foreign entry, unless ``force``: then that path is replaced as a whole (moved
  aside, then removed without following any symlink in it).
- **atomic replace**: ``write()`` gives a fresh temporary folder ``.<name>.pmlm-new-*``
  beside the target; on success the marker is written, every file fsynced, and the target
  is exchanged with it in one ``renameat2(RENAME_EXCHANGE)`` (Linux; elsewhere two renames,
  the old folder kept as ``.<name>.pmlm-old-*`` until the new one is in place, and put
  back by the next claim if a kill fell in between). An error while writing (a full
  disk) removes the temporary folder and raises ``OutputWriteError`` naming the path; the
  previous result is untouched. Leftovers of a killed writer are removed by the next
  claim of the same folder (under its lock).
- **live** (``live()``): output that must survive a kill as it is made (a campaign's
  samples.csv, appended per finished sample; ``--resume`` continues it) is written in
  place instead, into a folder claimed as above: the marker is written first, listing
  every file the writer may create, so the folder is pmlm's own at any moment; a new
  campaign first removes the previous pmlm content (it is pmlm's), ``keep`` (a resume)
  keeps it. The temporary files of a killed writer (``.NAME.PID.tmp`` of a listed NAME)
  are removed by the next ``live()``.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import json
import os
import re
import shutil
import sys
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path

from ..errors import OptionError
from ..scenario.value_checks import MAX_FILE_NAME

__all__ = ["MARKER", "MARKER_FORMAT", "ForeignOutputError", "OutputFolder", "OutputInUseError",
           "OutputWriteError", "file_name", "foreign_entry", "length_problem", "replace_file",
           "shorten", "system_limits"]

#: The marker file of an output folder and the first line it holds.
MARKER = ".pmlm-output"
MARKER_FORMAT = "pmlm-model output folder, format 1"


#: Names Windows takes for devices in any folder (``CON``, ``nul.txt``...).
_DEVICE = re.compile(r"(CON|PRN|AUX|NUL|COM[0-9]|LPT[0-9])(\..*)?\Z", re.IGNORECASE)


def file_name(name: str) -> str:
    """A name (a scenario's) as the one path component pmlm writes it under, in every
    command: letters, digits and ``._+-`` (any other run of characters becomes ``_``),
    no leading or trailing ``.``/``_``, at most MAX_FILE_NAME characters; never empty,
    a separator, ``..`` or a Windows device name (``CON`` becomes ``_CON``). The guard
    where a folder and a name are joined: the name stays inside that folder even if it
    did not come through the load checks (validate.plain_name refuses a name that is a
    path)."""
    safe = re.sub(r"[^A-Za-z0-9._+-]+", "_", name)[:MAX_FILE_NAME].strip("._")
    return f"_{safe[:MAX_FILE_NAME - 1]}" if _DEVICE.match(safe) else safe or "scenario"


def system_limits(path: str | Path) -> tuple[int, int]:
    """(bytes per name, bytes per path) the file system of ``path`` (or of its nearest
    existing folder) allows; 255 and 4096 where the system does not say."""
    p = Path(os.path.abspath(path))
    for folder in (p, *p.parents):
        try:
            return (int(os.pathconf(folder, "PC_NAME_MAX")),
                    int(os.pathconf(folder, "PC_PATH_MAX")))
        except (OSError, ValueError, AttributeError):  # absent, too long, or no pathconf
            continue
    return 255, 4096


def length_problem(path: str | Path, extra_name: int = 0, extra_path: int = 0) -> str | None:
    """Why the system would refuse ``path`` as too long, or None. ``extra_name``: bytes
    pmlm adds to its last name (a temporary sibling ``.<name>.pmlm-new-XXXXXXXX``);
    ``extra_path``: bytes of the deepest file pmlm writes below it."""
    name_max, path_max = system_limits(path)
    full = os.fsencode(os.path.abspath(path))
    *folders, last = Path(os.path.abspath(path)).parts
    for part, extra in [*((f, 0) for f in folders), (last, extra_name)]:
        if len(os.fsencode(part)) + extra > name_max:
            return (f"a name of at most {name_max - extra} bytes, got {shorten(part)} "
                    f"({len(os.fsencode(part))} bytes)")
    if len(full) + extra_path >= path_max:
        return (f"a path of at most {path_max - 1 - extra_path} bytes, got "
                f"{shorten(os.fsdecode(full))} ({len(full)} bytes)")
    return None


def shorten(text: str, keep: int = 60) -> str:
    """``text`` with its middle elided when it is longer than ``2 keep`` characters."""
    return text if len(text) <= 2 * keep else f"{text[:keep]}...{text[-keep:]}"


#: What OutputFolder adds to the name of its folder (``.<name>.pmlm-new-XXXXXXXX``) and
#: the longest path it writes below it (``cosimulation/timeseries.csv``, a cross-check
#: model's ``<name>_ref.csv``...), in bytes.
TEMP_NAME_EXTRA, DEEPEST_FILE = 19, 128


class ForeignOutputError(OptionError):
    """The output path holds something pmlm did not write (exit 2, nothing ran)."""

    def __init__(self, option: str, target: Path, what: str) -> None:
        self.source, self.key, self.expected = "command line", option, "a pmlm output folder"
        ValueError.__init__(self, f"{option} {target}: {what}; nothing was changed (choose "
                                  f"another folder, or --force to replace {target} as a "
                                  "whole)")


class OutputInUseError(OptionError):
    """Another process holds the output folder's lock (exit 2, nothing ran)."""

    def __init__(self, option: str, target: Path, lock: Path, holder: str) -> None:
        self.source, self.key, self.expected = "command line", option, "a folder not in use"
        ValueError.__init__(self, f"{option} {target}: being written by another pmlm process "
                                  f"({holder}holds {lock}); nothing ran, try again when it "
                                  "has finished")


class OutputWriteError(RuntimeError):
    """Writing the new result failed (a full disk...); the previous result is untouched."""


def _read_marker(path: Path) -> set[str] | None:
    """The files listed by the marker ``path``, or None if it is not a marker of ours."""
    try:
        if path.is_symlink() or not path.is_file() or path.stat().st_size > 1 << 20:
            return None
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError):
        return None
    if not lines or lines[0] != MARKER_FORMAT:
        return None
    return {ln for ln in lines[1:] if ln}


def _legacy_files(folder: Path) -> set[str] | None:
    """The files of a result folder written before markers existed: its summary.json of
    ours ("versions" with pmlm_model, "files") lists them."""
    p = folder / "summary.json"
    try:
        if p.is_symlink() or not p.is_file() or p.stat().st_size > 1 << 24:
            return None
        data = json.loads(p.read_text(encoding="utf-8"))
        files = data["files"]
        if "pmlm_model" not in data["versions"] or not isinstance(files, dict):
            return None
        return {str(v) for v in files.values()} | {"summary.json"}
    except (OSError, ValueError, KeyError, TypeError):
        return None


def foreign_entry(target: Path) -> str | None:
    """Why ``target`` is not replaceable pmlm output (names the first foreign entry), or
    None if it is absent, an empty folder or a folder pmlm wrote."""
    if target.is_symlink():
        return "it is a symbolic link, not a pmlm output folder"
    if not target.exists():
        return None
    if not target.is_dir():
        return "it is a file, not a pmlm output folder"
    listed = _read_marker(target / MARKER)
    if listed is None:
        if (target / MARKER).exists() or (target / MARKER).is_symlink():
            return f"{target / MARKER} is not a marker of this pmlm version"
        listed = _legacy_files(target)
    if listed is None:
        first = next(iter(sorted(os.listdir(target))), None)
        return None if first is None else (f"{target / first} is not pmlm output (the folder "
                                           f"has no {MARKER} marker)")
    listed = listed | {MARKER}
    for root, dirs, files in os.walk(target):  # never follows symlinks
        for name in sorted(dirs + files):
            p = Path(root) / name
            rel = p.relative_to(target).as_posix()
            if p.is_symlink():
                return f"{p} is a symbolic link (never written through)"
            if name in files and rel not in listed and _stale_of(rel) not in listed:
                return f"{p} was not written by pmlm"
            if name in files and not p.is_file():
                return f"{p} is not a regular file (pmlm writes only regular files)"
            if name in dirs and not any(f.startswith(rel + "/") for f in listed):
                return f"{p} was not written by pmlm"
    return None


_STALE = re.compile(r"(?P<dir>(?:.*/)?)\.(?P<name>[^/]+)\.\d+\.tmp\Z")


def _stale_of(rel: str) -> str | None:
    """The listed file a writer's temporary ``DIR/.NAME.PID.tmp`` was for (``DIR/NAME``;
    a kill between its write and its rename leaves it), else None."""
    m = _STALE.match(rel)
    return f"{m.group('dir')}{m.group('name')}" if m else None


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths in one step (Linux renameat2 RENAME_EXCHANGE); False if unsupported."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    if fn(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def _remove(path: Path) -> None:
    """Remove a file, a symlink (not its target) or a folder tree (symlinks not followed)."""
    if path.is_symlink() or not path.is_dir():
        path.unlink(missing_ok=True)
    else:
        shutil.rmtree(path, ignore_errors=True)


def _fsync(path: Path, directory: bool = False) -> None:
    flags = os.O_RDONLY | (getattr(os, "O_DIRECTORY", 0) if directory else 0)
    try:
        fd = os.open(path, flags)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError as exc:  # a folder fsync is not supported everywhere
        if not directory:
            raise exc
    finally:
        os.close(fd)


def _write_marker(folder: Path, files: list[str]) -> None:
    _write_marker_file(folder / MARKER, files)


def _write_marker_file(path: Path, files: list[str]) -> None:
    path.write_text("\n".join([MARKER_FORMAT, *files]) + "\n", encoding="utf-8")


class OutputFolder:
    """One output folder: claimed (locked, checked) before the run, replaced whole after.

    ``option`` names the command-line option in messages; ``force`` allows replacing a
    path that is not pmlm output (as a whole; the lock still holds).
    """

    def __init__(self, target: str | Path, option: str = "--out", force: bool = False) -> None:
        self.target = Path(os.path.abspath(target))  # "." and "a/.." have a name and parent
        self.option, self.force = option, force
        self.lock_path = self.target.parent / f".{self.target.name}.pmlm-lock"
        self._fd: int | None = None

    # -- claim ---------------------------------------------------------------------

    def claim(self) -> OutputFolder:
        """Lock the folder and check it can be replaced (ForeignOutputError,
        OutputInUseError, or an OptionError for a folder that cannot be written);
        idempotent."""
        if self._fd is not None:
            return self
        t = self.target
        if t.parent == t:
            raise OptionError(self.option, "a folder below the root", str(t))
        too_long = length_problem(t, TEMP_NAME_EXTRA, DEEPEST_FILE)
        if too_long is not None:
            raise OptionError(self.option, f"{too_long}; nothing ran")
        for p in (t.parent, *t.parent.parents):
            if p.exists() or p.is_symlink():
                if not p.is_dir():
                    raise OptionError(self.option, "a writable folder",
                                        f"{p} is a file, not a folder")
                break
        try:
            t.parent.mkdir(parents=True, exist_ok=True)
            fd = os.open(self.lock_path, os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0)
                         | getattr(os, "O_CLOEXEC", 0), 0o644)
        except OSError as exc:
            why = exc.strerror or str(exc)
            if exc.errno == errno.ELOOP:
                why = "a symbolic link (a lock file is never followed)"
            raise OptionError(self.option, "a writable folder",
                                f"{exc.filename or t.parent}: {why}") from None
        if not _lock(fd):
            try:
                holder = os.read(fd, 64).decode(errors="replace").strip()
            except OSError:
                holder = ""
            os.close(fd)
            raise OutputInUseError(self.option, t, self.lock_path,
                              f"pid {holder} " if holder.isdigit() else "")
        self._fd = fd
        try:
            os.ftruncate(fd, 0)
            os.lseek(fd, 0, os.SEEK_SET)
            os.write(fd, str(os.getpid()).encode())
            self._recover()
            why = foreign_entry(t)
            if why is not None and not self.force:
                raise ForeignOutputError(self.option, t, why)
        except BaseException:
            self.release()
            raise
        return self

    def _leftovers(self, kind: str) -> list[Path]:
        prefix = f".{self.target.name}.pmlm-{kind}-"
        try:
            return sorted(p for p in self.target.parent.iterdir() if p.name.startswith(prefix))
        except OSError:
            return []

    def _recover(self) -> None:
        """Under the lock: put back an old result a kill left aside (two-rename fallback),
        remove the temporary folders of killed writers."""
        old = self._leftovers("old")
        if old and not self.target.exists() and not self.target.is_symlink():
            os.rename(old[-1], self.target)
            old = old[:-1]
        for p in old + self._leftovers("new"):
            _remove(p)

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing drops the flock
            self._fd = None

    def __enter__(self) -> OutputFolder:
        return self.claim()

    def __exit__(self, *exc: object) -> None:
        self.release()

    # -- live: written in place as it is made ---------------------------------------

    def live(self, files: Iterable[str], keep: bool = False) -> Path:
        """Claim the folder for a writer that fills it in place (module docstring);
        ``files``: every path (relative, "/"-separated) it may create. ``keep``: keep
        the previous pmlm content (continue it), else remove it first. Returns the
        folder."""
        self.claim()
        t = self.target
        if not keep and (t.exists() or t.is_symlink()):
            # the previous pmlm content (or a foreign path under --force), moved aside in
            # one rename first: a kill leaves it whole (put back by the next claim) or gone
            old = Path(tempfile.mkdtemp(prefix=f".{t.name}.pmlm-old-", dir=t.parent))
            old.rmdir()
            os.rename(t, old)
            _remove(old)
        elif t.is_symlink() or (t.exists() and not t.is_dir()):
            _remove(t)  # continuing: only a file or symlink (--force) is replaced
        t.mkdir(parents=True, exist_ok=True)
        listed = sorted(set(files) | (_read_marker(t / MARKER) or set()))
        for root, _dirs, names in os.walk(t):
            for n in names:
                p = Path(root) / n
                if _stale_of(p.relative_to(t).as_posix()) in {*listed, MARKER}:
                    _remove(p)  # a killed writer's temporary file
        for rel in listed:
            (t / rel).parent.mkdir(parents=True, exist_ok=True)
        tmp = t / f".{MARKER}.{os.getpid()}.tmp"
        _write_marker_file(tmp, listed)
        _fsync(tmp)
        os.replace(tmp, t / MARKER)
        _fsync(t, directory=True)
        return t

    # -- write -----------------------------------------------------------------------

    @contextlib.contextmanager
    def write(self) -> Iterator[Path]:
        """A fresh temporary folder to write the new result into; when the block ends
        without an error it replaces the target (OutputWriteError if writing fails)."""
        self.claim()
        t = self.target
        try:
            tmp = Path(tempfile.mkdtemp(prefix=f".{t.name}.pmlm-new-", dir=t.parent))
        except OSError as exc:
            raise self._write_error(exc, None) from None
        try:
            yield tmp
            self._commit(tmp)
        except OSError as exc:
            raise self._write_error(exc, tmp) from None
        finally:
            if tmp.exists():
                _remove(tmp)

    def _write_error(self, exc: OSError, tmp: Path | None) -> OutputWriteError:
        where = str(self.target)
        name = exc.filename
        if tmp is not None and isinstance(name, str) and name.startswith(str(tmp)):
            where = str(self.target / Path(name).relative_to(tmp))
        return OutputWriteError(f"cannot write {where}: {exc.strerror or exc}; the previous "
                                f"content of {self.target} is unchanged")

    def _commit(self, tmp: Path) -> None:
        files = []
        for root, _dirs, names in os.walk(tmp):
            for n in names:
                p = Path(root) / n
                files.append(p.relative_to(tmp).as_posix())
                _fsync(p)
        _write_marker(tmp, sorted(files))
        _fsync(tmp / MARKER)
        for root, dirs, _names in os.walk(tmp):
            for d in dirs:
                os.chmod(Path(root) / d, 0o777 & ~_umask())
        os.chmod(tmp, 0o777 & ~_umask())
        _fsync(tmp, directory=True)
        t = self.target
        why = foreign_entry(t)
        if why is not None and not self.force:
            raise OutputWriteError(f"{t} changed during the run ({why}); the new result was "
                                   "not written and nothing was changed")
        if not t.exists() and not t.is_symlink():
            os.rename(tmp, t)
        elif _exchange(tmp, t):
            _remove(tmp)  # now the old content
        else:
            old = Path(tempfile.mkdtemp(prefix=f".{t.name}.pmlm-old-", dir=t.parent))
            old.rmdir()  # a free name beside the target, for the old content
            os.rename(t, old)
            os.rename(tmp, t)
            _remove(old)
        _fsync(t.parent, directory=True)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _lock(fd: int) -> bool:
    """An exclusive, non-blocking lock on ``fd``; False if another process holds it."""
    try:
        import fcntl
    except ImportError:  # Windows
        import msvcrt

        try:
            msvcrt.locking(fd, msvcrt.LK_NBLCK, 1)
        except OSError:
            return False
        return True
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return False
    return True


def replace_file(path: str | Path, data: bytes) -> None:
    """Write ``data`` into a temporary file beside ``path``, fsync it and rename it over
    ``path``: a reader sees the old file or the new one, and a symlink at ``path`` is
    replaced itself, never followed."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".pmlm-tmp",
                               dir=path.parent if str(path.parent) else ".")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
