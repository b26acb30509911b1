"""Universal toughness-viscosity-leak-off (k-m-mtilde) tip asymptote, plane strain, zero lag.

A semi-infinite crack moving steadily at speed V > 0 with Carter leak-off (Garagash, Detournay &
Adachi 2011, J. Fluid Mech. 669:260; Dontsov & Peirce 2015, J. Fluid Mech. 781:R1).  Units
E' = mu' = 1 (solver/__init__.py); s >= 0 is the distance from the tip; C' = 2 C_L (both walls),
K' = 4 (2/pi)^{1/2} K_Ic.

Equations (solver.tip's L and E with leak-off)
    fluid balance in the tip frame, t - t0 = s/V:   q = V w + 2 C' (V s)^{1/2}
    lubrication                                     dp/ds = V/w^2 + 2 C' (V s)^{1/2}/w^3      (L')
    elasticity, non-singular form                   w = K' s^{1/2} - (4/pi) int F(s,t) p'(t) dt (E)
Scaling (k-m, as solver.tip): l_mk = (K'^3/V)^2, w_mk = K'^4/V, x = s/l_mk, w = w_mk w_hat(x; chi),
    w_hat = x^{1/2} - (4/pi) int_0^inf F(x,t) [1/w_hat^2 + chi t^{1/2}/w_hat^3] dt,
    chi = 2 C' / (K' V^{1/2})                                                              (U')
(F scales like s, so int F p' dt ~ l^2 dp/ds; V l_mk^2/w_mk^2 = w_mk, and the leak term gives
2 C' V^{1/2} l_mk^{5/2}/w_mk^3 = chi w_mk.)

Structure of the solution (derived from (U') here, each statement checked by a test)
    k (x -> 0):  w_hat = x^{1/2} + 4 pi (1+chi) x + (64/3)(1+chi)(2+3chi) x^{3/2} ln x + d x^{3/2}
                 (storage and leak fluxes are both ~ s^{1/2} at the k vertex: t p'(t) -> 1 + chi).
    mtilde:      w = beta_mt (4 C'^2 V)^{1/8} s^{5/8}, i.e. w_hat = beta_mt chi^{1/4} x^{5/8},
                 beta_mt^4 = 1/c(5/8) = 256/(15 (2^{1/2} - 1)), beta_mt = 2.5336 (Lenoach 1995;
                 c(mu) = mu (mu-1) cot(pi mu)/4 is solver.tip's Mellin multiplier).
    m (x -> inf): w_hat = beta_m x^{2/3} (1 + a1 y + a2 y^2 + a3 y^3) + A x^{lam}, y = x^{-1/6},
                 a1 = chi/(2 beta_m), a2 = -3 a1^2, a3 = 64 a1^3 (forced by the leak term; a1 is
                 w = C' (s/V)^{1/2}, in the null space of the pressure operator), lam = tip.LAM_M.
    The far field is ALWAYS the m vertex (with w ~ s^{5/8} the storage flux V w would outgrow the
    leak flux ~ s^{1/2}).  For chi >> 1 the mtilde vertex is an intermediate asymptote on
    chi^{-2} << x << chi^6: k-mtilde layer at s ~ K'^8/(4 C'^2 V) (z = x chi^2 ~ 1), reached like
    z^{LAM_MT - 5/8} = z^{-0.555} (LAM_MT = 0.0700, root of c(mu) + 3 c(5/8) = 0, the linearised
    mtilde vertex); mtilde-m layer at s ~ (2 C')^6/V^5 (xi = x/chi^6 ~ 1), left slowly, like
    1 + b1 xi^{1/8} + b2 xi^{1/4} + b3 xi^{3/8} (b1 = 0.514, forced by viscosity).  For chi << 1
    leak-off is an O(chi) correction everywhere.  K' = 0: the m-mtilde family w = W omega(xi),
    W = V^{1/3} l_mmt^{2/3}, l_mmt = (2 C')^6/V^5 (vol ~ V^{1/8} near the tip).

Numerical solution (solver.tip's method, its collocation code shared): log-uniform nodes,
h = t p'(t) piecewise linear in ln t, Toeplitz product-integration weights (tip.hat_matrix), tails
from the vertex forms (near: h = 1 + chi + c (t/x_0)^{1/2}; far: the m series plus the free lam
term matched at the last node), unknown e = w_hat - x^{1/2} (no cancellation as x -> 0), chord
Newton in relative form, Richardson on two grids (du, 2 du).  One row per chi on the common grid
1e-24 <= x <= 1e47 (12 nodes/decade), chi_j = e^{zeta_j} - 1 with zeta uniform on
[0, ln(1 + CHI_MAX)] (57 rows, dzeta = 0.247), each with d/dchi from the linearised system
(Richardson too), by continuation in chi.  Row 0 is solver.tip's own table at these nodes.

Table: G = ln E, E = Phi - (2/3) x^{3/2} the excess volume over LEFM (Phi = int_0^x w_hat), with
G_u, G_zeta, G_uzeta (u = ln x): a C1 bicubic Hermite in (u, zeta) with exact partials; the
opening is the exact x-derivative of the interpolated volume.  Below the table, E = 2 pi (1+chi)
x^2 [1 + r (q1 + q2 ln r) + q3 r^2], r = (x/x_lo)^{1/2}, q2 from the k expansion; above it,
E = E_series (1 + q1 rho + q2 rho^2), rho = (x/x_hi)^{-(2/3 - lam)}: C1 joins.  chi > CHI_MAX (near
arrest, or K' -> 0): the two layers are > chi^8 = 1e48 apart and the solution factorises,
E(x; chi) = (CHI_MAX/chi)^3 E(x_a; CHI_MAX) O(xi)/O(xi_a), x_a = x chi^2/CHI_MAX^2 (same place in
the k-mtilde layer), O = Phi/Phi_mt of the toughness-free m-mtilde solution (from the CHI_MAX row
for xi >= Y_M = CHI_MAX^-4, whose toughness layer is 1e24 away; from the b-series below),
xi_a = x_a/CHI_MAX^6: exact at chi = CHI_MAX and at K' = 0, error O(1/CHI_MAX) in between
(measured 2e-7 against direct solves at chi = 3e6, 1e7).

Accuracy (tests/test_tip_leakoff.py): w_hat within 2e-7 of a 24 nodes/decade solve at any
(x, chi); excess E within 1e-6 (4e-6 below x = 1e-24); residual of (U') by adaptive quadrature
on the interpolated table < 1e-6; Dontsov & Peirce's closed form within 1.4e-3 of ours.
"""
import functools

