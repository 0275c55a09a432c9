"""SSP 1.0 export of a scenario (``pmlm export-ssp``) and schema validation.

The archive holds

- ``SystemStructure.ssd``: one ``Component`` per FMU instance with a ``Connector`` per
  input and output (type Real and the unit of the built modelDescription), the
  scenario's connections, the unit definitions, and ``DefaultExperiment``
  (start, stop; plus an OSP annotation with the fixed step, which libcosim reads);
- ``resources/<Type>.fmu``: each FMU type used, once;
- ``resources/<instance>.ssv``: the scenario's parameters of that instance as an SSV
  parameter set (named after the scenario), bound to the component by a
  ``ParameterBinding``. Component-level bindings with bare FMU variable names are
  what libcosim reads (it ignores system-level bindings and ``prefix``). An FMI 2.0
  Enumeration (the trajectory's ``kind``, the pulse ``shape``) is an ``ssv:Enumeration``
  with the item's name, as SSP 1.0 says, except for an importer in ``IMPORTERS`` that
  cannot read that (``export_ssp(..., importer=...)``, ``pmlm export-ssp --for``).
"""

from __future__ import annotations

import io
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from xml.etree import ElementTree as ET

from ..cosim.output.output_folder import replace_file
from ..cosim.scenario.scenario_file import Scenario

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
for _p, _u in NS.items():
    ET.register_namespace(_p, _u)

_BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)


class SSPError(RuntimeError):
    """The exported archive failed schema validation (message lists the problems)."""


@dataclass(frozen=True)
class Importer:
    """What one SSP importer reads of an export (each fact run by tests/test_interop_ssp.py)."""

    tool: str  #: the importer and the version tested
    enum_as_integer: bool  #: write an Enumeration as ssv:Integer (it cannot read ssv:Enumeration)
    #: why it cannot set an FMI 2.0 Enumeration at all ("" if it can)
    no_enumerations: str = ""
    unconnected_inputs: bool = True  #: give inputs that no connection drives a connector
    strings: bool = True  #: it sets String parameters
    #: why it cannot start after t = 0 ("" if it can)
    no_late_start: str = ""


#: ``pmlm export-ssp --for NAME``: "ssp" is SSP 1.0 as the standard writes it.
IMPORTERS = {
    "ssp": Importer("SSP 1.0", enum_as_integer=False),
    "libcosim": Importer(
        "libcosim (libcosimpy 0.0.6)", enum_as_integer=True,
        no_enumerations="it ignores FMI 2.0 Enumeration variables ('Enumeration variable "
        "type not supported') and aborts the process on an ssv:Enumeration"),
    "ecos": Importer(
        "ecos (ecospy 0.7.2)", enum_as_integer=True,
        no_enumerations="it leaves FMI 2.0 Enumeration variables out of the model ('No "
        "variable named ... of type int') and refuses an ssv:Enumeration ('Unknown XML "
        "node in ssv:Parameter')",
        no_late_start="its clock starts at 0 whatever the start time (init's startTime "
        "reaches only the FMUs' setup), so the FMUs would step from 0"),
    "fmpy": Importer("fmpy.ssp (fmpy 0.3.32)", enum_as_integer=True,
                     unconnected_inputs=False, strings=False),
}


def enumerations_set(sc: Scenario) -> list[str]:
    """The Enumeration parameters (trajectory kind, pulse shape) that ``sc`` sets to another
    value than the FMU's start, as "instance.name = item (the FMU's start: item)"."""
    from ..interfaces import enum_items, variables

    out = []
    for inst in sc.fmus.values():
        for v in variables(inst.type):
            items = enum_items(v)
            value = inst.parameters.get(v.name, v.start)
            if items and value != v.start:
                out.append(f"{inst.name}.{v.name} = {items[int(value)]} "
                           f"(the FMU's start: {items[int(v.start)]})")
    return out


def strings_set(sc: Scenario) -> list[str]:
    """The String parameters ``sc`` sets, as "instance.name"."""
    from ..interfaces import variables

    return [f"{inst.name}.{v.name}" for inst in sc.fmus.values() for v in variables(inst.type)
            if v.type == "String" and v.name in inst.parameters]


