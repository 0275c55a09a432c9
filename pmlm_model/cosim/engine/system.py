"""The FMU instances of a scenario: unpacked (once per process, unpacked.py), loaded,
checked against the scenario, initialised and, at the end, freed (the coupling is
plan.py's)."""

from __future__ import annotations

from pathlib import Path

from ..errors import FmuFileError, ScenarioError
from ..fmi.cs_instance import CSInstance
from ..fmi.fmu_file_checks import check_fmu_file
from ..fmi.fmu_log import FmuLog
from ..fmi.unpacked import unpacked
from ..scenario.scenario_file import Scenario


def check_names(sc: Scenario, instances: dict) -> None:
    """The scenario's parameter and connection names against the built modelDescriptions
    (each instance has ``vars`` by name and ``type``); a mismatch is bad input (exit 2)."""
    for inst in sc.fmus.values():
        s = instances[inst.name]
        for p in inst.parameters:
            if p not in s.vars or s.vars[p].causality != "parameter":
                raise ScenarioError(sc.source, f"fmus.{inst.name}.parameters.{p}",
                                    f"a parameter of the built {inst.type} FMU")
    for c in sc.connections:
        for inst, var, kind in ((c.src, c.src_var, "output"), (c.dst, c.dst_var, "input")):
            s = instances[inst]
            if var not in s.vars or s.vars[var].causality != kind:
                raise ScenarioError(sc.source, "connections",
                                    f"{inst}.{var} to be an {kind} of the built {s.type} FMU")


class System:
    """The FMU instances (``instances``, scenario order) of a scenario and their log."""

    def __init__(self, sc: Scenario, fmu_paths: dict[str, Path]) -> None:
        self.sc = sc
        self.log = FmuLog()
        self.instances: dict[str, CSInstance] = {}
        unzipped: dict[str, str] = {}
        for inst in sc.fmus.values():
            if inst.type not in fmu_paths:
                raise ScenarioError(sc.source, f"fmus.{inst.name}.type",
                                    f"a built FMU ({', '.join(fmu_paths)})", inst.type)
            path = Path(fmu_paths[inst.type])
            if inst.type not in unzipped:
                check_fmu_file(path)
                unzipped[inst.type] = unpacked(path)
            try:
                self.instances[inst.name] = CSInstance(inst.name, inst.type, path,
                                               unzipped[inst.type], self.log)
            except Exception as exc:  # noqa: BLE001 - fmpy raises plain Exception
                raise FmuFileError(path, f"loading its binary failed: {exc}") from None
        check_names(self.sc, self.instances)

    def initialize(self, start: float, stop: float) -> None:
        """Instantiate every instance, set its parameters, initialise it (FMI 2.0
        initialisation mode); errors carry the time ``start``."""
        for s in self.instances.values():
            s.instantiate()
            for p, v in self.sc.fmus[s.name].parameters.items():
                s.set_value(p, v, start)
            s.initialize(start, stop)

    def close(self) -> None:
        """Terminate and free every instance (errors ignored)."""
        for s in self.instances.values():
            s.close()