import numpy as np
from numba import njit
from scipy.linalg import lu_factor, lu_solve

from . import tip as _tip
from .tip import (BETA_M, KAP_M, LAM_M, _one_blas_thread, _tail_far, _tail_near, hat_matrix,
                  richardson_rel)

BETA_MT = 4.0 / (15.0 * (np.sqrt(2.0) - 1.0)) ** 0.25
CHI_MAX = 1.0e6
LO, HI, PER_DECADE = -24.0, 47.0, 12
DZETA = 0.25
N_FAR, N_NEAR = 3, 3              # forced terms of the m-vertex / mtilde-vertex series
Y_M = CHI_MAX ** -4.0             # below xi = Y_M the m-mtilde factor is taken from its series
                                  # (the table's P[6] = ln of it, for the chi_max it was built with)


def c_mellin(mu):
    """dp/ds = c(mu) s^{mu-2} for w = s^mu (solver.tip docstring), continued to all mu."""
    if abs(mu) < 1e-14:
        return -1.0 / (4.0 * np.pi)
    if abs(mu - 1.0) < 1e-14:
        return 1.0 / (4.0 * np.pi)
    return mu * (mu - 1.0) / np.tan(np.pi * mu) / 4.0


def _mt_exponent():
    """Root mu in (0, 1/2) of c(mu) + 3 c(5/8) = 0: the free correction w = B x^{5/8} + a x^mu of
    the linearised mtilde vertex (leak term x^{1/2}/w^3 -> -3 c(5/8) x^-2 w_1); the k layer
    reaches the mtilde vertex through it, relative z^{mu - 5/8} = z^{-0.555}."""
    f = lambda m: c_mellin(m) + 3.0 * c_mellin(0.625)
    a, b = 1e-6, 0.5 - 1e-12
    for _ in range(200):
        c = 0.5 * (a + b)
        a, b = (a, c) if f(c) > 0.0 else (c, b)
    return 0.5 * (a + b)


def _series_power(S, alpha):
    """Coefficients of S(y)^alpha, S_0 = 1, truncated to len(S) (J. C. P. Miller's recurrence)."""
    T = np.zeros_like(S)
    T[0] = 1.0
    for m in range(1, S.size):
        T[m] = sum(((alpha + 1.0) * k - m) * S[k] * T[m - k] for k in range(1, m + 1)) / m
    return T


def vertex_series(mu0, B, delta, av, sv, al, sl, N):
    """Forced corrections of a power-law vertex w = B x^mu0 S(y), y = x^delta, S = 1 + sum c_n y^n.

    Lubrication dp/dx = av x^0 / w^2 + al x^{1/2} / w^3 written as B^-2 x^{-2 mu0} S^-2 (shifted
    by sv orders of y) + B^-3 x^{1/2 - 3 mu0} S^-3 (shifted by sl); elasticity of the term
    c_n y^n is B c_n c(mu0 + n delta) x^{mu0 + n delta - 2}.  Order n is linear in c_n."""
    c = np.zeros(N + 1, dtype=complex)
    c[0] = 1.0

    def bal(cc, n):
        r = B * c_mellin(mu0 + n * delta) * cc[n]
        if n - sv >= 0:
            r -= av * B ** -2 * _series_power(cc, -2.0)[n - sv]
        if n - sl >= 0:
            r -= al * B ** -3 * _series_power(cc, -3.0)[n - sl]
        return r

    for n in range(1, N + 1):
        c0 = c.copy()
        c1 = c.copy()
        c1[n] = 1.0
        f0, f1 = bal(c0, n), bal(c1, n)
        c[n] = -f0 / (f1 - f0)
    return c


