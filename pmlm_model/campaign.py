"""Monte Carlo campaigns and controller-parameter sweeps on Dask (issue 7).

``pmlm campaign SCENARIO`` draws samples of the uncertain quantities declared in the
scenario's ``[campaign]`` table and runs each one as a co-simulation;
``pmlm sweep SCENARIO --param controller.gamma=0.1,0.3,1,3`` runs a grid over FMU
parameters. Both use the same task (:func:`run_one`: one scenario with ``--set``
style overrides -> one table row) on a local ``dask.distributed`` cluster (W worker
processes, one thread each), an existing scheduler, or in-process (``workers=0``).
Every task builds its own FMU instances from the FMU paths (``run_scenario``
extracts and instantiates them in the worker), so no FMU instance crosses a process.
With a remote scheduler the FMU paths must be readable by the workers.

The ``[campaign]`` table (docs/campaigns.md)::

    [campaign]
    samples = 200              # default of --samples
    seed = 1                   # default of --seed
    start = 5.0                # the window each sample simulates (default: [experiment])
    stop = 10.0
    step = 1e-4                # optional: the communication step / algorithm of the samples
    algorithm = "gauss-seidel"
    initial_state = "reference"  # "scenario" (default): y0, y_dot0 as in the file;
                                 # "reference": the reference's y_ref, y_ref_dot at start
    settle = 7.5               # ultimate error = max |e| for t >= settle (default: last half)

    [campaign.vary]            # "INSTANCE.PARAMETER" = one distribution (uniform draws)
    "plant.dm_amp" = { uniform = [-5.0, 5.0] }     # absolute bounds
    "plant.fv" = { percent = 20 }                  # nominal * (1 +- 20 %)
    "plant.y0" = { offset = [-5e-4, 5e-4] }        # nominal + offset
    "disturbance.start_times" = { offset = [-0.5, 0.5] }   # each pulse time on its own

The nominal of a parameter is the scenario's value, else the FMU's default. Samples
are drawn up front in the client with ``numpy.random.default_rng(seed)``, sample by
sample in the table's order: sample i is the same whatever the number of samples or
workers.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import sys
import time
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from .cosim.catalog import CONTROLLER, DISTURBANCE, FMU_TYPES, PLANT, TRAJECTORY
from .cosim.scenario import ALGORITHMS, Scenario, ScenarioError, load_scenario

DISTRIBUTIONS = ("uniform", "percent", "offset")
INITIAL_STATES = ("scenario", "reference")
QUANTILES = (0.0, 0.05, 0.5, 0.95, 1.0)
#: Columns of every result row after the sampled parameters.
RESULT_KEYS = ("passed", "completed", "y_max", "y_min", "margin", "maxe", "rmse",
               "ultimate_e", "h_stable_min", "steps", "wall_s", "error")


@dataclass(frozen=True)
class Vary:
    """One uncertain parameter: ``INSTANCE.PARAMETER`` and its distribution."""

    key: str
    kind: str  #: "uniform" | "percent" | "offset"
    lo: float
    hi: float


@dataclass(frozen=True)
class CampaignSpec:
    """The validated ``[campaign]`` table."""

    vary: tuple[Vary, ...]
    samples: int | None = None
    seed: int | None = None
    start: float | None = None
    stop: float | None = None
    step: float | None = None
    algorithm: str | None = None
    initial_state: str = "scenario"
    settle: float | None = None


# ---------------------------------------------------------------- the [campaign] table


def _num(src: str, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ScenarioError(src, key, "a finite number", value)
    return float(value)


def _int(src: str, key: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ScenarioError(src, key, f"an integer >= {minimum}", value)
    return value


def parse_campaign(table: Any, sc: Scenario, src: str) -> CampaignSpec:
    """Validate a ``[campaign]`` table against the scenario (ScenarioError)."""
    if not isinstance(table, dict):
        raise ScenarioError(src, "campaign", "a table", table)
    allowed = ("samples", "seed", "start", "stop", "step", "algorithm", "initial_state",
               "settle", "vary")
    for k in table:
        if k not in allowed:
            raise ScenarioError(src, f"campaign.{k}", f"one of the keys {', '.join(allowed)}")
    opts: dict[str, Any] = {}
    for k in ("start", "stop", "step", "settle"):
        if k in table:
            opts[k] = _num(src, f"campaign.{k}", table[k])
    if "step" in opts and not opts["step"] > 0:
        raise ScenarioError(src, "campaign.step", "a number > 0", opts["step"])
    if "samples" in table:
        opts["samples"] = _int(src, "campaign.samples", table["samples"], 1)
    if "seed" in table:
        opts["seed"] = _int(src, "campaign.seed", table["seed"], 0)
    if "algorithm" in table:
        if table["algorithm"] not in ALGORITHMS:
            raise ScenarioError(src, "campaign.algorithm", f"one of {', '.join(ALGORITHMS)}",
                                table["algorithm"])
        opts["algorithm"] = table["algorithm"]
    if "initial_state" in table:
        if table["initial_state"] not in INITIAL_STATES:
            raise ScenarioError(src, "campaign.initial_state",
                                f"one of {', '.join(INITIAL_STATES)}", table["initial_state"])
        if sc.instance_of(TRAJECTORY) is None or sc.instance_of(PLANT) is None:
            raise ScenarioError(src, "campaign.initial_state", "one plant and one trajectory")
        opts["initial_state"] = table["initial_state"]
    raw = table.get("vary", {})
    if not isinstance(raw, dict) or not raw:
        raise ScenarioError(src, "campaign.vary", 'a table "INSTANCE.PARAMETER" = {uniform = '
                            "[lo, hi]} | {percent = p} | {offset = [lo, hi]}", raw)
    vary = []
    for key, dist in raw.items():
        where = f"campaign.vary.{key}"
        inst, dot, pname = key.partition(".")
        if not dot or inst not in sc.fmus:
            raise ScenarioError(src, where, f"INSTANCE.PARAMETER, INSTANCE one of "
                                f"{', '.join(sc.fmus)}", key)
        ptype = FMU_TYPES[sc.fmus[inst].type].parameters.get(pname)
        if ptype not in (float, str):
            raise ScenarioError(src, where, f"a real parameter of {sc.fmus[inst].type}", pname)
        if not (isinstance(dist, dict) and len(dist) == 1 and next(iter(dist)) in DISTRIBUTIONS):
            raise ScenarioError(src, where, "one of {uniform = [lo, hi]}, {percent = p}, "
                                "{offset = [lo, hi]}", dist)
        kind, arg = next(iter(dist.items()))
        if kind == "percent":
            p = _num(src, f"{where}.percent", arg)
            if p < 0:
                raise ScenarioError(src, f"{where}.percent", "a number >= 0", p)
            lo, hi = -p / 100.0, p / 100.0
        else:
            if not (isinstance(arg, list) and len(arg) == 2):
                raise ScenarioError(src, f"{where}.{kind}", "[lo, hi]", arg)
            lo, hi = (_num(src, f"{where}.{kind}", a) for a in arg)
            if not lo <= hi:
                raise ScenarioError(src, f"{where}.{kind}", "lo <= hi", arg)
        vary.append(Vary(key, kind, lo, hi))
    return CampaignSpec(tuple(vary), **opts)


def load_campaign(path: str | Path) -> tuple[Scenario, CampaignSpec]:
    """The scenario of ``path`` and its validated ``[campaign]`` table."""
    from .cosim.scenario import tomllib

    sc = load_scenario(path)
    data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    if "campaign" not in data:
        raise ScenarioError(str(path), "campaign", "a [campaign] table (pmlm campaign)")
    return sc, parse_campaign(data["campaign"], sc, str(path))


# ---------------------------------------------------------------- sampling


def _defaults(type_name: str) -> dict[str, Any]:
    from .core import ControllerParams, PlantParams, PulseTrain, Reference

    cls = {PLANT: PlantParams, CONTROLLER: ControllerParams, TRAJECTORY: Reference,
           DISTURBANCE: PulseTrain}[type_name]
    obj = cls()
    out = {f.name: getattr(obj, f.name) for f in fields(cls) if f.init}
    if type_name == PLANT:
        out.update(y0=0.0, y_dot0=0.0)
    return out


def nominal(sc: Scenario, key: str) -> float | tuple[float, ...]:
    """The scenario's value of ``INSTANCE.PARAMETER`` (else the FMU default)."""
    from .core.disturbance import parse_times

    inst, _, pname = key.partition(".")
    f = sc.fmus[inst]
    value = f.parameters.get(pname, _defaults(f.type).get(pname))
    if isinstance(value, str):
        return parse_times(value)
    if isinstance(value, tuple):
        return tuple(float(v) for v in value)
    return float(value)


