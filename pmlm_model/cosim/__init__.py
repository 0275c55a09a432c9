"""Co-simulation of the PMLM FMUs: scenario files, the fmpy-based master, results, plots.

The rooms of a run, one way: each room imports only the rooms above it in this list
(its __init__ says which) and errors.py, the errors every room raises:

    scenario/     the scenario file, validated and checked into a frozen Scenario
    fmi/          the FMI bindings (one instance each) and the unpacked-FMU cache
    engine/       the system of instances, the coupling plan and step, recorder,
                  inputs, results
    algorithms/   the algorithms, one module per family, and their registry
    run/          a run: co-simulation, monolithic reference, every check
    output/       the output folder: its safety, the run's files, plots

Uses fmpy/numpy/matplotlib; never imported by FMU code.
"""

from .scenario.scenario_file import Scenario, ScenarioError, load_scenario

__all__ = ["Scenario", "ScenarioError", "load_scenario"]
