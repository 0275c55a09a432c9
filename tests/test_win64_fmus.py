"""The win64 DLLs of the compiled FMUs (pmlm_model.fmus.compiled, ``pmlm build --native``)
under wine: the project's C host (pmlm_model/interop/c/pmlm_host.c) cross-built for
x86_64-windows-gnu with zig runs each of the four FMUs' binaries/win64 DLL, and prints
the numbers that the same host built for Linux prints on the linux64 binary, to the
bound below (docs/fmus.md, "The compiled FMUs on Windows": where they differ, and why).

Needs wine with its 64-bit loader (Debian: wine, wine64) and the ziglang package; skips
without them. One private WINEPREFIX in a temporary folder for the session (never
~/.wine), one persistent wineserver for it, stopped at the end.
"""

from __future__ import annotations

import math
import os
import shutil
import struct
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from pmlm_model.fmus import compiled

REPO = Path(__file__).resolve().parent.parent
HOST_C = REPO / "pmlm_model" / "interop" / "c" / "pmlm_host.c"
#: Largest deviation allowed between win64 under wine and linux64, relative to the
#: largest magnitude of the column (measured over every real output of the four FMUs: at
#: most 1.1e-12, the plant's y_ddot; 7.3e-16 for the controller's v; docs/fmus.md).
BOUND = 1e-11
#: model -> (driven input or -, its real outputs that move, host options, V, F) for
#: 2,000 steps of 0.5 ms (the controller's x_ref and rho stay constant with y_ref at 0)
RUNS = {
    "PMLMPlant": ("v", ("y", "y_dot", "y_ddot", "F_fric", "F_ripple", "m_actual"),
                  ["-r", "dm_amp=0.3"], "12.0", "3.0"),
    "RobustBoundedController": ("y", ("v", "e", "x", "h_stable"), [], "0.1", "3.0"),
    "Trajectory": ("-", ("y_ref", "y_ref_dot", "y_ref_ddot"), ["-r", "omega=37.0"], "0",
                   "0"),
    "Disturbance": ("-", ("F_ext",), ["-r", "amplitude=2.5", "-S",
                                       "start_times=0.05,0.3,0.61"], "0", "0"),
}
STEPS, H = 2000, "0.0005"

pytestmark = [
    pytest.mark.skipif(sys.platform != "linux", reason="wine runs on Linux"),
    pytest.mark.skipif(shutil.which("wine") is None or shutil.which("wineserver") is None
                       or not (shutil.which("wine64") or Path("/usr/lib/wine/wine64").exists()),
        reason="no wine with its 64-bit loader (Debian: apt-get install wine wine64)"),
    pytest.mark.skipif(compiled.compiler(compiled.WIN64) is None,
                       reason="no zig (the ziglang package) for the win64 DLLs"),
    pytest.mark.skipif(compiled.compiler() is None, reason="no C compiler for linux64"),
]


@pytest.fixture(scope="session")
def wine_env(tmp_path_factory):
    """The environment of every wine call: a fresh private prefix, booted once (wineboot
    takes seconds), its wineserver kept alive for the session (started before wineboot:
    the services wineboot starts live as long as it, with their output on /dev/null, not
    on a pipe that a test would wait on)."""
    prefix = tmp_path_factory.mktemp("wineprefix")
    env = {**os.environ, "WINEPREFIX": str(prefix), "WINEARCH": "win64", "WINEDEBUG": "-all"}
    subprocess.run(["wineserver", "-p"], env=env, timeout=60, check=True)
    boot = subprocess.run(["wine", "wineboot", "-i"], env=env, stdout=subprocess.DEVNULL,
                          stderr=subprocess.DEVNULL, timeout=600)
    if boot.returncode != 0:
        subprocess.run(["wineserver", "-k"], env=env, timeout=60)
        pytest.fail(f"wineboot -i failed (exit {boot.returncode}) in {prefix}")
    yield env
    subprocess.run(["wineserver", "-k"], env=env, timeout=60)


