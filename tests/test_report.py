"""docs/reproduction.md is what `pmlm report` renders from docs/reproduction.json."""

from __future__ import annotations

import json
from pathlib import Path

from pmlm_model.verification.report import EXPLAIN, PAIRS, render

DOCS = Path(__file__).resolve().parents[1] / "docs"


def test_committed_report_is_rendered_from_its_data() -> None:
    data = json.loads((DOCS / "reproduction.json").read_text(encoding="utf-8"))
    assert (DOCS / "reproduction.md").read_text(encoding="utf-8") == render(data)


def test_report_covers_every_paper_scenario_and_its_figures() -> None:
    data = json.loads((DOCS / "reproduction.json").read_text(encoding="utf-8"))
    names = {r["scenario"] for r in data["scenarios"]}
    assert names == {n for pair in PAIRS.values() for n in pair} == set(EXPLAIN)
    for fig in data["figures"].values():
        png = (DOCS / fig).read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n"
    for r in data["scenarios"]:
        if r["scenario"].endswith("_constrained"):
            m = r["metrics"]
            assert r["passed"] and -0.101 < m["y_min"] and m["y_max"] < 0.101
            assert r["max_abs_dy"] <= 1e-4
