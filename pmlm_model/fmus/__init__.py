"""Building the FMUs: the packaging of fmu_src/'s models over the standard's adapter,
with the core and the interface tables bundled, FMI 2.0 or 3.0, co-simulation or Model
Exchange (builder.py: ``build_fmus`` / ``ensure_fmus`` with ``fmi`` and ``interface``),
their documentation/ folder (docs.py), the per-user cache keyed by the sources' digest,
used only while no other user can change it (cache.py), the FMUs' own linux
binaries, which replace pythonfmu's and pythonfmu3's wrappers (native/), the compiled
FMUs with no Python inside (compiled.py, over csrc/), and the choice between the two
kinds, python and native (kinds.py).

Imports: ``core``, ``interfaces``, ``bundled``; never ``cosim`` or anything above it.
"""
