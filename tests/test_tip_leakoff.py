"""Tests of solver.tip_leakoff, the k-m-mtilde tip asymptote with Carter leak-off.

Reference accuracy (measured when the module was written, see notes/README-tip.md): the table's
w_hat agrees with a 24 nodes/decade solve (Richardson 12/24) to 2e-7 relative at any (x, chi),
nodes or not; the excess E over LEFM to 1e-6 (4e-6 below the table, x < 1e-24).  Tolerances
below are a few times that unless stated otherwise.  Units E' = mu' = 1; with K' = V = 1 the
dimensional functions are the universal ones: s = x, w = w_hat, C' = chi / 2.
"""
import mpmath
import numpy as np
import pytest
from scipy.integrate import quad

import solver.flow as F
import solver.tip as Tp
import solver.tip_leakoff as L
from solver.tip import BETA_M
from solver.tip_leakoff import (BETA_MT, CHI_MAX, front_speed_leak, local_exponent_leak,
                                tip_opening_leak, tip_volume_leak)


@pytest.fixture(scope="module")
def T():
    return L.tables()


def w_hat(x, chi, T):
    return tip_opening_leak(x, 1.0, 1.0, 0.5 * chi, T) if chi > 0 else Tp.tip_opening(x, 1.0, 1.0)


# ------------------------------------------------------------------------------ vertices
def test_beta_mt_from_mellin_identity():
    """mtilde vertex: w = B s^{5/8} with dp/ds = 2C' V^{1/2} s^{1/2} / w^3 (2C' = V = 1) must be
    returned by (E): B = -(4/pi) B^-3 int G(e^v) e^{(5/8-1) v} dv (s = 1, t = e^v), i.e.
    B^4 = -(4/pi) I.  I by quad (as test_tip's Mellin test), independent of the closed form
    4/(15(sqrt2-1))^{1/4} and of c(5/8) = 15(sqrt2-1)/256.  Tolerance 1e-8: quad accuracy."""
    mu = 5.0 / 8.0
    f = lambda v: Tp.kernel_G(np.array([v]))[0] * np.exp((mu - 1.0) * v)
    Lv = 200.0
    I = (quad(f, -Lv, 0, limit=400, epsabs=0, epsrel=1e-12)[0]
         + quad(f, 0, Lv, limit=400, epsabs=0, epsrel=1e-12)[0]
         - 4.0 * np.exp(-(mu - 0.5) * Lv) / (mu - 0.5) - 4.0 / 3.0 * np.exp(-(1.5 - mu) * Lv) / (1.5 - mu))
    assert (-4.0 / np.pi * I) ** 0.25 == pytest.approx(BETA_MT, rel=1e-8)
    assert BETA_MT == pytest.approx(2.5336, abs=1e-4)                 # literature value
    assert L.c_mellin(mu) == pytest.approx(15 * (np.sqrt(2) - 1) / 256, rel=1e-14)
    assert BETA_MT ** 4 * L.c_mellin(mu) == pytest.approx(1.0, rel=1e-14)


def test_series_coefficients():
    """Forced far-field terms (hand derivation in the module docstring): a1 = chi/(2 beta_m)
    (w = (chi/2) x^{1/2}, null space of the pressure operator), a2 = -3 a1^2, a3 = 64 a1^3; and
    b1 = beta_mt / (c(3/4)/c(5/8) + 3) of the m-mtilde solution near its mtilde vertex.  These
    follow from the Mellin multipliers c(1/3) = -beta_m^-3, c(1/6) = -1.875 beta_m^-3 exactly."""
    for chi in (0.1, 1.0, 37.0):
        a = L.far_coefficients(chi)[0].real
        a1 = chi / (2 * BETA_M)
        assert a[1] == pytest.approx(a1, rel=1e-13)
        assert a[2] == pytest.approx(-3 * a1 ** 2, rel=1e-12)
        assert a[3] == pytest.approx(64 * a1 ** 3, rel=1e-12)
        # h = t dp/dt: the a1 term does not change h at first order (H_1 = 0)
        assert abs(L.far_coefficients(chi)[1][1]) < 1e-14 * chi
    b = L.near_mt_coefficients()
    assert b[1] == pytest.approx(BETA_MT / (L.c_mellin(0.75) / L.c_mellin(0.625) + 3), rel=1e-13)


