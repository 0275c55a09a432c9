"""The fixed-step ZOH loop near the bound and the controller's h_stable estimate."""

import pytest

from pmlm_model.analysis.sampled import run_sampled
from pmlm_model.analysis.stability import largest_stable_step, peak_window_loop
from pmlm_model.core import ControllerParams


def test_h_stable_is_a_safe_and_tight_estimate_of_the_bisected_limit():
    r = largest_stable_step(0.005, rel=0.2)
    assert r.h_stable_at_peak <= r.h_max <= 3.0 * r.h_stable_at_peak


def test_fixed_step_loop_blows_up_above_h_stable_and_holds_below():
    cp = ControllerParams()
    loop, t0, t1 = peak_window_loop(0.099, cp, before=0.3, after=0.2)  # peak 2 mm below
    bad = run_sampled(loop, t1, 2e-4, t0)
    assert not bad.ok and bad.min_h_stable < 2e-4
    good = run_sampled(loop, t1, 2e-5, t0)
    assert good.ok and good.y_peak < cp.y_max
    assert good.maxe < 1e-4


def test_voltage_limit_keeps_a_1_khz_loop_inside_the_bounds():
    cp = ControllerParams(v_max=48.0)
    loop, t0, t1 = peak_window_loop(0.1, cp)
    run = run_sampled(loop, t1, 1e-3, t0)
    assert run.ok and run.v_peak == pytest.approx(48.0)
