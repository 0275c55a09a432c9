"""The paper's boundedness guarantee, eq (26)-(43), evaluated for a scenario and a run.

The state of the analysis is delta = [e, ed] in the transformed coordinate x of
eq (8) (e = x - x_d, eq 18-19, 24). From the bounds of H(x) of eq (15)-(16) over a
region of x and of the plant's mass over the run, this module computes zeta_1,
zeta_2 (eq 27-32), zeta_3 (eq 39), R (eq 41), the uniform bound d(r) (eq 40), the
ultimate bound d_bar > d_ (eq 42) and the time T(d_bar, r) (eq 43); maps the bounds
back to the position error in y through eq (10); and compares them with what a
run (co-simulation or reference) measured, together with the assumptions the
proof rests on (eq 22, eq 17/36, the sampling step). Readings of the paper's
algebra are explained in docs/design.md ("Guarantee (eq 26-43)").

numpy and the core only: no fmpy.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..analysis.metrics import FINAL_FRACTION
from ..core import ControllerParams, PlantParams, friction_force, ripple_force, to_x, vel_to_x
from ..core.controller import damping, inertia

if TYPE_CHECKING:
    from ..analysis.monolithic import ClosedLoop
    from ..cosim.engine.results import RunResult
    from ..cosim.scenario.scenario_file import Scenario

#: d_bar = ULTIMATE_FACTOR * d_ (eq 42 asks d_bar > d_; T of eq 43 -> inf as d_bar -> d_).
ULTIMATE_FACTOR = 1.1
#: The measured ultimate error is taken over the last WINDOW_FRACTION of the run: the final
#: window of the run's own ultimate_error metric (analysis/metrics.py).
WINDOW_FRACTION = FINAL_FRACTION


# --- eq (15)-(16): H and C of the transformed model are core.controller's inertia and
# damping, evaluated with the gain g = dy/dx over x (arrays or numbers) ------------------

def dy_dx(x: Any, L: float, constrained: bool = True) -> Any:
    """g = dy/dx = L / (pi (1 + x^2)) of eq (10) over x (1 without the transformation)."""
    x = np.asarray(x, dtype=float)
    return L / (math.pi * (1.0 + x * x)) if constrained else np.ones_like(x)


def mass_range(
    plant: PlantParams, t_range: tuple[float, float] | None = None
) -> tuple[float, float]:
    """Exact range of m(t) = m + dm_amp sin(dm_freq t) over ``t_range`` (all t if None)."""
    m, a, w = plant.m, plant.dm_amp, plant.dm_freq
    if a == 0.0 or w == 0.0:
        return m, m
    if t_range is None:
        return m - abs(a), m + abs(a)
    t0, t1 = t_range
    phases = [w * t0, w * t1]
    k = math.ceil((w * t0 - math.pi / 2) / math.pi)
    while k * math.pi + math.pi / 2 < w * t1:  # interior extrema of sin
        phases.append(k * math.pi + math.pi / 2)
        k += 1
    values = [m + a * math.sin(p) for p in phases]
    return min(values), max(values)


def _abs_range(lo: float, hi: float) -> tuple[float, float]:
    """min and max of |x| over [lo, hi]."""
    near = 0.0 if lo <= 0.0 <= hi else min(abs(lo), abs(hi))
    return near, max(abs(lo), abs(hi))


# --- eq (27)-(32): the quadratic-form bounds of V ---------------------------------------

def lyapunov_bounds(H_min: float, H_max: float, Kp: float, Kv: float, S: float
                    ) -> tuple[float, float]:
    """(zeta_1, zeta_2): zeta_1 |delta|^2 <= V <= zeta_2 |delta|^2, eq (27)-(32).

    V = 1/2 delta^T Y(H) delta with Y(H) = [[H S^2 + Kp + S Kv, H S], [H S, H]] (eq 28, 31);
    V is nondecreasing in H, so zeta_1 = lambda_min(Y(H_min))/2, zeta_2 = lambda_max(Y(H_max))/2.
    lambda_min is taken as det/lambda_max (det Y = (Kp + S Kv) H), exact for small H.
    """
    K = Kp + S * Kv

    def eig(h: float) -> tuple[float, float]:
        a, b, c = h * S * S + K, h * S, h
        lam_max = 0.5 * (a + c) + math.hypot(0.5 * (a - c), b)
        return (K * h / lam_max if lam_max > 0.0 else 0.0), lam_max

    return 0.5 * eig(max(H_min, 0.0))[0], 0.5 * eig(H_max)[1]


def zeta3(cp: ControllerParams) -> float:
    """zeta_3 = min(lambda_min(Kv), lambda_min(S Kp)), eq (39)."""
    return min(cp.Kv, cp.S * cp.Kp)


def radius_eq41(gamma: float, z3: float) -> float:
    """R = 1/(2 gamma) sqrt(1/zeta_3), eq (41) as printed."""
    return 1.0 / (2.0 * gamma) * math.sqrt(1.0 / z3) if gamma > 0 and z3 > 0 else math.inf


def radius_eq38(gamma: float, z3: float) -> float:
    """R = sqrt(1/(4 gamma zeta_3)): where the right side of eq (38) changes sign."""
    return math.sqrt(1.0 / (4.0 * gamma * z3)) if gamma > 0 and z3 > 0 else math.inf


def uniform_bound(ratio: float, R: float, r: float) -> float:
    """d(r) of eq (40): sqrt(zeta_2/zeta_1) max(r, R)."""
    return ratio * max(r, R)


def ultimate_time(z1: float, z2: float, z3: float, gamma: float, d_bar: float, r: float
                  ) -> float:
    """T(d_bar, r) of eq (43); inf if the bound is void (zeta_1 = 0 or d_bar <= d_)."""
    if not (z1 > 0.0 and math.isfinite(d_bar)):
        return math.inf
    if r <= d_bar * math.sqrt(z1 / z2):
        return 0.0
    den = z3 * (z1 / z2) * d_bar * d_bar - 1.0 / (4.0 * gamma)
    if not den > 0.0:
        return math.inf
    return (z2 * r * r - (z1 * z1 / z2) * d_bar * d_bar) / den


# --- back to y through eq (10) ------------------------------------------------------------

def y_error_bound(x_ref: Any, d: float, L: float, constrained: bool = True) -> Any:
    """Largest |y - y_ref| for |x - x_ref| <= d, pointwise in x_ref (eq 10).

    (L/pi) max(atan(x_ref + d) - atan(x_ref), atan(x_ref) - atan(x_ref - d)), written with
    atan2 so that it keeps its precision near the bounds; d itself without the transformation.
    """
    xr = np.asarray(x_ref, dtype=float)
    if not constrained:
        return np.full_like(xr, d)
    if not math.isfinite(d):
        return L / math.pi * (0.5 * math.pi + np.abs(np.arctan(xr)))
    up = np.arctan2(d, 1.0 + xr * (xr + d))
    down = np.arctan2(d, 1.0 + xr * (xr - d))
    return L / math.pi * np.maximum(up, down)


def worst_y_error(x_range: tuple[float, float], d: float, L: float, constrained: bool = True
                  ) -> float:
    """max of y_error_bound over x_ref in x_range (each branch peaks at x_ref = -+d/2)."""
    lo, hi = x_range
    if not math.isfinite(d):
        return float(np.max(y_error_bound(np.array([lo, hi]), d, L, constrained)))
    pts = [min(max(-0.5 * d, lo), hi), min(max(0.5 * d, lo), hi)]
    return float(np.max(y_error_bound(np.array(pts), d, L, constrained)))


def linear_y_error(x_range: tuple[float, float], d: float, L: float, constrained: bool = True
                   ) -> float:
    """First-order worst case (L/pi) d / (1 + x^2) at the |x| nearest 0 (eq 11)."""
    if not constrained:
        return d
    near = _abs_range(*x_range)[0]
    return L / math.pi * d / (1.0 + near * near)


# --- the guarantee ------------------------------------------------------------------------

@dataclass(frozen=True)
class Guarantee:
    """The numbers of eq (26)-(43) for one region of x; lengths in x-units unless *_y (m)."""

    constrained: bool
    x_range: tuple[float, float]  #: region of x where H is bounded (eq 16)
    m_range: tuple[float, float]  #: range of the plant's mass (kg)
    H_min: float
    H_max: float
    C_min: float
    C_max: float
    zeta1: float  #: eq (29)
    zeta2: float  #: eq (32)
    zeta3: float  #: eq (39)
    R_eq41: float  #: eq (41) as printed
    R_eq38: float  #: the radius eq (38) implies
    R: float  #: the one used: max(R_eq41, R_eq38)
    ratio: float  #: sqrt(zeta_2 / zeta_1)
    d_min: float  #: d_ of eq (42)
    d_bar: float  #: the ultimate bound used (ULTIMATE_FACTOR * d_)
    r: float  #: |delta(t0)|
    d_r: float  #: d(r) of eq (40)
    T: float  #: T(d_bar, r) of eq (43), s
    L: float  #: y_max - y_min (m)
    d_bar_y: float  #: worst |y - y_ref| under d_bar over x_ref in x_range (m)
    d_bar_y_linear: float  #: first-order value (L/pi) d_bar/(1 + x^2) at the |x| nearest 0 (m)
    d_r_y: float  #: worst |y - y_ref| under d(r) over x_ref in x_range (m)
    x_op: float | None = None  #: operating point of the trajectory (x_ref), if given
    d_bar_y_op: float | None = None  #: |y - y_ref| bound under d_bar at x_op (m)
    d_bar_y_op_linear: float | None = None  #: first order (L/pi) d_bar/(1 + x_op^2) (m)

    @property
    def bounded(self) -> bool:
        """True if the bounds are finite (zeta_1 > 0: H bounded away from 0 on the region)."""
        return self.zeta1 > 0.0 and math.isfinite(self.d_bar)

    def as_dict(self) -> dict[str, Any]:
        """JSON-safe: infinities as the strings "inf"/"-inf", NaN as None."""
        return {**_json(asdict(self)), "bounded": self.bounded}


def _json(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        if math.isnan(v):
            return None
        return v if math.isfinite(v) else ("inf" if v > 0 else "-inf")
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def compute_guarantee(
    controller: ControllerParams,
    plant: PlantParams,
    x_range: tuple[float, float] | None = None,
    *,
    y_range: tuple[float, float] | None = None,
    t_range: tuple[float, float] | None = None,
    r: float = 0.0,
    x_op: float | None = None,
    ultimate_factor: float = ULTIMATE_FACTOR,
) -> Guarantee:
    """The guarantee of eq (26)-(43) with H bounded over ``x_range`` (eq 16).

    ``x_range`` (or ``y_range``, mapped by eq 8) is the region of x the state visits;
    neither means the whole interval (y_min, y_max), where inf H = 0 and the bound is
    void. Without the transformation H does not depend on the position and the
    region is ignored. The plant's true mass range comes from ``t_range`` (the whole
    sine of dM(t) if None); ``r`` = |delta(t0)|; ``x_op`` an operating point x_ref.
    """
    cp = controller
    con, L = cp.constrained, cp.L
    if x_range is None and y_range is not None:
        x_range = (_x_or_inf(y_range[0], cp), _x_or_inf(y_range[1], cp))
    if x_range is None:
        x_range = (-math.inf, math.inf)
    lo, hi = float(min(x_range)), float(max(x_range))
    m_lo, m_hi = mass_range(plant, t_range)
    near, far = _abs_range(lo, hi) if con else (0.0, 0.0)
    g_far, g_near = dy_dx(far, L, con), dy_dx(near, L, con)
    H_min = float(inertia(plant.R, m_lo, plant.kf, g_far)) if m_lo > 0 else 0.0
    H_max = float(inertia(plant.R, m_hi, plant.kf, g_near))
    C_min, C_max = float(damping(plant.ke, g_far)), float(damping(plant.ke, g_near))
    z1, z2 = lyapunov_bounds(H_min, H_max, cp.Kp, cp.Kv, cp.S)
    z3 = zeta3(cp)
    R41, R38 = radius_eq41(cp.gamma, z3), radius_eq38(cp.gamma, z3)
    R = max(R41, R38)
    ratio = math.sqrt(z2 / z1) if z1 > 0.0 else math.inf
    d_min = ratio * R
    d_bar = ultimate_factor * d_min
    d_r = uniform_bound(ratio, R, r)
    T = ultimate_time(z1, z2, z3, cp.gamma, d_bar, r)
    xr = (lo, hi)
    op = op1 = None
    if x_op is not None:
        op = float(y_error_bound(x_op, d_bar, L, con))
        op1 = linear_y_error((x_op, x_op), d_bar, L, con)
    return Guarantee(
        con, xr, (m_lo, m_hi), H_min, H_max, C_min, C_max, z1, z2, z3, R41, R38, R, ratio,
        d_min, d_bar, r, d_r, T, L, worst_y_error(xr, d_bar, L, con),
        linear_y_error(xr, d_bar, L, con), worst_y_error(xr, d_r, L, con), x_op, op, op1,
    )


def _x_or_inf(y: float, cp: ControllerParams) -> float:
    if not cp.constrained:
        return y
    if y <= cp.y_min:
        return -math.inf
    if y >= cp.y_max:
        return math.inf
    return to_x(y, cp.y_min, cp.y_max)


def invariant_region(
    controller: ControllerParams,
    plant: PlantParams,
    x_ref_range: tuple[float, float],
    *,
    r: float,
    t_range: tuple[float, float] | None = None,
    iterations: int = 500,
) -> Guarantee | None:
    """A region that contains x_ref +- d(r) computed on itself (an a-priori guarantee).

    Iterates region_k+1 = [min x_ref - d_k, max x_ref + d_k]; None if that grows without
    limit (d(r) grows with the region, as inf H ~ 1/x^2, eq 15).
    """
    lo, hi = x_ref_range
    d = 0.0
    for _ in range(iterations):
        g = compute_guarantee(controller, plant, (lo - d, hi + d), t_range=t_range, r=r)
        if not (g.bounded and math.isfinite(g.d_r)) or g.d_r > 1e9:
            return None
        if g.d_r <= d * (1.0 + 1e-12):
            return g
        d = g.d_r * (1.0 + 1e-9)
    return None


# --- a run against the guarantee ----------------------------------------------------------

def _columns(sc: Scenario) -> dict[str, str | None]:
    from ..cosim.scenario.fmu_types import CONTROLLER, DISTURBANCE, PLANT, TRAJECTORY

    names = {k: sc.instance_of(t) for k, t in (("plant", PLANT), ("ctrl", CONTROLLER),
                                                ("traj", TRAJECTORY), ("dist", DISTURBANCE))}
    return names


def _loop(sc: Scenario) -> ClosedLoop:
    from ..cosim.run.reference_run import closed_loop

    return closed_loop(sc)


def check_applicable(sc: Scenario) -> None:
    """ScenarioError, before anything runs, for a scenario the proof cannot take: the
    standard loop (one plant, controller, trajectory) and gamma > 0 (eq 38-43 divide
    by it)."""
    from ..cosim.errors import ScenarioError
    from ..cosim.scenario.fmu_types import CONTROLLER

    gamma = _loop(sc).controller.gamma
    if not gamma > 0.0:
        raise ScenarioError(sc.source, f"fmus.{sc.instance_of(CONTROLLER)}.parameters.gamma",
                            "a value > 0 for the guarantee (its bounds, eq 38-43, divide "
                            "by gamma)", gamma)


def run_signals(sc: Scenario, result: RunResult, loop: ClosedLoop | None = None
                ) -> dict[str, np.ndarray]:
    """delta = [e, ed] in x, e in y, rho, |Phi| (eq 23) and (1/2) dH/dt - C along a run."""
    loop = loop or _loop(sc)
    cp, p = loop.controller, loop.plant
    n = _columns(sc)
    c = result.columns

    def col(inst: str | None, var: str) -> np.ndarray:
        return np.asarray(c[f"{inst}.{var}"], dtype=float)

    t = np.asarray(result.time, dtype=float)
    y, yd = col(n["plant"], "y"), col(n["plant"], "y_dot")
    m_t = col(n["plant"], "m_actual")
    yr, yrd, yrdd = (col(n["traj"], v) for v in ("y_ref", "y_ref_dot", "y_ref_ddot"))
    x, xr = col(n["ctrl"], "x"), col(n["ctrl"], "x_ref")
    F_ext = col(n["dist"], "F_ext") if n["dist"] else np.zeros_like(t)
    con, L = cp.constrained, cp.L
    k = math.pi / L if con else 1.0
    q, qr = (1.0 + x * x, 1.0 + xr * xr) if con else (np.ones_like(t), np.ones_like(t))
    xd, xrd = k * q * yd, k * qr * yrd
    xrdd = k * (qr * yrdd + 2.0 * xr * xrd * yrd) if con else yrdd
    e, ed = x - xr, xd - xrd
    # Phi of eq (23) from the true and nominal H, C, F of eq (15)
    g = dy_dx(x, L, con)
    H, Hn = inertia(p.R, m_t, p.kf, g), inertia(cp.R_n, cp.m_n, cp.kf_n, g)
    C, Cn = damping(p.ke, g), damping(cp.ke_n, g)
    nom = cp.nominal
    d_n = np.array([friction_force(nom, v) + ripple_force(nom, s)
                    for v, s in zip(yd.tolist(), y.tolist())])
    d_true = col(n["plant"], "F_fric") + col(n["plant"], "F_ripple") - F_ext
    curv = (2.0 * x * xd * xd / q) if con else np.zeros_like(t)
    F = p.R / p.kf * d_true - H * curv
    Fn = cp.R_n / cp.kf_n * d_n - Hn * curv
    phi = -(H - Hn) * (xrdd - cp.S * ed) - (C - Cn) * (xrd - cp.S * e) - (F - Fn)
    # (1/2) dH/dt - C, which eq (17)/(36) take as 0
    m_dot = p.dm_amp * p.dm_freq * np.cos(p.dm_freq * t)
    H_dot = H * (m_dot / m_t - (2.0 * x * xd / q if con else 0.0))
    sv = ed + cp.S * e
    V = 0.5 * H * sv * sv + 0.5 * (cp.Kp + cp.S * cp.Kv) * e * e  # eq (26)
    return {
        "V": V, "V_dot": np.gradient(V, t) if t.size > 1 else np.zeros_like(t),
        "time": t, "e": e, "ed": ed, "norm": np.hypot(e, ed), "e_y": y - yr, "x": x,
        "x_ref": xr, "y_ref": yr, "rho": col(n["ctrl"], "rho"), "phi": np.abs(phi),
        "W": 0.5 * H_dot - C, "h_stable": col(n["ctrl"], "h_stable"), "F_ext": F_ext,
        "m": m_t,
    }


def _initial_norm(sc: Scenario, loop: ClosedLoop) -> float:
    """|delta(t0)| from the scenario's initial state and trajectory (eq 24)."""
    cp = loop.controller
    t0 = sc.experiment.start
    yr, yrd, _ = loop.trajectory.evaluate(t0)
    if not cp.constrained:
        return math.hypot(loop.y0 - yr, loop.y_dot0 - yrd)
    lo, hi = cp.y_min, cp.y_max
    x0, xr0 = to_x(loop.y0, lo, hi, "y0"), to_x(yr, lo, hi, "y_ref")
    return math.hypot(x0 - xr0, vel_to_x(x0, loop.y_dot0, lo, hi) - vel_to_x(xr0, yrd, lo, hi))


