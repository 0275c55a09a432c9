"""The FMUs' native binaries: the FMI 2.0 (``src/pmlm_fmi2.c``) and FMI 3.0 (``src/pmlm_fmi3.c``)
entry points over one Python host (``src/pmlm_host.c``) and adapter (``adapter.py``),
built by ``build_wrapper``.

``wrapper_binaries(runtime_version, fmi)`` lists the shipped binaries of one standard
that replace the FMI library's prebuilt wrapper in an FMU: those recorded in
``wrapper.json`` for that library version (FMI 2.0: pythonfmu, whose Fmi2Slave protocol
they speak; FMI 3.0: pythonfmu3, the manifest's ``fmi3`` entry) whose file is present
and has the recorded SHA-256. Each entry is ``(file, platform folder, suffix)``, as
``pmlm_model.fmus.builder`` lists the library's. Only linux64 / x86_64-linux is shipped;
Windows keeps the library's DLL.

``is_native_binary(path)`` tells whether a file is one of the shipped FMI 2.0 binaries
(its SHA-256 is one the manifest records): a master may then rely on what that
binary does beyond what every FMU must (its fmi2GetFMUstate updates a state passed
back in, FMI 2.0 section 2.1.8).

``python_hint()`` is the text of ``resources/pmlm_python.txt``: the interpreter that
built the FMU and its shared libpython, which the binary tries (third, after an
interpreter already in the process and PMLM_LIBPYTHON / PMLM_PYTHON) when the host
process has no Python.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import sysconfig
from functools import lru_cache
from pathlib import Path

__all__ = ["HINT_FILE", "MANIFEST", "is_native_binary", "libpython", "python_hint",
           "wrapper_binaries"]

_HERE = Path(__file__).resolve().parent
MANIFEST = _HERE / "wrapper.json"
#: the resources/ file the binary reads to find the interpreter the FMU was built with
HINT_FILE = "pmlm_python.txt"


#: Per standard: the manifest entry of its binary (None: the top level) and the FMI
#: library whose version it records.
_STANDARDS = {"2.0": (None, "pythonfmu"), "3.0": ("fmi3", "pythonfmu3")}


def wrapper_binaries(runtime_version: str, fmi: str = "2.0") -> list[tuple[Path, str, str]]:
    """The shipped binaries of FMI ``fmi`` valid for this version of its FMI library
    (pythonfmu, pythonfmu3; may be empty)."""
    key, library = _STANDARDS[fmi]
    try:
        info = json.loads(MANIFEST.read_text(encoding="utf-8"))
        info = info if key is None else info.get(key) or {}
    except (OSError, ValueError, AttributeError):
        return []
    if info.get(library) != runtime_version:
        return []
    return _present(info)


def _present(info: dict) -> list[tuple[Path, str, str]]:
    out = []
    for rel, entry in sorted(info.get("binaries", {}).items()):
        f = _HERE / "binaries" / rel
        if f.is_file() and hashlib.sha256(f.read_bytes()).hexdigest() == entry.get("sha256"):
            out.append((f, Path(rel).parent.as_posix(), f.suffix))
    return out


def is_native_binary(path: Path | str) -> bool:
    """True if ``path`` is byte for byte one of the FMI 2.0 binaries the manifest records
    (of any pythonfmu version; False for pythonfmu's own binaries, other FMUs' and files
    that cannot be read)."""
    try:
        st = os.stat(path)
    except OSError:
        return False
    return _sha256(str(path), st.st_size, st.st_mtime_ns, st.st_ino) in _native_digests()


@lru_cache(maxsize=64)
def _sha256(path: str, size: int, mtime_ns: int, inode: int) -> str | None:
    """The SHA-256 of a file as it is (size, modification time, inode), once per process."""
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return None


@lru_cache(maxsize=1)
def _native_digests() -> frozenset[str]:
    try:
        info = json.loads(MANIFEST.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return frozenset()
    return frozenset(e.get("sha256") for e in info.get("binaries", {}).values()
                     if isinstance(e, dict) and e.get("sha256"))


def libpython() -> Path | None:
    """The shared libpython of this interpreter, or None (a static build)."""
    var = sysconfig.get_config_var
    libdir = var("LIBDIR") or ""
    for d in (libdir, os.path.join(libdir, var("MULTIARCH") or "")):
        for name in (var("INSTSONAME"), var("LDLIBRARY")):
            if name and ".so" in name and Path(d, name).is_file():
                return Path(d, name)
    return None


def python_hint() -> bytes:
    """``executable=``, ``libpython=`` and ``home=`` lines for this interpreter.

    A virtual environment's base interpreter is named (the binary loads its libpython
    and needs no package of the venv), so every venv of one Python writes the same
    file and the FMU bytes do not depend on which venv built them."""
    lib = libpython()
    lines = [
        f"executable={getattr(sys, '_base_executable', None) or sys.executable}",
        f"libpython={lib or ''}",
        f"home={sys.base_prefix}",
        f"version={sys.version_info[0]}.{sys.version_info[1]}",
    ]
    return ("\n".join(lines) + "\n").encode("utf-8", "surrogateescape")
