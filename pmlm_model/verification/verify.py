"""Verify FMUs against their expected outputs by the FMI Cross-Check rules, with fmpy.

``verify(path)`` takes an FMU (with its expected outputs, inputs and options), a cross-check
model directory (``<Model>/<Model>.fmu``, ``_ref.csv``: the expected outputs, ``_in.csv``,
``_ref.opt``) or
any tree of them. For each model it runs ``fmpy.simulate_fmu`` from StartTime to
StopTime with StepSize as the communication step and the ``_in.csv`` inputs, then
compares the outputs with fmpy's ``validate_result`` (a band of 10 % of each
expected signal's range; a variable fails when more than 10 % of the samples lie
outside it). It also reports, per variable, the largest |difference| against the
expected outputs, when it occurs, and the fraction of samples outside the band. In a
cross-check tree a model directory is first checked by fmpy's ``validate_test_fmu``.

It does not care where the FMU came from: ours, a rebuild, another exporter.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from ..cosim.output.output_folder import replace_file

__all__ = [
    "ModelResult",
    "VariableResult",
    "VerifyError",
    "VerifyReport",
    "find_models",
    "render",
    "verify",
    "verify_model",
    "write_junit",
]

#: fmpy's validate_result: a variable fails with more than this fraction of outliers.
MAX_OUTLIERS = 0.1


class VerifyError(ValueError):
    """The arguments do not name an FMU, a model directory or a tree holding any."""


@dataclass(frozen=True)
class VariableResult:
    """One expected variable: the largest deviation and the share outside fmpy's band."""

    name: str
    max_abs_diff: float
    at_time: float  #: when the largest deviation occurs (s)
    band: float  #: fmpy's vertical band half-width for this signal
    outside: float  #: fraction of the result's samples outside the band

    @property
    def passed(self) -> bool:
        return math.isfinite(self.max_abs_diff) and self.outside <= MAX_OUTLIERS


@dataclass
class ModelResult:
    """One FMU run against its expected outputs."""

    model: str
    fmu: Path
    problems: list[str] = field(default_factory=list)  #: files / layout (validate_test_fmu)
    error: str | None = None  #: the simulation failed
    verdict: str | None = None  #: fmpy validate_result's message (None: passed)
    variables: list[VariableResult] = field(default_factory=list)
    wall_time_s: float = 0.0

    @property
    def passed(self) -> bool:
        return (not self.problems and self.error is None and self.verdict is None
                and all(v.passed for v in self.variables))

    @property
    def failing(self) -> list[str]:
        """The variables that left the band."""
        return [v.name for v in self.variables if not v.passed]

    def message(self) -> str:
        """Why the model failed ('' if it passed)."""
        parts = list(self.problems)
        if self.error:
            parts.append(f"simulation failed: {self.error}")
        if self.verdict:
            parts.append(self.verdict)
        for v in self.variables:
            if not v.passed:
                parts.append(f"{v.name}: {100 * v.outside:.1f} % of the samples outside the "
                             f"band of +-{v.band:.3g} (max |difference| {v.max_abs_diff:.3g} "
                             f"at t = {v.at_time:.6g} s)")
        return "; ".join(parts)


@dataclass
class VerifyReport:
    """Every model verified, in order."""

    models: list[ModelResult]

    @property
    def passed(self) -> bool:
        return bool(self.models) and all(m.passed for m in self.models)


# -- discovery ----------------------------------------------------------------------


def _is_model_dir(d: Path) -> bool:
    return (d / f"{d.name}.fmu").is_file()


def find_models(root: str | Path) -> list[Path]:
    """Every cross-check model directory (``D/<D.name>.fmu``) at or under ``root``, sorted."""
    root = Path(root)
    if _is_model_dir(root):
        return [root]
    return sorted(d for d in root.rglob("*") if d.is_dir() and _is_model_dir(d))


def _layout(d: Path) -> tuple[str, str] | None:
    """(fmi_version, fmi_type) if ``d`` sits in the cross-check layout, else None.

    fmus/<version>/<type>/<platform>/<tool>/<tool version>/<model>
    """
    parts = d.resolve().parts
    if len(parts) >= 7 and parts[-7] == "fmus" and parts[-6] in ("1.0", "2.0", "3.0") \
            and parts[-5] in ("cs", "me"):
        return parts[-6], parts[-5]
    return None