def cannot_run(sc: Scenario, importer: str) -> str:
    """Why ``importer`` (a key of IMPORTERS) cannot run ``sc`` as our master does; "" if it can."""
    imp = IMPORTERS[importer]
    if imp.no_enumerations and (enums := enumerations_set(sc)):
        return (f"{imp.tool} cannot set {', '.join(enums)}: {imp.no_enumerations}; it would "
                "run the FMU's start value instead")
    if imp.no_late_start and sc.experiment.start != 0:
        return f"{imp.tool} cannot start at {sc.experiment.start:g} s: {imp.no_late_start}"
    if not imp.strings and (strings := strings_set(sc)):
        return f"{imp.tool} cannot set String parameters ('Unsupported type: String'): " + \
            ", ".join(strings)
    return ""


def _enumeration_parameters(sc: Scenario) -> list[str]:
    """The Enumeration parameters ``sc`` writes into its SSV sets, as "instance.name"."""
    from ..interfaces import enum_items, variables

    return [f"{inst.name}.{v.name}" for inst in sc.fmus.values() for v in variables(inst.type)
            if enum_items(v) and v.name in inst.parameters]


def standard_export_note(sc: Scenario) -> str:
    """For the SSP 1.0 export (``--for ssp``): which importers of IMPORTERS cannot read
    it and what to do instead; "" where every one reads it."""
    enums = _enumeration_parameters(sc)
    if not enums:
        return ""
    names = {n: i.tool.split(" (")[0] for n, i in IMPORTERS.items() if i.enum_as_integer}
    cannot = [n for n in names if cannot_run(sc, n)]
    can = [n for n in names if n not in cannot]
    note = (f"{', '.join(enums)} written as ssv:Enumeration (SSP 1.0), which "
            f"{', '.join(names.values())} do not read")
    if can:
        note += f"; for {', '.join(names[n] for n in can)} export with " + \
            ", ".join(f"--for {n}" for n in can)
    if cannot:
        note += (f"; {', '.join(names[n] for n in cannot)} cannot run {sc.name} ("
                 + ", ".join(f"--for {n}" for n in cannot) + " says why)")
    return note


def unreadable(ssp: str | Path, importer: str) -> str:
    """Why ``importer`` cannot read the archive ``ssp`` (its ssv:Enumeration parameters,
    where the importer reads none: libcosim would abort the process); "" if it can."""
    if not IMPORTERS[importer].enum_as_integer:
        return ""
    with zipfile.ZipFile(ssp) as zf:
        found = [f"{n}: {el.get('name')}" for n in sorted(zf.namelist()) if n.endswith(".ssv")
                 for el in ET.fromstring(zf.read(n)).iter(_q("ssv", "Parameter"))
                 if el.find(_q("ssv", "Enumeration")) is not None]
    if not found:
        return ""
    return (f"{Path(ssp).name} has ssv:Enumeration parameters ({', '.join(found)}), which "
            f"{IMPORTERS[importer].tool} cannot read: export it with --for {importer}")


class ImporterError(ValueError):
    """The scenario sets what the target importer cannot (the message says what and why)."""


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def _num(x: float) -> str:
    return repr(float(x))


def _unit_of(var: Any) -> str | None:
    if var.unit:
        return var.unit
    if var.declaredType is not None and var.declaredType.unit:
        return var.declaredType.unit
    return None


def _units_element(parent: ET.Element, prefix: str, names: set[str], defs: dict[str, Any]) -> None:
    if not names:
        return
    units = ET.SubElement(parent, _q(prefix, "Units"))
    for name in sorted(names):
        u = ET.SubElement(units, _q("ssc", "Unit"), name=name)
        attrs = {}
        bu = defs.get(name).baseUnit if defs.get(name) is not None else None
        if bu is not None:
            for k in _BASE_UNITS:
                if getattr(bu, k, 0):
                    attrs[k] = str(getattr(bu, k))
            if bu.factor not in (None, 1.0):
                attrs["factor"] = _num(bu.factor)
            if bu.offset not in (None, 0.0):
                attrs["offset"] = _num(bu.offset)
        ET.SubElement(u, _q("ssc", "BaseUnit"), **attrs)


def _xml_bytes(root: ET.Element) -> bytes:
    ET.indent(root)
    return ET.tostring(root, encoding="utf-8", xml_declaration=True) + b"\n"


