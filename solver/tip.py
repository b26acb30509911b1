"""Universal toughness-viscosity (k-m) tip asymptote of a plane-strain hydraulic fracture.

A semi-infinite crack moving steadily at speed V >= 0, zero fluid lag, no leak-off
(Garagash & Detournay 2000, J. Appl. Mech. 67:183; Dontsov & Peirce 2015, J. Fluid Mech.
781:R1).  Units E' = 1, mu' = 1 (solver/__init__.py); s >= 0 is the distance from the tip.

Governing equations
    lubrication in the tip frame (q = V w, q = -w^3 dp/dx):   dp/ds = V / w^2          (L)
    elasticity, non-singular form (after Dontsov & Peirce 2015; sign of F as written here):
        w(s) = K' s^{1/2} - (4/pi) int_0^inf F(s, t) dp/dt(t) dt,                        (E)
        F(s, t) = (t - s) ln|(s^{1/2} + t^{1/2}) / (s^{1/2} - t^{1/2})| - 2 (s t)^{1/2}.
    (E) inverts p(s) = 1/(4 pi) PV int_0^inf w'(t) / (s - t) dt with K_I = K_Ic built in.
    Kernel and constant were checked, not copied: for w = s^mu, 1/2 < mu < 3/2, the Hilbert
    transform gives dp/ds = mu (mu - 1) cot(pi mu) / 4 s^{mu-2}, and (E) returns s^mu
    exactly with the constant -4/pi for every mu (a Mellin-multiplier identity, see the tests);
    mu = 2/3 is the viscosity vertex, which fixes beta_m^3 = 18 sqrt(3).

Scaling  l_mk = (K'^3 / V)^2,  w_mk = K'^4 / V,  x = s / l_mk,  w = w_mk w_hat(x) with
    w_hat = x^{1/2} - (4/pi) int_0^inf F(x, t) / w_hat(t)^2 dt                           (U)
one universal function.  Its vertex expansions (derived here from (U), verified numerically):
    k vertex, x -> 0:   w_hat = x^{1/2} + 4 pi x + (128/3) x^{3/2} ln x + d x^{3/2} + ...
        (4 pi: the pressure ln x of w = 4 pi x balances dp/dx = 1/x; it is also the
        delta -> 0 limit C_1 = 4 pi of Dontsov & Peirce's closed form; 128/3 balances the
        next term -8 pi x^{-1/2} of 1/w_hat^2 through w = x^{3/2} ln x, dp/dx = -3 pi/16 x^{-1/2};
        d is a global constant, read off the numerical solution)
    m vertex, x -> inf: w_hat = beta_m x^{2/3} + A x^{lam} + ...,  beta_m = 2^{1/3} 3^{5/6},
        lam = 0.13867... the root in (0, 1/2) of lam (lam - 1) cot(pi lam) / 4 + 2 / beta_m^3 = 0
        (linearised (L)+(E) about the m vertex; cf. the exponent 0.139 of Garagash & Detournay
        2000); A is global, read off the numerical solution.  Next term O(x^{2 lam - 2/3}).

Numerical solution of (U), done once at import (~0.1 s on an idle core): collocation at
log-uniform nodes 1e-10 <= x <= 1e12 (24/decade), h(u) = t / w_hat^2 piecewise linear in
u = ln t; since F(x, t) = x G(t / x) the product-integration weights depend on j - i only
(Toeplitz).  Tails beyond the grid use the vertex forms of h.  Chord-Newton on the dense
system, two grids (du and 2 du) combined by Richardson extrapolation (error O(du^4)).
Accuracy (vs a 120/decade solve): 3e-9 relative at the nodes, 5e-9 interpolated; residual
of (U) evaluated by adaptive quadrature on the interpolated table < 1e-8 (see tests).

Table and interpolation (1e-8 <= x <= 1e10): the excess e = w_hat - x^{1/2} and its integral
E = Phi - (2/3) x^{3/2}, Phi(x) = int_0^x w_hat (6-point Lagrange + Gauss quadrature).  For
x <= 1, ln E, and for x >= 1, ln Phi, is a C1 cubic Hermite in u = ln x with the exact slopes
x e / E resp. x w_hat / Phi at the nodes (near-linear in u, so errors ~1e-9); the opening is
always the exact derivative of the interpolated volume, so dvol/dh = w(h) identically; x = 1
is a node, so the two pieces join C1.  Outside the table the three-term k expansion / two-term
m expansion above is used, with d and A fitted to the end nodes (C1 joins).  Dimensional forms:
    w(s)   = K' s^{1/2} w_hat(x)/x^{1/2}     = V^{1/3} s^{2/3} w_hat(x)/x^{2/3}
    vol(h) = int_0^h w = K' h^{3/2} Phi(x)/x^{3/2} = V^{1/3} h^{5/3} Phi(x)/x^{5/3},  x = h V^2/K'^6
    dvol/dV = (2 h w(h) - 3 vol) / V = (h^2/K'^2) D(x)/x^2 = V^{-2/3} h^{5/3} D(x)/x^{5/3},
        D = 2 x w_hat - 3 Phi = 2 x e - 3 E  (no cancellation as V -> 0: D/x^2 -> 2 pi).
"""
import contextlib
import ctypes