# -- one model ----------------------------------------------------------------------


def _read_opt(path: Path) -> dict[str, float]:
    from fmpy.util import read_ref_opt_file

    return read_ref_opt_file(str(path))


def _opt_from_expected(expected: np.ndarray) -> dict[str, float]:
    """Options for expected outputs without a ``_ref.opt``: their time span and median
    spacing."""
    t = expected[expected.dtype.names[0]]
    dt = np.diff(t)
    dt = dt[dt > 0]
    return {"StartTime": float(t[0]), "StopTime": float(t[-1]),
            "StepSize": float(np.median(dt)) if dt.size else 0.0, "RelTol": 1e-4}


def _compare(result: np.ndarray, expected: np.ndarray, t0: float,
             t1: float) -> list[VariableResult]:
    from fmpy.cross_check import validate_signal

    t_res = result[result.dtype.names[0]]
    t_expected = expected[expected.dtype.names[0]]
    keep = np.concatenate(([True], np.diff(t_expected) > 0))
    window = (t_res >= t0) & (t_res <= t1)
    out = []
    for name in expected.dtype.names[1:]:
        if name not in result.dtype.names:
            out.append(VariableResult(name, math.inf, math.nan, math.nan, 1.0))
            continue
        y, y_expected = result[name].astype(float), expected[name].astype(float)
        with warnings.catch_warnings():  # fmpy imports scipy.ndimage.filters (deprecated)
            warnings.simplefilter("ignore", DeprecationWarning)
            _, _, _, outside = validate_signal(t=t_res, y=y, t_ref=t_expected, y_ref=y_expected,
                                               t_start=t0, t_stop=t1)
        diff = np.abs(y - np.interp(t_res, t_expected[keep], y_expected[keep]))
        diff = np.where(window, diff, 0.0)
        if diff.size and np.all(np.isfinite(diff)):
            i = int(np.argmax(diff))
            worst, when = float(diff[i]), float(t_res[i])
        else:
            worst, when = math.inf, math.nan
        out.append(VariableResult(name, worst, when, _band_width(y_expected, t_expected, t0, t1),
                                  float(np.mean(outside)) if outside.size else 1.0))
    return out


def _band_width(y_expected: np.ndarray, t_expected: np.ndarray, t0: float, t1: float) -> float:
    """fmpy's vertical half-width: 10 % of the range (of |value| or 0.5 if constant)."""
    keep = np.concatenate(([True], np.diff(t_expected) > 0))
    y = np.interp(np.linspace(t0, t1, 1000), t_expected[keep], y_expected[keep])
    lo, hi = float(np.min(y)), float(np.max(y))
    if lo == hi:
        return 0.5 if lo == 0 else abs(lo) * 0.1
    return (hi - lo) * 0.1


def verify_model(fmu: str | Path, expected: str | Path, inputs: str | Path | None = None,
                 opt: str | Path | None = None, model: str | None = None,
                 problems: list[str] | None = None, fmi_type: str | None = None) -> ModelResult:
    """Simulate one FMU with fmpy and compare it with ``expected`` (see the module docstring)."""
    from fmpy import read_model_description, simulate_fmu
    from fmpy.cross_check import validate_result
    from fmpy.cross_check.validate_vendor_repo import read_csv

    fmu = Path(fmu)
    res = ModelResult(model or fmu.stem, fmu, list(problems or []))
    wall = time.perf_counter()
    try:
        md = read_model_description(str(fmu), validate=False)
        names = [v.name for v in md.modelVariables]
        expected = read_csv(str(expected), variable_names=names)
        signals = read_csv(str(inputs), variable_names=names) if inputs else None
        o = _read_opt(Path(opt)) if opt else _opt_from_expected(expected)
    except Exception as exc:  # noqa: BLE001 - any unreadable file is a problem to report
        res.problems.append(str(exc))
        res.wall_time_s = time.perf_counter() - wall
        return res
    if fmi_type is None:
        fmi_type = "CoSimulation" if md.coSimulation is not None else None
    t0, t1 = o["StartTime"], o["StopTime"]
    try:
        result = simulate_fmu(
            str(fmu), validate=False, start_time=t0, stop_time=t1,
            output_interval=o["StepSize"] or None, relative_tolerance=o.get("RelTol"),
            input=signals, output=list(expected.dtype.names[1:]), fmi_type=fmi_type,
        )
    except Exception as exc:  # noqa: BLE001 - an FMU failure is a verdict, not a crash
        res.error = f"{type(exc).__name__}: {exc}"
        res.wall_time_s = time.perf_counter() - wall
        return res
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        res.verdict = validate_result(result=result, reference=expected, t_start=t0, t_stop=t1)
    res.variables = _compare(result, expected, t0, t1)
    res.wall_time_s = time.perf_counter() - wall
    return res


