"""The tan state transformation, eq (8)-(12), both ways.

x = tan(pi (y - y_min)/L - pi/2) maps the open interval (y_min, y_max) onto the
real line. Near the bounds the angle is computed from the distance to the
nearer bound, so that the map keeps full relative precision there.
"""

from __future__ import annotations

import math

from .errors import BoundError


def to_x(y: float, y_min: float, y_max: float, name: str = "y") -> float:
    """Transformed position x = tan(pi (y - y_min)/L - pi/2), eq (8)/(9).

    Raises BoundError naming ``name`` if y is not strictly inside (y_min, y_max).
    """
    if not y_min < y < y_max:
        raise BoundError(name, y, y_min, y_max)
    L = y_max - y_min
    mid = 0.5 * (y_min + y_max)
    if y <= mid - 0.25 * L:
        return -1.0 / math.tan(math.pi * (y - y_min) / L)
    if y >= mid + 0.25 * L:
        return 1.0 / math.tan(math.pi * (y_max - y) / L)
    return math.tan(math.pi * (y - mid) / L)


def to_y(x: float, y_min: float, y_max: float) -> float:
    """Inverse map y = (L/pi) atan(x) + (y_max + y_min)/2, eq (10)."""
    L = y_max - y_min
    if x > 1.0:
        return y_max - L / math.pi * math.atan(1.0 / x)
    if x < -1.0:
        return y_min - L / math.pi * math.atan(1.0 / x)
    return 0.5 * (y_min + y_max) + L / math.pi * math.atan(x)


def vel_to_x(x: float, y_dot: float, y_min: float, y_max: float) -> float:
    """Transformed velocity xd = (pi/L)(1 + x^2) yd, the inverse of eq (11)."""
    return math.pi / (y_max - y_min) * (1.0 + x * x) * y_dot


def vel_to_y(x: float, x_dot: float, y_min: float, y_max: float) -> float:
    """Velocity yd = (L/pi) xd / (1 + x^2), eq (11)."""
    return (y_max - y_min) / math.pi * x_dot / (1.0 + x * x)


def accel_to_x(
    x: float, x_dot: float, y_dot: float, y_ddot: float, y_min: float, y_max: float
) -> float:
    """Transformed acceleration xdd = (pi/L)((1 + x^2) ydd + 2 x xd yd), from eq (12)."""
    return math.pi / (y_max - y_min) * ((1.0 + x * x) * y_ddot + 2.0 * x * x_dot * y_dot)


def accel_to_y(x: float, x_dot: float, x_ddot: float, y_min: float, y_max: float) -> float:
    """Acceleration ydd = (L/pi)((1 + x^2) xdd - 2 x xd^2) / (1 + x^2)^2, eq (12)."""
    q = 1.0 + x * x
    return (y_max - y_min) / math.pi * (q * x_ddot - 2.0 * x * x_dot * x_dot) / (q * q)
