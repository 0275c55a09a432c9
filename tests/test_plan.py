"""The coupling plan compiled from a scenario: ports, links, what a step reads, the
output grid; the [checks] signals; the algorithm checks of the registry."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from pmlm_model.cosim.algorithms.registry import ALGORITHM_NAMES, ALGORITHMS, check_experiment
from pmlm_model.cosim.engine.plan import compile_plan, output_grid
from pmlm_model.cosim.engine.system import System
from pmlm_model.cosim.errors import ScenarioError
from pmlm_model.cosim.run.master import run_scenario
from pmlm_model.cosim.scenario.scenario_file import (
    DEFAULT_ALGORITHM,
    DEFAULT_OUTPUT_INTERVAL,
    load_scenario,
    parse_scenario,
)

ROOT = Path(__file__).resolve().parents[1]
QUICK = ROOT / "scenarios" / "quickstart.toml"


def _doc(checks: dict | None = None, fmus: tuple[str, ...] = ("plant", "controller",
                                                              "trajectory")) -> dict:
    types = {"plant": "PMLMPlant", "controller": "RobustBoundedController",
             "trajectory": "Trajectory"}
    data: dict = {"experiment": {"stop": 0.1, "step": 1e-4},
                  "fmus": {n: {"type": types[n]} for n in fmus}}
    if checks is not None:
        data["checks"] = checks
    return data


def test_registry_is_the_one_list_of_algorithms() -> None:
    assert ALGORITHM_NAMES == tuple(ALGORITHMS) and DEFAULT_ALGORITHM in ALGORITHMS
    assert [a.name for a in ALGORITHMS.values() if a.variable_step] == ["adaptive", "implicit",
                                                                        "implicit2",
                                                                        "model-exchange"]


def test_the_plan_links_inputs_to_their_source_buffers(fmus) -> None:
    sc = load_scenario(QUICK)
    system = System(sc, fmus)
    try:
        system.initialize(sc.experiment.start, sc.experiment.stop)
        plan = compile_plan(sc, system, variable_step=False, uses_h_stable=False)
        ports = {p.name: p for p in plan.ports}
        assert [p.name for p in plan.order] == ["plant", "trajectory", "controller"]
        for c in sc.connections:
            dst, src = ports[c.dst], ports[c.src]
            j = [c2 for c2 in sc.connections if c2.dst == c.dst].index(c)
            assert dst.links[j][1] is src.out_buf
            assert dst.links[j][2] == src.out_index[c.src_var] < src.n_step
        # a step reads the connected outputs and the bound signal, not the others
        assert plan.bound == (ports["plant"].out_buf, ports["plant"].out_index["y"])
        read = {(p.name, o) for p in plan.ports for o, i in p.out_index.items() if i < p.n_step}
        assert read == {(c.src, c.src_var) for c in sc.connections} | {("plant", "y")}
        assert ("controller", "h_stable") not in read
        assert plan.h_stable == []  # only an algorithm that uses them reads them
        assert len(plan.units()) == sum(p.n_out for p in plan.ports)
    finally:
        system.close()


@pytest.mark.parametrize("algorithm,interval", [("gauss-seidel", 2e-3), ("adaptive", 1e-3)])
def test_output_interval_is_the_grid_the_run_records_on(fmus, algorithm, interval) -> None:
    """A step of 2 ms: a fixed step records every step; an adaptive run on the 1 ms grid."""
    sc = load_scenario(QUICK).with_overrides(step=2e-3, stop=0.02, algorithm=algorithm)
    sc = replace(sc, experiment=replace(sc.experiment, output_interval=None))
    r = run_scenario(sc, fmus, progress=False)
    assert r.error is None, r.error
    assert r.extra["output_interval"] == interval
    np.testing.assert_allclose(np.diff(r.time), interval, rtol=1e-9)
    assert output_grid(sc.experiment, ALGORITHMS[algorithm].variable_step).interval == interval


def test_default_output_interval_is_one_constant() -> None:
    ex = parse_scenario(_doc(), "t", "t").experiment
    assert ex.sample_interval(True) == DEFAULT_OUTPUT_INTERVAL
    assert ex.decimation * ex.step == pytest.approx(DEFAULT_OUTPUT_INTERVAL)


def test_checks_trajectory_key_and_its_old_name() -> None:
    new = parse_scenario(_doc({"trajectory": "trajectory.y_ref_dot"}), "t", "t").checks
    old = parse_scenario(_doc({"reference": "trajectory.y_ref_dot"}), "t", "t").checks
    assert new == old and new.trajectory == "trajectory.y_ref_dot"
    with pytest.raises(ScenarioError, match="checks.reference"):
        parse_scenario(_doc({"reference": "trajectory.y_ref", "trajectory": "trajectory.y_ref"}),
                       "t", "t")


def test_no_instance_of_a_type_means_no_signal() -> None:
    """Without a plant there is no checked signal (""), not a name like "None.y"."""
    ch = parse_scenario(_doc(fmus=("controller", "trajectory")), "t", "t").checks
    assert (ch.signal, ch.trajectory, ch.voltage) == ("", "trajectory.y_ref", "controller.v")
    with pytest.raises(ScenarioError, match="a signal and a trajectory"):
        parse_scenario(_doc({"maxe": 1.0}, fmus=("controller", "trajectory")), "t", "t")


def test_algorithm_checks_are_the_registry_s() -> None:
    sc = parse_scenario(_doc(), "file.toml", "t")
    assert check_experiment(sc.experiment, "file.toml").name == DEFAULT_ALGORITHM
    bad = sc.with_overrides(algorithm="newton")
    with pytest.raises(ScenarioError, match="experiment.algorithm.*gauss-seidel"):
        check_experiment(bad.experiment, "file.toml")
    tiny = sc.with_overrides(step=1e-12)  # 1e11 fixed steps: refused; a first step: fine
    with pytest.raises(ScenarioError, match="--max-steps"):
        check_experiment(tiny.experiment, "file.toml")
    check_experiment(tiny.with_overrides(algorithm="implicit").experiment, "file.toml")
    with pytest.raises(ScenarioError, match="experiment.algorithm"):
        run_scenario(bad, {})
