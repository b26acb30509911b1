"""Slurry rheology: Q^s(phib), Q^p(phib), the blocking function and eq. (2.8) (paper §2.2).

Source of the functions
-----------------------
Q^s and Q^p are computed here (once, at import, ~20 ms) from the Boyer, Guazzelli & Pouliquen
(2011) suspension rheology exactly as derived in /work/shared/reference/slurry-rheology.md:

    mu(J)  = mu1 + (mu2 - mu1)/(1 + I0/J) + J + (5/2) phi_m J^{1/2},   phi(J) = phi_m/(1 + J^{1/2})
    mu1 = 0.32, mu2 = 0.7, I0 = 0.005, phi_m = 0.585,

channel flow with a jammed core, parametrised by t = J^{1/2} with wall value t_w and
Lambda = G w/(2P) = mu(t_w).  With mu' = dmu/dt and the four integrals (all with positive
integrands, so no cancellation at either end)

    A(t_w) = int_0^{t_w} mu'/(1+t) dt          K(t_w) = int_0^{t_w} mu' t/(1+t) dt
    C(t_w) = int_0^{t_w} mu mu' t^2 dt         E(t_w) = int_0^{t_w} (mu1 + A(t)) mu'(t) t^2 dt

one has exactly
    phib = (mu1 + A)/Lambda,   1 - phib = K/Lambda,   Q^s = 3 C/Lambda^3,   Q^p = 3 phi_m E/Lambda^3.
A is in closed form (partial fractions); K, C, E by 12-point Gauss-Legendre, on the panels
between consecutive table nodes (cumulated) for the table build, and on 48 geometric panels
[t_w 2^-(k+1), t_w 2^-k] for the stand-alone parametric(t_w) (agreement ~1e-15).
t_w -> infinity is the dilute limit (phib ~ 2/t_w), t_w -> 0 the jammed limit (1 - phib ~ t_w^2).

Normalisation (kept from the note): q = -(w^3/(12 eta)) Q dp/dx, and Q^p carries phi, not phib:
Q^p ~ (6/5) phi_m phib (dilute), Q^p/Q^s -> phi_m (jammed).  Hence q^p = B Qhat^p q^s is the flux
of phi*w (particle *volume*); the balance in phib reads d(phi_m phib w)/dt + d(q^p)/dx = 0, i.e.
eq. (2.4) of the paper with q^p/phi_m.  Whoever writes the particle balance / inlet condition
must use the same convention.

Tabulation and interpolation
----------------------------
Variable theta in [0, pi/2] with phib = sin^2(theta) (so sqrt(phib) = sin, sqrt(1 - phib) = cos);
theta clusters nodes toward both phib -> 0 and phib -> 1.  Tabulated are the smooth,
non-vanishing-at-the-jam functions

    G_s(theta) = Q^s / (1 - phib)^{3/2},    G_p(theta) = Q^p / (1 - phib)^{3/2}

(removing the Q ~ (1 - phib)^{3/2} jammed behaviour: both are analytic in cos(theta) at the jam),
with their exact derivatives from the parametrisation, on a uniform grid of

    z = sin(theta) - cos(theta) = sqrt(phib) - sqrt(1 - phib)  in [-1, 1],

i.e. theta = pi/4 + arcsin(z/sqrt 2), analytic in z over the whole range (|z/sqrt 2| <= 0.71),
with dz/dtheta = sin + cos in [1, sqrt 2]: clustered at both ends as a uniform theta grid is,
its end cells 4/pi coarser in theta at equal cell count (so N_TABLE = 5216 = 4096 * 4/pi keeps
the end cells of the former 4096-cell theta grid), but a lookup needs two square roots and no
inverse trigonometric function (about 32 ns against 65-75 ns with the arctan2 of a theta grid;
the transport's residual is mostly these lookups).  1 + z is formed as sqrt(phib) + phib/(1 + cos),
not sqrt(phib) - cos + 1, which would lose sqrt(phib) to round-off (Q^p 23 % off at phib =
1e-32, 0 below 3e-33).  Interpolated by cubic Hermite splines (C^1, O(h^4)).  Interpolation
error vs the exact parametrisation <= 3e-9 relative where 1 - phib > 1e-6 (largest next to the
jam), except dilute Q^p: 2e-7 relative for phib < 1e-6 (G_p is not even in 1 + z, so the
cell-0 cubic's (1 + z)^2 coefficient, dQ^p/dphib at 0, carries an O(h^2) error: 1.2 phi_m to
2e-7); dQ/dphib <= 4e-7 relative.  Against every row of the reference table: <= 1e-8 relative
wherever its 13-digit phib resolves 1 - phib (the residual there is the reference's own ~5e-9
level), see tests/test_rheology.py.  The derivatives returned are the exact derivatives of the
interpolant (consistent with finite differences).

numba kernels (all @njit(cache=True, nogil=True), scalars in/out, tables frozen as constants)
-----------------------------------------------------------------------------------------------
    Qs(phib), Qp(phib)                         -> value
    Qs_d(phib), Qp_d(phib)                     -> (value, d/dphib)
    QsQp_d(phib)                               -> (Qs, dQs, Qp, dQp)        (one table lookup)
    blocking(w_over_a)                         -> (B, dB/d(w/a))            eq. (2.7), M = 3
    Qs_hat(phib, x), Qp_hat(phib, x)           -> value,  x = w/a           eq. (2.8)
    Qs_hat_d(phib, x), Qp_hat_d(phib, x)       -> (value, d/dphib, d/dx)
    mobility_s(phib, w, a)                     -> (w^3 Qhat^s, d/dphib, d/dw)  finite at w -> 0

Limits / robustness: phib is clamped to [0, 1] (NaN is treated as 0); derivatives at and beyond the ends are the
one-sided derivatives at the end (dQs/dphib(0) = -1.5 phi_m, dQp/dphib(0) = 1.2 phi_m to table
accuracy; both derivatives are 0 at phib = 1).  Qs(0) = 1, Qp(0) = 0, Qs(1) = Qp(1) = 0.
w/a is clamped below at X_MIN = 1e-12 (and w/a < 0 treated as 0+): Qhat^s -> Q^s + phib D/x^2
grows like x^-2 (+inf physically; use mobility_s, = w^3 Q^s + w a^2 phib D, which is finite);
Qhat^p -> 0 as x -> 0 for phib > 0, Qhat^p(0, x) = 0 for every x, and Qhat^p(phib=1, x) = 0.
"""
import numpy as np
from numba import njit

