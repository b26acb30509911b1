"""Backward Euler with MUSCL face states: the implicit transport at second order in space.

Why: on the particle sub-cells (solver.subgrid) the jammed cell's time converged slowly (order
0.3-0.7 in the sub-cell size) with the first-order Godunov flux, whose numerical diffusion
smears the dehydrating front of the particle-laden slurry that becomes the plug; the explicit
MUSCL kernel (solver.transport, Heun sub-steps) converges it, but its CFL sub-steps in the small
tip sub-cells cost 10-30 times the implicit update. This is the same MUSCL flux inside the
backward-Euler balance of solver.transport_implicit:

    H_i(phibar) = V_i phibar_i - N_old_i - F_i + F_{i+1},
    F_f = dt G_f(phibar_L, phibar_R) - s_f min(phibar_R if s_f > 0 else phibar_L, 1),

with phibar_L, phibar_R the face states of solver.transport.muscl_states (each cell's phibar
moved to the face by half its minmod slope, zero slope in the first and last cells) instead of
the two cells' means; the inlet face stays the first-order Godunov face of the injected state.

Bounds and conservation. Backward Euler is strong-stability preserving at every step size
(its SSP coefficient is infinite: Gottlieb, Shu & Tadmor 2001, SIAM Rev. 43): where forward
Euler with a spatial operator keeps the solution inside [min, max] of its neighbours for small
steps, as MUSCL-minmod does, the exact backward-Euler solution keeps it for any step. Newton's
iterates are projected onto phibar >= 0; contents are formed from the final fluxes, so they
telescope (particle mass to round-off) whatever the residual, and what a packed cell cannot
hold goes to the compaction flux (solver.transport.squeeze) as in the first-order kernel. The
Jacobian is pentadiagonal (F_f depends on the cells f - 2 ... f + 1) and, unlike the
first-order one, not an M-matrix, so it is solved by banded Gaussian elimination with partial
pivoting (band_solve). Newton itself, its stopping rules and the splitting of a piece it does
not converge (below the smallest fraction the explicit MUSCL kernel finishes it) are
solver.transport_implicit's (backward_euler and transport_implicit with muscl=True).
"""
import numpy as np
from numba import njit

from .rheology import Qp, Qp_d, Qp_d_many
from .transport import cell_balances, cell_slope, godunov_q

KL = 2          # sub-diagonals of the Jacobian; its super-diagonals too
WIDTH = 3 * KL + 1   # a row's stored columns: r - KL ... r + 2 KL (room for the pivoting fill)


@njit(cache=True, nogil=True)
def residual(ph, N_old, V, kappa, swept, kappa_in, phi_in, dt, phstar, F, D, H):
    """H(phibar) of the module docstring and the face fluxes F (n + 1) with D[f, c] = dF_f /
    d phibar_{f-2+c} (c = 0 ... 3); returns the L1 norm of H.

    In passes: every cell's minmod slope (once: each enters two faces), every face's two MUSCL
    states, their Q^p and dQ^p in one batched lookup (rheology.Qp_d_many, on SIMD lanes: the
    scalar lookups inside the face loop were three quarters of this function's time), then the
    faces' Godunov fluxes and derivatives. The same arithmetic as a single loop, bit for bit
    (tests/test_muscl_implicit.py)."""
    n = ph.size
    qstar = Qp(phstar)
    qi, dqi = Qp_d(phi_in)
    q0, dq0 = Qp_d(ph[0])
    g, a, b = godunov_q(kappa_in, phi_in, ph[0], phstar, qi, dqi, q0, dq0, qstar)
    F[0] = dt * g
    D[0, 0] = D[0, 1] = D[0, 3] = 0.0
    D[0, 2] = dt * b                    # face 0's right cell is cell 0 (c = 2: f - 2 + 2)
    W = np.empty((10, n))   # each cell's slope and its derivatives in cells c - 1, c, c + 1;
    S, S0, S1, S2 = W[0], W[1], W[2], W[3]            # face f's states, their Q^p and dQ^p
    phl, phr, qL, dqL, qR, dqR = W[4], W[5], W[6], W[7], W[8], W[9]
    for c in range(n):
        S[c], S0[c], S1[c], S2[c] = cell_slope(ph, c)
    for f in range(1, n):
        phl[f] = ph[f - 1] + 0.5 * S[f - 1]
        phr[f] = ph[f] - 0.5 * S[f]
    Qp_d_many(phl[1:], qL[1:], dqL[1:])
    Qp_d_many(phr[1:], qR[1:], dqR[1:])
    for f in range(1, n):
        l0, l1, l2 = S0[f - 1], S1[f - 1], S2[f - 1]   # cell f-1's slope, in cells f-2 ... f
        r0, r1, r2 = S0[f], S1[f], S2[f]               # cell f's, in cells f-1 ... f+1
        g, a, b = godunov_q(kappa[f], phl[f], phr[f], phstar, qL[f], dqL[f], qR[f], dqR[f],
                            qstar)
        s = swept[f]
        # ALE upwind on the face state, at most packed slurry (solver.transport_implicit)
        if s > 0.0:
            F[f] = dt * g - s * min(phr[f], 1.0)
            a_l, a_r = dt * a, dt * b - (s if phr[f] < 1.0 else 0.0)
        else:
            F[f] = dt * g - s * min(phl[f], 1.0)
            a_l, a_r = dt * a - (s if phl[f] < 1.0 else 0.0), dt * b
        # chain rule: phl = ph[f-1] + sl/2 over cells f-2, f-1, f; phr = ph[f] - sr/2 over
        # f-1, f, f+1
        D[f, 0] = a_l * 0.5 * l0
        D[f, 1] = a_l * (1.0 + 0.5 * l1) - a_r * 0.5 * r0
        D[f, 2] = a_l * 0.5 * l2 + a_r * (1.0 - 0.5 * r1)
        D[f, 3] = -a_r * 0.5 * r2
    for c in range(4):
        D[n, c] = 0.0                   # the tip face is shut
    F[n] = 0.0
    return cell_balances(ph, N_old, V, F, H)