def guarantee_for_run(
    sc: Scenario,
    result: RunResult,
    *,
    window_fraction: float = WINDOW_FRACTION,
    ultimate_factor: float = ULTIMATE_FACTOR,
) -> dict[str, Any]:
    """The guarantee on the region a run visited and on the whole interval, beside the run.

    The measured ultimate error is the largest error over the last ``window_fraction``
    of the recorded run; the comparison with d_bar holds only if that window starts
    after t0 + T(d_bar, r) (``window_after_T``).
    """
    loop = _loop(sc)
    cp, p = loop.controller, loop.plant
    s = run_signals(sc, result, loop)
    ok = np.isfinite(s["norm"]) & np.isfinite(s["e_y"])
    if not ok.any():
        raise ValueError(f"{sc.name}: the run recorded no finite state")
    s = {k: v[ok] for k, v in s.items()}
    t = s["time"]
    t0, t1 = float(t[0]), float(t[-1])
    r = _initial_norm(sc, loop)
    x_vis = (float(s["x"].min()), float(s["x"].max()))
    x_op = float(s["x_ref"][-1])
    kw = dict(t_range=(t0, t1), r=r, x_op=x_op, ultimate_factor=ultimate_factor)
    g = compute_guarantee(cp, p, x_vis, **kw)
    whole = compute_guarantee(cp, p, None, **kw)
    t_win = t0 + (1.0 - window_fraction) * (t1 - t0)
    w = t >= t_win
    b_y = y_error_bound(s["x_ref"][w], g.d_bar, cp.L, cp.constrained)
    b_y_run = y_error_bound(s["x_ref"], g.d_r, cp.L, cp.constrained)
    meas_x, meas_y = float(s["norm"][w].max()), float(np.abs(s["e_y"][w]).max())
    run_x, run_y = float(s["norm"].max()), float(np.abs(s["e_y"]).max())
    # what the constraint alone allows: y in (y_min, y_max) means |e_y| < the distance from
    # y_ref to the farther bound (no limit without the constraint)
    if cp.constrained:
        y_ref_w = s["y_ref"][w]
        feasible = np.maximum(cp.y_max - y_ref_w, y_ref_w - cp.y_min)
    else:
        feasible = np.full(b_y.shape, math.inf)
    cover = b_y / feasible  # the share of what the constraint alone allows
    i_wide = int(np.argmin(cover))
    wide = bool(g.bounded and cover[i_wide] >= VACUOUS_SHARE)
    ratio_y = float(np.max(np.abs(s["e_y"][w]) / b_y)) if g.bounded else 0.0
    ratio_y_run = float(np.max(np.abs(s["e_y"]) / b_y_run)) if g.bounded else 0.0
    measured = {
        "window": [t_win, t1], "window_rule": f"last {window_fraction:.0%} of the run",
        "window_after_T": bool(t_win >= t0 + g.T),
        "max_norm_delta": meas_x, "max_abs_e_y": meas_y,
        "inside_ultimate": bool(meas_x <= g.d_bar), "ratio_ultimate": meas_x / g.d_bar,
        "margin_ultimate": g.d_bar - meas_x,
        "bound_y_window": [float(b_y.min()), float(b_y.max())],
        "inside_ultimate_y": bool(ratio_y <= 1.0), "ratio_ultimate_y": ratio_y,
        "bound_y_wider_than_feasible": wide,
        "least_share_of_feasible": float(cover[i_wide]),
        "least_share_at": {
            "t": float(t[w][i_wide]), "y_ref": float(s["y_ref"][w][i_wide]),
            "bound_y": float(b_y[i_wide]), "feasible_y": float(feasible[i_wide])},
        "margin_ultimate_y": float(np.min(b_y - np.abs(s["e_y"][w]))) if g.bounded else None,
        "max_norm_delta_run": run_x, "max_abs_e_y_run": run_y,
        "inside_uniform": bool(run_x <= g.d_r), "ratio_uniform": run_x / g.d_r,
        "inside_uniform_y": bool(ratio_y_run <= 1.0), "ratio_uniform_y": ratio_y_run,
    }
    W_max = float(s["W"].max())
    # eq (38) along the run, dV/dt by finite differences on the recorded samples
    v_excess = s["V_dot"] - (1.0 / (4.0 * cp.gamma) - g.zeta3 * s["norm"] ** 2)
    lo_m, hi_m = cp.m_n - cp.dM_max, cp.m_n + cp.dM_max
    excess = float((s["phi"] - s["rho"]).max())
    xr_lo, xr_hi = float(s["x_ref"].min()), float(s["x_ref"].max())
    need = (xr_lo - g.d_r, xr_hi + g.d_r)
    fixed = result.kind == "cosimulation" and result.algorithm in ("gauss-seidel", "jacobi")
    h_min = float(np.nanmin(s["h_stable"]))
    def at(values: np.ndarray) -> float:
        return float(t[int(np.nanargmax(values))])

    assumptions = {
        "rho_bounds_phi": bool(excess <= 0.0), "max_phi_minus_rho": excess,
        "t_max_phi_minus_rho": at(s["phi"] - s["rho"]), "t_max_W": at(s["W"]),
        "t_max_Vdot_minus_bound": at(v_excess), "t_max_abs_F_ext": at(np.abs(s["F_ext"])),
        "t_h_stable_min": at(-s["h_stable"]),
        "max_phi": float(s["phi"].max()), "max_rho": float(s["rho"].max()),
        "max_phi_over_rho": float(np.max(s["phi"] / np.maximum(s["rho"], 1e-300))),
        "mass_in_set": bool(lo_m <= g.m_range[0] and g.m_range[1] <= hi_m),
        "mass_set": [lo_m, hi_m], "max_abs_F_ext": float(np.abs(s["F_ext"]).max()),
        "F_max": cp.F_max,
        "max_W": W_max, "W_nonpositive": bool(W_max <= 0.0),
        "max_Vdot_minus_bound": float(v_excess.max()),
        "Vdot_bound_holds": bool(v_excess.max() <= 0.0),
        "zeta3_effective": g.zeta3 - max(W_max, 0.0) * (1.0 + cp.S * cp.S),
        "region_needed": list(need),
        "self_consistent": bool(g.bounded and (not cp.constrained or (
            x_vis[0] <= need[0] and need[1] <= x_vis[1]))),
        "h_stable_min": h_min, "step": result.step if fixed else None,
        "sampling_ok": (bool(result.step <= h_min) if fixed and result.step else None),
    }
    inv = invariant_region(cp, p, (xr_lo, xr_hi), r=r, t_range=(t0, t1))
    return {
        "scenario": sc.name, "kind": result.kind, "algorithm": result.algorithm,
        "completed": result.completed, "t_range": [t0, t1],
        "guarantee": g.as_dict(), "whole_interval": whole.as_dict(),
        "measured": _json(measured), "assumptions": _json(assumptions),
        "a_priori": None if inv is None else inv.as_dict(),
    }