def far_coefficients(chi):
    """(a_n, H_k): m-vertex series w_hat = beta x^{2/3} sum a_n x^{-n/6} and h = t dp/dt =
    beta^-2 t^{-1/3} sum H_k t^{-k/6} (k <= N_FAR), for leak-off parameter chi (may be complex).
    Each order carries one factor chi: a_n = alpha_n chi^n with alpha from chi = 1."""
    a = _ALPHA * chi ** np.arange(N_FAR + 1)
    sh = np.zeros(N_FAR + 1, dtype=complex)
    sh[1:] = (chi / BETA_M) * _series_power(a, -3.0)[:-1]
    return a, _series_power(a, -2.0) + sh


LAM_MT = _mt_exponent()
_ALPHA = vertex_series(2.0 / 3.0, BETA_M, -1.0 / 6.0, 1.0, 0, 1.0, 1, N_FAR)


def near_mt_coefficients():
    """b_n of the toughness-free m-mtilde solution near its mtilde vertex (xi -> 0), units
    2 C' = V = 1: omega = beta_mt xi^{5/8} (1 + sum b_n xi^{n/8})."""
    return vertex_series(5.0 / 8.0, BETA_MT, 1.0 / 8.0, 1.0, 1, 1.0, 0, N_NEAR).real


def near_c3(chi):
    """Coefficient of x^{3/2} ln x in w_hat at the k vertex: h = (1+b x^1/2)^-2 + chi (1+b x^1/2)^-3
    with b = 4 pi (1+chi) gives dp/dx = -(2+3chi) b x^{-1/2}, and w = x^{3/2} ln x has
    dp/dx = -(3 pi/16) x^{-1/2} (solver.tip)."""
    return 64.0 / 3.0 * (1.0 + chi) * (2.0 + 3.0 * chi)


# ---------------------------------------------------------------------------------------
# the collocation solve for one chi on one grid
# ---------------------------------------------------------------------------------------
class _Grid:
    """chi-independent parts of the discrete (U') on the log-uniform nodes x."""

    def __init__(self, x):
        n = x.size
        self.x, self.sx = x, np.sqrt(x)
        du, M = hat_matrix(x)
        i = np.arange(n)
        l0, lh = _tail_near(-i * du, 0.0), _tail_near(-i * du, 0.5)
        vN = (n - 1 - i) * du
        self.cn = lh * np.sqrt(x / x[0])
        self.near = l0 - self.cn                                   # times (1 + chi)
        tk = _tail_far(vN, LAM_M - 1.0)
        self.cf = BETA_M ** -2 * x ** (-1.0 / 3.0) * tk * (x / x[-1]) ** (-KAP_M)
        ak = [-1.0 / 3.0 - k / 6.0 for k in range(N_FAR + 1)]    # h ~ t^ak, times H_k
        self.far = np.array([BETA_M ** -2 * x ** a * _tail_far(vN, a) for a in ak])
        self.farN = x[-1] ** (-np.arange(N_FAR + 1) / 6.0)        # S_H(x_N) = sum H_k farN_k
        M[:, 0] += self.cn
        M[:, -1] += self.cf * BETA_M ** 2 * x[-1] ** (1.0 / 3.0)
        self.A = (4.0 / np.pi) * x[:, None] * M

    def b(self, chi):
        """Constant part of the discrete (U') and its chi-derivative (complex step in H_k)."""
        H = far_coefficients(chi + 1e-30j)[1]
        tail = self.far.T @ H - self.cf * (self.farN @ H)
        b = (4.0 / np.pi) * self.x * ((1.0 + chi) * self.near + tail.real)
        db = (4.0 / np.pi) * self.x * (self.near + tail.imag * 1e30)
        return b, db

    def h(self, e, chi):
        """h = t dp/dt at the nodes, dh/de, dh/dchi."""
        w = self.sx + e
        x = self.x
        h = x / w ** 2 + chi * x * self.sx / w ** 3
        return h, -2.0 * x / w ** 3 - 3.0 * chi * x * self.sx / w ** 4, x * self.sx / w ** 3

    def solve(self, chi, e, lu=None, d=None, tol=1e-13, max_chord=12):
        """e = w_hat - x^{1/2} from the guess e and de/dchi, by chord iterations with the
        factorised Jacobian `lu` of a nearby state (refactorised here only when the chord
        iteration is slow).  Returns (e, de, lu).  The Jacobian is used in relative form
        diag(w)^-1 J diag(w): J itself spans x_i/x_j ~ 1e70 and would defeat the pivoting."""
        b, db = self.b(chi)
        if lu is None:
            lu = self._jac(e, chi)

        def chord(rhs_of, d, tol):
            for it in range(max_chord):
                ws = lu[2]
                dd = ws * lu_solve(lu[:2], rhs_of(d) / ws, check_finite=False)
                d = d + dd
                if np.max(np.abs(dd / d)) < tol:
                    return d, True
            return d, False

        for attempt in range(4):
            e, ok = chord(lambda e: -(e + self.A @ self.h(e, chi)[0] + b), e, tol)
            if ok:
                break
            lu = self._jac(e, chi)
        else:
            raise RuntimeError("tip_leakoff: chord iteration did not converge at chi = %g" % chi)
        # de/dchi: J de = -(A dh/dchi + db), J de = de + A (dh/de de) at the solution
        h, dh, dhc = self.h(e, chi)
        rhs = -(self.A @ dhc + db)
        d0 = e * 1e-3 if d is None else d          # any nonzero start
        for attempt in range(2):
            d, ok = chord(lambda d: rhs - d - self.A @ (dh * d), d0, 1e3 * tol)
            if ok:
                break
            lu = self._jac(e, chi)
        else:
            raise RuntimeError("tip_leakoff: de/dchi did not converge at chi = %g" % chi)
        return e, d, lu

    def _jac(self, e, chi):
        w = self.sx + e
        J = self.A * (self.h(e, chi)[1] * w)[None, :] / w[:, None]
        J[np.diag_indices_from(J)] += 1.0
        return lu_factor(J, overwrite_a=True, check_finite=False) + (w,)