import numpy as np
from numba import njit
from scipy.linalg import lu_factor, lu_solve

BETA_M = 2.0 ** (1.0 / 3.0) * 3.0 ** (5.0 / 6.0)
NEAR_C2 = 4.0 * np.pi          # w_hat = x^1/2 + 4 pi x + ...
NEAR_C3 = 128.0 / 3.0          # ... + (128/3) x^3/2 ln x + d x^3/2


def _far_exponent():
    """Root lam in (0, 1/2) of lam (lam-1) cot(pi lam)/4 + 2/beta_m^3 = 0 (bisection)."""
    f = lambda l: l * (l - 1.0) / np.tan(np.pi * l) / 4.0 + 2.0 / BETA_M ** 3
    a, b = 1e-6, 0.5 - 1e-12
    for _ in range(200):
        c = 0.5 * (a + b)
        a, b = (c, b) if f(c) < 0.0 else (a, c)
    return 0.5 * (a + b)


LAM_M = _far_exponent()
KAP_M = 2.0 / 3.0 - LAM_M      # relative decay of the m-vertex correction


# ---------------------------------------------------------------------------------------
# the kernel G(tau) = F(x, tau x) / x
# ---------------------------------------------------------------------------------------
def kernel_G(v):
    """G(e^v) with G(tau) = (tau-1) ln|(1+tau^1/2)/(1-tau^1/2)| - 2 tau^1/2, cancellation-free.

    Series for r = min(tau, 1/tau)^{1/2} < 1/2:
        tau < 1:  G = -4 r + 4 sum_{n>=1} r^{2n+1} / ((2n-1)(2n+1))
        tau > 1:  G = -4 sum_{n>=0} r^{2n+1} / ((2n+1)(2n+3))
    """
    v = np.asarray(v, dtype=float)
    out = np.empty_like(v)
    r = np.exp(-0.5 * np.abs(v))
    lo, hi = (v < 0) & (r < 0.5), (v > 0) & (r < 0.5)
    mid = ~(lo | hi)
    r2, p = r * r, r.copy()
    s_lo, s_hi = -4.0 * r, np.zeros_like(r)
    for n in range(30):
        s_hi -= 4.0 * p / ((2 * n + 1) * (2 * n + 3))
        p = p * r2
        s_lo += 4.0 * p / ((2 * n + 1) * (2 * n + 3))
    out[lo], out[hi] = s_lo[lo], s_hi[hi]
    sq = np.exp(0.5 * v[mid])
    with np.errstate(divide="ignore", invalid="ignore"):
        g = (sq * sq - 1.0) * np.log(np.abs((1.0 + sq) / (1.0 - sq))) - 2.0 * sq
    out[mid] = np.where(v[mid] == 0.0, -2.0, g)
    return out


_GX, _GW = np.polynomial.legendre.leggauss(16)
_GY, _GWY = 0.5 * (_GX + 1.0), 0.5 * _GW