@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> dict[str, Path]:
    paths = compiled.build_native_fmus(dest=tmp_path_factory.mktemp("native"))
    return {p.stem: p for p in paths}


@pytest.fixture(scope="module")
def hosts(tmp_path_factory) -> tuple[Path, Path]:
    """The one C host, for Linux (compile_host: the machine's cc) and for Windows (zig)."""
    import fmpy

    sys.path.insert(0, str(REPO / "tests"))
    from test_interop_c_host import compile_host

    d = tmp_path_factory.mktemp("hosts")
    exe = d / "pmlm_host.exe"
    inc = Path(fmpy.__file__).parent / "c-code"
    subprocess.run([*compiled.compiler(compiled.WIN64), "-std=c99", "-Wall", "-Wextra",
                    "-Werror", f"-I{inc}", str(HOST_C), "-o", str(exe)], check=True,
                   timeout=900)
    return compile_host(d), exe


def _windows(path: Path) -> str:
    """``path`` as a Windows program under wine sees it (Z: is /)."""
    return "Z:" + str(path).replace("/", "\\")


def test_dlls_import_only_windows_system_dlls(fmus, tmp_path):
    """objdump -p: each DLL imports KERNEL32.dll and the Universal CRT's API sets
    (api-ms-win-crt-*.dll, part of Windows 10 and later) only, no Visual C++ runtime and
    no Python, and exports the FMI 2.0 functions the linux64 binary exports."""
    from pmlm_model.fmus.native.build_wrapper import pe_facts

    if shutil.which("objdump") is None:
        pytest.skip("no objdump (binutils)")
    for model, fmu in fmus.items():
        with zipfile.ZipFile(fmu) as zf:
            dll, so = tmp_path / f"{model}.dll", tmp_path / f"{model}.so"
            dll.write_bytes(zf.read(compiled.WIN64.binary(model)))
            so.write_bytes(zf.read(compiled.LINUX64.binary(model)))
        facts = pe_facts(dll)
        assert "KERNEL32.dll" in facts["needed"]
        others = [n for n in facts["needed"] if n != "KERNEL32.dll"]
        assert others and all(n.startswith("api-ms-win-crt-") for n in others), facts
        linux = subprocess.run(["objdump", "-T", str(so)], capture_output=True, text=True,
                               check=True).stdout
        exported = {ln.split()[-1] for ln in linux.splitlines()
                    if " fmi2" in ln and "*UND*" not in ln}
        assert facts["exported_fmi2"] == len(exported) > 20


def _rows(run: subprocess.CompletedProcess) -> list[list[float]]:
    assert run.returncode == 0, run.stderr[-2000:]
    return [[float(x) for x in ln.split()] for ln in run.stdout.splitlines()]


def _ordinal(x: float) -> int:
    """``x``'s place on the line of doubles (neighbouring doubles differ by 1)."""
    i = struct.unpack("<q", struct.pack("<d", x))[0]
    return i if i >= 0 else -(i & 0x7FFFFFFFFFFFFFFF)


