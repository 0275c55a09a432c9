"""``pmlm run SCENARIO --input FILE.csv``: FMU inputs driven from a file, fmpy's way."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pmlm_model.cli import main
from pmlm_model.cosim.engine.inputs import value_at
from pmlm_model.cosim.output.run_files import read_csv

PLANT_ONLY = """\
[scenario]
description = "The plant alone, open loop"
[experiment]
stop = 2.0
step = 1e-3
[fmus.plant]
type = "PMLMPlant"
"""


@pytest.fixture(scope="module")
def fmu_dir(fmus) -> str:
    return str(Path(next(iter(fmus.values()))).parent)


def _write(path: Path, header: str, rows) -> Path:
    path.write_text(header + "\n" + "".join(",".join(map(repr, r)) + "\n" for r in rows))
    return path


def test_a_plant_driven_from_a_file_is_what_fmpy_gives(tmp_path, fmus, fmu_dir, capsys):
    """One FMU, bare input names (fmpy's convention): our master and fmpy.simulate_fmu
    with fmpy's own read_csv of the same file agree to 1e-12 m."""
    import fmpy
    from fmpy.util import read_csv as fmpy_read_csv

    scenario = tmp_path / "plant.toml"
    scenario.write_text(PLANT_ONLY)
    t = np.linspace(0.0, 2.0, 201)
    table = _write(tmp_path / "v.csv", "time,v",
                   [(float(a), float(80.0 * np.sin(2 * np.pi * a))) for a in t])
    out = tmp_path / "r"
    assert main(["run", str(scenario), "--input", str(table), "--out", str(out), "--no-plots",
                 "--fmu-dir", fmu_dir]) == 0
    assert capsys.readouterr().out.startswith("PASS plant")
    time, cols, units = read_csv(out / "timeseries.csv")
    ref = fmpy.simulate_fmu(str(fmus["PMLMPlant"]), stop_time=2.0, output_interval=1e-3,
                            input=fmpy_read_csv(table), output=["y"])
    assert time.size == ref.size == 2001
    assert np.max(np.abs(cols["plant.y"] - ref["y"])) <= 1e-12
    assert cols["plant.y"].max() > 0.05  # 80 V overcomes stiction: it moved (docs/fmus.md)
    # the input is a column like every other, in its unit, its value from that time on
    assert units["plant.v"] == "V"
    assert np.allclose(cols["plant.v"], 80.0 * np.sin(2 * np.pi * time), atol=0.1)
    s = json.loads((out / "summary.json").read_text())
    assert s["input"] == {"file": str(table), "columns": ["plant.v"], "time_range": [0.0, 2.0],
                          "held_before": None, "held_after": None}


def test_a_force_pulse_from_a_file_in_the_closed_loop(tmp_path, fmu_dir, capsys):
    """quickstart has no Disturbance: plant.F_ext is unconnected, so a file may drive it.
    A repeated time is a jump (the value after it from then on); the file ends before
    the run does: its last row is held, and the run says so."""
    base, pushed = tmp_path / "base", tmp_path / "pushed"
    table = _write(tmp_path / "f.csv", "time,plant.F_ext [N]",
                   [(0.0, 0.0), (0.3, 0.0), (0.3, 20.0), (0.4, 20.0), (0.4, 0.0), (0.5, 0.0)])
    common = ["--stop", "0.6", "--no-plots", "--fmu-dir", fmu_dir]
    assert main(["run", "quickstart", "--out", str(base), *common]) in (0, 1)
    capsys.readouterr()
    main(["run", "quickstart", "--out", str(pushed), "--input", str(table), *common])
    printed = capsys.readouterr().out
    assert f"note: {table} covers 0 to 0.5 s; its last row is held over 0.5 to 0.6 s" in printed
    t0, c0, _ = read_csv(base / "timeseries.csv")
    t1, c1, u1 = read_csv(pushed / "timeseries.csv")
    assert list(c1) == [*c0, "plant.F_ext"] and u1["plant.F_ext"] == "N"
    force = c1["plant.F_ext"]
    on = (t1 >= 0.3 - 1e-9) & (t1 < 0.4 - 1e-9)
    assert np.all(force[on] == 20.0) and np.all(force[~on] == 0.0)
    dy = np.abs(c1["plant.y"] - c0["plant.y"])
    assert dy[t1 < 0.3].max() <= 1e-15  # nothing before the push
    assert dy.max() > 1e-4  # a 20 N push for 0.1 s moves the carriage off the reference
    s = json.loads((pushed / "summary.json").read_text())
    assert s["input"]["held_after"] == [0.5, 0.6]


BAD = [
    ("time,plant.F_ext\n0,0\n0.2,1\n0.1,1\n", "row 4, column 'time'", "do not decrease"),
    ("time,plant.F_xt\n0,0\n1,0\n", "row 1, column 'plant.F_xt'", "did you mean 'plant.F_ext'"),
    ("time,plant.F_ext\n0,0\n0.5,nan\n", "row 3, column 'plant.F_ext'", "a finite number"),
    ("time,plant.F_ext\n0,0\n0.5,1 N\n", "row 3, column 'plant.F_ext'", "a number, got '1 N'"),
    ("time,plant.F_ext\n0,0\n0.5\n", "row 3", "2 values"),
    ("t,plant.F_ext\n0,0\n", "row 1, column 1", "the time column, named 'time'"),
    ("time,plant.F_ext [kN]\n0,0\n", "row 1, column 'plant.F_ext'", "the unit [N]"),
    ("time,plant.v\n0,0\n1,10\n", "row 1, column 'plant.v'",
     "an input no connection drives (give the scenario [[connections]] without it), got "
     "'plant.v, driven by controller.v'"),
    ("time,controller.y_ref,controller.y_ref\n0,0,0\n", "row 1, column 'controller.y_ref'",
     "each column once"),
    ("time\n0\n", "row 1", "at least one input column"),
    ("time,plant.F_ext\n\n0,0\n\n0.5,x\n", "row 5, column 'plant.F_ext'", "a number"),
]


@pytest.mark.parametrize("text,where,what", BAD)
def test_a_bad_input_file_is_exit_2_naming_file_row_and_column(tmp_path, capsys, text, where,
                                                               what):
    path = tmp_path / "in.csv"
    path.write_text(text)
    out = tmp_path / "r"
    assert main(["run", "quickstart", "--input", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"pmlm: error: {path}: {where}: ") and what in err, err
    assert "Traceback" not in err and not out.exists()


def test_input_refused_where_the_reference_would_not_see_it(tmp_path, capsys):
    path = _write(tmp_path / "in.csv", "time,plant.F_ext", [(0.0, 0.0)])
    sc = tmp_path / "dy.toml"
    sc.write_text((Path(__file__).parents[1] / "scenarios" / "quickstart.toml").read_text()
                  + "max_dy = 1e-3\n")
    assert main(["run", str(sc), "--input", str(path), "--out", str(tmp_path / "r")]) == 2
    assert "a scenario without a max_dy check" in capsys.readouterr().err


def test_values_between_rows_are_fmpys():
    """value_at against fmpy's own Input.interpolate (after_event, as its simulateCS
    applies inputs): linear for continuous inputs, held for discrete ones, a repeated
    time a jump, the end rows held outside the table."""
    from fmpy.simulation import Input

    time = (0.0, 0.5, 0.5, 1.0, 2.0)
    values = (1.0, 2.0, 5.0, 3.0, -1.0)
    t = np.asarray(time)
    table = np.asarray([values])
    for held in (False, True):
        for x in (-1.0, 0.0, 0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0):
            want, _ = Input.interpolate(x, t, table, discrete=held, after_event=True)
            assert value_at(time, values, x, held) == pytest.approx(float(want[0]),
                                                                    abs=1e-15), (x, held)
    assert value_at(time, values, 0.25, False) == 1.5
    assert value_at(time, values, 0.25, True) == 1.0


class _Var:
    def __init__(self, vr, type_, variability):
        self.valueReference, self.type, self.variability = vr, type_, variability


class _Instance:
    """Just enough of cosim.fmi.cs_instance.CSInstance for the Feeder: what it sets, and when."""

    def __init__(self):
        self.vars = {"u": _Var(1, "Real", "continuous"), "d": _Var(2, "Real", "discrete"),
                     "n": _Var(3, "Integer", "discrete"), "b": _Var(4, "Boolean", "discrete")}
        self.calls: list[tuple[float, str, float]] = []
        self.now = 0.0

    def vr(self, name):
        return self.vars[name].valueReference

    def unit(self, name):
        return "1"

    def set_real(self, vr, n, buf):
        names = {v.valueReference: k for k, v in self.vars.items()}
        self.calls += [(self.now, names[vr[j]], buf[j]) for j in range(n)]
        return 0

    def set_value(self, name, value, t):
        self.calls.append((t, name, value))

    def raise_on_error(self, call, status, t):
        raise AssertionError((call, status, t))


def test_the_feeder_interpolates_continuous_inputs_and_holds_the_others():
    """Before each doStep of its instance: the continuous Real linear, the discrete Real,
    Integer and Boolean held at the last row at or before t (their variability/type)."""
    from types import SimpleNamespace

    from pmlm_model.cosim.engine.inputs import Feeder, InputFile, InputSignal

    instance = _Instance()
    steps = []
    port = SimpleNamespace(instance=instance, do_step=lambda t, h, p: steps.append(t) or 0)
    plan = SimpleNamespace(port=lambda name: port)
    time = (0.0, 1.0)
    inputs = InputFile("in.csv", time, tuple(
        InputSignal("m", var, f"m.{var}", vals) for var, vals in
        (("u", (0.0, 10.0)), ("d", (0.0, 10.0)), ("n", (1.0, 5.0)), ("b", (0.0, 1.0)))))
    feeder = Feeder(inputs, plan)
    for t in (0.0, 0.25, 1.0):
        instance.now = t
        port.do_step(t, 0.25, 1)
    assert steps == [0.0, 0.25, 1.0]
    at = {(t, n): v for t, n, v in instance.calls}
    assert at[(0.25, "u")] == 2.5 and at[(0.25, "d")] == 0.0
    assert at[(0.25, "n")] == 1.0 and at[(0.25, "b")] == 0.0
    assert at[(1.0, "d")] == 10.0 and at[(1.0, "n")] == 5.0 and at[(1.0, "b")] == 1.0
    feeder.record(0.5)
    assert list(feeder.record_buf) == [5.0, 0.0, 1.0, 0.0]
