"""The implicit coupled step of §4: opening w, half-length l (or the step dt) together.

Finite volumes on the wing 0 <= x <= l with faces x_f = l xi_f (xi_f fixed during a step):

  volume balance of cell i, backward Euler in ALE form (eq. 2.3 integrated over a moving cell)
      R_i = w_i dx_i - V_i^old + dt (q_{i+1} - q_i) - (delta_{i+1} w_{i+1/2} - delta_i w_{i-1/2}),
      delta_f = x_f^{new} - x_f^{old}  (how far face f moved in the step),
  so that sum_i R_i = V^new - V^old - dt q_in exactly: fluid volume is conserved to the
  Newton tolerance whatever the mesh does;
  lubrication flux (eq. 2.5)  q_f = -M_f w_f^3 (p_f - p_{f-1}) / (x_c,f - x_c,f-1),  w_f the mean
  of its two cells, M_f the mobility factor (1 for clean fluid, Q^s-hat of eq. 2.8 for slurry);
  elasticity p = C w / l (solver.elasticity); inlet either p = 1 (P_w, eq. 2.12) or q = Q;
  tip: the tip cell's mean opening equals the mean of the universal toughness-viscosity
  asymptote over the tip cell (solver.tip; with leak-off the toughness-viscosity-leak-off one,
  solver.tip_leakoff), with the tip speed V = (l - l_old) / dt; with V = 0 this is the LEFM
  condition K_I = K_Ic (eq. 2.9);
  leak-off: one named term, R_i += loss_i, the fluid cell i loses through its walls over the
  step (Carter's law integrated exactly over the step, solver.leakoff), so that
  sum_i R_i = V^new - V^old - dt q_in + leaked: injected = stored + leaked.

The unknown besides w is l (mode PROPAGATE_L: given dt, the bounded self-similar mesh),
dt (mode PROPAGATE_DT: given l, the paper's fixed-element scheme that advances one element per
step) or nothing (mode FROZEN: arrest, l fixed, time goes on).
"""
import numpy as np
from numba import njit

from . import tip_leakoff as _tl
from .leakoff import W_FLOOR, carter_losses_d
from .rheology import Qs_d, Qs_hat_x, Qs_many, clamp_phib
from .tip import front_speed, tip_volume  # noqa: F401 (front_speed lives in tip: re-exported)

PROPAGATE_L = 0
PROPAGATE_DT = 1
FROZEN = 2

INLET_PRESSURE = 0
INLET_RATE = 1

# Newton outcome codes
CONVERGED = 0
DIVERGED = 1

# chord iterations (newton_solve, reuse): the least contraction of the scaled residual per
# update for which an old inverse Jacobian is kept; below it the Jacobian is refreshed. A cost
# trade-off only (every iterate is judged by the true residual): a refresh costs ~20 updates.
CHORD_RATE = 0.2
# A chord solve ends at CHORD_TOL times Newton's tolerance (or at round-off below it): Newton's
# last, quadratic, update leaves a residual far below its tolerance (median 4e-15 at tol 1e-11)
# while a linear one stops just under it, and the step residuals are what the fluid volume
# balance accumulates (injected = stored to 1e-12 over a run with Newton, 5e-12 with chord
# iterations stopped at tol)
CHORD_TOL = 1e-2


@njit(cache=True, nogil=True)
def pressures(C, w, l):
    """Net pressure at cell centres, p = C w / l (eq. 3.3 on the xi mesh)."""
    return C @ w / l


@njit(cache=True, nogil=True)
def face_mobility(phL, phR, wf, A):
    """Mobility factor Qhat^s of eq. 2.8 at a face, and its derivative in the face opening.

    Harmonic mean of the two cells' Qhat^s at the face opening, so that one packed cell is
    enough to choke the face. A = a / (P_w l0 / E') (the particle radius in opening units);
    A <= 0 means clean fluid (mobility 1).
    """
    if A <= 0.0:
        return 1.0, 0.0
    pL, pR = clamp_phib(phL), clamp_phib(phR)
    return face_mobility_q(pL, Qs_d(pL)[0], pR, Qs_d(pR)[0], wf, A)


