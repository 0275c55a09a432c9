"""Controller eq (25) on the transformed model eq (15), rho (eq 22-23), h_stable, references,
disturbances (docs/design.md, "Controller and rho" and "Sampled-data stability near the
bound (h_stable)")."""

import math

import pytest

from pmlm_model.core import (
    BoundError,
    ControllerParams,
    ParameterError,
    PlantParams,
    PulseTrain,
    Trajectory,
    TrajectoryKind,
    acceleration,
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


#: A nominal model unlike Table 1, and asymmetric bounds, so that no default hides a mix-up.
_ODD = dict(y_min=-0.08, y_max=0.12, Kp=70.0, Kv=7.0, S=2.5, gamma=0.3, m_n=2.0, R_n=4.0,
            kf_n=1.5, ke_n=50.0, fv_n=3.0, fs_n=6.0, fc_n=4.0, vs_n=0.4, A1_n=2.0, A2_n=1.5,
            A3_n=0.5, w_n=150.0, dM_max=2.0, F_max=3.0)
#: (y, y_dot, y_ref, y_ref_dot, y_ref_ddot): nonzero error and velocity, mid-range and
#: 1.5 mm from the upper bound (where x ~ 40).
_STATES = [(0.06, 0.2, 0.05, 0.03, -0.4), (0.1185, -0.01, 0.117, 0.002, 0.05)]


def _nominal_plant(cp: ControllerParams) -> PlantParams:
    return PlantParams(m=cp.m_n, dm_amp=0.0, R=cp.R_n, kf=cp.kf_n, ke=cp.ke_n, fv=cp.fv_n,
                       fs=cp.fs_n, fc=cp.fc_n, vs=cp.vs_n, A1=cp.A1_n, A2=cp.A2_n,
                       A3=cp.A3_n, w=cp.w_n, v_eps=cp.v_eps_n)


def _by_hand(cp: ControllerParams, y, yd, yr, yrd, yrdd):
    """(x, xd, xr, xrd, xrdd, H, C, F, rho) written out from eq (8)-(12), (15) and rho."""
    nom = _nominal_plant(cp)
    d = friction_force(nom, yd) + ripple_force(nom, y)
    R, m, kf, ke, S = cp.R_n, cp.m_n, cp.kf_n, cp.ke_n, cp.S
    if not cp.constrained:  # the baseline: x = y, H = R m/kf, C = ke, F = (R/kf) d
        ed = yd - yrd
        rho = R / kf * (cp.dM_max * abs(yrdd - S * ed) + cp.F_max)
        return y, yd, yr, yrd, yrdd, R * m / kf, ke, R / kf * d, rho
    L = cp.y_max - cp.y_min

    def tan_map(z):  # eq (8)/(9)
        return math.tan(math.pi / L * (z - cp.y_min) - math.pi / 2)

    x, xr = tan_map(y), tan_map(yr)
    xd = math.pi / L * (1 + x * x) * yd  # eq (11) solved for xd
    xrd = math.pi / L * (1 + xr * xr) * yrd
    xrdd = math.pi / L * ((1 + xr * xr) * yrdd + 2 * xr * xrd * yrd)  # eq (12) solved for xdd
    q = 1 + x * x
    H = R * m * L * q / (kf * math.pi * q * q)  # eq (15), as printed
    C = ke * L / (math.pi * q)
    F = R / kf * d - 2 * R * m * L * x * xd * xd / (kf * math.pi * q * q)
    ed = xd - xrd
    rho = (R * cp.dM_max * L / (kf * math.pi * q) * abs(xrdd - S * ed)
           + 2 * R * cp.dM_max * L * abs(x) * xd * xd / (kf * math.pi * q * q)
           + R / kf * cp.F_max)
    return x, xd, xr, xrd, xrdd, H, C, F, rho


@pytest.mark.parametrize("constrained", [True, False])
@pytest.mark.parametrize("state", _STATES)
def test_law_is_eq_25_on_the_model_of_eq_15_by_hand(constrained, state):
    cp = ControllerParams(constrained=constrained, **_ODD)
    x, xd, xr, xrd, xrdd, H, C, F, rho = _by_hand(cp, *state)
    e, ed = x - xr, xd - xrd
    assert abs(e) > 1e-3 and abs(ed) > 1e-3  # the terms of eq (25) all act
    tau = (H * (xrdd - cp.S * ed) + C * (xrd - cp.S * e) + F - cp.Kp * e - cp.Kv * ed
           - cp.gamma * (ed + cp.S * e) * rho**2)
    u = control(cp, *state)
    assert u.v == pytest.approx(tau, rel=1e-11) and u.tau == u.v
    assert u.rho == pytest.approx(rho, rel=1e-11)
    assert (u.x, u.x_ref) == (pytest.approx(x, rel=1e-11), pytest.approx(xr, rel=1e-11))
    assert u.e == pytest.approx(state[0] - state[2], rel=1e-12)  # e is reported in y


@pytest.mark.parametrize("constrained", [True, False])
@pytest.mark.parametrize("state", _STATES)
def test_exact_model_gives_the_error_dynamics_of_the_proof(constrained, state):
    """With the plant equal to the nominal model (Phi = 0, eq 23), eq (25) applied to the
    plant eq (6) leaves, in x, H(e'' + S e') + C(e' + S e) + Kp e + Kv e' + gamma (e' + S e)
    rho^2 = 0 (eq 34-35). This ties the controller's H, C, F to the plant and eq (12)."""
    cp = ControllerParams(constrained=constrained, **_ODD)
    y, yd, yr, yrd, yrdd = state
    u = control(cp, *state)
    ydd = acceleration(_nominal_plant(cp), 3.0, y, yd, u.v, 0.0)
    x, xd, xr, xrd, xrdd, H, C, _, rho = _by_hand(cp, *state)
    xdd = (math.pi / cp.L * ((1 + x * x) * ydd + 2 * x * xd * yd)) if constrained else ydd
    e, ed, edd = x - xr, xd - xrd, xdd - xrdd
    s = ed + cp.S * e
    terms = [H * (edd + cp.S * ed), C * s, cp.Kp * e, cp.Kv * ed, cp.gamma * s * rho**2]
    assert abs(sum(terms)) <= 1e-9 * sum(abs(t) for t in terms)
    assert max(abs(t) for t in terms) > 1e-2  # not a trivially zero state


def test_velocity_gain_in_y_grows_like_one_plus_x_squared_near_the_bound():
    """The law's velocity gain in y, -dv/dy_dot at rest on the reference, is
    (Kv + gamma rho^2 + Hn S)(pi/L)(1 + x^2) with the transformation and
    Kv + gamma rho^2 + (R m/kf) S without it: the stiffness that h_stable measures.
    (Friction compensation off and dM_max = 0, so that rho = (R/kf) F_max is constant and
    no other term depends on y_dot at rest.)"""
    no_friction = dict(fv_n=0.0, fs_n=0.0, fc_n=0.0, dM_max=0.0)
    cp = ControllerParams(**no_friction)
    base = ControllerParams(constrained=False, **no_friction)
    k = cp.Kv + cp.gamma * (cp.R_n / cp.kf_n * cp.F_max) ** 2
    h = 1e-6

    def gain(c, y):
        return -(control(c, y, h, y, 0.0, 0.0).v - control(c, y, -h, y, 0.0, 0.0).v) / (2 * h)

    for y in (0.0, 0.05, 0.09, 0.1):
        q = 1 + control(cp, y, 0.0, y, 0.0, 0.0).x ** 2
        Hn = cp.R_n * cp.m_n * cp.L / (cp.kf_n * math.pi * q)
        assert gain(cp, y) == pytest.approx((k + Hn * cp.S) * math.pi / cp.L * q, rel=1e-7)
        assert gain(base, y) == pytest.approx(k + cp.R_n * cp.m_n / cp.kf_n * cp.S, rel=1e-7)
    # 1 mm from the bound x = 64: the gain is 4e4 times the baseline's
    assert gain(cp, 0.1) / gain(base, 0.1) > 4e4


def test_h_stable_is_the_zero_order_hold_limit_of_the_velocity_loop():
    """h_stable = ln((b + a)/(b - a))/a, a = Cn/Hn, b = (Kv + gamma rho^2)/Hn + S: the step
    at which the held loop's multiplier exp(-a h) - (b/a)(1 - exp(-a h)) reaches -1."""
    cp = ControllerParams(**_ODD)
    for state in _STATES:
        *_, H, C, _, rho = _by_hand(cp, *state)
        a, b = C / H, (cp.Kv + cp.gamma * rho**2) / H + cp.S
        hs = control(cp, *state).h_stable
        assert hs == pytest.approx(math.log((b + a) / (b - a)) / a, rel=1e-12)

        def multiplier(h, a=a, b=b):
            return math.exp(-a * h) - b / a * (1 - math.exp(-a * h))

        assert multiplier(hs) == pytest.approx(-1.0, abs=1e-9)
        assert abs(multiplier(0.9 * hs)) < 1 < abs(multiplier(1.1 * hs))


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


@pytest.mark.parametrize("kind", list(TrajectoryKind))
def test_reference_derivatives_match_finite_differences(kind):
    ref = Trajectory(kind, amplitude=0.1, omega=0.25, offset=0.01, t0=0.5, rise_time=0.2)
    h = 1e-5
    for t in (0.55, 0.6, 0.65, 3.0):
        y, yd, ydd = ref.evaluate(t)
        ym, yp = ref.evaluate(t - h)[0], ref.evaluate(t + h)[0]
        assert yd == pytest.approx((yp - ym) / (2 * h), abs=1e-7)
        assert ydd == pytest.approx((yp - 2 * y + ym) / h**2, abs=1e-3)
    assert ref.evaluate(0.0) == (0.01, 0.0, 0.0)


def test_smooth_step_is_c2_at_both_ends():
    ref = Trajectory(TrajectoryKind.SMOOTH_STEP, amplitude=0.1, t0=1.0, rise_time=0.5)
    for t in (1.0, 1.5):
        _, yd, ydd = ref.evaluate(t)
        assert abs(yd) < 1e-12 and abs(ydd) < 1e-12
    assert ref.evaluate(1.25)[0] == pytest.approx(0.05)
    assert ref.evaluate(2.0) == (0.1, 0.0, 0.0)


def test_paper_sine_references():
    for a in (0.1, 0.095):
        ref = Trajectory(TrajectoryKind.SINE, a, 0.25)
        assert ref.evaluate(2 * math.pi)[0] == pytest.approx(a)  # peak at t = 2 pi
        assert ref.extremes() == (-a, a)


def test_bad_reference_parameters():
    with pytest.raises(ParameterError, match="kind"):
        Trajectory(kind=7)  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="rise_time"):
        Trajectory(TrajectoryKind.SMOOTH_STEP, rise_time=0.0)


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
