"""The master's coupling error: Gauss-Seidel and Jacobi converge to the monolithic
reference at first order as the communication step shrinks (a stable case)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pmlm_model.cosim.engine.plan import gauss_seidel_order
from pmlm_model.cosim.engine.system import System
from pmlm_model.cosim.run.master import run_scenario
from pmlm_model.cosim.run.reference_run import run_reference
from pmlm_model.cosim.scenario.scenario_file import load_scenario

CASE = Path(__file__).parent / "data" / "convergence.toml"


@pytest.fixture(scope="module")
def reference():
    return run_reference(load_scenario(CASE))


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_coupling_error_is_first_order(fmus, reference, algorithm) -> None:
    sc = load_scenario(CASE)
    y_ref = reference.columns["plant.y"]
    errors = []
    for h in (4e-4, 2e-4, 1e-4):
        r = run_scenario(sc.with_overrides(step=h, algorithm=algorithm), fmus, progress=False)
        assert r.passed, r.error
        np.testing.assert_allclose(r.time, reference.time, atol=1e-12)
        errors.append(float(np.max(np.abs(r.columns["plant.y"] - y_ref))))
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    # first order: the error halves with the step (pre-asymptotic between 1.4 and 4)
    assert all(1.4 < q < 4.0 for q in ratios), (errors, ratios)
    assert errors[-1] < 1e-5


def test_gauss_seidel_order_follows_the_connections(fmus) -> None:
    sc = load_scenario(CASE.parent.parent.parent / "scenarios" / "paper_exp_sine_constrained.toml")
    system = System(sc, fmus)
    try:
        order = gauss_seidel_order(sc, system.instances)
    finally:
        system.close()
    # the controller's v depends directly on y and y_ref: their sources come first
    assert order.index("controller") > order.index("plant")
    assert order.index("controller") > order.index("trajectory")


def test_runs_are_deterministic(fmus) -> None:
    sc = load_scenario(CASE).with_overrides(stop=0.05)
    a = run_scenario(sc, fmus, progress=False)
    b = run_scenario(sc, fmus, progress=False)
    for k in a.columns:
        np.testing.assert_array_equal(a.columns[k], b.columns[k])
