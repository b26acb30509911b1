"""Tests of solver/rheology.py: Q^s, Q^p (Boyer et al. 2011 channel flow), eq. (2.7), eq. (2.8).

Oracle: /work/shared/reference/slurry_QsQp_table.csv (1601 rows, two independent quadratures
agreeing to ~1e-9), located relative to the project root as ../shared/reference/.
"""
import math
import time
from pathlib import Path

import numpy as np
import pytest
from numba import njit

from solver import rheology as rh

CSV = Path(__file__).resolve().parent.parent.parent / "shared" / "reference" / "slurry_QsQp_table.csv"

PHI_M = 0.585


def _vec(f, x):
    return np.array([f(float(v)) for v in np.atleast_1d(x)])


@pytest.fixture(scope="module")
def ref():
    if not CSV.exists():
        pytest.skip(f"reference table not found at {CSV} (shared reference data absent)")
    d = np.loadtxt(CSV, delimiter=",", skiprows=1)
    assert d.shape == (1600, 5)        # 1601 lines incl. header
    return d


# ------------------------------------------------------------------------------------------
# against the reference table
# ------------------------------------------------------------------------------------------
def test_every_reference_row(ref):
    """|Q - Q_ref| <= 1e-3 |Q_ref| on every row (required accuracy of the brief).

    The only allowance: the CSV prints phib with 13 significant digits, so its abscissa is only
    known to +-delta = 0.5e-12 * 10^floor(log10 phib) (5e-14 for 0.1 <= phib < 1, 5e-13 at 1).
    Where 1 - phib <~ 1e-9 (Q^s <~ 1e-13) that rounding alone changes Q ~ (1-phib)^{3/2} by more
    than 1e-3 relative (158 rows, Q^s <= 2.2e-15); there we accept Q_ref if it lies within the
    range of our Q over [phib - delta, min(1, phib + delta)], widened by the same 1e-3.
    Everywhere else no absolute floor is used.
    """
    pb, qs_ref, qp_ref = ref[:, 0], ref[:, 1], ref[:, 2]
    delta = np.where(pb > 0, 0.5e-12 * 10.0 ** np.floor(np.log10(np.where(pb > 0, pb, 1.0))), 0.0)
    for f, qref in ((rh.Qs, qs_ref), (rh.Qp, qp_ref)):
        q = _vec(f, pb)
        qlo = _vec(f, np.maximum(pb - delta, 0.0))
        qhi = _vec(f, np.minimum(pb + delta, 1.0))
        lo = np.minimum(np.minimum(q, qlo), qhi) - 1e-3 * np.abs(qref)
        hi = np.maximum(np.maximum(q, qlo), qhi) + 1e-3 * np.abs(qref)
        strict = np.abs(q - qref) <= 1e-3 * np.abs(qref)
        ok = strict | ((qref >= lo) & (qref <= hi))
        assert ok.all(), pb[~ok]
        # the rounding allowance is used only where the values are tiny (1 - phib < 1e-9)
        assert np.all(strict | (1.0 - pb < 1e-9))


def test_reference_accuracy_actually_achieved(ref):
    """Document the real accuracy, row by row: relative error <= 1e-8 (the reference's own
    ~1e-9 agreement, its 13-digit printing of Q, and our O(h^4) Hermite error ~5e-9) plus the
    propagated rounding of the abscissa, 1.5 (delta + 1.1e-16)/(1 - phib) (printed phib, and its
    conversion to double, amplified by d ln Q/d phib ~ 1.5/(1 - phib) at the jam)."""
    pb, qs_ref, qp_ref = ref[:, 0], ref[:, 1], ref[:, 2]
    m = (qp_ref > 0) & (1.0 - pb > 0)
    delta = 0.5e-12 * 10.0 ** np.floor(np.log10(pb[m]))
    bound = 1e-8 + 2.0 * (delta + 1.2e-16) / (1.0 - pb[m])
    lin = bound < 1e-3       # linearised rounding valid (1 - phib >~ 1e-9; the rest: first test)
    assert lin.sum() > 1400
    m[m] = lin
    bound = bound[lin]
    qs = _vec(rh.Qs, pb[m])
    qp = _vec(rh.Qp, pb[m])
    assert np.all(np.abs(qs / qs_ref[m] - 1.0) <= bound)
    assert np.all(np.abs(qp / qp_ref[m] - 1.0) <= bound)
    far = (1.0 - pb[m]) > 1e-3
    assert np.abs(qs / qs_ref[m] - 1.0)[far].max() < 1e-8
    # phib = 0 row
    assert rh.Qs(0.0) == 1.0 and rh.Qp(0.0) == 0.0


