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


def _native(tmp_path_factory, interface: str) -> dict:
    from pmlm_model.fmus import compiled

    if compiled.compiler() is None:
        pytest.skip("no C compiler")
    dest = tmp_path_factory.mktemp(f"native_fmus_{interface}")
    return {p.stem: p for p in compiled.build_native_fmus(dest=dest, interface=interface)}


@pytest.fixture(scope="session")
def native_fmus(tmp_path_factory) -> dict:
    """name -> Path of each compiled FMU (pmlm_model.fmus.compiled), as ``fmus``."""
    return _native(tmp_path_factory, "cs")


@pytest.fixture(scope="session")
def native_me_fmus(tmp_path_factory) -> dict:
    """name -> Path of each compiled FMI 2.0 Model Exchange FMU."""
    return _native(tmp_path_factory, "me")
