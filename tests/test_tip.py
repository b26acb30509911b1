"""Tests of solver.tip, the universal k-m tip asymptote (see the module docstring).

Tolerances are stated at each assertion.  Reference accuracy: the tabulated w_hat agrees with a
5x finer solve (120 nodes/decade) to 3e-9 at the nodes and 5e-9 between them (measured when
the module was written); the tests allow ~10x that unless stated otherwise.
"""
import time

import mpmath
import numpy as np
import pytest
from scipy.integrate import quad

import solver.tip as T
from solver.tip import BETA_M, tip_opening, tip_speed, tip_volume

W = np.vectorize(T.universal_opening)
PHI = np.vectorize(T.universal_volume)


def G_closed(tau):
    r = np.sqrt(tau)
    return (tau - 1.0) * np.log(abs((1.0 + r) / (1.0 - r))) - 2.0 * r


# ------------------------------------------------------------------------------ kernel
def test_kernel_series_matches_closed_form():
    # mpmath at 40 digits is the truth; the closed form loses ~|G|/max terms digits, so
    # compare there only where it is well conditioned. 1e-13: a few ulps times series length.
    mpmath.mp.dps = 40
    v = np.linspace(-30.0, 30.0, 241)
    v = v[v != 0.0]
    ref = np.array([float((mpmath.e ** mpmath.mpf(x) - 1) * mpmath.log(abs(
        (1 + mpmath.e ** (mpmath.mpf(x) / 2)) / (1 - mpmath.e ** (mpmath.mpf(x) / 2))))
        - 2 * mpmath.e ** (mpmath.mpf(x) / 2)) for x in v])
    assert np.allclose(T.kernel_G(v), ref, rtol=1e-13, atol=0.0)
    assert T.kernel_G(np.array([0.0]))[0] == -2.0


@pytest.mark.parametrize("mu", [0.55, 2.0 / 3.0, 0.8, 1.0 + 1e-4, 1.2, 1.4])
def test_kernel_and_constant_mellin(mu):
    """w = s^mu has dp/ds = mu (mu-1) cot(pi mu)/4 s^{mu-2} (Hilbert transform); (E) must give
    back s^mu with the constant -4/pi for every mu in (1/2, 3/2): this checks the whole
    operator (Mellin multiplier), not just one point.  mu = 2/3 with the lubrication
    dp/ds = beta^-2 s^-4/3 is the viscosity vertex.  Tolerance 1e-8: quad accuracy."""
    f = lambda v: T.kernel_G(np.array([v]))[0] * np.exp((mu - 1.0) * v)   # dt = t dv, s = 1
    L = 200.0                      # beyond +-L the leading terms -4 r, -(4/3) r of G suffice
    I = quad(f, -L, 0, limit=400, epsabs=0, epsrel=1e-12)[0] + \
        quad(f, 0, L, limit=400, epsabs=0, epsrel=1e-12)[0] \
        - 4.0 * np.exp(-(mu - 0.5) * L) / (mu - 0.5) - 4.0 / 3.0 * np.exp(-(1.5 - mu) * L) / (1.5 - mu)
    dpds = mu * (mu - 1.0) / np.tan(np.pi * mu) / 4.0
    assert -4.0 / np.pi * dpds * I == pytest.approx(1.0, rel=1e-8)
    if mu == 2.0 / 3.0:      # the same statement in the vertex form: beta_m^3 = 18 sqrt 3
        assert -4.0 / np.pi * BETA_M ** -2 * I == pytest.approx(BETA_M, rel=1e-8)


def test_far_exponent_root():
    lam = T.LAM_M
    assert 0.0 < lam < 0.5
    assert lam * (lam - 1) / np.tan(np.pi * lam) / 4 + 2 / BETA_M ** 3 == pytest.approx(0, abs=1e-14)
    assert lam == pytest.approx(0.13867, abs=1e-5)   # cf. 0.139, Garagash & Detournay 2000