# --------------------------------------------------------------------------------------------
# constants
# --------------------------------------------------------------------------------------------
MU1 = 0.32
MU2 = 0.7
I0 = 0.005
PHI_M = 0.585                      # maximum (jamming) volume fraction
ALPHA = 4.1                        # exponent alpha-bar of the packed-bed permeability
D_PERM = 8.0 * (1.0 - PHI_M) ** ALPHA / (3.0 * PHI_M)   # D of eq. (2.8), ~0.12383
M_BLOCK = 3.0                      # M of eq. (2.7)
X_MIN = 1e-12                      # floor on w/a in Qhat

N_TABLE = 5216                     # Hermite cells in z = sin(theta) - cos(theta): ~4096 * 4/pi,
_HZ = 2.0 / N_TABLE                # the end cells as fine in theta as a 4096-cell theta grid's

_B25 = 2.5 * PHI_M
_DMU = MU2 - MU1


# --------------------------------------------------------------------------------------------
# the exact parametrisation (numpy, vectorised over t)
# --------------------------------------------------------------------------------------------
def _mu(t):
    t2 = t * t
    return MU1 + _DMU * t2 / (t2 + I0) + t2 + _B25 * t


def _dmu(t):
    t2 = t * t
    return 2.0 * _DMU * I0 * t / (t2 + I0) ** 2 + 2.0 * t + _B25


