"""Build the FMUs' native binaries: ``binaries/linux64/pmlm_fmi2.so`` (FMI 2.0) and
``binaries/x86_64-linux/pmlm_fmi3.so`` (FMI 3.0), each from its entry-point file
(``src/pmlm_fmi2.c``, ``src/pmlm_fmi3.c``) and the shared Python host (``src/pmlm_host.c``,
``src/pmlm_host.h``), with the Python adapter (``adapter.py``) and ``python_info.py``
embedded.

    python -m pmlm_model.fmus.native.build_wrapper [--check] [--wrapper fmi2|fmi3]
        [--platform linux64|win64|x86_64-linux]

Without ``--wrapper`` and ``--platform`` both shipped binaries are built (or checked).

The binary is plain C (no C++ runtime, no Python symbols: the Python C API is looked
up when an FMU is instantiated, see the top of src/pmlm_host.c), cross-compiled with
zig (``pip install ziglang``, a clang toolchain with its own C libraries) for a fixed
target, so that the result does not depend on the build machine:

- linux64: ``x86_64-linux-gnu.2.17``, i.e. linked against glibc 2.17 (the manylinux2014
  baseline: RHEL/CentOS 7, Ubuntu 14.04 and later), needing only libc.so.6 and libdl.so.2;
- win64: ``x86_64-windows-gnu`` (MinGW-w64 against the Universal CRT); built on request
  only, not shipped: it has not been run on Windows (see README.md).

The Python files reach the C source as ``pmlm_adapter.h``, written into the temporary
build folder (byte arrays, the adapter's SHA-256 prefix as ``PMLM_ADAPTER_DIGEST``); the
``source_sha256`` recorded is over every input file (see :func:`source_digest`).
Without debug information, symbol table or build id, two builds with the same zig
version give the same bytes wherever the source lies. ``--check`` builds into a
temporary folder and compares with the shipped binary and ``wrapper.json``, and checks
the binary: the 44 fmi2 (75 fmi3) functions exported, no Python symbol, no libpython,
libstdc++ or libgcc_s dependency, no glibc symbol version above 2.17. The FMI 3.0 binary
is recorded under the manifest's ``fmi3`` key.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import re
import subprocess
import sys
import tempfile
from pathlib import Path

from ..cache import UntrustedFolderError, private_tmpdir
from ..fmi_headers import header_dir, headers

HERE = Path(__file__).resolve().parent
SOURCE = HERE / "src" / "pmlm_fmi2.c"
MANIFEST = HERE / "wrapper.json"
#: the shared Python host (the .c compiled) and the functions both standards share
HOST = tuple(HERE / "src" / f for f in ("pmlm_host.c", "pmlm_host.h", "pmlm_entries.h"))
#: the Python files embedded in both binaries: (file, C name)
EMBEDDED = ((HERE / "adapter.py", "PMLM_ADAPTER"), (HERE / "python_info.py", "PMLM_PYTHON_INFO"))
#: the pythonfmu version whose Fmi2Slave protocol the wrapper speaks (and is tested with)
PYTHONFMU_VERSION = "0.7.0"
GLIBC_MAX = "2.17"
TARGETS = {
    "linux64": {"file": "linux64/pmlm_fmi2.so", "target": f"x86_64-linux-gnu.{GLIBC_MAX}",
                "flags": ["-fPIC", "-fvisibility=hidden", "-Wl,--build-id=none"]},
    "win64": {"file": "win64/pmlm_fmi2.dll", "target": "x86_64-windows-gnu", "flags": []},
}
CFLAGS = ["-std=c99", "-O2", "-g0", "-Wall", "-Wextra", "-Werror", "-shared", "-s"]
#: the libraries a linux64 binary may need (all in glibc 2.17)
ALLOWED_NEEDED = {"libc.so.6", "libdl.so.2", "libpthread.so.0", "libm.so.6"}
FMI2_FUNCTIONS = 44  # 34 co-simulation and common, 10 Model Exchange

#: the FMI 3.0 front end (src/pmlm_fmi3.c) for pythonfmu3's Fmi3SlaveBase slaves
SOURCE3 = HERE / "src" / "pmlm_fmi3.c"
PYTHONFMU3_VERSION = "0.3.4"
TARGETS3 = {
    "x86_64-linux": {"file": "x86_64-linux/pmlm_fmi3.so",
                     "target": f"x86_64-linux-gnu.{GLIBC_MAX}",
                     "flags": ["-fPIC", "-fvisibility=hidden", "-Wl,--build-id=none"]},
}
FMI3_FUNCTIONS = 75
#: wrapper -> (source, targets, exported-function prefix, number of exports, ELF platform)
WRAPPERS = {
    "fmi2": (SOURCE, TARGETS, "fmi2", FMI2_FUNCTIONS, "linux64"),
    "fmi3": (SOURCE3, TARGETS3, "fmi3", FMI3_FUNCTIONS, "x86_64-linux"),
}


class WrapperBuildError(RuntimeError):
    """The compiler did not give a binary that passes the checks."""


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _run(cmd: list[str]) -> str:
    out = subprocess.run(cmd, capture_output=True, text=True)
    if out.returncode != 0:
        raise WrapperBuildError(f"{' '.join(cmd)} failed:\n{out.stdout}{out.stderr}")
    return out.stdout


def zig() -> list[str]:
    """The zig command (the ziglang package of this interpreter)."""
    try:
        import ziglang  # noqa: F401
    except ImportError as exc:
        raise WrapperBuildError("zig is needed to build the wrapper: pip install ziglang") from exc
    return [sys.executable, "-m", "ziglang"]


def sources(wrapper: str = "fmi2") -> list[Path]:
    """Every file a wrapper's binary is built from: its entry points, the host, the
    embedded Python, the FMI standard's headers."""
    return [WRAPPERS[wrapper][0], *HOST, *(f for f, _ in EMBEDDED),
            *headers("2.0" if wrapper == "fmi2" else "3.0")]


