"""The boundedness guarantee of eq (26)-(43) and its comparison with a reference run."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pmlm_model.core import ControllerParams, PlantParams, mass, to_x, to_y, vel_to_y
from pmlm_model.core import controller as core_controller
from pmlm_model.cosim.run.reference_run import run_reference
from pmlm_model.cosim.scenario.scenario_file import load_scenario
from pmlm_model.verification import guarantee
from pmlm_model.verification.guarantee import (
    compute_guarantee,
    guarantee_for_run,
    guarantee_report,
    invariant_region,
    lyapunov_bounds,
    mass_range,
    render_table,
    worst_y_error,
    y_error_bound,
)

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
PAPER = ControllerParams()  # Kp 100, Kv 10, S 1, gamma 0.6954, bounds +-0.101 m
PLANT = PlantParams()


def test_h_and_c_of_eq_15_are_the_controllers():
    """One H and one C: the guarantee evaluates core.controller's, over x with dy/dx."""
    assert guarantee.inertia is core_controller.inertia
    assert guarantee.damping is core_controller.damping
    x = np.array([0.0, 3.0])
    g = guarantee.dy_dx(x, PAPER.L)
    assert g == pytest.approx(PAPER.L / (math.pi * (1.0 + x * x)))
    assert guarantee.dy_dx(x, PAPER.L, constrained=False) == pytest.approx([1.0, 1.0])
    H = guarantee.inertia(PLANT.R, PLANT.m, PLANT.kf, g)
    assert H == pytest.approx(PLANT.R * PLANT.m * PAPER.L / (PLANT.kf * math.pi * (1 + x * x)))


def test_zeta3_and_R_for_the_paper_gains():
    g = compute_guarantee(PAPER, PLANT, (-1.0, 1.0), t_range=(0.0, 25.0))
    assert g.zeta3 == 10.0  # min(Kv, S Kp) = min(10, 100), eq (39)
    assert g.R_eq41 == pytest.approx(0.2274, abs=5e-5)  # 1/(2 gamma) sqrt(1/zeta_3), eq (41)
    assert g.R_eq38 == pytest.approx(1.0 / (2.0 * math.sqrt(0.6954 * 10.0)))
    assert g.R == g.R_eq41  # gamma < 1: the printed radius is the larger one


def test_H_and_C_bounds_against_direct_evaluation_of_eq_15():
    x_range, t_range = (-3.0, 5.0), (0.0, 25.0)
    g = compute_guarantee(PAPER, PLANT, x_range, t_range=t_range)
    x = np.linspace(*x_range, 80001)
    t = np.linspace(*t_range, 2501)
    m = np.array([mass(PLANT, ti) for ti in t])
    L, R, kf, ke = PAPER.L, PLANT.R, PLANT.kf, PLANT.ke
    # eq (15) as printed: H = R m (yM - ym)(1 + x^2) / (kf pi (1 + x^2)^2)
    H = R * m[:, None] * L * (1 + x**2) / (kf * math.pi * (1 + x**2) ** 2)
    C = ke * L / (math.pi * (1 + x**2))
    assert g.H_min == pytest.approx(H.min(), rel=1e-6)
    assert g.H_max == pytest.approx(H.max(), rel=1e-6)
    assert (g.C_min, g.C_max) == (pytest.approx(C.min()), pytest.approx(C.max()))
    assert g.m_range == (pytest.approx(m.min()), pytest.approx(m.max(), rel=1e-6))


def test_mass_range_is_exact_over_an_interval():
    p = PLANT.replace(dm_freq=1.0)
    t = np.linspace(2.0, 11.0, 200001)
    m = PLANT.m + PLANT.dm_amp * np.sin(t)
    lo, hi = mass_range(p, (2.0, 11.0))
    assert lo == pytest.approx(m.min(), abs=1e-7) and hi == pytest.approx(m.max(), abs=1e-7)
    assert lo <= m.min() and hi >= m.max()
    assert mass_range(PLANT) == (PLANT.m - 5.0, PLANT.m + 5.0)