def test_k_vertex_expansion():
    """x -> 0: w_hat = x^{1/2} + 4 pi (1+chi) x + C3 x^{3/2} ln x + d x^{3/2}, C3 =
    (64/3)(1+chi)(2+3chi).  From the solved rows over 1e-24..1e-20: d must be constant (it
    drifts like ln x if C3 is wrong: by ~20 % here) to 2 % (measured <= 1.2 %; the d term is
    ~1e-8 of e = w_hat - x^{1/2}, which the solve carries to ~1e-12)."""
    t = L.built()
    x = t["x"]
    sel = (x >= 1e-24 * (1 - 1e-9)) & (x <= 1e-20 * (1 + 1e-9))
    xx = x[sel]
    for j in (4, 10, 20, 30):
        chi, e = t["chis"][j], t["e"][j][sel]
        d = (e - 4 * np.pi * (1 + chi) * xx - L.near_c3(chi) * xx ** 1.5 * np.log(xx)) / xx ** 1.5
        assert np.ptp(d) < 0.02 * abs(d.mean())
        d0 = (e - 4 * np.pi * (1 + chi) * xx) / xx ** 1.5
        assert np.ptp(d0) > 0.15 * abs(d0.mean())


def test_mtilde_approach_exponent(T):
    """From the k side the solution reaches the mtilde vertex like z^{LAM_MT - 5/8}, z = x chi^2,
    LAM_MT = 0.0700 the root of c(mu) + 3 c(5/8) = 0 (linearised mtilde vertex).  Local slope of
    ln|w/(mt (1 + b-series)) - 1| over z = 1e3..1e6 (deviation 1e-4..3e-6, above the table's
    2e-7): measured within 0.4 % of -0.555; tolerance 0.01 absolute."""
    assert L.c_mellin(L.LAM_MT) + 3 * L.c_mellin(0.625) == pytest.approx(0.0, abs=1e-14)
    assert 0.0 < L.LAM_MT < 0.5
    b = L.near_mt_coefficients()
    zs = np.array([1e3, 1e4, 1e5, 1e6])
    for chi in (1e3, 2.2e4, 1e6):
        x = zs / chi ** 2
        xi = x / chi ** 6
        corr = 1 + b[1] * xi ** 0.125 + b[2] * xi ** 0.25 + b[3] * xi ** 0.375
        w = np.array([w_hat(xx, chi, T) for xx in x])
        dev = w / (BETA_MT * chi ** 0.25 * x ** 0.625 * corr) - 1
        slope = np.diff(np.log(np.abs(dev))) / np.diff(np.log(zs))
        assert np.all(np.abs(slope - (L.LAM_MT - 0.625)) < 0.01)


def test_lefm_limit():
    """V -> 0: vol -> (2/3) K' h^{3/2}, and the excess over it follows the k vertex
    E = 2 pi (1 + chi) x^2: vol - vol_K = 2 pi h^2 V / K'^2 + 4 pi C' h^2 V^{1/2} / K'^3 (the
    leak-off part dominates: dvol/dV ~ V^{-1/2}).  Relative error of that two-term form is the
    next k term, (32/(3 pi))(2 + 3 chi) x^{1/2} ln x relative; bound 3 (2+3chi) x^{1/2}(|ln x|+1)
    plus the excess accuracy 1e-5."""
    h, K, C = 0.5, 1.3, 0.3
    for V in (1e-4, 1e-6, 1e-8, 1e-10, 1e-14):
        vol, dh, dV = tip_volume_leak(h, V, K, C, L.tables())
        vK = 2 / 3 * K * h ** 1.5
        x, chi = h * V ** 2 / K ** 6, 2 * C / (K * np.sqrt(V))
        pred = 2 * np.pi * h ** 2 * V / K ** 2 + 4 * np.pi * C * h ** 2 * np.sqrt(V) / K ** 3
        tol = 3 * (2 + 3 * chi) * np.sqrt(x) * (abs(np.log(x)) + 1) + 1e-5
        assert (vol - vK) / pred == pytest.approx(1.0, abs=tol)
        # dvol/dV: d/dV of the two-term form
        dpred = 2 * np.pi * h ** 2 / K ** 2 + 2 * np.pi * C * h ** 2 / np.sqrt(V) / K ** 3
        assert dV / dpred == pytest.approx(1.0, abs=tol)
    assert tip_volume_leak(h, 0.0, K, C, L.tables()) == (vK, K * np.sqrt(h), np.inf)


