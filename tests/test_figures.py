"""The figures of ``pmlm run``: a twin overlaid (``--versus`` or ``[plots] versus``), the
``[plots]`` table, the guarantee's bound where it is informative.

Driven as a user would: ``main(["run", ...])`` on scenario files written into a temporary
folder (the quickstart's loop, constrained and unconstrained, 0.3 s), then what the user
gets: the exit code, one result folder per scenario, the PNGs, and summary.json's "plots"
(each figure's legend labels, the twin, the guarantee's bound drawn or why not). One test
draws the Figures through plots.figures and looks at their artists.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pmlm_model.analysis.metrics import final_window_start, ultimate_error
from pmlm_model.cli import main
from pmlm_model.cosim.scenario.scenario_file import ScenarioError, load_scenario

ROOT = Path(__file__).resolve().parents[1]
BASE = (ROOT / "scenarios" / "quickstart.toml").read_text()


def _scenario(folder: Path, name: str, constrained: bool = True, extra: str = "",
              checks: str = "") -> Path:
    text = BASE.replace("stop = 1.0", "stop = 0.3")
    if not constrained:
        text = text.replace("constrained = true", "constrained = false")
    text = text.replace("settling_time = 0.6", "settling_time = 0.6\n" + checks)
    p = folder / f"{name}.toml"
    p.write_text(text + "\n" + extra, encoding="utf-8")
    return p


def _plots(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())["plots"]


def test_versus_runs_both_and_overlays_the_twin(tmp_path, capsys) -> None:
    a = _scenario(tmp_path, "with_c", extra='[plots]\nsignals = ["controller.rho"]\n')
    # the twin fails a check of its own: it is the comparison, not what sets the exit code
    _scenario(tmp_path, "without_c", constrained=False, checks="ultimate_error = 1e-12")
    out = tmp_path / "r"
    assert main(["run", str(a), "--versus", "without_c", "--out", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out.splitlines()
    assert printed[0].startswith("versus: FAIL without_c")
    assert printed[1].startswith("PASS with_c")
    for name in ("with_c", "without_c"):  # each into its own folder, as two scenarios
        assert (out / name / "timeseries.csv").is_file()
    shown = _plots(out / "with_c")
    assert shown["versus"]["scenario"] == "without_c"
    assert set(shown["figures"]) == {"position", "error", "voltage", "signals"}
    for fig in shown["figures"].values():
        assert (out / "with_c" / fig["file"]).stat().st_size > 10_000
    pos = shown["figures"]["position"]["legend"]
    assert any(s.startswith("y: with_c (bounds kept, margin ") for s in pos)
    assert any(s.startswith("y: without_c (") for s in pos)
    assert "y_max = 101 mm" in pos and "y_min = -101 mm" in pos
    err = shown["figures"]["error"]["legend"]
    assert "|y - y_ref|: with_c" in err
    assert any(s.startswith("|y - y_ref|: without_c (ultimate ") for s in err)
    assert any(s.startswith("with_c: ultimate error ") and "(t >= 0.24 s)" in s for s in err)
    assert shown["figures"]["voltage"]["legend"] == ["v: with_c", "v: without_c"]
    assert shown["figures"]["signals"]["legend"] == ["controller.rho: with_c",
                                                     "controller.rho: without_c"]
    # the twin's own folder: its figures alone, and why its guarantee bound is not drawn
    twin = _plots(out / "without_c")
    assert twin["versus"] is None
    assert twin["figures"]["position"]["legend"][0] == "y"
    g = twin["guarantee_bound"]
    assert g["drawn"] is False and "as wide as the checked range" in g["reason"]


def test_plots_versus_key_and_versus_none(tmp_path, capsys) -> None:
    a = _scenario(tmp_path, "primary", extra='[plots]\nversus = "twin"\n'
                                             'figures = ["position"]\nguarantee = false\n')
    _scenario(tmp_path, "twin", constrained=False)
    out = tmp_path / "r"
    assert main(["run", str(a), "--out", str(out), "--quiet"]) == 0
    shown = _plots(out / "primary")
    assert list(shown["figures"]) == ["position"] and "guarantee_bound" not in shown
    assert shown["versus"]["scenario"] == "twin"
    assert sorted(p.name for p in out.glob("primary/*.png")) == ["position.png"]
    assert (out / "twin" / "summary.json").is_file()
    capsys.readouterr()
    alone = tmp_path / "alone"
    assert main(["run", str(a), "--versus", "none", "--out", str(alone), "--quiet"]) == 0
    assert _plots(alone)["versus"] is None and not (alone / "twin").exists()
    # --no-plots draws nothing, so it runs no twin either
    bare = tmp_path / "bare"
    assert main(["run", str(a), "--no-plots", "--out", str(bare), "--quiet"]) == 0
    assert "plots" not in json.loads((bare / "summary.json").read_text())


def test_the_guarantee_bound_is_drawn_where_informative(tmp_path, capsys) -> None:
    a = _scenario(tmp_path, "qs")
    out = tmp_path / "r"
    assert main(["run", str(a), "--out", str(out), "--quiet"]) == 0
    g = _plots(out)["guarantee_bound"]
    # the quickstart's bound (T = 0) is narrower than the feasible range: drawn, and the
    # legend says what it is, with the verdict of pmlm guarantee
    assert g["drawn"] is True and g["T"] == 0.0
    lo, hi = g["bound_y_range"]
    assert 0 < lo <= hi < 0.151
    assert g["label"] in _plots(out)["figures"]["error"]["legend"]
    assert g["label"].startswith(f"guarantee (eq 42, {g['verdict']}): ultimate bound in y, ")


@pytest.mark.parametrize("table, key, hint", [
    ('figure = ["position"]', "plots.figure", "did you mean 'figures'?"),
    ('figures = ["postion"]', "plots.figures[0]", "did you mean 'position'?"),
    ('signals = ["controller.rh"]', "plots.signals[0]", "did you mean 'rho'?"),
    ('figures = ["signals"]', "plots.signals", "the outputs the signals figure draws"),
    ("guarantee = 1", "plots.guarantee", "a boolean"),
    ("versus = 3", "plots.versus", "a string"),
])
def test_plots_table_is_validated(tmp_path, capsys, table, key, hint) -> None:
    a = _scenario(tmp_path, "bad", extra=f"[plots]\n{table}\n")
    assert main(["run", str(a), "--out", str(tmp_path / "r"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert f": {key}: expected" in err and hint in err, err
    assert not (tmp_path / "r").exists()


def test_versus_names_a_scenario_that_exists(tmp_path, capsys) -> None:
    a = _scenario(tmp_path, "a")
    assert main(["run", str(a), "--versus", "quickstrat", "--out", str(tmp_path / "r"),
                 "--quiet"]) == 2
    assert "did you mean 'quickstart'?" in capsys.readouterr().err
    assert main(["run", str(a), "--versus", str(a), "--out", str(tmp_path / "r"),
                 "--quiet"]) == 2
    assert "--versus: expected another scenario than a" in capsys.readouterr().err


def test_figures_have_both_runs(tmp_path, fmus) -> None:
    """plots.figures draws the Figures: both runs' lines in each, the bounds, the
    guarantee's bound as a line of its own when given."""
    from pmlm_model.cosim.output.plots import figures, legend_labels
    from pmlm_model.cosim.run.master import run_scenario

    a = load_scenario(_scenario(tmp_path, "a", extra='[plots]\nsignals = ["plant.y_dot"]\n'))
    b = load_scenario(_scenario(tmp_path, "b", constrained=False))
    ra, rb = run_scenario(a, fmus), run_scenario(b, fmus)
    t = ra.time
    bound = {"drawn": True, "time": t, "bound_y": np.full(t.shape, 0.1), "label": "G"}
    figs = figures(ra, rb, bound)
    assert list(figs) == ["position", "error", "voltage", "signals"]
    pos = figs["position"].axes[0]
    ys = [ln for ln in pos.get_lines() if ln.get_label().startswith("y: ")]
    assert [ln.get_label().split(" (")[0] for ln in ys] == ["y: a", "y: b"]
    assert np.allclose(ys[1].get_ydata(), rb.columns["plant.y"] * 1e3)
    log = figs["error"].axes[1]
    assert log.get_yscale() == "log"
    (g,) = [ln for ln in log.get_lines() if ln.get_label() == "G"]
    assert np.allclose(g.get_ydata(), 100.0)
    assert "G" in legend_labels(figs["error"])
    assert len(figs["signals"].axes) == 1
    assert [ln.get_label() for ln in figs["signals"].axes[0].get_lines()] == [
        "plant.y_dot: a", "plant.y_dot: b"]
    assert len(figs["position"].axes) == 1  # y stays 67 mm from the bound: no zoom
    # a step to 100 mm (implicit: stable near the bound) comes within 1 mm of y_max =
    # 101 mm: a zoom panel below shows it
    near = a.with_overrides(["trajectory.amplitude=0.1", "trajectory.rise_time=0.2"],
                            algorithm="implicit")
    rn = run_scenario(near, fmus)
    zoomed = figures(rn)["position"]
    assert len(zoomed.axes) == 2
    z = zoomed.axes[1]
    assert z.get_title().startswith("near the bound 101 mm: y closest at t = ")
    lo, hi = z.get_ylim()
    assert lo < rn.metrics.y_max * 1e3 < 101.0 < hi and hi - lo < 10.0
    import matplotlib.pyplot as plt

    for f in [*figs.values(), zoomed]:
        plt.close(f)


def test_one_final_window() -> None:
    """The ultimate error's window (analysis/metrics.py): the last 20 % by default, a
    length before the end, or an explicit start (a campaign's settle), clipped to the run."""
    t = np.linspace(0.0, 10.0, 1001)
    e = np.where(t < 7.0, 1.0, 0.25)
    assert final_window_start(t) == pytest.approx(8.0)
    assert final_window_start(t, 4.0) == pytest.approx(6.0)
    assert final_window_start(t, start=6.5) == 6.5
    assert final_window_start(t, start=-1.0) == 0.0 and final_window_start(t, start=11) == 10
    assert ultimate_error(t, e) == (0.25, pytest.approx(8.0))
    assert ultimate_error(t, e, start=6.5)[0] == 1.0


def test_plots_default() -> None:
    sc = load_scenario(ROOT / "scenarios" / "quickstart.toml")
    assert sc.plots.figures == ("position", "error", "voltage") and sc.plots.versus == ""
    with pytest.raises(ScenarioError):
        load_scenario(ROOT / "scenarios" / "nope.toml")
