"""State transformation eq (8)-(12): round trips, derivative maps, bound errors."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pmlm_model.core import BoundError, accel_to_x, accel_to_y, to_x, to_y, vel_to_x, vel_to_y

bounds = st.tuples(
    st.floats(-10.0, 10.0, allow_nan=False), st.floats(1e-3, 20.0, allow_nan=False)
).map(lambda a: (a[0], a[0] + a[1]))


@settings(max_examples=300, deadline=None)
@given(bounds, st.floats(0.0, 1.0, exclude_min=True, exclude_max=True))
def test_round_trip_across_the_interval(b, u):
    y_min, y_max = b
    y = y_min + u * (y_max - y_min)
    if not y_min < y < y_max:
        return
    y_back = to_y(to_x(y, y_min, y_max), y_min, y_max)
    scale = max(abs(y), y_max - y_min)
    assert abs(y_back - y) <= 1e-12 * scale


@pytest.mark.parametrize("side", [-1, 1])
@pytest.mark.parametrize("gap", [1e-9, 1e-12, 1e-6, 1e-3])
def test_round_trip_next_to_the_bounds(side, gap):
    y_min, y_max = -0.101, 0.101
    y = y_max - gap if side > 0 else y_min + gap
    x = to_x(y, y_min, y_max)
    assert math.copysign(1.0, x) == side and abs(x) > 1.0
    assert abs(to_y(x, y_min, y_max) - y) <= 1e-12 * abs(y)
    # distance to the bound itself is kept to relative precision
    d_back = (y_max - to_y(x, y_min, y_max)) if side > 0 else (to_y(x, y_min, y_max) - y_min)
    assert d_back == pytest.approx(gap, rel=1e-6)


def test_centre_maps_to_zero_and_is_monotone():
    assert to_x(0.0, -0.101, 0.101) == 0.0
    ys = [-0.1 + 0.01 * i for i in range(21)]
    xs = [to_x(y, -0.101, 0.101) for y in ys]
    assert all(a < b for a, b in zip(xs, xs[1:]))


@settings(max_examples=200, deadline=None)
@given(
    bounds,
    st.floats(0.02, 0.98),
    st.floats(-5.0, 5.0, allow_nan=False),
    st.floats(-50.0, 50.0, allow_nan=False),
)
def test_velocity_and_acceleration_maps_match_finite_differences(b, u, yd, ydd):
    """Along y(t) = y + yd t + ydd t^2/2, x(t) has xd, xdd given by the maps."""
    y_min, y_max = b
    L = y_max - y_min
    y0 = y_min + u * L
    yd, ydd = yd * L, ydd * L
    dist = min(y0 - y_min, y_max - y0)  # the step stays far inside the interval
    h = 1e-3 * dist / (abs(yd) + math.sqrt(abs(ydd) * dist) + 1e-3 * L)

    def x_at(t):
        return to_x(y0 + yd * t + 0.5 * ydd * t * t, y_min, y_max)

    x0 = x_at(0.0)
    q = 1.0 + x0 * x0
    xd = vel_to_x(x0, yd, y_min, y_max)
    xdd = accel_to_x(x0, xd, yd, ydd, y_min, y_max)
    fd1 = (x_at(h) - x_at(-h)) / (2 * h)
    fd2 = (x_at(h) - 2 * x0 + x_at(-h)) / (h * h)
    scale1 = (math.pi / L) * q * (abs(yd) + 1e-3 * L)
    scale2 = (math.pi / L) * q * (abs(ydd) + yd * yd / dist + 1e-3 * L)
    assert abs(fd1 - xd) <= 1e-5 * scale1
    assert abs(fd2 - xdd) <= 1e-4 * scale2 + 1e-13 * abs(x0) / (h * h)
    # and back: the y-maps invert the x-maps
    assert vel_to_y(x0, xd, y_min, y_max) == pytest.approx(yd, rel=1e-12, abs=1e-15 * L)
    assert accel_to_y(x0, xd, xdd, y_min, y_max) == pytest.approx(ydd, rel=1e-9, abs=1e-9 * L)


@pytest.mark.parametrize("y", [0.101, -0.101, 0.2, -1.0, math.nan, math.inf])
def test_outside_the_open_interval_is_an_error_naming_y_and_bounds(y):
    with pytest.raises(BoundError) as exc:
        to_x(y, -0.101, 0.101)
    msg = str(exc.value)
    assert "y = " in msg and "-0.101" in msg and "0.101" in msg


def test_bound_error_names_the_quantity():
    with pytest.raises(BoundError, match="y_ref = 0.5"):
        to_x(0.5, -0.101, 0.101, "y_ref")