def test_reference_lambda_and_core_columns(ref):
    """The exact parametrisation reproduces (phib, Q^s, Q^p, xi_core) from the Lambda column."""
    from scipy.optimize import brentq

    rows = ref[1:-1:25]
    rows = rows[(rows[:, 0] < 0.9999)]
    tw = np.array([brentq(lambda t, L=L: rh._mu(t) - L, 0.0, 1e7, xtol=1e-300, rtol=1e-15)
                   for L in rows[:, 3]])
    s = rh.parametric(tw)
    # Lambda is printed to 13 digits: t_w and hence phib are known to ~1e-12 relative here
    assert np.allclose(s["phib"], rows[:, 0], rtol=1e-9, atol=1e-11)
    assert np.allclose(s["Qs"], rows[:, 1], rtol=1e-7)
    assert np.allclose(s["Qp"], rows[:, 2], rtol=1e-7)
    assert np.allclose(s["xi_core"], rows[:, 4], rtol=1e-11)


def test_note_markdown_table():
    """The 5-digit table printed in slurry-rheology.md (rounding: +-5e-6)."""
    table = [(0.10, 0.90789, 0.06271), (0.20, 0.80955, 0.11031), (0.30, 0.70623, 0.14238),
             (0.40, 0.59869, 0.15862), (0.50, 0.48777, 0.15902), (0.60, 0.37458, 0.14403),
             (0.70, 0.26098, 0.11484), (0.80, 0.15065, 0.07413), (0.90, 0.05264, 0.02844),
             (0.95, 0.01668, 0.00939), (0.99, 0.00181, 0.00105)]
    for pb, qs, qp in table:
        assert abs(rh.Qs(pb) - qs) <= 5.01e-6
        assert abs(rh.Qp(pb) - qp) <= 5.01e-6
    assert rh.Qs(1.0) == 0.0 and rh.Qp(1.0) == 0.0


# ------------------------------------------------------------------------------------------
# limits and shape
# ------------------------------------------------------------------------------------------
def test_dilute_limit():
    """Q^s = 1 - 1.5 phi_m phib + O(phib^2 log phib), Q^p = 1.2 phi_m phib + O(...)."""
    qs0, dqs0 = rh.Qs_d(0.0)
    qp0, dqp0 = rh.Qp_d(0.0)
    assert qs0 == 1.0 and qp0 == 0.0
    # slopes at 0 are analytic; the table reproduces them to its accuracy (~1e-6)
    assert abs(dqs0 + 1.5 * PHI_M) < 1e-6
    assert abs(dqp0 - 1.2 * PHI_M) < 1e-6
    for pb, tol in ((1e-6, 1e-4), (1e-4, 1e-3), (1e-3, 1e-2)):
        assert abs((1.0 - rh.Qs(pb)) / (1.5 * PHI_M * pb) - 1.0) < tol
        assert abs(rh.Qp(pb) / (1.2 * PHI_M * pb) - 1.0) < tol
    # and the exact parametrisation at very large t_w
    s = rh.parametric(np.array([1e8]))
    assert abs((1.0 - s["Qs"][0]) / (1.5 * PHI_M * s["phib"][0]) - 1.0) < 1e-6
    assert abs(s["Qp"][0] / (1.2 * PHI_M * s["phib"][0]) - 1.0) < 1e-6


def test_jammed_limit():
    """Q^s, Q^p -> 0 with Q^p/Q^s -> phi_m; local exponent of Q^s in (1 - phib) drifts
    (note: ~1.6 at 0.9, ~1.25 at 0.99) toward 3/2."""
    for eps in (1e-4, 1e-8, 1e-12):
        qs, qp = rh.Qs(1.0 - eps), rh.Qp(1.0 - eps)
        assert 0.0 < qp < qs < 10.0 * eps ** 1.5
        assert abs(qp / qs - PHI_M) < 5e-3 * eps ** 0.5 + 1e-7     # deviation ~ 3.5e-3 (1-phib)^{1/2}
    assert rh.Qs_d(1.0) == (0.0, 0.0) and rh.Qp_d(1.0) == (0.0, 0.0)

    def exponent(pb):
        q, dq = rh.Qs_d(pb)
        return -dq * (1.0 - pb) / q

    assert abs(exponent(0.9) - 1.6) < 0.03
    assert abs(exponent(0.99) - 1.25) < 0.03
    assert abs(exponent(1.0 - 1e-10) - 1.5) < 1e-3
    # the asymptote is 3/2 exactly: Q^s/(1-phib)^1.5 has a finite positive limit
    # (G = Q^s/(1-phib)^1.5 is analytic in (1-phib)^{1/2}: G(eps)/G(0) - 1 ~ -19 eps^{1/2})
    g = [rh.Qs(1.0 - e) / e ** 1.5 for e in (2.0 ** -40, 2.0 ** -46)]     # 1 - e exact in double
    assert abs(g[0] / g[1] - 1.0) < 5e-5