@njit(cache=True, nogil=True)
def jacobian(V, D, A):
    """dH/dphibar in row band storage: A[r, c - r + KL] for the columns c = r - KL ... r + KL
    (the remaining KL columns of each row are the fill of band_solve's pivoting). Row i:
    V_i on the diagonal, - dF_i + dF_{i+1}; a pinched cell (V = 0) is decoupled (its row the
    identity, its column zero elsewhere: its update is 0)."""
    n = V.size
    for r in range(n):
        for c in range(WIDTH):
            A[r, c] = 0.0
    for i in range(n):
        if V[i] == 0.0:
            A[i, KL] = 1.0
            continue
        A[i, KL] += V[i]
        for c in range(4):            # F_i over cells i - 2 ... i + 1; F_{i+1} over i - 1 ... i + 2
            j = i - 2 + c
            if 0 <= j < n and V[j] > 0.0:
                A[i, j - i + KL] -= D[i, c]
            j = i - 1 + c
            if 0 <= j < n and V[j] > 0.0:
                A[i, j - i + KL] += D[i + 1, c]


@njit(cache=True, nogil=True, error_model="numpy")
def band_solve(A, rhs, x):
    """Solve the banded system of `jacobian` (overwritten) for x by Gaussian elimination with
    partial pivoting among the KL rows below each pivot. Returns False on a zero pivot.

    Row r holds the columns r - KL ... r + 2 KL at offsets 0 ... 6 (c - r + KL). The pivot is
    among rows k ... k + KL, whose column k sits at offsets KL ... 0; a swap exchanges row k's
    columns k ... k + 2 KL with row p's (whose offsets always lie inside the row: c - p + KL <=
    3 KL - 1), and the eliminations read row k in place (no copy of it, no bounds tests in the
    inner loops: 1.3x faster than the first version, the same arithmetic bit for bit); an
    interior row runs loops of constant length, the last rows the general ones (with the
    Jacobian 28.6 -> 17.7 us at 640 rows; bit for bit, tests/test_muscl_implicit.py).
    error_model="numpy": no zero-division branch on the multipliers (a zero pivot returns
    False before any division by it)."""
    n = rhs.size
    b = rhs.copy()
    for k in range(n):
        p = k
        best = abs(A[k, KL])
        below = min(KL, n - 1 - k)                 # rows k + 1 ... k + below: column k at KL - d
        for d in range(1, below + 1):
            v = abs(A[k + d, KL - d])
            if v > best:
                best = v
                p = k + d
        if best == 0.0:
            return False
        ce = min(k + 2 * KL + 1, n) - k          # row k's columns k ... k + ce - 1
        if p != k:
            d = p - k                           # row p's column c sits d further left
            for j in range(ce):
                v = A[k, j + KL]
                A[k, j + KL] = A[p, j + KL - d]
                A[p, j + KL - d] = v
            v = b[k]
            b[k] = b[p]
            b[p] = v
        piv = A[k, KL]
        bk = b[k]
        if below == KL and ce == 2 * KL + 1:     # an interior row: loops of constant length,
            rk = A[k]                           # which LLVM unrolls (the same operations)
            for d in range(1, KL + 1):
                row = A[k + d]
                m = row[KL - d] / piv
                if m == 0.0:
                    continue
                row[KL - d] = 0.0
                for j in range(1, 2 * KL + 1):
                    row[j + KL - d] -= m * rk[j + KL]
                b[k + d] -= m * bk
            continue
        for d in range(1, below + 1):
            m = A[k + d, KL - d] / piv
            if m == 0.0:
                continue
            A[k + d, KL - d] = 0.0
            for j in range(1, ce):
                A[k + d, j + KL - d] -= m * A[k, j + KL]
            b[k + d] -= m * bk
    for k in range(n - 1, -1, -1):
        s = b[k]
        if k + 2 * KL + 1 <= n:
            rk = A[k]
            for j in range(1, 2 * KL + 1):
                s -= rk[j + KL] * x[k + j]
        else:
            for j in range(1, n - k):
                s -= A[k, j + KL] * x[k + j]
        x[k] = s / A[k, KL]
    return True
