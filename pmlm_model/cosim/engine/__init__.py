"""The engine: what every algorithm steps with.

    system.py      the scenario's FMU instances, loaded, checked, initialised, freed
    plan.py        the coupling plan, compiled once: ports, buffers, links, the
                   Gauss-Seidel order, the output grid
    coupling.py    one macro step on the plan, FMU state rollback
    recorder.py    the outputs on the output grid
    inputs.py      FMU inputs driven from a CSV file (``pmlm run --input``)
    results.py     RunResult: the recorded samples, checks, metrics, the verdict line
    interrupt.py   a request to stop a run cleanly (SIGINT, SIGTERM)
    progress.py    a progress bar on an interactive terminal

May import: scenario, fmi (and pmlm_model.analysis).
"""
