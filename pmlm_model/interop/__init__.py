"""The FMUs in other tools: SSP export, libcosim / fmpy-SSP / ecos cross-runs, a container FMU.

- ``ssp``: ``export_ssp(scenario, fmu_paths, dest, importer=...)`` writes an SSP 1.0
  archive (or what one importer of ``IMPORTERS`` reads, refusing what it cannot set);
  ``validate_ssp(path)`` checks it against the schemas fmpy ships.
- ``crossrun``: run one scenario in our master, in libcosim, fmpy's SSP runner and ecos
  (each from its export), and compare y at every communication point (``pmlm interop``).
- ``container``: one closed-loop FMU (fmpy's container FMU) wrapping the four FMUs.
- ``c/pmlm_host.c``: a minimal C FMI 2.0 host for the plant FMU (docs/interop.md).
"""