def source_digest(wrapper: str = "fmi2") -> str:
    """SHA-256 over the wrapper's sources: each file's name, a NUL, its SHA-256."""
    h = hashlib.sha256()
    for f in sources(wrapper):
        h.update(f.name.encode() + b"\0" + _sha256(f).encode())
    return h.hexdigest()


def adapter_header() -> str:
    """``pmlm_adapter.h``: each embedded Python file as a NUL-terminated byte array, and
    ``PMLM_ADAPTER_DIGEST``, the first 16 hex digits of the adapter's SHA-256 (the name of
    its module in the interpreter: a changed adapter is a new module)."""
    out = ["/* generated by build_wrapper.py from " + ", ".join(f.name for f, _ in EMBEDDED)
           + ": do not edit */", ""]
    for f, name in EMBEDDED:
        data = f.read_bytes()
        rows = [", ".join(str(b) for b in data[i:i + 24]) for i in range(0, len(data), 24)]
        out += [f"static const char {name}[] = {{", *(f"    {r}," for r in rows), "    0};", ""]
    digest = _sha256(EMBEDDED[0][0])[:16]
    out.append(f'#define PMLM_ADAPTER_DIGEST "{digest}"')
    return "\n".join(out) + "\n"


def compile_wrapper(out: Path, platform: str = "linux64", wrapper: str = "fmi2") -> dict:
    """Compile the wrapper's sources for ``platform`` into ``out``; the build facts."""
    source, targets = WRAPPERS[wrapper][:2]
    t = targets[platform]
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="pmlm_wrapper_gen_", dir=private_tmpdir()) as gen:
        Path(gen, "pmlm_adapter.h").write_text(adapter_header(), encoding="utf-8")
        cmd = [*zig(), "cc", "-target", t["target"], *CFLAGS, *t["flags"], "-I", gen,
               "-I", str(header_dir()), "-o", str(out), str(source), str(HOST[0])]
        _run(cmd)
    for junk in out.parent.glob(out.stem + ".*"):  # zig's import library / pdb on win64
        if junk != out and junk.suffix in (".lib", ".pdb", ".a"):
            junk.unlink()
    version = _run([*zig(), "version"]).strip()
    return {"compiler": f"zig {version} cc", "target": t["target"],
            "cflags": [*CFLAGS, *t["flags"]], "source_sha256": source_digest(wrapper)}


