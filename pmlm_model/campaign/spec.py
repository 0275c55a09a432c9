"""The [campaign] table of a scenario: its schema, nominal values and the samples."""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..cosim.algorithms.registry import check_name
from ..cosim.errors import OptionError
from ..cosim.scenario.fmu_types import CONTROLLER, DISTURBANCE, FMU_TYPES, PLANT, TRAJECTORY
from ..cosim.scenario.scenario_file import Scenario, ScenarioError, load_scenario
from ..cosim.scenario.value_checks import integer, number

DISTRIBUTIONS = ("uniform", "percent", "offset")


INITIAL_STATES = ("scenario", "reference")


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
    versus: str | None = None  #: another scenario run on the same samples


def parse_campaign(table: Any, sc: Scenario, src: str) -> CampaignSpec:
    """Validate a ``[campaign]`` table against the scenario (ScenarioError)."""
    if not isinstance(table, dict):
        raise ScenarioError(src, "campaign", "a table", table)
    allowed = ("samples", "seed", "start", "stop", "step", "algorithm", "initial_state",
               "settle", "versus", "vary")
    for k in table:
        if k not in allowed:
            raise ScenarioError(src, f"campaign.{k}", f"one of the keys {', '.join(allowed)}")
    opts: dict[str, Any] = {}
    for k in ("start", "stop", "step", "settle"):
        if k in table:
            opts[k] = number(src, f"campaign.{k}", table[k])
    if "step" in opts and not opts["step"] > 0:
        raise ScenarioError(src, "campaign.step", "a number > 0", opts["step"])
    if "samples" in table:
        opts["samples"] = integer(src, "campaign.samples", table["samples"], 1)
    if "seed" in table:
        opts["seed"] = integer(src, "campaign.seed", table["seed"], 0)
    if "algorithm" in table:
        opts["algorithm"] = check_name(src, "campaign.algorithm", table["algorithm"]).name
    if "initial_state" in table:
        if table["initial_state"] not in INITIAL_STATES:
            raise ScenarioError(src, "campaign.initial_state",
                                f"one of {', '.join(INITIAL_STATES)}", table["initial_state"])
        if sc.instance_of(TRAJECTORY) is None or sc.instance_of(PLANT) is None:
            raise ScenarioError(src, "campaign.initial_state", "one plant and one trajectory")
        opts["initial_state"] = table["initial_state"]
    if "versus" in table:
        if not (isinstance(table["versus"], str) and table["versus"].strip()):
            raise ScenarioError(src, "campaign.versus", "the name or path of a scenario",
                                table["versus"])
        opts["versus"] = table["versus"].strip()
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
            p = number(src, f"{where}.percent", arg)
            if p < 0:
                raise ScenarioError(src, f"{where}.percent", "a number >= 0", p)
            lo, hi = -p / 100.0, p / 100.0
        else:
            if not (isinstance(arg, list) and len(arg) == 2):
                raise ScenarioError(src, f"{where}.{kind}", "[lo, hi]", arg)
            lo, hi = (number(src, f"{where}.{kind}", a) for a in arg)
            if not lo <= hi:
                raise ScenarioError(src, f"{where}.{kind}", "lo <= hi", arg)
        vary.append(Vary(key, kind, lo, hi))
    return CampaignSpec(tuple(vary), **opts)


def load_campaign(path: str | Path) -> tuple[Scenario, CampaignSpec]:
    """The scenario of ``path`` and its validated ``[campaign]`` table."""
    from ..cosim.scenario.bounded_read import read_toml

    sc = load_scenario(path)
    data = read_toml(path, str(path))
    if "campaign" not in data:
        raise ScenarioError(str(path), "campaign", "a [campaign] table (pmlm campaign)")
    return sc, parse_campaign(data["campaign"], sc, str(path))


def versus_path(primary: str | Path, name: str) -> Path:
    """The scenario ``name`` of a ``versus`` key or option: a path (relative to the
    primary scenario's folder if it exists there), else a name looked up first in
    that folder, then as ``pmlm run`` does (ScenarioError if found nowhere)."""
    from ..cosim.scenario.scenario_file import resolve_scenario

    p = Path(name)
    here = Path(primary).parent / (p if p.suffix == ".toml" else f"{name}.toml")
    if not p.is_absolute() and here.is_file():
        return here
    return resolve_scenario(name)


def load_versus(primary: Scenario, spec: CampaignSpec, path: str | Path,
                first: dict[str, Any] | None = None) -> Scenario:
    """The versus scenario, windowed like the primary (``campaign_scenario``).

    It needs the primary's bounds (the margins are compared) and must take the
    samples' overrides (``first``: one sample, validated here).
    """
    other = load_scenario(path)
    if other.checks.y_bounds != primary.checks.y_bounds:
        raise ScenarioError(str(path), "checks.y_bounds",
                            f"the bounds of {primary.name}: {primary.checks.y_bounds}",
                            other.checks.y_bounds)
    for v in spec.vary:
        inst = v.key.partition(".")[0]
        if inst not in other.fmus or other.fmus[inst].type != primary.fmus[inst].type:
            raise ScenarioError(str(path), f"campaign.vary.{v.key}",
                                f"an instance {inst} of type {primary.fmus[inst].type}")
    other = campaign_scenario(other, spec)
    if first is not None:
        check_sample(other, first)
    return other