def test_zeta1_zeta2_bound_the_lyapunov_function_tightly():
    """zeta_1 |delta|^2 <= V <= zeta_2 |delta|^2 for V of eq (26) and H in [H_min, H_max]."""
    H_min, H_max = 1e-3, 0.9
    z1, z2 = lyapunov_bounds(H_min, H_max, 100.0, 10.0, 1.0)
    rng = np.random.default_rng(1)
    e, ed = rng.normal(size=(2, 200000))
    H = rng.uniform(H_min, H_max, size=e.size)
    V = 0.5 * H * (ed + e) ** 2 + 0.5 * (100.0 + 10.0) * e**2
    n2 = e**2 + ed**2
    assert np.all(V >= z1 * n2 * (1 - 1e-12)) and np.all(V <= z2 * n2 * (1 + 1e-12))
    # the extremes are reached along the eigenvectors of Y(H_min), Y(H_max)
    for h, z, k in ((H_min, z1, 0), (H_max, z2, 1)):
        d = np.linalg.eigh(np.array([[h + 110.0, h], [h, h]]))[1][:, k]
        Vd = 0.5 * h * (d[1] + d[0]) ** 2 + 55.0 * d[0] ** 2
        assert Vd == pytest.approx(z, rel=1e-9)


def test_whole_interval_gives_no_bound_because_inf_H_is_zero():
    g = compute_guarantee(PAPER, PLANT, None, t_range=(0.0, 25.0))
    assert g.H_min == 0.0 and g.zeta1 == 0.0 and not g.bounded
    assert math.isinf(g.d_min) and math.isinf(g.T)
    # ... while on a visited region the bound is finite and grows with the region
    d = [compute_guarantee(PAPER, PLANT, (-a, a), t_range=(0.0, 25.0)).d_min
         for a in (1.0, 10.0, 60.0)]
    assert d[0] < d[1] < d[2] < math.inf
    # without the transformation H = R m / kf does not depend on the position
    base = ControllerParams(constrained=False)
    g0 = compute_guarantee(base, PLANT, None, t_range=(0.0, 25.0))
    assert g0.bounded and g0.H_min == pytest.approx(PLANT.R * PLANT.m / PLANT.kf)


def test_bounds_shrink_as_gamma_grows():
    gs = [compute_guarantee(PAPER.replace(gamma=g), PLANT, (-60.0, 60.0), t_range=(0.0, 25.0),
                            r=1.0) for g in (0.1, 0.3, 0.6954, 1.0, 3.0, 30.0)]
    for a, b in zip(gs, gs[1:]):
        assert b.R < a.R and b.d_min < a.d_min and b.d_bar < a.d_bar
        assert b.ratio == pytest.approx(a.ratio)  # zeta_1, zeta_2 do not depend on gamma
    big = gs[-1]
    assert big.R == big.R_eq38 > big.R_eq41  # gamma > 1: the printed eq (41) is too small
    assert 0.0 < big.T < math.inf


def test_T_follows_eq_43_and_vanishes_inside():
    g = compute_guarantee(PAPER, PLANT, (-2.0, 2.0), t_range=(0.0, 3.0), r=50.0)
    z1, z2, z3, db = g.zeta1, g.zeta2, g.zeta3, g.d_bar
    T = (z2 * 50.0**2 - z1**2 / z2 * db**2) / (z3 * z1 / z2 * db**2 - 1 / (4 * PAPER.gamma))
    assert g.T == pytest.approx(T) and g.T > 0
    assert g.d_r == pytest.approx(g.ratio * 50.0)
    inside = compute_guarantee(PAPER, PLANT, (-2.0, 2.0), t_range=(0.0, 3.0), r=0.1)
    assert inside.T == 0.0 and inside.d_r == pytest.approx(inside.d_min)


def test_mapping_to_y_matches_the_core_transformation():
    lo, hi, L = PAPER.y_min, PAPER.y_max, PAPER.L
    for x_op in (-64.0, -3.0, 0.0, 0.7, 20.0, 64.29):
        for d in (1e-6, 0.3, 5.0, 200.0):
            direct = max(abs(to_y(x_op + d, lo, hi) - to_y(x_op, lo, hi)),
                         abs(to_y(x_op, lo, hi) - to_y(x_op - d, lo, hi)))
            assert float(y_error_bound(x_op, d, L)) == pytest.approx(direct, rel=1e-7, abs=1e-15)
        # first order: e_y = (L/pi) e_x / (1 + x^2), i.e. eq (11)
        assert float(y_error_bound(x_op, 1e-7, L)) == pytest.approx(
            vel_to_y(x_op, 1e-7, lo, hi), rel=1e-5)
    # the worst case over a region is the largest pointwise value
    xs = np.linspace(-5.0, 30.0, 70001)
    for d in (0.5, 4.0, 100.0):
        assert worst_y_error((-5.0, 30.0), d, L) == pytest.approx(
            float(np.max(y_error_bound(xs, d, L))), rel=1e-8)
    g = compute_guarantee(PAPER, PLANT, (1.0, 60.0), t_range=(0.0, 1.0),
                          x_op=to_x(0.1, lo, hi))
    assert g.d_bar_y_op == pytest.approx(float(y_error_bound(g.x_op, g.d_bar, L)))
    assert g.d_bar_y <= L


