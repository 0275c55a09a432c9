"""The fixed-step ZOH loop near the bound and the controller's h_stable estimate."""

import pytest

from pmlm_model.analysis.monolithic import ClosedLoop
from pmlm_model.analysis.sampled import run_sampled
from pmlm_model.analysis.stability import largest_stable_step, peak_window_loop
from pmlm_model.core import ControllerParams, PlantParams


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


def test_sampled_loop_refuses_the_step_in_which_the_mass_turns_non_positive():
    """m(t) = 1.4 + 5 sin(10 t) reaches zero at 0.3425 s: the plant step over
    [0.342, 0.343] s is refused whole (core.plant_step checks the mass first), as the
    plant FMU refuses that doStep, and the run says when."""
    loop = ClosedLoop(plant=PlantParams(dm_amp=5.0, dm_freq=10.0),
                      controller=ControllerParams(constrained=False))
    run = run_sampled(loop, 1.0, 1e-3)
    assert not run.ok and "not positive" in run.error
    assert run.t_end == pytest.approx(0.342)