def campaign_scenario(sc: Scenario, spec: CampaignSpec) -> Scenario:
    """The scenario every sample starts from: the campaign's window and initial state.

    The ``max_dy`` check (against the monolithic reference) is dropped: a campaign
    checks the bounds; it does not solve a reference per sample.
    """
    ex = sc.experiment
    changes = {k: getattr(spec, k) for k in ("start", "stop", "step", "algorithm")
               if getattr(spec, k) is not None}
    ex = replace(ex, **changes)
    if not ex.stop > ex.start:
        raise ScenarioError(sc.source, "campaign.stop", f"a stop time > start = {ex.start}",
                            ex.stop)
    sc = replace(sc, experiment=ex, checks=replace(sc.checks, max_dy=None))
    if spec.initial_state == "reference":
        from .core import Reference

        traj, plant = sc.instance_of(TRAJECTORY), sc.instance_of(PLANT)
        ref = Reference(**sc.fmus[traj].parameters)
        y, yd, _ = ref.evaluate(ex.start)
        sc = sc.with_overrides([f"{plant}.y0={y!r}", f"{plant}.y_dot0={yd!r}"])
    return sc


def draw_samples(sc: Scenario, spec: CampaignSpec, n: int, seed: int) -> list[dict[str, Any]]:
    """``n`` samples (key -> float, or tuple of floats for pulse times), drawn up front."""
    rng = np.random.default_rng(seed)
    base = {v.key: nominal(sc, v.key) for v in spec.vary}
    out = []
    for _ in range(n):
        sample: dict[str, Any] = {}
        for v in spec.vary:
            nom = base[v.key]
            size = len(nom) if isinstance(nom, tuple) else 1
            u = rng.uniform(v.lo, v.hi, size=size)
            if v.kind == "uniform":
                vals = u
            elif v.kind == "percent":
                vals = np.asarray(nom, dtype=float) * (1.0 + u)
            else:
                vals = np.asarray(nom, dtype=float) + u
            sample[v.key] = tuple(float(x) for x in vals) if isinstance(nom, tuple) \
                else float(vals[0])
        out.append(sample)
    return out