# ------------------------------------------------------------------------------ vertices
def test_exact_vertices():
    # exact by construction: 1e-14 relative (rounding only)
    for h in (1e-6, 0.3, 7.0):
        for K in (0.1, 1.0, 13.0):
            assert tip_opening(h, 0.0, K) == pytest.approx(K * h ** 0.5, rel=1e-14)
            v, dh, dV = tip_volume(h, 0.0, K)
            assert v == pytest.approx(2 / 3 * K * h ** 1.5, rel=1e-14)
            assert dh == pytest.approx(K * h ** 0.5, rel=1e-14)
            assert dV == pytest.approx(2 * np.pi * h * h / K ** 2, rel=1e-14)
        for V in (1e-3, 1.0, 50.0):
            assert tip_opening(h, V, 0.0) == pytest.approx(BETA_M * V ** (1 / 3) * h ** (2 / 3), rel=1e-14)
            v, dh, dV = tip_volume(h, V, 0.0)
            assert v == pytest.approx(0.6 * BETA_M * V ** (1 / 3) * h ** (5 / 3), rel=1e-14)
            assert dV == pytest.approx(0.2 * BETA_M * V ** (-2 / 3) * h ** (5 / 3), rel=1e-14)


def test_k_vertex_approach():
    """x -> 0: w_hat = x^1/2 + 4 pi x + (128/3) x^3/2 ln x + d x^3/2.  Inside the table the
    fitted d must not drift (it would drift like ln x if 128/3 were wrong): 0.5 % over
    1e-8..1e-6, where the d term is 2e-9..2e-7 of w_hat vs 3e-9 table accuracy."""
    x = T.TABLE["xs"]
    w = T.TABLE["ws"]
    sel = (x >= 1e-8 * (1 - 1e-9)) & (x <= 1e-6 * (1 + 1e-9))
    d = (w[sel] - x[sel] ** 0.5 - 4 * np.pi * x[sel] - 128 / 3 * x[sel] ** 1.5 * np.log(x[sel])) / x[sel] ** 1.5
    assert np.ptp(d) < 5e-3 * abs(d.mean())
    assert d.mean() == pytest.approx(T.TABLE["d"], rel=5e-3)
    # the 3-term expansion vs the table over 1e-8..1e-5: the omitted terms are
    # O(x^3/2 ln^2 x) in w_hat/x^1/2; bound 1e4 x^1.5 (>= 30x that) + 1e-9 (table accuracy)
    sel = (x >= 1e-8 * (1 - 1e-9)) & (x <= 1e-5)
    xx = x[sel]
    three = 1 + 4 * np.pi * xx ** 0.5 + 128 / 3 * xx * np.log(xx) + T.TABLE["d"] * xx
    assert np.all(np.abs(w[sel] / np.sqrt(xx) - three) < 1e4 * xx ** 1.5 + 1e-9)
    # continuous approach to LEFM in dimensional form, V -> 0: w/(K' s^1/2) - 1 -> 4 pi x^1/2,
    # relative error of the 2-term form (32/(3 pi)) x^1/2 ln x + O(x^1/2)
    h, K = 0.37, 2.0
    for V in (1e-3, 1e-5, 1e-7):
        x1 = h * V ** 2 / K ** 6
        ratio = tip_opening(h, V, K) / (K * h ** 0.5)
        assert ratio - 1 == pytest.approx(4 * np.pi * x1 ** 0.5, rel=30 * x1 ** 0.5 * abs(np.log(x1)))


def test_m_vertex_approach():
    """x -> inf: w_hat = beta x^2/3 + A x^lam; A read off the table must be constant (it is not
    if lam is wrong) to 2 % over 1e2..1e6 (A term 1e-3..3e-6 of w_hat vs 3e-9 accuracy)."""
    x, w = T.TABLE["xs"], T.TABLE["ws"]
    sel = (x >= 1e2) & (x <= 1e6)
    A = (w[sel] - BETA_M * x[sel] ** (2 / 3)) / x[sel] ** T.LAM_M
    assert np.ptp(A) < 0.02 * A.mean()
    assert A.mean() == pytest.approx(T.TABLE["A"], rel=0.02)
    assert A.mean() > 0          # the solution approaches the m vertex from above
    # dimensional, K -> 0
    h, V = 0.5, 3.0
    for K in (1e-1, 1e-2, 1e-3):
        x1 = h * V ** 2 / K ** 6
        ratio = tip_opening(h, V, K) / (BETA_M * V ** (1 / 3) * h ** (2 / 3))
        assert ratio - 1 == pytest.approx(T.TABLE["A"] / BETA_M * x1 ** (-T.KAP_M), rel=0.03)


