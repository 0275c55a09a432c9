"""Checking the FMUs and the paper's claims: the FMI Cross-Check export (crosscheck.py)
and verification of FMUs against reference results (verify.py), the paper's bounds of
eq (26)-(43) for a scenario (guarantee.py) and the reproduction report (report.py).

Imports: everything below it (``core``, ``interfaces``, ``analysis``, ``fmus``,
``cosim``, ``interop``); never ``cli``.
"""