def to_sets(sample: dict[str, Any]) -> list[str]:
    """A sample as ``Scenario.with_overrides`` set items."""
    out = []
    for k, v in sample.items():
        if isinstance(v, tuple):
            out.append(f'{k}="{", ".join(repr(float(t)) for t in v)}"')
        else:
            out.append(f"{k}={float(v)!r}")
    return out


def deviations(sample: dict[str, Any], sc: Scenario, spec: CampaignSpec) -> dict[str, float]:
    """``abs_dev:KEY`` = |value - nominal| of the ``offset`` parameters (table columns).

    An initial error or a pulse shift acts through its size, not its sign: a rank
    correlation with the signed value would miss it.
    """
    out: dict[str, float] = {}
    for v in spec.vary:
        if v.kind != "offset":
            continue
        nom = nominal(sc, v.key)
        dev = flatten({v.key: tuple(abs(a - b) for a, b in zip(sample[v.key], nom))
                       if isinstance(nom, tuple) else abs(sample[v.key] - nom)})
        out.update({f"abs_dev:{k}": x for k, x in dev.items()})
    return out


def flatten(sample: dict[str, Any]) -> dict[str, float]:
    """Table columns of a sample: pulse times become ``key[i]``."""
    out: dict[str, float] = {}
    for k, v in sample.items():
        if isinstance(v, tuple):
            out.update({f"{k}[{i}]": t for i, t in enumerate(v)})
        else:
            out[k] = v
    return out


# ---------------------------------------------------------------- one task


def _settle_time(sc: Scenario, settle: float | None) -> float:
    ex = sc.experiment
    return settle if settle is not None else ex.start + 0.5 * (ex.stop - ex.start)


