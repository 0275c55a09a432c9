"""Build the PMLM FMUs from ``fmu_src/`` reproducibly, and document their variables.

``build_fmus(names, dest)`` writes one FMI 2.0 co-simulation FMU per slave;
``ensure_fmus(dest)`` rebuilds only what is missing or out of date (it compares
the GUID stored in each FMU, which is derived from the content of every input,
so an up-to-date check costs one hash of the sources and one small zip read).

Packaging: pythonfmu's loader puts ``resources/`` first on sys.path and imports
the slave module by name into the host's ``sys.modules``. So each FMU carries

- the pure core as ``resources/_pmlm_core_<stamp>/`` (a copy of pmlm_model/core),
- the interface tables as ``resources/_pmlm_interfaces_<stamp>/`` (a copy of
  pmlm_model/interfaces, its ``from ..core import`` pointed at the private core),
- pythonfmu's runtime as ``resources/_pythonfmu_<stamp>/``,
- the shared slave plumbing as ``resources/_pmlm_fmu_<stamp>.py``,
- its slave module as ``resources/_pmlm_<name>_<stamp>.py``,

where ``<stamp>`` is a hash of all the build inputs: two FMUs from the same
build share identical private modules, FMUs from different sources never do,
and no FMU ever imports the host's ``pmlm_model`` or ``pythonfmu``.

The FMU is assembled here (not by ``pythonfmu build``) so that it is
byte-reproducible: a deterministic GUID, no generation date, sorted zip
members with fixed timestamps. The modelDescription.xml comes from pythonfmu's
``Fmi2Slave.to_xml()`` and is then completed from the interface table
(pmlm_model.interfaces: units, descriptions, min/max, ModelStructure
dependencies, InitialUnknowns, DefaultExperiment, FMU-state capabilities); every
FMU must pass ``fmpy.validation.validate_fmu`` with zero problems or the build
fails. The variable tables of docs/fmus.md are generated from the same tables.
"""

from __future__ import annotations

import hashlib
import importlib
import io
import os
import re
import sys
import tempfile
import uuid
import zipfile
from collections.abc import Iterable
from pathlib import Path
from xml.etree import ElementTree as ET

from ..interfaces import BASE_UNITS, INTERFACES, OUTPUT, PARAMETER, UNIT_DEFINITIONS
from ..interfaces.text import bound_text, equations, real_text, start_text
from . import cache

__all__ = [
    "FMU_NAMES",
    "BuildError",
    "build_fmus",
    "default_dest",
    "docs_markdown",
    "ensure_fmus",
    "source_stamp",
    "update_docs",
    "variable_table_markdown",
]

#: The FMUs and their slave source files in fmu_src/.
FMU_SOURCES = {
    "PMLMPlant": "pmlm_plant.py",
    "RobustBoundedController": "robust_bounded_controller.py",
    "Trajectory": "trajectory.py",
    "Disturbance": "disturbance.py",
}
FMU_NAMES = tuple(FMU_SOURCES)
if FMU_NAMES != tuple(INTERFACES):  # pragma: no cover - a packaging mistake
    raise ImportError(f"build.FMU_SOURCES {FMU_NAMES} != interfaces {tuple(INTERFACES)}")

#: Bump when the packaging itself changes in a way the hashed files do not show.
BUILD_FORMAT = "pmlm-fmu-build 1"

_PACKAGE_DIR = Path(__file__).resolve().parents[1]  # pmlm_model/
_REPO_ROOT = _PACKAGE_DIR.parent
_CORE_DIR = _PACKAGE_DIR / "core"
_INTERFACES_DIR = _PACKAGE_DIR / "interfaces"
_SUPPORT = "fmu_support.py"
#: The part of pythonfmu a slave needs at run time (its builder is not bundled).
_PYTHONFMU_RUNTIME = (
    "_version.py",
    "default_experiment.py",
    "enums.py",
    "fmi2slave.py",
    "logmsg.py",
    "variables.py",
)
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)
_DOC_BEGIN = "<!-- BEGIN GENERATED VARIABLE TABLES (pmlm_model.fmus.builder.update_docs) -->"
_DOC_END = "<!-- END GENERATED VARIABLE TABLES -->"



