"""Particle sub-cells: the transport (eq. 2.4) on k sub-cells of every fluid cell.

Why: a plug forms where the slurry dehydrates in the blocking ramp (B closes from w/a = 8 to 6),
which the fluid mesh crosses in one to a few cells; with the fluid frozen the jammed cell needs
about 70 cells across the ramp for 2 % (phasemap.ramp_jam). The opening and the slurry flux are
smooth there, the concentration is not, so the fluid stays on its cells (elasticity and
lubrication, §4) and only the particles are resolved finer: each fluid cell is split into k equal
sub-cells (in xi, so they move with the mesh), and the transport kernels run on those unchanged.

What the sub-cells are given, from the converged fluid step:
- openings: a conservative, limited linear reconstruction of the cell means (minmod slope between
  the neighbours' means; at the tip the slope is held so that the front edge stays >= 0), so the
  sub-cell slurry volumes sum to the cell's exactly and stay positive;
- the slurry flux q^s at every sub-face from the sub-cells' own volume balances, marched from
  each fluid face's flux (the inlet's q_in at face 0, zero at the front; sub_fluxes: a flux
  interpolated linearly instead puts a spurious relative flow into the tip cells, where q and w
  both vanish, which raised table 5's tip pile past 0.99), and from it the particle flux coefficient
  kappa = B(w_f/a) q^s / (phi_m Qhat^s(phibar_f, w_f/a)), Qhat^s the harmonic mean of the two
  sub-cells' (solver.flow.face_mobility), so that the particle flux kappa Q^p(phibar) is the
  slurry flux times the share of it that the particles carry, sub-cell by sub-cell; where a
  deposit sits inside a fluid cell the pressure gradient is steep across it and mild elsewhere,
  as the slurry flux (smooth) requires;
- the ALE volumes each sub-face sweeps, (x_new - x_old) w_f.
The fluid solve sees each cell's content and concentration, the sums over its sub-cells
(conservative: particle volumes add). A sub-cell that reaches plug_phib is the jammed cell.

Conservation and bounds are the transport kernels' (solver.transport_implicit's docstring): the
sub-cell update is the same monotone, conservative backward-Euler (or explicit Godunov) scheme on
a finer mesh with its own positive volumes, so 0 <= phibar <= 1 and the particle mass holds to
round-off; the cell sums inherit both.
"""
import numpy as np
from numba import njit

from .flow import cell_mobility, face_mobility, face_mobility_q
from .rheology import PHI_M, Qs_hat_d, Qs_hat_x, blocking
from .transport import _minmod, face_gradient


@njit(cache=True, nogil=True)
def uniform_offsets(n, k):
    """Offsets (n + 1) of k sub-cells in each of n cells: cell i holds sub-cells
    off[i] ... off[i + 1] - 1. Every kernel here takes offsets, so that cells may hold
    different numbers of sub-cells (refine_cells)."""
    return k * np.arange(n + 1)


@njit(cache=True, nogil=True)
def sub_faces(x_f, off):
    """The off[n] + 1 sub-faces of faces x_f (n + 1): cell i cut into off[i + 1] - off[i]
    equal parts."""
    n = x_f.size - 1
    out = np.empty(off[n] + 1)
    for i in range(n):
        k = off[i + 1] - off[i]
        for j in range(k):
            out[off[i] + j] = x_f[i] + (x_f[i + 1] - x_f[i]) * j / k
    out[off[n]] = x_f[n]
    return out


@njit(cache=True, nogil=True)
def slopes(w, xi_f):
    """Limited slopes dw/dxi of the cell means w on faces xi_f (any length unit: the
    reconstruction depends on ratios only): minmod of the two neighbour differences; cell 0
    takes the one to cell 1, the tip cell the one from cell n - 2, held at <= 0 and >= -2 w/h
    so that its front edge stays >= 0."""
    n = w.size
    xc = 0.5 * (xi_f[:-1] + xi_f[1:])
    s = np.zeros(n)
    for i in range(n):
        if i == 0:
            s[i] = (w[1] - w[0]) / (xc[1] - xc[0])
            h = xi_f[1] - xi_f[0]
            if s[i] > 2.0 * w[0] / h:        # the inlet edge stays >= 0
                s[i] = 2.0 * w[0] / h
        elif i == n - 1:
            s[i] = (w[i] - w[i - 1]) / (xc[i] - xc[i - 1])
            h = xi_f[i + 1] - xi_f[i]
            if s[i] < -2.0 * w[i] / h:
                s[i] = -2.0 * w[i] / h
            if s[i] > 0.0:
                s[i] = 0.0
        else:
            s[i] = _minmod((w[i] - w[i - 1]) / (xc[i] - xc[i - 1]),
                           (w[i + 1] - w[i]) / (xc[i + 1] - xc[i]))
    return s