def test_viscous_vertex_far_field(T):
    """x -> inf: the m vertex with the forced leak-off terms, w_hat = beta_m x^{2/3}
    (1 + a1 y + a2 y^2 + a3 y^3), y = x^{-1/6}, at x = max((1e3 a1)^6, 1e16), i.e. a1 y <= 1e-3
    and 27 to 40 decades inside the table (the solution there is the equation's, not the
    imposed tail).  Omitted: a4 y^4 < 1e-10 and the free term A x^{lam}, ~4e-9 at x = 1e16.
    Tolerance 5e-7 (table).  Control: dropping the a1 term misses by a1 y (3e-6 to 1e-3), i.e.
    the x^{1/2} term w = C' (s/V)^{1/2} is in the numerical solution."""
    for chi in (1e-2, 1.0, 30.0, 1e3):
        a = L.far_coefficients(chi)[0].real
        x = max((1e3 * a[1]) ** 6, 1e16)
        y = x ** (-1 / 6)
        series = BETA_M * x ** (2 / 3) * (1 + a[1] * y + a[2] * y ** 2 + a[3] * y ** 3)
        w = w_hat(x, chi, T)
        assert w / series == pytest.approx(1.0, abs=5e-7)
        assert abs(w / (series - BETA_M * x ** (2 / 3) * a[1] * y) - 1) > 0.9 * a[1] * y
    # dimensional, C' -> 0 at fixed s: w -> beta_m V^{1/3} s^{2/3} (K' = 0: no toughness term);
    # relative gap a1 y = C'/(beta_m) (V s)^{-1/6} V^{-1/3}... = (C'/beta_m) V^{-1/2} (s V^2)^{-1/6}
    s, V = 2.0, 3.0
    for C in (1e-2, 1e-4, 1e-6):
        ratio = tip_opening_leak(s, V, 0.0, C, T) / (BETA_M * V ** (1 / 3) * s ** (2 / 3))
        x = s * V ** 2 / (2 * C / np.sqrt(V)) ** 6          # s / l_mmt... in units of l_mk chi^6
        a1y = 0.5 / BETA_M * x ** (-1 / 6)
        assert ratio - 1 == pytest.approx(a1y, rel=0.02)


