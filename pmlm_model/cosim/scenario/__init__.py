"""The scenario: a TOML file read, validated and checked into a frozen Scenario.

    scenario_file.py   the schema, loading and validation (Scenario, load_scenario)
    fmu_types.py       the four FMU types and their variables (from pmlm_model.interfaces)
    value_checks.py    the value checks of every input file and override
    bounded_read.py    reading an input file as bad input can arrive (bounded, regular)
    load_checks.py     each instance's parameters as the core checks them, and the
                       combinations across instances the core cannot run
    memory_budget.py   the memory a run, campaign or sweep will hold, refused before

May import: nothing else of cosim but errors.py (and pmlm_model.core, interfaces,
fmus.kinds).
"""