def _version_key(v: str) -> tuple[int, ...]:
    return tuple(int(x) for x in v.split("."))


def elf_facts(path: Path, prefix: str = "fmi2") -> dict:
    """What a linux64 binary needs and exports (readelf, objdump -T)."""
    dyn = _run(["readelf", "-dW", str(path)])
    needed = [ln.split("[", 1)[1].rstrip("]") for ln in dyn.splitlines() if "(NEEDED)" in ln]
    table = _run(["objdump", "-T", str(path)])
    versions = sorted(set(re.findall(r"\b(GLIBC|GLIBCXX|CXXABI|GCC)_([0-9][0-9.]*)", table)),
                      key=lambda kv: (kv[0], _version_key(kv[1])))
    exported, undefined = [], []
    for ln in table.splitlines():
        parts = ln.split()
        if len(parts) < 2 or "DF" not in parts and "DO" not in parts:
            continue
        (undefined if "*UND*" in parts else exported).append(parts[-1])
    glibc = [v for k, v in versions if k == "GLIBC"]
    return {
        "needed": needed,
        f"exported_{prefix}": len([e for e in exported if e.startswith(prefix)]),
        "undefined_python": sorted(u for u in undefined if u.startswith(("Py", "_Py"))),
        "glibc_max": glibc[-1] if glibc else None,
        "other_versions": [f"{k}_{v}" for k, v in versions if k != "GLIBC"],
    }


def check_linux64(path: Path, wrapper: str = "fmi2") -> dict:
    """Raise unless ``path`` runs on glibc 2.17 without libpython or a C++ runtime."""
    prefix, count = WRAPPERS[wrapper][2:4]
    f = elf_facts(path, prefix)
    problems = []
    if f[f"exported_{prefix}"] != count:
        problems.append(f"exports {f[f'exported_{prefix}']} {prefix} functions, not {count}")
    if f["undefined_python"]:
        problems.append(f"needs Python symbols at load time: {f['undefined_python'][:5]}")
    extra = [n for n in f["needed"] if n not in ALLOWED_NEEDED]
    if extra:
        problems.append(f"needs {extra} (only {sorted(ALLOWED_NEEDED)} allowed)")
    if f["glibc_max"] and _version_key(f["glibc_max"]) > _version_key(GLIBC_MAX):
        problems.append(f"needs GLIBC_{f['glibc_max']} > {GLIBC_MAX}")
    if f["other_versions"]:
        problems.append(f"needs {f['other_versions']} (a C++ or GCC runtime)")
    if problems:
        raise WrapperBuildError(f"{path}: " + "; ".join(problems))
    return f


def pe_facts(path: Path) -> dict:
    """The DLLs a win64 binary imports and its fmi2 exports (objdump -p)."""
    text = _run(["objdump", "-p", str(path)])
    dlls = sorted(set(re.findall(r"DLL Name: (\S+)", text)))
    exports = set(re.findall(r"\b(fmi2\w+)\b", text.split("Export Address Table")[-1]))
    return {"needed": dlls, "exported_fmi2": len(exports)}


def build(platform: str, out: Path, wrapper: str = "fmi2") -> dict:
    entry = compile_wrapper(out, platform, wrapper)
    elf = platform == WRAPPERS[wrapper][4]
    facts = check_linux64(out, wrapper) if elf else pe_facts(out)
    return {"sha256": _sha256(out), **entry, **facts}


def _names(wrapper: str) -> list[str]:
    return [f.relative_to(HERE).as_posix() if f.is_relative_to(HERE) else f"fmpy/c-code/{f.name}"
            for f in sources(wrapper)]


def manifest(entries: dict[str, dict]) -> dict:
    return {
        "wrapper": "pmlm_fmi2",
        "sources": _names("fmi2"),
        "pythonfmu": PYTHONFMU_VERSION,
        "binaries": entries,
    }