@njit(cache=True, nogil=True)
def face_mobility_q(pL, qsL, pR, qsR, wf, A):
    """face_mobility from the two cells' clamped phibar p and Q^s(p) (cell_mobility)."""
    if A <= 0.0:
        return 1.0, 0.0
    x = wf / A
    m1, dm1 = Qs_hat_x(qsL, pL, x)
    m2, dm2 = Qs_hat_x(qsR, pR, x)
    s = m1 + m2
    M = 2.0 * m1 * m2 / s
    dM = 2.0 * (m2 * m2 * dm1 + m1 * m1 * dm2) / (s * s)
    return M, dM / A


@njit(cache=True, nogil=True)
def cell_mobility(phib, A):
    """Each cell's clamped phibar and Q^s(phibar), rows (p, qs), for face_mobility_q: phibar is
    frozen over a fluid step (eq. 4.1), so Newton looks Q^s up once per solve, not per face and
    iterate (two table lookups per face were 60 % of a residual). Clean fluid (A <= 0): unused."""
    mob = np.zeros((2, phib.size))
    if A > 0.0:
        for i in range(phib.size):
            mob[0, i] = clamp_phib(phib[i])
        Qs_many(mob[0], mob[1])             # batched: SIMD lanes (the same values)
    return mob


@njit(cache=True, nogil=True)
def residual_jacobian(w, l, dt, mode, C, xi_f, x_old, V_old, l_old, K, inlet, inlet_value,
                      tip_scale, row0, mob, A, loss, dloss, Cp, T, packed, want_J):
    """Residual R (n + 1 or n) and its Jacobian for the unknowns (w, l) / (w, dt) / (w).

    mob: cell_mobility of the cell concentrations, frozen over the step (eq. 4.1); A: particle
    radius in opening units (<= 0: clean fluid, mobility 1). loss, dloss: each cell's leak-off over the step and
    its derivative in the last unknown (l or dt; solver.leakoff), zeros without leak-off;
    Cp, T: the leak-off coefficient C0 and solver.tip_leakoff's tables for the tip asymptote
    (Cp = 0: the toughness-viscosity asymptote of solver.tip, T unused); packed: the floor
    rule's particle volumes (solver.leakoff), used only with leak-off.
    Returns (R, J, dried): dried[i] > 0 is the part of cell i's Carter loss it could not
    lose because it sits at its floor (its row is then V_i = V_floor).
    tip_scale: maps the tip cell's mean opening onto the pure square-root asymptote's mean
    (elasticity.tip_scale), so that the front is still exactly where K_I = K_Ic for the
    Griffith-weighted tip element.
    want_J = False skips the Jacobian's dense (elasticity) part, O(n^2), where only R is wanted
    (the chord iterations of newton_solve); J is then incomplete and must not be used.
    """
    n = w.size
    p = C @ w / l
    R = np.zeros(n + 1)
    J = np.zeros((n + 1, n + 1))
    # cell volumes and the time derivative
    for i in range(n):
        dxi = xi_f[i + 1] - xi_f[i]
        R[i] = w[i] * l * dxi - V_old[i] + loss[i]
        J[i, i] += l * dxi
        J[i, n] += w[i] * dxi if mode == PROPAGATE_L else 0.0
        if mode != FROZEN:
            J[i, n] += dloss[i]
    # inlet: a given rate enters cell 0; a given pressure is imposed below instead
    if inlet == INLET_RATE:
        R[0] -= dt * inlet_value
        if mode == PROPAGATE_DT:
            J[0, n] -= inlet_value
    # interior faces f = 1..n-1 between cells f-1 and f
    for f in range(1, n):
        wf = 0.5 * (w[f - 1] + w[f])
        dxc = 0.5 * (xi_f[f + 1] - xi_f[f - 1])
        G = p[f] - p[f - 1]
        mf, dmf = face_mobility_q(mob[0, f - 1], mob[1, f - 1], mob[0, f], mob[1, f], wf, A)
        q = -mf * wf ** 3 * G / (l * dxc)
        # flux leaves cell f-1, enters cell f
        R[f - 1] += dt * q
        R[f] -= dt * q
        dq_dwf = -(mf * 3.0 * wf ** 2 + dmf * wf ** 3) * G / (l * dxc)
        for k in range(n if want_J else 0):
            dq = -mf * wf ** 3 * (C[f, k] - C[f - 1, k]) / (l * l * dxc)
            if k == f - 1 or k == f:
                dq += 0.5 * dq_dwf
            J[f - 1, k] += dt * dq
            J[f, k] -= dt * dq
        if mode == PROPAGATE_L:
            dq_dl = -2.0 * q / l
            J[f - 1, n] += dt * dq_dl
            J[f, n] -= dt * dq_dl
        elif mode == PROPAGATE_DT:
            J[f - 1, n] += q
            J[f, n] -= q
        # ALE transfer: the face moved by delta, sweeping opening wf from cell f into cell f-1
        delta = l * xi_f[f] - x_old[f]
        R[f - 1] -= delta * wf
        R[f] += delta * wf
        J[f - 1, f - 1] -= 0.5 * delta
        J[f - 1, f] -= 0.5 * delta
        J[f, f - 1] += 0.5 * delta
        J[f, f] += 0.5 * delta
        if mode == PROPAGATE_L:
            J[f - 1, n] -= xi_f[f] * wf
            J[f, n] += xi_f[f] * wf
    if inlet == INLET_PRESSURE:
        # p(0) = P_w (eq. 2.12) from the elasticity evaluated at x = 0; cell 0's volume balance
        # then defines the inflow (inlet_flux), so no one-sided pressure gradient is needed at
        # the inlet, where the point source puts a kink in p and an |x| ln|x| term in w.
        R[0] = np.dot(row0, w) / l - inlet_value
        for k in range(n + 1):
            J[0, k] = 0.0
        for k in range(n):
            J[0, k] = row0[k] / l
        if mode == PROPAGATE_L:
            J[0, n] = -np.dot(row0, w) / (l * l)
    # the floor rule (solver.leakoff): a cell that Carter's loss would take below its floor
    # V_floor holds it, R_i = min(a, V_i - V_floor), a the balance at the full Carter loss (a
    # semismooth complementarity); dried = a - (V_i - V_floor) is what it did not lose. Where
    # the cell's outflow alone would take it below the floor (a zero-lag crack closing at its
    # tip pushes the last fluid back), dried exceeds the Carter loss: the floor then adds the
    # difference, counted apart (Result.floor_source), never hidden in the balance.
    dried = np.zeros(n)
    if Cp > 0.0:
        for i in range(1 if inlet == INLET_PRESSURE else 0, n):
            dxi = xi_f[i + 1] - xi_f[i]
            floor_w = W_FLOOR * l * dxi
            vfloor = max(packed[i], floor_w)
            b = w[i] * l * dxi - vfloor
            if b < R[i]:
                dried[i] = R[i] - b
                R[i] = b
                for k in range(n + 1):
                    J[i, k] = 0.0
                J[i, i] = l * dxi
                if mode == PROPAGATE_L:
                    J[i, n] = w[i] * dxi - (W_FLOOR * dxi if floor_w >= packed[i] else 0.0)
    # tip condition: the front moves at the speed the universal asymptote assigns to the
    # tip cell's mean opening, and not at all below the LEFM threshold (arrest)
    if mode == FROZEN:
        return R[:n], J[:n, :n], dried
    dxi_t = xi_f[n] - xi_f[n - 1]
    if mode == PROPAGATE_DT:
        # the advance l - l_old is given, so the speed (l - l_old)/dt > 0 is known and the tip
        # cell's volume must be the asymptote's at that speed. Written as a volume balance this
        # stays smooth when a Newton iterate dips below the LEFM opening, where front_speed is
        # clamped to 0 and the speed form of the condition loses its Jacobian row.
        h = l * dxi_t
        vol, _dvol_dh, dvol_dV = _tl.tip_volume_leak(h, (l - l_old) / dt, K, Cp, T)
        R[n] = vol - h * tip_scale * w[n - 1]
        J[n, n - 1] = -h * tip_scale
        J[n, n] = -dvol_dV * (l - l_old) / (dt * dt)
        return R, J, dried
    V, dV_dh, dV_dw = _tl.front_speed_leak(l * dxi_t, tip_scale * w[n - 1], K, Cp, T)
    R[n] = (l - l_old) - dt * V
    J[n, n - 1] = -dt * dV_dw * tip_scale
    J[n, n] = 1.0 - dt * dV_dh * dxi_t
    return R, J, dried


