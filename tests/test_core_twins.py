"""The C twins of the core (pmlm_model/core/c) against the Python core, bit for bit.

Each twin is built with the machine's cc (``core.c.CFLAGS``: no FMA contraction, no fast
math) into a shared library with tests/data/twins_batch.c, which loops over the points in
C; every function is compared with its Python twin at >= 10^5 points (random, plus the
edges: y_dot = 0 and the stiction band, a hair from each bound, m(t) near 0, huge and
tiny steps) by the bytes of each double (NaN equal to NaN), and at the error points by
the status and the message. The completeness test fails when a core function that an FMU
calls has no entry in ``core.c.TWINS`` (or ``UNTWINNED``, with its reason).
"""

from __future__ import annotations

import ast
import ctypes
import math
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from pmlm_model import core
from pmlm_model.core import c as twins
from pmlm_model.core import controller, disturbance, integrator, plant, transform
from pmlm_model.core.params import ControllerParams, PlantParams
from pmlm_model.core.trajectory import Trajectory

ROOT = Path(__file__).resolve().parents[1]
N = int(os.environ.get("TWIN_POINTS", 100_000))
MSG = 512  # PMLM_MESSAGE_SIZE
STATUS = {core.ParameterError: 1, core.MassError: 2, core.BoundError: 3,
          core.IntegrationError: 4}

needs_cc = pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler (cc)")


@pytest.fixture(scope="module")
def lib(tmp_path_factory) -> ctypes.CDLL:
    out = tmp_path_factory.mktemp("twins") / "twins.so"
    try:
        twins.build_library(out, extra=(str(ROOT / "tests" / "data" / "twins_batch.c"),))
    except subprocess.CalledProcessError as exc:
        pytest.fail(f"the twins do not build: {exc.stderr}")
    return ctypes.CDLL(str(out))


