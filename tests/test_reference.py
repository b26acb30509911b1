"""Tests of the reference (oracle) solutions in solver/reference.py.

The oracles must be trustworthy on their own, so each is checked against (i) closed-form
limits, (ii) convergence in the number of basis functions N (hat functions on the
graded mesh), and (iii) global balances that the discretisation does not enforce.

Reference numbers REF_* were obtained once with N = 400, 800, 1600 and Richardson
extrapolation using the observed convergence order (1.7-1.9); their uncertainty is
~1e-6 relative (the spread between extrapolations with grading exponents 3 and 4).
"""

import math

import numpy as np
import pytest

from solver import reference as R

REF_M0 = dict(gamma=0.6154113, Omega0=1.1258346, Pi0=0.5448171)  # K_m = 0
REF_TABLE2 = dict(gamma=0.6138760, Omega0=1.1271428, Pi0=0.5457140)  # K_m = 0.45610
REF_EXP = dict(c=3.5791059, Omega0=3.290203)

# paper table 2
E, NU, MU, Q0, KIC = 30e9, 0.35, 0.01, 5e-4, 1e6


# ---------------------------------------------------------------------------
# 1. Griffith / Sneddon
# ---------------------------------------------------------------------------
def test_sneddon_griffith_consistency():
    l, p, Ep = 2.0, 3e6, 30e9
    x = np.array([0.0, 1.0, 2.0, 3.0])
    w = R.sneddon_opening(x, l, p, Ep)
    assert w[0] == pytest.approx(4 * p * l / Ep, rel=1e-15)
    assert w[1] == pytest.approx(4 * p / Ep * math.sqrt(3.0), rel=1e-15)
    assert w[2] == 0.0 and w[3] == 0.0
    # LEFM tip asymptote w ~ (K'/E') sqrt(l - x) with K' = 4 sqrt(2/pi) K_I (paper 2.10)
    KI = R.griffith_KI(p, l)
    assert KI == pytest.approx(p * math.sqrt(math.pi * l), rel=1e-15)
    s = 1e-8 * l
    Kp = 4 * math.sqrt(2 / math.pi) * KI
    # exact up to the (1 + s/(2l))^{1/2} factor -> 1e-8 relative
    assert R.sneddon_opening(l - s, l, p, Ep) == pytest.approx(Kp / Ep * math.sqrt(s), rel=1e-7)


# ---------------------------------------------------------------------------
# discretisation building blocks
# ---------------------------------------------------------------------------
def test_elasticity_operator_second_order():
    """Hat-basis elasticity on Omega = (1-xi^2)^{3/2}, exact Pi = (3/8)(1 - 2 xi^2)
    (finite Hilbert transform of sqrt(1-s^2) U_1(s) is T_2).  Error must fall ~N^-2
    away from the tip (the last elements see the non-smooth s^{3/2} tip): demand a
    factor > 3 per doubling of N in the bulk xi < 0.9, and < 2e-4 at N = 200
    (observed 1.1e-4, i.e. ~0.3 h^2 with h = 4/N at the inlet)."""
    errs = []
    for N in (50, 100, 200):
        M = R._Mesh(N)
        P = M.H @ (1 - M.x[:N] ** 2) ** 1.5 / (4 * math.pi)
        bulk = M.m < 0.9
        errs.append(np.max(np.abs(P - 3 / 8 * (1 - 2 * M.m ** 2))[bulk]))
    assert errs[0] / errs[1] > 3 and errs[1] / errs[2] > 3
    assert errs[-1] < 2e-4


def test_log_enrichment_pressure():
    """Omega* (inlet point-source function) has pressure 2 - pi|xi| and zero K_I."""
    M = R._Mesh(400)
    P = M.H @ R._omega_star(M.x[:400]) / (4 * math.pi)
    bulk = (M.m > 0.05) & (M.m < 0.9)
    # O(h) accurate only because Omega* itself has the xi^2 ln xi term; 1e-3 is ~10 h^2
    assert np.max(np.abs(P - (2 - math.pi * M.m))[bulk]) < 1e-3
    # closed-form int_0^1 Omega* = 2 pi / 3 vs. quadrature
    x = np.linspace(0, 1, 200001)
    assert np.trapezoid(R._omega_star(x), x) == pytest.approx(2 * math.pi / 3, rel=1e-6)