def _A_closed(t):
    """A(t) = int_0^t mu'(s)/(1+s) ds in closed form (partial fractions)."""
    c = I0
    rc = np.sqrt(c)
    l1 = np.log1p(t)
    at = np.arctan(t / rc) / rc
    t2c = t * t + c
    al = -1.0 / (1.0 + c) ** 2
    # int_0^t s / ((s^2+c)^2 (1+s)) ds
    j = al * (l1 - 0.5 * np.log1p(t * t / c) + at
              - (c + 1.0) * t * t / (2.0 * c * t2c)
              - 0.5 * (c + 1.0) * (t / t2c + at))
    return 2.0 * t + (_B25 - 2.0) * l1 + 2.0 * _DMU * I0 * j


_GL_X, _GL_W = np.polynomial.legendre.leggauss(12)
_N_PAN = 48                        # geometric panels [t 2^-(k+1), t 2^-k], k < _N_PAN, + [0, t 2^-_N_PAN]


def _panel_nodes(tw):
    """Quadrature nodes/weights on [0, tw] for every tw (shape (n, P*12))."""
    tw = np.asarray(tw, dtype=float)
    k = np.arange(_N_PAN + 1, dtype=float)
    hi = 2.0 ** (-k)                                  # fractions of tw
    lo = np.append(hi[1:], 0.0)
    mid = 0.5 * (hi + lo)
    half = 0.5 * (hi - lo)
    frac = (mid[:, None] + half[:, None] * _GL_X[None, :]).ravel()
    wfr = (half[:, None] * _GL_W[None, :]).ravel()
    x = tw[:, None] * frac[None, :]
    wq = tw[:, None] * wfr[None, :]
    return x, wq


def _K_int(tw):
    x, wq = _panel_nodes(tw)
    return np.sum(wq * _dmu(x) * x / (1.0 + x), axis=1)


def _CE_int(tw):
    x, wq = _panel_nodes(tw)
    dm = _dmu(x)
    x2 = x * x
    C = np.sum(wq * _mu(x) * dm * x2, axis=1)
    E = np.sum(wq * (MU1 + _A_closed(x)) * dm * x2, axis=1)
    return C, E


def parametric(tw):
    """Exact (quadrature-accurate) state at wall value t_w = J_w^{1/2} (array, 0 < t_w < inf).

    Returns a dict of arrays: phib, omp (= 1 - phib), Qs, Qp, lam (= Lambda), xi_core (= mu1/Lambda)
    and t-derivatives dphib, dQs, dQp.
    """
    t = np.atleast_1d(np.asarray(tw, dtype=float))
    K = _K_int(t)
    C, E = _CE_int(t)
    return _assemble(t, K, C, E)


def _cum_nodes(tw):
    """Nodes/weights for int_0^{tw_i} for an increasing array tw, panel by panel.

    Panel i is [tw_{i-1}, tw_i] (panel 0 = [0, tw_0]); returns x, w of shape (n, 12): the integral
    to tw_i is the cumulative sum over panels <= i.  Used when neighbouring tw differ by a factor
    <= ~4 and tw_0 is small (the table build), so each panel is resolved by 12-point Gauss.
    """
    lo = np.concatenate(([0.0], tw[:-1]))
    mid = 0.5 * (tw + lo)
    half = 0.5 * (tw - lo)
    return mid[:, None] + half[:, None] * _GL_X[None, :], half[:, None] * _GL_W[None, :]


def _state_cum(tw):
    """parametric() for an increasing array tw using cumulative panels (fast; table build)."""
    t = tw
    x, wq = _cum_nodes(t)
    dm = _dmu(x)
    x2 = x * x
    K = np.cumsum(np.sum(wq * dm * x / (1.0 + x), axis=1))
    C = np.cumsum(np.sum(wq * _mu(x) * dm * x2, axis=1))
    E = np.cumsum(np.sum(wq * (MU1 + _A_closed(x)) * dm * x2, axis=1))
    return _assemble(t, K, C, E)


