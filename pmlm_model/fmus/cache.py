"""The per-user FMU cache: the FMUs built once per source digest, shared by every run.

``build.ensure_fmus()`` without a folder uses ``cache_dir(build.source_stamp())``:

    <cache root>/fmus/<first 16 hex digits of the source digest>/<Name>.fmu

and ``compiled.ensure_native_fmus()`` the ``native/`` subfolder there (the compiled FMUs,
checked and recorded the same way).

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

An FMU runs code with the rights of whoever loads it, so the cache trusts only what
no other user can change (POSIX; on Windows these checks are off):

- every cache folder (the root and everything below it) is created with mode 0700
  and used only while it is owned by the current user and not writable by group or
  others; every folder above the root must be owned by the current user or root and
  not writable by others unless it has the sticky bit (``/tmp``), as ssh checks
  ``~/.ssh``. Else ``trusted_dir`` refuses with UntrustedFolderError (one line naming
  the folder and what to do; the CLI exits 2). Nothing is used from such a folder.
- the SHA-256 of each FMU built into the cache is recorded at build under
  ``<cache root>/sha256/`` (``record``); an FMU is reused only while it is a regular
  file of the current user, not writable by others, with the recorded digest
  (``verified``). Else it is rebuilt, with one line on stderr naming why.

Folders given by the user (``--fmu-dir``, ``--dest``) are the user's choice and are
not checked.
"""

from __future__ import annotations

import hashlib
import os
import re
import stat
import zipfile
import zlib
from pathlib import Path

__all__ = ["CacheWriteError", "UntrustedFolderError", "cache_dir", "cache_root",
           "private_problem", "private_tmpdir", "problem", "record", "trusted_dir", "verified"]

APP_NAME = "pmlm-model"
#: Hex digits of the source digest that name a cache folder.
DIGEST_DIGITS = 16
#: The folder under the cache root that holds the SHA-256 of each FMU built there.
DIGESTS = "sha256"

_GUID_RE = re.compile(rb'\sguid="([^"]*)"')
#: Files found whole with the expected GUID: (path, size, mtime, inode, GUID); a file
#: that has not changed since is not read again in this process.
_SOUND: set[tuple] = set()
#: Files whose SHA-256 matched the record: (path, size, mtime, ctime, inode, device).
_VERIFIED: set[tuple] = set()


class UntrustedFolderError(Exception):
    """A folder that another user owns or could write to (or replace): never used."""


class CacheWriteError(OSError):
    """A cache folder could not be created: the message names it and what to do."""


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


# -- whose folders and files -------------------------------------------------------


def _checked() -> bool:
    """Owners and modes mean something here (POSIX)."""
    return hasattr(os, "getuid")


def _who(uid: int) -> str:
    try:
        import pwd

        return f"{pwd.getpwuid(uid).pw_name} (uid {uid})"
    except (ImportError, KeyError):
        return f"uid {uid}"


def _weak(st: os.stat_result, strict: bool) -> str | None:
    """Why a folder with this lstat another user could change, or None. ``strict``: it
    must be the current user's and writable by nobody else; else (a folder above the
    cache) root's will do, and so will a sticky folder writable by others (``/tmp``)."""
    me = os.getuid()
    if stat.S_ISLNK(st.st_mode):
        return None if st.st_uid in (me, 0) else f"a symlink owned by {_who(st.st_uid)}"
    if not stat.S_ISDIR(st.st_mode):
        return "not a folder"
    if st.st_uid != me and (strict or st.st_uid != 0):
        return f"owned by {_who(st.st_uid)}, not by you"
    if st.st_mode & 0o022 and (strict or not st.st_mode & stat.S_ISVTX):
        who = "group and others" if st.st_mode & 0o022 == 0o022 else (
            "its group" if st.st_mode & 0o020 else "others")
        return f"writable by {who} (mode {stat.S_IMODE(st.st_mode):04o})"
    return None


def private_problem(folder: str | Path, private_from: str | Path | None = None) -> str | None:
    """Why another user could change what is in ``folder`` (an existing folder), or None.

    ``folder`` and every folder from ``private_from`` down to it must be the current
    user's and not group/other-writable; every other folder on the way (all of them
    without ``private_from``) must be the user's or root's and not writable by others
    unless sticky. Symlinks on the way must be the user's or root's; the folders they
    lead to are checked the same way.
    """
    if not _checked():
        return None
    for resolve in (os.path.abspath, os.path.realpath):
        p = Path(resolve(folder))
        base = Path(resolve(private_from)) if private_from is not None else None
        for part in (*reversed(p.parents), p):
            try:
                st = os.lstat(part)
            except OSError as exc:
                return f"{part} cannot be checked ({exc.strerror or exc})"
            why = _weak(st, base is not None and part.is_relative_to(base))
            if why is not None:
                return f"{part} is {why}"
    return None


def private_tmpdir() -> str:
    """The temporary folder (TMPDIR), if no other user can change what is in it (every
    folder on the way the user's or root's, not writable by others unless sticky): the
    FMUs' code is run from folders made there (the build imports the slave modules,
    runs load the unpacked FMUs). Else UntrustedFolderError naming it."""
    import tempfile

    tmp = tempfile.gettempdir()
    why = private_problem(tmp)
    if why is not None:
        raise UntrustedFolderError(
            f"the temporary folder {tmp} is not used: {why}, so another user could change "
            "the FMU code run from there (set TMPDIR to a folder of your own)")
    return tmp