def check_sample(sc: Scenario, sample: dict[str, Any]) -> None:
    """The keys and value types of a sample, as ``with_overrides`` checks them
    (ScenarioError); values the core cannot run together are that sample's failed row."""
    from ..cosim.scenario.load_checks import CombinationError

    try:
        sc.with_overrides(to_sets(sample))
    except CombinationError:
        pass


def scenario_differences(a: Scenario, b: Scenario) -> list[dict[str, Any]]:
    """What differs between two scenarios: FMU parameters and experiment fields."""
    out = []
    for inst in sorted(set(a.fmus) | set(b.fmus)):
        pa = a.fmus[inst].parameters if inst in a.fmus else {}
        pb = b.fmus[inst].parameters if inst in b.fmus else {}
        for k in sorted(set(pa) | set(pb)):
            if pa.get(k) != pb.get(k):
                out.append({"key": f"{inst}.{k}", "a": pa.get(k), "b": pb.get(k)})
    for f in fields(a.experiment):
        va, vb = getattr(a.experiment, f.name), getattr(b.experiment, f.name)
        if va != vb:
            out.append({"key": f"experiment.{f.name}", "a": va, "b": vb})
    return out


def _defaults(type_name: str) -> dict[str, Any]:
    from ..core import ControllerParams, PlantParams, PulseTrain, Trajectory

    cls = {PLANT: PlantParams, CONTROLLER: ControllerParams, TRAJECTORY: Trajectory,
           DISTURBANCE: PulseTrain}[type_name]
    obj = cls()
    out = {f.name: getattr(obj, f.name) for f in fields(cls) if f.init}
    if type_name == PLANT:
        out.update(y0=0.0, y_dot0=0.0)
    return out


def nominal(sc: Scenario, key: str) -> float | tuple[float, ...]:
    """The scenario's value of ``INSTANCE.PARAMETER`` (else the FMU default)."""
    from ..core.disturbance import parse_times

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
        from ..core import Trajectory

        traj, plant = sc.instance_of(TRAJECTORY), sc.instance_of(PLANT)
        ref = Trajectory(**sc.fmus[traj].parameters)
        y, yd, _ = ref.evaluate(ex.start)
        sc = sc.with_overrides([f"{plant}.y0={y!r}", f"{plant}.y_dot0={yd!r}"])
    return sc


def scenario_digest(sc: Scenario, spec: CampaignSpec) -> str:
    """SHA-256 of what defines a campaign's samples: the scenario as its samples run it
    (file content, overrides, window; not its path or memory budget) and the
    [campaign] table (not the defaults of --samples, --seed, --versus)."""
    import hashlib

    run = replace(sc, source="", experiment=replace(sc.experiment, max_memory=0.0))
    table = replace(spec, samples=None, seed=None, versus=None)
    return hashlib.sha256(repr((run, table)).encode()).hexdigest()


def draw_sample(sc: Scenario, spec: CampaignSpec, seed: int, index: int) -> dict[str, Any]:
    """Sample ``index`` alone, the same as ``draw_samples(sc, spec, n, seed)[index]``
    for every n > index."""
    if isinstance(index, bool) or not isinstance(index, int) or index < 0:
        raise OptionError("--replay", "a sample index >= 0", index)
    return draw_samples(sc, spec, index + 1, seed)[index]


def draw_samples(sc: Scenario, spec: CampaignSpec, n: int, seed: int) -> list[dict[str, Any]]:
    """``n`` samples (key -> float, or tuple of floats for pulse times), drawn up front.

    One generator, sample by sample in the table's order: sample i takes the same
    draws whatever n, so it is reproducible alone (``draw_sample``).
    """
    return list(itertools.islice(iter_samples(sc, spec, seed), n))


def iter_samples(sc: Scenario, spec: CampaignSpec, seed: int) -> Iterator[dict[str, Any]]:
    """The samples of ``draw_samples`` one at a time, without end (a campaign of any
    size draws sample i when it is about to run it)."""
    rng = np.random.default_rng(seed)
    base = {v.key: nominal(sc, v.key) for v in spec.vary}
    while True:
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
        yield sample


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


def ultimate_window_start(sc: Scenario, settle: float | None) -> float:
    """Where the final window of a sample's ultimate error starts (analysis/metrics.py,
    ``final_window_start``): ``settle`` if given, else the scenario's
    ``checks.final_window`` before the stop, else the last 20 % of the run."""
    from ..analysis.metrics import final_window_start

    ex = sc.experiment
    return final_window_start(np.array([ex.start, ex.stop]), sc.checks.final_window, settle)


def window_text(start: float, stop: float) -> str:
    """The time span a campaign's numbers cover, as printed: ``over 5.5-8.2 s``."""
    return f"over {start:g}-{stop:g} s"
