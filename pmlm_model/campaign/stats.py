"""How sure a campaign is: bounds on a violation probability, margin quantiles, histograms.

A campaign of N independent samples in which k violated the bound estimates the
probability p that one drawn sample violates it. The exact (Clopper-Pearson)
one-sided bounds at confidence c are the Beta quantiles

    upper(k, N) = Beta^-1(c; k + 1, N - k)    (1 if k = N)
    lower(k, N) = Beta^-1(1 - c; k, N - k + 1)  (0 if k = 0)

so that P(p <= upper) >= c whatever p. With k = 0, upper = 1 - (1 - c)^(1/N), about
3/N at c = 95 % (the "rule of three"). The bound is on the draws of the [campaign]
table, not on uncertainty outside it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

#: Confidence of the one-sided bounds.
CONFIDENCE = 0.95
#: Quantiles reported for the margin (as fractions).
MARGIN_QUANTILES = (0.0, 0.01, 0.05, 0.25, 0.5, 0.75, 0.95, 1.0)


def _check(k: int, n: int, confidence: float) -> None:
    if not (isinstance(n, int) and n >= 1 and isinstance(k, int) and 0 <= k <= n):
        raise ValueError(f"need integers 0 <= k <= n, n >= 1 (got k = {k}, n = {n})")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")


def upper_bound(k: int, n: int, confidence: float = CONFIDENCE) -> float:
    """One-sided Clopper-Pearson upper bound on p from k events in n trials."""
    _check(k, n, confidence)
    if k == n:
        return 1.0
    if k == 0:  # closed form, exact: (1 - p)^n = 1 - confidence
        return -math.expm1(math.log1p(-confidence) / n)
    from scipy.stats import beta

    return float(beta.ppf(confidence, k + 1, n - k))


def lower_bound(k: int, n: int, confidence: float = CONFIDENCE) -> float:
    """One-sided Clopper-Pearson lower bound on p from k events in n trials."""
    _check(k, n, confidence)
    if k == 0:
        return 0.0
    if k == n:
        return (1.0 - confidence) ** (1.0 / n)
    from scipy.stats import beta

    return float(beta.ppf(1.0 - confidence, k, n - k + 1))


def proportion(k: int, n: int, confidence: float = CONFIDENCE) -> dict[str, Any]:
    """k of n with the share and both one-sided bounds (JSON-safe)."""
    return {"k": k, "n": n, "share": k / n, "confidence": confidence,
            "upper": upper_bound(k, n, confidence), "lower": lower_bound(k, n, confidence)}


def quantiles(values: Any, qs: tuple[float, ...] = MARGIN_QUANTILES) -> dict[str, float | None]:
    """``q<percent>`` -> quantile of the finite values (None if there are none)."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    keys = [f"q{100 * q:g}" for q in qs]
    if v.size == 0:
        return dict.fromkeys(keys)
    return {key: float(np.quantile(v, q)) for key, q in zip(keys, qs)}


def histogram(values: Any, bins: int = 30, edges: Any = None) -> dict[str, list]:
    """Counts of the finite values over ``edges`` (default: ``bins`` equal bins)."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if edges is None:
        if v.size == 0:
            return {"edges": [], "counts": []}
        lo, hi = float(v.min()), float(v.max())
        if hi == lo:
            lo, hi = lo - 0.5 * max(abs(lo), 1e-9), hi + 0.5 * max(abs(hi), 1e-9)
        edges = np.linspace(lo, hi, bins + 1)
    counts, edges = np.histogram(v, bins=np.asarray(edges, dtype=float))
    return {"edges": [float(e) for e in edges], "counts": [int(c) for c in counts]}


def common_edges(*arrays: Any, bins: int = 30) -> np.ndarray:
    """Equal bins over the finite values of all arrays (for overlaid histograms)."""
    vals = np.concatenate([np.asarray(a, dtype=float).ravel() for a in arrays])
    vals = vals[np.isfinite(vals)]
    if vals.size == 0:
        return np.linspace(0.0, 1.0, bins + 1)
    lo, hi = float(vals.min()), float(vals.max())
    if hi == lo:
        lo, hi = lo - 0.5 * max(abs(lo), 1e-9), hi + 0.5 * max(abs(hi), 1e-9)
    return np.linspace(lo, hi, bins + 1)


def bound_summary(rows: list[dict[str, Any]], confidence: float = CONFIDENCE
                  ) -> dict[str, Any]:
    """Violations of the bound in a campaign's rows, with their one-sided bounds.

    ``violated``: a completed sample whose margin is <= 0, or an incomplete one whose
    recorded part already left the bound. ``not_shown_inside``: every sample not shown
    to stay inside (violated, or stopped early, or without a margin): the conservative
    count, which the bound is computed on as well.
    """
    n = len(rows)
    violated = [r.get("sample", i) for i, r in enumerate(rows)
                if isinstance(r.get("margin"), float) and r["margin"] <= 0.0]
    inside = [i for i, r in enumerate(rows) if r.get("completed") and
              isinstance(r.get("margin"), float) and r["margin"] > 0.0]
    out: dict[str, Any] = {"samples": n, "violating_samples": violated}
    if n:
        out["violations"] = proportion(len(violated), n, confidence)
        out["not_shown_inside"] = proportion(n - len(inside), n, confidence)
    return out