def test_asymptotes_outside_table_and_bounds():
    """Outside 1e-8..1e10 the expansions are used; they must join the table continuously
    (1e-12 relative) and w_hat must stay above both vertex asymptotes everywhere."""
    for xe in (T._X[0], T._X[-1]):
        lo, hi = W(xe * (1 - 1e-12)), W(xe * (1 + 1e-12))
        assert abs(hi / lo - 1) < 1e-11
        assert abs(PHI(xe * (1 + 1e-12)) / PHI(xe * (1 - 1e-12)) - 1) < 1e-11
    x = np.logspace(-12, 12, 5001)
    w = W(x)
    assert np.all(w >= np.sqrt(x)) and np.all(w >= BETA_M * x ** (2 / 3) * (1 - 1e-12))


# ------------------------------------------------------------------------------ equation
@pytest.mark.parametrize("x", [1e-6, 1e-4, 1e-3, 1e-2, 0.3, 1.0, 10.0, 1e3, 1e6, 1e9])
def test_integral_equation_residual(x):
    """w_hat(x) = x^1/2 - (4/pi) int_0^inf F(x,t)/w_hat(t)^2 dt, with the *interpolated* table
    on the right (adaptive quad, t = x e^v).  Tolerance 3e-8 relative: table accuracy ~5e-9
    plus quadrature (epsrel 1e-11)."""
    def f(v):
        t = x * np.exp(v)
        return x * T.kernel_G(np.array([v]))[0] * t / T.universal_opening(t) ** 2
    pts = dict(limit=500, epsabs=0.0, epsrel=1e-11)
    I = quad(f, -90.0, 0.0, **pts)[0] + quad(f, 0.0, 90.0, **pts)[0]
    rhs = np.sqrt(x) - 4.0 / np.pi * I
    assert rhs / T.universal_opening(x) == pytest.approx(1.0, abs=3e-8)


def test_grid_convergence():
    """A coarser solve (12/decade) agrees with the table to its Richardson O(du^4) error,
    (24/12)^4 x 3e-9 ~ 5e-8; tolerance 2e-7."""
    x, w = T.solve_universal(per_decade=12)
    ref = np.interp(np.log(x), np.log(T.TABLE["xs"]), T.TABLE["ws"])
    sel = (x > 1e-8) & (x < 1e10)
    assert np.max(np.abs(w[sel] / ref[sel] - 1)) < 2e-7


# ------------------------------------------------------------------------------ shape
def test_monotone_shape():
    x = np.logspace(-12, 12, 20001)
    w = W(x)
    assert np.all(np.diff(w) > 0)
    assert np.all(np.diff(w / np.sqrt(x)) > 0)                 # leaves the k vertex
    assert np.all(np.diff(w / x ** (2 / 3)) < 0)               # approaches the m vertex
    ex = np.diff(np.log(w)) / np.diff(np.log(x))               # local exponent
    assert np.all((ex > 0.5) & (ex < 2 / 3))
    # vol increasing in h and in V, dvol/dV > 0
    for K in (0.0, 0.5, 3.0):
        hs = np.logspace(-6, 3, 400)
        vols = np.array([tip_volume(h, 2.0, K)[0] for h in hs])
        assert np.all(np.diff(vols) > 0)
        Vs = np.concatenate(([0.0], np.logspace(-12, 8, 400)))
        res = np.array([tip_volume(0.7, V, K) for V in Vs])
        assert np.all(np.diff(res[:, 0]) > 0) if K > 0 else np.all(np.diff(res[1:, 0]) > 0)
        assert np.all(res[1:, 2] > 0)


# ------------------------------------------------------------------------------ derivatives
def _cases():
    rng = np.random.default_rng(7)
    out = []
    for lx in np.concatenate((np.linspace(-40, 40, 33), [np.log(T._X[0]), 0.0, np.log(T._X[-1])])):
        for _ in range(3):
            h, K = 10 ** rng.uniform(-3, 2), 10 ** rng.uniform(-1, 1)
            V = np.exp(0.5 * (lx - np.log(h)) + 3 * np.log(K))   # puts h / l_mk at e^lx
            out.append((h, V, K))
    return out


