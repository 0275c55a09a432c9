"""``pmlm report``: run the paper's scenarios and write docs/reproduction.md.

The report is two steps: ``collect`` runs everything (co-simulation, monolithic
reference, the algorithm comparison and the fixed-step stability study) and
keeps every number in docs/reproduction.json plus the figures; ``render`` turns
that JSON into the markdown, deterministically, so the committed markdown can be
checked against the committed JSON without running anything again.
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

#: The paper's pairs (Sec. V): figure name -> (without, with) constraints.
PAIRS = {
    "sim_step": ("paper_sim_step_unconstrained", "paper_sim_step_constrained"),
    "sim_sine": ("paper_sim_sine_unconstrained", "paper_sim_sine_constrained"),
    "exp_step": ("paper_exp_step_unconstrained", "paper_exp_step_constrained"),
    "exp_sine": ("paper_exp_sine_unconstrained", "paper_exp_sine_constrained"),
}
#: Scenarios whose explicit ("adaptive") and implicit runs are compared.
ALGORITHM_COMPARISON = ("paper_sim_step_constrained", "paper_sim_sine_constrained")
#: The variable-step algorithms compared on them.
COMPARED_ALGORITHMS = ("adaptive", "implicit", "implicit2")

#: Why what we measured differs from what the paper says, scenario by scenario.
EXPLAIN = {
    "paper_sim_step_unconstrained": (
        "No overshoot and no bound violation here, and far slower than 0.01 s: with S = 1 "
        "the error on the sliding surface ed + S e = 0 decays like exp(-S t), and the "
        "closed loop's slowest pole with Kp = 100, Kv = 10 and Table 1 is a few rad/s, so "
        "the baseline cannot settle in 0.01 s nor overshoot by 2.8 mm in this model. The "
        "paper's rho, solver and any actuator model are not given; its 0.01 s settling "
        "is not reachable with the printed gains and Table 1."),
    "paper_sim_step_constrained": (
        "Matches qualitatively: y rises to just below 100 mm and never reaches the bound. "
        "Settling (2 % band) takes longer than the paper's 0.15 s because the transformed "
        "error also decays at rate S = 1; near the bound a large error in x is a small "
        "error in y, so the last millimetre is slow."),
    "paper_sim_sine_unconstrained": (
        "The baseline tracks to within a fraction of a millimetre of the 100 mm peak, so it "
        "does not reach the paper's 102 mm nor leave the bounds: the same slow baseline as "
        "in the step case, and our nominal model compensates friction and ripple exactly "
        "(the plant equals the nominal model up to the mass variation)."),
    "paper_sim_sine_constrained": (
        "Matches: inside the bounds throughout and peak 100 mm. The initial 50 mm error "
        "decays more slowly than the paper's 0.2 s, for the same reason as in the step case "
        "(rate S = 1): the steady column (from 2 s on) still holds its tail. The ultimate "
        "error of this co-simulation (the second-order coupling implicit2) and of the "
        "monolithic reference are inside the paper's +-0.02 mm; the first-order implicit "
        "coupling at the same tolerance differs from the reference by more than that (max dy "
        "in the algorithm comparison below), hence the scenario file's limit of 0.05 mm."),
    "paper_exp_step_unconstrained": (
        "The paper's figure is measured on its rig; in this model the baseline with "
        "Kp = 120 behaves like the simulation case: no overshoot, slow approach."),
    "paper_exp_step_constrained": (
        "Inside the bounds and close to 100 mm, as on the rig; the rig's 0.8 s settling "
        "depends on its drive and sensor, which the model does not have."),
    "paper_exp_sine_unconstrained": (
        "The hand pushes are not specified in the paper; here they are raised-cosine pulses "
        "of 3 N and 0.2 s (scenario file), sized so that the baseline leaves the bounds as "
        "the paper reports. The steady error without pushes is far below the rig's "
        "+-0.93 mm: the model has no sensor noise, quantisation or unmodelled dynamics."),
    "paper_exp_sine_constrained": (
        "The same pushes (at 7, 9 and 11 s as in the paper) move the constrained loop far "
        "less, and y stays inside the bounds: the paper's claim holds. The errors are "
        "smaller than the rig's for the same reasons as without the constraint."),
}


def _steady_windows(sc: Any) -> tuple[tuple[float, float], tuple[float, float] | None]:
    """(steady window, disturbed window): after 2 s up to the first push, and after it."""
    from ..core.disturbance import parse_times
    from ..cosim.scenario.fmu_types import DISTURBANCE

    stop = sc.experiment.stop
    dist = sc.instance_of(DISTURBANCE)
    if dist is None:
        return (min(2.0, 0.5 * stop), stop), None
    first = min(parse_times(str(sc.fmus[dist].parameters.get("start_times", ""))) or (stop,))
    return (2.0, first), (first, stop)


def _window_maxe(t: np.ndarray, e: np.ndarray, w: tuple[float, float] | None) -> float | None:
    if w is None:
        return None
    sel = (t >= w[0]) & (t < w[1])
    return float(np.max(np.abs(e[sel]))) if sel.any() else None


def case_folders(work: Path, compare_algorithms: bool = True) -> dict[str, Any]:
    """The result folder of every case the report runs (``NAME-ALGORITHM`` in ``work``),
    claimed before anything runs (output_folder.py: a folder that is not pmlm output or that
    another pmlm process writes is refused, ScenarioError naming it). Release them."""
    from ..cosim.output.output_folder import OutputFolder
    from ..cosim.scenario.scenario_file import load_scenario, resolve_scenario

    names = [case_key(n, load_scenario(resolve_scenario(n)).experiment.algorithm)
             for names in PAIRS.values() for n in names]
    if compare_algorithms:
        names += [case_key(n, alg) for n in ALGORITHM_COMPARISON for alg in COMPARED_ALGORITHMS]
    folders: dict[str, Any] = {}
    try:
        for n in dict.fromkeys(names):
            folders[n] = OutputFolder(work / n, "--work").claim()
    except BaseException:
        for f in folders.values():
            f.release()
        raise
    return folders


def case_key(name: str, algorithm: str) -> str:
    """The folder of a case below ``--work``: NAME-ALGORITHM as one path component
    (folder.file_name), so that a case stays inside ``--work`` whatever its name."""
    from ..cosim.output.output_folder import file_name

    return file_name(f"{name}-{algorithm}")


def run_case(name: str, fmus: dict[str, Path], work: Path, algorithm: str | None = None,
             reference: Any = None, folders: dict[str, Any] | None = None,
             progress: bool = False) -> tuple[dict[str, Any], Any, Any]:
    """Run one scenario (co-simulation + reference); (row of numbers, cosim, reference).
    Its files replace ``work/NAME-ALGORITHM`` whole (``folders``: those case_folders
    claimed; else it is claimed here). ``progress``: the co-simulation's step bar (on a
    terminal only, master.py)."""
    from ..cosim.output.output_folder import OutputFolder
    from ..cosim.output.run_files import write_outputs
    from ..cosim.run.checked_run import run_checked
    from ..cosim.run.reference_run import run_reference
    from ..cosim.scenario.scenario_file import load_scenario, resolve_scenario

    sc = load_scenario(resolve_scenario(name))
    if algorithm is not None:
        sc = sc.with_overrides([], None, None, algorithm)
    ref = reference if reference is not None else run_reference(sc)
    cos = run_checked(sc, fmus, progress=progress, reference=ref)
    key = case_key(name, sc.experiment.algorithm)
    folder = (folders or {}).get(key) or OutputFolder(work / key, "--work")
    try:
        with folder.write() as tmp:
            write_outputs(cos, tmp, marker=True)
    finally:
        if folder is not (folders or {}).get(key):
            folder.release()
    m = cos.metrics
    ch = sc.checks
    steady, disturbed = _steady_windows(sc)
    e = cos.columns[ch.signal] - cos.columns[ch.trajectory]
    row = {
        "scenario": name, "algorithm": sc.experiment.algorithm, "passed": cos.passed,
        "paper_says": sc.paper_says, "error": None if cos.error is None else str(cos.error),
        "steps": cos.steps, "wall_time_s": round(cos.wall_time_s, 2),
        "accepted_steps": cos.extra.get("accepted_steps"),
        "rejected_steps": cos.extra.get("rejected_steps"),
        "smallest_step": cos.extra.get("smallest_step"),
        "max_abs_dy": cos.extra.get("reference_max_abs_dy"),
        "reference_wall_time_s": round(ref.wall_time_s, 2),
        "reference_ultimate_error": (None if ref.metrics is None
                                     or not math.isfinite(ref.metrics.ultimate_error)
                                     else ref.metrics.ultimate_error),
        "metrics": None if m is None else {k: (None if not math.isfinite(v) else v)
                                           for k, v in m.as_dict().items()},
        "steady_window": list(steady), "steady_maxe": _window_maxe(cos.time, e, steady),
        "disturbed_maxe": _window_maxe(cos.time, e, disturbed),
        "checks": {c.name: c.passed for c in cos.checks},
    }
    return row, cos, ref


def _figure(pair: str, runs: dict[str, Any], path: Path) -> None:
    """Position (with bounds), tracking error and voltage of a pair, like Fig. 3-6, 9-14."""
    from ..cosim.output.plots import _pyplot

    plt = _pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(7.5, 7.5), sharex=True)
    without, with_ = PAIRS[pair]
    for name, label, style in ((without, "without constraints", "-"),
                               (with_, "with constraints", "-")):
        res = runs[name]
        ch = res.scenario.checks
        t, y, yr = res.time, res.columns[ch.signal], res.columns[ch.trajectory]
        axes[0].plot(t, y * 1e3, style, label=label, lw=1.0)
        axes[1].plot(t, (y - yr) * 1e3, style, label=label, lw=1.0)
        axes[2].plot(t, res.columns[ch.voltage], style, label=label, lw=1.0)
    axes[0].plot(t, yr * 1e3, "k--", lw=0.8, label="trajectory y_ref")
    for b in runs[with_].scenario.checks.y_bounds or ():
        axes[0].axhline(b * 1e3, color="r", lw=0.8, ls=":")
    axes[0].plot([], [], "r:", label="bounds +-101 mm")
    axes[0].set(ylabel="position y (mm)", title=f"{pair.replace('_', ' ')}: co-simulation")
    axes[1].set(ylabel="error y - y_ref (mm)")
    axes[2].set(ylabel="voltage v (V)", xlabel="time (s)")
    if max(float(np.nanmax(np.abs(runs[n].columns[runs[n].scenario.checks.voltage])))
           for n in PAIRS[pair]) > 1e3:
        axes[2].set_yscale("symlog", linthresh=100.0)
    for a in axes:
        a.grid(True, alpha=0.3)
        a.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def collect(docs: Path, work: Path, compare_algorithms: bool = True,
            stability: bool = True, log: Any = print, progress: bool = False) -> dict[str, Any]:
    """Run everything the report shows; figures go to docs/figures/. Returns the data.
    Each case's folder in ``work`` is claimed before anything runs (case_folders).
    ``progress``: a bar per co-simulation and for the stability study (cosim/engine/progress.py)."""
    folders = case_folders(work, compare_algorithms)
    try:
        return _collect(docs, work, compare_algorithms, stability, log, folders, progress)
    finally:
        for f in folders.values():
            f.release()


def _collect(docs: Path, work: Path, compare_algorithms: bool, stability: bool, log: Any,
             folders: dict[str, Any], progress: bool = False) -> dict[str, Any]:
    from .. import __version__
    from ..cosim.engine.results import versions
    from ..fmus.builder import ensure_fmus

    t0 = time.perf_counter()
    fmus = ensure_fmus()
    figs = docs / "figures"
    figs.mkdir(parents=True, exist_ok=True)
    rows, runs, refs = [], {}, {}
    for pair, names in PAIRS.items():
        for name in names:
            row, cos, ref = run_case(name, fmus, work, folders=folders, progress=progress)
            rows.append(row)
            runs[name], refs[name] = cos, ref
            log(f"{name}: {'PASS' if row['passed'] else 'FAIL'}, {row['steps']} steps, "
                f"{row['wall_time_s']} s, max |dy| {row['max_abs_dy']}")
        _figure(pair, runs, figs / f"{pair}.png")
    comparison = []
    if compare_algorithms:
        for name in ALGORITHM_COMPARISON:
            for alg in COMPARED_ALGORITHMS:
                row = next((r for r in rows if r["scenario"] == name and r["algorithm"] == alg),
                           None)
                if row is None:
                    row = run_case(name, fmus, work, alg, reference=refs[name],
                                   folders=folders, progress=progress)[0]
                comparison.append(row)
                log(f"{name} [{alg}]: {row['steps']} steps, {row['wall_time_s']} s")
    study = None
    if stability:
        from ..analysis.stability import GAPS, study_cases, study_markdown
        from ..cosim.engine.progress import Ticks

        with Ticks(study_cases(GAPS), "stability study", "case", quiet=not progress) as tick:
            study = study_markdown(GAPS, tick)
    return {
        "version": __version__, "versions": versions(), "scenarios": rows,
        "algorithm_comparison": comparison, "stability_study": study,
        "figures": {p: f"figures/{p}.png" for p in PAIRS},
        "total_wall_time_s": round(time.perf_counter() - t0, 1),
        "load_average_at_end": round(os.getloadavg()[0], 2), "cores": os.cpu_count(),
    }


def _mm(x: float | None, digits: int = 3) -> str:
    return "-" if x is None else f"{x * 1e3:.{digits}f}"


def _sci(x: float | None) -> str:
    return "-" if x is None else f"{x:.2g}"


def render(data: dict[str, Any]) -> str:
    """The markdown of the report, from collect()'s data (deterministic)."""
    v = data["versions"]
    out = [
        "# Reproduction of Zhen et al. (IEEE Access 2022) in co-simulation",
        "",
        "Generated by `pmlm report` (pmlm_model "
        f"{data['version']}, fmpy {v.get('fmpy')}, pythonfmu {v.get('pythonfmu')}); the numbers "
        "are in `reproduction.json`, and this page is rendered from them. Every scenario runs "
        "through the FMUs in the project's master with its own algorithm "
        "(`scenarios/*.toml`) and is compared with the monolithic continuous-time reference "
        "(scipy Radau, rtol 1e-8) of the same equations: max |dy| is the largest difference "
        "in y over the run. The paper's claims first: margin, the distance of y to the "
        "nearest bound (negative: crossed); ultimate error, max |e| over the last 20 % of the "
        "run (the same numbers `pmlm run` prints and writes to summary.json); settling time "
        "(2 % band). Steady error: max |e| from 2 s to the first push (or the end); "
        "disturbed: from the first push to the end.",
        "",
        "Model choices that the paper leaves open (all parameters; docs/design.md, \"Model "
        "and corrections\"): rho from "
        "dM_max = 5 kg and F_max = 1 N; ripple pitch 30 mm; sgn regularised with "
        "v_eps = 1e-4 m/s; viscous friction fv*yd outside the sign (the paper's eq 3 has it "
        "inside, which would make it push along the motion for yd < 0); the hand pushes of "
        "the experiments as 3 N raised-cosine pulses of 0.2 s. The experiment scenarios run "
        "the model, not the rig: what the rig adds (sensor noise, drive, unmodelled "
        "dynamics) is not here.",
        "",
        "| scenario | algorithm | passed | margin mm | ultimate mm | settling s | y_max mm "
        "| y_min mm | MAXE mm | RMSE mm | steady mm | disturbed mm | steps | wall s "
        "| max dy m |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in data["scenarios"]:
        m = r["metrics"] or {}
        ts = m.get("settling_time")
        out.append(
            f"| {r['scenario']} | {r['algorithm']} | {'yes' if r['passed'] else 'NO'} "
            f"| {_mm(m.get('bound_margin'))} | {_mm(m.get('ultimate_error'), 4)} "
            f"| {'-' if ts is None else f'{ts:.3f}'} "
            f"| {_mm(m.get('y_max'))} | {_mm(m.get('y_min'))} | {_mm(m.get('maxe'))} "
            f"| {_mm(m.get('rmse'))} | {_mm(r['steady_maxe'], 4)} | {_mm(r['disturbed_maxe'])} "
            f"| {r['steps']} | {r['wall_time_s']} | {_sci(r['max_abs_dy'])} |")
    out += ["", "## Scenario by scenario: the paper against what we measured", ""]
    for pair, names in PAIRS.items():
        out += [f"### {pair.replace('_', ' ')}", "", f"![{pair}]({data['figures'][pair]})", ""]
        for name in names:
            r = next(x for x in data["scenarios"] if x["scenario"] == name)
            m = r["metrics"] or {}
            verdict = "passes its checks" if r["passed"] else "fails its checks: " + ", ".join(
                k for k, ok in r["checks"].items() if not ok)
            margin, ult = m.get("bound_margin"), m.get("ultimate_error")
            kept = ("" if margin is None else f"bounds kept, margin {_mm(margin)} mm, "
                    if margin > 0 else f"bound crossed by {_mm(-margin)} mm, ")
            ref_ult = r.get("reference_ultimate_error")
            ultimate = "" if ult is None else (
                f"ultimate error {_mm(ult, 4)} mm (t >= {m['final_window_start']:.3g} s"
                + ("" if ref_ult is None else f"; the reference {_mm(ref_ult, 4)} mm") + "), ")
            out += [
                f"- **{name}**: paper: {r['paper_says']}. Measured: {kept}{ultimate}y in "
                f"[{_mm(m.get('y_min'), 2)}, {_mm(m.get('y_max'), 2)}] mm, steady error "
                f"{_mm(r['steady_maxe'], 4)} mm"
                + (f", disturbed {_mm(r['disturbed_maxe'])} mm" if r["disturbed_maxe"] else "")
                + f"; {verdict}. {EXPLAIN[name]}",
            ]
        out.append("")
    if data["algorithm_comparison"]:
        out += [
            "## Explicit variable steps against the implicit couplings",
            "",
            "All three are error-controlled with rollback (fmi2GetFMUstate/fmi2SetFMUstate), "
            "with the scenario's tolerances on the plant's y and y_dot (relative and "
            "absolute, scenario file). `adaptive` keeps the zero-order-hold coupling, "
            "estimates the error by step doubling and never steps beyond the controller's "
            "`h_stable`; `implicit` iterates the held controller output to its end-of-step "
            "value (a secant iteration with rollback), so its steps are not bounded by "
            "h_stable, and estimates the error from the difference between its explicit "
            "predictor and the converged step; `implicit2` ramps the controller output over "
            "the step where the FMUs can interpolate their inputs (second order) and holds "
            "it where the loop is stiff (docs/design.md, \"Co-simulation algorithms\").",
            "",
            "| scenario | algorithm | accepted | rejected | smallest step s | wall s "
            "| max dy m |",
            "|---|---|---:|---:|---:|---:|---:|",
        ]
        for r in data["algorithm_comparison"]:
            out.append(f"| {r['scenario']} | {r['algorithm']} | {r['accepted_steps']} "
                       f"| {r['rejected_steps']} | {_sci(r['smallest_step'])} "
                       f"| {r['wall_time_s']} | {_sci(r['max_abs_dy'])} |")
        out += ["", "Wall times depend on what else the machine runs (see the end of this "
                "page); the step counts are the load-independent comparison. The explicit "
                "steps stay below h_stable, microseconds near the bound, for as long as the "
                "trajectory stays there; the implicit ones are limited by accuracy only.",
                "", "The paper scenarios therefore use `implicit` or `implicit2` where the "
                "trajectory comes close to the bound; `paper_exp_sine_constrained` (peak 6 mm "
                "from the bound, h_stable >= 0.26 ms) and the unconstrained baselines run at a "
                "fixed 0.1 ms Gauss-Seidel step.", ""]
    if data["stability_study"]:
        out += [
            "## How close to the bound can a fixed-step loop go?",
            "",
            "Sine trajectories 0.1-gap sin(t/4) whose peak comes within `gap` of y_max, run "
            "from 1 s before the first peak to 0.5 s after it in the fixed-step "
            "zero-order-hold loop (`pmlm_model.analysis.sampled`, the same computation as a "
            "Gauss-Seidel co-simulation), the largest stable step found by bisection "
            "against the controller's estimate h_stable at the peak "
            "(`python benchmarks/stability_study.py` prints these tables):",
            "",
            data["stability_study"].rstrip(),
            "",
            "h_stable is a safe estimate (the measured limit is 1.2-3.2 times larger) and it "
            "tightens as the peak approaches the bound, where the derivative gain in y grows "
            "like (1 + x^2). Of the gaps tried, a digital controller at the paper's gains "
            "without a voltage limit holds a trajectory peaking 5 mm from the bound at 10 kHz "
            "and 10 mm at 1 kHz, and no closer; with a limit (v_max = 48 V or 300 V) it stays "
            "inside the bounds even 1 mm away, at the price of a larger tracking error while "
            "the voltage saturates.",
            "",
        ]
    load = data.get("load_average_at_end")
    out.append(f"Total time to produce this report: {data['total_wall_time_s']} s"
               + (f" (1-minute load average at the end {load} on {data.get('cores')} cores)."
                  if load is not None else "."))
    return "\n".join(out) + "\n"


def write_report(docs: Path, work: Path, **kwargs: Any) -> Path:
    """collect() + render(): docs/reproduction.json, docs/reproduction.md, docs/figures/."""
    data = collect(docs, work, **kwargs)
    (docs / "reproduction.json").write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")
    md = docs / "reproduction.md"
    md.write_text(render(data), encoding="utf-8")
    return md