def _gauss(a, b, graded):
    """Nodes/weights on [a, b] (arrays); graded=+1/-1 clusters y^4 at a/b (v ln v singular end)."""
    a, b = np.asarray(a, float)[:, None], np.asarray(b, float)[:, None]
    g = np.asarray(graded)[:, None]
    y4, dy4 = _GY ** 4, 4.0 * _GY ** 3 * _GWY
    v = np.where(g > 0, a + (b - a) * y4, np.where(g < 0, b - (b - a) * y4, a + (b - a) * _GY))
    wv = (b - a) * np.where(g != 0, dy4, _GWY)
    return v, wv


def _hat_moments(du, n):
    """P0[m], P1[m] = int_{m du}^{(m+1) du} G(e^v) (1-theta | theta) dv, m = -n..n-1."""
    m = np.arange(-n, n)
    v, wv = _gauss(m * du, (m + 1) * du, np.where(m == 0, 1, np.where(m == -1, -1, 0)))
    gw = kernel_G(v) * wv
    th = (v - (m * du)[:, None]) / du
    return m, np.sum(gw * (1.0 - th), axis=1), np.sum(gw * th, axis=1)


def _tail_far(v0, a):
    """int_{v0}^inf G(e^v) e^{a v} dv for the array v0 >= 0 (a < 1/2)."""
    vb = np.maximum(v0, np.log(4.0))
    out = np.zeros_like(v0)
    for n in range(40):
        out -= 4.0 * np.exp((a - n - 0.5) * vb) / ((2 * n + 1) * (2 * n + 3) * (n + 0.5 - a))
    near = v0 < vb
    if np.any(near):
        v, wv = _gauss(v0[near], vb[near], (v0[near] == 0.0).astype(int))
        out[near] += np.sum(kernel_G(v) * np.exp(a * v) * wv, axis=1)
    return out


def _tail_near(v1, a):
    """int_{-inf}^{v1} G(e^v) e^{a v} dv for the array v1 <= 0 (a > -1/2)."""
    vb = np.minimum(v1, -np.log(4.0))
    out = -4.0 * np.exp((0.5 + a) * vb) / (0.5 + a)
    for n in range(1, 40):
        out += 4.0 * np.exp((n + 0.5 + a) * vb) / ((2 * n - 1) * (2 * n + 1) * (n + 0.5 + a))
    near = v1 > vb
    if np.any(near):
        v, wv = _gauss(vb[near], v1[near], -(v1[near] == 0.0).astype(int))
        out[near] += np.sum(kernel_G(v) * np.exp(a * v) * wv, axis=1)
    return out


def hat_matrix(x):
    """(du, M): M[i, j] = int G(t / x_i) hat_j(ln t) d ln t over the grid of the log-uniform
    nodes x (Toeplitz in j - i; the end nodes carry half hats).  Shared with solver.tip_leakoff."""
    n = x.size
    du = np.log(x[1] / x[0])
    m, p0, p1 = _hat_moments(du, n)
    off = np.arange(n)[None, :] - np.arange(n)[:, None]      # j - i
    aR, aL = p0[off + n], p1[off - 1 + n]                    # hat halves right/left of node j
    M = aR + aL
    M[:, 0], M[:, -1] = aR[:, 0], aL[:, -1]
    return du, M


def _system(x):
    """Linear part of (U) on the log-uniform nodes x: w = x^1/2 - A_op @ h(w) - b.

    h_j = x_j / w_j^2 (hats in u = ln t); tails: h = 1 + (h_0 - 1)(t/x_0)^{1/2} below x_0,
    h = beta^-2 t^-1/3 [1 + (r_N - 1)(t/x_N)^{-kappa}] above x_N, r_N = beta^2 x_N^{1/3} h_N.
    Returns (A_op, b) with the 4/pi factor and the tail couplings folded in.
    """
    n = x.size
    du, M = hat_matrix(x)
    i = np.arange(n)
    l0, lh = _tail_near(-i * du, 0.0), _tail_near(-i * du, 0.5)
    t1, t2 = _tail_far((n - 1 - i) * du, -1.0 / 3.0), _tail_far((n - 1 - i) * du, LAM_M - 1.0)
    cn = lh * np.sqrt(x / x[0])
    cf = BETA_M ** -2 * x ** (-1.0 / 3.0) * t2 * (x / x[-1]) ** (-KAP_M)
    const = l0 - cn + BETA_M ** -2 * x ** (-1.0 / 3.0) * t1 - cf
    M[:, 0] += cn
    M[:, -1] += cf * BETA_M ** 2 * x[-1] ** (1.0 / 3.0)
    return (4.0 / np.pi) * x[:, None] * M, (4.0 / np.pi) * x * const


