"""Stiffness near the bound (docs/design.md): variable steps with rollback, implicit coupling.

Shortened versions of the paper's constrained simulation scenarios; the full runs
are in docs/reproduction.md (``pmlm report``).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from pmlm_model.cli import main
from pmlm_model.cosim.engine.coupling import free, gauss_seidel_step, restore, save, settle
from pmlm_model.cosim.engine.plan import Plan, compile_plan
from pmlm_model.cosim.engine.system import System
from pmlm_model.cosim.scenario.scenario_file import load_scenario

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
FIRST_PEAK = ROOT / "tests" / "data" / "sine_first_peak.toml"


@pytest.fixture(scope="module")
def fmu_dir(fmus) -> str:
    return str(Path(next(iter(fmus.values()))).parent)


def _check(tmp_path: Path, fmu_dir: str, scenario: Path, *extra: str) -> tuple[int, dict]:
    out = tmp_path / scenario.stem
    rc = main(["check", str(scenario), "--out", str(out), "--fmu-dir", fmu_dir, "--quiet",
               *extra])
    return rc, json.loads((out / "summary.json").read_text())


def _assert_inside_and_close(s: dict) -> None:
    assert s["passed"] and s["error"] is None, s["checks"]
    m = s["metrics"]
    assert -0.101 < m["y_min"] and m["y_max"] < 0.101
    assert s["reference_max_abs_dy"] <= 1e-4
    assert s["accepted_steps"] == s["steps"] > 0 and s["rejected_steps"] >= 0


@pytest.mark.parametrize("algorithm", ["implicit", "adaptive"])
def test_step_scenario_start_transient(tmp_path, fmu_dir, algorithm) -> None:
    """The step to 0.1 m: e(0) = -64 in x, |v| ~ 1e4 V; needs sub-microsecond steps with
    the explicit coupling, which the error control finds by itself (with rejections)."""
    rc, s = _check(tmp_path, fmu_dir, SCENARIOS / "paper_sim_step_constrained.toml",
                   "--algorithm", algorithm, "--stop", "0.002")
    assert rc == 0
    _assert_inside_and_close(s)
    assert s["smallest_step"] < 1e-6 and s["rejected_steps"] > 0


def test_step_scenario_settles_inside_with_the_implicit_default(tmp_path, fmu_dir) -> None:
    rc, s = _check(tmp_path, fmu_dir, SCENARIOS / "paper_sim_step_constrained.toml",
                   "--stop", "0.3")
    assert rc == 0 and s["experiment"]["algorithm"] == "implicit"
    _assert_inside_and_close(s)
    assert s["metrics"]["y_max"] > 0.0975  # within 3.5 mm of the bound by 0.3 s
    assert s["largest_step"] >= 5e-4  # far above h_stable (~7 us at 0.1 m)


def test_sine_first_peak_implicit(tmp_path, fmu_dir) -> None:
    rc, s = _check(tmp_path, fmu_dir, FIRST_PEAK)
    assert rc == 0
    _assert_inside_and_close(s)
    assert s["metrics"]["y_max"] > 0.0999 and s["reference_max_abs_dy"] < 1e-6


def test_sine_approach_adaptive_respects_h_stable(tmp_path, fmu_dir) -> None:
    rc, s = _check(tmp_path, fmu_dir, FIRST_PEAK, "--algorithm", "adaptive", "--stop", "5.7")
    assert rc == 0
    _assert_inside_and_close(s)
    # near y = 0.099 m, h_stable ~ 30 us bounds the explicit steps
    assert s["largest_step"] < 1e-4


def test_fixed_step_sine_diverges_and_names_the_h_stable_warning(tmp_path, fmu_dir) -> None:
    rc, s = _check(tmp_path, fmu_dir, SCENARIOS / "paper_sim_sine_constrained.toml",
                   "--algorithm", "gauss-seidel", "--step", "1e-3", "--stop", "7")
    assert rc == 1 and not s["passed"]
    assert s["error"] is not None and 4.0 < s["error"]["time"] < 7.0
    assert "outside the open interval" in s["error"]["message"]
    warned = [w for w in s["warnings"] if "h_stable" in w["last_message"]]
    assert len(warned) == 1 and warned[0]["instance"] == "controller"
    # the fixed zero-order-hold step is the case the warning is for: not expected
    assert warned[0]["count"] >= 1 and not warned[0]["expected"]
    assert warned[0]["worst_step_over_h_stable"] > 1.0


def test_rollback_is_exact(fmus) -> None:
    """Step h, roll back, step h/2 == a fresh run stepping h/2 directly, bit for bit."""
    sc = load_scenario(FIRST_PEAK)
    systems = []

    def fresh() -> Plan:
        system = System(sc, fmus)
        systems.append(system)
        system.initialize(sc.experiment.start, sc.experiment.stop)
        plan = compile_plan(sc, system, variable_step=True, uses_h_stable=False)
        settle(plan, sc.experiment.start)
        return plan

    def outputs(plan: Plan) -> list[list[float]]:
        return [p.out_buf[:] for p in plan.order]

    t0, h = sc.experiment.start, 2e-3
    try:
        a = fresh()
        saved = save(a.order, t0)
        gauss_seidel_step(a.order, t0, h, True)
        moved = outputs(a)
        restore(a.order, saved, t0)
        free(a.order, saved)
        gauss_seidel_step(a.order, t0, h / 2, True)
        gauss_seidel_step(a.order, t0 + h / 2, h / 2, True)
        b = fresh()
        gauss_seidel_step(b.order, t0, h / 2, True)
        gauss_seidel_step(b.order, t0 + h / 2, h / 2, True)
        assert outputs(a) == outputs(b)
        assert outputs(a) != moved
    finally:
        for system in systems:
            system.close()


def test_implicit_iteration_ends_once_the_states_are_settled(fmus, monkeypatch) -> None:
    """The secant iteration ends when what is left of it moves y, y_dot by at most a tenth
    of the tolerance (ImplicitStep.KAPPA), not only at the residual test: far fewer
    evaluations for the same steps and the same distance to the monolithic reference."""
    from pmlm_model.cosim.algorithms.implicit import ImplicitStep
    from pmlm_model.cosim.run.master import run_scenario
    from pmlm_model.cosim.run.reference_run import attach_reference_dy, run_reference

    sc = load_scenario(SCENARIOS / "paper_sim_step_constrained.toml").with_overrides(stop=0.3)
    ref = run_reference(sc)
    runs = {}
    default = ImplicitStep.KAPPA
    for kappa in (default, 0.0):  # 0: the residual test alone
        monkeypatch.setattr(ImplicitStep, "KAPPA", kappa)
        r = attach_reference_dy(run_scenario(sc, fmus, progress=False), ref)
        assert r.error is None and r.passed
        runs[kappa] = r
    early, full = runs[default], runs[0.0]
    assert early.extra["coupling_iterations"] < 0.8 * full.extra["coupling_iterations"]
    assert abs(early.steps - full.steps) <= 0.05 * full.steps
    assert early.extra["reference_max_abs_dy"] < 1e-4
    assert early.extra["reference_max_abs_dy"] < 1.1 * full.extra["reference_max_abs_dy"]
