"""The patched pythonfmu wrapper binary shipped with the package (see ``build_wrapper``).

``wrapper_binaries(pythonfmu_version)`` lists the shipped binaries that may replace
pythonfmu's prebuilt ones in an FMU: those recorded in ``wrapper.json`` for that
pythonfmu version whose file is present and has the recorded SHA-256. Each entry
is ``(file, platform folder, suffix)``, as ``pmlm_model.fmus.builder`` lists pythonfmu's.
Only linux64 is built here; win64 keeps pythonfmu's DLL.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

__all__ = ["MANIFEST", "wrapper_binaries"]

_HERE = Path(__file__).resolve().parent
MANIFEST = _HERE / "wrapper.json"


def wrapper_binaries(pythonfmu_version: str) -> list[tuple[Path, str, str]]:
    """The shipped wrapper binaries valid for this pythonfmu version (may be empty)."""
    try:
        info = json.loads(MANIFEST.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return []
    if info.get("pythonfmu") != pythonfmu_version:
        return []
    out = []
    for rel, entry in sorted(info.get("binaries", {}).items()):
        f = _HERE / "binaries" / rel
        if f.is_file() and hashlib.sha256(f.read_bytes()).hexdigest() == entry.get("sha256"):
            out.append((f, Path(rel).parent.as_posix(), f.suffix))
    return out
