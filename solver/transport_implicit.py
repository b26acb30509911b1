"""Implicit monotone particle transport (eq. 2.4): backward Euler over the whole implicit step.

The explicit update (solver.transport.transport_step) sub-steps every cell at the CFL limit of
the smallest tip cell, so its work grows like 1/(smallest cell). Here one backward-Euler
update spans the fluid step dt: with the unknown concentrations phibar_i at the end of the step
(slurry volumes V_i = V_new_i, contents N_i = N_old_i at its start), cell i's balance is

    H_i(phibar) = V_i phibar_i - N_old_i - F_i(phibar_{i-1}, phibar_i) + F_{i+1}(phibar_i, phibar_{i+1}) = 0,

    F_f(L, R) = dt G_f(L, R) - s_f min(R if s_f > 0 else L, 1),

with G_f the Godunov flux of f = kappa_f Q^p(phibar) (solver.transport.godunov: the paper's
rule 4.2), s_f the slurry volume face f sweeps over the step (ALE: the content of the cell
ahead of a moving face passes to the one behind, the upwind value, as in the explicit kernel),
F_0 = dt G_in(Phi, phibar_0) the inlet's Godunov face (kappa_in, eq. 2.12) and F_n = 0 (tip).

Why it is monotone, conservative and bounded (the argument the code relies on)
------------------------------------------------------------------------------
- Monotone flux: a Godunov flux is nondecreasing in its left state and nonincreasing in its
  right state, for either sign of kappa; the ALE term -s_f R (s_f > 0) or -s_f L (s_f < 0) is
  too. Both are Lipschitz (piecewise smooth: the min/max of the Riemann problem switches).
- So H is an M-function: dH_i/dphibar_j <= 0 for j != i (almost everywhere), and the column
  sums of dH/dphibar are V_i (interior faces appear with opposite signs in the two cells they
  join; the inlet face adds -dF_0/dR >= 0 to column 0; the tip face is shut): a Z-matrix with
  positive column sums, i.e. a nonsingular M-matrix with a nonnegative inverse. The same holds
  for the mean-value matrix  int_0^1 H'(u + t(v - u)) dt  between any two states, since each
  entry is an average of entries of one sign. Hence H(v) - H(u) >= 0 implies v >= u
  (comparison), the solution exists and is unique, and Newton's linear systems are
  tridiagonal M-matrices (Gaussian elimination without pivoting is stable on them).
- Order preserving: H(phibar; N_old) = J(phibar) - N_old, so N_old <= N_old' gives
  phibar <= phibar' (the update is monotone at any Courant number).
- phibar >= 0: H(0) = -N_old - (F_0(Phi, 0) at cell 0) <= 0 = H(phibar), since G(., 0) and the ALE
  terms vanish at 0 and F_0(Phi, 0) = dt kappa_in max Q^p on [0, Phi] >= 0.
- phibar <= 1 whenever the cell's slurry balance does not squeeze it: G(1, 1) = 0 (Q^p(1) = 0)
  and the inlet face G_in(Phi, 1) = kappa_in min Q^p on [Phi, 1] = 0, so
  H_i(1) = V_i - N_old_i + s_i - s_{i+1} >= V_i - V_old_i + s_i - s_{i+1}, which is >= 0 unless
  the slurry volume a cell keeps over the step falls below its old one (a packed cell whose
  fluid is filtered out by the pressure gradient). What such a cell cannot hold is pushed to
  the inlet-side neighbour by the conservative compaction flux (solver.transport.squeeze) after
  the solve, exactly as after each explicit sub-step.
- Conservative to round-off whatever the Newton residual: the new contents are formed from the
  fluxes of the final iterate, N_i = N_old_i + F_i - F_{i+1}, which telescope (sum of N changes
  by the inlet flux F_0 exactly), not from V_i phibar_i.

Solving it. Newton on the tridiagonal Jacobian (Thomas algorithm, O(n) per iteration), iterates
projected onto phibar >= 0 (the solution lies there), with backtracking on the L1 norm of H:
the flux is only piecewise smooth, so a full Newton step can overshoot across a min/max
switch. If Newton does not converge in max_newton iterations the step is split in two
(recursively, down to min_fraction of dt; below that the explicit kernel finishes the piece:
never a failure). Newton solves only the cells up to the first face past the particles that
nothing crosses (`window`: the blocked tip past the particles, often a third of the sub-cells,
is exactly empty and stays so; the arithmetic is the whole mesh's, bit for bit). The work is
counted as cells solved x residual evaluations, the measure bench compares with explicit
sub-steps x cells.

With muscl=True (transport "muscl", stepping "implicit") the same driver and Newton solve the
balance with MUSCL face states instead of the cells' means (solver.muscl_implicit: its bounds
argument, its pentadiagonal Jacobian and banded solver), and the explicit MUSCL kernel takes
the fallback and the cheap steps.

Where the explicit kernel would need only a few CFL sub-steps (explicit_upto, 4 in
solver.simulate) the step is left to it: there it is cheaper than a Newton solve and less
diffusive, and, being monotone under its CFL limit, the composition of steps stays monotone.

Pinched cells (V <= 1e-12 of the largest, a cell shutting): held at phibar = 0 in the solve, as
the explicit kernel does, so they receive particles but emit none (a monotone sink; the other
cells' system keeps its M-matrix form); their content, from the fluxes, is squeezed out into
the inlet-side neighbour afterwards. Without this a near-zero volume puts a kink of slope ratio
~1e12 at phibar = 1 into H, which Newton does not get across.
Accuracy: first order in time; with huge local Courant numbers in the small tip cells it is
diffusive where the solution changes in the cells' frame, but the tip pile is near-steady in the
front's frame (the mesh's), where backward Euler is exact for a steady state (a fixed point of
H). README "Particles and plugging" has the measured distance to the explicit scheme.
"""
import numpy as np
from numba import njit