def test_Qp_maximum():
    from scipy.optimize import minimize_scalar

    r = minimize_scalar(lambda x: -rh.Qp(x), bounds=(0.3, 0.6), method="bounded",
                        options=dict(xatol=1e-9))
    assert abs(-r.fun - 0.1608) < 5e-5          # note: "about 0.1608"
    assert abs(r.x - 0.451) < 3e-3               # note: "near 0.451" (we find 0.4525)
    assert abs(rh.Qp_d(r.x)[1]) < 1e-6           # derivative vanishes at the maximum
    # monotone Q^s, unimodal Q^p
    x = np.linspace(0.0, 1.0, 2001)
    qs = _vec(rh.Qs, x)
    qp = _vec(rh.Qp, x)
    assert np.all(np.diff(qs) < 0)
    k = np.argmax(qp)
    assert np.all(np.diff(qp[:k + 1]) > 0) and np.all(np.diff(qp[k:]) < 0)


@pytest.mark.parametrize("x_over_a, peak", [(10.0, 0.93), (50.0, 0.98)])
def test_Qp_hat_peak(x_over_a, peak):
    from scipy.optimize import minimize_scalar

    r = minimize_scalar(lambda p: -rh.Qp_hat(p, x_over_a), bounds=(0.5, 1.0 - 1e-9),
                        method="bounded", options=dict(xatol=1e-9))
    assert abs(r.x - peak) < 6e-3               # note gives 2 digits (0.9265 and 0.9803 here)
    assert abs(rh.Qp_hat_d(r.x, x_over_a)[1]) < 1e-4 * max(1.0, -r.fun)


def test_eq_2_8_identities():
    """Qhat^p Qhat^s = Q^p (filtration adds only fluid flux); D; Darcy limit at phib = 1."""
    D = 8.0 * (1.0 - PHI_M) ** 4.1 / (3.0 * PHI_M)
    assert rh.D_PERM == pytest.approx(D, rel=1e-15)
    assert abs(rh.D_PERM - 0.12383) < 1e-5
    assert abs(rh.D_PERM / 12.0 - 0.0103) < 1e-4
    for pb in (0.0, 1e-6, 0.2, 0.5, 0.9, 0.999, 1.0):
        for x in (0.5, 6.0, 10.0, 50.0, 1e4):
            assert rh.Qp_hat(pb, x) * rh.Qs_hat(pb, x) == pytest.approx(rh.Qp(pb), rel=1e-13, abs=1e-300)
    assert rh.Qs_hat(1.0, 10.0) == pytest.approx(D / 100.0, rel=1e-15)
    # x -> inf: Qhat -> Q
    assert rh.Qs_hat(0.4, 1e8) == pytest.approx(rh.Qs(0.4), rel=1e-14)
    assert rh.Qp_hat(0.4, 1e8) == pytest.approx(rh.Qp(0.4) / rh.Qs(0.4), rel=1e-14)


def test_robust_limits_no_nan():
    vals = []
    for pb in (-0.1, 0.0, 1e-300, 1e-12, 0.5, 1.0 - 1e-16, 1.0, 1.1):
        vals += list(rh.Qs_d(pb)) + list(rh.Qp_d(pb)) + list(rh.QsQp_d(pb))
        for x in (-1.0, 0.0, 1e-300, 1e-6, 6.0, 7.0, 8.0, 1e12, np.inf):
            vals += list(rh.Qs_hat_d(pb, x)) + list(rh.Qp_hat_d(pb, x)) + list(rh.blocking(x))
            if np.isfinite(x):                  # mobility_s takes a finite width w
                vals += list(rh.mobility_s(pb, x, 0.1))
    assert not np.any(np.isnan(vals))
    assert all(np.isfinite(v) for v in rh.Qs_hat_d(0.5, 0.0))        # x clamped at X_MIN
    # stated limits
    assert rh.Qp_hat(0.0, 1e-3) == 0.0 and rh.Qp_hat(1.0, 10.0) == 0.0
    assert rh.Qp_hat(0.3, 1e-6) < 1e-10                              # -> 0 as w/a -> 0
    assert rh.mobility_s(0.5, 0.0, 0.1)[0] == 0.0
    assert rh.Qs_d(-0.5) == rh.Qs_d(0.0) and rh.Qp_d(2.0) == rh.Qp_d(1.0)