def _assemble(t, K, C, E):
    lam = _mu(t)
    dlam = _dmu(t)
    A = _A_closed(t)
    phib = (MU1 + A) / lam
    omp = K / lam
    Qs = 3.0 * C / lam ** 3
    Qp = 3.0 * PHI_M * E / lam ** 3
    # dphib/dt = (mu'/Lambda) (phi_wall/phi_m - phib), phi_wall/phi_m = 1/(1+t); written two ways
    # to avoid cancellation at either end.
    g = np.where(phib < 0.5, 1.0 / (1.0 + t) - phib, omp - t / (1.0 + t))
    dphib = dlam / lam * g
    dQs = 3.0 * (lam * dlam * t * t) / lam ** 3 - 3.0 * Qs * dlam / lam
    dQp = 3.0 * PHI_M * ((MU1 + A) * dlam * t * t) / lam ** 3 - 3.0 * Qp * dlam / lam
    return dict(phib=phib, omp=omp, Qs=Qs, Qp=Qp, lam=lam, xi_core=MU1 / lam,
                dphib=dphib, dQs=dQs, dQp=dQp)


def _solve_tw(theta):
    """Increasing t_w with sin^2(theta) = phib(t_w) for decreasing theta in (0, pi/2).

    Newton in log t_w on logit(phib) (monotone in log t_w, well scaled at both ends).
    """
    target = 2.0 * (np.log(np.sin(theta)) - np.log(np.cos(theta)))     # logit(phib)
    tg = np.logspace(-9, 9, 181)
    pg = parametric(tg)
    lg = np.log(pg["phib"]) - np.log(pg["omp"])                          # decreasing in t
    tau = np.interp(-target, -lg, np.log(tg))
    for _ in range(30):
        t = np.exp(tau)
        x, wq = _cum_nodes(t)
        K = np.cumsum(np.sum(wq * _dmu(x) * x / (1.0 + x), axis=1))
        lam = _mu(t)
        phib = (MU1 + _A_closed(t)) / lam
        omp = K / lam
        g = np.where(phib < 0.5, 1.0 / (1.0 + t) - phib, omp - t / (1.0 + t))
        dphib = _dmu(t) / lam * g
        f = np.log(phib) - np.log(omp) - target
        step = f * (phib * omp) / (t * dphib)
        tau = tau - step
        if np.max(np.abs(step)) < 1e-14:
            break
    return np.exp(tau)


def _g_values(s):
    """(theta, G_s, dG_s/dtheta, G_p, dG_p/dtheta) from a parametric state dict."""
    sn = np.sqrt(s["phib"])
    cn = np.sqrt(s["omp"])
    theta = np.arctan2(sn, cn)
    dth_dt = s["dphib"] / (2.0 * sn * cn)               # dtheta/dt
    c3 = cn ** 3
    gs = s["Qs"] / c3
    gp = s["Qp"] / c3
    dgs = (s["dQs"] / dth_dt) / c3 + 3.0 * gs * sn / cn
    dgp = (s["dQp"] / dth_dt) / c3 + 3.0 * gp * sn / cn
    return theta, gs, dgs, gp, dgp


def _table_theta(z):
    """theta of the table node z: sin(theta) - cos(theta) = z, i.e. theta = pi/4 + arcsin(z/sqrt 2)
    (analytic on [-1, 1], ends exact)."""
    th = 0.25 * np.pi + np.arcsin(z / np.sqrt(2.0))
    th[0], th[-1] = 0.0, 0.5 * np.pi
    return th


