"""Displacement-discontinuity boundary elements for the symmetric straight crack (eqs. 2.2 / 3.3).

In the solver's units (E' = 1) the net pressure on a crack [-l, l] opened by w(s) is

    p(x) = 1/(4 pi) PV int_{-l}^{l} w'(s) / (x - s) ds.

The crack is symmetric, so only the wing 0 <= x <= l is discretised into cells, each carrying its
mirror image on -x. Within cell j the opening has the Griffith shape

    w(x) = g_j sqrt(l^2 - x^2),      g_j = wbar_j / mean_j(sqrt(l^2 - x^2)),

so the unknown of every cell is its mean opening wbar_j (what the finite volumes conserve) and
every element, the tip cell included, carries the square-root tip asymptote of eq. 2.10:
w ~ g_N sqrt(2 l) (l - x)^{1/2}. A uniformly pressurised crack (eqs. 6.1-6.2) is represented
exactly; a general opening is approximated by a piecewise Griffith-weighted profile, whose
error is measured in tests/test_elasticity.py. All coefficients are closed form.

Working on xi = x / l, the matrix is computed once per mesh and p = C w / l.
"""
import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def _chebyshev_antiderivative(s, x):
    """G(s) with dG/ds = 1 / ((s - x) sqrt(1 - s^2)), |x| < 1, |s| <= 1."""
    rx = np.sqrt(1.0 - x * x)
    rs = np.sqrt(max(1.0 - s * s, 0.0))
    return -np.log(abs((1.0 - x * s + rx * rs) / (s - x))) / rx


@njit(cache=True, nogil=True)
def _griffith_element(x, a, b):
    """Pressure at x from w(s) = sqrt(1 - s^2) on [a, b] (0 elsewhere), crack half-length 1."""
    fa = np.sqrt(max(1.0 - a * a, 0.0))
    fb = np.sqrt(max(1.0 - b * b, 0.0))
    jumps = fa / (x - a) - fb / (x - b)
    # PV int f'(s)/(x-s) ds with f' = -s/sqrt(1-s^2):  = int ds/sqrt(1-s^2) - x PV int ds/((x-s) sqrt(1-s^2))
    smooth = (np.arcsin(b) - np.arcsin(a)) + x * (_chebyshev_antiderivative(b, x) - _chebyshev_antiderivative(a, x))
    return (jumps + smooth) / (4.0 * np.pi)


@njit(cache=True, nogil=True)
def griffith_cell_means(xi_faces):
    """mean of sqrt(1 - xi^2) over each cell."""
    n = xi_faces.size - 1
    m = np.empty(n)
    for j in range(n):
        a = xi_faces[j]
        b = xi_faces[j + 1]
        Fa = 0.5 * (a * np.sqrt(max(1.0 - a * a, 0.0)) + np.arcsin(a))
        Fb = 0.5 * (b * np.sqrt(max(1.0 - b * b, 0.0)) + np.arcsin(b))
        m[j] = (Fb - Fa) / (b - a)
    return m


@njit(cache=True, nogil=True)
def influence_matrix(xi_faces):
    """C with p_i = (1/l) sum_j C_ij wbar_j at cell centres, for faces on xi in [0, 1].

    Column j is cell j plus its mirror image on -x, per unit mean opening.
    """
    n = xi_faces.size - 1
    m = griffith_cell_means(xi_faces)
    C = np.zeros((n, n))
    for i in range(n):
        x = 0.5 * (xi_faces[i] + xi_faces[i + 1])
        for j in range(n):
            a = xi_faces[j]
            b = xi_faces[j + 1]
            C[i, j] = (_griffith_element(x, a, b) + _griffith_element(x, -b, -a)) / m[j]
    return C


@njit(cache=True, nogil=True)
def blend_columns(C_k, C_m, theta):
    """C_k + (C_m - C_k) theta_j column by column: each cell's influence between its toughness
    (square-root) and viscous (2/3-power) shape by its viscous fraction theta_j."""
    C = np.empty_like(C_k)
    for i in range(C_k.shape[0]):
        for j in range(C_k.shape[1]):
            C[i, j] = C_k[i, j] + (C_m[i, j] - C_k[i, j]) * theta[j]
    return C


def stress_intensity(w_tip, xi_faces, l, m_tip=None):
    """K = K_I * 4 sqrt(2/pi) / (P_w l0^{1/2}) from the tip cell's mean opening (eq. 2.10).

    w = g sqrt(l^2 - x^2) ~ g sqrt(2 l) (l - x)^{1/2}, g = wbar / (l * mean(sqrt(1 - xi^2))).
    m_tip: that mean over the tip cell when the caller has it (griffith_cell_means(xi_faces)[-1]).
    """
    m = griffith_cell_means(xi_faces)[-1] if m_tip is None else m_tip
    return w_tip / (l * m) * np.sqrt(2.0 * l)