from .rheology import Qp, Qp_d
from .muscl_implicit import WIDTH, band_solve, jacobian
from .muscl_implicit import residual as residual_muscl
from .transport import (GODUNOV, MUSCL, cell_balances, cfl_substeps, godunov_d,  # noqa: F401
                        godunov_q, last_occupied, squeeze, transport_step)

V_PINCH = 1e-12          # of the largest cell volume: a cell this small counts as pinched shut


@njit(cache=True, nogil=True)
def residual(ph, N_old, V, kappa, swept, kappa_in, phi_in, dt, phstar, F, dL, dR, H):
    """H(phibar) of the module docstring, the face fluxes F (n + 1) with their derivatives in
    the left (dL) and right (dR) states; returns the L1 norm of H."""
    n = ph.size
    qstar = Qp(phstar)
    qi, dqi = Qp_d(phi_in)
    q, dq = Qp_d(ph[0])
    g, a, b = godunov_q(kappa_in, phi_in, ph[0], phstar, qi, dqi, q, dq, qstar)
    F[0] = dt * g
    dL[0] = 0.0
    dR[0] = dt * b
    for f in range(1, n):
        qL, dqL = q, dq                  # each cell's Q^p looked up once, for both its faces
        q, dq = Qp_d(ph[f])
        g, a, b = godunov_q(kappa[f], ph[f - 1], ph[f], phstar, qL, dqL, q, dq, qstar)
        s = swept[f]
        # ALE upwind: the cell ahead of the face (right) if it moves forward, else the one
        # behind; a cell's state enters as min(phibar, 1), as Q^p(phibar) does (clamped): a
        # squeezed cell (phibar > 1 in the solve, put right by `squeeze` after it) or a pinched
        # one (V ~ 0) hands over at most packed slurry
        if s > 0.0:
            F[f] = dt * g - s * min(ph[f], 1.0)
            dL[f] = dt * a
            dR[f] = dt * b - (s if ph[f] < 1.0 else 0.0)
        else:
            F[f] = dt * g - s * min(ph[f - 1], 1.0)
            dL[f] = dt * a - (s if ph[f - 1] < 1.0 else 0.0)
            dR[f] = dt * b
    F[n] = 0.0
    dL[n] = 0.0
    dR[n] = 0.0
    return cell_balances(ph, N_old, V, F, H)


