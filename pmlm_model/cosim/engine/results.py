"""Run results: the recorded samples, the checks evaluated on them and the verdict line.

The co-simulation master and the monolithic reference both produce a RunResult,
so ``pmlm run`` and ``pmlm reference`` write the same files with the same columns
(run_files.py writes them).
"""

from __future__ import annotations

import math
import platform
import re
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from ...analysis.metrics import Metrics, bound_margin, compute_metrics
from ..errors import RunFailure

if TYPE_CHECKING:
    from ..scenario.scenario_file import Scenario

#: The metrics written to summary.json (docs/design.md, section "Metrics").
METRIC_KEYS = ("y_max", "y_min", "maxe", "rmse", "overshoot", "settling_time",
               "time_outside_bounds", "v_peak", "bound_margin", "ultimate_error",
               "error_after_settling", "final_window_start")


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
    error: RunFailure | None = None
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


def _err(x: float) -> str:
    """An error in mm, with the digits that matter for small ones (0.0398 mm, 0.000912 mm)."""
    mm = abs(x) * 1e3
    return f"{x * 1e3:.3f} mm" if mm >= 0.1 or mm == 0 else f"{x * 1e3:.3g} mm"


def _limit_text(what: str, value: float, limit: float, show: Any) -> str:
    """'<what> <value>, within <limit>' or '<what> <value> exceeds <limit>': the finding."""
    if not math.isfinite(value):
        return f"{what}: no value (limit {show(limit)})"
    if value <= limit:
        return f"{what} {show(value)}, within {show(limit)}"
    return f"{what} {show(value)} exceeds {show(limit)}"


#: [checks] limit name -> (metric, how the finding reads, formatter)
_LIMITS = (
    ("maxe", "MAXE", _err),
    ("rmse", "RMSE", _err),
    ("settling_time", "settling time", lambda x: f"{x:.3f} s"),
    ("ultimate_error", "ultimate error", _err),
    ("error_after_settling", "error after settling", _err),
)


def _metric_check(name: str, what: str, show: Any, m: Metrics, limit: float) -> Check:
    value = getattr(m, name)
    ok = bool(math.isfinite(value) and value <= limit)
    if name == "ultimate_error":
        what = f"{what} (t >= {m.final_window_start:.6g} s)"
    if name in ("settling_time", "error_after_settling") and not math.isfinite(m.settling_time):
        text = f"{what}: the error never settles (limit {show(limit)})"
    else:
        text = _limit_text(what, value, limit, show)
    return Check(name, limit, value, ok, text)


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
        f"{error_text(result.error)}",
    ))
    y = result.columns.get(ch.signal) if ch.signal else None
    yr = result.columns.get(ch.trajectory) if ch.trajectory else None
    if y is not None and yr is not None and y.size:
        v = result.columns.get(ch.voltage, np.zeros_like(y)) if ch.voltage else np.zeros_like(y)
        lo, hi = ch.y_bounds or (-math.inf, math.inf)
        finite = np.isfinite(y)
        m = compute_metrics(result.time[finite], y[finite], yr[finite], v[finite], lo, hi,
                            final_window=ch.final_window, start=sc.experiment.start)
        if result.extremes is not None:
            y_min = min(m.y_min, result.extremes[0])
            y_max = max(m.y_max, result.extremes[1])
            m = replace(m, y_min=y_min, y_max=y_max,
                        bound_margin=bound_margin(y_min, y_max, lo, hi))
        result.metrics = m
        if ch.y_bounds is not None:
            checks.append(Check("y_max", hi, m.y_max, m.y_max < hi,
                                f"y_max {_fmt(m.y_max)}, below {_fmt(hi)}" if m.y_max < hi
                                else f"y_max {_fmt(m.y_max)} exceeds {_fmt(hi)}"))
            checks.append(Check("y_min", lo, m.y_min, m.y_min > lo,
                                f"y_min {_fmt(m.y_min)}, above {_fmt(lo)}" if m.y_min > lo
                                else f"y_min {_fmt(m.y_min)} is below {_fmt(lo)}"))
        if ch.max_dy is not None:
            dy = result.extra.get("reference_max_abs_dy", math.nan)
            checks.append(Check("reference_dy", ch.max_dy, dy,
                                bool(math.isfinite(dy) and dy <= ch.max_dy),
                                _limit_text("max |dy| against the monolithic reference", dy,
                                            ch.max_dy, lambda x: f"{x:.3g} m")))
        for name, what, show in _LIMITS:
            limit = getattr(ch, name)
            if limit is not None:
                checks.append(_metric_check(name, what, show, m, limit))
    if not result.completed:
        checks = checks[:1] + [_stopped(c) for c in checks[1:]]
    result.checks = checks
    return result