def _chord(x, w, tol=1e-14):
    """Solve (U) on the nodes x from the guess w by the chord method: the Jacobian
    I + A_op diag(-2 x / w^3) is factorised once at the guess (converges linearly at a rate
    ~ the relative error of the guess, ~1e-2 from the m-k interpolant, ~1e-5 on the fine grid)."""
    A_op, b = _system(x)
    J = A_op * (-2.0 * x / w ** 3)[None, :]
    J[np.diag_indices_from(J)] += 1.0
    lu = lu_factor(J, overwrite_a=True, check_finite=False)
    for _ in range(60):
        dw = lu_solve(lu, -(w - np.sqrt(x) + A_op @ (x / w ** 2) + b), check_finite=False)
        w = w + dw
        if np.max(np.abs(dw / w)) < tol:
            break
    return w


def solve_universal(lo=-10.0, hi=12.0, per_decade=24):
    """w_hat at x = 10^(lo .. hi), per_decade nodes/decade, Richardson-extrapolated (du, 2 du).

    Coarse grid (2 du) from the m-k interpolant x^1/2 (1 + beta^3 x^1/2)^1/3, fine grid from
    the coarse solution (chord method); w = w_f + (w_f - w_c)/3 (error O(du^4)).
    """
    n2 = int(round((hi - lo) * per_decade / 2))
    x = np.logspace(lo, hi, 2 * n2 + 1)
    xc = x[::2]
    wc = _chord(xc, np.sqrt(xc) * np.cbrt(1.0 + BETA_M ** 3 * np.sqrt(xc)))
    lw = np.log(wc)
    guess = np.exp(np.interp(np.log(x), np.log(xc), lw))
    wf = _chord(x, guess)
    return x, wf * (1.0 + richardson_rel(wf, wc))


def richardson_rel(wf, wc):
    """Relative Richardson correction (w_f - w_c) / (3 w_f) of an O(du^2) solution w_f on the
    fine nodes from w_c on every other node (4-point interpolation at the odd nodes)."""
    rel = (wf[::2] - wc) / (3.0 * wf[::2])
    relf = np.empty_like(wf)
    relf[::2] = rel
    ri = np.concatenate(([3 * rel[0] - 3 * rel[1] + rel[2]], rel, [3 * rel[-1] - 3 * rel[-2] + rel[-3]]))
    relf[1::2] = (-ri[:-3] + 9.0 * ri[1:-2] + 9.0 * ri[2:-1] - ri[3:]) / 16.0   # 4-pt midpoint
    return relf


def _cumulative(x, e, de=None):
    """E_i = int_{x_0}^{x_i} e dx on log-uniform nodes: 4-point Gauss per interval in u = ln x,
    ln e at the Gauss points by 6-point Lagrange interpolation (errors ~du^6, i.e. < 1e-12).
    With de (a derivative of e in some parameter) also returns the same rule's derivative."""
    n, du = x.size, np.log(x[1] / x[0])
    le = np.log(e)
    gx, gw = np.polynomial.legendre.leggauss(4)
    i = np.arange(n - 1)
    start = np.clip(i - 2, 0, n - 6)
    pos = (i - start)[:, None] + 0.5 * (gx + 1.0)[None, :]      # Gauss points in stencil units
    vals = np.zeros_like(pos)
    dvals = np.zeros_like(pos)
    for k in range(6):                                           # Lagrange basis on 0..5
        lk = np.ones_like(pos)
        for j in range(6):
            if j != k:
                lk *= (pos - j) / (k - j)
        vals += lk * le[start + k][:, None]
        if de is not None:
            dvals += lk * (de / e)[start + k][:, None]
    u = np.log(x[start])[:, None] + pos * du
    f = np.exp(vals + u) * gw[None, :]
    E = np.concatenate(([0.0], np.cumsum(0.5 * du * np.sum(f, axis=1))))
    if de is None:
        return E
    return E, np.concatenate(([0.0], np.cumsum(0.5 * du * np.sum(f * dvals, axis=1))))