def _verify_dir(d: Path) -> ModelResult:
    from fmpy.cross_check.validate_vendor_repo import validate_test_fmu

    name = d.name
    layout = _layout(d)
    problems = validate_test_fmu(str(d)) if layout else []
    inputs = d / f"{name}_in.csv"
    opt = d / f"{name}_ref.opt"
    expected = d / f"{name}_ref.csv"
    if not expected.is_file():
        return ModelResult(name, d / f"{name}.fmu", [*problems, f"{expected} is missing"])
    fmi_type = {"cs": "CoSimulation", "me": "ModelExchange"}[layout[1]] if layout else None
    return verify_model(d / f"{name}.fmu", expected, inputs if inputs.is_file() else None,
                        opt if opt.is_file() else None, model=name, problems=problems,
                        fmi_type=fmi_type)


#: How the messages name the options: the API's keywords (``pmlm verify`` passes its own).
API_OPTIONS = {"expected": "expected=", "inputs": "inputs=", "opt": "opt="}


def verify(path: str | Path, expected: str | Path | None = None, inputs: str | Path | None = None,
           opt: str | Path | None = None, junit: str | Path | None = None,
           option_names: dict[str, str] | None = None,
           tick: Callable[[str], None] | None = None) -> VerifyReport:
    """Verify an FMU, a cross-check model directory or every model of a tree.

    For an FMU file, ``expected`` (and ``inputs``/``opt`` if it has them) default to the
    files next to it named by the cross-check rules (``<stem>_ref.csv`` ...);
    without an options file the expected outputs' time span and spacing are used.
    ``junit``: also write a JUnit XML file (one test suite per model, one test case
    per variable). Raises VerifyError if nothing to verify is found; its message names
    the options as ``option_names`` says (default API_OPTIONS: ``expected=``). ``tick``: called
    with the model directory's name after each one of a tree (a progress bar).
    """
    names = {**API_OPTIONS, **(option_names or {})}
    path = Path(path)
    if path.is_file():
        if path.suffix.lower() != ".fmu":
            raise VerifyError(f"{path} is not an FMU (.fmu)")
        base = path.with_suffix("")
        expected_given = bool(expected)
        expected = Path(expected) if expected else Path(f"{base}_ref.csv")
        if not expected.is_file():
            given = "given" if expected_given else "the default"
            raise VerifyError(f"no expected outputs for {path}: {expected} ({given}) does not "
                              f"exist; give the expected-outputs CSV with "
                              f"{names['expected']}")
        if inputs is None and Path(f"{base}_in.csv").is_file():
            inputs = Path(f"{base}_in.csv")
        if opt is None and Path(f"{base}_ref.opt").is_file():
            opt = Path(f"{base}_ref.opt")
        models = [verify_model(path, expected, inputs, opt)]
    else:
        if expected or inputs or opt:
            given = [names[k] for k, v in (("expected", expected), ("inputs", inputs),
                                           ("opt", opt)) if v]
            verb = "goes" if len(given) == 1 else "go"
            raise VerifyError(f"{' and '.join(given)} {verb} with an FMU file, not a directory "
                              f"({path}): a model directory holds its own <Model>_ref.csv, "
                              "_in.csv and _ref.opt")
        if not path.is_dir():
            raise VerifyError(f"{path} is not an FMU file or a folder" if path.exists()
                              else f"{path} does not exist")
        dirs = find_models(path)
        if not dirs:
            raise VerifyError(f"no model directory (<Model>/<Model>.fmu) under {path}")
        models = []
        for d in dirs:
            models.append(_verify_dir(d))
            if tick is not None:
                tick(d.name)
    report = VerifyReport(models)
    if junit:
        write_junit(report, junit)
    return report