@njit(cache=True, nogil=True)
def _scaled_norm(R, n, l, xi_f, wscale, inlet, mode):
    """Max norm: volume residuals relative to the cell volume scale, pressure relative to P_w,
    front residual relative to l (PROPAGATE_DT: tip volume relative to the tip cell's volume
    scale). Any non-finite entry makes the norm infinite."""
    s = abs(R[0]) if inlet == INLET_PRESSURE else 0.0
    for i in range(1 if inlet == INLET_PRESSURE else 0, n):
        s = max(s, abs(R[i]) / (l * (xi_f[i + 1] - xi_f[i]) * wscale))
    if R.size > n:
        s = max(s, abs(R[n]) / (l * (xi_f[n] - xi_f[n - 1]) * wscale if mode == PROPAGATE_DT
                                else l))
    for i in range(R.size):
        if not np.isfinite(R[i]):
            return np.inf
    return s if np.isfinite(s) else np.inf


@njit(cache=True, nogil=True)
def _step_size(dX, n, w, l, dt, wscale, mode):
    """Relative size of a Newton update: openings against their scale, l or dt against itself."""
    step = 0.0
    for i in range(n):
        step = max(step, abs(dX[i]) / wscale)
    if mode == PROPAGATE_L:
        step = max(step, abs(dX[n]) / l)
    elif mode == PROPAGATE_DT:
        step = max(step, abs(dX[n]) / dt)
    return step