def test_mtilde_vertex_intermediate(T):
    """The mtilde vertex w = beta_mt (4 C'^2 V)^{1/8} s^{5/8} is an INTERMEDIATE asymptote, on
    chi^{-2} << x << chi^6 (the storage flux V w ~ s^{5/8} outgrows the leak flux ~ s^{1/2}, so
    the far field is always the m vertex).  Its approach from the k side decays like
    z^{-0.55} (z = x chi^2), from the m side slowly, w = mt (1 + b1 xi^{1/8} + b2 xi^{1/4} +
    b3 xi^{3/8}), xi = x / chi^6.  At z = chi^{3.2} the k side is < 1e-7 and b4 xi^{1/2} < 1e-7
    for chi >= 1e3; tolerance 1e-6 (table 2e-7).  Control: the bare vertex misses by the b1
    term, 8e-6 to 0.03."""
    b = L.near_mt_coefficients()
    for chi in (1e3, 1e4, 1e5, 1e6, 1e8):
        x = chi ** 1.2                 # z = chi^3.2, xi = chi^-4.8; b1 xi^{1/8} = 8e-6 at 1e8
        xi = x / chi ** 6
        corr = 1 + b[1] * xi ** 0.125 + b[2] * xi ** 0.25 + b[3] * xi ** 0.375
        mt = BETA_MT * chi ** 0.25 * x ** 0.625
        w = w_hat(x, chi, T)
        assert w / (mt * corr) == pytest.approx(1.0, abs=1e-6)
        assert abs(w / mt - 1) > 0.5 * b[1] * xi ** 0.125 > 2e-6
    # dimensional, K' = 0: the m-mtilde family near the tip, in its table part (xi > 1e-24)
    # and in its series part
    V, C = 0.7, 0.2
    lmmt = (2 * C) ** 6 / V ** 5
    for xi in (1e-10, 1e-20, 1e-30):
        s = xi * lmmt
        corr = 1 + b[1] * xi ** 0.125 + b[2] * xi ** 0.25 + b[3] * xi ** 0.375
        w = tip_opening_leak(s, V, 0.0, C, T)
        assert w / (BETA_MT * (4 * C * C * V) ** 0.125 * s ** 0.625 * corr) == pytest.approx(1.0, abs=1e-6)


# ------------------------------------------------------------------------------ C' = 0
def test_cp_zero_is_solver_tip(T):
    """C' = 0 calls solver.tip / solver.flow (identical results); C' -> 0+ meets them: the
    chi = 0 row is solver.tip's own values at our nodes, so the gap is the difference of the two
    Hermite interpolations (12 vs 24 nodes/decade): measured 4e-10 (vol), 8e-9 (w), 8e-8
    (dvol/dV) at chi = 2e-9; tolerances 2e-9, 3e-8, 3e-7."""
    for h, V, K in [(0.3, 1e-3, 1.0), (0.3, 2.0, 0.7), (5.0, 40.0, 1.5), (1e-3, 0.5, 0.0)]:
        assert tip_volume_leak(h, V, K, 0.0, T) == Tp.tip_volume(h, V, K)
        vol = Tp.tip_volume(h, V, K)[0]
        assert front_speed_leak(h, vol / h, K, 0.0, T) == F.front_speed(h, vol / h, K)
        assert local_exponent_leak(h, V, K, 0.0, T) == Tp.local_exponent(h, V, K)
        if K > 0:
            tiny = 1e-9 * K * np.sqrt(V)
            a, b = tip_volume_leak(h, V, K, tiny, T), Tp.tip_volume(h, V, K)
            assert np.all(np.abs(np.array(a) / np.array(b) - 1) < [2e-9, 3e-8, 3e-7])


def test_row0_solved_reproduces_solver_tip():
    """Our own chi = 0 solve (12 nodes/decade, Richardson) against solver.tip's table (24/decade),
    1e-8 <= x <= 1e10: measured 5e-8; tolerance 2e-7."""
    t = L.built()
    x, e = t["x"], t["e"][0]
    sel = (x >= 1e-8) & (x <= 1e10)
    ref = np.array([Tp.universal_opening(xx) for xx in x[sel]])
    assert np.max(np.abs((np.sqrt(x[sel]) + e[sel]) / ref - 1)) < 2e-7


# ------------------------------------------------------------------------------ equation
def _points():
    out = []
    for chi in (0.03, 1.37, 40.0, 3e3, 2e5, 3e6):   # off the zeta nodes; 3e6 > CHI_MAX
        xs = {1e-3 * min(1.0, chi ** -2), min(1.0, chi ** -2), 1.0, max(1.0, chi ** 2),
              max(1.0, 0.1 * chi ** 6)}
        out += [(x, chi) for x in sorted(xs)]
    return out