def run_one(sets: list[str], sc: Scenario, fmu_paths: dict[str, str],
            settle: float | None = None) -> dict[str, Any]:
    """Run ``sc`` with the overrides ``sets``; one result row (never raises).

    Runs on a Dask worker: ``run_scenario`` extracts the FMUs and instantiates them
    in this process. ``ultimate_e`` is max |y - y_ref| for t >= settle (default: the
    last half of the run); ``margin`` the distance of y to the nearest bound (m,
    negative = violated).
    """
    wall = time.perf_counter()
    row: dict[str, Any] = {k: math.nan for k in RESULT_KEYS}
    row.update(passed=False, completed=False, steps=0, error="")
    try:
        from .cosim.master import run_scenario

        s = sc.with_overrides(sets)
        res = run_scenario(s, {k: Path(p) for k, p in fmu_paths.items()}, progress=False)
        row.update(passed=bool(res.passed), completed=bool(res.completed), steps=int(res.steps),
                   error="" if res.error is None else str(res.error))
        m = res.metrics
        if m is not None:
            row.update(y_max=m.y_max, y_min=m.y_min, maxe=m.maxe, rmse=m.rmse)
            if s.checks.y_bounds is not None:
                lo, hi = s.checks.y_bounds
                row["margin"] = min(hi - m.y_max, m.y_min - lo)
            y, yr = res.columns.get(s.checks.signal), res.columns.get(s.checks.reference)
            sel = res.time >= _settle_time(s, settle) - 1e-12
            if y is not None and yr is not None and np.any(sel) and res.completed:
                row["ultimate_e"] = float(np.max(np.abs(y[sel] - yr[sel])))
        ctrl = s.instance_of(CONTROLLER)
        h = res.columns.get(f"{ctrl}.h_stable") if ctrl else None
        if h is not None and np.any(np.isfinite(h)):
            row["h_stable_min"] = float(np.nanmin(h))
    except Exception as exc:  # a sample that cannot even start is a failed sample
        row["error"] = f"{type(exc).__name__}: {exc}"
    row["wall_s"] = time.perf_counter() - wall
    return row


# ---------------------------------------------------------------- execution


def _show_progress(quiet: bool) -> bool:
    return not quiet and sys.stderr.isatty() and not os.environ.get("CI")


def execute(items: list[list[str]], sc: Scenario, fmu_paths: dict[str, str],
            workers: int = 2, scheduler: str | None = None, progress: bool = False,
            settle: float | None = None, desc: str = "samples") -> list[dict[str, Any]]:
    """Run every item (a set list); rows in the items' order.

    ``scheduler``: address of an existing dask.distributed scheduler; else a local
    cluster of ``workers`` processes with one thread each; ``workers=0`` runs
    in-process without Dask (debugging). A task that raised or whose worker died
    becomes a failed row with the error.
    """
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(items), desc=desc, unit="run", mininterval=0.5)
    try:
        if not scheduler and workers == 0:
            rows = []
            for it in items:
                rows.append(run_one(it, sc, fmu_paths, settle))
                if bar is not None:
                    bar.update(1)
            return rows
        import logging

        from distributed import Client, LocalCluster, as_completed

        if scheduler:
            cluster, client = None, Client(scheduler)
        else:
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=":0", silence_logs=logging.ERROR)
            client = Client(cluster)
        try:
            futures = client.map(run_one, items, sc=sc, fmu_paths=fmu_paths, settle=settle,
                                 pure=False)
            for _ in as_completed(futures):
                if bar is not None:
                    bar.update(1)
            rows = []
            for fut in futures:
                if fut.status == "finished":
                    rows.append(fut.result())
                else:
                    row = {k: math.nan for k in RESULT_KEYS}
                    row.update(passed=False, completed=False, steps=0,
                               error=f"task failed: {fut.exception()!r}")
                    rows.append(row)
            return rows
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    finally:
        if bar is not None:
            bar.close()


# ---------------------------------------------------------------- outputs