def _build_table(lo=-8.0, hi=10.0):
    """Universal solution and the interpolation table (see the module docstring)."""
    xs, ws = solve_universal()
    keep = (xs >= 10.0 ** lo * (1 - 1e-12)) & (xs <= 10.0 ** hi * (1 + 1e-12))
    x, w = xs[keep], ws[keep]
    e = w - np.sqrt(x)
    x0, xn = x[0], x[-1]
    d = (e[0] - NEAR_C2 * x0 - NEAR_C3 * x0 ** 1.5 * np.log(x0)) / x0 ** 1.5
    E0 = (0.5 * NEAR_C2 * x0 ** 2 + NEAR_C3 * x0 ** 2.5 * (0.4 * np.log(x0) - 0.16)
          + 0.4 * d * x0 ** 2.5)
    E = E0 + _cumulative(x, e)
    A = (w[-1] - BETA_M * xn ** (2.0 / 3.0)) / xn ** LAM_M
    phin = 2.0 / 3.0 * xn ** 1.5 + E[-1]
    cphi = phin - 0.6 * BETA_M * xn ** (5.0 / 3.0) - A * xn ** (LAM_M + 1.0) / (LAM_M + 1.0)
    return dict(xs=xs, ws=ws, x=x, w=w, e=e, E=E, d=d, A=A, cphi=cphi)


@contextlib.contextmanager
def _one_blas_thread():
    """Run a table build's dense algebra (n ~ 850: too small to gain from threads) on one
    OpenBLAS thread. Two reasons: on a loaded 2-core machine the threaded BLAS made the leak-off
    table 10x slower (25 s instead of 2.6 s wall); and a threaded LU sums in another order, so
    the table's last digits depended on the thread count of the process that built it, and
    numba freezes such a table into the kernels it compiles: a kernel cached by a dask worker
    (one thread) and one cached by a plain process (two) gave results 1e-13 apart for the same
    sources. Uses the OpenBLAS libraries numpy and scipy have loaded, if any; else no-op."""
    names = [(p + "_get_num_threads" + q, p + "_set_num_threads" + q)
             for p, q in (("openblas", ""), ("scipy_openblas", ""), ("scipy_openblas", "64_"))]
    done = []
    try:
        paths = sorted({ln.split()[-1] for ln in open("/proc/self/maps") if "openblas" in ln.lower()})
    except OSError:
        paths = []
    for path in paths:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for get_name, set_name in names:
            get, set_ = getattr(lib, get_name, None), getattr(lib, set_name, None)
            if get is not None and set_ is not None:
                done.append((set_, get()))
                set_(1)
                break
    try:
        yield
    finally:
        for set_, n in done:
            set_(n)


with _one_blas_thread():       # the table's digits independent of the process's BLAS threads
    TABLE = _build_table()
_X, _EX, _EE = TABLE["x"], TABLE["e"], TABLE["E"]
_PHI = 2.0 / 3.0 * _X ** 1.5 + _EE
_GK, _GKP = np.log(_EE), _X * _EX / _EE                        # ln E, d ln E / du   (x <= 1)
_GM, _GMP = np.log(_PHI), _X * (np.sqrt(_X) + _EX) / _PHI     # ln Phi, d ln Phi / du (x >= 1)
_LX0, _LXN = float(np.log(_X[0])), float(np.log(_X[-1]))
_DU = float((_LXN - _LX0) / (_X.size - 1))
_NT = _X.size
_D, _A, _CPHI = float(TABLE["d"]), float(TABLE["A"]), float(TABLE["cphi"])
_LAM, _KAP, _BETA, _C2, _C3 = float(LAM_M), float(KAP_M), float(BETA_M), float(NEAR_C2), float(NEAR_C3)