def _build_tables():
    """(z, G_s, dG_s/dz, G_p, dG_p/dz) at the N_TABLE + 1 uniform nodes z_j = -1 + j _HZ."""
    n = N_TABLE
    z = -1.0 + _HZ * np.arange(n + 1)
    th = _table_theta(z)
    tw = _solve_tw(th[-2:0:-1])                          # increasing t_w <-> decreasing theta
    _, gs_i, dgs_i, gp_i, dgp_i = (v[::-1] for v in _g_values(_state_cum(tw)))
    gs = np.empty(n + 1)
    dgs = np.empty(n + 1)
    gp = np.empty(n + 1)
    dgp = np.empty(n + 1)
    gs[1:-1], dgs[1:-1], gp[1:-1], dgp[1:-1] = gs_i, dgs_i, gp_i, dgp_i
    # theta = 0: phib = 0 (t_w = inf): Qs = 1, Qp = 0; both G's have zero theta-slope (phib ~ theta^2)
    gs[0], dgs[0], gp[0], dgp[0] = 1.0, 0.0, 0.0, 0.0
    # theta = pi/2: phib = 1 (t_w = 0): G's are analytic in cos(theta); extrapolate from two
    # points very close to the jam (first-order Taylor; error ~ (1e-6)^2)
    te = np.array([1e-6, 2e-6])
    th_e, gs_e, dgs_e, gp_e, dgp_e = _g_values(parametric(te))
    d = 0.5 * np.pi - th_e[0]
    gs[-1] = gs_e[0] + d * dgs_e[0]
    gp[-1] = gp_e[0] + d * dgp_e[0]
    dgs[-1] = dgs_e[0] + d * (dgs_e[0] - dgs_e[1]) / (th_e[0] - th_e[1])
    dgp[-1] = dgp_e[0] + d * (dgp_e[0] - dgp_e[1]) / (th_e[0] - th_e[1])
    dth_dz = 1.0 / np.sqrt(2.0 - z * z)                  # the chain rule to the table variable
    return z, gs, dgs * dth_dz, gp, dgp * dth_dz


_Z, _GS, _DGS, _GP, _DGP = _build_tables()
for _a in (_Z, _GS, _DGS, _GP, _DGP):
    _a.setflags(write=False)
# d G/d phib at phib = 0 from the cell-0 cubic (G = y0 + c2 (1 + z)^2 + ..., phib ~ (1 + z)^2)
_C2S = float((3.0 * (_GS[1] - _GS[0]) / _HZ - 2.0 * _DGS[0] - _DGS[1]) / _HZ)
_C2P = float((3.0 * (_GP[1] - _GP[0]) / _HZ - 2.0 * _DGP[0] - _DGP[1]) / _HZ)

# Exposed (read-only) for tests / inspection
TABLE_Z = _Z
TABLE_GS = _GS
TABLE_GP = _GP


# --------------------------------------------------------------------------------------------
# numba kernels
# --------------------------------------------------------------------------------------------
# The three helpers below are written without branches (conditional expressions LLVM turns
# into selects) and compiled with error_model="numpy": numba's Python-style test of every
# division for a zero divisor is a branch to a raise, and that branch is what kept LLVM from
# running a loop of lookups on SIMD lanes. No division here can be by zero (1 + cos >= 1, the
# table step is a constant, 2 sin is taken only where sin > 0), so the values are the same bit
# for bit; the batched kernels (Qp_d_many, Qs_many) are 4-5x faster per value than a
# loop of scalar calls (5.2 against 24 ns on this machine), the scalar calls no slower.
@njit(cache=True, nogil=True, error_model="numpy")
def _lookup(phib):
    """Clamp phib, return (cell i, local u in [0,1], sin, cos): z = sin - cos needs no inverse
    trigonometric function (module docstring)."""
    x = phib if phib > 0.0 else 0.0      # also catches NaN -> treated as 0
    x = x if x < 1.0 else 1.0
    sn = np.sqrt(x)
    cn = np.sqrt(1.0 - x)
    r = (sn + x / (1.0 + cn)) / _HZ     # 1 + z, with 1 - cn = x / (1 + cn): no cancellation
                                        # at small phib (sn - cn + 1 loses sqrt(phib) to eps)
    i = np.int64(r)
    i = i if i < N_TABLE - 1 else N_TABLE - 1
    u = r - i
    return i, u, sn, cn