@pytest.mark.parametrize("h,V,K", _cases())
def test_fd_derivatives(h, V, K):
    """Central differences, relative step 1e-6: truncation O(1e-12) in smooth parts, O(1e-6)
    across the C1 joints (table ends, x = 1).  Tolerance 2e-6 relative plus the rounding
    bound 20 eps vol / (step dvol): near V = 0 the V-dependence of vol is tiny (x -> 0)."""
    vol, dh, dV = tip_volume(h, V, K)
    e = 1e-6
    fdh = (tip_volume(h * (1 + e), V, K)[0] - tip_volume(h * (1 - e), V, K)[0]) / (2 * e * h)
    fdV = (tip_volume(h, V * (1 + e), K)[0] - tip_volume(h, V * (1 - e), K)[0]) / (2 * e * V)
    eps = np.finfo(float).eps
    assert fdh == pytest.approx(dh, rel=2e-6 + 20 * eps * vol / (e * h * dh))
    assert fdV == pytest.approx(dV, rel=2e-6 + 20 * eps * vol / (e * V * dV))
    assert dh == tip_opening(h, V, K)


def test_fd_at_zero_speed():
    """One-sided difference at V = 0 tends to dvol/dV = 2 pi h^2/K^2; its error is the next
    term of the k expansion, (128/3)(2/5) x^{5/2} ln x relative to 2 pi x^2: ~2.7 sqrt(x)|ln x|."""
    h, K = 0.8, 1.5
    dV0 = tip_volume(h, 0.0, K)[2]
    for dv in (1e-6, 1e-8):
        fd = (tip_volume(h, dv, K)[0] - tip_volume(h, 0.0, K)[0]) / dv
        x = h * dv ** 2 / K ** 6
        assert fd == pytest.approx(dV0, rel=4 * np.sqrt(x) * abs(np.log(x)) + 1e-9)


# ------------------------------------------------------------------------------ inverse
@pytest.mark.parametrize("lx", np.linspace(-45, 45, 31))
@pytest.mark.parametrize("h,K", [(0.01, 0.3), (1.0, 1.0), (40.0, 5.0)])
def test_inverse(lx, h, K):
    """tip_speed inverts tip_volume / h.  Tolerance: 1e-11 relative, widened by the
    conditioning 1/(wbar/(K h^1/2) - 2/3) near arrest (V ~ (wbar - wbar_K)^2)."""
    V = np.exp(0.5 * (lx - np.log(h)) + 3 * np.log(K))
    wbar = tip_volume(h, V, K)[0] / h
    r = wbar / (K * np.sqrt(h)) - 2 / 3
    assert tip_speed(h, wbar, K) == pytest.approx(V, rel=1e-11 + 1e-15 / r)


def test_inverse_limits():
    h, K = 0.5, 2.0
    wk = 2 / 3 * K * np.sqrt(h)
    assert tip_speed(h, wk, K) == 0.0 and tip_speed(h, 0.9 * wk, K) == 0.0
    assert tip_speed(h, 0.0, K) == 0.0
    V = 3.0
    assert tip_speed(h, tip_volume(h, V, 0.0)[0] / h, 0.0) == pytest.approx(V, rel=1e-13)


# ------------------------------------------------------------------------------ robustness
def test_never_nan():
    """Extreme inputs: never NaN (inf only where the true value overflows a double, e.g.
    V ~ K'^3 / h^1/2 beyond 1e308, or dvol/dV at V = K' = 0).  Moderate inputs (the simulator's
    range and far beyond): everything finite, and the inverse recovers V where vol/h resolves
    it (relative excess over the LEFM value > 1e-6)."""
    ext = [0.0, 1e-200, 1e-30, 1e-8, 1.0, 1e8, 1e30, 1e100]
    for h in ext[1:]:
        for V in ext:
            for K in ext:
                out = (tip_opening(h, V, K),) + tip_volume(h, V, K)
                assert not np.any(np.isnan(out)) and min(out) >= 0
                assert not np.isnan(tip_speed(h, out[1] / h, K))
    mod = [0.0, 1e-20, 1e-6, 1e-2, 1.0, 1e2, 1e6, 1e20]
    for h in [1e-12, 1e-4, 1.0, 1e4]:
        for V in mod:
            for K in mod:
                w = tip_opening(h, V, K)
                vol, dh, dV = tip_volume(h, V, K)
                assert np.all(np.isfinite([w, vol, dh])) and w >= 0 and vol >= 0
                assert np.isfinite(dV) or (V == 0 and K == 0)
                Vi = tip_speed(h, vol / h, K)
                assert np.isfinite(Vi) and Vi >= 0
                if V > 0 and (K == 0 or vol / h / (K * np.sqrt(h)) - 2 / 3 > 1e-6):
                    assert Vi == pytest.approx(V, rel=1e-8)
    assert tip_volume(0.0, 1.0, 1.0) == (0.0, 0.0, 0.0) and tip_opening(-1.0, 1.0, 1.0) == 0.0