def opening_profile(x, xi_faces, w, l):
    """The opening w(x) represented by cell means `w` on a crack of half-length l."""
    xi = np.abs(np.asarray(x, dtype=float)) / l
    m = griffith_cell_means(xi_faces)
    idx = np.clip(np.searchsorted(xi_faces, xi, side="right") - 1, 0, w.size - 1)
    return w[idx] / m[idx] * np.sqrt(np.clip(1.0 - xi * xi, 0.0, None))


@njit(cache=True, nogil=True)
def _gauss_legendre(m):
    """Nodes and weights of m-point Gauss-Legendre on [-1, 1] (Newton on P_m)."""
    x = np.empty(m)
    wts = np.empty(m)
    for k in range(m):
        z = np.cos(np.pi * (k + 0.75) / (m + 0.5))
        for _ in range(100):
            p0, p1 = 1.0, z
            for j in range(2, m + 1):
                p0, p1 = p1, ((2 * j - 1) * z * p1 - (j - 1) * p0) / j
            dp = m * (z * p1 - p0) / (z * z - 1.0)
            dz = p1 / dp
            z -= dz
            if abs(dz) < 1e-15:
                break
        x[k] = z
        wts[k] = 2.0 / ((1.0 - z * z) * dp * dp)
    return x, wts


@njit(cache=True, nogil=True)
def _power_element(x, a, b, alpha, gx, gw):
    """Pressure at x from w(s) = (1 - s^2)^alpha on [a, b] (|a|, |b| <= 1), by quadrature.

    PV int f'(s)/(x - s) ds: when x lies in [a, b] the Cauchy part f'(x) ln((x-a)/(b-x)) is
    taken out analytically and the interval split at x; each piece is integrated by
    Gauss-Legendre on the clustered map s = lo + (hi - lo) v^2 (3 - 2 v), whose vanishing end
    derivatives tame the (1 - s)^{alpha - 1} end singularity at s = 1. Checked against the
    closed form at alpha = 1/2 to 1e-12 (tests/test_elasticity.py)."""
    fa = max(1.0 - a * a, 0.0) ** alpha
    fb = max(1.0 - b * b, 0.0) ** alpha
    jumps = fa / (x - a) - fb / (x - b)
    inside = a < x < b
    fpx = -2.0 * alpha * x * max(1.0 - x * x, 1e-300) ** (alpha - 1.0) if inside else 0.0
    total = 0.0
    # split at x (if inside) so each piece is smooth apart from endpoint behaviour
    edges = (a, x, b) if inside else (a, b, b)
    for piece in range(2):
        lo = edges[piece]
        hi = edges[piece + 1]
        if hi <= lo:
            continue
        for k in range(gx.size):
            # cubic clustering toward both ends of the piece: s = lo + (hi - lo) * c(v)
            v = 0.5 * (gx[k] + 1.0)
            c = v * v * (3.0 - 2.0 * v)
            dc = 6.0 * v * (1.0 - v)
            s = lo + (hi - lo) * c
            ds = (hi - lo) * dc * 0.5 * gw[k]
            one = max(1.0 - s * s, 1e-300)
            fps = -2.0 * alpha * s * one ** (alpha - 1.0)
            total += (fps - fpx) / (x - s) * ds
    if inside:
        total += fpx * np.log((x - a) / (b - x))
    return (jumps + total) / (4.0 * np.pi)


@njit(cache=True, nogil=True)
def power_cell_means(xi_faces, alpha, gx, gw):
    n = xi_faces.size - 1
    m = np.zeros(n)
    for j in range(n):
        a = xi_faces[j]
        b = xi_faces[j + 1]
        for k in range(gx.size):
            v = 0.5 * (gx[k] + 1.0)
            c = v * v * (3.0 - 2.0 * v)
            s = a + (b - a) * c
            m[j] += max(1.0 - s * s, 0.0) ** alpha * 6.0 * v * (1.0 - v) * 0.5 * gw[k]
    return m


@njit(cache=True, nogil=True)
def influence_matrix_power(xi_faces, alpha, order):
    """As influence_matrix, with the weight (1 - xi^2)^alpha in every cell (numerical)."""
    gx, gw = _gauss_legendre(order)
    n = xi_faces.size - 1
    m = power_cell_means(xi_faces, alpha, gx, gw)
    C = np.zeros((n, n))
    for i in range(n):
        x = 0.5 * (xi_faces[i] + xi_faces[i + 1])
        for j in range(n):
            a = xi_faces[j]
            b = xi_faces[j + 1]
            C[i, j] = (_power_element(x, a, b, alpha, gx, gw) + _power_element(x, -b, -a, alpha, gx, gw)) / m[j]
    return C