# ---------------------------------------------------------------------------
# 2. KGD
# ---------------------------------------------------------------------------
def test_kgd_viscosity_vertex():
    g, W0, P0 = R.kgd_self_similar(0.0)
    # Adachi & Detournay (2002) quote gamma = 0.6152 from a truncated Gegenbauer series;
    # our converged value is 0.61541 -> 3.4e-4 relative difference, so allow 1e-3.
    assert g == pytest.approx(R.GAMMA_M0_PUBLISHED, rel=1e-3)
    # against our own high-resolution reference: defaults are accurate to 1e-5
    assert g == pytest.approx(REF_M0["gamma"], rel=1e-5)
    assert W0 == pytest.approx(REF_M0["Omega0"], rel=2e-5)
    assert P0 == pytest.approx(REF_M0["Pi0"], rel=1e-5)
    # viscous tip asymptote Omega ~ beta_m (2/3)^{1/3} gamma (1-xi)^{2/3}
    # (w ~ beta_m (mu' V/E')^{1/3} s^{2/3} with V = dl/dt = 2l/(3t)); the approach to the
    # asymptote is slow (next term ~ (1-xi)^{0.14}), 1% at 1-xi = 1e-3, 0.2% at 1e-4.
    xi = np.array([0.999, 0.9999])
    Om, _ = R.kgd_profile(0.0, xi, N=400)
    ratio = Om / (R.BETA_M * (2 / 3) ** (1 / 3) * g * (1 - xi) ** (2 / 3))
    assert abs(ratio[0] - 1) < 1e-2 and abs(ratio[1] - 1) < 3e-3


@pytest.mark.parametrize("Km", [8.0, 16.0])
def test_kgd_toughness_vertex(Km):
    """Large K_m -> Griffith crack with K_I = K_Ic and volume Q0 t; the viscous correction
    is O(M) with M = K_m^-4 (Garagash 2006): the observed coefficients
    |f/f_k - 1| K_m^4 are 2.9 (gamma), 4.0 (Omega0), 9.7 (Pi0), so tolerances of
    4, 5 and 12 times K_m^-4."""
    g, W0, P0 = R.kgd_self_similar(Km)
    gk, Wk, Pk = R.kgd_toughness_vertex(Km)
    M = Km ** -4
    assert abs(g / gk - 1) < 4 * M and abs(W0 / Wk - 1) < 5 * M and abs(P0 / Pk - 1) < 12 * M
    # the deviation is really O(K_m^-4): its scaled value is within 5% of 2.9
    assert (1 - g / gk) / M == pytest.approx(2.9, rel=0.05)


def test_kgd_toughness_vertex_formula():
    """gamma_k reproduces l = (2 sqrt2/pi)^{2/3} (E' Q0 t / K')^{2/3} and the Griffith K_I."""
    Ep, mup, Kp = R.material_scales(E, NU, MU, KIC)
    t, Km = 7.0, 3.0
    Q = (Kp / Km) ** 4 / (Ep ** 3 * mup)  # rate giving K_m = 3
    L, eps = R.kgd_scales(t, Ep, mup, Q)
    gk, Wk, Pk = R.kgd_toughness_vertex(Km)
    l = gk * L
    assert l == pytest.approx((2 * math.sqrt(2) / math.pi) ** (2 / 3) * (Ep * Q * t / Kp) ** (2 / 3), rel=1e-12)
    p = eps * Ep * Pk
    assert R.griffith_KI(p, l) == pytest.approx(KIC, rel=1e-12)
    # volume: pi l * w(0)/2 ... int Sneddon = 2 pi p l^2 / E' = Q t
    assert 2 * math.pi * p * l * l / Ep == pytest.approx(Q * t, rel=1e-12)


