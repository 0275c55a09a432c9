"""Tracking metrics of the paper (eq 46, 47), the step-response ones and the paper's claims
(bound kept with a margin, ultimate error), on sampled series.

The ultimate error has one definition, ``ultimate_error`` below: max |e| over the final
window [start, end] of the run, by default its last FINAL_FRACTION. ``pmlm run`` (summary.json
``ultimate_error``) and the campaigns and sweeps (samples.csv ``ultimate_error``) use it;
the guarantee measures its error over the same default window.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

#: The final window of the ultimate error: the last 20 % of the run (as the guarantee's).
FINAL_FRACTION = 0.2


@dataclass(frozen=True)
class Metrics:
    """Scalar figures of one run; lengths in m, times in s, voltage in V."""

    y_max: float
    y_min: float
    maxe: float
    rmse: float
    overshoot: float
    #: seconds from the run's start after which |e| stays within the settling band
    settling_time: float
    time_outside_bounds: float
    v_peak: float
    #: distance of y to the nearest bound (m), negative if y crossed one; inf without bounds
    bound_margin: float = float("inf")
    #: max |e| for t >= start + settling_time (nan if it never settles)
    error_after_settling: float = float("nan")
    #: the ultimate error: max |e| over the final window [final_window_start, end]
    ultimate_error: float = float("nan")
    final_window_start: float = float("nan")

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def settled_at(t: np.ndarray, e: np.ndarray, band: float) -> float:
    """The first recorded time after which |e| stays within ``band`` to the end (nan if
    never)."""
    outside = np.flatnonzero(np.abs(e) > band)
    if outside.size == 0:
        return float(t[0])
    last = outside[-1]
    if last + 1 >= t.size:
        return float("nan")
    return float(t[last + 1])


def time_outside(t: np.ndarray, y: np.ndarray, y_min: float, y_max: float) -> float:
    """Total time with y outside the closed interval [y_min, y_max] (sample-and-hold)."""
    if t.size < 2:
        return 0.0
    out = (y[:-1] <= y_min) | (y[:-1] >= y_max)
    return float(np.sum(np.diff(t)[out]))


def bound_margin(y_min: float, y_max: float, lo: float, hi: float) -> float:
    """Distance of [y_min, y_max] to the nearest of the bounds (lo, hi); negative if outside."""
    return float(min(hi - y_max, y_min - lo))


def window_maxe(t: np.ndarray, e: np.ndarray, start: float) -> float:
    """max |e| over the samples with t >= start (nan if there are none)."""
    sel = t >= start
    return float(np.max(np.abs(e[sel]))) if np.isfinite(start) and sel.any() else float("nan")


def final_window_start(t: np.ndarray, final_window: float | None = None,
                       start: float | None = None) -> float:
    """Start of the final window: ``start`` if given (a campaign's ``settle``), else
    ``final_window`` seconds before the end, by default the last FINAL_FRACTION of the run;
    clipped to the run."""
    t0, t1 = float(t[0]), float(t[-1])
    if start is not None:
        return min(max(t0, float(start)), t1)
    length = FINAL_FRACTION * (t1 - t0) if final_window is None else final_window
    return max(t0, t1 - length)


def ultimate_error(t: np.ndarray, e: np.ndarray, final_window: float | None = None,
                   start: float | None = None) -> tuple[float, float]:
    """The ultimate error (the paper's "error within +-0.02 mm"): (max |e| over the final
    window, the window's start), the window as ``final_window_start`` gives it."""
    first = final_window_start(t, final_window, start)
    return window_maxe(t, e, first), first


def compute_metrics(
    t: np.ndarray,
    y: np.ndarray,
    y_ref: np.ndarray,
    v: np.ndarray,
    y_min: float,
    y_max: float,
    settle_band: float | None = None,
    final_window: float | None = None,
    start: float | None = None,
) -> Metrics:
    """MAXE = max|e_i| (eq 46), RMSE = sqrt(mean e_i^2) (eq 47), with e = y - y_ref.

    Overshoot is how far y goes above the highest reference value (m);
    the settling band defaults to 2 % of the largest |y_ref| (at least 0.1 mm).
    The ultimate error (the paper's "error within +-0.02 mm") is max |e| over the final
    window, ``final_window`` seconds long (default: the last 20 % of the run); the settling
    time is counted from ``start``, the run's start (default: the first sample's time),
    and the error after settling is max |e| from then on.
    Samples should be equally spaced for RMSE to mean what eq (47) means.
    """
    e = y - y_ref
    if settle_band is None:
        settle_band = max(0.02 * float(np.max(np.abs(y_ref))), 1e-4)
    settled = settled_at(t, e, settle_band)  # a time stamp; the settling time counts
    t0 = float(t[0]) if start is None else float(start)  # from the run's start
    ultimate, start = ultimate_error(t, e, final_window)
    hi_y, lo_y = float(np.max(y)), float(np.min(y))
    return Metrics(
        y_max=hi_y,
        y_min=lo_y,
        maxe=float(np.max(np.abs(e))),
        rmse=float(np.sqrt(np.mean(e * e))),
        overshoot=max(0.0, float(np.max(y) - np.max(y_ref))),
        settling_time=settled - t0,
        time_outside_bounds=time_outside(t, y, y_min, y_max),
        v_peak=float(np.max(np.abs(v))),
        bound_margin=bound_margin(lo_y, hi_y, y_min, y_max),
        error_after_settling=window_maxe(t, e, settled),
        ultimate_error=ultimate,
        final_window_start=start,
    )
