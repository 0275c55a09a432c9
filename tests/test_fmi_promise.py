"""noSetFMUStatePriorToCurrentPoint (FMI 2.0, section 4.2.2): the master promises it
only where no restore can follow.

pythonfmu ignores the flag, so the real FMUs are run through a binding that keeps
the other side of the contract, as an FMU that frees its history on the promise
would: each instance remembers the latest communication point a doStep promised
(flag fmi2True) and refuses, with fmi2Error, an fmi2SetFMUstate to a state saved
before it.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from pmlm_model.cosim.engine.coupling import gauss_seidel_step, restore, save, settle
from pmlm_model.cosim.engine.plan import compile_plan
from pmlm_model.cosim.engine.system import System
from pmlm_model.cosim.errors import FMUCallError
from pmlm_model.cosim.fmi.cs_instance import CSInstance
from pmlm_model.cosim.run.master import run_scenario
from pmlm_model.cosim.scenario.scenario_file import load_scenario

ROOT = Path(__file__).resolve().parents[1]
STEP = ROOT / "scenarios" / "paper_sim_step_constrained.toml"


class Contract:
    """What the promise-keeping instances saw: promises made, restores done and refused."""

    def __init__(self) -> None:
        self.promises = 0
        self.restores = 0
        self.refused: list[str] = []


@pytest.fixture()
def contract(monkeypatch) -> Contract:
    seen = Contract()
    instantiate, get_state = CSInstance.instantiate, CSInstance.get_state
    set_state = CSInstance.set_state

    def keeping_instantiate(self: CSInstance) -> None:
        instantiate(self)
        self.promised = -float("inf")
        self.saved_at = {}
        raw = self.do_step

        def do_step(t: float, h: float, no_prior: int) -> int:
            if no_prior:
                seen.promises += 1
                self.promised = max(self.promised, t)
            return raw(t, h, no_prior)

        self.do_step = do_step

    def keeping_get_state(self: CSInstance, t: float):
        state = get_state(self, t)
        self.saved_at[id(state)] = t
        return state

    def keeping_set_state(self: CSInstance, state, t: float) -> None:
        saved = self.saved_at[id(state)]
        if saved < self.promised:
            seen.refused.append(f"{self.name}: state of t = {saved} after a promise at "
                                f"t = {self.promised}")
            self.raise_on_error("fmi2SetFMUstate", 3, t)  # fmi2Error
        seen.restores += 1
        set_state(self, state, t)

    monkeypatch.setattr(CSInstance, "instantiate", keeping_instantiate)
    monkeypatch.setattr(CSInstance, "get_state", keeping_get_state)
    monkeypatch.setattr(CSInstance, "set_state", keeping_set_state)
    return seen


def test_the_double_refuses_a_restore_behind_a_promise(fmus, contract) -> None:
    """A step that promises (may_roll_back False), then a restore to its start state:
    refused, as the FMU would (else the test below could not fail)."""
    sc = load_scenario(STEP)
    system = System(sc, fmus)
    try:
        system.initialize(0.0, 1.0)
        plan = compile_plan(sc, system, variable_step=True, uses_h_stable=False)
        settle(plan, 0.0)
        saved = save(plan.order, 0.0)
        gauss_seidel_step(plan.order, 0.0, 1e-6, True)
        restore(plan.order, saved, 0.0)  # no promise made: allowed
        gauss_seidel_step(plan.order, 0.0, 1e-6, False)
        gauss_seidel_step(plan.order, 1e-6, 1e-6, False)
        with pytest.raises(FMUCallError, match="fmi2SetFMUstate returned error"):
            restore(plan.order, saved, 0.0)
    finally:
        system.close()
    assert contract.refused and contract.promises == 2 * len(plan.order)


@pytest.mark.parametrize("algorithm", ["adaptive", "implicit"])
def test_variable_steps_never_restore_behind_a_promise(fmus, contract, algorithm) -> None:
    """The start transient of the step scenario: rejected trial steps, rolled back."""
    sc = load_scenario(STEP).with_overrides(stop=0.002, algorithm=algorithm)
    r = run_scenario(sc, fmus, progress=False)
    assert r.error is None, r.error
    assert r.extra["rejected_steps"] > 0 and contract.restores > 0
    assert contract.refused == []


def test_fixed_steps_promise(fmus, contract) -> None:
    """No restore follows a fixed step: every doStep promises."""
    sc = load_scenario(ROOT / "scenarios" / "quickstart.toml").with_overrides(
        stop=1e-3, step=1e-4, algorithm="gauss-seidel")
    r = run_scenario(sc, fmus, progress=False)
    assert r.error is None, r.error
    assert r.steps == 10 and contract.promises == r.steps * len(sc.fmus)
    assert contract.restores == 0
