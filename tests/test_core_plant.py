"""Plant eq (1)-(6): friction, dissipation, steady speed, partials, RK4 order, mass errors."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pmlm_model.core import (
    MassError,
    ParameterError,
    PlantParams,
    PlantState,
    acceleration,
    acceleration_partials,
    check_mass,
    friction_force,
    integrate,
    mass,
    ripple_force,
    rk4_step,
    stable_substep,
)

NO_RIPPLE = PlantParams(A1=0.0, A2=0.0, A3=0.0, dm_amp=0.0)


def test_friction_opposes_motion_in_both_directions():
    """The corrected eq (3): viscous friction has the sign of yd for yd < 0 too."""
    p = PlantParams()
    for yd in (-2.0, -0.3, -1e-3, 1e-3, 0.3, 2.0):
        assert math.copysign(1.0, friction_force(p, yd)) == math.copysign(1.0, yd)
    assert friction_force(p, 2.0) == pytest.approx(-friction_force(p, -2.0))
    # Stribeck: static level near zero speed, Coulomb + viscous at high speed
    assert friction_force(p, 1e-2) == pytest.approx(p.fs + p.fv * 1e-2, rel=1e-3)
    assert friction_force(p, 3.0) == pytest.approx(p.fc + p.fv * 3.0, rel=1e-6)


def test_ripple_is_eq_4():
    p = PlantParams()
    y = 0.0123
    w = p.w
    expected = 3 * math.sin(w * y) + 2 * math.sin(3 * w * y) + math.sin(5 * w * y)
    assert ripple_force(p, y) == pytest.approx(expected, rel=1e-14)


def test_unforced_plant_dissipates_to_rest():
    p = NO_RIPPLE
    s = PlantState(0.0, 0.0, 0.5)
    energy = [0.5 * p.m * s.y_dot**2]
    for _ in range(50):
        s = integrate(p, s, 0.0, 0.0, 0.01, 1e-4)
        energy.append(0.5 * p.m * s.y_dot**2)
    assert abs(s.y_dot) < 1e-6
    assert all(b <= a + 1e-15 for a, b in zip(energy, energy[1:]))


def test_constant_voltage_gives_the_force_balance_speed():
    """kf v = kf ke yd + R F_fric(yd) at steady state (ripple off)."""
    p = NO_RIPPLE
    v = 100.0
    s = PlantState(0.0, 0.0, 0.0)
    for _ in range(200):
        s = integrate(p, s, v, 0.0, 0.01, 1e-4)
    yd = s.y_dot
    assert p.kf * v == pytest.approx(p.kf * p.ke * yd + p.R * friction_force(p, yd), rel=1e-6)
    assert acceleration(p, s.t, s.y, yd, v, 0.0) == pytest.approx(0.0, abs=1e-6)


def test_external_force_acts_along_plus_y():
    p = NO_RIPPLE
    assert acceleration(p, 0.0, 0.0, 0.0, 0.0, 10.0) == pytest.approx(10.0 / p.m)


FAST_MASS = PlantParams(dm_amp=0.5, dm_freq=50.0)  # so that d a / d t is not negligible
#: Points (t, y, y_dot, v, F_ext) of the plant's operating range, rest included.
POINTS = dict(
    t=st.floats(0.0, 100.0),
    y=st.floats(-0.1, 0.1),
    y_dot=st.one_of(st.floats(-2.0, 2.0), st.floats(-5e-4, 5e-4)),
    v=st.floats(-200.0, 200.0),
    F_ext=st.floats(-20.0, 20.0),
)


@settings(max_examples=40, deadline=None)
@given(**POINTS)
def test_partials_match_central_differences(t, y, y_dot, v, F_ext):
    """a_y (ripple), a_yd (friction incl. the tanh slope, back-EMF, viscous), a_t (m(t))."""
    p = FAST_MASS
    a, a_y, a_yd, a_t = acceleration_partials(p, t, y, y_dot, v, F_ext)
    assert a == pytest.approx(acceleration(p, t, y, y_dot, v, F_ext), rel=1e-12, abs=1e-12)

    def diff(f, x, dx):
        return (f(x + dx) - f(x - dx)) / (2.0 * dx)

    fd_y = diff(lambda q: acceleration(p, t, q, y_dot, v, F_ext), y, 1e-7)
    fd_yd = diff(lambda q: acceleration(p, t, y, q, v, F_ext), y_dot, 1e-9)
    fd_t = diff(lambda q: acceleration(p, q, y, y_dot, v, F_ext), t, 1e-6)
    assert a_y == pytest.approx(fd_y, rel=1e-5, abs=1e-3)
    assert a_yd == pytest.approx(fd_yd, rel=1e-5, abs=1e-3)
    assert a_t == pytest.approx(fd_t, rel=1e-5, abs=1e-3)


def test_stiffness_at_rest_is_the_friction_slope():
    """d a / d yd at yd = 0 is -(fs/v_eps + fv + kf ke / R) / m: the RK4 stability limit."""
    p = PlantParams(dm_amp=0.0)
    _, _, a_yd, a_t = acceleration_partials(p, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert -a_yd == pytest.approx(2.5 / stable_substep(p, 0.0), rel=1e-12)
    assert a_t == 0.0


def test_rk4_converges_at_fourth_order():
    """Error ratio ~16 when the step halves, on a smooth case (ripple off, wide tanh)."""
    p = PlantParams(v_eps=0.05, A1=0.0, A2=0.0, A3=0.0)

    def run(n):
        y, yd, h = 0.0, 0.3, 0.2 / n
        for i in range(n):
            y, yd = rk4_step(p, i * h, y, yd, 100.0, 1.0, h)
        return y, yd

    exact = run(8192)
    errors = [abs(run(n)[1] - exact[1]) for n in (16, 32, 64)]
    ratios = [a / b for a, b in zip(errors, errors[1:])]
    assert all(14.0 < r < 18.0 for r in ratios), ratios


def test_integrate_splits_the_step_into_substeps_no_longer_than_h_int():
    p = PlantParams()
    s0 = PlantState(0.0, 0.01, 0.1)
    one = integrate(p, s0, 5.0, 0.0, 1e-3, 2e-5)
    y, yd = s0.y, s0.y_dot
    for i in range(50):
        y, yd = rk4_step(p, i * 2e-5, y, yd, 5.0, 0.0, 2e-5)
    assert (one.y, one.y_dot) == pytest.approx((y, yd), rel=1e-13)
    assert one.t == pytest.approx(1e-3)


def test_substeps_are_capped_by_the_friction_stability_limit():
    """A long h_int is cut to stable_substep, so the regularised friction stays stable."""
    p = PlantParams(dm_amp=0.0)
    h = stable_substep(p, 0.0)
    assert 3e-5 < h < 6e-5
    s = PlantState(0.0, 0.0, 1e-3)
    for _ in range(20):
        s = integrate(p, s, 0.0, 0.0, 1e-2, 1.0)
    assert abs(s.y_dot) < 1e-6 and math.isfinite(s.y)


def test_mass_that_turns_non_positive_is_an_error():
    p = PlantParams()  # the paper's 1.4 + 5 sin(0.01 t) crosses zero near 343 s
    assert mass(p, 300.0) > 0
    with pytest.raises(MassError, match=r"not positive at t = 350"):
        mass(p, 350.0)
    with pytest.raises(MassError):
        acceleration(p, 350.0, 0.0, 0.0, 0.0, 0.0)
    with pytest.raises(MassError):
        acceleration_partials(p, 350.0, 0.0, 0.0, 0.0, 0.0)


@pytest.mark.parametrize(
    "field, value",
    [("m", 0.0), ("m", -1.0), ("R", 0.0), ("kf", -1.0), ("v_eps", 0.0), ("vs", 0.0),
     ("fv", -1.0), ("m", math.nan), ("R", math.inf)],
)
def test_bad_plant_parameters_name_the_field(field, value):
    with pytest.raises(ParameterError, match=rf"parameter {field} = "):
        PlantParams(**{field: value})


def test_check_mass_finds_the_trough_inside_an_interval():
    """m(t) = m + dm_amp sin(dm_freq t) dips below 0 only near its trough: both ends
    of [3.8, 5.6] are positive, the trough at 3 pi/2 inside is not."""
    p = PlantParams(dm_amp=2.0, dm_freq=1.0)
    assert mass(p, 3.8) > 0 and mass(p, 5.6) > 0
    with pytest.raises(MassError) as err:
        check_mass(p, 3.8, 5.6)
    assert err.value.t == pytest.approx(1.5 * math.pi)
    check_mass(p, 0.0, 0.6)  # positive all along
    check_mass(PlantParams(dm_amp=-2.0, dm_freq=1.0), 3.5, 4.5)  # peak there
    with pytest.raises(MassError):
        check_mass(PlantParams(dm_amp=-2.0, dm_freq=1.0), 1.0, 2.0)


@settings(max_examples=300, deadline=None)
@given(**POINTS)
def test_acceleration_is_eq_1_of_the_force_functions_bit_for_bit(t, y, y_dot, v, F_ext):
    """``acceleration`` (the integrators' inner loop) writes friction_force, ripple_force
    and mass out: the same operations in the same order give the same bits, and so does
    the ``a`` of acceleration_partials."""
    for p in (PlantParams(), FAST_MASS):
        d = friction_force(p, y_dot) + ripple_force(p, y) - F_ext
        expected = (p.kf * v - p.kf * p.ke * y_dot - p.R * d) / (p.R * mass(p, t))
        assert acceleration(p, t, y, y_dot, v, F_ext) == expected
        assert acceleration_partials(p, t, y, y_dot, v, F_ext)[0] == expected


def _lowest_mass_by_min(p, t0, t1):
    """(t, m(t)) at the lowest of the ends and the trough inside, as ``min`` picks it."""
    a, w = p.dm_amp, p.dm_freq
    times = [t0, t1]
    if a != 0.0 and w > 0.0:
        trough = -0.5 * math.pi if a > 0.0 else 0.5 * math.pi
        t_low = (trough + 2.0 * math.pi * math.ceil((w * t0 - trough) / (2.0 * math.pi))) / w
        if t_low <= t1:
            times.append(t_low)
    t = min(times, key=lambda s: p.m + a * math.sin(w * s))
    return t, p.m + a * math.sin(w * t)


@settings(max_examples=300, deadline=None)
@given(
    m=st.floats(0.1, 3.0),
    dm_amp=st.one_of(st.just(0.0), st.floats(-4.0, 4.0)),
    dm_freq=st.one_of(st.just(0.0), st.floats(0.0, 5.0)),
    t0=st.floats(0.0, 20.0),
    dt=st.one_of(st.just(0.0), st.floats(0.0, 5.0)),
)
def test_check_mass_reports_the_lowest_point_of_the_interval(m, dm_amp, dm_freq, t0, dt):
    """The time and mass in the MassError are those of the lowest of t0, t1 and the trough
    inside (the first of equal ones); no error when that mass is positive."""
    p = PlantParams(m=m, dm_amp=dm_amp, dm_freq=dm_freq)
    t_low, m_low = _lowest_mass_by_min(p, t0, t0 + dt)
    if m_low > 0.0:
        check_mass(p, t0, t0 + dt)
    else:
        with pytest.raises(MassError) as err:
            check_mass(p, t0, t0 + dt)
        assert (err.value.t, err.value.m_t) == (t_low, m_low)
