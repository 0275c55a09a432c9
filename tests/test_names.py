"""Names that become paths stay inside the folder the user chose.

A scenario name is one component of the paths pmlm writes (``results/<name>/``,
``<name>.ssp``, ``<name>_closed_loop.fmu``, a campaign's and a sweep's folders, the
cross-check model folder): a name that is a path (``../../ESC``, an absolute path) is
refused at load (exit 2, naming ``scenario.name``), and where a folder and a name are
joined (``file_name``) the result is one plain component whatever the name.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from pmlm_model.cli import main
from pmlm_model.cosim.errors import ScenarioError
from pmlm_model.cosim.output.output_folder import file_name
from pmlm_model.cosim.scenario.scenario_file import load_scenario
from pmlm_model.cosim.scenario.value_checks import MAX_FILE_NAME, plain_name

ROOT = Path(__file__).resolve().parents[1]
QUICK = ROOT / "scenarios" / "quickstart.toml"
CAMPAIGN = ROOT / "scenarios" / "paper_exp_sine_constrained.toml"


def _named(path: Path, template: Path, name: str) -> Path:
    """``template`` with ``[scenario] name = name`` (TOML literal string)."""
    text = template.read_text(encoding="utf-8")
    assert text.count("\n[scenario]\n") == 1 and "\nname =" not in text
    path.write_text(text.replace("\n[scenario]\n", f"\n[scenario]\nname = '{name}'\n"),
                    encoding="utf-8")
    return path


def _commands(sc: str, camp: str, good: str, good_camp: str) -> dict[str, list[str]]:
    """Every command that takes a scenario, with its default output paths (no --out)."""
    return {
        "run": ["run", sc, "--no-plots"],
        "check": ["check", sc],
        "reference": ["reference", sc],
        "compare": ["compare", sc],
        "guarantee": ["guarantee", sc],
        "export-ssp": ["export-ssp", sc],
        "interop": ["interop", sc, "--keep", "kept"],
        "container": ["container", sc],
        "crosscheck": ["crosscheck", "xc", "--scenario", sc],
        "campaign": ["campaign", camp, "--samples", "2", "--workers", "0"],
        "campaign --versus": ["campaign", good_camp, "--versus", camp, "--samples", "2",
                              "--workers", "0"],
        "sweep": ["sweep", sc, "--param", "controller.gamma=0.1,0.3", "--workers", "0"],
        "run --versus": ["run", good, "--versus", sc],
    }


def _tree(root: Path) -> set[str]:
    return {str(Path(d, n).relative_to(root)) for d, dirs, files in os.walk(root)
            for n in dirs + files}


@pytest.mark.parametrize("kind", ["dotdot", "absolute", "backslash"])
def test_no_command_writes_outside_the_chosen_folder(kind, tmp_path, monkeypatch,
                                                     capsys) -> None:
    sandbox = tmp_path / "sandbox"
    work = sandbox / "a" / "b" / "work"
    inputs = sandbox / "in"
    work.mkdir(parents=True)
    inputs.mkdir()
    name = {"dotdot": "../../ESC", "absolute": str(sandbox / "ABS"),
            "backslash": "..\\..\\ESC"}[kind]
    sc = str(_named(inputs / "evil.toml", QUICK, name))
    camp = str(_named(inputs / "evil_campaign.toml", CAMPAIGN, name))
    good = str(_named(inputs / "good.toml", QUICK, "good"))
    good_camp = str(_named(inputs / "good_campaign.toml", CAMPAIGN, "good_campaign"))
    monkeypatch.chdir(work)
    for label, argv in _commands(sc, camp, good, good_camp).items():
        before = _tree(sandbox)
        rc = main(argv)
        err = capsys.readouterr().err
        assert rc == 2, (label, err)
        assert err.count("\n") == 1 and "scenario.name: expected a plain file name" in err, (
            label, err)
        assert "Traceback" not in err
        assert _tree(sandbox) == before, (label, _tree(sandbox) ^ before)
    before = _tree(sandbox)  # the commands that only read a scenario: said, not written
    assert main(["list", "--dir", str(inputs)]) == 0
    assert "scenario.name: expected a plain file name" in capsys.readouterr().out
    assert main(["scenario", "show", sc]) == 0 and name in capsys.readouterr().out
    assert _tree(sandbox) == before


def test_export_ssp_as_a_user_types_it(tmp_path) -> None:
    """The reported case, as a subprocess: nothing is written, exit 2, one line."""
    (tmp_path / "in").mkdir()
    work = tmp_path / "a" / "b"
    work.mkdir(parents=True)
    sc = _named(tmp_path / "in" / "esc.toml", QUICK, "../../ESC")
    env = {**os.environ, "PMLM_CACHE_DIR": str(tmp_path / "cache")}
    proc = subprocess.run([sys.executable, "-m", "pmlm_model.cli", "export-ssp", str(sc)],
                          cwd=work, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.startswith(f"pmlm: error: {sc}: scenario.name: expected a plain "
                                  "file name") and proc.stderr.count("\n") == 1
    assert "'../../ESC'" in proc.stderr and "contains '/'" in proc.stderr
    assert not list(tmp_path.rglob("ESC*")) and not (tmp_path / "cache").exists()


@pytest.mark.parametrize("name, why", [
    ("../x", "contains '/'"), ("/etc/passwd", "contains '/'"), ("a\\b", "contains '\\\\'"),
    ("a..b", "contains '..'"), ("..", "contains '..'"), (".hidden", "starts with '.'"),
    ("nul\x00", "control character"), ("x" * (MAX_FILE_NAME + 1), "101 bytes long"),
    ("é" * 51, "102 bytes long"), (" ", "empty"), ("", "empty"),
])
def test_a_scenario_name_that_is_no_plain_file_name_is_refused(name, why) -> None:
    with pytest.raises(ScenarioError) as exc:
        plain_name("f.toml", "scenario.name", name)
    assert "scenario.name: expected a plain file name" in str(exc.value)
    assert why in str(exc.value)


@pytest.mark.parametrize("name", ["quickstart", "Δ résumé <&> \"q\"", "a.b", "x" * MAX_FILE_NAME,
                                  "C:x", "with space"])
def test_plain_names_load(name) -> None:
    assert plain_name("f.toml", "scenario.name", name) == name


def test_a_file_name_that_is_no_plain_name_needs_a_name_key(tmp_path) -> None:
    p = tmp_path / ".hidden.toml"
    p.write_text(QUICK.read_text(encoding="utf-8"), encoding="utf-8")
    with pytest.raises(ScenarioError, match=r"scenario\.name \(from the file name\)"):
        load_scenario(p)
    named = _named(tmp_path / ".named.toml", QUICK, "fine")
    assert load_scenario(named).name == "fine"


@given(st.text(max_size=300))
def test_file_name_is_one_component_inside_its_folder(name) -> None:
    """The join-time guard: whatever the name (one that bypassed the load checks too),
    FOLDER / file_name(name) is a child of FOLDER."""
    part = file_name(name)
    assert part and len(part) <= MAX_FILE_NAME and part.isascii()
    assert not part.startswith(".") and "/" not in part and "\\" not in part
    folder = Path("/base/dir")
    child = folder / part
    assert child.parent == folder and os.path.normpath(child) == str(child)


@pytest.mark.parametrize("name, part", [("CON", "_CON"), ("nul.txt", "_nul.txt"),
                                        ("com1", "_com1"), ("console", "console")])
def test_a_windows_device_name_is_no_device(name, part) -> None:
    assert file_name(name) == part


def test_existing_names_keep_their_paths() -> None:
    """The join-time guard leaves the names of the bundled scenarios as they are."""
    for f in (ROOT / "scenarios").glob("*.toml"):
        n = load_scenario(f).name
        assert file_name(n) == n


def test_a_report_case_stays_inside_work() -> None:
    from pmlm_model.verification.report import case_key

    assert case_key("paper_sim_step_constrained", "implicit") == \
        "paper_sim_step_constrained-implicit"
    assert Path("/w", case_key("../../x", "jacobi")).parent == Path("/w")


@pytest.mark.parametrize("name", ["../../ESC", "/abs/ESC", "..", "a/../../b", "C:\\x"])
def test_the_command_line_joins_a_name_inside_its_folder(name) -> None:
    """out_dir (run, check, reference, compare) with a name that bypassed the load
    checks: the folder is results/<one component> or --out/<one component>."""
    import argparse

    from pmlm_model.cli.common import out_dir

    assert out_dir(argparse.Namespace(out=None), name, 1, "-reference").parent == \
        Path("results")
    assert out_dir(argparse.Namespace(out="/chosen"), name, 2).parent == Path("/chosen")


def test_a_long_device_like_name_stays_short() -> None:
    part = file_name("CON." + "x" * 200)
    assert part.startswith("_CON.") and len(part) == MAX_FILE_NAME
