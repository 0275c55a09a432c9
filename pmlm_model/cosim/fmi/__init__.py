"""The FMI bindings of the master: one FMU instance each, and the unpacked-FMU cache.

    cs_instance.py       an FMI 2.0 co-simulation instance (CSInstance)
    me_instance.py       a Model Exchange instance: FMI 3.0 (MEInstance), FMI 2.0 (ME2Instance)
    fmu_log.py           the logger callback of every instance (FmuLog): last messages,
                         warnings aggregated per kind
    unpacked.py          FMU files unpacked and parsed once per process
    fmu_file_checks.py   an FMU file checked before it is loaded

The binding modules are the only ones that call fmpy's raw FMI functions.

May import: nothing else of cosim but errors.py (and pmlm_model.fmus).
"""
