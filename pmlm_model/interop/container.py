"""One closed-loop FMU for tools that want a single block: fmpy's container FMU.

``build_container(scenario, fmu_paths, dest)`` wraps the scenario's FMU instances
and connections into one FMI 2.0 co-simulation FMU (``fmpy.container_fmu``):

- parameters: every parameter of every component, named ``<instance>.<name>``,
  start = the scenario's value (else the FMU's default); the container sets them
  at instantiation, so a tool can override them like any FMU parameter;
- outputs: every output of every component, named ``<instance>.<name>``;
- no inputs (the loop is closed inside).

Coupling inside the container (fmpy 0.3.32's Rust runtime): every internal step of
``fixedInternalStepSize`` (= the scenario's step) steps all components from t, then
transfers the connections one by one, in the scenario's connection order, each by a
getReal on the source and a setReal on the destination. The controller computes its
outputs from its current inputs when they are read, so by the time
``controller.v -> plant.v`` is transferred the controller already holds y(t+h) and
y_ref(t+h): the direct feedthrough is resolved within the step, and with the standard
loop's order (trajectory and plant -> controller before controller -> plant) the
result is our Gauss-Seidel master's, bit for bit (tests/test_interop_container.py).
It is not libcosim's Jacobi (which reads all outputs before setting any input).
"""

from __future__ import annotations

import shutil
import tempfile
import uuid
from pathlib import Path

from ..cosim.scenario.scenario_file import Scenario


def _start_literal(vtype: str, value) -> str:
    if vtype == "Boolean":
        return "true" if value in (True, "true", "1", 1) else "false"
    if vtype == "Integer":
        return str(int(value))
    if vtype == "Real":
        return repr(float(value))
    return str(value)


def build_container(sc: Scenario, fmu_paths: dict[str, Path] | None = None,
                    dest: str | Path | None = None) -> Path:
    """Write the container FMU (default ``<scenario>_closed_loop.fmu``) and return its path."""
    from fmpy import read_model_description
    from fmpy.container_fmu.cli import create_container_fmu
    from fmpy.container_fmu.config import Component, Configuration, Connection
    from fmpy.model_description import (
        CoSimulation,
        DefaultExperiment,
        ModelDescription,
        ModelVariable,
        Unknown,
    )

    if fmu_paths is None:
        from ..fmus.builder import ensure_fmus

        fmu_paths = ensure_fmus()
    dest = Path(dest) if dest is not None else Path(f"{sc.name}_closed_loop.fmu")
    ex = sc.experiment
    mds = {t: read_model_description(str(fmu_paths[t])) for t in {f.type for f in sc.fmus.values()}}
    components, cvars = {}, {}
    for inst in sc.fmus.values():
        md = mds[inst.type]
        components[inst.name] = Component(name=inst.name, filename=Path(fmu_paths[inst.type]),
                                          modelDescription=md)
        cvars[inst.name] = {v.name: v for v in md.modelVariables}
    units = {u.name: u for md in mds.values() for u in md.unitDefinitions}

    time = ModelVariable(type="Real", variability="continuous", causality="independent",
                         name="time", description="Simulation time")
    variables, mappings, outputs = [time], {}, []
    for inst in sc.fmus.values():
        for v in cvars[inst.name].values():
            if v.causality not in ("parameter", "output"):
                continue
            unit = v.unit or (v.declaredType.unit if v.declaredType is not None else None)
            # an Enumeration (kind, shape) is exposed as the Integer it is read and written as:
            # the container declares no TypeDefinitions of its own
            vtype = "Integer" if v.type == "Enumeration" else v.type
            cv = ModelVariable(type=vtype, variability=v.variability, causality=v.causality,
                               name=f"{inst.name}.{v.name}", description=v.description)
            if v.type == "Real" and unit:
                cv.unit = unit
            if v.causality == "parameter":
                cv.initial = "exact"
                value = inst.parameters.get(v.name, v.start)
                cv.start = _start_literal(vtype, value)
            else:
                cv.initial = "calculated"
                outputs.append(Unknown(variable=cv))
            variables.append(cv)
            mappings[cv] = [(components[inst.name], v)]
    guid = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"pmlm-container/{sc.name}/"
                                + "/".join(str(p) for p in sorted(
                                    read_model_description(str(fmu_paths[t])).guid
                                    for t in mds)))) + "}"
    md = ModelDescription(
        fmiVersion="2.0", modelName=f"{sc.name}_closed_loop",
        instantiationToken=guid,
        description=f"Closed loop of scenario {sc.name} (fmpy container FMU; its "
                    f"connection order gives Gauss-Seidel coupling at {ex.step:g} s)",
        generationTool="pmlm-model (pmlm_model.interop.container)",
        unitDefinitions=[units[k] for k in sorted(units)],
        defaultExperiment=DefaultExperiment(startTime=repr(ex.start), stopTime=repr(ex.stop),
                                            stepSize=repr(ex.step)),
        coSimulation=CoSimulation(modelIdentifier="container_fmu",
                                  fixedInternalStepSize=ex.step, needsExecutionTool=True),
        modelVariables=variables,
    )
    md.outputs = outputs
    md.initialUnknowns = list(outputs)
    connections = [Connection(components[c.src], [cvars[c.src][c.src_var]],
                              components[c.dst], [cvars[c.dst][c.dst_var]])
                   for c in sc.connections]
    config = Configuration(parallelDoStep=False, modelDescription=md,
                           components=list(components.values()), connections=connections,
                           variableMappings=mappings)
    dest.parent.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=".pmlm-container-", dir=dest.parent))
    try:
        create_container_fmu(config, work, dest.resolve())
    finally:
        shutil.rmtree(work, ignore_errors=True)
    _fix_connection_types(dest)
    return dest


