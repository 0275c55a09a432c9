"""Stress campaigns near the bound: the scenarios, the bounds on the violation
probability, constrained against unconstrained on the same samples, replaying one
sample alone, and docs/campaigns.md as the rendering of docs/campaigns.json.

The end-to-end campaign is a stress scenario cut to a 0.12 s window around the
sine's peak (2 samples, each on both controllers), so it costs about the start of
two local clusters.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import pytest

from pmlm_model.campaign import draw_samples, load_campaign
from pmlm_model.campaign.page import PAIRS, render
from pmlm_model.campaign.spec import scenario_differences
from pmlm_model.campaign.stats import lower_bound, proportion, upper_bound
from pmlm_model.cli import main
from pmlm_model.core import Trajectory
from pmlm_model.cosim.scenario.scenario_file import load_scenario

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
DOCS = ROOT / "docs"

# --- the one-sided Clopper-Pearson bounds -------------------------------------------


@pytest.mark.parametrize("n", [1, 8, 60, 200, 1000])
def test_zero_violations_give_the_rule_of_three(n) -> None:
    u = upper_bound(0, n)
    assert u == pytest.approx(1.0 - 0.05 ** (1.0 / n), rel=1e-12)
    if n >= 60:
        assert 2.9 / n < u < 3.0 / n
    assert lower_bound(0, n) == 0.0 and upper_bound(n, n) == 1.0


@pytest.mark.parametrize("k, n", [(1, 10), (3, 50), (17, 40), (99, 100), (100, 100)])
def test_bounds_agree_with_scipys_exact_binomial_interval(k, n) -> None:
    from scipy.stats import binomtest

    up = binomtest(k, n, alternative="less").proportion_ci(0.95).high
    lo = binomtest(k, n, alternative="greater").proportion_ci(0.95).low
    assert upper_bound(k, n) == pytest.approx(up, rel=1e-9, abs=1e-12)
    assert lower_bound(k, n) == pytest.approx(lo, rel=1e-9, abs=1e-12)
    p = proportion(k, n)
    assert p["lower"] <= p["share"] <= p["upper"]


@pytest.mark.parametrize("p_true", [0.003, 0.02, 0.3])
def test_upper_bound_covers_the_true_probability(p_true) -> None:
    """P(upper(X, n) < p) <= 5 % for X ~ Binomial(n, p), summed exactly."""
    from scipy.stats import binom

    n = 60
    miss = sum(binom.pmf(k, n, p_true) for k in range(n + 1) if upper_bound(k, n) < p_true)
    assert miss <= 0.05 + 1e-12


def test_bad_counts_are_refused() -> None:
    with pytest.raises(ValueError):
        upper_bound(3, 2)
    with pytest.raises(ValueError):
        upper_bound(0, 0)


# --- the stress scenarios -------------------------------------------------------------


@pytest.mark.parametrize("tag", list(PAIRS))
def test_stress_pairs_differ_only_in_the_constraint(tag) -> None:
    con, unc = PAIRS[tag]
    a, b = load_scenario(SCENARIOS / f"{con}.toml"), load_scenario(SCENARIOS / f"{unc}.toml")
    assert [d["key"] for d in scenario_differences(a, b)] == ["controller.constrained"]
    assert a.fmus["controller"].parameters["constrained"] is True
    assert b.fmus["controller"].parameters["constrained"] is False
    assert a.checks.y_bounds == b.checks.y_bounds == (-0.101, 0.101)
    assert a.experiment.algorithm == "implicit2"
    # the reference's peak comes within the file's gap of y_max
    gap = 1e-3 if tag.endswith("_1mm") else 2e-4
    peak = Trajectory(**a.fmus["trajectory"].parameters).extremes()[1]
    assert 0.101 - peak == pytest.approx(gap, abs=1e-12)
    # pushes toward the upper bound, beyond F_max = 1 N
    dist = a.fmus["disturbance"].parameters
    assert dist["amplitude"] > 1.0 and not dist.get("alternate", False)
    # the same [campaign] table: a sample index draws the same values in both files
    sa, spa = load_campaign(SCENARIOS / f"{con}.toml")
    sb, spb = load_campaign(SCENARIOS / f"{unc}.toml")
    assert spa.versus == unc and spb.versus is None
    assert spa.vary == spb.vary and spa.seed == spb.seed
    assert draw_samples(sa, spa, 5, spa.seed) == draw_samples(sb, spb, 5, spb.seed)
    keys = {v.key for v in spa.vary}
    assert {"plant.m", "plant.fs", "plant.A1", "disturbance.amplitude",
            "disturbance.start_times", "plant.y0"} <= keys
    amp = next(v for v in spa.vary if v.key == "disturbance.amplitude")
    assert amp.lo < 1.0 < amp.hi


# --- constrained against unconstrained on the same samples, and a replay ---------------

WINDOW = """
[campaign]
samples = 2
seed = 5
versus = "twin_unconstrained"
start = 1.45
stop = 1.57
initial_state = "reference"