def solve_rows(chis, lo=LO, hi=HI, per_decade=PER_DECADE):
    """Rows e(x; chi), de/dchi for the increasing chis, Richardson-extrapolated (du, 2 du).

    Returns (x, e, de) with e, de of shape (len(chis), n)."""
    n2 = int(round((hi - lo) * per_decade / 2))
    x = np.logspace(lo, hi, 2 * n2 + 1)
    grids = (_Grid(x[::2]), _Grid(x))
    out_e, out_d = [], []
    state = [None, None]
    for j, chi in enumerate(chis):
        res = []
        for g, gr in enumerate(grids):
            if state[g] is None:
                xx = gr.x                # w^3 = w_k^3 + w_mt^3 + w_m^3 (k-m: solver.tip's guess)
                wmt = BETA_MT * chi ** 0.25 * xx ** 0.625
                w0 = np.sqrt(xx) * np.cbrt(1.0 + (wmt / np.sqrt(xx)) ** 3 + BETA_M ** 3 * np.sqrt(xx))
                guess, lu = w0 - np.sqrt(xx), None
            else:
                ep, dp, lu, chip = state[g]
                guess = np.maximum(ep + (chi - chip) * dp, 0.5 * ep)
                dguess = dp * (1.0 + chip) / (1.0 + chi)     # de/dchi ~ 1/(1 + chi) roughly
            e, d, lu = gr.solve(chi, guess, lu, None if state[g] is None else dguess)
            state[g] = (e, d, lu, chi)
            res.append((e, d))
        (ec, dc), (ef, df) = res
        wf, wc = np.sqrt(x) + ef, np.sqrt(x[::2]) + ec
        rel = richardson_rel(wf, wc)
        out_e.append(ef + wf * rel)
        out_d.append(df * (1.0 + richardson_rel(df, dc)))
    return x, np.array(out_e), np.array(out_d)


# ---------------------------------------------------------------------------------------
# the table (built lazily, once)
# ---------------------------------------------------------------------------------------
def zeta_nodes(chi_max=CHI_MAX, dzeta=DZETA):
    """Uniform zeta = ln(1 + chi) nodes on [0, ln(1 + chi_max)], spacing <= dzeta."""
    zmax = np.log1p(chi_max)
    nz = int(np.ceil(zmax / dzeta)) + 1
    return np.linspace(0.0, zmax, nz)


def _row_table(x, e, de, chi):
    """(G, G_u, G_zeta, G_uzeta) of one row: G = ln E, E = int_0^x e, u = ln x, zeta = ln(1+chi).

    int_0^{x_0} e from e = 4 pi (1+chi) x [1 + c (x/x_0)^{1/2}] with c fixed by the solved e_0
    (the k expansion; what it leaves out, the ln x of the next term, is ~1e-6 of E at x_0 for
    chi = 1e6 and decays like (x_0/x)^2)."""
    x0 = x[0]
    al, dal = 4.0 * np.pi * (1.0 + chi) * x0, 4.0 * np.pi * x0
    E0, dE0 = x0 * (0.1 * al + 0.4 * e[0]), x0 * (0.1 * dal + 0.4 * de[0])
    E, dE = _tip._cumulative(x, e, de)
    E, dE = E + E0, dE + dE0
    G, Gu = np.log(E), x * e / E
    Gc = dE / E
    Guc = x * de / E - Gu * Gc
    return G, Gu, (1.0 + chi) * Gc, (1.0 + chi) * Guc


