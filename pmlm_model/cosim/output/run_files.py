"""The result folder of a run: timeseries.csv (or .mat), summary.json, junit.xml, the plots.

``write_result`` writes them through an ``OutputFolder`` (output_folder.py): into a temporary
folder that replaces the target whole, with the ``.pmlm-output`` marker; summary.json's
"files" then lists every file of the folder. ``write_outputs`` writes them into a folder
as it is (for work folders of their own).
"""

from __future__ import annotations

import contextlib
import csv
import json
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any
from xml.sax.saxutils import quoteattr

import numpy as np

from ..engine.results import METRIC_KEYS, RunResult, claim_properties, json_number, versions
from .output_folder import MARKER, OutputFolder
from .plots import plot_run


def summary(result: RunResult) -> dict[str, Any]:
    """The content of summary.json."""
    sc = result.scenario
    m = result.metrics.as_dict() if result.metrics else {}
    return {
        "scenario": sc.name,
        "source": sc.source,
        "kind": result.kind,
        "description": sc.description,
        "passed": result.passed,
        "completed": result.completed,
        "known_issue": sc.known_issue or None,
        "paper_says": sc.paper_says or None,
        "checks": [
            {"name": c.name, "limit": json_number(c.limit), "value": json_number(c.value),
             "passed": c.passed, "status": c.status, "text": c.text}
            for c in result.checks
        ],
        "metrics": {k: json_number(m.get(k)) for k in METRIC_KEYS},
        "experiment": {
            "start": sc.experiment.start, "stop": sc.experiment.stop,
            "step": result.step, "algorithm": result.algorithm,
            "t_end": result.t_end,
        },
        "steps": result.steps,
        "samples": int(result.time.size),
        "wall_time_s": result.wall_time_s,
        "error": None if result.error is None else {
            "instance": result.error.instance, "call": result.error.call,
            "time": result.error.time, "status": result.error.status,
            "message": result.error.message, "text": str(result.error),
        },
        "warnings": result.warnings,
        **result.extra,
        "versions": versions(),
    }


def write_csv(result: RunResult, path: Path) -> None:
    """timeseries.csv: a header row ``name [unit]``, one row per recorded sample."""
    names = list(result.columns)
    header = ["time [s]"] + [f"{n} [{result.units.get(n, '1')}]" for n in names]
    data = np.column_stack([result.time, *(result.columns[n] for n in names)]) \
        if names else result.time[:, None]
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for row in data.tolist():
            w.writerow([repr(x) for x in row])


#: The longest variable name MATLAB accepts (namelengthmax).
MAT_NAME_MAX = 63


def mat_names(names: list[str]) -> list[str]:
    """Valid, distinct MATLAB variable names for signal names: every character other than
    a letter, digit or underscore becomes "_" (``plant.y`` -> ``plant_y``), a name not
    starting with a letter gets "x" in front, at most 63 characters; a name that would
    repeat an earlier one gets "_2", "_3"..."""
    out: list[str] = []
    for n in names:
        base = re.sub(r"\W", "_", n, flags=re.ASCII)
        if not base[:1].isalpha():
            base = "x" + base
        base = base[:MAT_NAME_MAX]
        name, k = base, 1
        while name in out or name in MAT_RESERVED:
            k += 1
            name = f"{base[:MAT_NAME_MAX - len(str(k)) - 1]}_{k}"
        out.append(name)
    return out


#: Variables of timeseries.mat that are not signals.
MAT_RESERVED = ("names", "variables", "units", "description")


def write_mat(result: RunResult, path: Path) -> None:
    """timeseries.mat (MATLAB v5, scipy.io.savemat): ``time`` and one column vector per
    signal, named by ``mat_names``; ``names`` (the timeseries.csv names, ``time`` first),
    ``variables`` (the MAT variable of each, same order) and ``units`` as cell arrays,
    and a ``description`` string."""
    from scipy.io import savemat

    names = ["time", *result.columns]
    variables = mat_names(names)
    units = ["s", *(result.units.get(n, "1") for n in result.columns)]
    data: dict[str, Any] = {v: np.asarray(result.time if n == "time" else result.columns[n],
                                          dtype=np.float64)
                            for n, v in zip(names, variables)}
    data["names"] = np.array(names, dtype=object)
    data["variables"] = np.array(variables, dtype=object)
    data["units"] = np.array(units, dtype=object)
    data["description"] = (f"{result.kind} of scenario {result.scenario.name}: one column "
                           "vector per signal; names{i} is its name in timeseries.csv, "
                           "variables{i} its variable here, units{i} its unit")
    savemat(str(path), data, format="5", oned_as="column", do_compression=True)


def read_mat(path: str | Path) -> tuple[np.ndarray, dict[str, np.ndarray], dict[str, str]]:
    """Read a timeseries.mat back as ``read_csv`` reads timeseries.csv: (time, columns by
    their timeseries.csv name, units)."""
    from scipy.io import loadmat

    m = loadmat(str(path))
    names = [str(x[0]) for x in m["names"].ravel()]
    variables = [str(x[0]) for x in m["variables"].ravel()]
    units = {n: str(x[0]) if x.size else "" for n, x in zip(names, m["units"].ravel())}
    cols = {n: m[v].ravel() for n, v in zip(names, variables)}
    return cols.pop("time"), cols, units


