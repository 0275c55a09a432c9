"""Tracking metrics of the paper (eq 46, 47) and the step-response ones, on sampled series."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class Metrics:
    """Scalar figures of one run; lengths in m, times in s, voltage in V."""

    y_max: float
    y_min: float
    maxe: float
    rmse: float
    overshoot: float
    settling_time: float
    time_outside_bounds: float
    v_peak: float

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def settling_time(t: np.ndarray, e: np.ndarray, band: float) -> float:
    """First time after which |e| stays within ``band`` to the end (nan if never)."""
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


def compute_metrics(
    t: np.ndarray,
    y: np.ndarray,
    y_ref: np.ndarray,
    v: np.ndarray,
    y_min: float,
    y_max: float,
    settle_band: float | None = None,
) -> Metrics:
    """MAXE = max|e_i| (eq 46), RMSE = sqrt(mean e_i^2) (eq 47), with e = y - y_ref.

    Overshoot is how far y goes above the highest reference value (m);
    the settling band defaults to 2 % of the largest |y_ref| (at least 0.1 mm).
    Samples should be equally spaced for RMSE to mean what eq (47) means.
    """
    e = y - y_ref
    if settle_band is None:
        settle_band = max(0.02 * float(np.max(np.abs(y_ref))), 1e-4)
    return Metrics(
        y_max=float(np.max(y)),
        y_min=float(np.min(y)),
        maxe=float(np.max(np.abs(e))),
        rmse=float(np.sqrt(np.mean(e * e))),
        overshoot=max(0.0, float(np.max(y) - np.max(y_ref))),
        settling_time=settling_time(t, e, settle_band),
        time_outside_bounds=time_outside(t, y, y_min, y_max),
        v_peak=float(np.max(np.abs(v))),
    )