# -- output -------------------------------------------------------------------------


def render(report: VerifyReport) -> str:
    """A plain-text table: one row per variable, a verdict line per model."""
    head = ("model", "variable", "max |diff|", "at t [s]", "band +-", "outside", "")
    rows: list[tuple[str, ...]] = []
    for m in report.models:
        for v in m.variables:
            rows.append((m.model, v.name, f"{v.max_abs_diff:.3g}", f"{v.at_time:.6g}",
                         f"{v.band:.3g}", f"{100 * v.outside:.1f} %",
                         "ok" if v.passed else "FAIL"))
        if not m.variables:
            rows.append((m.model, "-", "-", "-", "-", "-", "FAIL" if not m.passed else "ok"))
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]

    def line(r: tuple[str, ...]) -> str:
        cells = [r[0].ljust(widths[0]), r[1].ljust(widths[1])]
        cells += [c.rjust(w) for c, w in zip(r[2:6], widths[2:6])]
        return "  ".join([*cells, r[6]]).rstrip()

    out = [line(head), "  ".join("-" * w for w in widths[:6])]
    out += [line(r) for r in rows]
    out.append("")
    for m in report.models:
        word = "PASS" if m.passed else "FAIL"
        why = m.message()
        out.append(f"{word} {m.model} ({m.wall_time_s:.2f} s)" + (f": {why}" if why else ""))
    n_ok = sum(m.passed for m in report.models)
    out.append(f"{n_ok}/{len(report.models)} models passed")
    return "\n".join(out) + "\n"


def is_our_junit(path: str | Path) -> bool:
    """A JUnit file ``write_junit`` wrote: every test case of class ``verify.<model>``."""
    from xml.etree import ElementTree as ET

    if Path(path).stat().st_size > 50_000_000:
        return False
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError:
        return False
    cases = root.findall("./testsuite/testcase")
    return root.tag == "testsuites" and all(
        (c.get("classname") or "").startswith("verify.") for c in cases)


def write_junit(report: VerifyReport, path: str | Path) -> None:
    """JUnit XML: one test suite per model, one test case per variable (or 'files')."""
    total = fails = 0
    suites = []
    for m in report.models:
        cases = []
        if m.problems or m.error or m.verdict and not m.failing:
            msg = "; ".join([*m.problems, *([m.error] if m.error else []),
                             *([m.verdict] if m.verdict else [])])
            cases.append(("files" if m.problems else "simulation", msg))
        for v in m.variables:
            cases.append((v.name, "" if v.passed else
                          f"{100 * v.outside:.1f} % of the samples outside the band of "
                          f"+-{v.band:.3g}; max |difference| {v.max_abs_diff:.3g} at "
                          f"t = {v.at_time:.6g} s"))
        n_fail = sum(bool(msg) for _, msg in cases)
        total += len(cases)
        fails += n_fail
        lines = [f'  <testsuite name={quoteattr(m.model)} tests="{len(cases)}" '
                 f'failures="{n_fail}" time="{m.wall_time_s:.3f}">']
        for name, msg in cases:
            lines.append(f'    <testcase classname={quoteattr("verify." + m.model)} '
                         f'name={quoteattr(name)}>')
            if msg:
                lines.append(f"      <failure message={quoteattr(msg)}/>")
            lines.append("    </testcase>")
        lines.append("  </testsuite>")
        suites += lines
    text = ['<?xml version="1.0" encoding="UTF-8"?>',
            f'<testsuites tests="{total}" failures="{fails}">', *suites, "</testsuites>", ""]
    replace_file(path, "\n".join(text).encode("utf-8"))
