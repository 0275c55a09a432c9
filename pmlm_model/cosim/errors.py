"""The errors of the co-simulation layer: bad scenarios and options, failed FMI calls,
and the record of why a run stopped (RunFailure)."""

from __future__ import annotations

import difflib
from collections.abc import Iterable
from dataclasses import dataclass


def did_you_mean(got: object, choices: Iterable[str]) -> str:
    """The closest of ``choices`` to a misspelled ``got`` (difflib), or ""."""
    if not isinstance(got, str):
        return ""
    close = difflib.get_close_matches(got, list(choices), n=1, cutoff=0.6)
    if not close:
        low = {c.lower(): c for c in choices}
        close = difflib.get_close_matches(got.lower(), list(low), n=1, cutoff=0.6)
        close = [low[c] for c in close]
    return close[0] if close and close[0] != got else ""


class ScenarioError(ValueError):
    """A scenario file or override is invalid; the message names file, key, expectation
    and, for a misspelled name among ``choices``, the closest one ("did you mean")."""

    def __init__(self, source: str, key: str, expected: str, got: object = None,
                 choices: Iterable[str] = ()) -> None:
        self.source, self.key, self.expected = source, key, expected
        msg = f"{source}: {key}: expected {expected}"
        if got is not None:
            msg += f", got {got!r}"
        self.suggestion = did_you_mean(got, choices)
        if self.suggestion:
            msg += f"; did you mean {self.suggestion!r}?"
        super().__init__(msg)


class OptionError(ScenarioError):
    """A command-line option or argument is invalid: the message names it and what was
    expected ("command line: --workers: expected an integer >= 0, got -1"). A
    ScenarioError, so that every caller that reports bad input reports it (exit 2)."""

    def __init__(self, option: str, expected: str, got: object = None,
                 choices: Iterable[str] = ()) -> None:
        super().__init__("command line", option, expected, got, choices)


class FmuFileError(ScenarioError):
    """An FMU file that cannot be loaded: the message names the file and what is wrong."""

    def __init__(self, path: object, problem: str) -> None:
        super().__init__(str(path), "FMU", f"a loadable FMI 2.0 co-simulation FMU ({problem})")


@dataclass
class RunFailure:
    """Why a run stopped early: FMU instance, FMI call, time and the FMU's logged text."""

    instance: str
    call: str
    time: float
    status: str
    message: str

    def __str__(self) -> str:
        text = f"{self.instance}: {self.call} returned {self.status} at t = {self.time:.9g} s"
        return f"{text}: {self.message}" if self.message else text


class FMUCallError(RuntimeError):
    """An FMI call returned discard/error/fatal; carries the RunFailure."""

    def __init__(self, error: RunFailure) -> None:
        self.error = error
        super().__init__(str(error))