#: FMI 2 type names -> the container runtime's (fmpy 0.3.32 maps them for variables
#: but writes connections with the FMI 2 name, which its own runtime then rejects:
#: "unknown variant `Real`, expected one of `Float32`, `Float64`, ...").
_RUNTIME_TYPES = {"Real": "Float64", "Integer": "Int32"}


def _fix_connection_types(fmu: Path) -> None:
    """Rewrite resources/container.json's connection types in place (see _RUNTIME_TYPES)."""
    import json
    import zipfile

    with zipfile.ZipFile(fmu) as zf:
        members = [(i, zf.read(i.filename)) for i in zf.infolist()]
    out = []
    for info, data in members:
        if info.filename == "resources/container.json":
            cfg = json.loads(data)
            for c in cfg["connections"]:
                c["variableType"] = _RUNTIME_TYPES.get(c["variableType"], c["variableType"])
            data = (json.dumps(cfg, indent=4) + "\n").encode()
        out.append((info, data))
    tmp = fmu.with_suffix(".fmu.tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
        for info, data in out:
            zf.writestr(info, data, compress_type=zipfile.ZIP_DEFLATED)
    tmp.replace(fmu)


def main(argv: list[str] | None = None) -> int:
    """``python -m pmlm_model.interop.container SCENARIO [-o FILE.fmu]``."""
    import argparse

    from ..cosim.scenario.scenario_file import load_scenario, resolve_scenario

    ap = argparse.ArgumentParser(prog="python -m pmlm_model.interop.container",
                                 description="build the closed-loop container FMU of a scenario")
    ap.add_argument("scenario", metavar="SCENARIO")
    ap.add_argument("-o", "--output", default=None,
                    help="FMU file (default <scenario>_closed_loop.fmu)")
    ap.add_argument("--fmu-dir", default=None, help="where the FMUs are (built if missing)")
    args = ap.parse_args(argv)
    fmus = None
    if args.fmu_dir:
        from ..fmus.builder import ensure_fmus

        fmus = ensure_fmus(args.fmu_dir)
    path = build_container(load_scenario(resolve_scenario(args.scenario)), fmus, args.output)
    print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
