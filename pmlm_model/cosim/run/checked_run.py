"""The library call behind ``pmlm run``, ``check``, ``compare``, ``report``, the
campaigns and the pytest plugin: a scenario run with every check evaluated.

A scenario whose ``[checks]`` has ``max_dy`` is compared with the monolithic
continuous-time reference (reference_run.py), which is then solved too; without
``max_dy`` only the co-simulation runs.
"""

from __future__ import annotations

from pathlib import Path

from ..engine.inputs import InputFile
from ..engine.results import RunResult
from ..scenario.scenario_file import Scenario
from .master import run_scenario
from .reference_run import attach_reference_dy, run_reference


def run_checked(
    sc: Scenario,
    fmu_paths: dict[str, Path] | None = None,
    progress: bool = False,
    reference: RunResult | None = None,
    inputs: InputFile | None = None,
) -> RunResult:
    """Co-simulate ``sc`` and evaluate all its checks, the reference comparison included.

    ``reference``: an already solved reference of the same scenario (else it is
    solved here when a check needs it). ``inputs``: FMU inputs driven from a file
    (inputs.py; ``bind_inputs`` refuses them for a scenario with ``max_dy``, whose
    reference would not see them). Raises ScenarioError for bad input.
    """
    result = run_scenario(sc, fmu_paths, progress=progress, inputs=inputs)
    if sc.checks.max_dy is not None:
        ref = reference if reference is not None else run_reference(sc, progress=progress)
        attach_reference_dy(result, ref)
        result.extra["reference_wall_time_s"] = ref.wall_time_s
    return result


def compare(
    sc: Scenario,
    fmu_paths: dict[str, Path] | None = None,
    progress: bool = False,
) -> tuple[RunResult, RunResult]:
    """The co-simulation (checks evaluated, max |dy| attached even without a
    ``max_dy`` check) and the reference."""
    ref = run_reference(sc, progress=progress)
    result = run_checked(sc, fmu_paths, progress, reference=ref)
    if sc.checks.max_dy is None:
        attach_reference_dy(result, ref)
    return result, ref
