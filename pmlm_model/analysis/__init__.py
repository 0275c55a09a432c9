"""The closed loop analysed on the core's equations, without FMUs: the monolithic
continuous-time reference (monolithic.py), the tracking metrics of eq (46)-(47)
(metrics.py), the fixed-step zero-order-hold loop (sampled.py) and its stability
study (stability.py).

Imports: ``core``, ``interfaces``; never ``cosim``, ``fmus`` or anything above them.
"""