def ssv_value(vtype: str, value: Any) -> str:
    """A parameter value as SSV writes it (xs:double, xs:int, xs:boolean, xs:string)."""
    if vtype == "Real":
        return _num(value)
    if vtype == "Integer":
        return str(int(value))
    if vtype == "Boolean":
        return "true" if value else "false"
    return str(value)


def _ssv(set_name: str, params: dict[str, Any], md_vars: dict[str, Any],
         unit_defs: dict[str, Any], enum_as_integer: bool) -> bytes:
    root = ET.Element(_q("ssv", "ParameterSet"), version="1.0", name=set_name)
    plist = ET.SubElement(root, _q("ssv", "Parameters"))
    used: set[str] = set()
    for pname, value in params.items():
        var = md_vars[pname]
        p = ET.SubElement(plist, _q("ssv", "Parameter"), name=pname)
        vtype = "Integer" if var.type == "Enumeration" and enum_as_integer else var.type
        if vtype == "Enumeration":  # the item's name (SSP 1.0, ssv:Enumeration)
            attrs = {"value": next(i.name for i in var.declaredType.items
                                   if int(i.value) == int(value))}
        else:
            attrs = {"value": ssv_value(vtype, value)}
        if vtype == "Real" and (u := _unit_of(var)):
            attrs["unit"] = u
            used.add(u)
        ET.SubElement(p, _q("ssv", vtype), **attrs)
    _units_element(root, "ssv", used, unit_defs)
    return _xml_bytes(root)


def build_ssp(sc: Scenario, fmu_paths: dict[str, Path], unconnected_inputs: bool = True,
              enum_as_integer: bool = False) -> dict[str, bytes]:
    """The archive's members (name -> bytes) for a scenario and its built FMUs.

    ``unconnected_inputs=False`` leaves out the connectors of inputs that no
    connection drives (they keep their start values either way). fmpy 0.3's SSP
    runner needs that: it wires an unconnected input connector to the source of the
    component's previous connected input (quickstart: ``controller.v -> plant.F_ext``).
    ``enum_as_integer``: an Enumeration parameter as ssv:Integer (its value), not
    ssv:Enumeration (its item's name).
    """
    driven = {(c.dst, c.dst_var) for c in sc.connections}
    from fmpy import read_model_description

    mds = {t: read_model_description(str(fmu_paths[t]))
           for t in sorted({f.type for f in sc.fmus.values()})}
    unit_defs = {u.name: u for md in mds.values() for u in md.unitDefinitions}
    ex = sc.experiment
    members: dict[str, bytes] = {}
    root = ET.Element(_q("ssd", "SystemStructureDescription"), version="1.0", name=sc.name,
                      generationTool="pmlm-model (pmlm export-ssp)")
    if sc.description:
        root.set("description", sc.description)
    system = ET.SubElement(root, _q("ssd", "System"), name=sc.name)
    elements = ET.SubElement(system, _q("ssd", "Elements"))
    used_units: set[str] = set()
    for inst in sc.fmus.values():
        md = mds[inst.type]
        md_vars = {v.name: v for v in md.modelVariables}
        comp = ET.SubElement(elements, _q("ssd", "Component"), name=inst.name,
                             type="application/x-fmu-sharedlibrary",
                             source=f"resources/{inst.type}.fmu")
        conns = ET.SubElement(comp, _q("ssd", "Connectors"))
        for v in md.modelVariables:
            if v.causality not in ("input", "output"):
                continue
            if (v.causality == "input" and not unconnected_inputs
                    and (inst.name, v.name) not in driven):
                continue
            c = ET.SubElement(conns, _q("ssd", "Connector"), name=v.name, kind=v.causality)
            attrs = {}
            if v.type == "Real" and (u := _unit_of(v)):
                attrs["unit"] = u
                used_units.add(u)
            ET.SubElement(c, _q("ssc", v.type), **attrs)
        if inst.parameters:
            ssv_name = f"resources/{inst.name}.ssv"
            members[ssv_name] = _ssv(sc.name, inst.parameters, md_vars, unit_defs,
                                     enum_as_integer)
            binds = ET.SubElement(comp, _q("ssd", "ParameterBindings"))
            ET.SubElement(binds, _q("ssd", "ParameterBinding"), source=ssv_name)
    if sc.connections:
        cs = ET.SubElement(system, _q("ssd", "Connections"))
        for c in sc.connections:
            ET.SubElement(cs, _q("ssd", "Connection"), startElement=c.src,
                          startConnector=c.src_var, endElement=c.dst, endConnector=c.dst_var)
    _units_element(root, "ssd", used_units, unit_defs)
    de = ET.SubElement(root, _q("ssd", "DefaultExperiment"), startTime=_num(ex.start),
                       stopTime=_num(ex.stop))
    ann = ET.SubElement(ET.SubElement(de, _q("ssd", "Annotations")), _q("ssc", "Annotation"),
                        type="com.opensimulationplatform")
    alg = ET.SubElement(ann, _q("osp", "Algorithm"))
    ET.SubElement(alg, _q("osp", "FixedStepAlgorithm"), baseStepSize=_num(ex.step))
    members["SystemStructure.ssd"] = _xml_bytes(root)
    for t in mds:
        members[f"resources/{t}.fmu"] = Path(fmu_paths[t]).read_bytes()
    return members


