"""Shared fixtures, each built once per test session into a tmp folder: ``fmus``, the four
FMUs; ``native_fmus``, their compiled twins (no Python inside; skipped without a C
compiler)."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def fmus(tmp_path_factory) -> dict:
    """name -> Path of each built FMU.

    Names: PMLMPlant, RobustBoundedController, Trajectory, Disturbance.
    """
    from pmlm_model.fmus.builder import FMU_NAMES, build_fmus

    dest = tmp_path_factory.mktemp("fmus")
    return dict(zip(FMU_NAMES, build_fmus(dest=dest)))


@pytest.fixture(scope="session")
def native_fmus(tmp_path_factory) -> dict:
    """name -> Path of each compiled FMU (pmlm_model.fmus.compiled), as ``fmus``."""
    from pmlm_model.fmus import compiled

    if compiled.compiler() is None:
        pytest.skip("no C compiler")
    dest = tmp_path_factory.mktemp("native_fmus")
    return {p.stem: p for p in compiled.build_native_fmus(dest=dest)}