@njit(cache=True, nogil=True)
def thomas(lo, di, up, rhs, x, c):
    """Solve the tridiagonal system lo_i x_{i-1} + di_i x_i + up_i x_{i+1} = rhs_i (no
    pivoting: the Jacobian is a column-diagonally-dominant M-matrix); c is workspace."""
    n = di.size
    beta = di[0]
    x[0] = rhs[0] / beta
    for i in range(1, n):
        c[i] = up[i - 1] / beta
        beta = di[i] - lo[i] * c[i]
        x[i] = (rhs[i] - lo[i] * x[i - 1]) / beta
    for i in range(n - 2, -1, -1):
        x[i] -= c[i + 1] * x[i + 1]


@njit(cache=True, nogil=True)
def backward_euler(ph, N_old, V, kappa, swept, kappa_in, phi_in, dt, phstar, max_newton, F,
                   muscl, scale):
    """Newton solve of H(phibar) = 0 from the guess in ph (overwritten with the last iterate);
    F receives the face fluxes of that iterate. Returns (converged, residual evaluations).
    muscl: the balance with MUSCL face states (solver.muscl_implicit: pentadiagonal Jacobian,
    banded elimination with pivoting) instead of the cells' means (tridiagonal, Thomas).
    scale: the totals sum(V + N_old) of the whole mesh, which the stopping rule compares the
    residual with (the caller's: it may solve only a `window` of the mesh)."""
    n = ph.size
    dL = np.empty(n + 1)
    dR = np.empty(n + 1)
    dLt = np.empty(n + 1)
    dRt = np.empty(n + 1)
    D = np.empty((n + 1, 4) if muscl else (1, 4))     # MUSCL: dF_f / dphibar_{f-2 ... f+1}
    Dt = np.empty_like(D)
    A = np.empty((n, WIDTH) if muscl else (1, WIDTH))
    H = np.empty(n)
    lo = np.empty(n)
    di = np.empty(n)
    up = np.empty(n)
    rhs = np.empty(n)
    dx = np.empty(n)
    c = np.empty(n)
    trial = np.empty(n)
    Ft = np.empty(n + 1)
    Ht = np.empty(n)
    if muscl:
        norm = residual_muscl(ph, N_old, V, kappa, swept, kappa_in, phi_in, dt, phstar, F, D, H)
    else:
        norm = residual(ph, N_old, V, kappa, swept, kappa_in, phi_in, dt, phstar, F, dL, dR, H)
    evals = 1
    last = np.inf                        # the last Newton update (relative, phibar units)
    before = np.inf                      # the update before it, when both were full steps
    full = False                         # the last update a full Newton step
    for _ in range(max_newton):
        # converged: residual at the round-off of the totals and the next update small (the
        # first alone would leave the smallest tip cells, ~1e-8 of the crack, unconverged)
        if norm == 0.0 or (norm <= 1e-15 * scale and next_update(last, before) <= 1e-10):
            return True, evals
        for i in range(n):
            rhs[i] = -H[i]
        if muscl:
            jacobian(V, D, A)
            if not band_solve(A, rhs, dx):
                return False, evals
        else:
            for i in range(n):
                lo[i] = -dL[i]
                di[i] = V[i] - dR[i] + dL[i + 1]
                up[i] = dR[i + 1]
            for i in range(n):
                if V[i] == 0.0:          # pinched: its update is 0, decoupled from the rest
                    lo[i] = 0.0
                    up[i] = 0.0
                    di[i] = 1.0
                    if i > 0:
                        up[i - 1] = 0.0
                    if i < n - 1:
                        lo[i + 1] = 0.0
            thomas(lo, di, up, rhs, dx, c)
        step = 0.0
        for i in range(n):
            if not np.isfinite(dx[i]):   # a zero pivot: cannot happen on an M-matrix, but
                return False, evals      # never let NaN through (it would pass as converged)
            step = max(step, abs(dx[i]) / max(1.0, ph[i]))
        alpha = 1.0
        accepted = False
        nt = norm
        for _ in range(12):              # backtracking on |H|_1 (Armijo, factor 1/2)
            clipped = False
            for i in range(n):
                trial[i] = ph[i] + alpha * dx[i]
                if trial[i] < 0.0:       # projected onto phibar >= 0
                    trial[i] = 0.0
                    clipped = True
            if muscl:
                nt = residual_muscl(trial, N_old, V, kappa, swept, kappa_in, phi_in, dt, phstar,
                                    Ft, Dt, Ht)
            else:
                nt = residual(trial, N_old, V, kappa, swept, kappa_in, phi_in, dt, phstar, Ft,
                              dLt, dRt, Ht)
            evals += 1
            if nt <= (1.0 - 1e-4 * alpha) * norm or nt == 0.0:
                accepted = True
                break
            alpha *= 0.5
        if not accepted:
            if step <= 1e-13 and norm <= 1e-11 * scale:   # at round-off: no decrease is
                return True, evals                       # measurable any more
            return False, evals
        for i in range(n):
            ph[i] = trial[i]
            H[i] = Ht[i]
        for f in range(n + 1):
            F[f] = Ft[f]
        if muscl:
            for f in range(n + 1):
                for k in range(4):
                    D[f, k] = Dt[f, k]
        else:
            for f in range(n + 1):
                dL[f] = dLt[f]
                dR[f] = dRt[f]
        norm = nt
        before = last if (full and alpha == 1.0 and not clipped) else np.inf
        full = alpha == 1.0 and not clipped
        last = alpha * step
        if alpha == 1.0 and step <= 1e-12:   # a full step this small: quadratic convergence
            return True, evals
    return norm <= 1e-15 * scale and next_update(last, before) <= 1e-10, evals


