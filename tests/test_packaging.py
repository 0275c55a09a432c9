"""Out of the checkout: the wheel, installed into a fresh venv, used from an empty
directory; the scenario lookup by name; the FMU cache location.

The wheel is built once (``python -m build``, sdist then the wheel from the sdist,
where the ``build`` package is installed; else ``pip wheel``) and installed with
``--no-deps`` into a new venv whose dependencies come from this environment's
site-packages through a .pth file, appended after the venv's own site-packages:
``pmlm_model`` is imported from the new venv, never from the checkout.
"""

from __future__ import annotations

import os
import subprocess
import sys
import sysconfig
import tarfile
import zipfile
from pathlib import Path

import pytest

from pmlm_model.cli import main
from pmlm_model.fmus import builder as build

ROOT = Path(__file__).resolve().parents[1]
SCENARIO_NAMES = sorted(p.stem for p in (ROOT / "scenarios").glob("*.toml"))


def _setuptools_ok() -> bool:
    try:
        import setuptools
    except ImportError:
        return False
    return int(setuptools.__version__.split(".")[0]) >= 77


def _has_build() -> bool:
    """The PyPA 'build' package is installed (by its metadata: the checkout's build/
    output folder would pass for a namespace package named build)."""
    from importlib.metadata import PackageNotFoundError, distribution

    try:
        distribution("build")
    except PackageNotFoundError:
        return False
    return True


@pytest.fixture(scope="module")
def dist(tmp_path_factory) -> Path:
    """A folder with the wheel (and the sdist it was built from, with ``build``)."""
    out = tmp_path_factory.mktemp("dist")
    # without network access for the build requirements where this env has them
    isolation = [] if _setuptools_ok() else None
    if _has_build():
        cmd = [sys.executable, "-m", "build", "--outdir", str(out)]
        cmd += ["--no-isolation"] if isolation is not None else []
    else:
        cmd = [sys.executable, "-m", "pip", "wheel", "--no-deps", "-w", str(out)]
        cmd += ["--no-build-isolation"] if isolation is not None else []
    r = subprocess.run([*cmd, str(ROOT)], cwd=out, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert len(list(out.glob("*.whl"))) == 1, list(out.iterdir())
    return out


@pytest.fixture(scope="module")
def venv(dist, tmp_path_factory) -> Path:
    """A fresh venv with the wheel; dependencies from this environment (appended)."""
    d = tmp_path_factory.mktemp("venv") / "v"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(d)], check=True,
                   timeout=120)
    py = d / "bin" / "python"
    wheel = next(dist.glob("*.whl"))
    # not the checkout on PYTHONPATH: its pmlm_model.egg-info (the sdist build writes it)
    # would pass for an installed pmlm-model and pip would not install the wheel
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    r = subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "--quiet",
                        "--no-deps", "--no-index", str(wheel)],
                       capture_output=True, text=True, timeout=300, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    site = Path(subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()"
                                "['purelib'])"], capture_output=True, text=True,
                               check=True).stdout.strip())
    deps = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
    (site / "_pmlm_test_dependencies.pth").write_text("\n".join(sorted(deps)) + "\n")
    return d