def test_a_priori_region_exists_for_large_gamma_only():
    assert invariant_region(PAPER, PLANT, (-0.5, 0.5), r=0.01, t_range=(0.0, 3.0)) is None
    g = invariant_region(PAPER.replace(gamma=100.0), PLANT, (-0.5, 0.5), r=0.01,
                         t_range=(0.0, 3.0))
    assert g is not None and g.bounded
    assert g.x_range[0] <= -0.5 - g.d_r * (1 - 1e-6) and g.x_range[1] >= 0.5 + g.d_r * (1 - 1e-6)


@pytest.fixture(scope="module")
def sine_run():
    sc = load_scenario(SCENARIOS / "paper_sim_sine_constrained.toml").with_overrides(
        [], None, 3.0, None)
    return sc, run_reference(sc)


def test_reference_run_measured_beside_the_bound(sine_run):
    sc, res = sine_run
    assert res.completed
    text, data = guarantee_report(sc, res)
    json.dumps(data, allow_nan=False)
    g, m, a = data["guarantee"], data["measured"], data["assumptions"]
    # the measured ultimate error: max |e| over the last 20 % of the run, from controller.e
    t, e = res.time, res.columns["controller.e"]
    w = t >= 0.8 * t[-1]
    assert m["window"] == [pytest.approx(t[w][0], abs=0.011), pytest.approx(3.0)]  # 10 ms grid
    assert m["max_abs_e_y"] == pytest.approx(np.abs(e[w]).max(), rel=1e-9)
    assert m["max_abs_e_y_run"] == pytest.approx(0.05)  # e(0) = 50 mm
    assert g["bounded"] and 0.0 < m["max_norm_delta"]
    assert m["inside_ultimate"] and m["ratio_ultimate"] < 1.0
    assert m["margin_ultimate"] == pytest.approx(g["d_bar"] - m["max_norm_delta"])
    assert m["inside_uniform"] and m["inside_uniform_y"]
    x = res.columns["controller.x"]
    assert g["x_range"] == [pytest.approx(x.min()), pytest.approx(x.max())]
    assert data["whole_interval"]["bounded"] is False
    # the assumptions hold on this run: rho bounds Phi, dH/dt/2 - C <= 0
    assert a["rho_bounds_phi"] and a["mass_in_set"] and a["W_nonpositive"]
    # eq (38) itself, with dV/dt from finite differences of V (eq 26) on the samples
    assert a["Vdot_bound_holds"] and a["max_Vdot_minus_bound"] < 0.0
    assert not a["self_consistent"]  # the guarantee is a posteriori only
    for label in ("zeta_1 (eq 29)", "T(d_bar, r) (eq 43)", "max |e| (y, mm)",
                  "rho >= |Phi|"):
        assert label in text
    assert render_table(g).startswith("quantity")


def test_pushes_beyond_F_max_and_a_small_mass_set_are_reported():
    """The experiment's 3 N push at 7 s exceeds F_max = 1 N: rho no longer bounds Phi."""
    sc = load_scenario(SCENARIOS / "paper_exp_sine_constrained.toml").with_overrides(
        ["controller.dM_max=0.1"], None, 7.3, None)
    data = guarantee_for_run(sc, run_reference(sc))
    a = data["assumptions"]
    assert a["max_abs_F_ext"] == pytest.approx(3.0) and a["F_max"] == 1.0
    assert not a["rho_bounds_phi"] and a["max_phi_minus_rho"] > 0.0
    assert not a["mass_in_set"]  # m(t) = 1.4 + 5 sin(0.01 t) > m_n + 0.1 after 2 s
    assert a["W_nonpositive"]
    assert not a["Vdot_bound_holds"]  # the push breaks eq (38) on this run
    table = render_table(data)
    assert "rho >= |Phi| (eq 22): max |Phi| - rho" in table


def test_guarantee_module_does_not_import_fmpy():
    code = ("import sys, pmlm_model.verification.guarantee, pmlm_model.cosim.run.reference_run; "
            "print(any(m == 'fmpy' or m.startswith('fmpy.') for m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "False"