@njit(cache=True, nogil=True)
def step_losses(l, dt, mode, xi_f, leak, l_old, prefixes):
    """The leak-off term of every cell at the iterate (l, dt) and its derivative in the step's
    last unknown; leak = (C0, t_old, X, T0, m, T) (solver.leakoff), C0 = 0: no leak-off;
    prefixes: the step's history increments at this dt (solver.leakoff.step_prefixes, which
    solver.simulate forms with FrontHistory.prefixes), empty without leak-off."""
    C0, t_old, X, T0, m, _T = leak
    n = xi_f.size - 1
    if C0 == 0.0:
        return np.zeros(n), np.zeros(n)
    return carter_losses_d(xi_f, X, T0, m, prefixes, l_old, t_old, l, dt, C0, mode == PROPAGATE_L)


@njit(cache=True, nogil=True)
def _broyden(Jinv, s, y):
    """Broyden's ("good") rank-one update of an inverse Jacobian in place, so that
    Jinv y = s for the last update s and the residual change y it caused (Sherman-Morrison);
    skipped where the update is degenerate."""
    Jy = Jinv @ y
    sJ = s @ Jinv
    den = s @ Jy
    if not (abs(den) > 1e-300 and np.isfinite(den)):
        return
    m = s.size
    for i in range(m):
        c = (s[i] - Jy[i]) / den
        for k in range(m):
            Jinv[i, k] += c * sJ[k]