@pytest.mark.parametrize("x,chi", _points())
def test_integral_equation_residual(x, chi, T):
    """w_hat(x) = x^{1/2} - (4/pi) x int G(t/x) [t/w^2 + chi t^{3/2}/w^3] d ln t with the
    *interpolated* table on the right (adaptive quad in v = ln(t/x), pieces of length 8 over
    |v| <= 160; the rest is < 1e-14 relative).  Tolerance 1e-6 relative: table accuracy 2e-7
    (w) propagated through the integral, plus quadrature (epsrel 1e-10 per piece)."""
    def f(v):
        t = x * np.exp(v)
        w = w_hat(t, chi, T)
        return Tp.kernel_G(np.array([v]))[0] * (t / w ** 2 + chi * t ** 1.5 / w ** 3)
    edges = np.arange(-160.0, 161.0, 8.0)
    I = sum(quad(f, a, b, limit=200, epsabs=0.0, epsrel=1e-10)[0] for a, b in zip(edges[:-1], edges[1:]))
    rhs = np.sqrt(x) - 4.0 / np.pi * x * I
    w = w_hat(x, chi, T)
    assert rhs / w == pytest.approx(1.0, abs=1e-6)
    # the residual is sensitive to chi: the same table at chi (1 + 1e-3) fails it, except where
    # leak-off is negligible
    if chi > 1.0 and 0.1 * chi ** 6 > x > 1e-3 * chi ** -2:
        assert abs(w_hat(x, chi * 1.001, T) / w - 1) > 3e-6


@pytest.mark.parametrize("chi", [1.37, 156.0, 2.2e4])
def test_finer_grid(chi, T):
    """Table (12/decade, bicubic in zeta between rows) at off-node chi against a direct
    24/decade solve (Richardson 12/24) at that chi: measured 1.8e-7; tolerance 5e-7 on w,
    1e-6 on the excess E = Phi - (2/3) x^{3/2} (x >= 1e-24)."""
    with L._one_blas_thread():
        x, e, de = L.solve_rows([chi], per_decade=24)
    w = np.sqrt(x) + e[0]
    G = L._row_table(x, e[0], de[0], chi)[0]
    k = slice(0, None, 7)
    tab = np.array([w_hat(xx, chi, T) for xx in x[k]])
    lex = np.array([L._excess(xx, 1.0, 1.0, chi / 2, T)[0] for xx in x[k]])
    assert np.max(np.abs(tab / w[k] - 1)) < 5e-7
    assert np.max(np.abs(lex - (G[k] - 1.5 * np.log(x[k])))) < 1e-6


def test_beyond_chi_max_against_direct_solve(T):
    """chi > CHI_MAX uses the factorised form (module docstring), error O(1/CHI_MAX).  Direct
    solves at chi = 3e6, 1e7 on a wider grid (1e-28..1e54): measured 1.9e-7 on w, 8e-7 on the
    excess; tolerances 5e-7 and 2e-6 (5e-6 below x = 1e-24, the near continuation)."""
    chis = [1e6, 3e6, 1e7]
    with L._one_blas_thread():
        x, e, de = L.solve_rows(chis, lo=-28, hi=54)
    k = slice(0, None, 5)
    for j, chi in enumerate(chis):
        w = np.sqrt(x) + e[j]
        G = L._row_table(x, e[j], de[j], chi)[0]
        tab = np.array([w_hat(xx, chi, T) for xx in x[k]])
        lex = np.array([L._excess(xx, 1.0, 1.0, chi / 2, T)[0] for xx in x[k]])
        dev = np.abs(lex - (G[k] - 1.5 * np.log(x[k])))
        assert np.max(np.abs(tab / w[k] - 1)) < 5e-7
        assert np.all(dev < np.where(x[k] < 1e-24, 5e-6, 2e-6))