class BuildError(RuntimeError):
    """An FMU could not be built or failed validation."""


class ForeignFmuError(BuildError):
    """A file in the way of an FMU to build is not one this builder wrote: never replaced."""


#: The generationTool of every FMU this builder writes (how a file is recognised as ours).
GENERATION_TOOL_TAG = "pmlm_model.fmus.builder"
_TOOL_RE = re.compile(rb'\sgenerationTool="([^"]*)"')


def generated_by(path: Path, tag: str = GENERATION_TOOL_TAG) -> bool:
    """``path`` is a regular file, a zip whose modelDescription.xml's generationTool names
    ``tag`` (this builder by default)."""
    if path.is_symlink() or not path.is_file():
        return False
    try:
        with zipfile.ZipFile(path) as zf:
            head = zf.read("modelDescription.xml")[:4000]
    except (OSError, KeyError, EOFError, zipfile.BadZipFile, ValueError):
        return False
    m = _TOOL_RE.search(head)
    return bool(m) and tag.encode() in m.group(1)


def _refuse_foreign(path: Path) -> None:
    """ForeignFmuError if ``path`` exists and is not an FMU this builder wrote."""
    if (path.exists() or path.is_symlink()) and not generated_by(path):
        raise ForeignFmuError(
            f"{path} is not an FMU built by pmlm-model (no generationTool "
            f"{GENERATION_TOOL_TAG!r} in a readable modelDescription.xml, or a symlink); it is "
            "never rebuilt over: move it away or choose another folder")


# -- inputs and stamps -----------------------------------------------------------


def _fmu_src_dir() -> Path:
    """fmu_src/: bundled in the package (a wheel) or next to it (a checkout)."""
    from ..bundled import fmu_src_dir

    src = fmu_src_dir()
    if src is None or not (src / _SUPPORT).is_file():
        raise BuildError(f"the FMU sources (fmu_src/{_SUPPORT}) are not in {_PACKAGE_DIR} "
                         f"(_fmu_src/) nor in the checkout {_REPO_ROOT} (fmu_src/)")
    return src


def default_dest() -> Path:
    """The per-user cache folder of the current sources (pmlm_model.fmus.cache)."""
    from .cache import cache_dir

    return cache_dir(source_stamp())


def _pythonfmu_dir() -> Path:
    import pythonfmu

    return Path(pythonfmu.__file__).resolve().parent


def _binaries() -> list[tuple[Path, str, str]]:
    """(file, platform folder, suffix) of the wrapper libraries: pythonfmu's prebuilt
    ones, each replaced by the binary of pmlm_model.fmus.native where there is one for
    this pythonfmu version (linux64: finds Python by itself, any resource URI, glibc
    2.17, errors always logged; see pmlm_model/fmus/native/README.md)."""
    from pythonfmu import __version__ as pythonfmu_version

    from .native import wrapper_binaries

    root = _pythonfmu_dir() / "resources" / "binaries"
    out = []
    for f in sorted(root.rglob("*")):
        if f.is_file() and f.suffix in (".so", ".dll", ".dylib"):
            out.append((f, f.parent.relative_to(root).as_posix(), f.suffix))
    if not out:
        raise BuildError(f"no pythonfmu binaries found under {root}")
    patched = {(plat, suffix): entry for entry in wrapper_binaries(pythonfmu_version)
               for _, plat, suffix in (entry,)}
    return [patched.get((plat, suffix), (f, plat, suffix)) for f, plat, suffix in out]


def _input_files() -> list[tuple[str, Path]]:
    """Every file whose content goes into an FMU (label, path), in a fixed order."""
    src = _fmu_src_dir()
    files = [(f"core/{p.name}", p) for p in sorted(_CORE_DIR.glob("*.py"))]
    files += [(f"interfaces/{p.name}", p) for p in sorted(_INTERFACES_DIR.glob("*.py"))]
    files += [(f"fmu_src/{n}", src / n) for n in sorted({_SUPPORT, *FMU_SOURCES.values()})]
    pfmu = _pythonfmu_dir()
    files += [(f"pythonfmu/{n}", pfmu / n) for n in _PYTHONFMU_RUNTIME]
    files += [(f"binaries/{plat}/{f.name}", f) for f, plat, _ in _binaries()]
    here = Path(__file__).resolve().parent
    files.append(("fmus/builder.py", here / "builder.py"))
    files.append(("fmus/docs.py", here / "docs.py"))
    return files