# --- the table ----------------------------------------------------------------------------

def _f(v: Any, scale: float = 1.0, digits: int = 4) -> str:
    if v is None:
        return "-"
    if isinstance(v, str):
        return v
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_f(u, scale, digits) for u in v) + "]"
    return f"{v * scale:.{digits}g}"


_ROWS = (
    ("x range (region of eq 16)", "x_range", 1.0, "1"),
    ("mass range", "m_range", 1.0, "kg"),
    ("H min (eq 16)", "H_min", 1.0, "V s^2"),
    ("H max (eq 16)", "H_max", 1.0, "V s^2"),
    ("C min / max (eq 15)", ("C_min", "C_max"), 1.0, "V s"),
    ("zeta_1 (eq 29)", "zeta1", 1.0, ""),
    ("zeta_2 (eq 32)", "zeta2", 1.0, ""),
    ("zeta_3 (eq 39)", "zeta3", 1.0, ""),
    ("R eq 41 / eq 38 / used", ("R_eq41", "R_eq38", "R"), 1.0, "1"),
    ("sqrt(zeta_2/zeta_1)", "ratio", 1.0, ""),
    ("d_ (eq 42)", "d_min", 1.0, "1"),
    ("d_bar used", "d_bar", 1.0, "1"),
    ("r = |delta(t0)|", "r", 1.0, "1"),
    ("d(r) (eq 40)", "d_r", 1.0, "1"),
    ("T(d_bar, r) (eq 43)", "T", 1.0, "s"),
    ("d_bar in y, worst case", "d_bar_y", 1e3, "mm"),
    ("d_bar in y, first order", "d_bar_y_linear", 1e3, "mm"),
    ("x_op (final x_ref)", "x_op", 1.0, "1"),
    ("d_bar in y at x_op", "d_bar_y_op", 1e3, "mm"),
    ("d_bar in y at x_op, first order", "d_bar_y_op_linear", 1e3, "mm"),
    ("d(r) in y, worst case", "d_r_y", 1e3, "mm"),
)


