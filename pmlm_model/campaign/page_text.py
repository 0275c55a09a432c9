"""The text of docs/campaigns.md around the numbers of docs/campaigns.json.

``render(data)`` is deterministic: the same JSON gives the same page, byte for byte
(tests/test_stress.py checks the committed page against the committed JSON).
Sentences that state a result are built from the data, so the page cannot claim
what the campaigns did not show.
"""

from __future__ import annotations

import math
from typing import Any

#: The pairs closest to the bound, run with --samples (the others with --other-samples).
MAIN = ("sine_02mm", "step_02mm")


def _ok(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _mm(x: Any, digits: int = 4) -> str:
    return f"{x * 1e3:.{digits}f}" if _ok(x) else "-"


def _g(x: Any, digits: int = 3) -> str:
    if isinstance(x, str):
        return x
    return f"{x:.{digits}g}" if _ok(x) else "-"


def _pct(x: Any) -> str:
    return f"{100 * x:.3g} %" if _ok(x) else "-"


def _yes(x: Any) -> str:
    return "-" if x is None else ("yes" if x else "**no**")


def _range(r: Any, digits: int = 4) -> str:
    return "[" + ", ".join(_g(v, digits) for v in r) + "]" if r else "-"


_ALGORITHM_TEXT = {
    "implicit": "error-controlled steps, the held controller output iterated to its "
                "end-of-step value",
    "implicit2": "error-controlled steps, the controller output iterated to its end-of-step "
                 "value and ramped into the plant over the step where the loop is smooth, "
                 "held where it is stiff",
}


def _algorithms(rows: list[dict[str, Any]]) -> str:
    """The algorithms of ``rows``, as `a` or `a`, `b`."""
    return ", ".join(f"`{a}`" for a in sorted({r["algorithm"] for r in rows}))


def _algorithm_text(data: dict[str, Any]) -> str:
    """The stress runs' algorithm(s), each with what it does."""
    return ", ".join(f"`{a}` ({_ALGORITHM_TEXT[a]})" if a in _ALGORITHM_TEXT else f"`{a}`"
                     for a in sorted({r["algorithm"] for r in data["runs"]}))


def _runs_table(data: dict[str, Any]) -> list[str]:
    out = ["| scenario | algorithm | steps | wall s | y_max mm | margin mm | MAXE mm "
           "| min h_stable s | passed |", "|---|---|---:|---:|---:|---:|---:|---:|---|"]
    for r in data["runs"]:
        out.append(f"| {r['scenario']} | {r['algorithm']} | {r['steps']} | {r['wall_s']} "
                   f"| {_mm(r['y_max'], 3)} | {_mm(r['margin'])} | {_mm(r['maxe'], 3)} "
                   f"| {_g(r['h_stable_min'])} | {'yes' if r['passed'] else 'no'} |")
    return out


def _guarantee_table(data: dict[str, Any]) -> list[str]:
    out = ["| scenario | visited x | zeta_1 / zeta_2 | d_ / d_bar | r / d(r) | T(d_bar, r) s "
           "| d_bar in y, worst mm | measured max abs(e_y), last 20 % mm | rho >= abs(Phi) "
           "(max abs(Phi)/rho) | eq (38) on the run | region self-consistent |",
           "|---|---|---|---|---|---:|---:|---:|---|---|---|"]
    for name, d in data["guarantees"].items():
        g, m, a = d["guarantee"], d["measured"], d["assumptions"]
        out.append(
            f"| {name} | {_range(g['x_range'])} | {_g(g['zeta1'])} / {_g(g['zeta2'])} "
            f"| {_g(g['d_min'])} / {_g(g['d_bar'])} | {_g(g['r'])} / {_g(g['d_r'])} "
            f"| {_g(g['T'])} | {_mm(g['d_bar_y'], 1)} | {_mm(m['max_abs_e_y'], 4)} "
            f"| {_yes(a['rho_bounds_phi'])} ({_g(a['max_phi_over_rho'])}) "
            f"| {_yes(a['Vdot_bound_holds'])} | {_yes(a['self_consistent'])} |")
    return out


def _guarantee_notes(data: dict[str, Any]) -> list[str]:
    gs = data["guarantees"]
    con = {k: v for k, v in gs.items() if k.endswith("_constrained")}
    no_rho = [k for k, v in gs.items() if not v["assumptions"]["rho_bounds_phi"]]
    no_38 = [k for k, v in gs.items() if not v["assumptions"]["Vdot_bound_holds"]]
    consistent = [k for k, v in con.items() if v["assumptions"]["self_consistent"]]
    worst_y = [v["guarantee"]["d_bar_y"] for v in con.values() if _ok(v["guarantee"]["d_bar_y"])]
    meas = [v["measured"]["max_abs_e_y"] for v in con.values()
            if _ok(v["measured"]["max_abs_e_y"])]
    out = [
        "Without the transformation x is y (metres) and H does not depend on the position. "
        "With it d_bar is in units of x: d_bar in y is its worst case over the visited "
        "region, "
        + (f"{_mm(min(worst_y), 1)}-{_mm(max(worst_y), 1)} mm with the constraints, "
           f"against a measured {_mm(min(meas), 4)}-{_mm(max(meas), 4)} mm: "
           if worst_y and meas else "")
        + "nearly the whole interval L = 202 mm, so the bound is far from what is measured.",
        "",
        f"rho >= |Phi| (eq 22) fails on {len(no_rho)} of the {len(gs)} nominal runs and "
        f"eq (38) along the run on {len(no_38)}: the 3 N pushes are three times F_max = 1 N, "
        "so these runs are outside the uncertainty set the proof covers, and the bound "
        "above is what the proof would give if they were inside. "
        + (f"{len(consistent)} of the {len(con)} constrained runs have a self-consistent "
           "region (one that contains x_ref +- d(r)); without one the bound is a-posteriori "
           "only (docs/design.md, \"Guarantee (eq 26-43)\")." if con else ""),
    ]
    return out


def _bounds_text(v: dict[str, Any]) -> str:
    if v["k"] == 0:
        return f"p <= {_pct(v['upper'])}"
    if v["k"] == v["n"]:
        return f"p >= {_pct(v['lower'])}"
    return f"{_pct(v['lower'])} <= p <= {_pct(v['upper'])}"


#: Section titles of the pairs (pmlm_model.campaign.page.PAIRS).
TITLES = {
    "sine_02mm": "Sine peaking 0.2 mm below the bound",
    "step_02mm": "Smooth step to 0.2 mm below the bound",
    "sine_1mm": "Sine peaking 1 mm below the bound",
    "step_1mm": "Smooth step to 1 mm below the bound",
}


def _title(tag: str) -> str:
    return TITLES.get(tag, tag.replace("_", " "))


def _comparison(c: dict[str, Any]) -> list[str]:
    a, b = c["controllers"]
    diff = ", ".join(f"`{d['key']}` {d['a']} / {d['b']}" for d in c["differences"]) or "nothing"
    w = c["window"]
    out = [f"### {_title(c['tag'])}", "", f"`{a['scenario']}` against `{b['scenario']}`: "
           f"{c['samples']} samples (seed {c['seed']}), each run on both scenarios, which differ "
           f"in {diff}; {w['algorithm']} from {w['start']:g} to {w['stop']:g} s.", "",
           "| controller | violated | share | one-sided 95 % bound | stopped early "
           "| margin mm: min | 1 % | 5 % | median | max | worst sample |",
           "|---|---:|---:|---|---:|---:|---:|---:|---:|---:|---|"]
    for s in (a, b):
        v, q = s["bound"]["violations"], s["margin_mm"]["quantiles"]
        worst = s["worst"]
        wtext = "-" if worst is None else f"{worst['sample']} (`--replay {worst['sample']}`)"
        out.append(f"| {s['scenario']} | {v['k']}/{v['n']} | {_pct(v['share'])} "
                   f"| {_bounds_text(v)} | {s['failed']} | {_g(q['q0'], 6)} | {_g(q['q1'], 6)} "
                   f"| {_g(q['q5'], 6)} | {_g(q['q50'], 6)} | {_g(q['q100'], 6)} | {wtext} |")
    out.append("")
    only_b, both = len(c["violated_by_b_only"]), len(c["violated_by_both"])
    only_a = len(c["violated_by_a_only"])
    out.append(f"On the same samples: {only_b} violated without the constraints only, "
               f"{both} with and without, {only_a} with the constraints only.")
    top = c["most_influential_margin"]
    if top:
        rho = [s["rank_correlation_margin"].get(top) for s in (a, b)]
        out.append(f"The margin depends most on `{top}` (Spearman "
                   + ", ".join(f"{s['scenario']}: {_g(r, 2)}" for s, r in zip((a, b), rho))
                   + ").")
    for r in c.get("replays", []):
        same = ("the same row as in the campaign, every column but wall_s" if not
                r["differs_from_campaign_row"] else "a row that differs from the campaign's "
                "in " + ", ".join(r["differs_from_campaign_row"]))
        out.append(f"The worst sample of `{r['scenario']}`, {r['sample']}, replayed alone "
                   f"(`pmlm campaign {a['scenario']} --replay {r['sample']}`): margin "
                   f"{_mm(r['margin'], 6)} mm, y_max {_mm(r['y_max'], 6)} mm, MAXE "
                   f"{_mm(r['maxe'])} mm, {r['steps']} steps: {same}.")
    split = c.get("split_by_f_max")
    if split:
        out += ["", f"Split by the push's peak against the controller's F_max = "
                f"{_g(split['F_max'])} N (the uncertainty rho is built for, eq 22):", "",
                "| controller | peak <= F_max: violated | bound | peak > F_max: violated "
                "| bound |", "|---|---:|---|---:|---|"]
        for grp in split["groups"]:
            cells = []
            for key in ("within", "beyond"):
                p = grp[key]
                cells += ["-", "-"] if p is None else [f"{p['k']}/{p['n']}", _bounds_text(p)]
            out.append(f"| {grp['scenario']} | " + " | ".join(cells) + " |")
    figs = c.get("figures", {})
    if figs:
        out.append("")
        for kind, path in sorted(figs.items()):
            out.append(f"![{c['tag']} {kind}]({path})")
    out += ["", f"Cost: {c['samples']} x 2 runs in {c['wall_time_s']:.0f} s wall with "
            f"{c['workers']} workers; mean wall per sample (as the workers saw it) "
            + ", ".join(f"{s['scenario']} {_g(s['sample_wall_s_mean'])} s "
                        f"({_g(s['steps_mean'], 4)} steps)" for s in (a, b)) + "."
            + _integrator_text(c.get("plant_integrator")), ""]
    return out


def _integrator_text(pi: dict[str, Any] | None) -> str:
    """How the plant integrated in the campaign's runs (older pages: not recorded)."""
    if not pi:
        return ""
    return (f" The plant integrated with {pi['integrator']} (tolerance {_g(pi['tolerance'])}, "
            f"sub-steps of at most h_int = {_g(pi['h_int'])} s).")


def _summary_sentences(data: dict[str, Any]) -> list[str]:
    """How far apart the two controllers and the reference's own gap are, from the data."""
    out = []
    gaps = {r["scenario"]: r.get("reference_gap") for r in data["runs"]}
    for c in data["comparisons"]:
        a, b = c["controllers"]
        va, vb = a["bound"]["violations"], b["bound"]["violations"]
        qa, qb = a["margin_mm"]["quantiles"], b["margin_mm"]["quantiles"]
        w = c["window"]
        text = (f"- **{_title(c['tag'])}** (over {w['start']:g}-{w['stop']:g} s): with the "
                f"constraints {va['k']} of {va['n']} "
                f"samples left the bound ({_bounds_text(va)} at 95 %); without them {vb['k']} "
                f"({_pct(vb['share'])}, {_bounds_text(vb)}), worst margin {_g(qb['q0'], 4)} mm.")
        gap = gaps.get(a["scenario"])
        if _ok(gap) and _ok(qa["q0"]) and _ok(qa["q100"]):
            over = gap * 1e3 - qa["q0"]
            text += (f" With the constraints the margin stayed within "
                     f"[{_g(qa['q0'], 6)}, {_g(qa['q100'], 6)}] mm, a spread of "
                     f"{(qa['q100'] - qa['q0']) * 1e3:.3g} um, against the reference's own "
                     f"gap of {_mm(gap, 3)} mm: y went at most {over * 1e3:.3g} um "
                     f"{'beyond' if over >= 0 else 'short of'} the reference's peak.")
        out.append(text)
    return out


def _refusal(error: str) -> str:
    """A failed run's error, short: the y the controller refused, else the first words."""
    import re

    m = re.search(r"y = ([-+0-9.eE]+) m is outside", error)
    if m:
        return f"diverged: the controller refused y = {float(m.group(1)):.4g} m"
    return error.split(" | ")[0][:120]


def _span(row: dict[str, Any]) -> str:
    """The final window of a run's ultimate error: ``over t = 1.92-2.4 s``."""
    return f"over t = {_g(row['final_window_start'], 4)}-{_g(row['t_end'], 4)} s"


def _gamma_notes(data: dict[str, Any]) -> list[str]:
    runs = [r for r in data["gamma"]["runs"] if _ok(r["margin"])]
    if not runs:
        return []
    lo = min(runs, key=lambda r: r["margin"])
    inside = all(r["completed"] and r["margin"] > 0 for r in data["gamma"]["runs"])
    ult = [r for r in runs if _ok(r["ultimate_error"])]
    text = (("Every run stayed inside" if inside else "Not every run stayed inside")
            + f": the smallest margin is {_mm(lo['margin'])} mm (gamma = {_g(lo['gamma'], 4)}). "
            "gamma scales the robust term and the error bound, not the constraint, which "
            "comes from the transformation.")
    if ult:
        a = min(ult, key=lambda r: r["ultimate_error"])
        b = max(ult, key=lambda r: r["ultimate_error"])
        text += (f" The ultimate error (max |e| {_span(a)}, the last 20 % of the run) ranges "
                 f"from {_mm(a['ultimate_error'])} mm (gamma = {_g(a['gamma'], 4)}) to "
                 f"{_mm(b['ultimate_error'])} mm (gamma = {_g(b['gamma'], 4)}).")
    first, last = runs[0], runs[-1]
    if _ok(first["h_stable_min"]) and _ok(last["h_stable_min"]):
        text += (f" The smallest h_stable goes from {_g(first['h_stable_min'])} s at gamma = "
                 f"{_g(first['gamma'], 4)} to {_g(last['h_stable_min'])} s at gamma = "
                 f"{_g(last['gamma'], 4)}: the step a fixed-step loop would need.")
    return [text, ""]


def _fmax_notes(data: dict[str, Any]) -> list[str]:
    within = {}
    beyond = {}
    f_max = None
    for c in data["comparisons"]:
        split = c.get("split_by_f_max")
        if not split:
            continue
        f_max = split["F_max"]
        for i, g in enumerate(split["groups"]):
            for store, key in ((within, "within"), (beyond, "beyond")):
                if g[key] is not None:
                    k, n = store.get(i, (0, 0))
                    store[i] = (k + g[key]["k"], n + g[key]["n"])
    if f_max is None:
        return []
    names = ("with the constraints", "without them")
    parts = [f"{names[i]}, {beyond.get(i, (0, 0))[0]} of the {beyond.get(i, (0, 0))[1]} "
             f"samples pushed beyond F_max and {within.get(i, (0, 0))[0]} of the "
             f"{within.get(i, (0, 0))[1]} pushed within it" for i in (0, 1)]
    return [f"**Pushes beyond F_max.** A push peaking above F_max = {_g(f_max)} N leaves the "
            "uncertainty set rho is built for: rho >= |Phi| (eq 22) can fail and the proof "
            "then says nothing. Over all the campaigns above, violations: "
            + "; ".join(parts) + " (the split tables give each pair with its bounds). With "
            "the constraints the bound is kept by the transformation, not by rho.", ""]


def _sampling_table(data: dict[str, Any]) -> list[str]:
    out = ["| fixed step s | completed | stopped at t s | y_max before it mm "
           "| min h_stable s | step / min h_stable | what happened |",
           "|---:|---|---:|---:|---:|---:|---|"]
    for r in data["sampling"]["runs"]:
        h = r["h_stable_min"]
        ratio = _g(r["step"] / h) if _ok(h) and h > 0 else "-"
        what = "ran to the end" if r["completed"] else _refusal(r["error"])
        out.append(f"| {_g(r['step'])} | {'yes' if r['completed'] else 'no'} "
                   f"| {_g(r['t_end'], 5)} | {_mm(r['y_max'], 3)} | {_g(h)} | {ratio} "
                   f"| {what} |")
    return out


def _gamma_table(data: dict[str, Any]) -> list[str]:
    out = ["| gamma | margin mm | MAXE mm | ultimate error mm | min h_stable s | R (eq 41/38) "
           "| d_bar (x) | d_bar in y, worst mm | rho >= abs(Phi) | eq (38) on the run |",
           "|---:|---:|---:|---:|---:|---:|---:|---:|---|---|"]
    for r in data["gamma"]["runs"]:
        g, a = r["guarantee"], r["assumptions"]
        out.append(f"| {_g(r['gamma'], 4)} | {_mm(r['margin'])} | {_mm(r['maxe'])} "
                   f"| {_mm(r['ultimate_error'])} | {_g(r['h_stable_min'])} | {_g(g['R'])} "
                   f"| {_g(g['d_bar'])} | {_mm(g['d_bar_y'], 1)} | {_yes(a['rho_bounds_phi'])} "
                   f"| {_yes(a['Vdot_bound_holds'])} |")
    return out


def render(data: dict[str, Any]) -> str:
    """docs/campaigns.md."""
    v = data["versions"]
    commit = data.get("commit")
    src = (f"commit {commit[:12]}" + (" with modified sources" if data.get("modified") else "")
           if commit else "an unrecorded commit")
    out = [
        "# Monte Carlo campaigns: the bound under stress, and how sure we are",
        "",
        "The paper claims that the constrained controller keeps the position y strictly "
        "inside (y_min, y_max) whatever the bounded uncertainty (Sec. III, eq 8-10), and "
        "that the tracking error is uniformly ultimately bounded (eq 38-43). A campaign runs "
        "a scenario many times over drawn uncertainty and says how many samples left the "
        "bound, with a one-sided 95 % upper bound on the probability that a drawn sample "
        "does; `--versus` runs the controller without the constraints on the same samples. "
        "The stress scenarios (`scenarios/stress_*.toml`) bring the reference within 1 mm "
        "and 0.2 mm of y_max = 101 mm and push the carriage toward the bound there.",
        "",
        f"This page is generated by `pmlm campaign-report` (pmlm_model {data['version']}, "
        f"{src}; fmpy {v.get('fmpy')}, pythonfmu {v.get('pythonfmu')}) from the numbers in "
        "`campaigns.json`; `tests/test_stress.py` checks that it is the rendering of that "
        "file. Everything it states about a result comes from those runs (the last "
        "section, \"Running on a cluster\", quotes one measurement made by hand).",
        "",
        "    pmlm campaign SCENARIO [--samples N] [--seed S] [--versus OTHER] [--workers W] "
        "[--scheduler ADDRESS] [--out DIR]",
        "    pmlm campaign SCENARIO --replay INDEX [--versus OTHER] [--out DIR]",
        "    pmlm sweep SCENARIO --param controller.gamma=0.1,0.3,1,3 [--param ...] "
        "[--settle T] [--workers W]",
        "    pmlm campaign-report [--samples N] [--other-samples M] [--workers W]",
        "",
        "`campaign` and `sweep` also take `--stop/--step/--algorithm/--set` (applied after "
        "the campaign window), `--fmu-dir`, `--fmus python|native` (the compiled FMUs, the "
        "same rows: [docs/fmus.md](fmus.md#compiled-fmus-no-python)), `--no-plots` and "
        "`--quiet`. Exit code 0: every "
        "sample (or grid point) of SCENARIO passed (completed, y strictly inside "
        "`checks.y_bounds`); 1: at least one did not (with `--versus`, the other scenario is "
        "the comparison and does not set the exit code); 2: bad input.",
        "",
        "## The stress scenarios, one run each",
        "",
        "Each reference in two files that differ only in `controller.constrained` (and the "
        "`versus` key of the constrained file's campaign): a sine 0.1 sin(t) or "
        "0.1008 sin(t) (omega = 1 rad/s, peak at 1.571 s, runs of 2.4 s) and a smooth step "
        "(kind 2) to 100 or 100.8 mm (arrival at 1.0 s, runs of 2 s). Two raised-cosine "
        "pushes of 3 N toward the bound, just before and at the peak; Table 1 with the "
        "paper's dM = 5 sin(0.01 t); a 2 mm initial error; the paper's simulation gains "
        "(Kp 100, Kv 10, S 1, gamma 0.6954), F_max = 1 N, dM_max = 5 kg. All of them run "
        f"{_algorithm_text(data)}, which is stable at any step: near the bound a fixed-step "
        "co-simulation is not (see \"Sampling\" below). `pmlm run scenarios/stress_...`:",
        "",
        *_runs_table(data),
        "",
        "## What is guaranteed",
        "",
        "**The constraint.** y = (L/pi) atan(x) + (y_max + y_min)/2 (eq 10) lies strictly "
        "inside (y_min, y_max) for every finite x. So with the constraints the bound holds "
        "for as long as the closed loop's solution exists, whatever the uncertainty; what "
        "the proof adds is that x stays finite (|delta| <= d(r), eq 40) when rho >= |Phi| "
        "(eq 22), i.e. the mass within m_n +- dM_max and the unmodelled force within F_max. "
        "The claim is a continuous-time one: a sampled controller has no such property (see "
        "\"Sampling\"). Without the constraints nothing keeps y inside: the error bound is "
        "then a bound on y - y_ref in metres.",
        "",
        "**The error bound** (`pmlm guarantee SCENARIO`, docs/design.md, "
        "\"Guarantee (eq 26-43)\"): "
        "the constants of eq (26)-(43) on the region of x the monolithic reference of each "
        "stress scenario visits (on the whole interval zeta_1 = 0 and no bound follows), "
        "d_bar = 1.1 d_ (eq 42), mapped to y by eq (10), beside the largest error measured "
        "over the last 20 % of the run and the proof's assumptions checked along it:",
        "",
        *_guarantee_table(data),
        "",
        *_guarantee_notes(data),
        "",
        "## What is measured",
        "",
        "Each pair below ran on the same samples (drawn from the constrained file's "
        "`[campaign]` table: mass, friction, ripple, push times, width and peak 0-4 N, "
        "initial position and velocity). A sample violates the bound when its margin "
        "min(y_max - max y, min y - y_min) is <= 0; the margin is taken over every "
        "macro step, not only the recorded ones. The bound on the violation probability p "
        "is the exact one-sided Clopper-Pearson bound at 95 % (with 0 of N: "
        "1 - 0.05^(1/N), about 3/N; with k > 0 of N the tables give both one-sided bounds, "
        "each at 95 %, together a 90 % interval): it covers the drawn distribution, not "
        "uncertainty outside the table. The margin quantiles are in mm; the histograms "
        "overlay both controllers on common bins (left) and show each on its own bins.",
        "",
    ]
    for c in data["comparisons"]:
        out += _comparison(c)
    out += ["## How far apart", "", *_summary_sentences(data), "",
            "The guarantee of eq (38)-(43) and the measurement differ by orders of magnitude "
            "(table above): the bound in y is a large part of the interval while the "
            "measured error with the constraints is a fraction of a millimetre. Near the "
            "bound the transformation "
            "makes the loop very stiff in y (the gain (pi/L)(1 + x^2) of eq 11 grows as the "
            "gap shrinks), and that, not the size of d_bar, is what keeps the margin.",
            "",
            "## Where the assumptions break",
            "",
            *_fmax_notes(data),
            f"**gamma small.** `{data['gamma']['scenario']}`, its nominal sample, with "
            f"`--set controller.gamma=...` ({_algorithms(data['gamma']['runs'])}); R, d_ and "
            "d_bar of eq (41)-(42) grow as 1/gamma, computed on each run's own region:",
            "",
            *_gamma_table(data),
            "",
            *_gamma_notes(data),
            f"**Sampling at h > h_stable.** `{data['sampling']['scenario']}`, its nominal "
            "sample, at fixed Gauss-Seidel steps (zero-order hold) instead of "
            f"{_algorithms(data['runs'])}. "
            "The controller reports `h_stable`, its estimate of the largest stable step at "
            "the current state (docs/design.md, \"Sampled-data stability near the bound\"); "
            "above it the sampled loop diverges, and the FMU refuses a y outside the "
            "interval:",
            "",
            *_sampling_table(data),
            "",
            "The proof is continuous-time; a zero-order hold adds tau(t_k) - tau(t), which "
            "is in neither Phi nor rho. The constraint of eq (10) holds for the "
            "continuous-time loop (and the implicit couplings, stable at any step), "
            "not for a digital controller sampling at a fixed rate near the bound.",
            "",
            ]
    out += _cost(data)
    out += [line.replace("{REPORT}", _report_command(data)) for line in STATIC]
    out += CLUSTER
    return "\n".join(out).rstrip() + "\n"


def _report_command(data: dict[str, Any]) -> str:
    """The command that made this page's numbers (sample counts from the data)."""

    n = {c["tag"]: c["samples"] for c in data["comparisons"]}
    main = sorted({v for k, v in n.items() if k in MAIN}) or [0]
    other = sorted({v for k, v in n.items() if k not in MAIN}) or [0]
    w = data["comparisons"][0]["workers"] if data["comparisons"] else 2
    return (f"pmlm campaign-report --samples {main[-1]} --other-samples {other[-1]} "
            f"--workers {w}   # this page")


def _cost(data: dict[str, Any]) -> list[str]:
    h, load = data["host"], data["load_average"]
    lines = ["## Cost", ""]
    for c in data["comparisons"]:
        a, b = c["controllers"]
        lines.append(f"- {c['tag'].replace('_', ' ')}: {c['samples']} samples x 2 controllers "
                     f"in {c['wall_time_s']:.0f} s wall ({c['workers']} workers), "
                     f"{c['wall_time_s'] / (2 * c['samples']):.2f} s per run.")
    lines += [
        "",
        f"A sample is one co-simulation. The host has {data.get('cores')} cores, shared "
        "with other work while these numbers were taken (1-minute load average "
        f"{load[0]} at the start, {load[1]} at the end). A plain Python loop of "
        f"{h['iterations']:,} iterations took {h['alone_s']} s alone and "
        f"{' and '.join(str(t) for t in h['two_together_s'])} s as two processes started "
        f"together: two workers gave {h['speedup_of_two']} times the throughput of one "
        "here. So the per-run times above are what a run costs on this host, not a "
        "scaling figure. With W free cores the wall time is about N x (cost of one "
        "sample) / W plus a few seconds to start the local cluster; for large campaigns "
        "`--scheduler` points at a cluster whose workers have cores of their own.",
        "",
        f"Total time to produce this page's numbers: {data['total_wall_time_s']} s.",
        "",
    ]
    return lines


STATIC = """## How a campaign runs

- **Sampling**: all samples are drawn up front in the client with
  `numpy.random.default_rng(seed)`, sample by sample, in the order of the
  `[campaign.vary]` table. Sample *i* takes the same draws whatever the number of
  samples or workers, so `--replay i` draws it alone. With `--versus` the samples are
  drawn once, from the first scenario's table and nominal values, and the same
  absolute values are set on both scenarios. Every run is deterministic, so the same
  seed gives the same table with 1, 2 or 20 workers (tests/test_campaign.py).
- **Execution**: a local cluster of W worker processes with one thread each
  (`--workers`, default 2), or an existing scheduler (`--scheduler tcp://host:8786`,
  see "Running on a cluster"). `--workers 0` runs in-process, without Dask (for
  debugging). A task is one `run_scenario` call; its FMUs are instantiated inside
  the worker, so no FMU instance crosses a process.
- **Failures**: a sample whose FMU fails is recorded with the FMU's message and
  counts as failed ("stopped early"), and so does a sample whose task raised. The
  campaign goes on. A sample whose worker died (killed, or ended by its nanny past
  its memory limit) is run again by the scheduler on another worker or the
  restarted one, so its row is an uninterrupted run's; only a sample that took its
  workers down as often as `distributed.scheduler.allowed-failures` allows (3 by
  default) is a failed row, its error saying so. A local worker is never paused for
  memory (`distributed.worker.memory.pause` off: a leak would hold it paused for
  ever); past its memory limit its nanny restarts it. See "Running on a cluster" for
  a lost scheduler. A sample that stopped early is not counted as a
  violation (its recorded margin may be positive), but it is not shown to stay inside
  either: campaign.json's `bound.not_shown_inside` counts both, with its own bound.
  The summary printed at the end says how many samples stopped with an error and
  gives the first one's (the column `error` of samples.csv has each).
- **Progress**: a tqdm bar (one tick per finished sample), shown only on a terminal
  and not when `CI` is set.
- **Checks**: the scenario's `y_bounds`. A campaign drops the `max_dy` check, which
  would need a monolithic reference solve per sample.

## Replaying one sample

    pmlm campaign scenarios/stress_sine_02mm_constrained.toml --replay 17

draws sample 17 alone (same seed, same table), runs it in this process through the
same `run_scenario` call, makes its row with the same function as a campaign task
(`result_row`, pmlm_model/campaign/tasks.py) and writes what `pmlm run` writes
(timeseries.csv, summary.json, junit.xml, plots) plus `sample.json`, the row, into
`results/<scenario>-replay-17/` (one folder per scenario with a versus). It prints the
row's numbers in the form a campaign prints its worst sample. tests/test_stress.py
replays a sample of a small campaign and compares every column but `wall_s`.

## The `[campaign]` table

`pmlm_model/cosim/scenario/scenario_file.py` accepts a `[campaign]` table and ignores it (`pmlm run`
behaves as before). `pmlm_model/campaign/spec.py` (`load_campaign`, `parse_campaign`)
reads it from the raw TOML and validates it against the scenario. Each error names
the key, as the scenario parser's errors do.

    [campaign]
    samples = 200                # default of --samples
    seed = 2024                  # default of --seed
    versus = "stress_sine_02mm_unconstrained"   # default of --versus: a scenario name
                                 # (looked up next to this file first) or a path
    start = 5.5                  # optional: the window each sample simulates
    stop = 8.2                   #   (default: [experiment])
    step = 1e-4                  # optional; also algorithm = "..."
    initial_state = "reference"  # y0, y_dot0 nominal = y_ref, y_ref_dot at start
                                 # ("scenario", the default: the file's y0, y_dot0)
    settle = 7.0                 # optional: ultimate_error = max |e| for t >= settle
                                 # (default: the last 20 % of the window, or the
                                 # scenario's checks.final_window, as pmlm run)

    [campaign.vary]              # "INSTANCE.PARAMETER" = one distribution, all uniform
    "plant.m" = { uniform = [0.7, 2.8] }          # absolute bounds
    "plant.fv" = { percent = 20 }                 # nominal * (1 +- 20 %)
    "plant.y0" = { offset = [-2e-3, 2e-3] }       # nominal + offset
    "disturbance.start_times" = { offset = [-0.2, 0.2] }   # each pulse time separately

Any real FMU parameter can be varied, plus the disturbance's `start_times`. The
nominal is the scenario's value, or else the FMU default. The Disturbance FMU has one
width and one amplitude for all its pulses, so a sample draws one width and one
amplitude, and a separate shift for each pulse time. The versus scenario must have
the same `y_bounds` and the varied instances; its own `[campaign]` table is not read.

## Outputs (`results/<scenario>-campaign/` or `-versus/` by default)

- `samples.csv`: one row per sample: every drawn parameter (pulse times as
  `disturbance.start_times[i]`), `abs_dev:KEY = |value - nominal|` for the `offset`
  parameters, and the results: `passed, completed, y_max, y_min, margin` (distance to
  the nearest bound, m; negative means violated), `maxe, rmse`, `ultimate_error` (max |e|
  over the final window, as `pmlm run` reports it: the last 20 % of the campaign window,
  or t >= settle; pmlm_model/analysis/metrics.py), `h_stable_min` (the smallest stable
  step the controller reported), `steps, wall_s, error`.
- `campaign.json`: the `window` every number covers (start and stop of the simulated
  span, `final_window_start` of the ultimate error), the counts (passed, violations with
  their indices, failures with their messages); `bound`: the violations and the samples
  not shown inside as k of N with the share and the one-sided 95 % Clopper-Pearson
  bounds; `margin_mm`: quantiles (0, 1, 5, 25, 50, 75, 95, 100 %) and a 30-bin histogram
  of the margin in mm; the worst margin with its sample and parameters; the quantiles of
  y_max, y_min, margin, MAXE, RMSE, ultimate_error, h_stable_min and steps; the Spearman
  rank correlation of MAXE and of the margin with every parameter and the most
  influential one; how many samples ran a fixed step above their `h_stable_min`; the
  wall time and the mean time per sample.
- `margin_hist.png` and `maxe_scatter.png` (MAXE against the most influential
  parameter by |Spearman|).
- `samples.csv` is written as the samples finish (each row appended and synced to
  disk at once), then sorted by sample at the end. SIGINT or SIGTERM (Ctrl-C also
  reaches local workers, which ignore it) stops the campaign after the samples
  finished by then: their rows stay, `campaign.json` covers those only (`samples` is
  their number n, `samples_requested`, `interrupted: true`; every statistic and bound
  is over the n finished), no plots, exit 1; a second signal exits 130 at once.
  `pmlm campaign --resume OUT` continues it (scenario, overrides, seed and sample
  count are recorded in OUT's `campaign.json`; `--samples` may raise the count): the
  finished rows are kept, the others run, and `samples.csv` ends as an uninterrupted
  run's with the same seed (but `wall_s`). It never mixes two campaigns in one
  folder: `campaign.json` also records the SHA-256 of the scenario as its samples run
  it (the file's content, overrides, window, `[campaign]` table) and of the FMUs, and
  `--resume` refuses (exit 2, naming it) a scenario file or FMUs that changed since,
  a `--step`, `--stop`, `--algorithm` or `--max-steps` other than the recorded one
  (the recorded value given again is accepted), and a `--samples` below the samples
  already finished.
- With `--versus`: one such folder per scenario, plus `versus.csv` (per sample the
  parameters, then `SCENARIO:margin`, `SCENARIO:y_max`, ... for both), `versus.json`
  (what differs between the two scenarios; per controller the bounds, quantiles,
  histogram on bins common to both, the worst sample and the command that replays it;
  the samples violated by one, the other or both; the parameter the margin depends on
  most over both controllers), `versus_margin_hist.png` and `versus_scatter.png`.

`pmlm sweep` writes `sweep.csv` (one row per grid point: the parameters, then the same
result columns), `sweep.json` (with `final_window_start`) and `sweep.png` (ultimate
error against the first
parameter, log-log, one line for each combination of the others). It also prints the
table. The paper experiment's scenarios carry a `[campaign]` table as well (a window of
5.5-8.2 s around the first peak and the first push; see the comments in
`scenarios/paper_exp_sine_constrained.toml`).

## Reproduce

    {REPORT}
    pmlm campaign stress_sine_02mm_constrained --workers 2              # one pair, 200
    pmlm campaign stress_sine_02mm_constrained --replay 0               # one sample
    pmlm guarantee stress_sine_02mm_constrained                         # the bound
    pmlm campaign paper_exp_sine_constrained --workers 2                # paper experiment
""".split("\n")

#: "Running on a cluster": the dask scheduler/worker set-up and what travels with a task.
CLUSTER = """## Running on a cluster

`--scheduler ADDRESS` runs the tasks on any `dask.distributed` cluster. The workers
share nothing with the client but the network: no file system, no checkout, no FMU
folder. Each worker needs pmlm-model installed (the same version: the client warns on
stderr about a worker with another one), nothing else. What a task needs travels
with it (`pmlm_model/campaign/tasks.py`):

- **The scenario, as data.** The client reads and validates the file; each task gets
  the `Scenario` object (a frozen dataclass, pickled) and its sample's `--set`
  overrides.
- **The FMUs, as bytes.** The client reads the four FMUs of the campaign's kind
  (`--fmus`, else the scenario's `fmus`; from `--fmu-dir`, else the user cache) into an
  `FmuBundle`, keyed by the SHA-256 of their content, and every task
  carries it (about 0.5 MB; at most two tasks per worker thread are in flight), so
  nothing a task needs lives only on a worker: a worker that dies and is restarted,
  or one that joins later, gets the FMUs with its next task. Each worker process
  writes them once into its own temporary folder (`TMPDIR`, removed when the
  process exits) and reuses them for all its tasks. A worker never
  builds FMUs and never reads the client's paths.
- **The results** come back as rows; the client writes every output file.

Start a cluster by hand (one scheduler, any number of workers; one thread per
worker process, one process per core):

    # the scheduler's machine
    dask scheduler --port 8786
    # each worker machine, with pmlm-model installed (pip install pmlm_model-*.whl)
    dask worker tcp://SCHEDULER-HOST:8786 --nworkers 2 --nthreads 1
    # the client, from any directory
    pmlm campaign paper_exp_sine_constrained --samples 200 --scheduler tcp://SCHEDULER-HOST:8786
    pmlm sweep paper_exp_sine_constrained --param controller.gamma=0.1,0.3,1,3 --stop 8 \\
        --settle 2 --scheduler tcp://SCHEDULER-HOST:8786

`dask scheduler` and `dask worker` are installed with `distributed`. If no worker has
joined yet, the client says so on stderr and waits. With the same seed the table is
the same as with a local cluster or `--workers 0`: every sample is drawn in the
client and every run is deterministic.

Before anything runs the client checks the address: nothing listening there, or an
address that is not one, is one line naming `--scheduler` and exit 2 at once (a
connect timeout of 5 s, not distributed's 30 s), and so is a worker that cannot
import pmlm-model or a module its tasks need, fmpy say (the line names the worker
and the import error). When workers
die the campaign goes on (see "Failures" above). When the scheduler itself goes
away, the client stops with one line, exit 1:

    pmlm: error: lost the scheduler tcp://HOST:8786: 3 of 10 samples finished, their rows
    are in OUT/samples.csv; continue with: pmlm campaign --resume OUT

`campaign.json` then summarises the finished samples (`interrupted: true`,
`stopped_by`), and `--resume OUT` (on a new scheduler, a local cluster or
`--workers 0`) runs the others to the table of an uninterrupted run.

`tests/test_cluster.py` checks this with a real `dask scheduler` and a real
`dask worker`, the worker started under `unshare -m` with an empty tmpfs mounted over
the client's working directory, its FMU folder, the scenario file, the FMU cache
and the checkout's `fmu_src/` and `scenarios/` (so it could not read them or build
FMUs); `samples.csv` equals the in-process run's, row for row, also with one of two
workers killed mid-run, with the only worker's process killed (its nanny restarts
it), and with a worker pushed past its memory limit (`dask worker --memory-limit`);
with the scheduler killed mid-run the one line above is printed and `--resume`
completes the table. Its
scheduler and workers die with the test run, however it ends (`tests/daemons.py`:
their own process groups, `PR_SET_PDEATHSIG`, and a watchdog). Measured by hand the
same way (the worker with `--nworkers 2`, the full 5.5-8.2 s window):

    pmlm campaign scenarios/paper_exp_sine_constrained.toml --samples 8 \\
        --scheduler tcp://127.0.0.1:PORT --fmu-dir FMUS --no-plots
    paper_exp_sine_constrained: 8 samples over 5.5-8.2 s, 8 passed, 0 bound violations, 0 failed;
    worst margin 5.967 mm (sample 7); MAXE median/max 0.330 / 0.464 mm

and `--workers 0` printed the same line; the two `samples.csv` are identical apart
from the `wall_s` column.
""".split("\n")