# ------------------------------------------------------------------------------ literature
def _dp_closed_form(K, chi):
    """Dontsov & Peirce (2015) closed form, hat variables: s_hat = x^2/w^3 = g_delta(K_hat,
    C_hat), K_hat = x^{1/2}/w, C_hat = chi x^{1/2}/w; delta from the zeroth-order solution with
    b0 = 0.9912, then C_hat scaled by C2(delta)/C1(delta).  f evaluated in mpmath (the closed
    form cancels badly for large C_hat near K_hat = 1).  Returns (x, w) for K_hat = K."""
    mpmath.mp.dps = 40
    K, C = mpmath.mpf(K), mpmath.mpf(chi) * K

    def f(K, C, c1):
        return (1 - K ** 3 - 1.5 * C * (1 - K ** 2) + 3 * C ** 2 * (1 - K)
                - 3 * C ** 3 * mpmath.log((C + 1) / (C + K))) / (3 * c1)

    C1 = lambda d: 4 * (1 - 2 * d) / (d * (1 - d)) * mpmath.tan(mpmath.pi * d)
    C2 = lambda d: 16 * (1 - 3 * d) / (3 * d * (2 - 3 * d)) * mpmath.tan(1.5 * mpmath.pi * d)
    bm3 = mpmath.mpf(BETA_M) ** 3
    b0 = mpmath.mpf("0.9911799823")
    d = bm3 / 3 * f(K, b0 * C, bm3 / 3) * (1 + b0 * C)
    d = min(max(d, mpmath.mpf("1e-6")), mpmath.mpf(1) / 3 - mpmath.mpf("1e-6"))
    g = f(K, C * C2(d) / C1(d), C1(d))
    return float((g / K ** 3) ** 2), float(g / K ** 4)


@pytest.mark.parametrize("chi", [0.0, 0.1, 1.0, 10.0, 1e3, 1e5, 1e7])
def test_dontsov_peirce_closed_form(chi, T):
    """The closed form (stated accuracy ~1 %) against ours along K_hat in (1e-4, 1 - 1e-6),
    which sweeps the k, mtilde and m regions: we measure at most 1.4e-3 (chi = 0) and 1.0e-3
    (chi >= 1); tolerance 2e-3."""
    Ks = 1 - np.logspace(-6, np.log10(1 - 1e-4), 60)
    dev = []
    for K in Ks:
        x, w = _dp_closed_form(K, chi)
        dev.append(w / w_hat(x, chi, T) - 1)
    assert np.max(np.abs(dev)) < 2e-3


# ------------------------------------------------------------------------------ kernels
def _cases():
    rng = np.random.default_rng(11)
    out = []
    for lchi in np.concatenate((np.linspace(-10, 20, 16), [np.log(CHI_MAX)])):
        for lx in np.linspace(-70, 110, 10):
            h, K = 10 ** rng.uniform(-3, 1), 10 ** rng.uniform(-1, 1)
            # x = h V^2 / K^6 = e^lx and chi = 2C/(K V^1/2) = e^lchi
            V = np.exp(0.5 * (lx - np.log(h)) + 3 * np.log(K))
            C = 0.5 * np.exp(lchi) * K * np.sqrt(V)
            out.append((h, V, K, C))
    for V in (1e-6, 1.0, 1e4):                   # K' = 0
        for C in (1e-6, 1e-2, 1.0, 1e2):
            out.append((0.3, V, 0.0, C))
    return out


@pytest.mark.parametrize("h,V,K,C", _cases())
def test_fd_derivatives_and_inverse(h, V, K, C, T):
    """dvol/dh = w and dvol/dV against central differences (relative step 1e-6): truncation
    ~1e-12, the C1 joints (table edges, x = 1e-24 / 1e47, chi = CHI_MAX, xi = Y_M) up to ~1e-6.
    Tolerance 2e-6 plus the rounding bound 20 eps vol / (step * dvol) (as test_tip).
    front_speed_leak inverts vol / h to 1e-10 relative, widened by the conditioning
    vol / (vol - vol_LEFM) near arrest; its derivatives are those of vol(h, V) - wbar h = 0
    at the V it returns."""
    vol, dh, dV = tip_volume_leak(h, V, K, C, T)
    e = 1e-6
    vol_at = lambda hh, VV: tip_volume_leak(hh, VV, K, C, T)[0]
    fdh = (vol_at(h * (1 + e), V) - vol_at(h * (1 - e), V)) / (2 * e * h)
    fdV = (vol_at(h, V * (1 + e)) - vol_at(h, V * (1 - e))) / (2 * e * V)
    eps = np.finfo(float).eps
    assert fdh == pytest.approx(dh, rel=2e-6 + 20 * eps * vol / (e * h * dh))
    assert fdV == pytest.approx(dV, rel=2e-6 + 20 * eps * vol / (e * V * dV))
    assert dh == tip_opening_leak(h, V, K, C, T) and dV > 0 and dh > 0
    wbar = vol / h
    cond = vol / (vol - 2 / 3 * K * h ** 1.5)
    Vi, dVh, dVw = front_speed_leak(h, wbar, K, C, T)
    assert Vi == pytest.approx(V, rel=1e-10 * cond)
    vi, dhi, dVi = tip_volume_leak(h, Vi, K, C, T)
    assert dVw == pytest.approx(h / dVi, rel=1e-14)
    assert dVh == pytest.approx(-(dhi - wbar) / dVi, rel=1e-14)
    assert dVi == pytest.approx(dV, rel=1e-9 * cond + 2e-6)     # 2e-6: the chi = CHI_MAX joint