def _same(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rows equal bit for bit (NaN equal to NaN)."""
    bits = a.view(np.uint64) == b.view(np.uint64)
    return (bits | (np.isnan(a) & np.isnan(b))).all(axis=1)


def _run_c(lib, name: str, P: np.ndarray, X: np.ndarray, n_out: int):
    n = len(X)
    P = np.ascontiguousarray(P, dtype=np.float64)
    X = np.ascontiguousarray(X, dtype=np.float64)
    Y = np.full((n, n_out), np.nan)
    S = np.zeros(n, dtype=np.intc)
    M = ctypes.create_string_buffer(n * MSG)
    dp = ctypes.POINTER(ctypes.c_double)
    getattr(lib, "b_" + name)(
        ctypes.c_long(n), ctypes.c_long(len(P)), P.ctypes.data_as(dp), X.ctypes.data_as(dp),
        Y.ctypes.data_as(dp), S.ctypes.data_as(ctypes.POINTER(ctypes.c_int)), M)
    raw = M.raw
    msgs = [raw[i * MSG:(i + 1) * MSG].split(b"\0", 1)[0].decode() for i in range(n)]
    return Y, S, msgs


def _run_py(fn, objs: list, X: np.ndarray, n_out: int):
    n = len(X)
    Y = np.full((n, n_out), np.nan)
    S = np.zeros(n, dtype=np.intc)
    msgs = [""] * n
    rows = X.tolist()
    k = len(objs)
    for i, row in enumerate(rows):
        try:
            out = fn(objs[i % k], *row)
        except core.PMLMError as exc:
            S[i] = STATUS[type(exc)]
            msgs[i] = str(exc)
            continue
        if out is not None:
            Y[i, :len(out)] = [math.nan if v is None else v for v in out]
    return Y, S, msgs


def check(lib, name: str, fn, objs: list, P: np.ndarray, X: np.ndarray, n_out: int,
          min_errors: int = 0) -> None:
    """The twin ``name`` equals ``fn`` at every row of X (objs[i % len] the parameters)."""
    assert len(X) >= N >= 100_000 or "TWIN_POINTS" in os.environ
    yc, sc, mc = _run_c(lib, name, P, X, n_out)
    yp, sp, mp = _run_py(fn, objs, X, n_out)
    bad = np.flatnonzero(sc != sp)
    assert not len(bad), f"{name}: status differs at {X[bad[0]].tolist()}: C {sc[bad[0]]} " \
                         f"({mc[bad[0]]!r}), Python {sp[bad[0]]} ({mp[bad[0]]!r})"
    ok = sp == 0
    same = _same(yc, yp) | ~ok
    bad = np.flatnonzero(~same)
    assert not len(bad), f"{name}: {len(bad)} points differ, first {X[bad[0]].tolist()}: " \
                         f"C {yc[bad[0]].tolist()}, Python {yp[bad[0]].tolist()}"
    wrong = [i for i in np.flatnonzero(~ok) if mc[i] != mp[i]]
    assert not wrong, f"{name}: message differs:\nC      {mc[wrong[0]]}\nPython {mp[wrong[0]]}"
    want = min_errors * len(X) // 100_000
    assert (~ok).sum() >= want, f"{name}: only {(~ok).sum()} error points (< {want})"


# -- the points ----------------------------------------------------------------------

RNG_SEED = 20220330
PLANT_FIELDS = ("m", "dm_amp", "dm_freq", "R", "kf", "ke", "fv", "fs", "fc", "vs", "A1",
                "A2", "A3", "w", "v_eps")
CTRL_FIELDS = ("constrained", "y_min", "y_max", "Kp", "Kv", "S", "gamma", "m_n", "R_n",
               "kf_n", "ke_n", "fv_n", "fs_n", "fc_n", "vs_n", "A1_n", "A2_n", "A3_n",
               "w_n", "v_eps_n", "dM_max", "F_max", "v_max")


def rng() -> np.random.Generator:
    return np.random.default_rng(RNG_SEED)


def plant_pool(r: np.random.Generator, k: int = 48,
               near_zero: bool = True) -> tuple[list[PlantParams], np.ndarray]:
    """Table 1, random variations, and (``near_zero``) masses whose dM(t) nearly cancels m
    at its troughs (m(t) near 0: not for the integrators, whose sub-steps shrink with m)."""
    base = np.array([getattr(PlantParams(), f) for f in PLANT_FIELDS])
    rows = [base]
    for j in range(1, k):
        row = base * r.uniform(0.3, 3.0, base.size)
        if j % 4 == 1 and near_zero:
            row[1] = row[0] * (1.0 + r.choice([-1e-15, -1e-9, 1e-12, 1e-6, 0.5]))
        if j % 4 == 2:
            row[1] = -row[1]  # a negative amplitude: the trough at +pi/2
        if j % 8 == 3:
            row[1] = row[2] = 0.0
        rows.append(row)
    P = np.array(rows)
    return [PlantParams(**dict(zip(PLANT_FIELDS, map(float, p)))) for p in P], P


def ctrl_pool(r: np.random.Generator, k: int = 48) -> tuple[list[ControllerParams], np.ndarray]:
    base = np.array([float(getattr(ControllerParams(), f)) for f in CTRL_FIELDS])
    rows = [base, base.copy()]
    rows[1][0] = 0.0
    for j in range(2, k):
        row = base * r.uniform(0.3, 3.0, base.size)
        row[0] = float(j % 3 != 0)
        lo = r.uniform(-0.2, 0.05)
        row[1], row[2] = lo, lo + r.uniform(0.01, 0.3)
        row[22] = 0.0 if j % 2 else r.uniform(1.0, 50.0)
        rows.append(row)
    P = np.array(rows)
    objs = []
    for p in P:
        d = dict(zip(CTRL_FIELDS, map(float, p)))
        d["constrained"] = bool(p[0])
        objs.append(ControllerParams(**d))
    return objs, P


def velocities(r: np.random.Generator, n: int, v_eps: float = 1e-4) -> np.ndarray:
    """y_dot: zero, signed zero, tiny, inside the stiction band (20 v_eps), and random."""
    kind = r.integers(0, 6, n)
    sign = r.choice([-1.0, 1.0], n)
    out = np.select(
        [kind == 0, kind == 1, kind == 2, kind == 3, kind == 4],
        [np.zeros(n), sign * 0.0, sign * 10.0 ** r.uniform(-320, -8, n),
         sign * r.uniform(0, 20 * v_eps, n), sign * r.uniform(0, 1.0, n)],
        sign * 10.0 ** r.uniform(-2, 2, n))
    return out


def times(r: np.random.Generator, n: int) -> np.ndarray:
    """t: random, near the mass troughs 3 pi / 2 / dm_freq (0.01 1/s and scaled), 0."""
    t = r.uniform(0.0, 50.0, n)
    trough = (1.5 * math.pi + 2 * math.pi * r.integers(0, 3, n)) / (0.01 * r.uniform(0.3, 3, n))
    pick = r.integers(0, 4, n)
    t = np.where(pick == 1, trough + r.normal(0, 1.0, n), t)
    return np.where(pick == 2, 0.0, t)


def state(r: np.random.Generator, n: int) -> tuple[np.ndarray, ...]:
    t = times(r, n)
    y = r.uniform(-0.2, 0.2, n)
    yd = velocities(r, n)
    v = r.normal(0, 20, n) * r.choice([0.0, 1.0, 1.0, 100.0], n)
    F = r.normal(0, 10, n) * r.choice([0.0, 1.0], n)
    return t, y, yd, v, F


def rates(r: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    on = r.choice([0.0, 0.0, 1.0], n)
    return on * r.normal(0, 1e3, n), on * r.choice([0.0, 1.0], n) * r.normal(0, 1e3, n)


# -- the plant -----------------------------------------------------------------------

@needs_cc
def test_plant_forces_and_mass(lib) -> None:
    r = rng()
    objs, P = plant_pool(r)
    t, y, yd, v, F = state(r, N)
    check(lib, "friction_force", lambda p, a: (plant.friction_force(p, a),), objs, P,
          yd[:, None], 1)
    yy = np.where(r.random(N) < 0.1, r.uniform(-1e3, 1e3, N), y)
    check(lib, "ripple_force", lambda p, a: (plant.ripple_force(p, a),), objs, P, yy[:, None], 1)
    check(lib, "mass", lambda p, a: (plant.mass(p, a),), objs, P, t[:, None], 1, min_errors=100)
    t1 = t + np.where(r.random(N) < 0.5, r.uniform(0, 1e-3, N), r.uniform(0, 1e3, N))
    odd = r.random(N) < 0.01  # a non-finite end: a MassError naming it, as in C
    t0 = np.where(odd, r.choice([math.nan, math.inf, -math.inf], N), t)
    t1 = np.where(odd & (r.random(N) < 0.5), r.choice([math.nan, math.inf], N), t1)
    check(lib, "check_mass", lambda p, a, b: plant.check_mass(p, a, b), objs, P,
          np.c_[t0, t1], 1, min_errors=100)
    check(lib, "stable_substep", lambda p, a: (plant.stable_substep(p, a),), objs, P,
          t[:, None], 1, min_errors=10)


@needs_cc
def test_plant_acceleration_and_rates(lib) -> None:
    r = rng()
    objs, P = plant_pool(r)
    t, y, yd, v, F = state(r, N)
    X = np.c_[t, y, yd, v, F]
    check(lib, "acceleration", lambda p, *a: (plant.acceleration(p, *a),), objs, P, X, 1,
          min_errors=100)
    check(lib, "acceleration_partials", plant.acceleration_partials, objs, P, X, 4,
          min_errors=100)
    check(lib, "force_slopes", plant.force_slopes, objs, P, np.c_[y, yd], 2)
    vd, Fd = rates(r, N)
    check(lib, "plant_rates", plant.plant_rates, objs, P, np.c_[X, vd, Fd], 6, min_errors=100)


def _ramp(p, t0, v, F, vd, Fd, t):
    rp = plant.ramp(t0, v, F, vd, Fd)
    if rp is None:
        return (math.nan, math.nan, math.nan, 0.0)
    return (*rp.at(t), rp.accel_rate(p, t), 1.0)


@needs_cc
def test_ramp(lib) -> None:
    r = rng()
    objs, P = plant_pool(r)
    t, y, yd, v, F = state(r, N)
    vd, Fd = rates(r, N)
    X = np.c_[t, v, F, vd, Fd, t + r.uniform(0, 1e-3, N)]
    check(lib, "ramp", _ramp, objs, P, X, 4)


def steps(r: np.random.Generator, t: np.ndarray) -> np.ndarray:
    """Communication steps: mostly 0.1 ms, some 1 ms, tiny (down to 1e-12 max(1, t) s, 10^4
    ulp of t), a few ulp of t or below half of one (t + dt rounds to t), zero or negative."""
    n = len(t)
    dt = r.choice([1e-4, 1e-5, 1e-3], n, p=[.8, .18, .02]) * r.uniform(0.5, 1.5, n)
    pick = r.random(n)
    dt = np.where(pick < 0.03, 10.0 ** r.uniform(-12, -9, n) * np.maximum(1.0, t), dt)
    dt = np.where((pick >= 0.03) & (pick < 0.05), r.choice([0.0, -1e-4], n), dt)
    ulps = r.choice([0.3, 0.5, 1.0, 2.0, 3.0, 40.0], n) * np.spacing(np.abs(t))
    dt = np.where((pick >= 0.05) & (pick < 0.07) & (ulps > 0.0), ulps, dt)
    return dt


@needs_cc
def test_rk4(lib) -> None:
    r = rng()
    objs, P = plant_pool(r, near_zero=False)
    t, y, yd, v, F = state(r, N)
    vd, Fd = rates(r, N)
    h = np.where(r.random(N) < 0.05, r.uniform(1e-3, 1e-1, N), r.uniform(1e-12, 1e-4, N))

    def rk4(p, t, y, yd, v, F, h, vd, Fd):
        return plant.rk4_step(p, t, y, yd, v, F, h, plant.ramp(t, v, F, vd, Fd))

    check(lib, "rk4_step", rk4, objs, P, np.c_[t, y, yd, v, F, h, vd, Fd], 2, min_errors=100)
    h_int = r.choice([5e-5, 1e-5, 1e-3], N, p=[.7, .05, .25])

    def integ(p, t, y, yd, v, F, dt, h_int, vd, Fd):
        return plant.integrate(p, plant.PlantState(t, y, yd), v, F, dt, h_int, vd, Fd)

    check(lib, "integrate", integ, objs, P, np.c_[t, y, yd, v, F, steps(r, t), h_int, vd, Fd],
          3, min_errors=100)


@needs_cc
def test_rodas3(lib) -> None:
    r = rng()
    objs, P = plant_pool(r, near_zero=False)
    t, y, yd, v, F = state(r, N)
    h = 10.0 ** r.uniform(-12, 0, N)
    check(lib, "rodas3_step", integrator.rodas3_step, objs, P, np.c_[t, y, yd, v, F, h], 4,
          min_errors=100)


def _adaptive(p, t, y, yd, v, F, dt, h_max, rtol, atol, atol_v, h0, vd, Fd):
    s, st = integrator.integrate_adaptive(p, plant.PlantState(t, y, yd), v, F, dt, h_max,
                                          rtol, atol, atol_v, None if math.isnan(h0) else h0,
                                          vd, Fd)
    return (s.y, s.y_dot, st.h_next, st.steps, st.rejected, st.f_evals, st.jac_evals)


@needs_cc
def test_integrate_adaptive(lib) -> None:
    r = rng()
    objs, P = plant_pool(r, near_zero=False)
    t, y, yd, v, F = state(r, N)
    vd, Fd = rates(r, N)
    dt = steps(r, t)
    h_max = r.choice([5e-5, 1e-4, 1e-3, 0.0, -1.0, math.nan], N, p=[.4, .3, .27, .01, .01, .01])
    rtol = r.choice([1e-8, 1e-6, 1e-4, 0.0, -1e-6], N, p=[.4, .3, .28, .01, .01])
    atol = r.choice([1e-10, 1e-8, 0.0], N, p=[.6, .39, .01])
    atol_v = r.choice([1e-8, 1e-6, -1.0], N, p=[.6, .39, .01])
    h0 = r.choice([math.nan, 1e-5, 1e-4, 1e-7, 0.0], N, p=[.4, .3, .2, .09, .01])
    X = np.c_[t, y, yd, v, F, dt, h_max, rtol, atol, atol_v, h0, vd, Fd]
    check(lib, "integrate_adaptive", _adaptive, objs, P, X, 7, min_errors=100)


def _step_values(p, t, y, yd, v, F, dt, h_int, integ, tol, h0, vd, Fd):
    return integrator.plant_step_values(p, t, y, yd, v, F, dt, h_int, int(integ), tol,
                                        None if math.isnan(h0) else h0, vd, Fd)


@needs_cc
def test_plant_step_values(lib) -> None:
    r = rng()
    objs, P = plant_pool(r, near_zero=False)
    t, y, yd, v, F = state(r, N)
    vd, Fd = rates(r, N)
    integ = r.choice([0.0, 1.0, 1.0, 2.0], N, p=[.45, .27, .27, .01])
    h_int = r.choice([5e-5, 1e-4, 1e-3], N)
    tol = r.choice([1e-8, 1e-6, 1e-4], N)
    h0 = r.choice([math.nan, 1e-5, 1e-4, 0.0], N, p=[.5, .25, .24, .01])
    X = np.c_[t, y, yd, v, F, steps(r, t), h_int, integ, tol, h0, vd, Fd]
    check(lib, "plant_step_values", _step_values, objs, P, X, 3, min_errors=100)


def _numerics(_, h_int, integ, tol):
    integrator.check_numerics(h_int, int(integ), tol)


@needs_cc
def test_parameter_checks(lib) -> None:
    r = rng()
    X = np.c_[r.choice([5e-5, 0.0, -1.0, math.inf, math.nan, 1e300], N),
              r.choice([0.0, 1.0, 2.0, -1.0], N),
              r.choice([1e-8, 0.0, 1.0, 0.5, math.nan, -math.inf], N)]
    check(lib, "check_numerics", _numerics, [None], np.zeros((1, 1)), X, 1, min_errors=1000)
    # PlantParams / ControllerParams: one field broken a point (the first bad named)
    base_p = np.array([getattr(PlantParams(), f) for f in PLANT_FIELDS])
    Pp = np.tile(base_p, (N, 1)) * r.uniform(0.5, 2.0, (N, base_p.size))
    bad = r.choice([0.0, -1.0, math.nan, math.inf, -math.inf, -1e-300], N)
    Pp[np.arange(N), r.integers(0, base_p.size, N)] = np.where(r.random(N) < 0.8, bad, 1.0)

    def plant_check(i, _):
        PlantParams(**dict(zip(PLANT_FIELDS, Pp[i].tolist())))

    check(lib, "plant_params_check", plant_check, list(range(N)), Pp, np.zeros((N, 1)), 1,
          min_errors=1000)
    base_c = np.array([float(getattr(ControllerParams(), f)) for f in CTRL_FIELDS])
    Pc = np.tile(base_c, (N, 1)) * r.uniform(0.5, 2.0, (N, base_c.size))
    Pc[:, 0] = 1.0
    Pc[:, 1] = -Pc[:, 2] * r.choice([1.0, -1.0, -2.0], N, p=[.9, .05, .05])
    bad = r.choice([0.0, -1.0, math.nan, math.inf, -1e-300], N)
    Pc[np.arange(N), r.integers(1, base_c.size, N)] = np.where(r.random(N) < 0.8, bad, 1.0)

    def ctrl_check(i, _):
        d = dict(zip(CTRL_FIELDS, Pc[i].tolist()))
        d["constrained"] = True
        ControllerParams(**d)

    check(lib, "controller_params_check", ctrl_check, list(range(N)), Pc, np.zeros((N, 1)), 1,
          min_errors=1000)


# -- the transformation and the controller -------------------------------------------

def bounded(r: np.random.Generator, n: int) -> tuple[np.ndarray, ...]:
    """(y, y_min, y_max): random inside, a hair (1 to 4 ulp, 1e-12 L) from each bound,
    exactly on them, outside, and at the quarter points where to_x changes branch."""
    lo = r.uniform(-0.3, 0.1, n)
    hi = lo + 10.0 ** r.uniform(-3, 0.5, n)
    u = r.uniform(0, 1, n)
    y = lo + u * (hi - lo)
    pick = r.integers(0, 10, n)
    k = r.integers(1, 5, n)
    near_hi = hi.copy()
    near_lo = lo.copy()
    for _ in range(4):
        near_hi = np.where(k > 0, np.nextafter(near_hi, -np.inf), near_hi)
        near_lo = np.where(k > 0, np.nextafter(near_lo, np.inf), near_lo)
        k = k - 1
    y = np.select([pick == 0, pick == 1, pick == 2, pick == 3, pick == 4, pick == 5],
                  [near_hi, near_lo, hi - 1e-12 * (hi - lo), lo, hi + u,
                   0.5 * (lo + hi) + 0.25 * (hi - lo)], y)
    return y, lo, hi


@needs_cc
def test_transform(lib) -> None:
    r = rng()
    y, lo, hi = bounded(r, N)
    check(lib, "to_x", lambda _, *a: (transform.to_x(*a),), [None], np.zeros((1, 1)),
          np.c_[y, lo, hi], 1, min_errors=1000)
    x = np.where(r.random(N) < 0.5, r.normal(0, 3, N), np.sign(r.normal(0, 1, N))
                 * 10.0 ** r.uniform(-300, 300, N))
    x = np.where(r.random(N) < 0.02, r.choice([1.0, -1.0, 0.0], N), x)
    z = np.zeros((1, 1))
    check(lib, "to_y", lambda _, *a: (transform.to_y(*a),), [None], z, np.c_[x, lo, hi], 1)
    yd = velocities(r, N)
    xd = r.normal(0, 1e3, N)
    check(lib, "vel_to_x", lambda _, *a: (transform.vel_to_x(*a),), [None], z,
          np.c_[x, yd, lo, hi], 1)
    check(lib, "vel_to_y", lambda _, *a: (transform.vel_to_y(*a),), [None], z,
          np.c_[x, xd, lo, hi], 1)
    ydd = r.normal(0, 10, N)
    check(lib, "accel_to_x", lambda _, *a: (transform.accel_to_x(*a),), [None], z,
          np.c_[x, xd, yd, ydd, lo, hi], 1)
    check(lib, "accel_to_y", lambda _, *a: (transform.accel_to_y(*a),), [None], z,
          np.c_[x, xd, ydd, lo, hi], 1)


def _control_points(r: np.random.Generator, P: np.ndarray) -> tuple[np.ndarray, ...]:
    k = np.arange(N) % len(P)
    lo, hi = P[k, 1], P[k, 2]
    L = hi - lo
    u = np.where(r.random(N) < 0.2, 1.0 - 10.0 ** r.uniform(-15, -1, N), r.uniform(0, 1, N))
    u = np.where(r.random(N) < 0.5, u, 1.0 - u)
    y = lo + u * L
    pick = r.random(N)
    y = np.where(pick < 0.01, hi, np.where(pick < 0.02, lo - 1e-3, y))  # the errors
    y = np.where((pick >= 0.02) & (pick < 0.05), np.nextafter(hi, -np.inf), y)
    yr = lo + r.uniform(0.01, 0.99, N) * L
    yr = np.where(r.random(N) < 0.005, hi + 1.0, yr)
    return y, velocities(r, N), yr, r.normal(0, 0.1, N), r.normal(0, 1, N)


@needs_cc
def test_controller(lib) -> None:
    r = rng()
    objs, P = ctrl_pool(r)
    y, yd, yr, yrd, yrdd = _control_points(r, P)
    X = np.c_[y, yd, yr, yrd, yrdd]
    check(lib, "control", controller.control, objs, P, X, 7, min_errors=100)
    dX = r.normal(0, 1, (N, 5)) * r.choice([0.0, 1.0], (N, 5), p=[.1, .9])
    check(lib, "control_rates", controller.control_rates, objs, P, np.c_[X, dX], 7,
          min_errors=100)
    g = 10.0 ** r.uniform(-20, 1, N)
    q = 1.0 + r.exponential(10, N)
    xs = r.normal(0, 1e3, N)
    check(lib, "rho_bound", lambda cp, *a: (controller.rho_bound(cp, *a),), objs, P,
          np.c_[g, q, xs, r.normal(0, 10, N), r.normal(0, 1e3, N)], 1)
    Hn = np.where(r.random(N) < 0.02, r.choice([0.0, -1.0, math.nan], N),
                  10.0 ** r.uniform(-30, 2, N))
    Cn = Hn * r.uniform(0, 500, N) * r.choice([0.0, 1.0], N, p=[.1, .9])
    rho = np.where(r.random(N) < 0.01, math.inf, 10.0 ** r.uniform(-3, 200, N))
    check(lib, "h_stable", lambda cp, *a: (controller.h_stable(cp, *a),), objs, P,
          np.c_[Hn, Cn, rho], 1)
    rate = lambda cp, *a: (controller._h_stable_rate(cp, *a),)  # noqa: E731
    check(lib, "h_stable_rate", rate, objs, P,
          np.c_[Hn, r.normal(0, 1, N) * Hn, Cn, 10.0 ** r.uniform(-3, 3, N), r.normal(0, 10, N)],
          1)


# -- trajectories and the disturbance ------------------------------------------------

@needs_cc
def test_trajectory(lib) -> None:
    r = rng()
    k = 64
    Pt = np.c_[np.arange(k) % 3, r.normal(0, 0.1, k), r.uniform(0, 10, k), r.normal(0, 0.05, k),
               r.uniform(-1, 2, k), r.uniform(1e-6, 1, k)]
    objs = [Trajectory(int(p[0]), *map(float, p[1:])) for p in Pt]
    t0 = Pt[np.arange(N) % k, 4]
    rise = Pt[np.arange(N) % k, 5]
    t = np.where(r.random(N) < 0.3, t0 + r.uniform(-1e-9, 1.001, N) * rise, r.uniform(-1, 30, N))
    t = np.where(r.random(N) < 0.02, t0, t)
    check(lib, "trajectory_evaluate", lambda tr, a: tr.evaluate(a), objs, Pt, t[:, None], 3)
    check(lib, "trajectory_breakpoints",
          lambda tr, _: (list(tr.breakpoints()) + [math.nan])[:2] + [len(tr.breakpoints())],
          objs, Pt, t[:, None], 3)
    Pb = np.tile(Pt[0], (N, 1))
    Pb[:, 0] = r.choice([0, 1, 2, 3, -1], N, p=[.3, .3, .3, .05, .05])
    Pb[:, 1:] = r.normal(0, 1, (N, 5))
    Pb[np.arange(N), r.integers(1, 6, N)] = r.choice([math.nan, math.inf, 0.0, -1.0, 1.0], N)

    def traj_check(i, _):
        Trajectory(int(Pb[i, 0]), *Pb[i, 1:].tolist())

    check(lib, "trajectory_check", traj_check, list(range(N)), Pb, np.zeros((N, 1)), 1,
          min_errors=1000)


def _pulse_rows(r: np.random.Generator, k: int) -> np.ndarray:
    rows = np.zeros((k, 13))
    for j in range(k):
        n = int(r.integers(0, 9))
        rows[j, :5] = n, r.uniform(1e-3, 2), r.normal(0, 10), j % 2, j % 2
        rows[j, 5:5 + n] = np.sort(np.round(r.uniform(0, 20, n), int(r.integers(0, 3))))
    return rows


@needs_cc
def test_disturbance(lib) -> None:
    r = rng()
    k = 64
    Pd = _pulse_rows(r, k)
    objs = [disturbance.PulseTrain(tuple(p[5:5 + int(p[0])]), p[1], p[2], bool(p[3]), int(p[4]))
            for p in Pd.tolist()]
    t = np.where(r.random(N) < 0.1, np.round(r.uniform(0, 22, N), 1), r.uniform(-1, 22, N))
    check(lib, "pulse_train_force", lambda pt, a: (pt.force(a),), objs, Pd, t[:, None], 1)

    def bps(pt, _):
        b = list(pt.breakpoints())
        return b + [math.nan] * (16 - len(b)) + [len(b)]

    check(lib, "pulse_train_breakpoints", bps, objs, Pd, t[:, None], 17)
    Pb = _pulse_rows(r, N)
    col = r.integers(0, 4, N)
    bad = r.choice([math.nan, math.inf, -math.inf, 0.0, -1.0, 2.0], N)
    rows = np.arange(N)
    bad = np.where(col == 2, r.choice([2.0, -1.0, 7.0], N), bad)  # shape is an int
    Pb[rows, np.select([col == 0, col == 1, col == 2], [1, 2, 4], 5)] = np.where(
        r.random(N) < 0.7, bad, Pb[rows, 1])
    Pb[:, 0] = np.maximum(Pb[:, 0], (col == 3))

    def pulse_check(i, _):
        p = Pb[i].tolist()
        disturbance.PulseTrain(tuple(p[5:5 + int(p[0])]), p[1], p[2], bool(p[3]), int(p[4]))

    check(lib, "pulse_train_check", pulse_check, list(range(N)), Pb, np.zeros((N, 1)), 1,
          min_errors=1000)


# -- completeness ----------------------------------------------------------------------

CORE = ROOT / "pmlm_model" / "core"


def _core_index() -> tuple[dict[str, ast.AST], dict[str, dict[str, str]], dict[str, set[str]]]:
    """Every function and method of the core by 'module.qualname', each module's names
    (local or imported from a core module) -> 'module.name', and method names -> keys."""
    funcs: dict[str, ast.AST] = {}
    names: dict[str, dict[str, str]] = {}
    methods: dict[str, set[str]] = {}
    for path in sorted(CORE.glob("*.py")):
        mod = path.stem
        tree = ast.parse(path.read_text())
        ns = names.setdefault(mod, {})
        for node in tree.body:
            if isinstance(node, ast.ImportFrom) and node.level == 1:
                for a in node.names:
                    ns[a.asname or a.name] = f"{node.module or '__init__'}.{a.name}"
            elif isinstance(node, (ast.FunctionDef, ast.ClassDef)):
                ns[node.name] = f"{mod}.{node.name}"
                if isinstance(node, ast.FunctionDef):
                    funcs[f"{mod}.{node.name}"] = node
                else:
                    for item in node.body:
                        if isinstance(item, ast.FunctionDef):
                            key = f"{mod}.{node.name}.{item.name}"
                            funcs[key] = item
                            methods.setdefault(item.name, set()).add(key)
    return funcs, names, methods


def _resolve(key: str, names: dict[str, dict[str, str]]) -> str:
    """'module.X[.Y]' with X followed to where it is defined ('__init__' is the package)."""
    while True:
        mod, _, rest = key.partition(".")
        x, dot, tail = rest.partition(".")
        target = names.get(mod, {}).get(x)
        if target is None or target == f"{mod}.{x}":
            return key
        key = target + dot + tail


def _reached(tree: ast.AST, mod: str | None, funcs, names, methods) -> set[str]:
    """The core functions a piece of code names: ``core.X`` / ``core.m.X`` (outside the
    core), a name of its module (inside), a class (its __init__ / __post_init__), and an
    attribute named as a core method (``.force``, ``.at``, ``.L``)."""
    out: set[str] = set()

    def add(key: str) -> None:
        key = _resolve(key, names)
        if key in funcs:
            out.add(key)
        for init in ("__init__", "__post_init__"):
            if f"{key}.{init}" in funcs:
                out.add(f"{key}.{init}")

    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute):
            chain = [node.attr]
            base = node.value
            while isinstance(base, ast.Attribute):
                chain.insert(0, base.attr)
                base = base.value
            if mod is None and isinstance(base, ast.Name) and base.id == "core":
                first = chain[0] if chain[0] in names else "__init__." + chain[0]
                add(".".join([first, *chain[1:2]]) if first in names else first)
                if first not in names and len(chain) > 1:
                    add(f"{first}.{chain[1]}")
            out |= methods.get(node.attr, set())
        elif mod is not None and isinstance(node, ast.Name) and node.id in names[mod]:
            add(names[mod][node.id])
    return out


def fmu_reached() -> set[str]:
    """The core functions the FMUs (fmu_src/) call, and those these call in turn."""
    funcs, names, methods = _core_index()
    names["__init__"] = names.get("__init__", {})
    todo: set[str] = set()
    for path in sorted((ROOT / "fmu_src").glob("*.py")):
        todo |= _reached(ast.parse(path.read_text()), None, funcs, names, methods)
    seen: set[str] = set()
    while todo:
        key = todo.pop()
        if key in seen:
            continue
        seen.add(key)
        if key in twins.UNTWINNED:
            continue
        todo |= _reached(funcs[key], key.split(".")[0], funcs, names, methods) - seen
    return seen


def test_every_core_function_an_fmu_calls_has_a_twin() -> None:
    reached = fmu_reached()
    assert {"plant.friction_force", "integrator._adaptive", "controller.control",
            "transform.to_x", "disturbance.PulseTrain.force"} <= reached  # the walk works
    missing = sorted(reached - set(twins.TWINS) - set(twins.UNTWINNED))
    assert not missing, "core functions the FMUs call have no C twin (core/c/__init__.py " \
                        f"TWINS): {', '.join(missing)}"


@needs_cc
def test_every_twin_symbol_exists(lib) -> None:
    absent = sorted(s for s in set(twins.TWINS.values()) if not hasattr(lib, s))
    assert not absent, f"TWINS names C symbols the library lacks: {absent}"


@needs_cc
def test_repr_of_a_double_is_pythons(lib) -> None:
    """The messages' numbers: pmlm_repr equals repr(float) over the whole range, powers
    of two (where the shortest digits are not the nearest), signed zeros, inf, nan."""
    r = rng()
    bits = r.integers(0, 2**63, N, dtype=np.uint64) | (r.integers(0, 2, N, dtype=np.uint64) << 63)
    x = bits.view(np.float64)
    x[: N // 10] = np.ldexp(1.0, r.integers(-1074, 1024, N // 10))
    x[N // 10: N // 5] = np.round(r.normal(0, 1e3, N // 10), r.integers(0, 6))
    x[N // 5: N // 5 + 8] = [0.0, -0.0, math.inf, -math.inf, math.nan, 1e16, 1e-5, 1e-4]
    x = np.where(np.isnan(x), math.nan, x)  # one NaN: Python writes every NaN as 'nan'
    _, _, msgs = _run_c(lib, "repr", np.zeros((1, 1)), x[:, None], 1)
    wrong = [(v, m) for v, m in zip(x.tolist(), msgs) if m != repr(v)]
    assert not wrong, f"{len(wrong)} differ, first {wrong[0][1]!r} for {wrong[0][0]!r}"