def _tip_row(x):
    """(G, G_u) of solver.tip's own k-m table at the nodes x (chi = 0), so that C' -> 0+ meets
    solver.tip.tip_volume continuously.  G_u = (D/E + 3)/2 with D = 2 x w_hat - 3 Phi."""
    G, Gu = np.empty_like(x), np.empty_like(x)
    for i, xx in enumerate(x):
        lx = np.log(xx)
        if lx <= 0.0:
            a, b, c = _tip._kform(lx)               # w/x^1/2, E/x^3/2, D/x^2
            E, D = b * xx ** 1.5, c * xx ** 2
        else:
            a, b, c = _tip._mform(lx)               # w/x^2/3, Phi/x^5/3, D/x^5/3
            E, D = b * xx ** (5.0 / 3.0) - 2.0 / 3.0 * xx ** 1.5, c * xx ** (5.0 / 3.0)
        G[i], Gu[i] = np.log(E), 0.5 * (D / E + 3.0)
    return G, Gu


def build(chi_max=CHI_MAX, dzeta=DZETA, lo=LO, hi=HI, per_decade=PER_DECADE):
    """Solve all rows and assemble the arrays the kernels take (see `tables`)."""
    zeta = zeta_nodes(chi_max, dzeta)
    chis = np.expm1(zeta)
    x, e, de = solve_rows(chis, lo, hi, per_decade)
    rows = [_row_table(x, e[j], de[j], chis[j]) for j in range(chis.size)]
    G, GU, GZ, GUZ = (np.ascontiguousarray(np.array([r[k] for r in rows])) for k in range(4))
    solved0 = (G[0].copy(), GU[0].copy())
    G[0], GU[0] = _tip_row(x)
    alpha = _ALPHA.real                                     # a_n = alpha_n chi^n
    b = near_mt_coefficients()
    P = np.array([np.log(x[0]), np.log(x[1] / x[0]), x.size, zeta[1] - zeta[0], zeta.size,
                  np.log(chis[-1]), -4.0 * np.log(chis[-1]), alpha[1], alpha[2], alpha[3],
                  b[1], b[2], b[3]])
    return dict(x=x, e=e, de=de, chis=chis, zeta=zeta, G=G, GU=GU, GZ=GZ, GUZ=GUZ,
                solved0=solved0, P=P)


# what the kernels take when there is no leak-off (Cp = 0 never reads it): the same types
NO_TABLES = (np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1)),
             np.zeros(13))


@functools.lru_cache(maxsize=1)
def built():
    """The table and its raw rows (dict, see `build`), computed once per process."""
    with _one_blas_thread():
        return build()


def tables():
    """The tuple (G, G_u, G_zeta, G_uzeta, P) every kernel takes, built on first use
    (~1.4 s of one idle core; numba freezes globals at compile time, hence an argument)."""
    t = built()
    return (t["G"], t["GU"], t["GZ"], t["GUZ"], t["P"])


# ---------------------------------------------------------------------------------------
# numba kernels.  T = tables() = (G, GU, GZ, GUZ, P); P = [u0, du, nu, dz, nz, ln chi_max,
# ln Y_M, alpha_1..3, b_1..3]
# ---------------------------------------------------------------------------------------
@njit(cache=True, nogil=True)
def _h4(t):
    """Cubic Hermite bases (value at 0, value at 1, slope at 0, slope at 1) and t-derivatives."""
    t2, t3 = t * t, t * t * t
    return ((2 * t3 - 3 * t2 + 1, 3 * t2 - 2 * t3, t3 - 2 * t2 + t, t3 - t2),
            (6 * t2 - 6 * t, 6 * t - 6 * t2, 3 * t2 - 4 * t + 1, 3 * t2 - 2 * t))


@njit(cache=True, nogil=True)
def _bicubic(u, z, T):
    """C1 bicubic Hermite of G on the (u, zeta) nodes: (G, G_u, G_z, G_uz), u, z inside."""
    G, GU, GZ, GUZ, P = T
    u0, du, nu, dz, nz = P[0], P[1], int(P[2]), P[3], int(P[4])
    q = (u - u0) / du
    i = min(max(int(q), 0), nu - 2)
    t = min(max(q - i, 0.0), 1.0)
    r = z / dz
    j = min(max(int(r), 0), nz - 2)
    s = min(max(r - j, 0.0), 1.0)
    (a0, a1, a2, a3), (da0, da1, da2, da3) = _h4(t)
    (b0, b1, b2, b3), (db0, db1, db2, db3) = _h4(s)
    Pu = (a0, a1)
    Qu = (a2 * du, a3 * du)
    dPu = (da0 / du, da1 / du)
    dQu = (da2, da3)
    Rz = (b0, b1)
    Sz = (b2 * dz, b3 * dz)
    dRz = (db0 / dz, db1 / dz)
    dSz = (db2, db3)
    f = fu = fz = fuz = 0.0
    for a in range(2):
        for b in range(2):
            ii, jj = i + a, j + b
            g, gu, gz, guz = G[jj, ii], GU[jj, ii], GZ[jj, ii], GUZ[jj, ii]
            f += Pu[a] * Rz[b] * g + Qu[a] * Rz[b] * gu + Pu[a] * Sz[b] * gz + Qu[a] * Sz[b] * guz
            fu += dPu[a] * Rz[b] * g + dQu[a] * Rz[b] * gu + dPu[a] * Sz[b] * gz + dQu[a] * Sz[b] * guz
            fz += Pu[a] * dRz[b] * g + Qu[a] * dRz[b] * gu + Pu[a] * dSz[b] * gz + Qu[a] * dSz[b] * guz
            fuz += (dPu[a] * dRz[b] * g + dQu[a] * dRz[b] * gu + dPu[a] * dSz[b] * gz
                    + dQu[a] * dSz[b] * guz)
    return f, fu, fz, fuz