def test_front_speed_arrest_and_limits(T):
    """V = 0 at or below the LEFM mean (K_I <= K_Ic); just above it V grows like the square of
    the excess (leak-off: excess ~ 4 pi C' h^2 V^{1/2}/K'^3, so dV/dwbar -> 0). The next term of
    that expansion is relative O(d) at an excess d (measured 1.4e-3, 2.0e-5 at d = 1e-4, 1e-6:
    14-20 d); below d ~ 1e-7 the speed's inversion tolerance takes over (1.7e-6 at d = 1e-8):
    required 30 d + 5e-6."""
    h, K, C = 0.5, 1.0, 0.2
    wk = 2 / 3 * K * np.sqrt(h)
    assert front_speed_leak(h, wk, K, C, T) == (0.0, 0.0, 0.0)
    assert front_speed_leak(h, 0.9 * wk, K, C, T) == (0.0, 0.0, 0.0)
    assert front_speed_leak(h, 0.0, K, C, T) == (0.0, 0.0, 0.0)
    for d in (1e-4, 1e-6, 1e-8):
        V = front_speed_leak(h, wk * (1 + d), K, C, T)[0]
        pred = (wk * d * h * K ** 3 / (4 * np.pi * C * h ** 2)) ** 2
        assert V == pytest.approx(pred, rel=30 * d + 5e-6)
    # K' = 0: any wbar > 0 moves the front; vol ~ V^{1/8} in the mtilde region
    V = front_speed_leak(1e-6, 1e-3, 0.0, 1.0, T)[0]
    assert tip_volume_leak(1e-6, V, 0.0, 1.0, T)[0] == pytest.approx(1e-9, rel=1e-12)


def test_continuity_across_branches(T):
    """Value continuity across chi = CHI_MAX (table -> factorised form), K' -> 0 (factorised ->
    m-mtilde), measured < 1e-9; tolerance 1e-8.  dvol/dV across chi = CHI_MAX: 1e-5 (the
    table's exact d/dchi against the factorised form's, whose difference is O(1/CHI_MAX))."""
    h, K = 0.4, 1.0
    for lx in (-40.0, -20.0, 0.0, 20.0, 60.0):
        V = np.exp(0.5 * (lx - np.log(h)) + 3 * np.log(K))
        C = 0.5 * CHI_MAX * K * np.sqrt(V)
        lo, hi = tip_volume_leak(h, V, K, C * (1 - 1e-12), T), tip_volume_leak(h, V, K, C * (1 + 1e-12), T)
        assert hi[0] / lo[0] == pytest.approx(1.0, abs=1e-8)
        assert hi[1] / lo[1] == pytest.approx(1.0, abs=1e-8)
        assert hi[2] / lo[2] == pytest.approx(1.0, abs=1e-5)
    for V, C in [(1.0, 0.5), (1e-4, 3.0), (1e3, 1e-3)]:
        a, b = tip_volume_leak(h, V, 1e-40, C, T), tip_volume_leak(h, V, 0.0, C, T)
        assert np.allclose(a, b, rtol=1e-8, atol=0)