@njit(cache=True, nogil=True)
def next_update(last, before):
    """An estimate of the Newton update after `last` (phibar units), from the two last updates.

    After two full steps that contract (last < before), the next update is last * (last /
    before) = last^2 / before if the contraction goes on at the same rate (linear
    convergence); Newton's quadratic convergence leaves less, last^3 / before^2, so the
    estimate holds for either as long as the rate does not worsen. Otherwise (a damped or
    clipped step, a first step, no contraction) it is `last` itself. Why: the update that only
    confirmed convergence (typically 1e-2, 1e-4, 4e-9, then 5e-16, a change at round-off) was a
    fifth of the transport's residual evaluations; the estimate after 4e-9 is 1.3e-13."""
    if before < np.inf and last < before:
        return last * (last / before)
    return last


@njit(cache=True, nogil=True)
def window(N, kappa, swept):
    """The cells the step's solve needs: 0 ... f, f the first face past the last cell holding
    particles that particles cannot cross (kappa_f = 0: blocked, B(w_f/a) = 0; swept_f >= 0: its
    ALE term takes content backwards only), or all n cells.

    Why it is exact, not an approximation: every cell past f starts empty and nothing enters it
    (face f passes nothing forward), so it stays at phibar = 0; its balance row then holds no
    entry in the columns before it (a zero state has a zero minmod slope and face f's
    derivatives in the cells behind it vanish with kappa_f), so Newton's update there is exactly
    0 and the rows before f are solved with the same arithmetic as on the whole mesh. Cell f
    itself is kept (empty) so that the last occupied cell's minmod slope sees its empty
    neighbour, as on the whole mesh. Compute only what the step needs: the tip's blocked
    sub-cells, where the front's grading puts many, cost nothing."""
    n = N.size
    for f in range(max(last_occupied(N) + 1, 1), n):      # face 0 is the inlet's (kappa_in)
        if kappa[f] == 0.0 and swept[f] >= 0.0:
            return f + 1
    return n