# ---------------------------------------------------------------------------------------
# numba kernels
# ---------------------------------------------------------------------------------------
@njit(cache=True, nogil=True)
def _hermite(lx, g, gp):
    """Cubic Hermite in u = ln x of node values g and slopes gp = dg/du: (g(u), g'(u))."""
    q = (lx - _LX0) / _DU
    i = min(max(int(q), 0), _NT - 2)
    t = min(max(q - i, 0.0), 1.0)
    t2, t3 = t * t, t * t * t
    val = ((2 * t3 - 3 * t2 + 1) * g[i] + (t3 - 2 * t2 + t) * _DU * gp[i]
           + (3 * t2 - 2 * t3) * g[i + 1] + (t3 - t2) * _DU * gp[i + 1])
    der = ((6 * t2 - 6 * t) * (g[i] - g[i + 1]) / _DU + (3 * t2 - 4 * t + 1) * gp[i]
           + (3 * t2 - 2 * t) * gp[i + 1])
    return val, der


@njit(cache=True, nogil=True)
def _kform(lx):
    """For lx = ln x <= 0: (w_hat/x^1/2, Phi/x^3/2 - 2/3, D/x^2), D = 2 x w_hat - 3 Phi.

    Table: Hermite of ln E (E = Phi - (2/3) x^{3/2} ~ 2 pi x^2); e = E (ln E)'/x exactly.
    """
    if lx < _LX0:
        x = np.exp(lx)
        r = np.exp(0.5 * lx)
        a = 1.0 + _C2 * r + _C3 * x * lx + _D * x
        b = 0.5 * _C2 * r + _C3 * x * (0.4 * lx - 0.16) + 0.4 * _D * x
        c = 2.0 * np.pi + r * (_C3 * (0.8 * lx + 0.48) + 0.8 * _D)
        return a, b, c
    g, gp = _hermite(lx, _GK, _GKP)
    ex = np.exp(g - 1.5 * lx)                                   # E / x^{3/2}
    return 1.0 + ex * gp, ex, np.exp(g - 2.0 * lx) * (2.0 * gp - 3.0)


@njit(cache=True, nogil=True)
def _mform(lx):
    """For lx = ln x > 0: (w_hat/x^2/3, Phi/x^5/3, D/x^5/3).

    Table: Hermite of ln Phi (~ ln(3 beta/5) + 5 u/3); w_hat = Phi (ln Phi)'/x exactly.
    """
    if lx > _LXN:
        y = np.exp(-_KAP * lx)
        z = np.exp(-5.0 / 3.0 * lx)
        a = _BETA + _A * y
        b = 0.6 * _BETA + _A / (_LAM + 1.0) * y + _CPHI * z
        c = 0.2 * _BETA + _A * (2.0 - 3.0 / (_LAM + 1.0)) * y - 3.0 * _CPHI * z
        return a, b, c
    f, fp = _hermite(lx, _GM, _GMP)
    ph = np.exp(f - 5.0 / 3.0 * lx)                             # Phi / x^{5/3}
    return ph * fp, ph, ph * (2.0 * fp - 3.0)


@njit(cache=True, nogil=True)
def _lnx(s, V, Kp):
    """ln(s / l_mk) = ln s + 2 ln V - 6 ln K' (no overflow)."""
    return np.log(s) + 2.0 * np.log(V) - 6.0 * np.log(Kp)


@njit(cache=True, nogil=True)
def universal_opening(x):
    """w_hat(x), the universal k-m solution of (U) (x >= 0)."""
    if not x > 0.0:
        return 0.0
    lx = np.log(x)
    if lx <= 0.0:
        return np.sqrt(x) * _kform(lx)[0]
    return x ** (2.0 / 3.0) * _mform(lx)[0]