def _json(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _json(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json(v) for v in x]
    return x


def write_table(path: Path, rows: list[dict[str, Any]]) -> None:
    """A CSV with a header row; floats as repr (round-trip exact)."""
    import csv

    keys = list(rows[0]) if rows else []
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(keys)
        for r in rows:
            w.writerow([repr(v) if isinstance(v, float) else v for v in (r[k] for k in keys)])


def _quantiles(values: np.ndarray) -> dict[str, float | None]:
    v = values[np.isfinite(values)]
    if v.size == 0:
        return {f"q{int(q * 100)}": None for q in QUANTILES}
    return {f"q{int(q * 100)}": float(np.quantile(v, q)) for q in QUANTILES}


def rank_correlations(rows: list[dict[str, Any]], params: list[str],
                      metric: str = "maxe") -> dict[str, float | None]:
    """Spearman rank correlation of ``metric`` with every parameter (completed samples)."""
    from scipy.stats import spearmanr

    ok = [r for r in rows if r["completed"] and math.isfinite(r[metric])]
    out: dict[str, float | None] = {}
    for p in params:
        x = np.array([r[p] for r in ok], dtype=float)
        y = np.array([r[metric] for r in ok], dtype=float)
        if x.size < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
            out[p] = None
            continue
        rho = float(spearmanr(x, y).statistic)
        out[p] = rho if math.isfinite(rho) else None
    return out


def campaign_summary(sc: Scenario, spec: CampaignSpec, rows: list[dict[str, Any]],
                     params: list[str], seed: int, workers: int, scheduler: str | None,
                     wall: float) -> dict[str, Any]:
    """The content of campaign.json."""
    margins = np.array([r["margin"] for r in rows], dtype=float)
    violations = [i for i, r in enumerate(rows) if math.isfinite(r["margin"]) and r["margin"] <= 0]
    failed = [i for i, r in enumerate(rows) if not r["completed"]]
    worst = None
    if np.any(np.isfinite(margins)):
        i = int(np.nanargmin(margins))
        worst = {"margin": float(margins[i]), "sample": i,
                 "parameters": {p: rows[i][p] for p in params}, "error": rows[i]["error"]}
    corr = rank_correlations(rows, params)
    ranked = [p for p in params if corr[p] is not None]
    top = max(ranked, key=lambda p: abs(corr[p])) if ranked else None
    ex = sc.experiment
    h = np.array([r["h_stable_min"] for r in rows], dtype=float)
    return _json({
        "scenario": sc.name, "source": sc.source, "seed": seed, "samples": len(rows),
        "workers": 0 if scheduler else workers, "scheduler": scheduler,
        "window": {"start": ex.start, "stop": ex.stop, "step": ex.step,
                   "algorithm": ex.algorithm, "initial_state": spec.initial_state,
                   "settle": _settle_time(sc, spec.settle)},
        "y_bounds": list(sc.checks.y_bounds) if sc.checks.y_bounds else None,
        "vary": [{"key": v.key, "kind": v.kind, "lo": v.lo, "hi": v.hi} for v in spec.vary],
        "passed": sum(bool(r["passed"]) for r in rows),
        "violations": len(violations), "violating_samples": violations,
        "failed": len(failed),
        "failures": [{"sample": i, "error": rows[i]["error"]} for i in failed],
        "worst_margin": worst,
        "quantiles": {k: _quantiles(np.array([r[k] for r in rows], dtype=float))
                      for k in ("y_max", "y_min", "margin", "maxe", "rmse", "ultimate_e",
                                "h_stable_min", "steps")},
        "samples_step_above_h_stable": int(np.sum(np.isfinite(h) & (h < ex.step)))
        if ex.algorithm in ("gauss-seidel", "jacobi") else None,
        "rank_correlation_maxe": corr, "most_influential": top,
        "wall_time_s": wall,
        "sample_wall_s_mean": float(np.mean([r["wall_s"] for r in rows])) if rows else None,
    })


def _pyplot():
    from .cosim.plots import _pyplot as pyplot

    return pyplot()


def plot_campaign(rows: list[dict[str, Any]], summary: dict[str, Any], out: Path) -> list[Path]:
    """margin_hist.png and maxe_scatter.png."""
    plt = _pyplot()
    files = []
    m = np.array([r["margin"] for r in rows], dtype=float) * 1e3
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.hist(m[np.isfinite(m)], bins=30, color="tab:blue")
    ax.axvline(0.0, color="tab:red", lw=1.5, label="bound")
    ax.set_xlabel("margin to the nearest bound [mm] (< 0: violated)")
    ax.set_ylabel("samples")
    ax.set_title(f"{summary['scenario']}: {summary['violations']} violations, "
                 f"{summary['failed']} failed of {summary['samples']}", fontsize=9)
    ax.legend()
    fig.tight_layout()
    files.append(out / "margin_hist.png")
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)
    top = summary["most_influential"]
    if top is not None:
        fig, ax = plt.subplots(figsize=(6, 4))
        for label, sel, color in (
            ("inside", lambda r: r["completed"] and not r["margin"] <= 0, "tab:blue"),
            ("bound violated", lambda r: r["margin"] <= 0, "tab:red"),
            ("failed", lambda r: not r["completed"] and not r["margin"] <= 0, "black"),
        ):
            pts = [(r[top], r["maxe"] * 1e3) for r in rows if sel(r)]
            if pts:
                x, y = zip(*pts)
                ax.scatter(x, y, s=12, color=color, label=label)
        ax.set_xlabel(top)
        ax.set_ylabel("MAXE [mm]")
        rho = summary["rank_correlation_maxe"][top]
        ax.set_title(f"MAXE vs the most influential parameter (Spearman {rho:+.2f})",
                     fontsize=9)
        ax.legend()
        fig.tight_layout()
        files.append(out / "maxe_scatter.png")
        fig.savefig(files[-1], dpi=110)
        plt.close(fig)
    return files