@njit(cache=True, nogil=True)
def _far_series(u, chi, P):
    """ln E_s and (d/du, d/dzeta, d^2/du dzeta) of the m-vertex series
    E_s = beta [3/5 x^{5/3} + a1 (2/3) x^{3/2} + a2 (3/4) x^{4/3} + a3 (6/7) x^{7/6}] - (2/3) x^{3/2},
    a_n = alpha_n chi^n, at u = ln x (x >= 1e47: every term is positive-definite in sum)."""
    S = 0.0
    Su = 0.0
    Sc = 0.0
    Suc = 0.0
    for n in range(4):
        p = 5.0 / 3.0 - n / 6.0
        an = 1.0 if n == 0 else P[6 + n] * chi ** n
        dan = 0.0 if n == 0 else P[6 + n] * n * chi ** (n - 1)
        c, dc = BETA_M * an / p, BETA_M * dan / p
        if n == 1:
            c -= 2.0 / 3.0
        y = np.exp((p - 5.0 / 3.0) * u)
        S += c * y
        Su += p * c * y
        Sc += dc * y
        Suc += p * dc * y
    L, Lu, Lc = 5.0 / 3.0 * u + np.log(S), Su / S, Sc / S
    Luc = Suc / S - Lu * Lc
    return L, Lu, (1.0 + chi) * Lc, (1.0 + chi) * Luc


@njit(cache=True, nogil=True)
def _lnE(u, z, T):
    """(G, G_u, G_z) of the excess E(x; chi), u = ln x, z = ln(1 + chi) <= ln(1 + CHI_MAX):
    the table inside, the C1 near / far continuations outside (module docstring)."""
    P = T[4]
    u0, du, nu = P[0], P[1], int(P[2])
    uN = u0 + du * (nu - 1)
    chi = np.expm1(z)
    if u < u0:
        # E = 2 pi (1+chi) x^2 (1 + d), d = r (q1 + q2 ln r) + q3 r^2, r = (x/x_lo)^{1/2}: the k
        # expansion's x^{1/2} ln x term (q2 from near_c3) plus a fitted x^{1/2} and x terms
        g0, gu0, gz0, guz0 = _bicubic(u0, z, T)
        lc0 = np.log(2.0 * np.pi) + z                      # ln 2 pi (1 + chi)
        rho = np.exp(g0 - lc0 - 2.0 * u0)
        drho = rho * (gz0 - 1.0)
        sq = np.exp(0.5 * u0) * 0.8 * 64.0 / 3.0 / (2.0 * np.pi)
        q2, dq2 = sq * (2.0 + 3.0 * chi), sq * 3.0 * (1.0 + chi)
        q3 = 2.0 * (gu0 - 2.0) * rho - (rho - 1.0) - q2
        dq3 = 2.0 * (guz0 * rho + (gu0 - 2.0) * drho) - drho - dq2
        q1, dq1 = rho - 1.0 - q3, drho - dq3
        lr = 0.5 * (u - u0)
        r = np.exp(lr)
        m = 1.0 + r * (q1 + q2 * lr) + q3 * r * r
        return (lc0 + 2.0 * u + np.log(m), 2.0 + 0.5 * r * (q1 + q2 + q2 * lr + 2.0 * q3 * r) / m,
                1.0 + (r * (dq1 + dq2 * lr) + dq3 * r * r) / m)
    if u > uN:
        gN, guN, gzN, guzN = _bicubic(uN, z, T)
        L0, Lu0, Lz0, Luz0 = _far_series(uN, chi, P)
        L, Lu, Lz, Luz = _far_series(u, chi, P)
        kap = KAP_M
        R0 = np.exp(gN - L0)
        dR0 = R0 * (gzN - Lz0)
        mm = -(guN - Lu0) * R0 / kap
        dmm = -((guzN - Luz0) * R0 + (guN - Lu0) * dR0) / kap
        q2 = mm - (R0 - 1.0)
        dq2 = dmm - dR0
        q1 = 2.0 * (R0 - 1.0) - mm
        dq1 = 2.0 * dR0 - dmm
        rho = np.exp(-kap * (u - uN))
        m = 1.0 + q1 * rho + q2 * rho * rho
        return (L + np.log(m), Lu - kap * (q1 * rho + 2.0 * q2 * rho * rho) / m,
                Lz + (dq1 * rho + dq2 * rho * rho) / m)
    g, gu, gz, guz = _bicubic(u, z, T)
    return g, gu, gz