@njit(cache=True, nogil=True)
def transport_implicit(N, V_old, V_new, kappa, swept, kappa_in, phi_in, dt, phstar, max_newton,
                       min_fraction, cfl, dqp_max, explicit_upto=0, muscl=False, windowed=True):
    """Advance the particle contents N over one implicit fluid step of length dt by backward
    Euler (module docstring); the arguments are those of solver.transport.transport_step.
    explicit_upto: a step that the explicit kernel covers in at most this many CFL sub-steps
    is left to it (cheaper than a Newton solve there, and less diffusive; monotone too).

    A piece of the step that Newton cannot converge is split in two (the volumes vary linearly
    over the step, as in the explicit kernel); below min_fraction of dt the explicit kernel
    (CFL number cfl) finishes it.
    Returns (N, phibar at the end, transport updates (backward-Euler pieces, or the explicit
    sub-steps of a step left to the explicit kernel), max phibar, particles injected,
    work = cells x residual or flux evaluations, explicit sub-steps of the fallback: pieces
    Newton could not converge at min_fraction).
    muscl: the MUSCL face states in the balance (solver.muscl_implicit), and the explicit MUSCL
    kernel where the explicit one takes over.
    windowed: Newton solves only the cells of `window` (the same arithmetic as on the whole
    mesh, tested bit for bit); False solves every cell (the reference the test compares with).
    """
    n = N.size
    code = MUSCL if muscl else GODUNOV
    if explicit_upto > 0:
        m = cfl_substeps(V_old, V_new, kappa, swept, kappa_in, dt, cfl, dqp_max)
        if m <= explicit_upto:
            N, ph, m, phmax, injected = transport_step(N, V_old, V_new, kappa, swept, kappa_in,
                                                       phi_in, dt, cfl, phstar, dqp_max, code,
                                                       kappa)
            return N, ph, m, phmax, injected, m * n, 0
    ph = np.empty(n)
    F = np.empty(n + 1)
    V = np.empty(n)
    Va = np.empty(n)
    sw = np.empty(n + 1)
    N0 = np.empty(n)
    injected = 0.0
    work = 0
    pieces = 0
    explicit = 0
    phmax = 0.0
    theta = 0.0
    frac = 1.0
    while theta < 1.0:
        frac = min(frac, 1.0 - theta)
        tb = theta + frac if theta + frac < 1.0 - 1e-14 else 1.0
        f = tb - theta
        vmax = 0.0
        for i in range(n):
            V[i] = V_new[i] if tb == 1.0 else V_old[i] + tb * (V_new[i] - V_old[i])
            vmax = max(vmax, V[i])
        scale = 0.0
        for i in range(n):
            if V[i] <= V_PINCH * vmax:
                V[i] = 0.0
            ph[i] = N[i] / V[i] if V[i] > 0.0 else 0.0
            N0[i] = N[i]
            scale += V[i] + N0[i]
        for fc in range(n + 1):
            sw[fc] = f * swept[fc]
        m = window(N0, kappa, sw) if windowed else n
        ok, evals = backward_euler(ph[:m], N0[:m], V[:m], kappa[:m + 1], sw[:m + 1], kappa_in,
                                   phi_in, f * dt, phstar, max_newton, F[:m + 1], muscl, scale)
        for fc in range(m + 1, n + 1):
            F[fc] = 0.0                  # the faces past the window carry nothing
        work += evals * m
        if ok:
            for i in range(n):
                N[i] = max(N0[i] + F[i] - F[i + 1], 0.0)   # telescoping; max only at round-off
            injected += F[0]
        elif f > min_fraction:
            frac = 0.5 * f                                   # split this piece in two
            continue
        else:                                                # the explicit kernel finishes it
            for i in range(n):
                Va[i] = V_old[i] + theta * (V_new[i] - V_old[i])
                V[i] = V_new[i] if tb == 1.0 else V_old[i] + tb * (V_new[i] - V_old[i])
            N, _, m, pm, inj = transport_step(N, Va, V, kappa, sw, kappa_in, phi_in, f * dt, cfl,
                                              phstar, dqp_max, code, kappa)
            injected += inj
            explicit += m
            work += m * n
            phmax = max(phmax, pm)
        injected -= squeeze(N, V_old, V_new, tb)
        pieces += 1
        for i in range(n):
            Vb = V_new[i] if tb == 1.0 else V_old[i] + tb * (V_new[i] - V_old[i])
            if Vb > 0.0 and N[i] / Vb > phmax:
                phmax = N[i] / Vb
        theta = tb
        frac = min(1.0, 2.0 * frac)                          # let the pieces grow back
    for i in range(n):
        ph[i] = N[i] / V_new[i] if V_new[i] > 0.0 else 0.0
    return N, ph, pieces, phmax, injected, work, explicit