@njit(cache=True, nogil=True, error_model="numpy")
def _hermite(y, d, i, u):
    """Cubic Hermite value and z-derivative in cell i at local coordinate u."""
    y0 = y[i]
    y1 = y[i + 1]
    m0 = d[i] * _HZ
    m1 = d[i + 1] * _HZ
    u2 = u * u
    u3 = u2 * u
    v = (2.0 * u3 - 3.0 * u2 + 1.0) * y0 + (u3 - 2.0 * u2 + u) * m0 \
        + (-2.0 * u3 + 3.0 * u2) * y1 + (u3 - u2) * m1
    dv = ((6.0 * u2 - 6.0 * u) * y0 + (3.0 * u2 - 4.0 * u + 1.0) * m0
          + (-6.0 * u2 + 6.0 * u) * y1 + (3.0 * u2 - 2.0 * u) * m1) / _HZ
    return v, dv


@njit(cache=True, nogil=True, error_model="numpy")
def _q_from_g(g, dg, sn, cn, c2):
    """Q = g cos^3 and dQ/dphib, with phib = sin^2(theta), z = sin - cos and
    dz/dphib = (sin + cos) / (2 sin cos); at phib = 0 the limit c2 - 3/2 g."""
    c2n = cn * cn
    q = g * c2n * cn
    two_sn = 2.0 * sn if sn > 0.0 else 1.0
    dq = dg * c2n * (cn + sn) / two_sn - 1.5 * g * cn
    return q, (dq if sn > 0.0 else c2 - 1.5 * g)


@njit(cache=True, nogil=True, error_model="numpy")
def Qp_d_many(x, q, dq):
    """Qp_d at every x[k], into q[k] and dq[k] (the same values bit for bit, on SIMD lanes)."""
    for k in range(x.size):
        i, u, sn, cn = _lookup(x[k])
        g, dg = _hermite(_GP, _DGP, i, u)
        q[k], dq[k] = _q_from_g(g, dg, sn, cn, _C2P)


@njit(cache=True, nogil=True, error_model="numpy")
def Qs_many(x, q):
    """Q^s at every x[k], into q[k]: Qs_d(x[k])[0] bit for bit, on SIMD lanes."""
    for k in range(x.size):
        i, u, sn, cn = _lookup(x[k])
        g, dg = _hermite(_GS, _DGS, i, u)
        q[k] = _q_from_g(g, dg, sn, cn, _C2S)[0]


@njit(cache=True, nogil=True)
def Qs_d(phib):
    """(Q^s, dQ^s/dphib)."""
    i, u, sn, cn = _lookup(phib)
    g, dg = _hermite(_GS, _DGS, i, u)
    return _q_from_g(g, dg, sn, cn, _C2S)


@njit(cache=True, nogil=True)
def Qp_d(phib):
    """(Q^p, dQ^p/dphib); Q^p carries phi (not phib): Q^p ~ 1.2 phi_m phib for phib -> 0."""
    i, u, sn, cn = _lookup(phib)
    g, dg = _hermite(_GP, _DGP, i, u)
    return _q_from_g(g, dg, sn, cn, _C2P)


@njit(cache=True, nogil=True)
def QsQp_d(phib):
    """(Q^s, dQ^s/dphib, Q^p, dQ^p/dphib) with a single table lookup."""
    i, u, sn, cn = _lookup(phib)
    g, dg = _hermite(_GS, _DGS, i, u)
    qs, dqs = _q_from_g(g, dg, sn, cn, _C2S)
    g, dg = _hermite(_GP, _DGP, i, u)
    qp, dqp = _q_from_g(g, dg, sn, cn, _C2P)
    return qs, dqs, qp, dqp


@njit(cache=True, nogil=True)
def Qs(phib):
    return Qs_d(phib)[0]


@njit(cache=True, nogil=True)
def Qp(phib):
    return Qp_d(phib)[0]


