"""Rebuild the patched pythonfmu wrapper ``binaries/linux64/libpythonfmu-export.so``.

The FMUs' native part is pythonfmu's C++ wrapper (``pythonfmu-export``), renamed to
the model identifier. pythonfmu 0.7.0's wrapper has a use after free at process
exit and turns every Python exception into fmi2Fatal with a corrupted instance; the
two patches in ``patches/`` fix them (each patch file says how). This script
rebuilds the shipped binary from the upstream source at the pinned commit plus
those patches, and records what it did in ``wrapper.json``.

    python -m pmlm_model.fmus.native.build_wrapper --source PYTHONFMU_REPO [--check]

``--source`` is a clone of NTNU-IHB/PythonFMU (bare or not; the pinned commit is
read with ``git archive``) or a directory holding ``pythonfmu-export/src`` at that
commit. Every upstream file is verified by its git blob id before patching.
``--check`` builds into a temporary folder and compares with the shipped binary
(byte-identical with the same compiler and Python headers).

Toolchain, needed only here: git, g++ (C++17) and the Python headers
(``Python.h``; from the running interpreter's ``sysconfig`` include directory, or
``--python-include``; on Debian ``python3-dev``). The wrapper is compiled against
the stable ABI (``Py_LIMITED_API`` = 3.10, the project's minimum) and does not link
libpython: like pythonfmu's own binary it takes the Python C API from the host
process, so one binary serves every Python 3.10+ host; a C host preloads libpython.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
PATCHES = ("0001-teardown-use-after-free.patch", "0002-python-exception-fmi2error.patch")
MANIFEST = HERE / "wrapper.json"
OUTPUT = HERE / "binaries" / "linux64" / "libpythonfmu-export.so"

#: pythonfmu 0.7.0 ("bump version"): the native source of the PyPI 0.7.0 release.
UPSTREAM = "NTNU-IHB/PythonFMU"
UPSTREAM_COMMIT = "f301adc2e654a5dc2619a7dda675e78ab5f79d8b"
PYTHONFMU_VERSION = "0.7.0"
#: where pythonfmu-export/src lives in the tree at that commit
UPSTREAM_SRC = "pythonfmu/pythonfmu-export/src"
#: git blob ids of the upstream files used (relative to UPSTREAM_SRC)
UPSTREAM_BLOBS = {
    "fmi/fmi2FunctionTypes.h": "ae65c3447377646bff608098ed5f416e8406129f",
    "fmi/fmi2Functions.h": "247e288bb6ea8337d4bfeb1bd28e8aed80e597f3",
    "fmi/fmi2TypesPlatform.h": "a8771d603af674bb22c6b1218e013884aa335ce6",
    "pythonfmu/IPyState.hpp": "38375ab7dec6730d2d7f02156f33c67e47c30928",
    "pythonfmu/Logger.hpp": "0054d0b26c074017d349f371b804cc92ac81d371",
    "pythonfmu/PySlaveInstance.cpp": "f05c8669dca850caba7faae7d06196dda9af510e",
    "pythonfmu/PyState.hpp": "f8fba154933ed6a2e1f473621b3c8be9f3abfb1f",
    "pythonfmu/SlaveInstance.hpp": "4416c4e2ed3dc718393fa26b3a9d1480e869b0c1",
    "pythonfmu/fmi2.cpp": "1706f28496c1f80e936e074862b5a0c5760a8c47",
    "pythonfmu/fmu_except.hpp": "cd76667e9cfd3c22d57d93a5112a38fa02477228",
}
SOURCES = ("pythonfmu/fmi2.cpp", "pythonfmu/PySlaveInstance.cpp")
#: upstream's CMake Release build (-O3 -DNDEBUG, C++17, shared, PIC, stable ABI), plus
#: hidden visibility so that only the fmi2* functions are exported.
CXXFLAGS = (
    "-std=c++17", "-O3", "-DNDEBUG", "-fPIC", "-fvisibility=hidden",
    "-DPy_LIMITED_API=0x030A0000",
)
LDFLAGS = ("-shared", "-Wl,-soname,libpythonfmu-export.so", "-Wl,--build-id=sha1")


class WrapperBuildError(RuntimeError):
    """The upstream source, the patches or the compiler did not give a valid wrapper."""


def _blob_id(data: bytes) -> str:
    return hashlib.sha1(b"blob %d\0" % len(data) + data).hexdigest()


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _run(cmd: list[str], cwd: Path | None = None) -> str:
    out = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    if out.returncode != 0:
        raise WrapperBuildError(f"{' '.join(cmd)} failed:\n{out.stdout}{out.stderr}")
    return out.stdout


def fetch_source(source: Path, dest: Path) -> Path:
    """Copy the upstream pythonfmu-export/src at UPSTREAM_COMMIT into ``dest``; verify it."""
    src = dest / "src"
    git_dir = None
    if (source / "HEAD").is_file() and (source / "objects").is_dir():
        git_dir = source
    elif (source / ".git").exists():
        git_dir = source / ".git"
    if git_dir is not None:
        archive = dest / "upstream.tar"
        _run(["git", f"--git-dir={git_dir}", "archive", "-o", str(archive), UPSTREAM_COMMIT,
              UPSTREAM_SRC])
        shutil.unpack_archive(archive, dest / "tree")
        shutil.copytree(dest / "tree" / UPSTREAM_SRC, src)
    else:
        root = next((p for p in (source / UPSTREAM_SRC, source / "src", source)
                     if (p / "pythonfmu" / "PySlaveInstance.cpp").is_file()), None)
        if root is None:
            raise WrapperBuildError(f"{source}: no pythonfmu-export/src found")
        shutil.copytree(root, src)
    for rel, blob in UPSTREAM_BLOBS.items():
        p = src / rel
        if not p.is_file() or _blob_id(p.read_bytes()) != blob:
            raise WrapperBuildError(f"{p}: not the upstream file of {UPSTREAM}@{UPSTREAM_COMMIT}")
    return src


def apply_patches(src: Path) -> None:
    """Apply patches/ in order (git apply, which also checks that each applies cleanly)."""
    for name in PATCHES:
        _run(["git", "apply", "-p1", "--whitespace=nowarn", str(HERE / "patches" / name)],
             cwd=src)


def python_include(explicit: str | None = None) -> Path:
    inc = Path(explicit or sysconfig.get_paths()["include"])
    if not (inc / "Python.h").is_file():
        raise WrapperBuildError(f"Python.h not found in {inc}: install the Python headers "
                                "(python3-dev) or pass --python-include")
    return inc


def compile_wrapper(src: Path, out: Path, include: Path, cxx: str = "g++") -> None:
    """Compile the two wrapper sources into ``out`` (file paths kept out of the binary)."""
    out.parent.mkdir(parents=True, exist_ok=True)
    cmd = [cxx, *CXXFLAGS, f"-ffile-prefix-map={src}=pythonfmu-export/src",
           f"-I{include}", f"-I{src}", *(str(src / s) for s in SOURCES), *LDFLAGS,
           "-o", str(out)]
    _run(cmd, cwd=src)


def check_binary(path: Path) -> dict:
    """Facts about a built wrapper; raise if it links libpython or lacks an FMI function."""
    dyn = _run(["readelf", "-dW", str(path)])
    needed = [ln.split("[", 1)[1].rstrip("]") for ln in dyn.splitlines() if "(NEEDED)" in ln]
    if any(n.startswith("libpython") for n in needed):
        raise WrapperBuildError(f"{path} links {needed}: it must take Python from the host")
    syms = _run(["readelf", "-sW", "--dyn-syms", str(path)])
    exported = sorted({ln.split()[-1] for ln in syms.splitlines()
                       if " FUNC " in ln and " GLOBAL " in ln and " UND " not in ln})
    for f in ("fmi2Instantiate", "fmi2DoStep", "fmi2FreeInstance", "fmi2GetFMUstate"):
        if f not in exported:
            raise WrapperBuildError(f"{path} does not export {f}")
    versions = _run(["objdump", "-T", str(path)])
    glibc = sorted({w.split("_", 1)[1] for w in versions.replace("(", " ").replace(")", " ")
                    .split() if w.startswith("GLIBC_2")},
                   key=lambda v: tuple(int(x) for x in v.split(".")))
    return {"needed": needed, "exported_fmi2": len([e for e in exported
                                                      if e.startswith("fmi2")]),
            "glibc_min": glibc[-1] if glibc else None}


def build(source: Path, out: Path, include: str | None = None, cxx: str = "g++") -> dict:
    """Fetch, verify, patch and compile; return the manifest entry of the binary."""
    inc = python_include(include)
    with tempfile.TemporaryDirectory(prefix="pmlm_wrapper_") as tmp:
        src = fetch_source(source, Path(tmp))
        apply_patches(src)
        compile_wrapper(src, out, inc, cxx)
    facts = check_binary(out)
    compiler = _run([cxx, "--version"]).splitlines()[0]
    header_version = next((ln.split('"')[1] for ln in
                           (inc / "patchlevel.h").read_text().splitlines()
                           if ln.startswith("#define PY_VERSION ")), "?")
    return {
        "sha256": _sha256(out),
        "compiler": compiler,
        "python_headers": header_version,
        "cxxflags": list(CXXFLAGS),
        "ldflags": list(LDFLAGS),
        **facts,
    }


def manifest(entry: dict) -> dict:
    return {
        "pythonfmu": PYTHONFMU_VERSION,
        "upstream": UPSTREAM,
        "commit": UPSTREAM_COMMIT,
        "patches": {n: _sha256(HERE / "patches" / n) for n in PATCHES},
        "binaries": {"linux64/libpythonfmu-export.so": entry},
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--source", required=True, type=Path,
                    help=f"a clone of {UPSTREAM} (or a pythonfmu-export/src at the commit)")
    ap.add_argument("--python-include", help="directory holding Python.h")
    ap.add_argument("--cxx", default="g++")
    ap.add_argument("--check", action="store_true",
                    help="build into a temporary folder and compare with the shipped binary")
    args = ap.parse_args(argv)
    if sys.platform != "linux":
        raise SystemExit("builds the linux64 wrapper only (win64 keeps pythonfmu's DLL)")
    if args.check:
        with tempfile.TemporaryDirectory(prefix="pmlm_wrapper_check_") as tmp:
            entry = build(args.source, Path(tmp) / OUTPUT.name, args.python_include, args.cxx)
        shipped = json.loads(MANIFEST.read_text())["binaries"]["linux64/libpythonfmu-export.so"]
        same = entry["sha256"] == shipped["sha256"] == _sha256(OUTPUT)
        print(f"rebuilt {entry['sha256']}\nshipped {_sha256(OUTPUT)}\n"
              f"{'identical' if same else 'DIFFERENT'} "
              f"({entry['compiler']}, Python headers {entry['python_headers']})")
        return 0 if same else 1
    entry = build(args.source, OUTPUT, args.python_include, args.cxx)
    MANIFEST.write_text(json.dumps(manifest(entry), indent=2) + "\n")
    print(f"wrote {OUTPUT} ({entry['sha256']}) and {MANIFEST}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
