"""Plain ``fmpy.simulate_fmu`` (default settings: debug logging off, fmpy's own logger)
against each refused parameter and input: it raises, with the FMU's message.

A doStep or exitInitializationMode that can never succeed returns fmi2Error, which
fmpy raises as FMICallException (fmi2Discard would read as "the FMU ended the
simulation": rows up to there, no word). The reason reaches fmpy's logger (printed
as ``[ERROR] ...``) because the FMUs' own linux64 binary (pmlm_model/fmus/native)
forwards error-category messages whatever loggingOn says; pythonfmu 0.7.0's binary
gates every message on loggingOn.
"""

from __future__ import annotations

import math
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

FMI_ERROR = 3

PARAMETERS = [
    ("PMLMPlant", {"m": -1.0}, "parameter m = -1.0 is invalid"),
    ("PMLMPlant", {"R": math.nan}, "parameter R = nan is not a finite number"),
    ("PMLMPlant", {"h_int": 0.0}, "parameter h_int = 0.0 is invalid"),
    ("RobustBoundedController", {"y_min": 0.2}, "parameter y_max = 0.101 is invalid"),
    ("RobustBoundedController", {"Kv": -1.0}, "parameter Kv = -1.0 is invalid"),
    ("Trajectory", {"kind": 7}, "parameter kind = 7 is invalid"),
    ("Trajectory", {"kind": 2, "rise_time": 0.0}, "parameter rise_time = 0.0 is invalid"),
    ("Disturbance", {"width": -0.1}, "parameter width = -0.1 is invalid"),
    ("Disturbance", {"start_times": "7, nine"}, "parameter start_times = '7, nine' is invalid"),
]


def _simulate(path, capsys, **kw):
    """simulate_fmu with fmpy's defaults; (the FMICallException, what fmpy printed)."""
    with pytest.raises(FMICallException) as info:
        fmpy.simulate_fmu(str(path), **kw)
    return info.value, capsys.readouterr().out


def _check_message(printed: str, text: str) -> None:
    assert "[ERROR] " in printed and text in printed, printed


@pytest.mark.parametrize("fmu,start,text", PARAMETERS)
def test_invalid_parameter_raises_with_the_message(fmus, capsys, fmu, start, text):
    exc, printed = _simulate(fmus[fmu], capsys, stop_time=0.01, start_values=start)
    assert exc.status == FMI_ERROR and "fmi2ExitInitializationMode" in str(exc)
    _check_message(printed, text)


def test_mass_turning_negative_raises_at_that_time(fmus, capsys):
    # m(t) = 1 + 2 sin(t) is <= 0 from t = 7 pi / 6 = 3.67 s on
    exc, printed = _simulate(fmus["PMLMPlant"], capsys, stop_time=10.0, output_interval=0.05,
                             start_values={"m": 1.0, "dm_amp": 2.0, "dm_freq": 1.0})
    assert exc.status == FMI_ERROR and "fmi2DoStep" in str(exc)
    _check_message(printed, "mass m(t) = ")
    assert "is not positive" in printed


@pytest.mark.parametrize("fmu,var", [("PMLMPlant", "v"), ("PMLMPlant", "F_ext"),
                                     ("RobustBoundedController", "y"),
                                     ("RobustBoundedController", "y_ref_ddot")])
@pytest.mark.parametrize("bad", [math.nan, math.inf])
@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
def test_non_finite_input_raises_with_the_message(fmus, capsys, fmu, var, bad):
    signal = np.array([(0.0, 0.0), (0.004, 0.0), (0.004, bad), (1.0, bad)],
                      dtype=[("time", np.float64), (var, np.float64)])  # bad from t = 4 ms
    exc, printed = _simulate(fmus[fmu], capsys, stop_time=0.01, input=signal)
    assert exc.status == FMI_ERROR and "fmi2DoStep" in str(exc)
    _check_message(printed, f"input {var} = {bad!r} is not a finite number")


def test_a_good_run_prints_nothing_and_reaches_the_stop_time(fmus, capsys):
    res = fmpy.simulate_fmu(str(fmus["PMLMPlant"]), stop_time=0.01,
                            start_values={"dm_amp": 0.1})
    assert res["time"][-1] == pytest.approx(0.01) and capsys.readouterr().out == ""


def test_a_run_of_our_master_leaves_fmpy_s_own_logging_working(fmus, capsys):
    """fmpy's formatting proxy has one process-wide slot for the Python logger: the master
    must not leave it pointing at a system's logger that is gone (plain fmpy then went
    silent, and crashed once the callback's memory was reused)."""
    import gc

    from pmlm_model.cosim.run.master import run_scenario
    from pmlm_model.cosim.scenario.scenario_file import load_scenario

    root = Path(__file__).resolve().parents[1]
    sc = load_scenario(root / "scenarios" / "quickstart.toml").with_overrides(stop=1e-3)
    assert run_scenario(sc, fmus, progress=False).error is None
    gc.collect()
    capsys.readouterr()
    _, printed = _simulate(fmus["PMLMPlant"], capsys, stop_time=0.01, start_values={"m": -1.0})
    _check_message(printed, "parameter m = -1.0 is invalid")