@njit(cache=True, nogil=True)
def sub_openings(w, xi_f, off):
    """(sub-cell mean openings (off[n]), openings at the off[n] + 1 sub-faces) of the limited
    linear reconstruction; a fluid face takes the mean of its two sides' edge values, the
    front 0."""
    n = w.size
    s = slopes(w, xi_f)
    ws = np.empty(off[n])
    wf = np.zeros(off[n] + 1)
    for i in range(n):
        h = xi_f[i + 1] - xi_f[i]
        xc = 0.5 * (xi_f[i] + xi_f[i + 1])
        k = off[i + 1] - off[i]
        for j in range(k):
            a = xi_f[i] + h * j / k
            b = xi_f[i] + h * (j + 1) / k
            ws[off[i] + j] = w[i] + s[i] * (0.5 * (a + b) - xc)
            if j > 0:
                wf[off[i] + j] = w[i] + s[i] * (a - xc)
        left = w[i] - 0.5 * h * s[i]
        if i == 0:
            wf[0] = left
        else:
            wf[off[i]] = 0.5 * (wf[off[i]] + left)
        if i < n - 1:
            wf[off[i + 1]] = w[i] + 0.5 * h * s[i]   # the right side; the next cell averages
    return ws, wf


@njit(cache=True, nogil=True)
def sub_coefficients(qs, wf, phib, A):
    """kappa at every interior sub-face: B(w_f/a) q^s / (phi_m Qhat^s_f), with Qhat^s_f the
    harmonic mean of the two sub-cells' at the face opening (the particle flux is kappa Q^p).
    Each sub-cell's Q^s is looked up once for its two faces (cell_mobility: the same arithmetic
    as face_mobility per face, half its lookups)."""
    m = phib.size
    kappa = np.zeros(m + 1)
    mob = cell_mobility(phib, A)
    for f in range(1, m):
        M = face_mobility_q(mob[0, f - 1], mob[1, f - 1], mob[0, f], mob[1, f], wf[f], A)[0]
        if M > 0.0:
            kappa[f] = blocking(wf[f] / A)[0] * qs[f] / (PHI_M * M)
    return kappa


@njit(cache=True, nogil=True)
def cell_sums(a, off):
    """Sum of each cell's sub-cell values."""
    n = off.size - 1
    out = np.zeros(n)
    for i in range(n):
        for j in range(off[i], off[i + 1]):
            out[i] += a[j]
    return out


@njit(cache=True, nogil=True)
def flow_phib(phf, w, A, off):
    """The concentration each fluid cell shows the fluid solve: phibar_eff with
    Qhat^s(phibar_eff, x) = the harmonic mean of its sub-cells' Qhat^s(phibar_j, x) at the
    cell's x = w/a, i.e. the sub-cells' resistances in series (a deposit inside a cell chokes
    it as it would on a mesh of the sub-cells' size), not the mean concentration's.
    Qhat^s decreases with phibar at every x (eq. 2.8), so phibar_eff lies between the
    sub-cells' smallest and largest phibar; Newton, kept inside that bracket, finds it."""
    n = w.size
    out = np.empty(n)
    mob = cell_mobility(phf, A)         # every sub-cell's clamped phibar and Q^s, batched
    for i in range(n):
        lo = hi = phf[off[i]]
        for j in range(off[i] + 1, off[i + 1]):
            v = phf[j]
            lo = min(lo, v)
            hi = max(hi, v)
        if hi - lo <= 1e-14:
            out[i] = lo
            continue
        x = w[i] / A
        r = 0.0
        for j in range(off[i], off[i + 1]):
            r += 1.0 / Qs_hat_x(mob[1, j], mob[0, j], x)[0]
        target = (off[i + 1] - off[i]) / r
        # Newton from the bracket's lower end, kept inside the bracket (which each iterate
        # narrows: Qhat^s decreases in phibar); bisection where a Newton step would leave it
        ph = lo
        for _ in range(60):
            v, dv, _dx = Qs_hat_d(ph, x)
            if v > target:
                lo = ph
            else:
                hi = ph
            if abs(v - target) <= 1e-14 * target or hi - lo <= 1e-15:
                break
            nxt = ph - (v - target) / dv if dv < 0.0 else 0.5 * (lo + hi)
            ph = nxt if lo < nxt < hi else 0.5 * (lo + hi)
        out[i] = ph
    return out


@njit(cache=True, nogil=True)
def sub_step(w, p, l, dt, xi_f, x_old, V_old, q_in, loss, phib, A, off):
    """The sub-cells' (q^s, face openings, swept, V_old, V_new) over a converged fluid step: the
    openings reconstructed from the cell means, old and new; the slurry flux at the sub-faces
    from the sub-cells' volume balances between the fluid faces' fluxes (q_in at the inlet, 0
    at the front; sub_fluxes); phib: what the fluid's mobility saw (flow_phib); loss: each
    sub-cell's leak-off over the step (share_losses). The particle flux coefficients follow
    from q^s, the face openings and a concentration: sub_coefficients."""
    n = w.size
    q = np.zeros(n + 1)
    q[0] = q_in
    for f in range(1, n):
        wf, g = face_gradient(w, p, l, xi_f, f)
        q[f] = g * face_mobility(phib[f - 1], phib[f], wf, A)[0]
    xs_new = sub_faces(l * xi_f, off)
    xs_old = sub_faces(x_old, off)
    ws_new, wf_new = sub_openings(w, xi_f, off)
    ws_old = sub_openings(V_old / np.diff(x_old), x_old, off)[0]
    # the volume the faces sweep: at a fluid face with the fluid step's own opening (the mean
    # of the two cells'), so that the sub-cells' balances add up to the cells'
    swept = np.zeros(off[n] + 1)
    for i in range(n):
        for f in range(max(off[i], 1), off[i + 1]):
            wsw = 0.5 * (w[i - 1] + w[i]) if f == off[i] else wf_new[f]
            swept[f] = (xs_new[f] - xs_old[f]) * wsw
    Vs_old = ws_old * np.diff(xs_old)
    Vs_new = ws_new * np.diff(xs_new)
    qs = sub_fluxes(q, dt, Vs_old, Vs_new, swept, loss, off)
    return qs, wf_new, swept, Vs_old, Vs_new