# ------------------------------------------------------------------------------------------
# blocking function, eq. (2.7)
# ------------------------------------------------------------------------------------------
def test_blocking_values_and_continuity():
    B = lambda x: rh.blocking(x)[0]
    assert B(0.0) == 0.0 and B(5.0) == 0.0 and B(6.0) == 0.0
    assert B(8.0) == 1.0 and B(20.0) == 1.0
    assert B(7.0) == pytest.approx(0.5, abs=1e-15)
    assert B(6.5) == pytest.approx(0.5 * (1.0 - math.sqrt(0.5)), abs=1e-15)   # s = 3.25
    assert B(7.5) == pytest.approx(0.5 * (1.0 + math.sqrt(0.5)), abs=1e-15)   # s = 3.75
    e = 1e-9
    for x0 in (6.0, 8.0):                       # C^1 at both junctions
        assert abs(B(x0 + e) - B(x0 - e)) < 1e-12
        assert abs(rh.blocking(x0 + e)[1] - rh.blocking(x0 - e)[1]) < 1e-7
    x = np.linspace(5.0, 9.0, 4001)
    b = _vec(B, x)
    assert np.all(np.diff(b) >= 0) and np.max(np.abs(np.diff(b))) < 1e-3 * 1.6
    for x0 in np.linspace(6.01, 7.99, 23):
        h = 1e-6
        fd = (B(x0 + h) - B(x0 - h)) / (2 * h)
        assert rh.blocking(x0)[1] == pytest.approx(fd, rel=1e-7, abs=1e-9)


# ------------------------------------------------------------------------------------------
# derivatives
# ------------------------------------------------------------------------------------------
_PB = np.concatenate([[1e-7, 1e-4, 1e-2], np.linspace(0.05, 0.95, 19),
                      [0.99, 0.999, 1 - 1e-4, 1 - 1e-6]])


@pytest.mark.parametrize("fd_fun", [rh.Qs_d, rh.Qp_d])
def test_univariate_derivatives_vs_fd(fd_fun):
    """Returned derivative = derivative of the interpolant (C^1 piecewise cubic in z):
    4-point central FD with h = 1e-2 min(phib, 1 - phib, 1e-3): O((h/(1-phib))^4) ~ 1e-8
    truncation, ~1e-16/h rounding, and only O(h) contamination where the stencil straddles a
    knot (the interpolant is C^1); all below rel 1e-6."""
    for pb in _PB:
        h = 1e-2 * min(pb, 1.0 - pb, 1e-3)
        fd = (8.0 * (fd_fun(pb + h)[0] - fd_fun(pb - h)[0])
              - (fd_fun(pb + 2 * h)[0] - fd_fun(pb - 2 * h)[0])) / (12.0 * h)
        d = fd_fun(pb)[1]
        assert d == pytest.approx(fd, rel=1e-6, abs=1e-12), pb
    # QsQp_d agrees with the separate kernels
    for pb in _PB:
        assert rh.QsQp_d(pb) == (*rh.Qs_d(pb), *rh.Qp_d(pb))


def test_derivatives_vs_exact_parametrisation():
    """dQ/dphib = (dQ/dt_w)/(dphib/dt_w) from the exact parametrisation; the Hermite derivative
    is O(h^3) accurate: rel 1e-5 where Q' is O(1) (the jam end, where dQ^s/dphib -> 0 like
    (1-phib)^{1/2}, is checked relative to the value scale Q/(1-phib))."""
    tw = np.logspace(-5, 6, 120)
    s = rh.parametric(tw)
    for k in range(tw.size):
        pb = s["phib"][k]
        for fun, key in ((rh.Qs_d, "dQs"), (rh.Qp_d, "dQp")):
            exact = s[key][k] / s["dphib"][k]
            d = fun(pb)[1]
            scale = max(abs(exact), abs(fun(pb)[0]) / max(1.0 - pb, 1e-300) * 1e-3)
            assert abs(d - exact) <= 1e-5 * scale, (pb, d, exact)