def source_stamp() -> str:
    """SHA-256 (hex) of every build input; its first 12 digits name the private modules
    (hashed once per process while no input file changes: same size, modification time
    and inode)."""
    files = _input_files()
    key = []
    for label, path in files:
        st = path.stat()
        key.append((label, str(path), st.st_size, st.st_mtime_ns, st.st_ino))
    key_t = tuple(key)
    digest = _STAMPS.get(key_t)
    if digest is None:
        h = hashlib.sha256(BUILD_FORMAT.encode())
        for label, path in files:
            data = path.read_bytes()
            h.update(f"\0{label}\0{len(data)}\0".encode())
            h.update(data)
        digest = _STAMPS[key_t] = h.hexdigest()
    return digest


#: source_stamp's digests by the inputs' (label, path, size, mtime, inode).
_STAMPS: dict[tuple, str] = {}


def _guid(digest: str, name: str) -> str:
    h = hashlib.sha256(f"{digest}:{name}".encode()).hexdigest()
    return "{" + str(uuid.UUID(hex=h[:32])) + "}"


def _snake(name: str) -> str:
    return re.sub(r"(?<=[a-z])(?=[A-Z])", "_", name).lower()


# -- bundling ----------------------------------------------------------------------

_FORBIDDEN_IMPORT = re.compile(r"^\s*(from|import)\s+(pmlm_model|pythonfmu|fmu_support)\b", re.M)
_PARENT_IMPORT = re.compile(r"^\s*from\s+\.\.", re.M)


def _rewrite(text: str, stamp: str, origin: str) -> str:
    """Point the slave imports at the private, stamped copies."""
    text = re.sub(
        r"^(\s*)from pmlm_model import core\s*$",
        rf"\1import _pmlm_core_{stamp} as core",
        text,
        flags=re.M,
    )
    text = re.sub(r"^(\s*)from pmlm_model\.interfaces(\.\w+)? import",
                  rf"\1from _pmlm_interfaces_{stamp}\2 import", text, flags=re.M)
    text = re.sub(r"^(\s*)from pythonfmu\.", rf"\1from _pythonfmu_{stamp}.", text, flags=re.M)
    text = re.sub(r"^(\s*)from fmu_support import", rf"\1from _pmlm_fmu_{stamp} import", text,
                  flags=re.M)
    bad = _FORBIDDEN_IMPORT.search(text)
    if bad:
        raise BuildError(f"{origin}: unsupported import {bad.group(0).strip()!r}; use "
                         "'from pmlm_model import core', 'from pmlm_model.interfaces... import', "
                         "'from pythonfmu.<module> import ...' or 'from fmu_support import ...'")
    return text


def _rewrite_interface(text: str, stamp: str, origin: str) -> str:
    """Point an interface module's ``from ..core import`` at the private core."""
    text = re.sub(r"^(\s*)from \.\.core(\.\w+)? import", rf"\1from _pmlm_core_{stamp}\2 import",
                  text, flags=re.M)
    bad = _FORBIDDEN_IMPORT.search(text) or _PARENT_IMPORT.search(text)
    if bad:
        raise BuildError(f"{origin}: unsupported import {bad.group(0).strip()!r}; the interfaces "
                         "use relative imports and 'from ..core import ...' only")
    return text