@njit(cache=True, nogil=True)
def blocking(w_over_a):
    """Eq. (2.7) with M = 3, s = w/(2a): (B, dB/d(w/a)).  C^1: B = 0 for w/a <= 6, 1 for >= 8."""
    s = 0.5 * w_over_a
    if not (s > M_BLOCK):      # NaN -> blocked
        return 0.0, 0.0
    if s >= M_BLOCK + 1.0:
        return 1.0, 0.0
    arg = np.pi * (M_BLOCK + 1.0 - s)
    return 0.5 * (1.0 + np.cos(arg)), 0.25 * np.pi * np.sin(arg)


@njit(cache=True, nogil=True)
def _clamp_x(x):
    if not (x > X_MIN):
        return X_MIN
    return x


@njit(cache=True, nogil=True)
def clamp_phib(phib):
    """phib limited to [0, 1] (NaN -> 0), as the slurry functions read it."""
    return min(max(phib, 0.0), 1.0) if phib == phib else 0.0


@njit(cache=True, nogil=True)
def Qs_hat_d(phib, w_over_a):
    """Eq. (2.8): Qhat^s = Q^s + phib D/x^2, x = w/a; returns (value, d/dphib, d/dx)."""
    p = clamp_phib(phib)
    qs, dqs = Qs_d(p)
    v, dv_dx = Qs_hat_x(qs, p, w_over_a)
    x = _clamp_x(w_over_a)
    return v, dqs + D_PERM * (1.0 / (x * x)), dv_dx


@njit(cache=True, nogil=True)
def Qs_hat_x(qs, p, w_over_a):
    """Eq. (2.8) from a known qs = Q^s(p), p = clamp_phib(phib): (Qhat^s, d/dx), x = w/a. A
    slurry whose phib is frozen over a step (eq. 4.1) looks Q^s up once, not per iterate."""
    x = _clamp_x(w_over_a)
    ix2 = 1.0 / (x * x)
    return qs + p * D_PERM * ix2, -2.0 * p * D_PERM * ix2 / x


@njit(cache=True, nogil=True)
def Qs_hat(phib, w_over_a):
    return Qs_hat_d(phib, w_over_a)[0]


@njit(cache=True, nogil=True)
def Qp_hat_d(phib, w_over_a):
    """Eq. (2.8): Qhat^p = x^2 Q^p / (x^2 Q^s + phib D), x = w/a; returns (value, d/dphib, d/dx).

    Qhat^p = 0 at phib = 0 (any x) and at phib = 1; -> Q^p/Q^s for x -> inf; -> 0 for x -> 0.
    """
    x = _clamp_x(w_over_a)
    p = clamp_phib(phib)
    qs, dqs, qp, dqp = QsQp_d(p)
    # written as Q^p / (Q^s + r), r = phib D / x^2: finite for x -> inf and for x -> X_MIN
    ix2 = 1.0 / (x * x)
    r = p * D_PERM * ix2
    den = qs + r
    if not (den > 0.0):        # only phib = 1 with x = inf
        return 0.0, 0.0, 0.0
    v = qp / den
    dv_dp = (dqp - v * (dqs + D_PERM * ix2)) / den
    dv_dx = 2.0 * v * (r / x) / den
    return v, dv_dp, dv_dx


@njit(cache=True, nogil=True)
def Qp_hat(phib, w_over_a):
    return Qp_hat_d(phib, w_over_a)[0]


@njit(cache=True, nogil=True)
def mobility_s(phib, w, a):
    """w^3 Qhat^s(phib, w/a) = w^3 Q^s + w a^2 phib D, finite as w -> 0: (value, d/dphib, d/dw).

    (The slurry flux of eq. 2.5 is q^s = -mobility_s/(12 mu) dp/dx; for w <= 0 the value is 0.)
    """
    p = clamp_phib(phib)
    a2d = a * a * D_PERM
    if not (w > 0.0):                       # closed channel: no flux; right derivative in w
        return 0.0, 0.0, a2d * p
    qs, dqs = Qs_d(p)
    w2 = w * w
    return w2 * w * qs + w * a2d * p, w2 * w * dqs + w * a2d, 3.0 * w2 * qs + a2d * p