def plot_sweep(rows: list[dict[str, Any]], keys: list[str], sc_name: str, out: Path) -> Path:
    """sweep.png: ultimate error against the first swept parameter, a line per other point."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    first, rest = keys[0], keys[1:]
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(tuple(r[k] for k in rest), []).append(r)
    for g, rs in groups.items():
        rs = sorted(rs, key=lambda r: r[first])
        label = ", ".join(f"{k}={v:g}" for k, v in zip(rest, g)) or None
        ax.plot([r[first] for r in rs], [r["ultimate_e"] * 1e3 for r in rs], "o-", label=label)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(first)
    ax.set_ylabel("ultimate error max |e| after the transient [mm]")
    ax.set_title(sc_name, fontsize=9)
    if rest:
        ax.legend(fontsize=7)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    path = out / "sweep.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# ---------------------------------------------------------------- commands


def _fmu_paths(args) -> dict[str, str]:
    from .build import ensure_fmus

    return {k: str(Path(p).resolve()) for k, p in ensure_fmus(args.fmu_dir).items()}


def _overridden(sc: Scenario, args) -> Scenario:
    return sc.with_overrides(args.set, args.step, args.stop, args.algorithm)


def cmd_campaign(args) -> int:
    """``pmlm campaign``: exit 0 if every sample passed, 1 otherwise, 2 on bad input."""
    from .cli import EXIT_BAD_INPUT, EXIT_FAIL, EXIT_OK, resolve

    try:
        sc0, spec = load_campaign(resolve(args.scenario))
        sc = _overridden(campaign_scenario(sc0, spec), args)
        if args.workers < 0:
            raise ScenarioError("command line", "--workers", "an integer >= 0", args.workers)
    except ScenarioError as exc:
        print(f"pmlm: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    n = args.samples or spec.samples or 100
    seed = args.seed if args.seed is not None else (spec.seed or 0)
    samples = draw_samples(sc, spec, n, seed)
    fmus = _fmu_paths(args)
    wall = time.perf_counter()
    rows_out = execute([to_sets(s) for s in samples], sc, fmus, args.workers, args.scheduler,
                       _show_progress(args.quiet), spec.settle, desc=sc.name)
    wall = time.perf_counter() - wall
    rows = [{"sample": i, **flatten(s), **deviations(s, sc, spec), **r}
            for i, (s, r) in enumerate(zip(samples, rows_out))]
    params = [k for k in rows[0] if k not in RESULT_KEYS and k != "sample"] if rows else []
    out = Path(args.out) if args.out else Path("results") / f"{sc.name}-campaign"
    out.mkdir(parents=True, exist_ok=True)
    write_table(out / "samples.csv", rows)
    summ = campaign_summary(sc, spec, rows, params, seed, args.workers, args.scheduler, wall)
    (out / "campaign.json").write_text(json.dumps(summ, indent=2) + "\n", encoding="utf-8")
    if not args.no_plots:
        plot_campaign(rows, summ, out)
    w = summ["worst_margin"]
    worst = f"{w['margin'] * 1e3:.3f} mm (sample {w['sample']})" if w else "n/a"
    q = summ["quantiles"]["maxe"]
    maxe = f"{q['q50'] * 1e3:.3f} / {q['q100'] * 1e3:.3f} mm" if q["q50"] is not None else "n/a"
    print(f"{sc.name}: {n} samples, {summ['passed']} passed, {summ['violations']} bound "
          f"violations, {summ['failed']} failed; worst margin {worst}; MAXE median/max {maxe}; "
          f"most influential: {summ['most_influential']}; {wall:.1f} s wall -> {out}")
    return EXIT_OK if summ["passed"] == n else EXIT_FAIL


def parse_grid(items: list[str]) -> dict[str, list[float]]:
    """``--param INSTANCE.PARAMETER=v1,v2,...`` items -> key -> values."""
    grid: dict[str, list[float]] = {}
    for item in items:
        key, sep, text = item.partition("=")
        try:
            values = [float(v) for v in text.split(",") if v.strip()]
        except ValueError:
            values = []
        if not sep or "." not in key or not values:
            raise ScenarioError("command line", f"--param {item}",
                                "INSTANCE.PARAMETER=v1,v2,... (numbers)")
        grid[key.strip()] = values
    return grid


def cmd_sweep(args) -> int:
    """``pmlm sweep``: exit 0 if every grid point passed, 1 otherwise, 2 on bad input."""
    from .cli import EXIT_BAD_INPUT, EXIT_FAIL, EXIT_OK, resolve

    try:
        sc = _overridden(load_scenario(resolve(args.scenario)), args)
        sc = replace(sc, checks=replace(sc.checks, max_dy=None))
        grid = parse_grid(args.param)
        if not grid:
            raise ScenarioError("command line", "--param", "at least one INSTANCE.PARAMETER=...")
        keys = list(grid)
        points = [dict(zip(keys, vals)) for vals in itertools.product(*grid.values())]
        for p in points[:1]:  # validate the keys before starting workers
            sc.with_overrides(to_sets(p))
    except ScenarioError as exc:
        print(f"pmlm: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    fmus = _fmu_paths(args)
    wall = time.perf_counter()
    rows_out = execute([to_sets(p) for p in points], sc, fmus, args.workers, args.scheduler,
                       _show_progress(args.quiet), args.settle, desc=f"{sc.name} sweep")
    wall = time.perf_counter() - wall
    rows = [{**p, **r} for p, r in zip(points, rows_out)]
    out = Path(args.out) if args.out else Path("results") / f"{sc.name}-sweep"
    out.mkdir(parents=True, exist_ok=True)
    write_table(out / "sweep.csv", rows)
    settle = _settle_time(sc, args.settle)
    ex = sc.experiment
    (out / "sweep.json").write_text(json.dumps(_json({
        "scenario": sc.name, "source": sc.source, "grid": grid, "settle": settle,
        "experiment": {"start": ex.start, "stop": ex.stop, "step": ex.step,
                       "algorithm": ex.algorithm},
        "points": rows, "wall_time_s": wall}), indent=2) + "\n", encoding="utf-8")
    if not args.no_plots:
        plot_sweep([r for r in rows if math.isfinite(r["ultimate_e"])] or rows, keys, sc.name, out)
    print(f"{sc.name}: ultimate error = max |e| for t >= {settle:g} s ({ex.algorithm}, "
          f"step {ex.step:g} s)")
    print("  ".join(f"{k:>18s}" for k in keys) + f"  {'ult. e mm':>10s} {'MAXE mm':>9s} "
          f"{'RMSE mm':>9s} {'y_max mm':>9s} {'y_min mm':>9s}  error")
    for r in rows:
        print("  ".join(f"{r[k]:18g}" for k in keys)
              + f"  {r['ultimate_e'] * 1e3:10.4f} {r['maxe'] * 1e3:9.4f} {r['rmse'] * 1e3:9.4f} "
              f"{r['y_max'] * 1e3:9.3f} {r['y_min'] * 1e3:9.3f}  {r['error'][:80]}")
    print(f"{len(rows)} points, {wall:.1f} s wall -> {out}")
    return EXIT_OK if all(r["passed"] for r in rows) else EXIT_FAIL