def _resources(stamp: str, name: str) -> tuple[dict[str, bytes], str]:
    """The resources/ files of one FMU (relative path -> bytes) and its slave module name."""
    files: dict[str, bytes] = {}
    for p in sorted(_CORE_DIR.glob("*.py")):
        text = p.read_text(encoding="utf-8")
        if _FORBIDDEN_IMPORT.search(text):
            raise BuildError(f"{p}: the core must use relative imports only")
        files[f"_pmlm_core_{stamp}/{p.name}"] = text.encode("utf-8")
    for p in sorted(_INTERFACES_DIR.glob("*.py")):
        text = _rewrite_interface(p.read_text(encoding="utf-8"), stamp, str(p))
        files[f"_pmlm_interfaces_{stamp}/{p.name}"] = text.encode("utf-8")
    pfmu = _pythonfmu_dir()
    from pythonfmu import __version__ as pythonfmu_version

    files[f"_pythonfmu_{stamp}/__init__.py"] = (
        f'"""Private copy of the pythonfmu {pythonfmu_version} runtime (bundled by '
        'pmlm_model.fmus.builder)."""\n'
    ).encode()
    for n in _PYTHONFMU_RUNTIME:
        files[f"_pythonfmu_{stamp}/{n}"] = (pfmu / n).read_bytes()
    src = _fmu_src_dir()
    support = _rewrite((src / _SUPPORT).read_text(encoding="utf-8"), stamp, _SUPPORT)
    support, n = re.subn(r'^BUILD_STAMP = "unbundled"$', f'BUILD_STAMP = "{stamp}"', support,
                         flags=re.M)
    if n != 1:
        raise BuildError(f'{_SUPPORT} must define BUILD_STAMP = "unbundled" (set by the build)')
    files[f"_pmlm_fmu_{stamp}.py"] = support.encode("utf-8")
    module = f"_pmlm_{_snake(name)}_{stamp}"
    slave = _rewrite((src / FMU_SOURCES[name]).read_text(encoding="utf-8"), stamp,
                     FMU_SOURCES[name])
    if not re.search(rf"^class {name}\(\s*Fmi2Slave\s*\)\s*:", slave, re.M):
        raise BuildError(f"{FMU_SOURCES[name]} must define 'class {name}(Fmi2Slave):'")
    files[f"{module}.py"] = slave.encode("utf-8")
    files["slavemodule.txt"] = module.encode()
    from .native import HINT_FILE, python_hint

    files[HINT_FILE] = python_hint()  # where the native binary may find a Python
    return files, module


def _slave_xml(files: dict[str, bytes], module: str, name: str, stamp: str):
    """pythonfmu's modelDescription (Element) and the slave's VARIABLES table."""
    prefixes = (f"_pmlm_core_{stamp}", f"_pmlm_interfaces_{stamp}", f"_pythonfmu_{stamp}",
                f"_pmlm_fmu_{stamp}", module)
    with tempfile.TemporaryDirectory(prefix="pmlm_fmu_", dir=cache.private_tmpdir()) as tmp:
        try:
            for rel, data in files.items():
                p = Path(tmp, rel)
                p.parent.mkdir(parents=True, exist_ok=True)
                p.write_bytes(data)
        except OSError as exc:
            raise BuildError(f"cannot write the build's temporary files in {tmp}: "
                             f"{exc.strerror or exc} (free space there, or set TMPDIR to "
                             "a writable folder with room)") from exc
        before = set(sys.modules)
        sys.path.insert(0, tmp)
        try:
            importlib.invalidate_caches()
            mod = importlib.import_module(module)
            cls = getattr(mod, name)
            inst = cls(instance_name="pmlm_build", resources=tmp)
            root = inst.to_xml()
            table = inst.VARIABLES
        finally:
            sys.path.remove(tmp)
            # drop what this build imported (never modules a loaded FMU is using)
            for key in [k for k in sys.modules if k.startswith(prefixes) and k not in before]:
                del sys.modules[key]
            importlib.invalidate_caches()
    return root, table


_fmt = real_text


