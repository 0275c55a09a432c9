"""RODAS3 plant integrator, eq (1)-(6): accuracy against scipy, order, stiffness, errors."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

import pmlm_model.core.integrator as integrator_module
from pmlm_model.core import (
    RK4,
    RODAS3,
    IntegrationError,
    MassError,
    ParameterError,
    PlantParams,
    PlantState,
    acceleration,
    acceleration_partials,
    check_mass,
    integrate,
    integrate_adaptive,
    plant_step,
    rodas3_step,
    stable_substep,
)

P = PlantParams()
DT = 1e-3  # communication step of the scipy comparison
T_END = 0.25


def volts(t: float) -> float:
    """Zero-crossing voltage: 100 sin(10 pi t) V; |v| < R fs / kf = 44.8 V sticks the motor."""
    return 100.0 * math.sin(10.0 * math.pi * t)


def radau(p, s, inputs, dt):
    """Tight scipy reference with the inputs held over each interval: list of (y, yd)."""
    z = np.array([s.y, s.y_dot])
    out = []
    for k, (v, f) in enumerate(inputs):
        t0 = s.t + k * dt
        sol = solve_ivp(
            lambda t, q, v=v, f=f: (q[1], acceleration(p, t, q[0], q[1], v, f)),
            (t0, t0 + dt), z, method="Radau", rtol=1e-12, atol=1e-14,
            jac=lambda t, q, v=v, f=f: ((0.0, 1.0), acceleration_partials(p, t, *q, v, f)[1:3]),
        )
        z = sol.y[:, -1]
        out.append((z[0], z[1]))
    return np.array(out)


def run_adaptive(p, s, inputs, dt, **tol):
    out, h, f_evals = [], None, 0
    for v, f in inputs:
        s, stats = integrate_adaptive(p, s, v, f, dt, 1e-3, h0=h, **tol)
        h = stats.h_next
        f_evals += stats.f_evals
        out.append((s.y, s.y_dot))
    return np.array(out), f_evals


@pytest.fixture(scope="module")
def profile():
    """The voltage profile held over 1 ms intervals, and its tight scipy solution."""
    n = round(T_END / DT)
    inputs = [(volts(k * DT), 0.0) for k in range(n)]
    return inputs, radau(P, PlantState(0.0, 0.0, 0.0), inputs, DT)


def test_the_profile_has_reversals_and_stick_phases(profile):
    """So that the comparisons below go through velocity reversals and sticking."""
    _, ref = profile
    yd = ref[:, 1]
    moving = yd[np.abs(yd) > 1e-3]
    assert np.count_nonzero(np.diff(np.sign(moving))) >= 2
    assert np.count_nonzero(np.abs(yd) < 1e-3) >= 10


def test_matches_scipy_radau_through_reversals_and_sticking(profile):
    inputs, ref = profile
    got, _ = run_adaptive(P, PlantState(0.0, 0.0, 0.0), inputs, DT, rtol=1e-8, atol=1e-11,
                          atol_v=1e-8)
    assert np.max(np.abs(got[:, 0] - ref[:, 0])) < 5e-9
    assert np.max(np.abs(got[:, 1] - ref[:, 1])) < 1e-7


def test_error_decreases_when_the_tolerance_tightens(profile):
    inputs, ref = profile
    errors, costs = [], []
    for tol in (1e-5, 1e-7, 1e-9):
        got, f_evals = run_adaptive(P, PlantState(0.0, 0.0, 0.0), inputs, DT, rtol=tol,
                                    atol=1e-3 * tol, atol_v=tol)
        errors.append(np.max(np.abs(got[:, 0] - ref[:, 0])))
        costs.append(f_evals)
    assert errors[1] < errors[0] / 10 and errors[2] < errors[1] / 10, errors
    assert costs[0] < costs[1] < costs[2]


@settings(max_examples=10, deadline=None)
@given(
    y0=st.floats(-0.05, 0.05),
    yd0=st.one_of(st.floats(-1.0, 1.0), st.floats(-3e-4, 3e-4)),
    t0=st.floats(0.0, 100.0),
    inputs=st.lists(
        st.tuples(st.floats(-150.0, 150.0), st.floats(-10.0, 10.0)), min_size=3, max_size=8
    ),
)
def test_random_held_inputs_match_scipy(y0, yd0, t0, inputs):
    s = PlantState(t0, y0, yd0)
    ref = radau(P, s, inputs, DT)
    got, _ = run_adaptive(P, s, inputs, DT, rtol=1e-8, atol=1e-11, atol_v=1e-8)
    assert np.max(np.abs(got[:, 0] - ref[:, 0])) < 1e-9
    assert np.max(np.abs(got[:, 1] - ref[:, 1])) < 1e-7


def test_breakaway_from_stick_after_a_voltage_jump(monkeypatch):
    """Found by the property test above: -65 V hits a creeping motor (|v| > R fs / kf).

    The friction slope falls five-fold within the first step; the error estimate
    alone accepts it with a velocity error of ~8e-7 m/s, the Jacobian-change check
    does not.
    """
    s0 = PlantState(0.5, -0.016344, 2.9e-6)
    inputs = [(1e-10, 0.0), (0.0, 0.0), (-64.9, 0.0), (0.0, 0.0)]
    ref = radau(P, s0, inputs, DT)
    tol = {"rtol": 1e-8, "atol": 1e-11, "atol_v": 1e-8}
    got, _ = run_adaptive(P, s0, inputs, DT, **tol)
    assert np.max(np.abs(got[:, 1] - ref[:, 1])) < 5e-8
    monkeypatch.setattr(integrator_module, "_KAPPA", math.inf)
    unchecked, _ = run_adaptive(P, s0, inputs, DT, **tol)
    assert np.max(np.abs(unchecked[:, 1] - ref[:, 1])) > 2e-7


def test_defaults_follow_todays_rk4_plant_at_a_fraction_of_the_evaluations():
    """0.5 s of a zero-crossing voltage in 0.1 ms steps: within 1e-6 m of core.integrate."""
    dt, n = 1e-4, 5000
    rk = ad = PlantState(0.0, 0.0, 0.0)
    h, f_evals, max_dy = None, 0, 0.0
    for k in range(n):
        v = 100.0 * math.sin(6.0 * math.pi * k * dt) + 20.0
        rk = integrate(P, rk, v, 0.0, dt, 5e-5)
        ad, stats = integrate_adaptive(P, ad, v, 0.0, dt, 1e-3, h0=h)
        h = stats.h_next
        f_evals += stats.f_evals
        max_dy = max(max_dy, abs(ad.y - rk.y))
    assert max_dy < 1e-6
    assert ad.t == pytest.approx(rk.t, abs=1e-12)
    rk4_evals = 4 * math.ceil(dt / min(5e-5, stable_substep(P, 0.0)))  # 12
    assert rk4_evals / (f_evals / n) > 2.5


def _fixed_step_error(p, n, t_len=0.02):
    y, yd, h = 0.01, 0.3, t_len / n
    for i in range(n):
        y, yd, _, _ = rodas3_step(p, i * h, y, yd, 100.0, 1.0, h)
    return y, yd


SMOOTH = PlantParams(v_eps=0.05, dm_amp=0.5, dm_freq=300.0)  # fast m(t): d a/d t matters


def test_rodas3_is_third_order_with_a_time_varying_mass():
    exact = _fixed_step_error(SMOOTH, 4096)
    errors = [abs(_fixed_step_error(SMOOTH, n)[1] - exact[1]) for n in (16, 32, 64)]
    ratios = [a / b for a, b in zip(errors, errors[1:])]
    assert all(6.5 < r < 9.5 for r in ratios), ratios


def test_dropping_the_time_derivative_of_the_mass_loses_an_order(monkeypatch):
    """The check above can fail: without the gamma_i h f_t terms the order drops to 1."""
    exact = _fixed_step_error(SMOOTH, 4096)

    def no_a_t(*args):
        a, a_y, a_yd, _ = acceleration_partials(*args)
        return a, a_y, a_yd, 0.0

    monkeypatch.setattr(integrator_module, "acceleration_partials", no_a_t)
    errors = [abs(_fixed_step_error(SMOOTH, n)[1] - exact[1]) for n in (32, 64, 128)]
    ratios = [a / b for a, b in zip(errors, errors[1:])]
    assert all(1.5 < r < 2.5 for r in ratios), ratios


def test_embedded_estimate_is_the_local_error_of_order_two():
    """err = O(h^3): the estimate falls ~8x when the step halves."""
    ests = [abs(rodas3_step(SMOOTH, 0.0, 0.01, 0.3, 100.0, 1.0, h)[3]) for h in (4e-4, 2e-4, 1e-4)]
    ratios = [a / b for a, b in zip(ests, ests[1:])]
    assert all(6.0 < r < 10.0 for r in ratios), ratios


def test_sub_steps_at_rest_are_not_capped_by_the_friction_stiffness():
    """Stuck at 20 V (below R fs / kf): a few long steps follow the creep (RK4 needs ~1100)."""
    p = PlantParams(dm_amp=0.0)
    s, stats = integrate_adaptive(p, PlantState(0.0, 0.0, 0.0), 20.0, 0.0, 0.05, 0.05)
    assert stats.steps < 0.05 / stable_substep(p, 0.0) / 10
    ref = radau(p, PlantState(0.0, 0.0, 0.0), [(20.0, 0.0)], 0.05)[-1]
    assert 0.0 < ref[1] < p.v_eps  # creeping, not sliding
    assert s.y == pytest.approx(ref[0], abs=1e-9)
    assert s.y_dot == pytest.approx(ref[1], abs=1e-8)


def test_the_suggested_step_is_bounded_and_saves_work_when_reused(profile):
    inputs, _ = profile
    s = PlantState(0.0, 0.0, 0.0)
    reuse = fresh = 0
    h = None
    for v, f in inputs:
        _, a = integrate_adaptive(P, s, v, f, DT, 1e-3, h0=h)
        s, b = integrate_adaptive(P, s, v, f, DT, 1e-3)
        assert 0.0 < a.h_next <= 1e-3
        h = a.h_next
        reuse += a.f_evals
        fresh += b.f_evals
    assert reuse < fresh


def test_sub_steps_respect_h_max_and_land_on_the_end():
    s, stats = integrate_adaptive(P, PlantState(0.3, 0.0, 0.5), 80.0, 0.0, 1e-3, 1e-4)
    assert stats.steps >= 10
    assert s.t == 0.3 + 1e-3


def test_zero_length_step_returns_the_state():
    s = PlantState(1.0, 0.02, -0.1)
    new, stats = integrate_adaptive(P, s, 50.0, 0.0, 0.0, 1e-3, h0=2e-4)
    assert new == s and stats.f_evals == 0 and stats.h_next == 2e-4


def test_mass_that_turns_non_positive_is_raised_and_the_state_is_kept():
    """m(t) = 1.4 + 5 sin(0.01 t) crosses zero near 343 s; the end of the call is checked."""
    t_zero = (math.pi + math.asin(1.4 / 5.0)) / 0.01
    s = PlantState(t_zero - 5e-4, 0.01, 0.1)
    with pytest.raises(MassError, match="not positive"):
        integrate_adaptive(P, s, 10.0, 0.0, 1e-3, 1e-3)
    assert s == PlantState(t_zero - 5e-4, 0.01, 0.1)
    new, _ = integrate_adaptive(P, s, 10.0, 0.0, 4e-4, 1e-3)  # stops before the zero
    assert new.t < t_zero


def test_non_finite_input_is_an_error_not_a_hang():
    with pytest.raises(IntegrationError, match="v = nan"):
        integrate_adaptive(P, PlantState(0.0, 0.0, 0.0), math.nan, 0.0, 1e-4, 1e-3)


@pytest.mark.parametrize(
    "kwargs, field",
    [({"h_max": 0.0}, "h_max"), ({"rtol": -1.0}, "rtol"), ({"atol": 0.0}, "atol"),
     ({"atol_v": math.nan}, "atol_v"), ({"h0": -1e-4}, "h0")],
)
def test_bad_tolerances_name_the_field(kwargs, field):
    args = {"h_max": 1e-3, **kwargs}
    with pytest.raises(ParameterError, match=rf"parameter {field} = "):
        integrate_adaptive(P, PlantState(0.0, 0.0, 0.0), 1.0, 0.0, 1e-4, **args)



def test_plant_step_takes_the_plant_fmus_step():
    """plant_step maps the FMU's parameters (integrator, h_int, tolerance) onto the core."""
    s0 = PlantState(0.0, 0.01, 0.0)
    new, h_next = plant_step(P, s0, 60.0, 0.0, 1e-3, 1e-3, RODAS3, 1e-6)
    want, stats = integrate_adaptive(P, s0, 60.0, 0.0, 1e-3, 1e-3, 1e-6, 1e-8, 1e-6)
    assert (new, h_next) == (want, stats.h_next)  # the same call, the same arithmetic
    new, h_next = plant_step(P, s0, 60.0, 0.0, 1e-3, 1e-3, RK4)
    assert (new, h_next) == (integrate(P, s0, 60.0, 0.0, 1e-3, 1e-3), None)
    with pytest.raises(ParameterError, match="integrator"):
        plant_step(P, s0, 60.0, 0.0, 1e-3, 1e-3, 2)


