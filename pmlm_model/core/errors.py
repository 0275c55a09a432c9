"""Exceptions raised by the core. Each message names the quantity at fault."""


class PMLMError(ValueError):
    """Base class of every error the core raises on bad input or state."""


class ParameterError(PMLMError):
    """A parameter is out of its valid range; ``field`` names it."""

    def __init__(self, field: str, value: object, expected: str) -> None:
        self.field = field
        self.value = value
        super().__init__(f"parameter {field} = {value!r} is invalid: expected {expected}")


class MassError(PMLMError):
    """The time-varying mass m(t) = m + dM(t) is not positive at time ``t``."""

    def __init__(self, t: float, m_t: float) -> None:
        self.t = t
        self.m_t = m_t
        super().__init__(
            f"mass m(t) = {m_t!r} kg is not positive at t = {t!r} s "
            "(m + dm_amp*sin(dm_freq*t) must stay > 0; reduce dm_amp or the run length)"
        )


class BoundError(PMLMError):
    """A position lies outside the open interval (y_min, y_max)."""

    def __init__(self, name: str, value: float, y_min: float, y_max: float) -> None:
        self.name = name
        self.value = value
        self.y_min = y_min
        self.y_max = y_max
        super().__init__(
            f"{name} = {value!r} m is outside the open interval "
            f"(y_min, y_max) = ({y_min!r}, {y_max!r}) m"
        )