@njit(cache=True, nogil=True)
def _lnO(v, T):
    """ln O(xi) and d ln O / d ln xi, O = Phi/Phi_mt of the toughness-free m-mtilde solution,
    v = ln xi: the series 1 + sum b_n 13/(13+n) xi^{n/8} below Y_M, the CHI_MAX row above."""
    P = T[4]
    if v < P[6]:
        O = 1.0
        Ov = 0.0
        for n in range(1, 4):
            c = P[9 + n] * 13.0 / (13.0 + n) * np.exp(n * v / 8.0)
            O += c
            Ov += n / 8.0 * c
        return np.log(O), Ov / O
    lcm = P[5]
    ub = v + 6.0 * lcm
    G, Gu, Gz = _lnE(ub, np.log1p(np.exp(lcm)), T)
    if G > 1.5 * ub:                               # ln Phi = ln(E + (2/3) x^{3/2}), no overflow
        r = np.exp(1.5 * ub - G)
        lphi, dlphi = G + np.log1p(2.0 / 3.0 * r), (r + Gu) / (2.0 / 3.0 * r + 1.0)
    else:
        ex = np.exp(G - 1.5 * ub)
        lphi, dlphi = 1.5 * ub + np.log(2.0 / 3.0 + ex), (1.0 + ex * Gu) / (2.0 / 3.0 + ex)
    return lphi - np.log(8.0 / 13.0 * BETA_MT) - 0.25 * lcm - 13.0 / 8.0 * ub, dlphi - 13.0 / 8.0


@njit(cache=True, nogil=True)
def _excess(h, V, Kp, Cp, T):
    """For V > 0, Kp > 0, Cp > 0: (ln ex, d ln ex/d ln h, d ln ex/d ln V) with
    vol = K' h^{3/2} (2/3 + ex), i.e. ex = E / x^{3/2}."""
    P = T[4]
    lh, lV = np.log(h), np.log(V)
    u = lh + 2.0 * lV - 6.0 * np.log(Kp)
    lchi = np.log(2.0 * Cp) - np.log(Kp) - 0.5 * lV
    lcm = P[5]
    if lchi <= lcm:
        chi = np.exp(lchi)
        G, Gu, Gz = _lnE(u, np.log1p(chi), T)
        return G - 1.5 * u, Gu - 1.5, 2.0 * (Gu - 1.5) - 0.5 * Gz * chi / (1.0 + chi)
    ua = u + 2.0 * (lchi - lcm)                    # same place relative to the k-mtilde layer
    v, va = u - 6.0 * lchi, ua - 6.0 * lcm         # and relative to the mtilde-m layer
    G, Gu, Gz = _lnE(ua, np.log1p(np.exp(lcm)), T)
    o, ov = _lnO(v, T)
    oa, ova = _lnO(va, T)
    return G - 1.5 * ua + o - oa, Gu - 1.5 + ov - ova, Gu - 1.5 + 5.0 * ov - ova


@njit(cache=True, nogil=True)
def _mmt(h, V, Cp, T):
    """K' = 0 (m-mtilde family): (ln vol, d ln vol/d ln h, d ln vol/d ln V)."""
    v = np.log(h) + 5.0 * np.log(V) - 6.0 * np.log(2.0 * Cp)
    o, ov = _lnO(v, T)
    lvol = np.log(V) / 3.0 + 5.0 / 3.0 * np.log(h) + np.log(8.0 / 13.0 * BETA_MT) - v / 24.0 + o
    return lvol, 5.0 / 3.0 - 1.0 / 24.0 + ov, 1.0 / 3.0 - 5.0 / 24.0 + 5.0 * ov


@njit(cache=True, nogil=True)
def tip_volume_leak(h, V, Kp, Cp, T):
    """(vol, dvol/dh, dvol/dV), vol = int_0^h w(s) ds of the k-m-mtilde asymptote (units
    E' = mu' = 1; Kp = K', Cp = C' = 2 C_L; T = tables()).  dvol/dh = w(h) exactly.

    Cp <= 0: solver.tip.tip_volume.  V = 0: LEFM, vol = (2/3) K' h^{3/2}, dvol/dV = +inf when
    Cp > 0 (the leak-off excess grows like 4 pi C' h^2 V^{1/2} / K'^3).  K' = 0: m-mtilde family
    (vol -> 0, dvol/dV -> inf as V -> 0).  Negative V, Kp are treated as 0.
    """
    if not h > 0.0:
        return 0.0, 0.0, 0.0
    V, Kp = max(V, 0.0), max(Kp, 0.0)
    if not Cp > 0.0:
        return _tip.tip_volume(h, V, Kp)
    if V == 0.0:
        return 2.0 / 3.0 * Kp * h ** 1.5, Kp * np.sqrt(h), np.inf
    if Kp == 0.0:
        lv, lh_, lV_ = _mmt(h, V, Cp, T)
        vol = np.exp(lv)
        return vol, vol / h * lh_, vol / V * lV_
    g, gh, gV = _excess(h, V, Kp, Cp, T)
    xv = np.exp(np.log(Kp) + 1.5 * np.log(h) + g)          # vol - (2/3) K' h^{3/2}, in logs
    return 2.0 / 3.0 * Kp * h ** 1.5 + xv, Kp * np.sqrt(h) + xv / h * (1.5 + gh), xv * gV / V


