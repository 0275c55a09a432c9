"""A pytest plugin: the checks of scenario files as test items.

``pytest --pmlm-scenarios PATH...`` collects each scenario file (or every ``*.toml``
under a folder) and makes one test item per check of its ``[checks]`` table (run
completed, bounds y_max / y_min, MAXE, RMSE, settling time, max |dy| against the
monolithic reference). The scenario runs once per file, through
``cosim.run.checked_run.run_checked``, when its first item runs; a failing check fails its item
with the value, the limit and the time it refers to.

Without ``--pmlm-scenarios`` the plugin does nothing. Without test paths on the command
line only the scenarios are collected (not the project's ``testpaths``).
``--pmlm-fmu-dir DIR`` takes the FMUs from DIR (built there if missing or stale);
``--pmlm-fmus native`` runs every scenario on the compiled FMUs (``python``: on the Python
FMUs; default: each scenario's ``[experiment] fmus``, else python).

Loaded by the ``pytest11`` entry point, or explicitly: ``pytest -p pmlm_model.pytest_plugin``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest

from .fmus.kinds import FMU_KINDS

__all__ = ["CheckItem", "ScenarioFile", "expected_checks"]


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("pmlm", "PMLM scenario checks (pmlm_model.pytest_plugin)")
    group.addoption("--pmlm-scenarios", nargs="+", default=None, metavar="PATH",
                    help="scenario files or folders of *.toml: one test item per check")
    group.addoption("--pmlm-fmu-dir", default=None, metavar="DIR",
                    help="take the FMUs from DIR (built there if missing; default: the "
                         "per-user cache)")
    group.addoption("--pmlm-fmus", default=None, choices=FMU_KINDS,
                    help="the kind of FMUs every scenario runs on (default: its "
                         "[experiment] fmus, else python)")


def _scenario_paths(config: pytest.Config) -> tuple[set[Path], list[Path]]:
    """(scenario files, scenario folders) named by --pmlm-scenarios, resolved."""
    files: set[Path] = set()
    folders: list[Path] = []
    for arg in config.getoption("pmlm_scenarios") or ():
        p = Path(arg)
        if not p.is_absolute():
            p = config.invocation_params.dir / p
        p = p.resolve()
        if p.is_dir():
            folders.append(p)
        elif p.is_file():
            files.add(p)
        else:
            raise pytest.UsageError(f"--pmlm-scenarios: {arg} is neither a file nor a folder")
    return files, folders


def pytest_configure(config: pytest.Config) -> None:
    if not config.getoption("pmlm_scenarios"):
        return
    files, folders = _scenario_paths(config)
    config.stash[_PATHS] = (files, folders)
    targets = [str(p) for p in sorted(files)] + [str(p) for p in folders]
    if config.args_source == pytest.Config.ArgsSource.ARGS:
        config.args = [*config.args, *targets]
    else:  # no test paths given: the scenarios only, not testpaths
        config.args = targets


_PATHS = pytest.StashKey[tuple[set[Path], list[Path]]]()


def pytest_collect_file(file_path: Path, parent: pytest.Collector):
    paths = parent.config.stash.get(_PATHS, None)
    if paths is None or file_path.suffix != ".toml":
        return None
    files, folders = paths
    p = file_path.resolve()
    if p in files or any(p.is_relative_to(f) for f in folders):
        return ScenarioFile.from_parent(parent, path=file_path)
    return None


def expected_checks(sc) -> list[str]:
    """The names of the checks ``results.evaluate`` makes for ``sc`` (collection order).

    They depend only on the scenario's ``[checks]`` table, so they are read off an
    evaluation of a completed one-sample run: the same code decides the names at
    collection and after the real run.
    """
    import numpy as np

    from .cosim.engine.results import RunResult, evaluate

    ch = sc.checks
    cols = {c: np.zeros(1) for c in (ch.signal, ch.trajectory, ch.voltage) if c}
    probe = RunResult(scenario=sc, kind="cosimulation", time=np.zeros(1), columns=cols,
                      units={}, steps=0, wall_time_s=0.0, algorithm="", step=None,
                      t_end=sc.experiment.stop)
    return [c.name for c in evaluate(probe).checks]


class ScenarioFile(pytest.File):
    """A scenario file: its checks are the items; the run is shared by them."""

    def collect(self):
        from .cosim.algorithms.registry import check_experiment
        from .cosim.errors import ScenarioError
        from .cosim.scenario.scenario_file import load_scenario

        try:
            self.scenario = load_scenario(self.path)
            kind = self.config.getoption("pmlm_fmus")
            if kind is not None:
                self.scenario = self.scenario.with_overrides(fmus=kind)
            check_experiment(self.scenario.experiment, self.scenario.source,
                             self.scenario.columns, len(self.scenario.fmus))
        except ScenarioError as exc:
            raise self.CollectError(str(exc)) from None
        self._outcome: tuple[str, Any] | None = None
        for name in expected_checks(self.scenario):
            yield CheckItem.from_parent(self, name=name)

    def result(self):
        """The checked run (once per file); re-raises the run's exception for every item."""
        if self._outcome is None:
            from .cosim.run.checked_run import run_checked

            fmu_dir = self.config.getoption("pmlm_fmu_dir")
            try:
                fmus = None
                if fmu_dir:
                    from .fmus.kinds import ensure_kind

                    fmus = ensure_kind(self.scenario.experiment.fmus, fmu_dir)
                self._outcome = ("ok", run_checked(self.scenario, fmus, progress=False))
            except Exception as exc:  # noqa: BLE001 - reported by each item
                self._outcome = ("error", exc)
        kind, value = self._outcome
        if kind == "error":
            raise value
        return value


