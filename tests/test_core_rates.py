"""Linearly varying plant inputs (core.Ramp) and the analytic output rates of the plant and
the controller (core.plant_rates, core.control_rates) that the second-order coupling uses."""

from __future__ import annotations

import math
import random

import pytest

from pmlm_model.core import (
    RK4,
    RODAS3,
    ControllerParams,
    PlantParams,
    PlantState,
    acceleration,
    control,
    control_rates,
    friction_force,
    integrate_adaptive,
    mass,
    plant_rates,
    plant_step,
    ripple_force,
)

P = PlantParams(dm_amp=5.0, dm_freq=0.01)
S0 = PlantState(0.3, 0.01, 0.05)
V, F, V_DOT, F_DOT, DT = 10.0, 0.5, 400.0, -30.0, 2e-3


def _fine(n: int = 4000) -> PlantState:
    """The ramp by n held sub-steps, each at the inputs of its midpoint (O(1/n^2))."""
    s, h = S0, DT / n
    for k in range(n):
        mid = (k + 0.5) * h
        s, _ = integrate_adaptive(P, s, V + V_DOT * mid, F + F_DOT * mid, h, 1e-3,
                                  1e-12, 1e-14, 1e-12)
    return s


@pytest.fixture(scope="module")
def fine() -> PlantState:
    return _fine()


@pytest.mark.parametrize("integrator", [RODAS3, RK4])
def test_plant_step_follows_linearly_varying_inputs(fine, integrator) -> None:
    new, _ = plant_step(P, S0, V, F, DT, 5e-6 if integrator == RK4 else 1e-3, integrator,
                        1e-10, None, V_DOT, F_DOT)
    held, _ = plant_step(P, S0, V, F, DT, 1e-3, RODAS3, 1e-10)
    assert new.t == S0.t + DT
    # the ramp is followed to ~1e-11 m/s; holding v and F_ext misses it by ~6e-5 m/s
    assert abs(new.y_dot - fine.y_dot) < 1e-9 < 1e-6 < abs(held.y_dot - fine.y_dot)
    assert abs(new.y - fine.y) < 1e-12


@pytest.mark.parametrize("integrator", [RODAS3, RK4])
def test_zero_rates_hold_the_inputs(integrator) -> None:
    """Rates 0 (the FMU's default) take the held path: the same floats as without them."""
    args = (P, S0, V, F, DT, 1e-3, integrator, 1e-8, 2e-4)
    assert plant_step(*args, 0.0, 0.0) == plant_step(*args)


def _fd(f, x: list[float], dx: list[float], h: float = 1e-7) -> list[float]:
    up = f([a + h * b for a, b in zip(x, dx)])
    dn = f([a - h * b for a, b in zip(x, dx)])
    return [(a - b) / (2 * h) for a, b in zip(up, dn)]


def _close(a: list[float], b: list[float], rel: float = 1e-6) -> bool:
    return all(abs(p - q) <= rel * (abs(p) + abs(q)) + 1e-9 for p, q in zip(a, b))


@pytest.mark.parametrize("constrained", [True, False])
def test_control_rates_are_the_derivative_of_the_control_law(constrained) -> None:
    """Along a path u(t) = u0 + t du of the five inputs, every output's rate against a
    central difference of ``core.control`` (the controller FMU's output derivatives)."""
    cp = ControllerParams(constrained=constrained, Kp=100.0)
    rnd = random.Random(7)
    for _ in range(20):
        u = [rnd.uniform(-0.095, 0.095), rnd.uniform(-0.5, 0.5), rnd.uniform(-0.095, 0.095),
             rnd.uniform(-0.3, 0.3), rnd.uniform(-2.0, 2.0)]
        du = [rnd.uniform(-1, 1), rnd.uniform(-20, 20), rnd.uniform(-1, 1),
              rnd.uniform(-3, 3), rnd.uniform(-30, 30)]
        analytic = list(control_rates(cp, *u, *du))
        numeric = _fd(lambda x: list(control(cp, *x)), u, du)
        assert _close(analytic, numeric, 1e-5), (u, du, analytic, numeric)
        # given control's output at the point (what the FMU has), the same numbers
        assert list(control_rates(cp, *u, *du, base=control(cp, *u))) == analytic


def test_control_rate_is_zero_at_the_voltage_limit() -> None:
    cp = ControllerParams(constrained=True, Kp=100.0, v_max=5.0)
    u, du = [0.05, 0.1, 0.0, 0.0, 0.0], [0.1, 3.0, 0.0, 0.0, 0.0]
    out = control(cp, *u)
    assert out.v == -5.0 and out.tau < -5.0
    rates = control_rates(cp, *u, *du)
    assert rates.v == 0.0 and rates.tau != 0.0
    assert control_rates(cp, *u, *du, base=out) == rates


def test_plant_rates_are_the_derivative_of_the_outputs() -> None:
    """y', y_dot', y_ddot', F_fric', F_ripple', m' at a state with the inputs ramping."""
    t, y, yd, v, f = 0.3, 0.01, 0.02, 12.0, 0.5

    def outputs(x: list[float]) -> list[float]:
        (s,) = x
        a = acceleration(P, t, y, yd, v, f)
        yy, yyd = y + s * yd, yd + s * a
        return [yy, yyd, acceleration(P, t + s, yy, yyd, v + V_DOT * s, f + F_DOT * s),
                friction_force(P, yyd), ripple_force(P, yy), mass(P, t + s)]

    analytic = list(plant_rates(P, t, y, yd, v, f, V_DOT, F_DOT))
    assert _close(analytic, _fd(outputs, [0.0], [1.0], 1e-8), 1e-6)
    assert analytic[:2] == [yd, acceleration(P, t, y, yd, v, f)]
    assert math.isclose(analytic[5], P.dm_amp * P.dm_freq * math.cos(P.dm_freq * t))