@njit(cache=True, nogil=True)
def newton_solve(w0, l0, dt0, mode, C, xi_f, x_old, V_old, l_old, K, inlet, inlet_value,
                 tip_scale, row0, phib, A, tol, max_iter, leak, packed, Jinv, reuse, prefixes):
    """Damped Newton for one implicit step. Returns (w, l, dt, iterations, code, loss, Jinv).

    prefixes: the step's history increments at dt0, the caller's (FrontHistory.prefixes in
    solver.simulate; empty without leak-off): O(front history) to form, so formed once per
    solve and read again by the particle sub-cells' losses of the same step.

    leak = (C0, t_old, X, T0, m, T): Carter leak-off, the front history (solver.leakoff) and
    the tables of the leak-off tip asymptote (solver.tip_leakoff; a dummy when C0 = 0);
    packed: each cell's particle content (its volume at phibar = 1), the floor below which
    leak-off cannot dry it (solver.leakoff); the returned loss is what each cell did leak
    (negative where the floor had to add fluid, see residual_jacobian).

    Globalisation: the update is first cut so that every opening stays positive (at most a
    90 % decrease per iteration) and the front does not retreat, then halved until the scaled
    residual decreases (backtracking on the max norm).

    reuse: chord iterations. Jinv, the inverse Jacobian of an earlier solve (any other shape
    than this system's: none yet), is applied as long as each full update contracts the
    scaled residual by CHORD_RATE or more, and corrected after each accepted update by
    Broyden's rank-one update (_broyden: two matrix-vector products instead of an inversion);
    otherwise the Jacobian is refreshed at the iterate (one inversion, returned for the next
    solve) and the damped Newton above takes one step with it. Between steps of the bounded
    mesh the Jacobian changes little (the growth per step is 0.2 %), so one inversion serves
    about ten steps on table 5's ray (9 % of the solves refresh, at 48 + 16 and 96 + 32);
    every iterate is judged by the true residual, and the solve ends at CHORD_TOL times the
    tolerance, where a quadratic Newton update would have left it, or, where it stalls above
    the tolerance, after one direct Newton update (Newton's own round-off test): the converged
    step is Newton's to ~1e-11 relative (measured 3e-11 over table 5's 3900 steps;
    tests/test_flow.py), and the fluid volume balance Newton's (2e-13 there). Where the front
    creeps at the LEFM threshold with leak-off (arrest and propagation flipping step by step)
    the run amplifies any difference, round-off included, and the two agree only as well as
    the run's own sensitivity allows.
    reuse = False: a fresh Jacobian at every iteration, solved directly (np.linalg.solve; the
    fixed mesh, a new mesh at every advance).
    """
    n = w0.size
    m = n if mode == FROZEN else n + 1
    w = w0.copy()
    l = l0
    dt = dt0
    chord = reuse and Jinv.shape[0] == m         # iterate with the given inverse
    mob = cell_mobility(phib, A)
    loss, dloss = step_losses(l, dt, mode, xi_f, leak, l_old, prefixes)
    R, J, dried = residual_jacobian(w, l, dt, mode, C, xi_f, x_old, V_old, l_old, K, inlet,
                                    inlet_value, tip_scale, row0, mob, A, loss, dloss, leak[0],
                                    leak[5], packed, not chord)
    have_J = not chord                           # J is the Jacobian at the iterate
    polish = False                               # a direct Newton update, the inverse kept
    wscale = max(np.max(np.abs(w)), 1e-300)
    norm = _scaled_norm(R, n, l, xi_f, wscale, inlet, mode)
    for it in range(1, max_iter + 1):
        if not chord:
            if not have_J:                       # refresh at the iterate
                loss, dloss = step_losses(l, dt, mode, xi_f, leak, l_old, prefixes)
                R, J, dried = residual_jacobian(w, l, dt, mode, C, xi_f, x_old, V_old, l_old, K,
                                                inlet, inlet_value, tip_scale, row0, mob, A,
                                                loss, dloss, leak[0], leak[5], packed, True)
                have_J = True
            if not (np.all(np.isfinite(J)) and np.all(np.isfinite(R))):
                return w, l, dt, it, DIVERGED, loss, Jinv
            try:
                if reuse and not polish:
                    Jinv = np.ascontiguousarray(np.linalg.inv(J))
                    dX = -(Jinv @ R)
                else:
                    dX = np.linalg.solve(J, -R)
            except Exception:            # a singular Jacobian: this Newton solve has failed
                return w, l, dt, it, DIVERGED, loss, Jinv
        else:
            dX = -(Jinv @ R)
        if not np.all(np.isfinite(dX)):
            if chord:
                chord, have_J = False, False
                continue
            return w, l, dt, it, DIVERGED, loss, Jinv
        if (not chord and norm < 1e3 * tol
                and _step_size(dX, n, w, l, dt, wscale, mode) < 1e-13):
            # the residual sits at its round-off floor (fine fixed meshes, where C has entries
            # ~ 1/dx; the smallest tip cells, whose fluxes are ~1e8 times their volume): a
            # full Newton step no longer moves the solution, so it is converged
            return w, l, dt, it, CONVERGED, loss - dried, Jinv
        alpha = 1.0
        for i in range(n):
            if dX[i] < 0.0 and w[i] + alpha * dX[i] < 0.1 * w[i]:
                alpha = 0.9 * w[i] / (-dX[i])
        if mode == PROPAGATE_L and l + alpha * dX[n] < 0.5 * l:
            alpha = 0.5 * l / (-dX[n])
        if mode == PROPAGATE_DT and dt + alpha * dX[n] < 0.1 * dt:
            alpha = 0.9 * dt / (-dX[n])
        accepted = False
        for _ in range(1 if chord else 12):
            w_try = w + alpha * dX[:n]
            l_try = l + alpha * dX[n] if mode == PROPAGATE_L else l
            dt_try = dt + alpha * dX[n] if mode == PROPAGATE_DT else dt
            loss_try, dloss_try = step_losses(l_try, dt_try, mode, xi_f, leak, l_old, prefixes)
            R_try, J_try, dried_try = residual_jacobian(
                w_try, l_try, dt_try, mode, C, xi_f, x_old, V_old, l_old, K, inlet, inlet_value,
                tip_scale, row0, mob, A, loss_try, dloss_try, leak[0], leak[5], packed,
                not reuse)
            norm_try = _scaled_norm(R_try, n, l_try, xi_f, wscale, inlet, mode)
            if np.isfinite(norm_try) and (
                    (norm_try < CHORD_RATE * norm or norm_try < CHORD_TOL * tol) if chord else
                    (norm_try < norm or norm_try < tol)):
                accepted = True
                break
            alpha *= 0.5
        if not accepted:
            if chord and norm < tol:     # below tol and no longer contracting: round-off
                return w, l, dt, it, CONVERGED, loss - dried, Jinv
            if chord:
                # the inverse no longer contracts: far from the solution it is refreshed; near
                # it one Newton update, solved directly, finishes as Newton would (down to the
                # residual's round-off floor, which at the smallest tip cells lies above tol)
                # and the inverse, still good, is kept
                chord, have_J, polish = False, False, norm < 1e3 * tol
                continue
            return w, l, dt, it, DIVERGED, loss, Jinv
        step = alpha * _step_size(dX, n, w, l, dt, wscale, mode)
        if reuse:                        # go on with the inverse (fresh or kept), corrected by
            if step > 1e-12:             # what this update taught it (not by round-off)
                _broyden(Jinv, alpha * dX, R_try - R)
            chord, have_J, polish = True, False, False
        w, l, dt, R, J, norm = w_try, l_try, dt_try, R_try, J_try, norm_try
        loss, dried = loss_try, dried_try
        if norm < (CHORD_TOL if chord else 1.0) * tol and step < 1e3 * tol:
            return w, l, dt, it, CONVERGED, loss - dried, Jinv
    return w, l, dt, max_iter, DIVERGED, loss, Jinv