def _number(x: Any) -> str:
    return f"{x:.6g}" if isinstance(x, float) else str(x)


def _when(result, name: str) -> str:
    """The time a check's value refers to, for the failure message."""
    import numpy as np

    ch = result.scenario.checks
    t = result.time
    y = result.columns.get(ch.signal)
    yr = result.columns.get(ch.trajectory)
    if name == "completed":
        return f"t = {result.t_end:.6g} s"
    if name == "reference_dy":
        at = result.extra.get("reference_max_abs_dy_time", math.nan)
        return f"t = {at:.6g} s"
    if name == "settling_time":
        return "the time the error last leaves the settling band"
    if name == "rmse":
        return f"t in [{result.scenario.experiment.start:g}, {result.t_end:.6g}] s"
    if y is None or y.size == 0:
        return "t unknown (no samples)"
    if name == "y_max":
        return f"t = {t[int(np.nanargmax(y))]:.6g} s"
    if name == "y_min":
        return f"t = {t[int(np.nanargmin(y))]:.6g} s"
    if name == "maxe" and yr is not None:
        return f"t = {t[int(np.nanargmax(np.abs(y - yr)))]:.6g} s"
    return "t unknown"


class FailedCheckError(Exception):
    """A check of a scenario did not pass."""


class CheckItem(pytest.Item):
    """One check of one scenario."""

    def runtest(self) -> None:
        self.user_properties.append(("scenario", self.parent.scenario.name))
        result = self.parent.result()
        check = next((c for c in result.checks if c.name == self.name), None)
        if check is None:
            raise FailedCheckError(f"check {self.name} was not evaluated (run: "
                              f"{result.error or 'completed'})")
        self.user_properties += [("value", _number(check.value)),
                                 ("limit", _number(check.limit)),
                                 ("fmus", result.extra.get("fmus", ""))]
        if check.passed is None:  # the run stopped first; its "completed" check fails
            pytest.skip(f"{result.scenario.name}: check {check.name} not evaluated: the run "
                        f"stopped at t = {result.t_end:.6g} s ({result.error})")
        if not check.passed:
            raise FailedCheckError(
                f"{result.scenario.name}: check {check.name} failed: value "
                f"{_number(check.value)}, limit {_number(check.limit)}, at "
                f"{_when(result, check.name)} (requirement: {check.text})")

    def repr_failure(self, excinfo, style=None):
        if isinstance(excinfo.value, FailedCheckError):
            return str(excinfo.value)
        return super().repr_failure(excinfo, style)

    def reportinfo(self):
        return self.path, None, f"{self.parent.scenario.name}::{self.name}"
