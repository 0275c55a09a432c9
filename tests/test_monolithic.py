"""The monolithic continuous-time reference on the paper's simulation cases."""

from pathlib import Path

import numpy as np
import pytest

from pmlm_model.analysis.monolithic import ClosedLoop, simulate
from pmlm_model.core import ControllerParams, MassError, PlantParams, Trajectory, TrajectoryKind
from pmlm_model.cosim.run.reference_run import closed_loop
from pmlm_model.cosim.scenario.scenario_file import load_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"


def sim_case(name: str) -> tuple[ClosedLoop, float]:
    """(loop, stop time) of a paper scenario file."""
    sc = load_scenario(SCENARIOS / f"{name}.toml")
    return closed_loop(sc), sc.experiment.stop

Y_MIN, Y_MAX = -0.101, 0.101


@pytest.fixture(scope="module")
def runs():
    names = ["paper_sim_step_constrained", "paper_sim_sine_constrained",
             "paper_sim_step_unconstrained", "paper_sim_sine_unconstrained"]
    return {n: simulate(*sim_case(n)) for n in names}


@pytest.mark.parametrize("name", ["paper_sim_step_constrained", "paper_sim_sine_constrained"])
def test_constrained_stays_strictly_inside_and_error_decays(runs, name):
    r = runs[name]
    y = r["y"]
    assert np.all(y > Y_MIN) and np.all(y < Y_MAX)
    assert r.metrics.time_outside_bounds == 0.0
    e = np.abs(r["e"])
    n = e.size
    early, late = e[: n // 10].max(), e[-n // 4:].max()
    assert late < 0.01 * early
    assert np.all(np.isfinite(r["v"]))


def test_constrained_sine_tracks_to_within_a_fraction_of_a_millimetre(runs):
    r = runs["paper_sim_sine_constrained"]
    after = r.t > 5.0
    assert np.max(np.abs(r["e"][after])) < 2e-4


@pytest.mark.parametrize("name", ["paper_sim_step_unconstrained", "paper_sim_sine_unconstrained"])
def test_baseline_runs_the_same_cases(runs, name):
    r = runs[name]
    assert np.all(np.isfinite(r["y"])) and r.metrics.maxe > 0
    assert np.abs(r["e"][-10:]).max() < np.abs(r["e"][:10]).max()


def test_results_are_deterministic(runs):
    again = simulate(*sim_case("paper_sim_step_constrained"))
    first = runs["paper_sim_step_constrained"]
    assert np.array_equal(again["y"], first["y"]) and np.array_equal(again["v"], first["v"])


def test_metrics_are_eq_46_47(runs):
    r = runs["paper_sim_sine_unconstrained"]
    e = r["y"] - r["y_ref"]
    assert r.metrics.maxe == pytest.approx(np.max(np.abs(e)))
    assert r.metrics.rmse == pytest.approx(np.sqrt(np.mean(e**2)))
    assert r.metrics.y_max == pytest.approx(r["y"].max())


def test_tolerance_refinement_converges():
    loop = ClosedLoop(trajectory=Trajectory(TrajectoryKind.SMOOTH_STEP, 0.09, rise_time=0.2))
    a = simulate(loop, 0.5, rtol=1e-6, atol=1e-8)
    b = simulate(loop, 0.5, rtol=1e-10, atol=1e-12)
    assert np.max(np.abs(a["y"] - b["y"])) < 1e-6


def test_stiff_methods_agree():
    loop, _ = sim_case("paper_sim_step_constrained")
    a = simulate(loop, 0.3, method="Radau")
    b = simulate(loop, 0.3, method="BDF", rtol=1e-9, atol=1e-11)
    assert np.max(np.abs(a["y"] - b["y"])) < 1e-6


@pytest.mark.parametrize("method", ["Radau", "BDF", "LSODA"])
def test_mass_that_turns_non_positive_stops_the_reference_with_a_clear_error(method):
    # m(t) = m + 5 sin(10 t) reaches zero near 0.34 s, where every stiff solver stalls
    # (or not) depending on the last bits of its arithmetic: the reference checks the
    # mass over each segment before solving it, so the outcome is the model's
    p = PlantParams(dm_amp=5.0, dm_freq=10.0)
    loop = ClosedLoop(plant=p, controller=ControllerParams(constrained=False))
    with pytest.raises(MassError, match="not positive") as exc:
        simulate(loop, 1.0, method=method)
    assert exc.value.t == pytest.approx(1.5 * np.pi / 10.0)  # the sine's first trough
    assert exc.value.m_t == pytest.approx(p.m - 5.0)


def test_mass_check_refuses_only_the_runs_that_reach_a_non_positive_mass():
    p = PlantParams(dm_amp=5.0, dm_freq=10.0)  # m(t) > 0 until 0.34 s
    traj = Trajectory(TrajectoryKind.SMOOTH_STEP, 0.01, rise_time=0.2)
    loop = ClosedLoop(plant=p, trajectory=traj, controller=ControllerParams(constrained=False))
    assert simulate(loop, 0.3).t[-1] == 0.3
    with pytest.raises(MassError) as exc:  # on the segment after the breakpoint at 0.2 s
        simulate(loop, 0.5)
    assert 0.2 < exc.value.t < 0.5


def test_bad_run_arguments():
    with pytest.raises(ValueError, match="t_stop"):
        simulate(ClosedLoop(), 0.0)
    with pytest.raises(ValueError, match="dt_out"):
        simulate(ClosedLoop(), 1.0, dt_out=0.0)
