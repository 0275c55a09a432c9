"""Shared fixtures. ``fmus``: the four FMUs, built once per test session into a tmp folder."""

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
