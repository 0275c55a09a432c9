"""The co-simulation algorithms, by name: the one registry the CLI, the campaigns and
the master read (docs/design.md, section "Co-simulation algorithms").

The scenario schema (scenario_file.py) holds the algorithm's name as data; what the name
means is looked up here, where a run is planned (master.py) and where a scenario is
checked before it runs (``check_experiment``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from ..errors import ScenarioError
from ..scenario.scenario_file import DEFAULT_KIND, Experiment
from .adaptive import AdaptiveStep
from .fixed_step import FixedStep
from .implicit import ImplicitStep, TrapezoidalStep


@dataclass(frozen=True)
class Algorithm:
    """One algorithm: how to make its runner and what it guarantees."""

    name: str
    summary: str
    make: Callable[[], Any]
    variable_step: bool
    #: True if the coupling is stable at steps above the controller's ``h_stable``
    #: (its fmi2Warning about the zero-order-hold limit is then expected, not a fault)
    stable_above_h_stable: bool
    #: True if the step control reads the ``h_stable`` outputs every step
    uses_h_stable: bool = False
    #: True: runs Model Exchange FMUs itself (model_exchange.py), not a plan's steps
    model_exchange: bool = False


ALGORITHMS: dict[str, Algorithm] = {a.name: a for a in (
    Algorithm("gauss-seidel", "fixed step, each FMU sees its predecessors' new outputs",
              lambda: FixedStep(jacobi=False), False, False),
    Algorithm("jacobi", "fixed step, every FMU sees the previous step's outputs",
              lambda: FixedStep(jacobi=True), False, False),
    Algorithm("adaptive", "error-controlled variable steps (step doubling) with rollback, "
              "never above h_stable", AdaptiveStep, True, False, True),
    Algorithm("implicit", "error-controlled variable steps, held controller output iterated "
              "to its end-of-step value (secant); stable at any step", ImplicitStep, True, True),
    Algorithm("implicit2", "as implicit, the controller output interpolated linearly over the "
              "step where the FMUs can (trapezoidal, second order)", TrapezoidalStep, True,
              True),
    Algorithm("model-exchange", "Model Exchange FMUs (FMI 3.0; 2.0 with "
              "experiment.model_exchange_fmi) under one stiff solver (Radau), "
              "no communication step", lambda: None, True, True, model_exchange=True),
)}

#: The algorithm names, in the order the CLI lists them.
ALGORITHM_NAMES: tuple[str, ...] = tuple(ALGORITHMS)


def check_name(src: str, key: str, name: str) -> Algorithm:
    """The algorithm called ``name`` (ScenarioError naming ``key`` otherwise)."""
    if name not in ALGORITHMS:
        raise ScenarioError(src, key, f"one of {', '.join(ALGORITHM_NAMES)}", name,
                            choices=ALGORITHM_NAMES)
    return ALGORITHMS[name]


def check_experiment(ex: Experiment, src: str, columns: int = 2,
                     instances: int = 0) -> Algorithm:
    """The experiment's algorithm, after the checks that depend on it: a known name,
    and a number of steps, FMU ``instances`` and a recording (samples x ``columns``) that
    fit (ScenarioError)."""
    algorithm = check_name(src, "experiment.algorithm", ex.algorithm)
    if algorithm.model_exchange and ex.fmus != DEFAULT_KIND:
        raise ScenarioError(src, "experiment.fmus", f'"{DEFAULT_KIND}" with the '
                            f"{ex.algorithm} algorithm (the compiled FMUs are co-simulation "
                            "only)", ex.fmus)
    ex.check_size(src, algorithm.variable_step, columns, instances)
    return algorithm