def test_table_build_is_reproducible():
    """The table built at import is what a rebuild gives, bit for bit, under the import's own
    condition, one BLAS thread (deterministic, so every process has the same one; a rebuild on
    more threads may differ in the last digits, which is why the import pins one: the next
    test). Its cost (~0.1 s single-threaded) is printed, not asserted: a timed assertion would
    depend on the machine's speed."""
    t = time.perf_counter()
    with T._one_blas_thread():
        again = T._build_table()
    print(f"tip table build: {time.perf_counter() - t:.3f} s")
    assert again.keys() == T.TABLE.keys()
    for k, v in T.TABLE.items():
        assert np.array_equal(np.asarray(again[k]), np.asarray(v)), k


# ------------------------------------------------------------------------------ literature
def test_dontsov_peirce_closed_form():
    """Dontsov & Peirce (2015, JFM 781 R1) closed-form approximation of this solution (zero
    leak-off): s^2/w^3 = (1 - k^3) / (3 C1(delta)), k = s^1/2/w, delta = (1 - k^3)/3,
    C1 = 4 (1 - 2 delta) tan(pi delta) / (delta (1 - delta)) (as also used in PyFrac).
    Parametrised by k: w = (1-k^3)/(3 C1 k^4), s = k^2 w^2.  It is an approximation; we find
    it within 0.15 % of the numerical solution everywhere (max near s = 6e-3); tolerance 0.2 %.
    Its delta -> 0 limit C1 = 4 pi is the exact k-vertex coefficient."""
    k = np.linspace(1e-3, 1 - 1e-7, 4001)
    dl = (1 - k ** 3) / 3
    C1 = 4 * (1 - 2 * dl) * np.tan(np.pi * dl) / (dl * (1 - dl))
    w = (1 - k ** 3) / (3 * C1 * k ** 4)
    s = k ** 2 * w ** 2
    dev = w / W(s) - 1
    assert np.max(np.abs(dev)) < 2e-3
    assert 4 * np.pi == pytest.approx(T.NEAR_C2)


def test_crossover_and_mk_interpolant():
    """At the crossing of the two vertex asymptotes, s_c = beta^-6 = 1/972, w_hat/s^1/2 =
    1.2742 (ours), vs 2^1/3 = 1.2599 for the zeroth-order m-k interpolant
    w = s^1/2 (1 + beta^3 s^1/2)^1/3 (Dontsov & Peirce; PyFrac 'MK'), whose maximum error
    we find to be 1.13 % (at s ~ 7e-4).  Tolerances: 1e-4 on our value; 1.2 % bound."""
    sc = BETA_M ** -6
    assert sc == pytest.approx(1 / 972)
    assert W(sc) / np.sqrt(sc) == pytest.approx(1.2742, abs=1e-4)
    s = np.logspace(-10, 10, 4001)
    mk = np.sqrt(s) * np.cbrt(1 + BETA_M ** 3 * np.sqrt(s))
    assert np.max(np.abs(mk / W(s) - 1)) < 0.012


def test_table_digits_do_not_depend_on_blas_threads():
    """The universal-asymptote table is built at import and numba freezes it into every kernel
    it compiles, so its digits must not depend on the process that built it: built with one and
    with two OpenBLAS threads (a dask worker pins one, a plain process takes the cores) it is
    the same bit for bit (before the build ran on one thread, a threaded LU changed its last
    digits, and cached kernels gave results 1e-13 apart for the same sources)."""
    import os
    import subprocess
    import sys
    code = ("import hashlib, solver.tip as T; print(hashlib.sha256(b''.join(v.tobytes() "
            "for v in T.TABLE.values() if hasattr(v, 'tobytes'))).hexdigest())")
    digests = set()
    for threads in ("1", "2"):
        env = dict(os.environ, OPENBLAS_NUM_THREADS=threads)
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             env=env, cwd=os.path.dirname(os.path.dirname(__file__)), check=True)
        digests.add(out.stdout.strip())
    assert len(digests) == 1, digests
