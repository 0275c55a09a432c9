"""The FMI standard's own C headers, as fmpy ships them (``fmpy/c-code``): the types and
the prototypes that every C entry point of the project (the compiled FMUs' csrc/, the
Python FMUs' native/src/) is compiled against, so that a definition that does not match
the standard fails to compile. The compiled FMUs carry them in sources/."""

from __future__ import annotations

from pathlib import Path

#: FMI version -> the header an entry-point file includes, and the two it includes.
HEADERS = {
    "2.0": ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
    "3.0": ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h"),
}


def header_dir() -> Path:
    """fmpy's folder of the FMI headers."""
    import fmpy

    return Path(fmpy.__file__).resolve().parent / "c-code"


def headers(fmi: str) -> list[Path]:
    """The headers of FMI version ``fmi`` ("2.0", "3.0")."""
    return [header_dir() / name for name in HEADERS[fmi]]
