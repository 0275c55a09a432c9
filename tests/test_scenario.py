"""Scenario files: the shipped ones load; every kind of bad input exits 2 with a message."""

from __future__ import annotations

from pathlib import Path

import pytest

from pmlm_model.cli import main
from pmlm_model.cosim.run.reference_run import closed_loop
from pmlm_model.cosim.scenario.scenario_file import ScenarioError, load_scenario

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
PAPER = [f"paper_{k}_{r}_{c}" for k in ("sim", "exp") for r in ("step", "sine")
         for c in ("unconstrained", "constrained")]

GOOD = """
[scenario]
description = "ok"
[experiment]
stop = 0.1
step = 1e-4
[fmus.plant]
type = "PMLMPlant"
[fmus.controller]
type = "RobustBoundedController"
parameters = { Kp = 120.0 }
[fmus.trajectory]
type = "Trajectory"
[checks]
y_bounds = [-0.101, 0.101]
"""


def test_paper_scenarios_load_and_map_to_the_reference() -> None:
    names = {p.stem for p in SCENARIOS.glob("*.toml")}
    assert set(PAPER) | {"quickstart"} <= names
    for name in PAPER:
        sc = load_scenario(SCENARIOS / f"{name}.toml")
        assert sc.checks.y_bounds == (-0.101, 0.101)
        assert sc.paper_says
        loop = closed_loop(sc)
        assert loop.controller.constrained == name.endswith("_constrained")
        assert loop.controller.Kp == (100.0 if "_sim_" in name else 120.0)
        if "exp_sine" in name:
            n = 3 if name.endswith("_constrained") else 4
            assert loop.disturbance.start_times == (7.0, 9.0, 11.0, 13.0)[:n]
            assert loop.disturbance.amplitude > 0


def test_default_connections_are_the_standard_loop() -> None:
    sc = load_scenario(SCENARIOS / "paper_exp_sine_unconstrained.toml")
    got = {str(c) for c in sc.connections}
    assert got == {
        "trajectory.y_ref -> controller.y_ref", "trajectory.y_ref_dot -> controller.y_ref_dot",
        "trajectory.y_ref_ddot -> controller.y_ref_ddot", "plant.y -> controller.y",
        "plant.y_dot -> controller.y_dot", "controller.v -> plant.v",
        "disturbance.F_ext -> plant.F_ext",
    }


def test_overrides() -> None:
    sc = load_scenario(SCENARIOS / "quickstart.toml").with_overrides(
        ["controller.Kp=150", "controller.constrained=false", "trajectory.kind=1"],
        step=2e-4, stop=0.5, algorithm="jacobi")
    assert sc.fmus["controller"].parameters["Kp"] == 150.0
    assert sc.fmus["controller"].parameters["constrained"] is False
    assert sc.experiment.step == 2e-4 and sc.experiment.stop == 0.5
    assert sc.experiment.algorithm == "jacobi"


BAD = [
    # (replace this, with that, words the message must contain)
    ('description = "ok"', 'description = "ok"\ncolour = "red"',
     ["scenario.colour", "unknown key"]),
    ("[experiment]", "[experiment]\ntolerence = 1e-6", ["experiment.tolerence", "unknown key"]),
    ("stop = 0.1", 'stop = "soon"', ["experiment.stop", "a finite number", "soon"]),
    ("stop = 0.1", "stop = 0.0", ["experiment.stop", "> start"]),
    ("step = 1e-4", "step = 0.0", ["experiment.step", "> 0"]),
    ("step = 1e-4", 'step = 1e-4\nmodel_exchange_fmi = "2"',
     ["experiment.model_exchange_fmi", '"2.0" or "3.0"']),
    ("step = 1e-4", "step = -1e-3", ["experiment.step", "> 0"]),
    ('type = "Trajectory"', 'type = "Trajectroy"', ["fmus.trajectory.type", "FMU type",
                                                   "Trajectroy"]),
    ("Kp = 120.0", "Kp = true", ["fmus.controller.parameters.Kp", "a finite number"]),
    ("Kp = 120.0", "Kpp = 1.0", ["fmus.controller.parameters.Kpp", "parameter of "
                                 "RobustBoundedController"]),
    ('type = "Trajectory"', 'type = "Trajectory"\nparameters = { kind = 1.5 }',
     ["fmus.trajectory.parameters.kind", '"step" (0), "sine" (1), "smooth_step" (2)']),
    ("[checks]", '[[connections]]\nfrom = "plant.y"\nto = "controller.yy"\n[checks]',
     ["connections[0].to", "an input of RobustBoundedController", "yy"]),
    ("[checks]", '[[connections]]\nfrom = "plant.position"\nto = "controller.y"\n[checks]',
     ["connections[0].from", "an output of PMLMPlant", "position"]),
    ("[checks]", '[[connections]]\nfrom = "motor.y"\nto = "controller.y"\n[checks]',
     ["connections[0].from", "INSTANCE.VARIABLE", "motor.y"]),
    ("y_bounds = [-0.101, 0.101]", "y_bounds = [0.101, -0.101]", ["checks.y_bounds",
                                                                  "y_min < y_max"]),
    ("y_bounds = [-0.101, 0.101]", "maxe = -1.0", ["checks.maxe", "> 0"]),
    ("stop = 0.1", "stop = [", ["valid TOML"]),
]


@pytest.mark.parametrize("old,new,words", BAD, ids=[b[2][0] for b in BAD])
def test_bad_scenario_exits_2_with_message(tmp_path, capsys, old, new, words) -> None:
    assert old in GOOD
    path = tmp_path / "bad.toml"
    path.write_text(GOOD.replace(old, new, 1))
    with pytest.raises(ScenarioError):
        load_scenario(path)
    assert main(["run", str(path), "--quiet", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert str(path) in err
    for w in words:
        assert w in err, (w, err)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("args,words", [
    (["--set", "controller.Kq=1"], ["--set controller.Kq", "parameter of"]),
    (["--set", "motor.Kp=1"], ["--set motor.Kp", "FMU instance"]),
    (["--set", "controller.Kp"], ["INSTANCE.PARAMETER=VALUE"]),
    (["--set", "controller.constrained=1"], ["boolean"]),
    (["--step", "0"], ["--step", "> 0"]),
    (["--stop", "-1"], ["--stop", "> start"]),
    (["--algorithm", "newton"], ["--algorithm", "gauss-seidel"]),
])
def test_bad_command_line_exits_2(tmp_path, capsys, args, words) -> None:
    path = tmp_path / "good.toml"
    path.write_text(GOOD)
    assert main(["check", str(path), "--quiet", *args]) == 2
    err = capsys.readouterr().err
    for w in words:
        assert w in err, (w, err)


def test_missing_file_exits_2(capsys) -> None:
    assert main(["run", "no_such_scenario.toml"]) == 2
    assert "no_such_scenario.toml" in capsys.readouterr().err


def test_list_shows_every_scenario(capsys) -> None:
    assert main(["list", "--dir", str(SCENARIOS)]) == 0
    out = capsys.readouterr().out
    for name in [*PAPER, "quickstart"]:
        assert name in out