@njit(cache=True, nogil=True)
def inlet_flux(w, l, dt, C, xi_f, x_old, V_old, phib, A, loss0):
    """Inflow per wing over a converged step: what cell 0's volume balance (its leak-off loss0
    included) leaves to the inlet."""
    p = C @ w / l
    wf = 0.5 * (w[0] + w[1])
    m1 = face_mobility(phib[0], phib[1], wf, A)[0]
    q1 = -m1 * wf ** 3 * (p[1] - p[0]) / (l * 0.5 * (xi_f[2] - xi_f[0]))
    delta = l * xi_f[1] - x_old[1]
    return (w[0] * l * (xi_f[1] - xi_f[0]) - V_old[0] + dt * q1 - delta * wf + loss0) / dt


# with leak-off, cells thinner than this share of the widest one count their opening change
# against that share (step_changes): a cell that leak-off drains shut (a static crack closing
# from its tip) loses a fixed fraction of its opening per step whatever the step, so a purely
# relative measure shrank the step geometrically while each cell fell to its floor (half the
# steps of a static-crack leak-off ray, README "Speed"), though such a cell holds < 1e-3 of the
# widest one's fluid per unit length and its absolute change stays limited to dw_max times
# that. Without leak-off no cell closes while the crack is open, and the measure is w itself.
DW_THIN = 1e-3


@njit(cache=True, nogil=True)
def step_changes(w_new, w, loss, thin_share):
    """What the step controller and the balance take from a converged step, in one pass:
    (largest |w_new - w| / max(w, thin_share max w) over the old cells (thin_share: DW_THIN
    with leak-off, 0 without), fluid leaked (the positive losses), fluid the floor rule
    supplied (the negative ones)), per wing."""
    thin = 0.0
    if thin_share > 0.0:                 # (without leak-off no pass for the widest cell)
        for i in range(w.size):
            thin = max(thin, w[i])
        thin *= thin_share
    dw = 0.0
    for i in range(w.size):
        dw = max(dw, abs(w_new[i] - w[i]) / max(w[i], thin))
    leaked = supplied = 0.0
    for i in range(loss.size):
        if loss[i] > 0.0:
            leaked += loss[i]
        else:
            supplied -= loss[i]
    return dw, leaked, supplied
