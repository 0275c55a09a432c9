"""PMLM robust bounded control (Zhen et al., IEEE Access 2022) as FMI 2.0 and 3.0 FMUs.

``pmlm_model.core`` holds the equations in plain Python (bundled into the FMUs);
the rest of the package (monolithic reference, master, CLI) uses numpy/scipy/fmpy.
"""

#: The version, in this one place (pyproject.toml reads it: dynamic version).
__version__ = "0.1.0"
