"""Run results: the recorded samples, the checks evaluated on them and the verdict line.

The co-simulation master and the monolithic reference both produce a RunResult,
so ``pmlm run`` and ``pmlm reference`` write the same files with the same columns
(outputs.py writes them).
"""

from __future__ import annotations

import math
import platform
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from ..analysis.metrics import Metrics, compute_metrics
from .errors import RunError

if TYPE_CHECKING:
    from .scenario import Scenario

#: The metrics written to summary.json (docs/design.md, section "Metrics").
METRIC_KEYS = ("y_max", "y_min", "maxe", "rmse", "overshoot", "settling_time",
               "time_outside_bounds", "v_peak")


@dataclass
class Check:
    """One requirement: ``value`` compared with ``limit``. ``passed`` is None when the
    check is not evaluated (a stopped run that has not broken it yet)."""

    name: str
    limit: Any
    value: Any
    passed: bool | None
    text: str = ""

    @property
    def status(self) -> str:
        """One of "passed", "failed", "not evaluated"."""
        return {True: "passed", False: "failed"}.get(self.passed, "not evaluated")


@dataclass
class RunResult:
    """Recorded time series (``columns`` name -> array, ``time`` first) and run facts."""

    scenario: Scenario
    kind: str  #: "cosimulation" or "reference"
    time: np.ndarray
    columns: dict[str, np.ndarray]
    units: dict[str, str]
    steps: int
    wall_time_s: float
    algorithm: str
    step: float | None
    t_end: float
    error: RunError | None = None
    #: aggregated FMU warnings and errors (fmi.LogEntry.as_dict), a handful per run
    warnings: list[dict[str, Any]] = field(default_factory=list)
    extremes: tuple[float, float] | None = None  #: min/max of the bound signal over every step
    extra: dict[str, Any] = field(default_factory=dict)
    metrics: Metrics | None = None
    checks: list[Check] = field(default_factory=list)

    @property
    def completed(self) -> bool:
        """True if the run reached its stop time without an error."""
        return self.error is None

    @property
    def passed(self) -> bool:
        """True if the run completed and every check passed."""
        return self.completed and all(c.passed for c in self.checks)


def _fmt(x: float) -> str:
    return f"{x * 1e3:.3f} mm"


#: Checks on a maximum over the run: a stopped run that already broke one fails it.
_RUNNING_MAX = ("y_max", "y_min", "reference_dy", "maxe")


def _stopped(check: Check) -> Check:
    """A check of a run that stopped early: failed if the samples so far already break it
    (a running maximum cannot recover), else not evaluated (the rest never ran)."""
    if check.name in _RUNNING_MAX and check.passed is False:
        return check
    return replace(check, passed=None,
                   text=f"not evaluated (the run stopped): {check.text}")


def evaluate(result: RunResult) -> RunResult:
    """Compute the metrics and the checks of ``result`` (in place; returns it). After a
    run that stopped early only "completed" and the checks already broken are decided;
    the others are not evaluated (Check.passed None)."""
    sc, ch = result.scenario, result.scenario.checks
    checks: list[Check] = []
    stop = sc.experiment.stop
    checks.append(Check(
        "completed", stop, result.t_end, result.completed,
        "ran to the stop time" if result.completed else f"stopped at t = {result.t_end:.6g} s: "
        f"{result.error}",
    ))
    y = result.columns.get(ch.signal) if ch.signal else None
    yr = result.columns.get(ch.trajectory) if ch.trajectory else None
    if y is not None and yr is not None and y.size:
        v = result.columns.get(ch.voltage, np.zeros_like(y)) if ch.voltage else np.zeros_like(y)
        lo, hi = ch.y_bounds or (-math.inf, math.inf)
        finite = np.isfinite(y)
        m = compute_metrics(result.time[finite], y[finite], yr[finite], v[finite], lo, hi)
        if result.extremes is not None:
            m = replace(m, y_min=min(m.y_min, result.extremes[0]),
                        y_max=max(m.y_max, result.extremes[1]))
        result.metrics = m
        if ch.y_bounds is not None:
            checks.append(Check("y_max", hi, m.y_max, m.y_max < hi,
                                f"y_max = {_fmt(m.y_max)} < {_fmt(hi)}"))
            checks.append(Check("y_min", lo, m.y_min, m.y_min > lo,
                                f"y_min = {_fmt(m.y_min)} > {_fmt(lo)}"))
        if ch.max_dy is not None:
            dy = result.extra.get("reference_max_abs_dy", math.nan)
            checks.append(Check("reference_dy", ch.max_dy, dy,
                                bool(math.isfinite(dy) and dy <= ch.max_dy),
                                f"max |dy| against the monolithic reference = {dy:.3g} m "
                                f"<= {ch.max_dy:.3g} m"))
        for name in ("maxe", "rmse", "settling_time"):
            limit = getattr(ch, name)
            if limit is None:
                continue
            value = getattr(m, name)
            ok = bool(math.isfinite(value) and value <= limit)
            checks.append(Check(name, limit, value, ok, f"{name} = {value:.6g} <= {limit:.6g}"))
    if not result.completed:
        checks = checks[:1] + [_stopped(c) for c in checks[1:]]
    result.checks = checks
    return result


def json_number(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def versions() -> dict[str, str]:
    """Versions of the project, fmpy, pythonfmu, numpy and Python."""
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for key, dist in (("pmlm_model", "pmlm-model"), ("fmpy", "fmpy"),
                      ("pythonfmu", "pythonfmu"), ("numpy", "numpy")):
        try:
            out[key] = version(dist)
        except PackageNotFoundError:
            out[key] = "not installed"
    out["python"] = platform.python_version()
    return out


def message_lines(result: RunResult) -> list[str]:
    """The aggregated FMU warnings of a run, one console line each (errors are in the
    verdict line)."""
    out = []
    for w in result.warnings:
        if w["status"] != "warning":
            continue
        when = "" if w.get("first_time") is None else (
            f" from t = {w['first_time']:.6g} to {w['last_time']:.6g} s")
        worst = w.get("worst_step_over_h_stable")
        worst_text = "" if worst is None else f", worst step/h_stable = {worst:.3g}"
        note = f" [expected: {w['why_expected']}]" if w.get("why_expected") else ""
        out.append(f"  {w['status']} x{w['count']} {w['instance']}{when}{worst_text}: "
                   f"{w['last_message']}{note}")
    return out


def verdict_line(result: RunResult) -> str:
    """One line for the terminal: PASS/FAIL, name, key figures, why."""
    word = "PASS" if result.passed else "FAIL"
    parts = [f"{word} {result.scenario.name}"]
    m = result.metrics
    if m is not None:
        parts.append(f"y [{m.y_min*1e3:.2f}, {m.y_max*1e3:.2f}] mm  MAXE {m.maxe*1e3:.3f} mm  "
                     f"RMSE {m.rmse*1e3:.3f} mm")
    parts.append(f"{result.steps} steps  {result.wall_time_s:.2f} s")
    failed = [c.text for c in result.checks if c.passed is False and c.name != "completed"]
    if result.error is not None:
        failed.insert(0, f"error: {result.error}")
    if failed:
        parts.append("failed: " + "; ".join(failed))
    if result.scenario.known_issue and not result.passed:
        parts.append(f"known issue: {result.scenario.known_issue}")
    return "  |  ".join(parts)
