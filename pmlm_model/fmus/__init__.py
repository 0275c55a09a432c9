"""Building the FMUs: the pythonfmu packaging of fmu_src/ with the core and the
interface tables bundled (builder.py), their documentation/ folder (docs.py), the
per-user cache keyed by the sources' digest, used only while no other user can change
it (cache.py), and the FMUs' own linux64 binary, which replaces pythonfmu's wrapper
(native/).

Imports: ``core``, ``interfaces``, ``bundled``; never ``cosim`` or anything above it.
"""