def _cache_relative(path: Path) -> Path | None:
    """``path`` relative to the cache root, or None if it is not in the cache."""
    p, root = Path(os.path.abspath(path)), Path(os.path.abspath(cache_root()))
    return p.relative_to(root) if p.is_relative_to(root) else None


def trusted_dir(folder: str | Path) -> Path:
    """``folder``, made (mode 0700) and checked if it is in the cache (see the module's
    docstring); a folder outside the cache is returned as it is.

    Raises UntrustedFolderError if another user could change what is in it, and
    CacheWriteError if it cannot be created."""
    folder = Path(folder)
    if _cache_relative(folder) is None or not _checked():
        return folder
    root = Path(os.path.abspath(cache_root()))
    parts = (*reversed(Path(os.path.abspath(folder)).parents), Path(os.path.abspath(folder)))
    _refuse_untrusted(folder, next(p for p in reversed(parts) if os.path.isdir(p)), root)
    for part in parts:  # nothing is made in a folder others could write
        if os.path.isdir(part):
            continue
        try:
            os.mkdir(part, 0o700)
        except OSError as exc:
            if not os.path.isdir(part):  # (else made meanwhile by another process)
                why = "a file is in the way" if os.path.lexists(part) else exc.strerror or exc
                raise CacheWriteError(f"cannot create the FMU cache folder {part}: {why} (set "
                                      "PMLM_CACHE_DIR to a writable folder of your own, or use "
                                      "--fmu-dir)") from exc
    _refuse_untrusted(folder, folder, root)
    return folder


def _refuse_untrusted(folder: Path, existing: Path, root: Path) -> None:
    """UntrustedFolderError for the cache ``folder`` if another user could change what is
    in ``existing`` (``folder`` or the deepest of its parents that exists)."""
    why = private_problem(existing, root)
    if why is not None:
        raise UntrustedFolderError(
            f"the FMU cache {folder} is not used: {why}, so another user could change the "
            "FMUs run from it (set PMLM_CACHE_DIR to a folder only you can write, or "
            "chmod go-w a folder of yours)")


def _digest_file(path: Path) -> Path | None:
    rel = _cache_relative(path)
    return None if rel is None else cache_root() / DIGESTS / rel


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def record(path: str | Path, data: bytes) -> None:
    """Record the SHA-256 of ``data``, the FMU about to be moved to ``path`` (in the
    cache; elsewhere nothing is recorded), in a folder only the current user can write.
    Called before the move, so that no reader sees the new file without its record."""
    path = Path(path)
    rec = _digest_file(path)
    if rec is None or not _checked():
        return
    trusted_dir(rec.parent)
    tmp = rec.with_name(f".{rec.name}.{os.getpid()}.tmp")
    tmp.unlink(missing_ok=True)
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o600)
    try:
        with os.fdopen(fd, "w", encoding="ascii") as fh:
            fh.write(hashlib.sha256(data).hexdigest() + "\n")
        os.replace(tmp, rec)
    finally:
        tmp.unlink(missing_ok=True)


def _own_file(path: Path) -> tuple[os.stat_result | None, str | None]:
    """(lstat, None) if ``path`` is a regular file of the current user that nobody else
    can write, else (lstat or None, why not)."""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return None, "missing"
    if not stat.S_ISREG(st.st_mode):
        return st, "not a regular file (a symlink?)"
    if st.st_uid != os.getuid():
        return st, f"owned by {_who(st.st_uid)}, not by you"
    if st.st_mode & 0o022:
        return st, f"writable by others (mode {stat.S_IMODE(st.st_mode):04o})"
    return st, None


def verified(path: str | Path) -> str | None:
    """Why the FMU ``path`` in the cache is not the file this user built there (not the
    user's, writable by others, no digest recorded, another SHA-256 than recorded), or
    None if it is (or if ``path`` is not in the cache: nothing is recorded there)."""
    path = Path(path)
    rec = _digest_file(path)
    if rec is None or not _checked():
        return None
    st, why = _own_file(path)
    if why is not None:
        return why
    key = (os.path.abspath(path), st.st_size, st.st_mtime_ns, st.st_ctime_ns, st.st_ino,
           st.st_dev)
    if key in _VERIFIED:
        return None
    _, rec_why = _own_file(rec)
    if rec_why is not None:
        return f"no SHA-256 recorded at build ({rec} {rec_why})"
    want = rec.read_text(encoding="ascii", errors="replace").strip()
    got = _sha256(path)
    if got != want:
        return (f"modified since it was built (SHA-256 {got[:16]}..., recorded "
                f"{want[:16]}... in {rec})")
    _VERIFIED.add(key)
    return None


def problem(path: Path, guid: str) -> str | None:
    """Why ``path`` is not the FMU with this GUID ("missing", a corrupt zip, another
    GUID; in the cache also ``verified``'s reasons), or None if it is (once per process
    while the file does not change). Every member's CRC is checked, except in a file
    of the cache with the SHA-256 recorded at build: its bytes are those built."""
    try:
        st = path.stat()
    except OSError:
        return "missing"
    if not path.is_file():
        return "missing"
    key = (str(path.resolve()), st.st_size, st.st_mtime_ns, st.st_ino, guid)
    if key in _SOUND:
        return verified(path)
    built = _checked() and _digest_file(path) is not None and verified(path) is None
    try:
        with zipfile.ZipFile(path) as zf:
            bad = None if built else zf.testzip()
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
    return verified(path)