def read_csv(path: str | Path) -> tuple[np.ndarray, dict[str, np.ndarray], dict[str, str]]:
    """Read a timeseries.csv back: (time, columns, units)."""
    with Path(path).open(encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], np.array(rows[1:], dtype=float).reshape(len(rows) - 1, len(rows[0]))
    names, units = [], {}
    for h in header:
        n, _, u = h.partition(" [")
        names.append(n)
        units[n] = u.rstrip("]")
    cols = {n: body[:, i] for i, n in enumerate(names)}
    return cols.pop("time"), cols, units


def write_junit(result: RunResult, path: Path) -> None:
    """junit.xml: one test suite per scenario, one test case per check."""
    name = result.scenario.name
    fails = sum(c.passed is False for c in result.checks)
    skipped = sum(c.passed is None for c in result.checks)
    counts = f'tests="{len(result.checks)}" failures="{fails}" skipped="{skipped}"'
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<testsuites {counts}>',
             f'  <testsuite name={quoteattr(name)} {counts} '
             f'time="{result.wall_time_s:.3f}">']
    props = claim_properties(result)  # the paper's claims, measured (results.py)
    if props:
        lines += ["    <properties>", *(f"      <property name={quoteattr(k)} value="
                                         f"{quoteattr(repr(v))}/>" for k, v in props),
                  "    </properties>"]
    for c in result.checks:
        lines.append(f'    <testcase classname={quoteattr(f"{result.kind}.{name}")} '
                     f'name={quoteattr(c.name)}>')
        if c.passed is None:
            lines.append(f'      <skipped message={quoteattr(c.text)}/>')
        elif not c.passed:
            msg = c.text
            if result.scenario.known_issue:
                msg += f" (known issue: {result.scenario.known_issue})"
            lines.append(f'      <failure message={quoteattr(msg)}/>')
        lines.append("    </testcase>")
    lines += ["  </testsuite>", "</testsuites>", ""]
    path.write_text("\n".join(lines), encoding="utf-8")


def write_summary(data: dict[str, Any], path: Path) -> None:
    """summary.json (strict JSON: no NaN)."""
    path.write_text(json.dumps(data, indent=2, allow_nan=False) + "\n", encoding="utf-8")


#: ``--format`` -> the file name of the time series (written by write_csv, write_mat).
FORMATS = {"csv": "timeseries.csv", "mat": "timeseries.mat"}


def write_outputs(result: RunResult, out: Path, plots: bool = True,
                  marker: bool = False, twin: RunResult | None = None,
                  bound: dict[str, Any] | None = None, fmt: str = "csv") -> dict[str, Path]:
    """Write every output file into ``out``; returns name -> path. ``marker``: the folder
    gets the ``.pmlm-output`` marker (written by OutputFolder), listed in summary.json.
    ``twin``: a run overlaid in the plots; ``bound``: the guarantee's bound for error.png
    (plots.py); summary.json's "plots" says what the figures show. ``fmt``: the time
    series as "csv" (timeseries.csv) or "mat" (timeseries.mat)."""
    out.mkdir(parents=True, exist_ok=True)
    series_name = FORMATS[fmt]
    write_series = write_mat if fmt == "mat" else write_csv
    files = {"timeseries": out / series_name, "summary": out / "summary.json",
             "junit": out / "junit.xml"}
    with _naming(files["timeseries"]):
        write_series(result, files["timeseries"])
    with _naming(files["junit"]):
        write_junit(result, files["junit"])
    shown = None
    if plots:
        with _naming(out / "plots"):
            made, shown = plot_run(result, out, twin, bound)
            files.update(made)
    data = summary(result)
    if shown is not None:
        data["plots"] = shown
    data["files"] = {k: p.name for k, p in files.items()}
    if marker:
        data["files"]["marker"] = MARKER
    with _naming(files["summary"]):
        write_summary(data, files["summary"])
    return files


@contextlib.contextmanager
def _naming(path: Path) -> Iterator[None]:
    """An OSError without a file name (a write() on a full disk) gets ``path``."""
    try:
        yield
    except OSError as exc:
        if exc.filename is None:
            exc.filename = str(path)
        raise


def write_result(result: RunResult, folder: OutputFolder, plots: bool = True,
                 twin: RunResult | None = None,
                 bound: dict[str, Any] | None = None, fmt: str = "csv") -> dict[str, Path]:
    """The result folder of a run, replacing ``folder.target`` whole (output_folder.py); returns
    name -> final path. OutputWriteError (a full disk...) leaves the previous result.
    ``twin``, ``bound``: as write_outputs."""
    with folder.write() as tmp:
        files = write_outputs(result, tmp, plots, marker=True, twin=twin, bound=bound,
                              fmt=fmt)
    return {k: folder.target / p.relative_to(tmp) for k, p in files.items()}
