"""Progress bars: tqdm on an interactive terminal, nothing in CI, in a pipe or with --quiet."""

from __future__ import annotations

import io
import sys

import pytest

from pmlm_model.cli import main
from pmlm_model.cosim.engine.progress import Ticks, shown


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def _terminal(monkeypatch) -> _Terminal:
    """stderr is an interactive terminal (the text it receives is kept), CI unset. In the
    test itself: pytest's capture puts its own stderr back between setup and call."""
    term = _Terminal()
    monkeypatch.setattr(sys, "stderr", term)
    monkeypatch.delenv("CI", raising=False)
    return term


def test_shown_only_on_a_terminal_outside_ci(monkeypatch):
    _terminal(monkeypatch)
    assert shown() and not shown(quiet=True)
    monkeypatch.setenv("CI", "1")
    assert not shown()
    monkeypatch.delenv("CI")
    monkeypatch.setattr(sys, "stderr", io.StringIO())  # a pipe
    assert not shown()


def test_ticks_draw_a_bar_or_nothing(monkeypatch):
    terminal = _terminal(monkeypatch)
    with Ticks(3, "work", "case") as tick:
        for k in range(3):
            tick(f"case {k}")
    assert "work:" in terminal.getvalue() and "/3 " in terminal.getvalue()  # drawn at once
    monkeypatch.setenv("CI", "true")
    before = terminal.getvalue()
    with Ticks(3, "quiet work", "case") as tick:
        tick("a")
    assert terminal.getvalue() == before


@pytest.fixture
def fast_study(monkeypatch):
    """The stability study's cases answered at once (the plumbing is under test here)."""
    from pmlm_model.analysis import stability

    def limit(gap, controller=None):
        return stability.StepLimit(gap, 1e-4, 2e-4, 1)

    monkeypatch.setattr(stability, "largest_stable_step", limit)
    monkeypatch.setattr(stability, "closest_approach", lambda h, c, gaps: None)
    return stability.study_cases(stability.GAPS)


def test_stability_command_shows_its_progress_on_a_terminal(fast_study, monkeypatch, capsys):
    terminal = _terminal(monkeypatch)
    assert main(["stability"]) == 0
    err = terminal.getvalue()
    assert "stability:" in err and f"/{fast_study} " in err, err
    assert "| peak gap to y_max (mm)" in capsys.readouterr().out


def test_the_study_ticks_once_per_case(fast_study):
    from pmlm_model.analysis import stability

    labels: list[str] = []
    stability.study_markdown(stability.GAPS, labels.append)
    assert len(labels) == fast_study == 11
    assert labels[0] == "gap 20 mm" and labels[-1] == "10 kHz, v_max 48"


def test_the_reference_shows_its_simulated_time_and_the_same_numbers(monkeypatch):
    """A bar over simulated time on a terminal; the solution is that of a run without."""
    import numpy as np

    from pmlm_model.cosim.run.reference_run import run_reference
    from pmlm_model.cosim.scenario.scenario_file import load_scenario, resolve_scenario

    sc = load_scenario(resolve_scenario("quickstart")).with_overrides(stop=0.3)
    plain = run_reference(sc, progress=True)  # not a terminal: no bar, nothing fed
    terminal = _terminal(monkeypatch)
    shown_run = run_reference(sc, progress=True)
    assert "quickstart reference:" in terminal.getvalue() and "/0.3 s" in terminal.getvalue()
    assert plain.steps == shown_run.steps
    assert all(np.array_equal(plain.columns[k], shown_run.columns[k]) for k in plain.columns)


@pytest.mark.parametrize("how", ["ci", "quiet", "pipe"])
def test_stability_command_is_silent_otherwise(fast_study, monkeypatch, capsys, how):
    terminal = _terminal(monkeypatch)
    if how == "ci":
        monkeypatch.setenv("CI", "1")
    elif how == "pipe":
        monkeypatch.setattr(sys, "stderr", io.StringIO())
    assert main(["stability", *(["--quiet"] if how == "quiet" else [])]) == 0
    assert terminal.getvalue() == "" and sys.stderr.getvalue() == ""