@pytest.mark.parametrize("pb", [1e-5, 0.1, 0.4, 0.8, 0.93, 0.99, 0.9999])
@pytest.mark.parametrize("x", [0.7, 6.5, 10.0, 50.0])
def test_hat_partials_vs_fd(pb, x):
    """Partials of eq. (2.8) (and of mobility_s) for a Newton Jacobian, central FD, rel 1e-6.

    The FD step in phibar: 1e-5 of the distance to the jamming singularity at phibar = 1 (the
    scale on which Q^s, Q^p vary), at most half the distance to phibar = 0 (the domain's edge,
    where they are smooth). A step of 1e-5 phibar at phibar = 1e-5 (1e-10) put the quotient's
    own round-off, eps |Q^s| / h ~ 2e-6, above the tolerance (it failed in the fresh environment of 2026-12-23).
    The step in x is 1e-5 x for the same reason: where Qhat^p hardly depends on x (phibar =
    1e-5, x = 0.7: d ln Qhat^p / d ln x ~ 5e-6) a step of 1e-6 x left the two values ~8e4 ulps
    apart, the quotient's round-off (~ eps |Qhat| / hx) at 0.99 of the tolerance (it passed by
    luck and failed after the table moved to z, 2026-12-24); at 1e-5 x it is 0.02 of it, the
    truncation error (hx^2 times the third derivative) still far below."""
    hp = min(1e-5 * (1.0 - pb), 0.5 * pb)
    hx = 1e-5 * x
    for fun in (rh.Qs_hat_d, rh.Qp_hat_d):
        v, dp, dx = fun(pb, x)
        fdp = (fun(pb + hp, x)[0] - fun(pb - hp, x)[0]) / (2 * hp)
        fdx = (fun(pb, x + hx)[0] - fun(pb, x - hx)[0]) / (2 * hx)
        assert dp == pytest.approx(fdp, rel=1e-6, abs=1e-10 * abs(v))
        assert dx == pytest.approx(fdx, rel=1e-6, abs=1e-10 * abs(v))
        assert v == fun(pb, x)[0]
    assert rh.Qs_hat(pb, x) == rh.Qs_hat_d(pb, x)[0] and rh.Qp_hat(pb, x) == rh.Qp_hat_d(pb, x)[0]
    a = 0.2
    w = x * a
    m, mp, mw = rh.mobility_s(pb, w, a)
    assert m == pytest.approx(w ** 3 * rh.Qs_hat(pb, x), rel=1e-13)
    fdp = (rh.mobility_s(pb + hp, w, a)[0] - rh.mobility_s(pb - hp, w, a)[0]) / (2 * hp)
    fdw = (rh.mobility_s(pb, w + hx * a, a)[0] - rh.mobility_s(pb, w - hx * a, a)[0]) / (2 * hx * a)
    assert mp == pytest.approx(fdp, rel=1e-6) and mw == pytest.approx(fdw, rel=1e-6)


# ------------------------------------------------------------------------------------------
# usability from other kernels, build cost
# ------------------------------------------------------------------------------------------
def test_callable_inside_njit():
    @njit
    def particle_flux_coeff(pb, x):
        b, _ = rh.blocking(x)
        qs, dqs, qp, dqp = rh.QsQp_d(pb)
        return b * rh.Qp_hat(pb, x) * rh.Qs_hat(pb, x) + 0.0 * (qs + dqs + qp + dqp)

    assert particle_flux_coeff(0.3, 10.0) == pytest.approx(rh.Qp(0.3), rel=1e-13)
    assert particle_flux_coeff(0.3, 5.0) == 0.0


def test_tiny_phib_has_the_dilute_limit():
    """Down to the smallest floats the lookup gives the phib -> 0 limit: Q^p / phib and dQ^p /
    dphib equal dQ^p/dphib at 0 to 1e-9 (the interpolant's own change from phib = 1e-16 to 0
    is ~ sqrt(phib) of it), dQ^s / dphib = -1.5 phi_m to table accuracy (2e-7). Forming 1 + z
    as sqrt(phib) - sqrt(1 - phib) + 1 lost sqrt(phib) to round-off: Q^p 4.5e-5 off at 1e-24,
    23 % at 1e-32, and 0 (dQ^s/dphib -1.5) below 3e-33."""
    d0 = rh.Qp_d(0.0)[1]
    for pb in (1e-16, 1e-24, 1e-32, 1e-100, 1e-300, 5e-324):
        q, d = rh.Qp_d(pb)
        if pb > 1e-305:                     # a subnormal Q^p cannot hold 9 digits
            assert q / pb == pytest.approx(d0, rel=1e-9), pb
        assert d == pytest.approx(d0, rel=1e-9), pb
        assert rh.Qs_d(pb)[1] == pytest.approx(-1.5 * PHI_M, rel=2e-7), pb
    assert d0 == pytest.approx(1.2 * PHI_M, rel=2e-7)