@pytest.fixture()
def user(venv, tmp_path):
    """Run a command of the venv in an empty directory with an empty FMU cache."""
    cwd, cache = tmp_path / "empty", tmp_path / "cache"
    cwd.mkdir()
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "PMLM_CACHE_DIR", "VIRTUAL_ENV")}
    env.update(XDG_CACHE_HOME=str(cache), CI="1", MPLBACKEND="Agg")

    def run(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
        exe = venv / "bin" / args[0]
        return subprocess.run([str(exe), *args[1:]], cwd=cwd, env=env, capture_output=True,
                              text=True, timeout=timeout)

    run.cwd, run.cache = cwd, cache
    return run


def test_the_package_comes_from_the_new_venv(user, venv) -> None:
    r = user("python", "-c", "import pmlm_model, pmlm_model.bundled as b; "
             "print(pmlm_model.__file__); print(b.fmu_src_dir()); print(b.scenarios_dir())")
    assert r.returncode == 0, r.stderr
    for line in r.stdout.split():
        assert Path(line).is_relative_to(venv), line
    assert not Path(r.stdout.split()[0]).is_relative_to(ROOT)


def test_list_shows_the_bundled_scenarios(user) -> None:
    r = user("pmlm", "list")
    assert r.returncode == 0, r.stderr
    names = [line.split()[0] for line in r.stdout.splitlines()]
    assert names == SCENARIO_NAMES and len(names) >= 9
    assert "INVALID" not in r.stdout


def test_run_quickstart_by_name_uses_the_cache(user) -> None:
    r = user("pmlm", "run", "quickstart", timeout=180)
    assert r.returncode == 0, r.stdout + r.stderr
    assert r.stdout.startswith("PASS quickstart"), r.stdout
    assert (user.cwd / "results" / "quickstart" / "summary.json").is_file()
    # the FMUs went to the user cache, keyed by the source digest, not to the directory
    cached = sorted(user.cache.glob("pmlm-model/fmus/*/*.fmu"))
    assert [p.stem for p in cached] == sorted(build.FMU_NAMES)
    assert cached[0].parent.name == build.source_stamp()[:16]
    assert not list(user.cwd.rglob("*.fmu"))


def test_build_dest_writes_documented_fmus(user, tmp_path) -> None:
    dest = tmp_path / "out"
    r = user("pmlm", "build", "--dest", str(dest), timeout=180)
    assert r.returncode == 0, r.stderr
    fmus = sorted(dest.glob("*.fmu"))
    assert [p.stem for p in fmus] == sorted(build.FMU_NAMES)
    ref = build.build_fmus(dest=tmp_path / "checkout")  # the same sources, from the checkout
    for p, q in zip(fmus, sorted(ref)):
        with zipfile.ZipFile(p) as zf:
            names = zf.namelist()
            deps = zf.read("documentation/externalDependencies.txt").decode()
        assert "documentation/index.html" in names
        assert "LD_PRELOAD" in deps and "python3.dll" in deps
        assert p.read_bytes() == q.read_bytes(), p.name


def test_scenario_show_prints_the_file(user) -> None:
    r = user("pmlm", "scenario", "show", "quickstart")
    assert r.returncode == 0, r.stderr
    assert r.stdout == (ROOT / "scenarios" / "quickstart.toml").read_text(encoding="utf-8")
    r = user("pmlm", "scenario", "show", "no_such_scenario")
    assert r.returncode == 2 and "quickstart" in r.stderr


def test_a_checkout_on_pythonpath_reads_its_own_folders(user, venv) -> None:
    """PYTHONPATH=checkout comes first: the checkout's package, fmu_src/ and scenarios/."""
    code = ("import pmlm_model, pmlm_model.bundled as b; print(pmlm_model.__file__); "
            "print(b.fmu_src_dir()); print(b.scenarios_dir())")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    r = subprocess.run([str(venv / "bin" / "python"), "-c", code], cwd=user.cwd, env=env,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert [Path(p) for p in r.stdout.split()] == [
        ROOT / "pmlm_model" / "__init__.py", ROOT / "fmu_src", ROOT / "scenarios"]
    r = subprocess.run([str(venv / "bin" / "python"), "-m", "pmlm_model.cli", "list"],
                       cwd=user.cwd, env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert [ln.split()[0] for ln in r.stdout.splitlines()] == SCENARIO_NAMES


def test_sdist_holds_what_the_wheel_needs(dist) -> None:
    sdists = list(dist.glob("*.tar.gz"))
    if not sdists:
        pytest.skip("the PyPA 'build' package is not installed (pip install -e '.[dev]')")
    with tarfile.open(sdists[0]) as tf:
        names = {n.split("/", 1)[1] for n in tf.getnames() if "/" in n}
    for rel in ("pyproject.toml", "setup.py", "LICENSE", "README.md",
                *(f"fmu_src/{p.name}" for p in (ROOT / "fmu_src").glob("*.py")),
                *(f"scenarios/{n}.toml" for n in SCENARIO_NAMES)):
        assert rel in names, rel
    with zipfile.ZipFile(next(dist.glob("*.whl"))) as zf:
        wheel = set(zf.namelist())
    assert {f"pmlm_model/_scenarios/{n}.toml" for n in SCENARIO_NAMES} <= wheel
    twins = ROOT / "pmlm_model" / "core" / "c"
    assert {f"pmlm_model/core/c/{p.name}" for p in (*twins.glob("*.c"), *twins.glob("*.h"))} \
        <= wheel  # the C twins (pmlm export-controller writes from them)
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in wheel)


# -- the lookup, in-process ----------------------------------------------------------


def test_names_resolve_from_any_directory(tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["list"]) == 0
    assert [ln.split()[0] for ln in capsys.readouterr().out.splitlines()] == SCENARIO_NAMES
    assert main(["scenario", "show", "paper_sim_sine_constrained"]) == 0
    assert capsys.readouterr().out == (ROOT / "scenarios" / "paper_sim_sine_constrained.toml"
                                       ).read_text(encoding="utf-8")
    # ./scenarios/NAME.toml shadows the bundled one; a path wins over both
    (tmp_path / "scenarios").mkdir()
    text = (ROOT / "scenarios" / "quickstart.toml").read_text(encoding="utf-8")
    (tmp_path / "scenarios" / "quickstart.toml").write_text(
        text.replace('description = "', 'description = "LOCAL '), encoding="utf-8")
    (tmp_path / "mine.toml").write_text(text.replace("stop = 1.0", "stop = 0.01"))
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert "LOCAL" in out and "(scenarios/quickstart.toml)" in out
    from pmlm_model.cosim.scenario.scenario_file import load_scenario, resolve_scenario

    assert resolve_scenario("quickstart") == Path("scenarios/quickstart.toml")
    assert load_scenario(resolve_scenario("mine.toml")).experiment.stop == 0.01
    assert resolve_scenario("paper_sim_step_constrained").read_text() == (
        ROOT / "scenarios" / "paper_sim_step_constrained.toml").read_text()


def test_list_dir_must_exist(capsys) -> None:
    assert main(["list", "--dir", "/nonexistent"]) == 2
    assert "/nonexistent" in capsys.readouterr().err


def test_cache_root_follows_xdg_and_override(monkeypatch, tmp_path) -> None:
    from pmlm_model.fmus import cache as fmu_cache

    monkeypatch.delenv("PMLM_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    if sys.platform.startswith("linux"):
        assert fmu_cache.cache_root() == tmp_path / "xdg" / "pmlm-model"
    monkeypatch.setenv("PMLM_CACHE_DIR", str(tmp_path / "mine"))
    assert build.default_dest() == tmp_path / "mine" / "fmus" / build.source_stamp()[:16]
