"""The two kinds of FMUs the master runs, chosen by ``--fmus`` or ``[experiment] fmus``:
``python`` (builder.py: the models in Python inside pythonfmu's frame, the default) and
``native`` (compiled.py: the same models compiled to C, no Python inside). Both give the
same numbers, bit for bit (docs/fmus.md)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

#: The kinds, the default first.
FMU_KINDS = ("python", "native")
DEFAULT_KIND = FMU_KINDS[0]


def ensure_kind(kind: str = DEFAULT_KIND, dest: str | Path | None = None, fmi: str = "2.0",
                interface: str = "cs") -> dict[str, Path]:
    """The four FMUs of ``kind`` and of the variant ``fmi`` ("2.0", "3.0") / ``interface``
    ("cs", "me") in ``dest`` (default: the user cache), built where missing or stale:
    ``builder.ensure_fmus`` or ``compiled.ensure_native_fmus`` (their errors propagate).
    ValueError for another kind."""
    if kind == "python":
        from .builder import ensure_fmus

        return ensure_fmus(dest, fmi=fmi, interface=interface)
    if kind == "native":
        from .compiled import ensure_native_fmus

        return ensure_native_fmus(dest, fmi=fmi, interface=interface)
    raise ValueError(f"unknown kind of FMUs {kind!r}; known: {', '.join(FMU_KINDS)}")


def kind_of(paths: Mapping[str, str | Path]) -> str:
    """What ``paths`` are: "native" if every FMU is a compiled one of this project, else
    "python" if none is, else "mixed" (a --fmu-dir may hold both)."""
    from .builder import is_compiled

    compiled = {is_compiled(Path(p)) for p in paths.values()}
    return "mixed" if len(compiled) > 1 else "native" if compiled == {True} else "python"