@njit(cache=True, nogil=True)
def universal_volume(x):
    """Phi(x) = int_0^x w_hat (x >= 0)."""
    if not x > 0.0:
        return 0.0
    lx = np.log(x)
    if lx <= 0.0:
        return x ** 1.5 * (2.0 / 3.0 + _kform(lx)[1])
    return x ** (5.0 / 3.0) * _mform(lx)[1]


@njit(cache=True, nogil=True)
def tip_opening(s, V, Kp):
    """Opening w(s) of the k-m asymptote at distance s from the tip (eqs. L, E; units E'=mu'=1).

    V = 0: w = K' s^{1/2} (LEFM, eq. 2.10); K' = 0: w = beta_m V^{1/3} s^{2/3}; s <= 0: 0.
    Negative V or K' are treated as 0.
    """
    if not s > 0.0:
        return 0.0
    V, Kp = max(V, 0.0), max(Kp, 0.0)
    if V == 0.0:
        return Kp * np.sqrt(s)
    if Kp == 0.0:
        return _BETA * np.cbrt(V) * s ** (2.0 / 3.0)
    lx = _lnx(s, V, Kp)
    if lx <= 0.0:
        return Kp * np.sqrt(s) * _kform(lx)[0]
    return np.cbrt(V) * s ** (2.0 / 3.0) * _mform(lx)[0]


@njit(cache=True, nogil=True)
def tip_volume(h, V, Kp):
    """(vol, dvol/dh, dvol/dV), vol = int_0^h w(s) ds (tip-cell mean opening = vol / h).

    dvol/dh = w(h) exactly; dvol/dV = (2 h w - 3 vol)/V from the scaling vol = w_mk l_mk Phi(h/l_mk),
    evaluated cancellation-free.  Limits: V = 0: vol = (2/3) K' h^{3/2}, dvol/dV = 2 pi h^2/K'^2;
    K' = 0: vol = (3/5) beta_m V^{1/3} h^{5/3}, dvol/dV = (beta_m/5) V^{-2/3} h^{5/3} (inf at V = 0).
    """
    if not h > 0.0:
        return 0.0, 0.0, 0.0
    V, Kp = max(V, 0.0), max(Kp, 0.0)
    if Kp == 0.0:
        if V == 0.0:
            return 0.0, 0.0, np.inf
        c = np.cbrt(V) * h ** (2.0 / 3.0)
        return 0.6 * _BETA * c * h, _BETA * c, 0.2 * _BETA * c * h / V
    if V == 0.0:
        return 2.0 / 3.0 * Kp * h ** 1.5, Kp * np.sqrt(h), 2.0 * np.pi * (h / Kp) ** 2
    lx = _lnx(h, V, Kp)
    if lx <= 0.0:
        a, b, c = _kform(lx)
        sk = Kp * np.sqrt(h)
        return sk * h * (2.0 / 3.0 + b), sk * a, (h / Kp) ** 2 * c
    a, b, c = _mform(lx)
    sm = np.cbrt(V) * h ** (2.0 / 3.0)
    return sm * h * b, sm * a, sm * h / V * c


@njit(cache=True, nogil=True)
def front_speed(h, wbar, K):
    """Tip speed V >= 0 at which the universal asymptote's mean over a tip cell of length h
    equals wbar: the inversion of tip_volume (re-exported as solver.flow.front_speed; it lives
    here so that solver.tip_leakoff can call it without importing solver.flow).

    V = 0 when wbar is at or below the LEFM mean (2/3) K h^{1/2}, i.e. K_I <= K_Ic (eq. 2.9):
    the front stays. Newton on u = V^{1/3}, kept inside a bracket. Returns (V, dV/dh, dV/dwbar).
    """
    target = wbar * h
    if target <= tip_volume(h, 0.0, K)[0]:
        return 0.0, 0.0, 0.0
    lo = 0.0
    hi = max(target / (0.6 * 2.1436 * h ** (5.0 / 3.0)), 1e-300)
    while tip_volume(h, hi ** 3, K)[0] < target:
        lo = hi
        hi *= 2.0
    u = 0.5 * (lo + hi)
    for _ in range(200):
        vol, _dh, dv_dV = tip_volume(h, u ** 3, K)
        f = vol - target
        if f > 0.0:
            hi = u
        else:
            lo = u
        u_new = u - f / (dv_dV * 3.0 * u * u)
        if not (lo < u_new < hi):
            u_new = 0.5 * (lo + hi)
        if abs(u_new - u) <= 1e-15 * u:
            u = u_new
            break
        u = u_new
    V = u ** 3
    vol, dv_dh, dv_dV = tip_volume(h, V, K)
    # F(V, h, wbar) = vol(h, V) - wbar h = 0
    return V, -(dv_dh - wbar) / dv_dV, h / dv_dV