@pytest.mark.parametrize("Km", [0.0, 0.4561])
def test_kgd_convergence(Km):
    """Error decreases with the number of basis functions N: successive differences fall
    by a factor > 2.5 per doubling (observed 2.6-3.9, i.e. order 1.4-1.9, the order
    being limited by the (1-xi)^{2/3} tip on the hat basis) and the extrapolated default
    lies within 1e-5 (gamma, Pi0) / 2e-5 (Omega0) of the N = 1600 reference."""
    vals = np.array([R._kgd_values(Km, N) for N in (50, 100, 200, 400)])
    d = np.abs(np.diff(vals, axis=0))
    assert np.all(d[1:] * 2.5 < d[:-1])
    ref = REF_M0 if Km == 0 else REF_TABLE2
    g, W0, P0 = R.kgd_self_similar(Km)
    assert g == pytest.approx(ref["gamma"], rel=1e-5)
    assert W0 == pytest.approx(ref["Omega0"], rel=2e-5)
    assert P0 == pytest.approx(ref["Pi0"], rel=1e-5)


def _balances_kgd(s):
    """(volume, energy residuals) from the interpolated profile of a _KGD solution.

    volume:  gamma int_{-1}^1 Omega = 1
    energy:  Pi0 = (2 gamma/3) int_0^1 Pi Omega + (2/gamma) int_0^1 Omega^3 Pi'^2
                   + (pi/24) gamma K_m^2
    (input power p(0) Q0 = dU/dt + viscous dissipation + 2 G_c dl/dt with G_c = K_Ic^2/E',
    written in the self-similar variables).  The dissipation uses Omega^3 Pi' from the
    lubrication relation, so it tests the elasticity-lubrication coupling globally.
    """
    g, Km = s.gamma, s.Km
    eta = np.linspace(0, 1 - 1e-3, 200001)  # xi = 1 - (1-eta)^4; tail beyond 1-1e-12 ~ 1e-8
    x, dx = 1 - (1 - eta) ** 4, 4 * (1 - eta) ** 3
    W, P = s.opening(x), s.pressure(x)
    cum = np.concatenate([[0], np.cumsum(0.5 * (W[1:] * dx[1:] + W[:-1] * dx[:-1]) * np.diff(eta))])
    I = cum[-1] - cum  # int_x^1 Omega (tail beyond the grid < 1e-8)
    G = (2 / 3) * x * W + I
    vol = 2 * g * np.trapezoid(W * dx, eta) - 1
    en = (2 * g / 3) * np.trapezoid(W * P * dx, eta) + (2 / g) * np.trapezoid(g ** 4 * G ** 2 / W ** 3 * dx, eta) \
        + math.pi / 24 * g * Km ** 2
    return vol, en / s.Pi0 - 1


def test_kgd_balances_table2():
    """Volume balance (enforced by the scheme; checks the profile interpolation): measured
    4.5e-11, required 1e-9; energy balance (not enforced, converging ~N^-1.7): measured 5.4e-6 at
    N = 800, required 2e-5."""
    s = R._KGD(0.4561, 800)
    vol, en = _balances_kgd(s)
    assert abs(vol) < 1e-9
    assert abs(en) < 2e-5


def test_kgd_table2_si():
    """Paper table 2: K_m = 0.456; l, w0, p0 obey the self-similar time scaling and the
    dimensionless values of kgd_self_similar (accuracy 1e-5 relative, see above)."""
    Ep, mup, Kp = R.material_scales(E, NU, MU, KIC)
    Km = R.kgd_Km(Ep, mup, Kp, Q0)
    assert Km == pytest.approx(0.4561, abs=1e-4)
    t = np.array([1.0, 10.0, 100.0])
    l, w0, p0 = R.kgd_solution(t, Ep, mup, Kp, Q0)
    assert np.allclose(l[1:] / l[:-1], 10 ** (2 / 3), rtol=1e-12)
    assert np.allclose(w0[1:] / w0[:-1], 10 ** (1 / 3), rtol=1e-12)
    assert np.allclose(p0[1:] / p0[:-1], 10 ** (-1 / 3), rtol=1e-12)
    L, eps = R.kgd_scales(1.0, Ep, mup, Q0)
    assert l[0] == pytest.approx(REF_TABLE2["gamma"] * L, rel=1e-5)
    assert w0[0] == pytest.approx(REF_TABLE2["Omega0"] * eps * L, rel=2e-5)
    assert p0[0] == pytest.approx(REF_TABLE2["Pi0"] * eps * Ep, rel=1e-5)
    # K_m = 0.46 is close to the viscosity vertex: gamma within 0.3% of the M value
    assert l[0] / L == pytest.approx(REF_M0["gamma"], rel=3e-3)