@njit(cache=True, nogil=True)
def tip_opening_leak(s, V, Kp, Cp, T):
    """Opening w(s) of the k-m-mtilde asymptote (= dvol/dh of tip_volume_leak at h = s)."""
    return tip_volume_leak(s, V, Kp, Cp, T)[1]


@njit(cache=True, nogil=True)
def _ln_excess_vol(h, lV, Kp, Cp, T):
    """ln(vol - (2/3) K' h^{3/2}) and its d/d ln V, for the inversion."""
    V = np.exp(lV)
    if Kp == 0.0:
        lv, lh_, lV_ = _mmt(h, V, Cp, T)
        return lv, lV_
    g, gh, gV = _excess(h, V, Kp, Cp, T)
    return np.log(Kp) + 1.5 * np.log(h) + g, gV


@njit(cache=True, nogil=True)
def front_speed_leak(h, wbar, Kp, Cp, T):
    """Tip speed V >= 0 with tip_volume_leak(h, V, K', C')[0] = wbar h, and (dV/dh, dV/dwbar).

    Cp <= 0: solver.flow.front_speed (defined in solver.tip).  V = 0 (and zero derivatives)
    when wbar <= (2/3) K' h^{1/2} (K_I <= K_Ic).  Otherwise safeguarded Newton on ln V for
    ln(vol - vol_LEFM), whose slope lies between 1/8 (mtilde) and 1 (k-m), then the
    implicit-function derivatives of vol(h, V) - wbar h = 0 as in solver.flow.front_speed.
    """
    if not Cp > 0.0:
        return _tip.front_speed(h, wbar, Kp)
    if not (h > 0.0 and wbar > 0.0):
        return 0.0, 0.0, 0.0
    Kp = max(Kp, 0.0)
    exc = wbar * h - 2.0 / 3.0 * Kp * h ** 1.5
    if not exc > 0.0:
        return 0.0, 0.0, 0.0
    target = np.log(exc)
    lV = 3.0 * np.log(wbar / (0.6 * BETA_M * h ** (2.0 / 3.0)))    # viscous vertex: an upper bound
    lo, hi = -np.inf, np.inf
    for _ in range(300):
        f, df = _ln_excess_vol(h, lV, Kp, Cp, T)
        g = f - target
        if g > 0.0:
            hi = lV
        else:
            lo = lV
        new = lV - g / max(df, 1e-3)
        if not (lo < new < hi):
            if lo > -np.inf and hi < np.inf:
                new = 0.5 * (lo + hi)
            else:
                new = lV + max(min(new - lV, 40.0), -40.0)
        if abs(new - lV) <= 1e-13 * max(1.0, abs(lV)):
            lV = new
            break
        lV = new
    V = np.exp(lV)
    vol, dv_dh, dv_dV = tip_volume_leak(h, V, Kp, Cp, T)
    if not dv_dV > 0.0:           # only where vol underflows (h ~ 1e-200): no derivative
        return V, 0.0, np.inf
    return V, -(dv_dh - wbar) / dv_dV, h / dv_dV


@njit(cache=True, nogil=True)
def local_exponent_leak(s, V, Kp, Cp, T):
    """d ln w / d ln s of the k-m-mtilde asymptote at distance s from the tip (central difference,
    ratio 1.01, as solver.tip.local_exponent): 1/2 (k), 5/8 (mtilde), 2/3 (m)."""
    if not Cp > 0.0:
        return _tip.local_exponent(s, V, Kp)
    if V <= 0.0 or s <= 0.0:
        return 0.5 if Kp > 0.0 else 5.0 / 8.0
    r = 1.01
    return (np.log(tip_opening_leak(s * r, V, Kp, Cp, T) / tip_opening_leak(s / r, V, Kp, Cp, T))
            / (2.0 * np.log(r)))


@njit(cache=True, nogil=True)
def viscous_fraction_leak(s, V, Kp, Cp, T):
    """theta = 6 (e - 1/2) in [0, 1] for each distance s[i], e = local_exponent_leak (as
    solver.tip.viscous_fraction; the mtilde exponent 5/8 gives theta = 3/4)."""
    out = np.empty(s.size)
    for i in range(s.size):
        out[i] = min(max(6.0 * (local_exponent_leak(s[i], V, Kp, Cp, T) - 0.5), 0.0), 1.0)
    return out