def test_plant_step_refuses_a_step_whose_mass_turns_non_positive_inside_it():
    p = PlantParams(dm_amp=5.0, dm_freq=10.0)  # m(t) > 0 at both ends of [0.3, 0.6] s
    assert p.m + 5.0 * math.sin(3.0) > 0.0 and p.m + 5.0 * math.sin(6.0) > 0.0
    with pytest.raises(MassError):
        plant_step(p, PlantState(0.3, 0.0, 0.0), 0.0, 0.0, 0.3, 1e-3)


@pytest.mark.parametrize("ulps", [0.3, 0.5, 1.0, 3.0])
def test_a_step_of_a_few_ulp_of_t(ulps):
    """dt of a few ulp of t, or so small that t + dt rounds to t: one sub-step of dt (no
    division by a zero sub-step), y moves by about y_dot dt, both integrators agree."""
    p = PlantParams(dm_amp=0.0)
    t = 1000.0
    dt = ulps * math.ulp(t)
    state = PlantState(t, 0.01, 0.1)
    s, _ = integrate_adaptive(p, state, 1.0, 0.0, dt, 1e-4)
    assert s.y == pytest.approx(0.01 + 0.1 * dt, rel=0, abs=1e-18)
    for integ in (RODAS3, RK4):
        (s2, _) = plant_step(p, state, 1.0, 0.0, dt, 1e-4, integrator=integ)
        assert s2.y == pytest.approx(s.y, rel=0, abs=1e-18)


@pytest.mark.parametrize("t0,t1", [(math.nan, 1.0), (math.inf, math.inf), (-math.inf, 0.0)])
def test_check_mass_at_a_non_finite_time_is_a_mass_error(t0, t1):
    """m(t) at an infinite or NaN start is NaN: a MassError (as the C twin), not a
    ValueError of math.ceil or math.sin."""
    with pytest.raises(MassError):
        check_mass(PlantParams(dm_amp=0.1, dm_freq=1.0), t0, t1)
    check_mass(PlantParams(dm_amp=0.1, dm_freq=1.0), 0.0, math.inf)  # its troughs: 1.3 kg