@njit(cache=True, nogil=True)
def share_losses(carter, loss, off):
    """Each sub-cell's part of its cell's leak-off over the step: the cell's loss (what it did
    lose, the floor rule applied: solver.flow.newton_solve) shared in proportion to the
    sub-cells' own Carter losses `carter` (exposure times at the sub-faces, solver.leakoff), or
    equally where those vanish. The shares add up to the cell's loss exactly (up to round-off)."""
    n = loss.size
    out = np.empty(off[n])
    for i in range(n):
        c = 0.0
        for j in range(off[i], off[i + 1]):
            c += carter[j]
        k = off[i + 1] - off[i]
        for j in range(off[i], off[i + 1]):
            out[j] = loss[i] * carter[j] / c if c > 0.0 else loss[i] / k
    return out


@njit(cache=True, nogil=True)
def sub_fluxes(q, dt, V_old, V_new, swept, loss, off):
    """The slurry flux at every sub-face from the sub-cells' own volume balances.

    The fluid step satisfies, per cell i, V_new_i = V_old_i - loss_i + dt (q_i - q_i+1)
    + swept_i+1 - swept_i (solver.flow.residual_jacobian). Marching that balance across the
    sub-cells of cell i from its inlet-side face (q_i) gives the flux each sub-face must carry
    for the reconstructed sub-cell volumes to be what the step made of them, so that the flux
    relative to the moving sub-faces is the one the reconstruction implies (a flux interpolated
    on its own would not be: near the front q and w both fall to zero and their interpolants
    do not stay consistent, which puts a spurious relative flow into the tip cells). loss: each
    sub-cell's leak-off over the step (share_losses). The march ends on q_i+1 up to the fluid
    step's residual, which is spread linearly over the cell so that the fluid faces keep
    their fluxes exactly."""
    n = q.size - 1
    out = np.empty(off[n] + 1)
    for i in range(n):
        Q = dt * q[i]
        out[off[i]] = q[i]
        k = off[i + 1] - off[i]
        run = np.empty(k)
        for j in range(k):
            s = off[i] + j
            Q += V_old[s] - V_new[s] - loss[s] + swept[s + 1] - swept[s]
            run[j] = Q
        miss = run[k - 1] - dt * q[i + 1]
        for j in range(k - 1):
            out[off[i] + j + 1] = (run[j] - miss * (j + 1) / k) / dt
    out[off[n]] = q[n]
    return out


@njit(cache=True, nogil=True)
def refine_cells(N, phib, off, cut, k_new, w, xi_f):
    """Cut every cell i with cut[i] into k_new sub-cells (a multiple of its own count; cells
    already at k_new are left): (new contents, new phibar, new offsets). Each sub-cell's content is shared
    by its children in proportion to their slurry volumes in the reconstruction of the
    openings w (sub_openings, linear in each fluid cell, so the children's volumes add up to
    the parent's), which gives every child the parent's phibar; the last child takes the
    remainder, so each parent's content, and the particle mass, are kept to round-off. A
    parent without volume shares its content equally."""
    n = w.size
    new = np.empty(n + 1, dtype=off.dtype)
    new[0] = 0
    for i in range(n):
        k = off[i + 1] - off[i]
        new[i + 1] = new[i] + (k_new if cut[i] and k < k_new else k)
    ws, _ = sub_openings(w, xi_f, off)
    V = ws * np.diff(sub_faces(xi_f, off))
    ws2, _ = sub_openings(w, xi_f, new)
    V2 = ws2 * np.diff(sub_faces(xi_f, new))
    out = np.empty(new[n])
    ph = np.empty(new[n])
    for i in range(n):
        k = off[i + 1] - off[i]
        r = (new[i + 1] - new[i]) // k
        for j in range(k):
            p = off[i] + j
            c0 = new[i] + j * r
            given = 0.0
            for m in range(r - 1):
                share = N[p] * V2[c0 + m] / V[p] if V[p] > 0.0 else N[p] / r
                out[c0 + m] = share
                given += share
            out[c0 + r - 1] = max(N[p] - given, 0.0)
            for m in range(r):
                ph[c0 + m] = phib[p]
    return out, ph, new