@njit(cache=True, nogil=True)
def _excess(lx):
    """(Phi/x^{3/2} - 2/3, d/dlx of it) for the inversion."""
    if lx <= 0.0:
        a, b, c = _kform(lx)
        return b, 0.5 * np.exp(0.5 * lx) * c
    a, b, c = _mform(lx)
    x16 = np.exp(lx / 6.0)
    return x16 * b - 2.0 / 3.0, 0.5 * x16 * c


@njit(cache=True, nogil=True)
def tip_speed(h, wbar, Kp):
    """Tip speed V >= 0 with tip_volume(h, V, K')[0] / h = wbar (inverse, for diagnostics).

    V = 0 if wbar <= (2/3) K' h^{1/2} (K_I <= K_Ic).  Solves ln(Phi/x^{3/2} - 2/3) =
    ln(wbar/(K' h^{1/2}) - 2/3) for ln x by bracketed Newton (slope between 1/6 and 1/2),
    then V = K'^3 (x/h)^{1/2}.  K' = 0: V = (wbar / ((3/5) beta_m h^{2/3}))^3.
    """
    if not (h > 0.0 and wbar > 0.0):
        return 0.0
    Kp = max(Kp, 0.0)
    if Kp == 0.0:
        return (wbar / (0.6 * _BETA * h ** (2.0 / 3.0))) ** 3
    r = wbar / Kp / np.sqrt(h) - 2.0 / 3.0
    if not r > 0.0:
        return 0.0
    if r > 1e30:                  # x > 1e170: the m-vertex correction is below 1e-90
        return (wbar / (0.6 * _BETA * h ** (2.0 / 3.0))) ** 3
    target = np.log(r)
    lx = 2.0 * np.log(r / (0.5 * _C2)) if r < 0.3 else 6.0 * np.log((r + 2.0 / 3.0) / (0.6 * _BETA))
    lo, hi = -np.inf, np.inf
    for _ in range(200):
        f, df = _excess(lx)
        g = np.log(f) - target
        if g > 0.0:
            hi = lx
        else:
            lo = lx
        step = -g * f / df
        new = lx + step
        if not (lo < new < hi):
            new = 0.5 * (lo + hi) if (lo > -np.inf and hi < np.inf) else lx + max(min(step, 50.0), -50.0)
        if abs(new - lx) <= 1e-14 * max(1.0, abs(lx)):
            lx = new
            break
        lx = new
    return np.exp(0.5 * (lx - np.log(h)) + 3.0 * np.log(Kp))


@njit(cache=True, nogil=True)
def local_exponent(s, V, Kp):
    """d ln w / d ln s of the universal asymptote at distance s from the tip: 1/2 in the
    toughness layer (V = 0 or s << l_mk), 2/3 in the viscous one (Kp = 0 or s >> l_mk)."""
    if V <= 0.0 or s <= 0.0:
        return 0.5
    if Kp <= 0.0:
        return 2.0 / 3.0
    r = 1.01
    return np.log(tip_opening(s * r, V, Kp) / tip_opening(s / r, V, Kp)) / (2.0 * np.log(r))


@njit(cache=True, nogil=True)
def viscous_fraction(s, V, Kp):
    """theta = 6 (e - 1/2) in [0, 1] for each distance s[i] from the tip, e the local exponent."""
    out = np.empty(s.size)
    for i in range(s.size):
        out[i] = min(max(6.0 * (local_exponent(s[i], V, Kp) - 0.5), 0.0), 1.0)
    return out