[campaign.vary]
"plant.m" = { uniform = [0.7, 2.8] }
"plant.fs" = { percent = 20 }
"disturbance.amplitude" = { uniform = [2.5, 4.0] }
"disturbance.start_times" = { offset = [-0.03, 0.03] }
"plant.y0" = { offset = [-1e-4, 1e-4] }
"""


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _same(csv_value: str, value) -> bool:
    if value is None:
        return csv_value == "nan"
    if isinstance(value, bool):
        return csv_value == str(value)
    if isinstance(value, (int, float)):
        return float(csv_value) == value
    return csv_value == value


@pytest.fixture(scope="module")
def fmu_dir(fmus) -> str:
    return str(Path(next(iter(fmus.values()))).parent)


@pytest.fixture(scope="module")
def versus_run(tmp_path_factory, fmu_dir):
    tmp = tmp_path_factory.mktemp("stress")
    for name, src in (("twin_constrained", PAIRS["sine_02mm"][0]),
                      ("twin_unconstrained", PAIRS["sine_02mm"][1])):
        text = (SCENARIOS / f"{src}.toml").read_text(encoding="utf-8")
        extra = WINDOW if name == "twin_constrained" else \
            WINDOW.replace('versus = "twin_unconstrained"\n', "")
        (tmp / f"{name}.toml").write_text(text[: text.index("[campaign]")] + extra,
                                          encoding="utf-8")
    out = tmp / "versus"
    code = main(["campaign", str(tmp / "twin_constrained.toml"), "--workers", "1", "--out",
                 str(out), "--fmu-dir", fmu_dir, "--quiet"])
    return tmp, out, code


def test_versus_runs_both_controllers_on_the_same_samples(versus_run) -> None:
    _, out, code = versus_run
    assert code == 0  # the exit code is the constrained scenario's
    ca = _rows(out / "twin_constrained" / "samples.csv")
    cb = _rows(out / "twin_unconstrained" / "samples.csv")
    params = ["plant.m", "plant.fs", "disturbance.amplitude", "disturbance.start_times[1]",
              "plant.y0"]
    assert [[r[p] for p in params] for r in ca] == [[r[p] for p in params] for r in cb]
    data = json.loads((out / "versus.json").read_text())
    assert [d["key"] for d in data["differences"]] == ["controller.constrained"]
    a, b = data["controllers"]
    assert a["scenario"] == "twin_constrained" and b["scenario"] == "twin_unconstrained"
    # with the constraints every sample stays inside; the baseline leaves the bound
    assert a["bound"]["violations"]["k"] == 0 and a["passed"] == 2
    assert a["bound"]["violations"]["upper"] == pytest.approx(1 - 0.05 ** (1 / 2))
    assert all(float(r["margin"]) > 0 for r in ca)
    assert b["bound"]["violations"]["k"] == sum(float(r["margin"]) <= 0 for r in cb) >= 1
    assert data["violated_by_b_only"] == [int(r["sample"]) for r in cb
                                          if float(r["margin"]) <= 0]
    hist = a["margin_mm"]["histogram_common"]
    assert sum(hist["counts"]) == 2 and hist["edges"] == b["margin_mm"]["histogram_common"][
        "edges"]
    vcsv = _rows(out / "versus.csv")
    assert [r["twin_unconstrained:margin"] for r in vcsv] == [r["margin"] for r in cb]
    for f in ("versus_margin_hist.png", "versus_scatter.png"):
        assert (out / f).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_worst_sample_replays_alone_to_the_same_row(versus_run, fmu_dir, capsys) -> None:
    tmp, out, _ = versus_run
    data = json.loads((out / "versus.json").read_text())
    worst = data["controllers"][1]["worst"]  # the unconstrained run's worst sample
    i = worst["sample"]
    capsys.readouterr()
    rep = tmp / "replay"
    assert main(["campaign", str(tmp / "twin_constrained.toml"), "--replay", str(i), "--out",
                 str(rep), "--fmu-dir", fmu_dir, "--quiet", "--no-plots"]) == 0
    printed = capsys.readouterr().out
    for name in ("twin_constrained", "twin_unconstrained"):
        row = _rows(out / name / "samples.csv")[i]
        got = json.loads((rep / name / "sample.json").read_text())
        assert set(got) == set(row)
        diff = [k for k in row if k != "wall_s" and not _same(row[k], got[k])]
        assert diff == [], (name, diff)
        assert (rep / name / "timeseries.csv").is_file() and (rep / name / "summary.json").is_file()
        assert f"margin {float(row['margin']) * 1e3:.4f} mm" in printed
    assert worst["margin"] == float(_rows(out / "twin_unconstrained" / "samples.csv")[i][
        "margin"])
    # the unconstrained file alone (same table, no versus) replays the same sample
    alone = tmp / "alone"
    assert main(["campaign", str(tmp / "twin_unconstrained.toml"), "--replay", str(i), "--out",
                 str(alone), "--fmu-dir", fmu_dir, "--quiet", "--no-plots"]) == 1
    got = json.loads((alone / "sample.json").read_text())
    assert got["margin"] == worst["margin"] and got["margin"] <= 0
    # the replay folder is pmlm's own (marker lists sample.json): a second replay replaces
    # it; a folder with a user's file in it is refused before anything runs
    assert "sample.json" in (alone / ".pmlm-output").read_text().split()
    (alone / "notes.txt").write_text("mine")
    capsys.readouterr()
    assert main(["campaign", str(tmp / "twin_unconstrained.toml"), "--replay", str(i), "--out",
                 str(alone), "--fmu-dir", fmu_dir, "--quiet", "--no-plots"]) == 2
    assert "notes.txt" in capsys.readouterr().err
    assert (alone / "notes.txt").read_text() == "mine" and (alone / "sample.json").is_file()


@pytest.mark.parametrize("args, needle", [
    (["--replay", "-1"], "--replay"),
    (["--versus", "no_such_scenario"], "no_such_scenario"),
])
def test_bad_replay_and_versus(versus_run, capsys, args, needle) -> None:
    tmp, _, _ = versus_run
    capsys.readouterr()
    assert main(["campaign", str(tmp / "twin_constrained.toml"), "--workers", "0",
                 *args]) == 2
    assert needle in capsys.readouterr().err


def test_versus_needs_the_same_bounds(versus_run, tmp_path, capsys) -> None:
    tmp, _, _ = versus_run
    text = (tmp / "twin_unconstrained.toml").read_text()
    (tmp_path / "other.toml").write_text(text.replace("y_bounds = [-0.101, 0.101]",
                                                      "y_bounds = [-0.2, 0.2]"))
    assert main(["campaign", str(tmp / "twin_constrained.toml"), "--versus",
                 str(tmp_path / "other.toml"), "--workers", "0"]) == 2
    assert "checks.y_bounds" in capsys.readouterr().err


# --- docs/campaigns.md is the rendering of docs/campaigns.json -------------------------


def _page_data() -> dict:
    return json.loads((DOCS / "campaigns.json").read_text(encoding="utf-8"))


def test_committed_page_is_rendered_from_its_data() -> None:
    assert (DOCS / "campaigns.md").read_text(encoding="utf-8") == render(_page_data())


def test_page_data_shows_the_claim_with_its_bounds() -> None:
    data = _page_data()
    assert {r["scenario"] for r in data["runs"]} == {n for p in PAIRS.values() for n in p}
    assert set(data["guarantees"]) == {r["scenario"] for r in data["runs"]}
    assert data["comparisons"], "at least one pair must have run"
    for c in data["comparisons"]:
        a, b = c["controllers"]
        assert (a["scenario"], b["scenario"]) == tuple(PAIRS[c["tag"]])
        n = c["samples"]
        va, vb = a["bound"]["violations"], b["bound"]["violations"]
        assert va["n"] == vb["n"] == n
        assert va["k"] == 0 and a["failed"] == 0
        assert va["upper"] == pytest.approx(1 - 0.05 ** (1 / n))
        assert a["margin_mm"]["quantiles"]["q0"] > 0
        assert vb["k"] > 0 and b["margin_mm"]["quantiles"]["q0"] < 0
        assert a["worst"]["replay"].endswith(f"--replay {a['worst']['sample']}")
        for fig in c["figures"].values():
            assert (DOCS / fig).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    for r in data["runs"]:
        assert math.isfinite(r["margin"])
        assert r["passed"] == r["scenario"].endswith("_constrained")


def _page_replays() -> list[tuple[str, dict]]:
    return [(c["tag"], r) for c in _page_data()["comparisons"] for r in c["replays"]]


@pytest.mark.parametrize("tag, recorded", _page_replays(),
                         ids=[f"{t}-{r['scenario']}-{r['sample']}" for t, r in _page_replays()])
def test_page_worst_samples_replay_to_their_rows(tag, recorded, fmus, tmp_path) -> None:
    """docs/campaigns.md is a measurement of the code as it is: each pair's worst sample,
    replayed alone by the code under test, gives the row the page reports (steps within
    1 %, margin, y_max and MAXE within the campaign's absolute tolerance: a change of the
    numerics fails here, a last-bit difference between machines does not)."""
    from pmlm_model.campaign.replay import replay
    from pmlm_model.campaign.spec import campaign_scenario, load_versus, versus_path
    from pmlm_model.cosim.scenario.scenario_file import resolve_scenario

    assert recorded["differs_from_campaign_row"] == []
    a, b = PAIRS[tag]
    path = resolve_scenario(a)
    sc0, spec = load_campaign(path)
    sc = campaign_scenario(sc0, spec)
    side = sc if recorded["scenario"] == a else load_versus(sc, spec, versus_path(path, b))
    assert side.name == recorded["scenario"]
    row, _ = replay(side, spec, spec.seed or 0, recorded["sample"], fmus, tmp_path / "r",
                    plots=False)
    atol = side.experiment.abs_tolerance
    assert row["steps"] == pytest.approx(recorded["steps"], rel=0.01)
    for key in ("margin", "y_max", "maxe"):
        assert row[key] == pytest.approx(recorded[key], abs=atol), key
