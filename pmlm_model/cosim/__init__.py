"""Co-simulation of the PMLM FMUs: scenario files, the fmpy-based master, results, plots.

Uses fmpy/numpy/matplotlib; never imported by FMU code.
"""

from .scenario import Scenario, ScenarioError, load_scenario

__all__ = ["Scenario", "ScenarioError", "load_scenario"]