def _table(rows: list[tuple[str, ...]]) -> list[str]:
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return ["  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows]


def render_table(data: dict[str, Any]) -> str:
    """Plain-text table of guarantee_for_run's dict (or of one Guarantee.as_dict())."""
    if "guarantee" not in data:
        data = {"guarantee": data}
    cols = [("visited region" if "measured" in data else "region", data["guarantee"])]
    if "whole_interval" in data:
        cols.append(("whole interval", data["whole_interval"]))
    if data.get("a_priori"):
        cols.append(("a-priori region", data["a_priori"]))
    lines = []
    if "scenario" in data:
        t0, t1 = data["t_range"]
        lines.append(f"guarantee of eq (26)-(43) for {data['scenario']} "
                     f"({data['kind']}, {data['algorithm']}, t = {t0:g} .. {t1:g} s)")
    rows = [("quantity", *(c[0] for c in cols), "unit")]
    for label, key, scale, unit in _ROWS:
        keys = key if isinstance(key, tuple) else (key,)
        cells = []
        for _, g in cols:
            vals = [g.get(k) for k in keys]
            cells.append(" / ".join(_f(v, scale) for v in vals))
        rows.append((label, *cells, unit))
    lines += _table(rows)
    m, a = data.get("measured"), data.get("assumptions")
    if m:
        g = data["guarantee"]
        lines.append("")
        w0, w1 = m["window"]
        lines.append(f"measured, {m['window_rule']} (t = {w0:g} .. {w1:g} s; "
                     f"after T: {_f(m['window_after_T'])})")
        lines += _table([
            ("quantity", "measured", "bound", "inside", "measured/bound"),
            ("max |delta| (x)", _f(m["max_norm_delta"]), _f(g["d_bar"]),
             _f(m["inside_ultimate"]), _f(m["ratio_ultimate"], digits=3)),
            ("max |e| (y, mm)", _f(m["max_abs_e_y"], 1e3),
             _f(m["bound_y_window"], 1e3), _f(m["inside_ultimate_y"]),
             _f(m["ratio_ultimate_y"], digits=3)),
            ("whole run |delta| (x)", _f(m["max_norm_delta_run"]), _f(g["d_r"]),
             _f(m["inside_uniform"]), _f(m["ratio_uniform"], digits=3)),
            ("whole run |e| (y, mm)", _f(m["max_abs_e_y_run"], 1e3), _f(g["d_r_y"], 1e3),
             _f(m["inside_uniform_y"]), _f(m["ratio_uniform_y"], digits=3)),
        ])
    if a:
        lines.append("")
        lines.append("assumptions of the proof along the run")
        step = "-" if a["step"] is None else _f(a["step"])
        lines += _table([
            ("assumption", "value", "holds"),
            ("rho >= |Phi| (eq 22): max |Phi| - rho", _f(a["max_phi_minus_rho"]),
             _f(a["rho_bounds_phi"])),
            ("mass in m_n +- dM_max", f"{_f(data['guarantee']['m_range'])} in "
             f"{_f(a['mass_set'])} kg", _f(a["mass_in_set"])),
            ("max |F_ext| (N) vs F_max", f"{_f(a['max_abs_F_ext'])} vs {_f(a['F_max'])}",
             _f(a["max_abs_F_ext"] <= a["F_max"])),
            ("(1/2) dH/dt - C <= 0 (eq 36): max", _f(a["max_W"]), _f(a["W_nonpositive"])),
            ("zeta_3 with that term", _f(a["zeta3_effective"]), _f(a["zeta3_effective"] > 0)),
            ("dV/dt - (1/(4 gamma) - zeta_3 |delta|^2) (eq 38): max",
             _f(a["max_Vdot_minus_bound"]), _f(a["Vdot_bound_holds"])),
            ("region contains x_ref +- d(r)", _f(a["region_needed"]), _f(a["self_consistent"])),
            ("step vs min h_stable (s)", f"{step} vs {_f(a['h_stable_min'])}",
             _f(a["sampling_ok"])),
        ])
    return "\n".join(lines) + "\n"


# --- the verdict --------------------------------------------------------------------------

#: A bound in y that allows at least this share of the distance from y_ref to the farther
#: bound, at every sample of the final window, is called vacuous: the constraint alone
#: says as much (a finite bound in x always excludes a sliver next to the far bound).
VACUOUS_SHARE = 0.95

#: The three verdicts of ``pmlm guarantee`` (docs/design.md, "The verdict").
HOLDS, VACUOUS, ASSUMPTION_FAILS = "holds", "vacuous", "assumption fails"


@dataclass(frozen=True)
class Verdict:
    """Which of the three cases a run is in, with the reasons (each one sentence)."""

    kind: str  #: HOLDS, VACUOUS or ASSUMPTION_FAILS
    reasons: tuple[str, ...]

    @property
    def holds(self) -> bool:
        return self.kind == HOLDS

    def line(self, scenario: str) -> str:
        head = {HOLDS: "HOLDS", VACUOUS: "VACUOUS", ASSUMPTION_FAILS: "ASSUMPTION FAILS"}
        return f"{head[self.kind]} {scenario}: " + "; ".join(self.reasons)


def _failed_assumptions(data: dict[str, Any]) -> list[str]:
    """Assumptions of the proof that the run violates: which, where, by how much."""
    a, g = data["assumptions"], data["guarantee"]
    out = []
    if not a["rho_bounds_phi"]:
        out.append(f"rho >= |Phi| (eq 22) fails at t = {a['t_max_phi_minus_rho']:.4g} s "
                   f"(|Phi| - rho up to {a['max_phi_minus_rho']:.4g} V)")
    if a["max_abs_F_ext"] > a["F_max"]:
        out.append(f"the external force leaves the uncertainty set at t = "
                   f"{a['t_max_abs_F_ext']:.4g} s (|F_ext| {a['max_abs_F_ext']:.4g} N > "
                   f"F_max {a['F_max']:.4g} N)")
    if not a["mass_in_set"]:
        lo, hi = g["m_range"]
        out.append(f"the mass [{lo:.4g}, {hi:.4g}] kg leaves m_n +- dM_max = "
                   f"[{a['mass_set'][0]:.4g}, {a['mass_set'][1]:.4g}] kg")
    if not a["zeta3_effective"] > 0:
        out.append(f"(1/2) dH/dt - C (eq 36) reaches {a['max_W']:.4g} at t = "
                   f"{a['t_max_W']:.4g} s, which leaves no decay rate (zeta_3 "
                   f"{a['zeta3_effective']:.4g})")
    if not a["Vdot_bound_holds"]:
        out.append(f"eq (38) fails at t = {a['t_max_Vdot_minus_bound']:.4g} s (dV/dt exceeds "
                   f"its bound by {a['max_Vdot_minus_bound']:.4g})")
    if a["sampling_ok"] is False:
        out.append(f"the step {a['step']:.4g} s exceeds h_stable = {a['h_stable_min']:.4g} s "
                   f"at t = {a['t_h_stable_min']:.4g} s (the sampled loop is not the "
                   f"continuous-time one of the proof)")
    return out


def _vacuous_reasons(data: dict[str, Any]) -> list[str]:
    """Why the guarantee, although its assumptions hold, says nothing about this run."""
    g, m, a = data["guarantee"], data["measured"], data["assumptions"]
    t0, t1 = data["t_range"]
    if not g["bounded"]:
        return [f"H has no positive lower bound on x in {_f(g['x_range'])} (zeta_1 = 0), so "
                "no bound follows"]
    out = []
    if not m["window_after_T"]:
        out.append(f"T(d_bar, r) = {g['T']:.4g} s exceeds the run ({t1 - t0:.4g} s): the "
                   "ultimate bound is not in force within it")
    if m["bound_y_wider_than_feasible"]:
        w = m["least_share_at"]
        out.append(f"the ultimate bound in y ({_f(m['bound_y_window'], 1e3)} mm) is as wide as "
                   f"the feasible range: at least {m['least_share_of_feasible']:.1%} of what the "
                   f"bounds alone allow (at t = {w['t']:.4g} s: {w['bound_y'] * 1e3:.4g} mm "
                   f"against {w['feasible_y'] * 1e3:.4g} mm from y_ref = "
                   f"{w['y_ref'] * 1e3:.4g} mm to the farther bound)")
    if not a["self_consistent"]:
        lo, hi = a["region_needed"]
        out.append(f"d(r) = {g['d_r']:.4g} takes x to [{lo:.4g}, {hi:.4g}], outside the region "
                   f"{_f(g['x_range'])} on which H was bounded below: the proof does not close")
    return out


def guarantee_verdict(data: dict[str, Any]) -> Verdict:
    """The verdict of guarantee_for_run's dict: an assumption fails along the run, or the
    guarantee is vacuous here, or it holds and the run is inside it (with the margin)."""
    if not data["completed"]:
        return Verdict(ASSUMPTION_FAILS, (f"the run stopped at t = {data['t_range'][1]:.6g} s",))
    failed = _failed_assumptions(data)
    if failed:
        return Verdict(ASSUMPTION_FAILS, tuple(failed))
    vacuous = _vacuous_reasons(data)
    if vacuous:
        return Verdict(VACUOUS, tuple(vacuous))
    m, g = data["measured"], data["guarantee"]
    if not (m["inside_ultimate"] and m["inside_ultimate_y"] and m["inside_uniform"]):
        return Verdict(ASSUMPTION_FAILS, (
            f"the run leaves the bound although its checked assumptions hold: max |delta| "
            f"{m['max_norm_delta']:.4g} against d_bar {g['d_bar']:.4g}, over the whole run "
            f"{m['max_norm_delta_run']:.4g} against d(r) {g['d_r']:.4g}",))
    w0, w1 = m["window"]
    return Verdict(HOLDS, (
        f"the run is inside the ultimate bound over t = {w0:.4g} .. {w1:.4g} s: max |e| "
        f"{m['max_abs_e_y'] * 1e3:.4g} mm, bound {_f(m['bound_y_window'], 1e3)} mm, margin "
        f"{m['margin_ultimate_y'] * 1e3:.4g} mm (max |delta| {m['max_norm_delta']:.4g} "
        f"against d_bar {g['d_bar']:.4g})",))


def guarantee_report(sc: Scenario, result: RunResult) -> tuple[str, dict[str, Any]]:
    """(verdict line + table, data) for ``pmlm guarantee SCENARIO``; data["verdict"] holds
    the verdict's kind and reasons."""
    data = guarantee_for_run(sc, result)
    v = guarantee_verdict(data)
    data["verdict"] = {"kind": v.kind, "holds": v.holds, "reasons": list(v.reasons)}
    return v.line(sc.name) + "\n\n" + render_table(data), data


# --- the bound in a run's error figure ----------------------------------------------------

def plot_bound(sc: Scenario, result: RunResult) -> dict[str, Any]:
    """The guarantee's ultimate bound in y along a run, for its error.png (cosim/output/plots.py).

    d_bar of eq (42) mapped through eq (10) at each x_ref, from t0 + T(d_bar, r) (eq 43) on.
    It is drawn ("drawn": True, with "time", "bound_y" in m and the legend "label") only
    where it is informative: a finite bound, T inside the run and, over the final window,
    narrower than the feasible range (what the bounds alone allow; without the
    constraints, what the checks' y_bounds allow); otherwise "reason" says why not.
    "verdict" is ``pmlm guarantee``'s (holds / vacuous / assumption fails): drawn or not,
    the bound is the proof's only if its assumptions hold.
    """
    from ..cosim.errors import ScenarioError
    from ..cosim.scenario.fmu_types import CONTROLLER

    if not result.completed:
        return {"drawn": False, "reason": "the run stopped early"}
    try:
        with np.errstate(all="ignore"):
            check_applicable(sc)
            data = guarantee_for_run(sc, result)
    except (ScenarioError, KeyError, ValueError, ArithmeticError) as exc:
        return {"drawn": False, "reason": f"the guarantee does not apply to this scenario "
                                          f"({type(exc).__name__}: {exc})"}
    verdict = guarantee_verdict(data)
    g, m = data["guarantee"], data["measured"]
    t0, t1 = data["t_range"]
    d_bar, T = float(g["d_bar"]), float(g["T"])
    out: dict[str, Any] = {"drawn": False, "verdict": verdict.kind,
                           "verdict_reasons": list(verdict.reasons),
                           "d_bar": g["d_bar"], "T": g["T"]}
    if not g["bounded"]:
        out["reason"] = (f"no bound: H has no positive lower bound on x in "
                         f"{_f(g['x_range'])} (zeta_1 = 0)")
    elif not t0 + T < t1:
        out["reason"] = (f"T(d_bar, r) = {T:.4g} s (eq 43) exceeds the run ({t1 - t0:.4g} s): "
                         "the ultimate bound is not in force within it")
    elif m["bound_y_wider_than_feasible"]:
        out["reason"] = (f"the ultimate bound in y ({_f(m['bound_y_window'], 1e3)} mm) is as "
                         f"wide as the feasible range (at least "
                         f"{m['least_share_of_feasible']:.1%} of what the bounds alone allow)")
    elif not g["constrained"] and sc.checks.y_bounds is not None and \
            m["bound_y_window"][0] >= VACUOUS_SHARE * (sc.checks.y_bounds[1]
                                                       - sc.checks.y_bounds[0]):
        lo, hi = sc.checks.y_bounds
        out["reason"] = (f"the ultimate bound in y ({m['bound_y_window'][0] * 1e3:.4g} mm, "
                         f"without the constraints d_bar itself) is as wide as the checked "
                         f"range y_bounds = [{lo * 1e3:g}, {hi * 1e3:g}] mm")
    else:
        cp = _loop(sc).controller
        t = np.asarray(result.time, dtype=float)
        xr = np.asarray(result.columns[f"{sc.instance_of(CONTROLLER)}.x_ref"], dtype=float)
        sel = (t >= t0 + T) & np.isfinite(xr)
        b = y_error_bound(xr[sel], d_bar, cp.L, cp.constrained)
        lo_b, hi_b = float(b.min()) * 1e3, float(b.max()) * 1e3
        size = f"{lo_b:.3g} mm" if f"{lo_b:.3g}" == f"{hi_b:.3g}" else \
            f"{lo_b:.3g}-{hi_b:.3g} mm"
        out.update(drawn=True, reason="", time=t[sel], bound_y=b,
                   bound_y_range=[float(b.min()), float(b.max())],
                   label=f"guarantee (eq 42, {verdict.kind}): ultimate bound in y, {size}, "
                         f"t >= {t0 + T:.3g} s")
    return _json(out) if not out["drawn"] else {
        **_json({k: v for k, v in out.items() if k not in ("time", "bound_y")}),
        "time": out["time"], "bound_y": out["bound_y"]}
