"""A run of a scenario, as the CLI, campaigns and pytest plugin call it.

    master.py          a co-simulation run (run_scenario)
    reference_run.py   the scenario on the monolithic reference (analysis/monolithic.py)
    checked_run.py     a run with every check, the reference comparison included

May import: scenario, fmi, engine, algorithms (and pmlm_model.analysis, fmus).
"""
