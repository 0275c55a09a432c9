"""Controller eq (25), rho (DESIGN 4), h_stable (DESIGN 5), references, disturbances."""

import math

import pytest

from pmlm_model.core import (
    BoundError,
    ControllerParams,
    ParameterError,
    PlantParams,
    PulseTrain,
    Reference,
    ReferenceKind,
    control,
    friction_force,
    ripple_force,
)
from pmlm_model.core.disturbance import parse_times


def test_baseline_law_is_eq_25_with_x_equal_y():
    cp = ControllerParams(constrained=False)
    y, yd, yr, yrd, yrdd = 0.03, 0.1, 0.02, 0.05, -0.01
    u = control(cp, y, yd, yr, yrd, yrdd)
    e, ed = y - yr, yd - yrd
    H, C = cp.R_n * cp.m_n / cp.kf_n, cp.ke_n
    nom = PlantParams(m=cp.m_n, dm_amp=0.0)
    F = cp.R_n / cp.kf_n * (friction_force(nom, yd) + ripple_force(nom, y))
    rho = cp.R_n / cp.kf_n * (cp.dM_max * abs(yrdd - cp.S * ed) + cp.F_max)
    tau = (H * (yrdd - cp.S * ed) + C * (yrd - cp.S * e) + F - cp.Kp * e - cp.Kv * ed
           - cp.gamma * (ed + cp.S * e) * rho**2)
    assert u.v == pytest.approx(tau, rel=1e-13)
    assert u.rho == pytest.approx(rho, rel=1e-13)
    assert (u.x, u.x_ref, u.e) == (y, yr, pytest.approx(e))


def test_constrained_law_reduces_to_the_baseline_scaled_at_the_centre():
    """At x = 0, H and C of eq (15) are the baseline's times L/pi."""
    cp = ControllerParams()
    u = control(cp, 0.0, 0.0, 0.0, 0.0, 0.0)
    nom = PlantParams(m=cp.m_n, dm_amp=0.0)
    assert u.v == pytest.approx(cp.R_n / cp.kf_n * (friction_force(nom, 0.0)), abs=1e-12)
    assert u.x == 0.0 and u.e == 0.0


def test_constrained_controller_pushes_back_from_the_upper_bound():
    cp = ControllerParams()
    far = control(cp, 0.05, 0.0, 0.0, 0.0, 0.0)
    near = control(cp, 0.1005, 0.0, 0.0, 0.0, 0.0)
    assert far.v < 0 and near.v < far.v * 10


def test_h_stable_shrinks_towards_the_bound():
    cp = ControllerParams()
    hs = [control(cp, y, 0.0, y, 0.0, 0.0).h_stable for y in (0.0, 0.09, 0.099, 0.1009)]
    assert all(a > b for a, b in zip(hs, hs[1:])), hs
    # ~2/b with b = (Kv + gamma rho^2)(pi/L)(1+x^2) kf/(R m): tens of us at 0.099 m
    assert 1e-6 < hs[2] < 1e-3
    assert control(cp.replace(constrained=False), 0.1, 0.0, 0.1, 0.0, 0.0).h_stable == 1.0


def test_voltage_limit_saturates_but_tau_is_reported():
    cp = ControllerParams(v_max=12.0)
    u = control(cp, 0.0, 0.0, 0.1, 0.0, 0.0)
    assert u.v == 12.0 and u.tau > 12.0


def test_measured_y_outside_the_bounds_is_an_error_for_the_constrained_law():
    cp = ControllerParams()
    with pytest.raises(BoundError, match=r"y = 0.102"):
        control(cp, 0.102, 0.0, 0.0, 0.0, 0.0)
    with pytest.raises(BoundError, match=r"y_ref = 0.2"):
        control(cp, 0.0, 0.0, 0.2, 0.0, 0.0)
    # the baseline has no transformation and accepts any y
    assert math.isfinite(control(cp.replace(constrained=False), 0.102, 0, 0, 0, 0).v)


@pytest.mark.parametrize(
    "changes, field",
    [({"y_min": 0.1, "y_max": 0.1}, "y_max"), ({"y_min": 0.2, "y_max": 0.1}, "y_max"),
     ({"Kp": -1.0}, "Kp"), ({"Kv": -1.0}, "Kv"), ({"gamma": -0.1}, "gamma"),
     ({"S": -1.0}, "S"), ({"m_n": 0.0}, "m_n"), ({"v_eps_n": 0.0}, "v_eps_n"),
     ({"v_max": -1.0}, "v_max"), ({"F_max": math.nan}, "F_max")],
)
def test_bad_controller_parameters_name_the_field(changes, field):
    with pytest.raises(ParameterError, match=rf"parameter {field} = "):
        ControllerParams(**changes)


def test_parameters_are_immutable():
    cp = ControllerParams()
    with pytest.raises(AttributeError):
        cp.Kp = 1.0  # type: ignore[misc]


@pytest.mark.parametrize("kind", list(ReferenceKind))
def test_reference_derivatives_match_finite_differences(kind):
    ref = Reference(kind, amplitude=0.1, omega=0.25, offset=0.01, t0=0.5, rise_time=0.2)
    h = 1e-5
    for t in (0.55, 0.6, 0.65, 3.0):
        y, yd, ydd = ref.evaluate(t)
        ym, yp = ref.evaluate(t - h)[0], ref.evaluate(t + h)[0]
        assert yd == pytest.approx((yp - ym) / (2 * h), abs=1e-7)
        assert ydd == pytest.approx((yp - 2 * y + ym) / h**2, abs=1e-3)
    assert ref.evaluate(0.0) == (0.01, 0.0, 0.0)


def test_smooth_step_is_c2_at_both_ends():
    ref = Reference(ReferenceKind.SMOOTH_STEP, amplitude=0.1, t0=1.0, rise_time=0.5)
    for t in (1.0, 1.5):
        _, yd, ydd = ref.evaluate(t)
        assert abs(yd) < 1e-12 and abs(ydd) < 1e-12
    assert ref.evaluate(1.25)[0] == pytest.approx(0.05)
    assert ref.evaluate(2.0) == (0.1, 0.0, 0.0)


def test_paper_sine_references():
    for a in (0.1, 0.095):
        ref = Reference(ReferenceKind.SINE, a, 0.25)
        assert ref.evaluate(2 * math.pi)[0] == pytest.approx(a)  # peak at t = 2 pi
        assert ref.extremes() == (-a, a)


def test_bad_reference_parameters():
    with pytest.raises(ParameterError, match="kind"):
        Reference(kind=7)  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="rise_time"):
        Reference(ReferenceKind.SMOOTH_STEP, rise_time=0.0)


def test_pulse_train():
    d = PulseTrain(parse_times("7, 9 11,13"), width=0.2, amplitude=20.0, alternate=True, shape=0)
    assert d.start_times == (7.0, 9.0, 11.0, 13.0)
    assert [d.force(t) for t in (6.9, 7.1, 9.1, 11.1, 13.1, 13.3)] == [0, 20, -20, 20, -20, 0]
    smooth = PulseTrain((1.0,), width=0.2, amplitude=10.0)
    assert smooth.force(1.1) == pytest.approx(10.0) and smooth.force(1.0) == 0.0
    with pytest.raises(ParameterError, match="start_times"):
        parse_times("7, nine")
    with pytest.raises(ParameterError, match="width"):
        PulseTrain((1.0,), width=0.0)