def is_our_ssp(path: str | Path) -> bool:
    """An archive ``pmlm export-ssp`` wrote (its SystemStructure.ssd names us)."""
    try:
        with zipfile.ZipFile(path) as zf:
            ssd = zf.read("SystemStructure.ssd")
    except (OSError, KeyError, zipfile.BadZipFile):
        return False
    return b'generationTool="pmlm-model (pmlm export-ssp)"' in ssd


def export_ssp(sc: Scenario, fmu_paths: dict[str, Path] | None = None,
               dest: str | Path | None = None, unconnected_inputs: bool = True,
               importer: str = "ssp") -> Path:
    """Write ``dest`` (default ``<scenario>.ssp``), validate it, and return its path.

    ``importer`` (a key of IMPORTERS): write what that importer reads; ImporterError,
    before anything is written, if ``sc`` sets what it cannot (``cannot_run``).
    ``unconnected_inputs``: see ``build_ssp`` (False also where the importer says so).
    """
    if why := cannot_run(sc, importer):
        raise ImporterError(f"{sc.name}: {why}")
    imp = IMPORTERS[importer]
    if fmu_paths is None:
        from ..fmus.builder import ensure_fmus

        fmu_paths = ensure_fmus()
    dest = Path(dest) if dest is not None else Path(f"{sc.name}.ssp")
    members = build_ssp(sc, fmu_paths, unconnected_inputs and imp.unconnected_inputs,
                        imp.enum_as_integer)
    dest.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        for name in ["SystemStructure.ssd", *sorted(n for n in members
                                                    if n != "SystemStructure.ssd")]:
            zf.writestr(zipfile.ZipInfo(name, _ZIP_DATE), members[name],
                        compress_type=zipfile.ZIP_DEFLATED)
    replace_file(dest, buf.getvalue())
    problems = validate_ssp(dest)
    if problems:
        raise SSPError(f"{dest}: not valid SSP 1.0:\n" + "\n".join(problems))
    return dest


def _schema_dir() -> Path:
    import fmpy

    return Path(fmpy.__file__).resolve().parent / "ssp" / "schema"


def validate_ssp(path: str | Path) -> list[str]:
    """Problems of an .ssp against fmpy's SSP 1.0 schemas (SSD and every SSV); [] if valid.

    Also checks that every ``source`` the SSD references is in the archive.
    """
    from lxml import etree

    schemas = {kind: etree.XMLSchema(file=str(_schema_dir() / f"SystemStructure{kind}.xsd"))
               for kind in ("Description", "ParameterValues")}
    problems: list[str] = []
    with zipfile.ZipFile(path) as zf:
        names = set(zf.namelist())
        if "SystemStructure.ssd" not in names:
            return ["SystemStructure.ssd: missing"]
        docs = [("SystemStructure.ssd", "Description")]
        docs += [(n, "ParameterValues") for n in sorted(names) if n.endswith(".ssv")]
        for name, kind in docs:
            tree = etree.fromstring(zf.read(name))
            schema = schemas[kind]
            if not schema.validate(tree):
                problems += [f"{name}:{e.line}: {e.message}" for e in schema.error_log]
        ssd = etree.fromstring(zf.read("SystemStructure.ssd"))
        for el in ssd.iter():
            src = el.get("source")
            if src is not None and src not in names:
                problems.append(f"SystemStructure.ssd: {el.tag.split('}')[1]} source {src!r} "
                                "is not in the archive")
    return problems