# ---------------------------------------------------------------------------
# 3. exponential growth at constant inlet pressure
# ---------------------------------------------------------------------------
def test_exponential_convergence():
    """c and Omega(0) converge with N (factor > 2.8 per doubling); the default
    (extrapolated 400/800) agrees with the N = 1600 reference to 5e-6 relative."""
    vals = np.array([(s.lam, s.Omega0) for s in (R._Exponential(N) for N in (50, 100, 200, 400))])
    d = np.abs(np.diff(vals, axis=0))
    assert np.all(d[1:] * 2.8 < d[:-1])
    c, xi, Om, Pi = R.exponential_growth()
    assert c == pytest.approx(REF_EXP["c"], rel=5e-6)
    assert R.Omega0 == pytest.approx(REF_EXP["Omega0"], rel=5e-6)
    assert R.exponential_Omega0() == R.Omega0


def test_exponential_profile_and_balances():
    c, xi, Om, Pi = R.exponential_growth()
    s = R._exp_solution(R._EXP_N)
    # inlet pressure Pi(0) = P_w (imposed; exact up to round-off)
    assert Pi[0] == pytest.approx(1.0, abs=1e-10)
    assert Om[0] == pytest.approx(REF_EXP["Omega0"], rel=1e-4)
    # volume balance 2 c int_0^1 Omega = -Omega(0)^3 Pi'(0+), both sides from the returned
    # node arrays (trapezoid of Omega; slope of the quadratic through the first three
    # pressure nodes): these O(h^2) quadrature / difference errors measure 8.9e-5 at N = 800,
    # required 3e-4
    vol = 2 * c * np.trapezoid(np.append(Om, 0.0), np.append(xi, 1.0))
    dP0 = np.polyfit(xi[:3], Pi[:3], 2)[1]
    assert -Om[0] ** 3 * dP0 == pytest.approx(vol, rel=3e-4)
    # energy balance (not enforced): 2c int Omega = c int Pi Omega + int Omega^3 Pi'^2;
    # measured 4.1e-5 (the truncated tip and the quadrature), required 1.5e-4
    eta = np.linspace(0, 1 - 1e-3, 200001)
    x, dx = 1 - (1 - eta) ** 4, 4 * (1 - eta) ** 3
    W, P = s.opening(x), s.pressure(x)
    cum = np.concatenate([[0], np.cumsum(0.5 * (W[1:] * dx[1:] + W[:-1] * dx[:-1]) * np.diff(eta))])
    G = x * W + 2 * (cum[-1] - cum)
    lhs = 2 * s.lam * np.trapezoid(W * dx, eta)
    rhs = s.lam * np.trapezoid(W * P * dx, eta) + np.trapezoid(s.lam ** 2 * G ** 2 / W ** 3 * dx, eta)
    assert rhs / lhs - 1 == pytest.approx(0.0, abs=1.5e-4)
    # viscous tip Omega ~ beta_m c^{1/3} (1-xi)^{2/3} (slow approach, cf. KGD test)
    t = np.array([0.999, 0.9999])
    ratio = s.opening(t) / (R.BETA_M * s.lam ** (1 / 3) * (1 - t) ** (2 / 3))
    assert abs(ratio[0] - 1) < 1e-2 and abs(ratio[1] - 1) < 3e-3