def test_monotone_and_local_exponent(T):
    """w increasing in s; the local exponent d ln w / d ln s rises from 1/2 (k) through 5/8
    (mtilde, chi >> 1) to 2/3 (m), never outside [1/2, 2/3]; vol increasing in V."""
    x = np.logspace(-30, 60, 901)
    for chi in (0.0, 1.0, 1e4, 1e8):
        w = np.array([w_hat(xx, chi, T) for xx in x])
        assert np.all(np.diff(w) > 0)
        ex = np.array([local_exponent_leak(xx, 1.0, 1.0, chi / 2, T) if chi > 0 else
                       Tp.local_exponent(xx, 1.0, 1.0) for xx in x])
        assert np.all((ex > 0.5 - 1e-6) & (ex < 2 / 3 + 1e-6))
        assert ex[0] == pytest.approx(0.5, abs=1e-3) and ex[-1] == pytest.approx(2 / 3, abs=1e-3)
        if chi >= 1e4:                    # the mtilde plateau at z = chi^3.2 (see above)
            xm = chi ** 1.2
            assert local_exponent_leak(xm, 1.0, 1.0, chi / 2, T) == pytest.approx(0.625, abs=0.005)
    Vs = np.logspace(-12, 8, 300)
    for K, C in [(1.0, 0.3), (0.0, 0.3), (2.0, 1e3)]:
        vols = np.array([tip_volume_leak(0.7, V, K, C, T)[0] for V in Vs])
        assert np.all(np.diff(vols) > 0)
    assert local_exponent_leak(0.3, 0.0, 1.0, 0.2, T) == 0.5
    assert local_exponent_leak(0.3, 0.0, 0.0, 0.2, T) == 0.625
    s = np.logspace(-6, 2, 9)
    th = L.viscous_fraction_leak(s, 1.0, 1.0, 0.3, T)
    ref = [min(max(6 * (local_exponent_leak(si, 1.0, 1.0, 0.3, T) - 0.5), 0.0), 1.0) for si in s]
    assert np.array_equal(th, ref) and np.all(np.diff(th) > 0)
    assert np.array_equal(L.viscous_fraction_leak(s, 1.0, 1.0, 0.0, T), Tp.viscous_fraction(s, 1.0, 1.0))


def test_never_nan(T):
    """Extreme inputs give finite, non-negative numbers (inf only for dvol/dV at V = 0)."""
    ext = [0.0, 1e-200, 1e-30, 1e-8, 1.0, 1e8, 1e30, 1e100]
    for h in ext[1:]:
        for V in ext:
            for K in ext:
                for C in ext[1:]:
                    out = tip_volume_leak(h, V, K, C, T)
                    assert not np.any(np.isnan(out)) and min(out) >= 0
                    assert np.isfinite(out[0]) or h * V > 1e100
                    assert not np.isnan(front_speed_leak(h, out[0] / h, K, C, T)[0])
    assert tip_volume_leak(0.0, 1.0, 1.0, 1.0, T) == (0.0, 0.0, 0.0)


def test_one_blas_thread_restores():
    """The build runs its dense algebra on one OpenBLAS thread and restores the count after."""
    import ctypes
    paths = sorted({ln.split()[-1] for ln in open("/proc/self/maps") if "openblas" in ln.lower()})
    getters = []
    for p in paths:
        lib = ctypes.CDLL(p)
        for nm in ("openblas_get_num_threads", "scipy_openblas_get_num_threads",
                   "scipy_openblas_get_num_threads64_"):
            if hasattr(lib, nm):
                getters.append(getattr(lib, nm))
                break
    assert getters, "no OpenBLAS thread getter found: the test would check nothing"
    before = [g() for g in getters]
    with L._one_blas_thread():
        assert all(g() == 1 for g in getters)
    assert [g() for g in getters] == before


def test_import_does_not_build():
    """The table is built on first use of tables(), not at import (a fresh interpreter)."""
    import subprocess
    import sys
    code = "import solver.tip_leakoff as L; assert L.built.cache_info().currsize == 0"
    subprocess.run([sys.executable, "-c", code], check=True)