_FMU_PREFIX = re.compile(r"\S+ '[^']*' at t = \S+ s: ")


def error_text(error: RunFailure | None) -> str:
    """The error of a stopped run with one copy of each FMU message: the master's
    "instance: call returned status at t" once, each logged message without the FMU's
    own "Type 'instance' at t = ... s:" prefix, and no message that another one contains."""
    if error is None:
        return ""
    parts: list[str] = []
    for part in error.message.split(" | "):
        part = _FMU_PREFIX.sub("", part).strip()
        if part and part not in parts:
            parts.append(part)
    kept = [p for p in parts if not any(p != q and p in q for q in parts)]
    head = f"{error.instance}: {error.call} returned {error.status} at t = {error.time:.9g} s"
    return f"{head}: {'; '.join(kept)}" if kept else head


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


def _warning_line(w: dict[str, Any], algorithm: str) -> str:
    first, last = w.get("first_time"), w.get("last_time")
    if w.get("expected"):
        if w.get("worst_step_over_h_stable") is not None or "h_stable" in w.get("last_message", ""):
            span = ("" if first is None else f" at t = {first:.6g} s" if last == first
                    else f" for {last - first:.3g} s")
            return (f"  note: {w['instance']} step above h_stable{span}, as expected with "
                    f"the {algorithm} coupling")
        return f"  note: {w['instance']} x{w['count']}, expected: {w.get('why_expected', '')}"
    when = "" if first is None else (
        f" at t = {first:.6g} s" if last == first else f" from t = {first:.6g} to {last:.6g} s")
    worst = w.get("worst_step_over_h_stable")
    worst_text = "" if worst is None else f", worst step/h_stable = {worst:.3g}"
    text = _FMU_PREFIX.sub("", w.get("last_message", ""))
    return f"  warning x{w['count']} {w['instance']}{when}{worst_text}: {text}"


def message_lines(result: RunResult) -> list[str]:
    """The aggregated FMU warnings of a run, one console line each (errors are in the
    verdict line). An expected warning is a short note; its details stay in summary.json."""
    return [_warning_line(w, result.algorithm) for w in result.warnings
            if w["status"] == "warning"]


#: The metrics of the paper's claims, also written as junit.xml properties (SI units).
CLAIM_METRICS = ("bound_margin", "ultimate_error", "final_window_start", "error_after_settling",
                 "settling_time")


def claim_properties(result: RunResult) -> list[tuple[str, float]]:
    """(name, value) of the paper's claims as measured; finite values only."""
    m = result.metrics
    if m is None:
        return []
    return [(k, float(getattr(m, k))) for k in CLAIM_METRICS if math.isfinite(getattr(m, k))]


def claims_text(result: RunResult) -> list[str]:
    """What the paper claims, as measured: bound kept (margin), ultimate error, settling."""
    m, ch = result.metrics, result.scenario.checks
    if m is None or not result.completed:
        return []
    out = []
    if ch.y_bounds is not None:
        out.append(f"bounds kept, margin {_fmt(m.bound_margin)}" if m.bound_margin > 0
                   else f"bound crossed by {_fmt(-m.bound_margin)}")
    if math.isfinite(m.ultimate_error):
        out.append(f"ultimate error {_err(m.ultimate_error)} "
                   f"(t >= {m.final_window_start:.6g} s)")
    start = result.scenario.experiment.start
    if not math.isfinite(m.settling_time):
        out.append("never settles")
    elif start == 0:
        out.append(f"settled at {m.settling_time:.3f} s")
    else:  # the settling time counts from the start
        out.append(f"settled {m.settling_time:.3f} s after the start "
                   f"(t = {start + m.settling_time:.6g} s)")
    return out


def verdict_line(result: RunResult) -> str:
    """One line for the terminal: PASS/FAIL, name, the paper's claims, key figures, why."""
    word = "PASS" if result.passed else "FAIL"
    parts = [f"{word} {result.scenario.name}", *claims_text(result)]
    m = result.metrics
    if m is not None:
        parts.append(f"y [{m.y_min*1e3:.2f}, {m.y_max*1e3:.2f}] mm  MAXE {m.maxe*1e3:.3f} mm  "
                     f"RMSE {m.rmse*1e3:.3f} mm")
    parts.append(f"{result.steps} steps  {result.wall_time_s:.2f} s")
    failed = [c.text for c in result.checks if c.passed is False and c.name != "completed"]
    if result.error is not None:
        failed.insert(0, f"error: {error_text(result.error)}")
    if failed:
        parts.append("failed: " + "; ".join(failed))
    if result.scenario.known_issue and not result.passed:
        parts.append(f"known issue: {result.scenario.known_issue}")
    return "  |  ".join(parts)