def _complete_xml(root: ET.Element, table, name: str, guid: str) -> bytes:
    """Add units, descriptions, bounds, ModelStructure and the FMI options; serialise."""
    from pythonfmu import __version__ as pythonfmu_version

    root.set("guid", guid)
    root.attrib.pop("generationDateAndTime", None)
    root.set("generationTool", f"PythonFMU {pythonfmu_version} + {GENERATION_TOOL_TAG}")
    cosim = root.find("CoSimulation")
    cosim.set("modelIdentifier", name)
    cosim.set("canGetAndSetFMUstate", "true")
    cosim.set("canSerializeFMUstate", "true")
    cosim.set("canHandleVariableCommunicationStepSize", "true")
    for key, value in getattr(INTERFACES[name], "CAPABILITIES", {}).items():
        cosim.set(key, ("true" if value else "false") if isinstance(value, bool) else str(value))

    meta = {v.name: v for v in table}
    variables = root.find("ModelVariables")
    svs = list(variables)
    index = {sv.get("name"): i + 1 for i, sv in enumerate(svs)}
    if set(index) != set(meta):
        raise BuildError(f"{name}: registered variables differ from VARIABLES")
    used_units = set()
    enums: dict[str, tuple[tuple[str, str], ...]] = {}
    for sv in svs:
        v = meta[sv.get("name")]
        if not v.description:
            raise BuildError(f"{name}.{v.name}: every variable needs a description")
        sv.set("description", v.description)
        typed = sv[0]
        attrs = dict(typed.attrib)
        typed.attrib.clear()
        if v.unit is not None:
            if v.unit not in UNIT_DEFINITIONS:
                raise BuildError(f"{name}.{v.name}: unit {v.unit!r} is not in "
                                 "interfaces.UNIT_DEFINITIONS")
            typed.set("unit", v.unit)
            used_units.add(v.unit)
        if v.min is not None:
            typed.set("min", _fmt(v.min) if typed.tag == "Real" else str(int(v.min)))
        if v.max is not None:
            typed.set("max", _fmt(v.max) if typed.tag == "Real" else str(int(v.max)))
        for k, val in attrs.items():
            typed.set(k, val)
        if v.enumeration is not None:
            enums[v.enumeration[0]] = v.enumeration[1]
            typed.tag = "Enumeration"
            typed.set("declaredType", v.enumeration[0])

    if used_units:
        units = ET.Element("UnitDefinitions")
        for u in sorted(used_units):
            unit = ET.SubElement(units, "Unit", {"name": u})
            ET.SubElement(unit, "BaseUnit",
                          {k: str(UNIT_DEFINITIONS[u][k]) for k in BASE_UNITS
                           if k in UNIT_DEFINITIONS[u]})
        root.insert(list(root).index(cosim) + 1, units)

    if enums:
        # pythonfmu 0.7.0 has no Enumeration variable class: the slave registers an Integer
        # (fmi2Get/SetInteger serve both), and the XML declares the Enumeration type here
        types = ET.Element("TypeDefinitions")
        for type_name, items in sorted(enums.items()):
            simple = ET.SubElement(types, "SimpleType", {"name": type_name})
            enum = ET.SubElement(simple, "Enumeration")
            for value, (item, text) in enumerate(items):
                ET.SubElement(enum, "Item", {"name": item, "value": str(value),
                                             "description": text})
        after = root.find("UnitDefinitions")
        anchor = after if after is not None else cosim
        root.insert(list(root).index(anchor) + 1, types)

    params = [v.name for v in table if v.causality == PARAMETER]
    structure = root.find("ModelStructure")
    for child in list(structure):
        structure.remove(child)
    outputs = [v for v in table if v.causality == OUTPUT]
    if outputs:
        out_node = ET.SubElement(structure, "Outputs")
        init_node = ET.SubElement(structure, "InitialUnknowns")
        for v in sorted(outputs, key=lambda v: index[v.name]):
            deps = sorted(index[d] for d in v.depends)
            ET.SubElement(out_node, "Unknown", {
                "index": str(index[v.name]),
                "dependencies": " ".join(map(str, deps)),
            })
            init = params if v.init_depends is None else v.init_depends
            ideps = sorted({index[d] for d in (*init, *v.depends)})
            ET.SubElement(init_node, "Unknown", {
                "index": str(index[v.name]),
                "dependencies": " ".join(map(str, ideps)),
            })
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"