@pytest.fixture(scope="module")
def unzipped(fmus, tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("unzipped")
    for model, fmu in fmus.items():
        with zipfile.ZipFile(fmu) as zf:
            zf.extractall(root / model)
    return {model: root / model for model in fmus}


@pytest.mark.parametrize(("model", "output"),
                         [(m, o) for m, run in RUNS.items() for o in run[1]])
def test_win64_under_wine_gives_the_linux64_numbers(model, output, unzipped, hosts,
                                                     wine_env):
    """The same host on the same FMU, Linux against Windows (wine): the same number of
    rows, the same times (the host's own arithmetic, no libm), and the input and output
    within BOUND of the column's largest magnitude (where they differ: the math library,
    glibc's against the DLL's, docs/fmus.md). ``pytest -s`` prints by how much."""
    from fmpy import read_model_description

    unzip = unzipped[model]
    md = read_model_description(str(unzip))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    vin, _, sets, amp, freq = RUNS[model]
    sets = [f"{vr[s.split('=')[0]]}={s.split('=', 1)[1]}" if "=" in s else s for s in sets]
    args = [md.guid, "uri", str(STEPS), H, str(vr[vin]) if vin != "-" else "-",
            str(vr[output]), amp, freq]
    linux_host, windows_host = hosts
    lin = _rows(subprocess.run([str(linux_host), *sets, str(unzip), model, *args],
                               capture_output=True, text=True, timeout=120))
    win = _rows(subprocess.run(["wine", str(windows_host), *sets, _windows(unzip), model,
                                *args], capture_output=True, text=True, timeout=120,
                               env=wine_env))
    assert len(win) == len(lin) == STEPS + 1
    assert [r[0] for r in win] == [r[0] for r in lin]
    assert len({r[2] for r in lin}) > 300  # the output moved
    for col, name in [(1, vin)] * (vin != "-") + [(2, output)]:  # the input, the output
        a, b = [r[col] for r in lin], [r[col] for r in win]
        assert all(math.isfinite(x) for x in b)
        scale = max(map(abs, a), default=0.0)
        worst = max(abs(x - y) for x, y in zip(a, b))
        assert worst <= BOUND * scale, (name, worst, scale)
        ulps = max((abs(_ordinal(x) - _ordinal(y)) for x, y in zip(a, b)
                    if abs(x) >= 1e-3 * scale), default=0)
        differ = sum(x != y for x, y in zip(a, b))
        print(f"\n{model} {name}: {differ} of {len(a)} differ, max abs {worst:.3g}, "
              f"relative {worst / scale if scale else 0.0:.2g}, max ulps {ulps} "
              "(where |value| >= 1e-3 of the largest)")


def test_a_missing_dll_is_reported_by_the_windows_host(fmus, hosts, wine_env, tmp_path):
    """The Windows host names the binary it could not load (exit 3), as on Linux."""
    unzip = tmp_path / "fmu"
    with zipfile.ZipFile(fmus["Trajectory"]) as zf:
        zf.extractall(unzip)
    (unzip / "binaries" / "win64" / "Trajectory.dll").unlink()
    run = subprocess.run(["wine", str(hosts[1]), _windows(unzip), "Trajectory", "{}", "uri",
                          "1", "0.1", "-", "0"], capture_output=True, text=True, timeout=120,
                         env=wine_env)
    assert run.returncode == 3
    assert "binaries\\win64\\Trajectory.dll failed: LoadLibrary error 126" in run.stderr


@pytest.mark.parametrize("bad", [["-r", "2=-0.1"], ["-S", "1=1,x"]])
def test_refusals_log_the_linux64_messages(bad, fmus, hosts, wine_env, tmp_path):
    """A refused parameter of the Disturbance (width below its min: the value written as
    Python writes it; start_times that do not parse): the same status and the same
    logged line on Windows as on Linux."""
    from fmpy import read_model_description

    unzip = tmp_path / "fmu"
    with zipfile.ZipFile(fmus["Disturbance"]) as zf:
        zf.extractall(unzip)
    args = ["Disturbance", read_model_description(str(unzip)).guid, "uri", "10", "0.001",
            "-", "0"]
    lin = subprocess.run([str(hosts[0]), "-l", *bad, str(unzip), *args], capture_output=True,
                         text=True, timeout=120)
    win = subprocess.run(["wine", str(hosts[1]), "-l", *bad, _windows(unzip), *args],
                         capture_output=True, text=True, timeout=120, env=wine_env)
    assert lin.returncode == win.returncode == 5
    assert "logStatusError: Disturbance 'Disturbance' at t = 0.0 s: parameter " in lin.stderr
    assert win.stderr.replace("\r\n", "\n") == lin.stderr
