"""Co-simulation of the PMLM FMUs: scenario files, the fmpy-based master, results, plots.

The stages of a run, one way (each module imports only modules above it in this list,
and the helpers errors.py, catalog.py, validate.py, textfile.py, interrupt.py,
fmu_file.py, unpacked.py (FMU files unpacked once per process), budget.py (the memory
budget), combinations.py (the load checks across instances), progress.py):

    scenario.py      the scenario file, validated into a frozen Scenario (data)
    fmi.py           the FMI 2.0 binding of one instance (Slave) and the FMU log
    fmi3.py          the Model Exchange bindings of one instance (MEInstance: FMI 3.0,
                     ME2Instance: FMI 2.0)
    system.py        the scenario's FMU instances, loaded and initialised
    plan.py          the coupling plan, compiled once: ports, buffers, links, the
                     Gauss-Seidel order, the output grid
    coupling.py      one macro step on the plan (gauss_seidel_step, ramp_step), FMU
                     state rollback
    recorder.py      the outputs on the output grid
    inputs.py        FMU inputs driven from a CSV file (``pmlm run --input``)
    fixed_step.py,   the algorithms
    adaptive.py
    trapezoidal.py   the second-order implicit coupling
    algorithms.py    their registry, by name (read where the plan is compiled)
    results.py       RunResult: checks, metrics, the verdict line
    model_exchange.py  the model-exchange algorithm: FMI 3.0 or 2.0 Model Exchange FMUs under
                     one stiff solver (run_model_exchange)
    master.py        a run (run_scenario)
    reference.py     the scenario on the monolithic reference (analysis/monolithic.py)
    checked.py       a run with every check, the reference comparison included
    folder.py        output folders that are whole or absent, never a user's file
    plots.py,        the result folder
    outputs.py

Uses fmpy/numpy/matplotlib; never imported by FMU code.
"""

from .scenario import Scenario, ScenarioError, load_scenario

__all__ = ["Scenario", "ScenarioError", "load_scenario"]