def test_table_build_matches_the_module_tables():
    t0 = time.perf_counter()
    z, gs, dgs, gp, dgp = rh._build_tables()
    print(f"rheology table build: {time.perf_counter() - t0:.3f} s")   # ~20 ms; printed, not asserted
    assert np.array_equal(gs, rh.TABLE_GS) and np.array_equal(gp, rh.TABLE_GP)
    assert np.all(np.isfinite(dgs)) and np.all(np.isfinite(dgp))
    # G's at the jam end: finite limits, ratio phi_m
    assert gp[-1] / gs[-1] == pytest.approx(PHI_M, rel=1e-6)


def _lookup_reference(phib, y, d, c2):
    """(Q, dQ/dphib) from the table (y, d) with the case analysis written out with branches, in
    the kernels' floating-point operations: clamp (NaN -> 0), the cell in z, the Hermite cubic,
    Q = g cos^3 and its derivative (the limit c2 - 3/2 g at phib = 0)."""
    x = phib
    if not (x > 0.0):
        x = 0.0
    elif x > 1.0:
        x = 1.0
    sn, cn = math.sqrt(x), math.sqrt(1.0 - x)
    r = (sn + x / (1.0 + cn)) / rh._HZ
    i = min(int(r), rh.N_TABLE - 1)
    u = r - i
    m0, m1 = d[i] * rh._HZ, d[i + 1] * rh._HZ
    u2 = u * u
    u3 = u2 * u
    g = ((2.0 * u3 - 3.0 * u2 + 1.0) * y[i] + (u3 - 2.0 * u2 + u) * m0
         + (-2.0 * u3 + 3.0 * u2) * y[i + 1] + (u3 - u2) * m1)
    dg = ((6.0 * u2 - 6.0 * u) * y[i] + (3.0 * u2 - 4.0 * u + 1.0) * m0
          + (-6.0 * u2 + 6.0 * u) * y[i + 1] + (3.0 * u2 - 2.0 * u) * m1) / rh._HZ
    c2n = cn * cn
    if sn > 0.0:
        return g * c2n * cn, dg * c2n * (cn + sn) / (2.0 * sn) - 1.5 * g * cn
    return g * c2n * cn, c2 - 1.5 * g


def test_lookups_without_branches_are_the_case_analysis_bit_for_bit():
    """The lookup helpers are written with selects (and error_model="numpy") so that batched
    loops run on SIMD lanes; Qp_d, Qs_d and the batched Qp_d_many, Qs_many must all return
    exactly (==) what the case analysis returns: over the range, at the table's nodes
    (phib = sin^2 theta, sin theta = (z + sqrt(2 - z^2)) / 2), at tiny and near-packed phib,
    outside [0, 1] (clamped), at NaN (as phib = 0) and at the infinities."""
    rng = np.random.default_rng(11)
    z = rh.TABLE_Z[::7]
    nodes = ((z + np.sqrt(2.0 - z * z)) / 2.0) ** 2
    x = np.concatenate([rng.random(3000), nodes, 10.0 ** rng.uniform(-320, 0, 800),
                        1.0 - 10.0 ** rng.uniform(-17, 0, 800),
                        [0.0, 1.0, -0.1, 1.2, np.nan, -np.inf, np.inf, 5e-324, -0.0]])
    q, dq, qs = np.empty_like(x), np.empty_like(x), np.empty_like(x)
    rh.Qp_d_many(x, q, dq)
    rh.Qs_many(x, qs)
    for k, v in enumerate(x):
        ref_p = _lookup_reference(v, rh._GP, rh._DGP, rh._C2P)
        ref_s = _lookup_reference(v, rh._GS, rh._DGS, rh._C2S)
        assert rh.Qp_d(v) == ref_p and (q[k], dq[k]) == ref_p, v
        assert rh.Qs_d(v) == ref_s and qs[k] == ref_s[0], v
    assert rh.Qp_d(np.nan) == rh.Qp_d(0.0) and rh.Qs_d(np.nan) == rh.Qs_d(0.0)
    assert np.isfinite(q).all() and np.isfinite(dq).all() and np.isfinite(qs).all()