def fmi3_manifest(entries: dict[str, dict]) -> dict:
    """The manifest's ``fmi3`` entry."""
    return {"wrapper": "pmlm_fmi3", "sources": _names("fmi3"),
            "pythonfmu3": PYTHONFMU3_VERSION, "binaries": entries}


def _recorded(wrapper: str, rel: str) -> dict:
    info = json.loads(MANIFEST.read_text())
    if wrapper == "fmi3":
        info = info.get("fmi3", {})
    return info.get("binaries", {}).get(rel, {})


def _record(wrapper: str, rel: str, entry: dict) -> None:
    info = json.loads(MANIFEST.read_text()) if MANIFEST.is_file() else manifest({})
    fmi3 = info.get("fmi3")
    if wrapper == "fmi3":
        fmi3 = fmi3_manifest({**(fmi3 or {}).get("binaries", {}), rel: entry})
        new = manifest(info.get("binaries", {}))
    else:
        new = manifest({**info.get("binaries", {}), rel: entry})
    if fmi3 is not None:
        new["fmi3"] = fmi3
    MANIFEST.write_text(json.dumps(new, indent=2) + "\n")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--wrapper", choices=sorted(WRAPPERS),
                    help="fmi2 or fmi3 (default: both, or the one of --platform)")
    ap.add_argument("--platform", choices=sorted({*TARGETS, *TARGETS3}),
                    help="default: linux64 (fmi2) and x86_64-linux (fmi3)")
    ap.add_argument("--check", action="store_true",
                    help="rebuild into a temporary folder and compare with the shipped binary")
    ap.add_argument("--out", type=Path, help="write the binary here instead of binaries/ "
                                             "(wrapper.json is left alone)")
    args = ap.parse_args(argv)
    jobs = []
    for w, (_, targets, _, _, default) in WRAPPERS.items():
        if args.wrapper not in (None, w):
            continue
        if args.platform is None:
            jobs.append((w, default))
        elif args.platform in targets:
            jobs.append((w, args.platform))
    if not jobs:
        ap.error(f"--platform {args.platform} is not a platform of --wrapper {args.wrapper}")
    if args.out is not None and len(jobs) > 1:
        ap.error("--out needs one binary: give --wrapper")
    rc = 0
    for w, platform in jobs:
        rc = max(rc, _main_one(w, platform, args.check, args.out))
        if rc == 2:  # refused to build here: so is the next one
            break
    return rc


def _main_one(wrapper: str, platform: str, check: bool, out: Path | None) -> int:
    rel = WRAPPERS[wrapper][1][platform]["file"]
    shipped = HERE / "binaries" / rel
    try:
        if check:
            with tempfile.TemporaryDirectory(prefix="pmlm_wrapper_check_",
                                             dir=private_tmpdir()) as tmp:
                entry = build(platform, Path(tmp) / Path(rel).name, wrapper)
            recorded = _recorded(wrapper, rel)
            have = _sha256(shipped) if shipped.is_file() else None
            same = entry["sha256"] == recorded.get("sha256") == have
            print(f"{rel}\nrebuilt {entry['sha256']}\nshipped {have}\nrecorded "
                  f"{recorded.get('sha256')}\n{'identical' if same else 'DIFFERENT'} "
                  f"({entry['compiler']}, {entry['target']}); needs {entry['needed']}, "
                  f"glibc <= {entry.get('glibc_max')}")
            if not same and entry["compiler"] != recorded.get("compiler"):
                print(f"(the shipped binary was built with {recorded.get('compiler')}: "
                      "install that zig version to compare)")
            return 0 if same else 1
        dest = out or shipped
        entry = build(platform, dest, wrapper)
    except WrapperBuildError as exc:
        print(f"build_wrapper: {exc}", file=sys.stderr)
        return 1
    except UntrustedFolderError as exc:  # a TMPDIR others could write: nothing built there
        print(f"build_wrapper: {exc}", file=sys.stderr)
        return 2
    if out is None:
        _record(wrapper, rel, entry)
    print(f"wrote {dest} ({entry['sha256']}); needs {entry['needed']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