def _zip_bytes(files: dict[str, bytes]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        for arcname in sorted(files):
            info = zipfile.ZipInfo(arcname, date_time=_ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.create_system = 3
            info.external_attr = 0o644 << 16
            zf.writestr(info, files[arcname], compresslevel=9)
    return buf.getvalue()


#: what the GUID of a needsExecutionTool="false" build derives from besides the digest
_NO_EXECUTION_TOOL = ":needsExecutionTool=false"


def _build_one(name: str, digest: str, dest: Path, needs_execution_tool: bool = True) -> Path:
    stamp = digest[:12]
    resources, module = _resources(stamp, name)
    root, table = _slave_xml(resources, module, name, stamp)
    files = {f"resources/{k}": v for k, v in resources.items()}
    guid = _guid(digest if needs_execution_tool else digest + _NO_EXECUTION_TOOL, name)
    if not needs_execution_tool:  # pmlm build --no-execution-tool (docs/fmus.md)
        root.find("CoSimulation").set("needsExecutionTool", "false")
    files["modelDescription.xml"] = _complete_xml(root, table, name, guid)
    from .docs import documentation

    files.update(documentation(name, guid, needs_execution_tool))
    for f, plat, suffix in _binaries():
        files[f"binaries/{plat}/{name}{suffix}"] = f.read_bytes()
    data = _zip_bytes(files)

    from fmpy.validation import validate_fmu

    path = dest / f"{name}.fmu"
    tmp = dest / f".{name}.fmu.{os.getpid()}.tmp"
    tmp.unlink(missing_ok=True)  # a leftover of a killed build (a symlink: only the link)
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL
                     | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_BINARY", 0), 0o644)
    except OSError as exc:
        raise _write_error(path, exc) from exc
    try:
        try:
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
        except OSError as exc:
            raise _write_error(path, exc) from exc
        problems = validate_fmu(str(tmp))
        if problems:
            raise BuildError(f"{name}.fmu fails fmpy validation:\n  " + "\n  ".join(problems))
        cache.record(path, data)  # its SHA-256 if in the cache, before it is in place
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def _write_error(path: Path, exc: OSError) -> BuildError:
    """A BuildError that names the FMU file that could not be written and why."""
    return BuildError(f"cannot write {path}: {exc.strerror or exc} (free space there, or "
                      "build elsewhere: PMLM_CACHE_DIR or --fmu-dir)")


def _check_names(names: Iterable[str] | None) -> list[str]:
    if not names:
        return list(FMU_NAMES)
    out = []
    for n in names:
        if n not in FMU_SOURCES:
            raise ValueError(f"unknown FMU {n!r}; known: {', '.join(FMU_NAMES)}")
        out.append(n)
    return out


def build_fmus(names: list[str] | None = None, dest: str | Path | None = None,
               needs_execution_tool: bool = True) -> list[Path]:
    """Build the named FMUs (default: all four) into ``dest`` (default: the user cache).

    Returns the FMU paths. Raises BuildError if an FMU fails fmpy validation, and
    ForeignFmuError (before building anything) if a file in a given ``dest`` that an
    FMU would replace is not one this builder wrote. The same sources always give byte-identical
    files.
    ``needs_execution_tool=False`` writes needsExecutionTool="false" (for importers that
    refuse the flag; the FMU still needs a Python, see externalDependencies.txt), with
    its own GUID; its default ``dest`` is the cache's ``no-execution-tool`` subfolder.
    """
    names = _check_names(names)
    if dest is not None:  # a folder of the user's (the cache holds only ours)
        for n in names:
            _refuse_foreign(Path(dest) / f"{n}.fmu")
        dest = Path(dest)
    else:
        dest = default_dest() if needs_execution_tool else default_dest() / "no-execution-tool"
    cache.trusted_dir(dest)  # the cache: made private, refused if others could write there
    dest.mkdir(parents=True, exist_ok=True)
    digest = source_stamp()
    return [_build_one(n, digest, dest, needs_execution_tool) for n in names]


_GUID_RE = re.compile(rb'\sguid="([^"]*)"')


def _stored_guid(path: Path) -> str | None:
    try:
        with zipfile.ZipFile(path) as zf:
            head = zf.read("modelDescription.xml")[:2000]
    except (OSError, KeyError, zipfile.BadZipFile):
        return None
    m = _GUID_RE.search(head)
    return m.group(1).decode() if m else None


def ensure_fmus(dest: str | Path | None = None) -> dict[str, Path]:
    """All four FMUs in ``dest`` (default: the user cache), building missing or stale ones.

    Up to date means a readable zip (every CRC checked) whose GUID equals the one
    derived from the current sources, so this costs one hash of the inputs and one
    pass over each FMU when nothing changed. An existing file that is stale (an FMU of
    this builder from other sources) is rebuilt with one line on stderr
    (pmlm_model.fmus.cache.problem); so is a corrupt one in the cache. In a folder given
    by the user, a file that is not an FMU this builder wrote (another tool's FMU, a
    corrupt file, a symlink to an out-of-date FMU) is never replaced: ForeignFmuError,
    before anything is built. A compiled FMU there (``pmlm build --native``,
    pmlm_model.fmus.compiled) is used as it is, and rebuilt compiled when stale.
    """
    from .cache import cache_dir, problem

    digest = source_stamp()
    user_folder = dest is not None
    dest = cache.trusted_dir(Path(dest) if dest is not None else cache_dir(digest))
    out = {}
    stale = []
    native = []  # compiled FMUs (pmlm build --native) in a user's folder: kept compiled
    for n in FMU_NAMES:
        path = dest / f"{n}.fmu"
        out[n] = path
        why = problem(path, _guid(digest, n))
        if why is not None and user_folder:
            from . import compiled

            if compiled.is_native(path):
                why = problem(path, compiled.native_guid(n))
                if why is not None:
                    print(f"pmlm: rebuilding {path}: {why}", file=sys.stderr)
                    native.append(n)
                continue
            _refuse_foreign(path)
        if why is not None:
            if why != "missing":
                print(f"pmlm: rebuilding {path}: {why}", file=sys.stderr)
            stale.append(n)
    if native:
        from . import compiled

        compiled.build_native_fmus(native, dest)
    if stale:
        try:
            dest.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise BuildError(f"cannot create the FMU folder {dest}: {exc.strerror or exc} "
                             "(build elsewhere: PMLM_CACHE_DIR or --fmu-dir)") from exc
        for n in stale:
            _build_one(n, digest, dest)
    return out


# -- documentation -----------------------------------------------------------------


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def _type_text(v) -> str:
    """The FMI type of a variable; an Enumeration with its items (value = name)."""
    if v.enumeration is None:
        return v.type
    items = ", ".join(f"{i} {n}" for i, (n, _) in enumerate(v.enumeration[1]))
    return f"Enumeration {v.enumeration[0]} ({items})"


def variable_table_markdown(model: str) -> str:
    """A Markdown table of one FMU's variables, from its interface table."""
    rows = [
        "| name | causality | type | unit | start | min | max | description |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for v in INTERFACES[model].VARIABLES:
        rows.append("| " + " | ".join(_cell(c) for c in (
            f"`{v.name}`", v.causality, _type_text(v), v.unit or "", start_text(v),
            bound_text(v, v.min), bound_text(v, v.max), v.description,
        )) + " |")
    return "\n".join(rows) + "\n"


def docs_markdown(fmus: dict[str, Path] | None = None) -> str:
    """The generated part of docs/fmus.md: equations and variable table of each FMU.

    Generated from pmlm_model.interfaces (``fmus`` is accepted and ignored).
    """
    parts = []
    for n, m in INTERFACES.items():
        eq = equations(m)
        parts.append(f"### {n}\n\n{m.DESCRIPTION}\n\n" + (f"{eq}\n\n" if eq else "")
                     + variable_table_markdown(n))
    return "\n".join(parts)


def update_docs(doc_path: str | Path, fmus: dict[str, Path] | None = None) -> bool:
    """Rewrite the generated section of ``doc_path``; True if the file changed."""
    doc_path = Path(doc_path)
    text = doc_path.read_text(encoding="utf-8")
    start, end = text.index(_DOC_BEGIN) + len(_DOC_BEGIN), text.index(_DOC_END)
    new = text[:start] + "\n\n" + docs_markdown() + "\n" + text[end:]
    if new != text:
        doc_path.write_text(new, encoding="utf-8")
    return new != text


def generated_docs_section(doc_path: str | Path) -> str:
    """The generated section as it stands in ``doc_path`` (for the drift test)."""
    text = Path(doc_path).read_text(encoding="utf-8")
    start, end = text.index(_DOC_BEGIN) + len(_DOC_BEGIN), text.index(_DOC_END)
    return text[start:end].strip("\n") + "\n"
