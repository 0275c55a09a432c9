"""Test helper: the cross-check tree, exported once per test session and FMU set."""

from __future__ import annotations

from pathlib import Path

_TREES: dict[str, tuple[Path, list[Path]]] = {}


def exported_tree(tmp_path_factory, fmus: dict) -> tuple[Path, list[Path]]:
    """(root, model directories) of ``export_crosscheck`` run on the session's FMUs."""
    from pmlm_model.verification.crosscheck import export_crosscheck

    key = str(fmus["PMLMPlant"])
    if key not in _TREES:
        root = tmp_path_factory.mktemp("crosscheck")
        _TREES[key] = (root, export_crosscheck(root, fmus))
    return _TREES[key]
