"""Explicit particle transport (eq. 2.4) with the Godunov form of the paper's upwind rule (4.2).

Convention, stated once: the cell variable is the normalised concentration phibar = phi/phi_m,
and the conserved particle content of a cell is N_i = phibar_i * V_i (V_i its slurry volume per
wing), so eq. 2.4 is d(phibar w)/dt + d(q^p/phi_m)/dx = 0 with q^p = B Qhat^p q^s (eq. 2.6).
Because Qhat^p q^s = -w^3 Q^p(phibar) dp/dx (eq. 2.8: the filtration term only carries fluid),
the particle flux through a face with w, dp/dx and B frozen over one implicit step is

    f(phibar) = kappa_f * Q^p(phibar),   kappa_f = B(w_f/a) (-w_f^3 dp/dx) / phi_m,

a unimodal function of phibar (Q^p peaks at 0.1608 near phibar 0.4525). The Godunov flux
(phibar_L <= phibar_R: min of f on [phibar_L, phibar_R], else max on [phibar_R, phibar_L]) is
the paper's rule: upwind where the characteristic speeds of both neighbours share a sign, the
smaller flux where they point at each other, which lets a plug grow back upstream.
Over one implicit step the slurry volumes change linearly in the sub-step fraction theta from
V_old to V_new (exactly what the backward-Euler fluid balance implies for constant fluxes), and
the sub-steps obey the CFL limit of the particle wave speed.
The inlet injects Phi times the slurry inflow (eq. 2.12), optionally times B(w(0)/a), through a
Godunov face between the injected state and the first cell.
"""
import numpy as np
from numba import njit

from .rheology import PHI_M, Qp, Qp_d, blocking


def _argmax_Qp():
    lo, hi = 0.3, 0.6
    for _ in range(100):
        a = lo + (hi - lo) / 3.0
        b = hi - (hi - lo) / 3.0
        if Qp(a) < Qp(b):
            lo = a
        else:
            hi = b
    return 0.5 * (lo + hi)


PHIB_STAR = _argmax_Qp()                                       # argmax of Q^p, ~0.4525
DQP_MAX = max(abs(Qp_d(x)[1]) for x in np.linspace(0.0, 1.0, 4001))   # max |dQ^p/dphibar|


@njit(cache=True, nogil=True)
def donor_flux(kappa, phL, phR):
    """Donor-cell flux kappa Q^p(phibar upwind): the paper's rule 4.2 read literally (not
    limited at phibar -> 1; a diagnostic, see transport_step)."""
    return kappa * Qp(min(phL if kappa >= 0.0 else phR, 1.0))


# transport_step's flux codes (solver.simulate.TRANSPORTS maps the names onto them)
GODUNOV, DONOR, PAPER, MUSCL = 0, 1, 2, 3
FLUX_CODES = {"godunov": GODUNOV, "donor": DONOR, "paper": PAPER, "muscl": MUSCL}


@njit(cache=True, nogil=True)
def paper_flux(kL, kR, phL, phR):
    """The paper's flux rule (§4 after eq. 4.2) read as printed, for one face.

    The two adjacent elements' own fluxes are F_L = kL Q^p(phibar_L) and F_R = kR Q^p(phibar_R)
    (kL, kR: B (-w_f^3 dp/dx)/phi_m with the face's gradient and each element's B, or one B for
    both). Each element's sign is that of B q^s dQ^p/dphibar (eq. 4.2), i.e. of
    k dQ^p/dphibar(phibar) (k carries B and the sign of q^s). Where the two signs are the same
    (both positive or both negative) the face flux is their mean (the central difference of the
    element fluxes); where they differ, or one is zero (a blocked element, B = 0), it is the
    smaller of the two in magnitude. Not limited at phibar -> 1, and advanced by explicit
    sub-steps its central branch is linearly unstable at every Courant number (amplification
    sqrt(1 + nu^2 sin^2 theta) per sub-step): phibar oscillates between elements, goes negative
    in places, and an oscillation peak reaching 1 is what the paper scheme calls a plug
    (tests/test_paper_scheme.py). A diagnostic of the paper's text, never a default."""
    qL, dL = Qp_d(phL)
    qR, dR = Qp_d(phR)
    FL = kL * qL
    FR = kR * qR
    sL = kL * dL
    sR = kR * dR
    if (sL > 0.0 and sR > 0.0) or (sL < 0.0 and sR < 0.0):
        return 0.5 * (FL + FR)
    return FL if abs(FL) <= abs(FR) else FR


@njit(cache=True, nogil=True)
def godunov(kappa, phL, phR, phstar):
    """Godunov flux of f = kappa Q^p(phibar) between the states phL (left) and phR (right)."""
    lo = min(phL, phR)
    hi = max(phL, phR)
    qL = Qp(phL)
    qR = Qp(phR)
    Fmin = min(qL, qR)
    Fmax = Qp(phstar) if lo <= phstar <= hi else max(qL, qR)
    if (phL <= phR) == (kappa >= 0.0):
        return kappa * Fmin
    return kappa * Fmax


@njit(cache=True, nogil=True)
def godunov_d(kappa, phL, phR, phstar):
    """(G, dG/dphL, dG/dphR): solver.transport.godunov with the one-sided derivatives of the
    piece that is active (0 on the transonic constant kappa Q^p(phstar)). Where both ends tie
    (phL = phR) the upwind end is taken, the one whose derivative has the monotone sign
    (dG/dphL >= 0, dG/dphR <= 0); the clamps only guard against table round-off."""
    qL, dqL = Qp_d(phL)
    qR, dqR = Qp_d(phR)
    return godunov_q(kappa, phL, phR, phstar, qL, dqL, qR, dqR, Qp(phstar))


@njit(cache=True, nogil=True)
def godunov_q(kappa, phL, phR, phstar, qL, dqL, qR, dqR, qstar):
    """godunov_d from the two states' (Q^p, dQ^p/dphibar) and qstar = Q^p(phstar), which the
    residual looks up once per cell instead of once per face end."""
    if (phL <= phR) != (kappa >= 0.0) and min(phL, phR) <= phstar <= max(phL, phR):
        return kappa * qstar, 0.0, 0.0               # the maximum is interior (transonic)
    # otherwise G is kappa Q^p at one end: the smaller (min branch) or larger (max branch)
    take_min = (phL <= phR) == (kappa >= 0.0)
    if qL == qR:
        left = kappa * dqL >= 0.0
    else:
        left = (qL < qR) == take_min
    if left:
        return kappa * qL, max(kappa * dqL, 0.0), 0.0
    return kappa * qR, 0.0, min(kappa * dqR, 0.0)


@njit(cache=True, nogil=True)
def cell_balances(ph, N_old, V, F, H):
    """Each cell's backward-Euler particle balance H_i = V_i phibar_i - N_old_i - F_i + F_{i+1}
    from the face fluxes F (solver.transport_implicit, solver.muscl_implicit); a pinched cell
    (V = 0) is held at phibar = 0, a sink that emits nothing (H_i = 0). Returns |H|_1."""
    norm = 0.0
    for i in range(ph.size):
        H[i] = V[i] * ph[i] - N_old[i] - F[i] + F[i + 1] if V[i] > 0.0 else 0.0
        norm += abs(H[i])
    return norm


@njit(cache=True, nogil=True)
def face_gradient(w, p, l, xi_f, f):
    """(w_f, g_f = -w_f^3 dp/dx) at interior face f, from the two cells beside it."""
    wf = 0.5 * (w[f - 1] + w[f])
    dxc = l * 0.5 * (xi_f[f + 1] - xi_f[f - 1])
    return wf, -wf ** 3 * (p[f] - p[f - 1]) / dxc


@njit(cache=True, nogil=True)
def face_coefficients(w, p, l, xi_f, x_old, A, upwind_blocking):
    """kappa_f = B (-w_f^3 dp/dx) / phi_m and the slurry volume swept by each interior face over
    the step (ALE), from the converged step's openings and pressures.

    B = B(w_f/a) at the face opening (the default: particles cross a face only where it is
    wider than 6a), or, with upwind_blocking, B of the upwind cell's opening, as the paper's
    upwind rule (4.2) can also be read: particles then enter a cell narrower than 6a and jam
    it, since they cannot leave it."""
    n = w.size
    kappa = np.zeros(n + 1)
    swept = np.zeros(n + 1)
    for f in range(1, n):
        wf, g = face_gradient(w, p, l, xi_f, f)
        wb = wf if not upwind_blocking else (w[f - 1] if g >= 0.0 else w[f])
        kappa[f] = blocking(wb / A)[0] * g / PHI_M
        swept[f] = (l * xi_f[f] - x_old[f]) * wf
    return kappa, swept


@njit(cache=True, nogil=True)
def element_coefficients(w, p, l, xi_f, A):
    """The paper flux's two element coefficients at every interior face, each element with its
    own opening in B (eq. 4.2 "evaluated per element"): kL_f = B(w_{f-1}/a) g_f / phi_m and
    kR_f = B(w_f/a) g_f / phi_m, g_f = -w_f^3 dp/dx at the face as in face_coefficients."""
    n = w.size
    kL = np.zeros(n + 1)
    kR = np.zeros(n + 1)
    for f in range(1, n):
        g = face_gradient(w, p, l, xi_f, f)[1] / PHI_M
        kL[f] = blocking(w[f - 1] / A)[0] * g
        kR[f] = blocking(w[f] / A)[0] * g
    return kL, kR


@njit(cache=True, nogil=True)
def cell_rates(V_old, V_new, kappa, swept, kappa_in, dt, dqp_max):
    """Each cell's explicit exchange over the whole step, as a fraction of its smallest volume
    (the CFL number of one sub-step spanning dt)."""
    n = V_new.size
    rate = np.empty(n)
    for i in range(n):
        vmin = min(V_old[i], V_new[i]) if V_old[i] > 0.0 else V_new[i]
        if not vmin > 0.0:
            vmin = 1e-300                # a cell pinched shut: the CFL count saturates below
        out = dt * dqp_max * (abs(kappa[i]) + abs(kappa[i + 1])) + abs(swept[i]) + abs(swept[i + 1])
        if i == 0:
            out += dt * dqp_max * abs(kappa_in)
        rate[i] = out / vmin
    return rate


@njit(cache=True, nogil=True)
def _substeps(r, cfl):
    return max(1, int(np.ceil(min(r / cfl, 1e7))))


@njit(cache=True, nogil=True)
def cfl_substeps(V_old, V_new, kappa, swept, kappa_in, dt, cfl, dqp_max):
    """The explicit sub-steps over one step at Courant number cfl: every cell may exchange at
    most cfl of its smallest volume per sub-step (at most 1e7)."""
    return _substeps(cell_rates(V_old, V_new, kappa, swept, kappa_in, dt, dqp_max).max(), cfl)


@njit(cache=True, nogil=True)
def last_occupied(N):
    """The last cell holding particles (N > 0), -1 for none."""
    for i in range(N.size - 1, -1, -1):
        if N[i] > 0.0:
            return i
    return -1


@njit(cache=True, nogil=True)
def reach_substeps(N, rate, cfl, stages):
    """(sub-steps m, cells u) of a step of a monotone explicit scheme whose fluxes vanish between
    two empty cells (Godunov, MUSCL): content moves at most one cell per stage, so over m
    sub-steps of `stages` stages each only the cells before u = j + stages m + 1 (j the last
    cell holding particles, -1 for none; the inlet feeds cell 0) can hold any; the rest stay
    exactly empty whatever their Courant number, so only cells before u set m. m and u grow
    together to their fixed point (at most the whole crack's m)."""
    n = N.size
    j = last_occupied(N)
    u = min(n, j + 2)
    peak = 0.0
    done = 0
    while True:
        for i in range(done, u):
            peak = max(peak, rate[i])
        done = u
        m = _substeps(peak, cfl)
        nu = min(n, j + stages * m + 1)
        if nu <= u:
            return m, u
        u = nu


@njit(cache=True, nogil=True)
def transport_step(N, V_old, V_new, kappa, swept, kappa_in, phi_in, dt, cfl, phstar, dqp_max,
                   flux_code, kappa_r):
    """Advance the particle contents N over one implicit step of length dt.

    kappa: face coefficients (n + 1; face 0 = inlet, face n = tip, both unused here);
    swept: slurry volume each face sweeps over the step (delta_f * w_f, ALE), moving content
    from the cell ahead of the face into the cell behind it. The inlet is a Godunov face too,
    between the injected state phi_in and cell 0, with coefficient kappa_in (chosen by the
    caller so that kappa_in Q^p(phi_in) is the injected rate): a packed first cell chokes the
    inflow instead of being filled beyond phibar = 1.
    flux_code GODUNOV (0) is the Godunov flux. DONOR (1) replaces it by the donor-cell
    (first-order upwind) flux kappa_f Q^p(phibar_upwind), the paper's rule 4.2 read literally:
    it is not limited at phibar -> 1, so a cell that receives particles but cannot emit them
    (B = 0 downstream) fills past 1 in finite time, and no compaction flux is applied. PAPER (2)
    is the paper's printed rule (paper_flux) with kappa (left element) and kappa_r (right
    element) as the two elements' coefficients, and the injected flux kappa_in Q^p(phi_in)
    entering cell 0 as a source whatever cell 0 holds (at x = 0 the two wings' first elements
    have opposite signs by symmetry, so the rule itself passes nothing there and the wellbore
    source, eq. 2.12, is all that feeds them); no compaction flux either. DONOR and PAPER are
    diagnostics of the paper's scheme (README, "Particles and plugging"), not bounded by
    construction. MUSCL (3) is the Godunov flux between the face states of muscl_states, with
    Heun sub-steps (a convex combination of two forward-Euler ones) and the compaction flux; a
    diagnostic of the first-order flux's smearing. kappa_r is read only by PAPER (pass kappa
    otherwise). MUSCL sub-steps only the cells the particles can reach within the step
    (reach_substeps: the same scheme, at the Courant number of those cells alone); the others
    keep the whole crack's count (the Godunov kernel's results, shared by the implicit update's
    cheap steps, stay as they were measured).
    Returns (N, phibar at the end, sub-steps, max phibar seen, particles injected).
    """
    n = N.size
    kmax = np.maximum(np.abs(kappa), np.abs(kappa_r))
    rate = cell_rates(V_old, V_new, kmax, swept, kappa_in, dt, dqp_max)
    if flux_code == MUSCL:
        # only the cells the particles can reach within the step (two stages a sub-step) are
        # sub-stepped: the others' fluxes are exactly 0
        m, u = reach_substeps(N, rate, cfl, 2)
    else:
        m, u = _substeps(rate.max(), cfl), n
    dth = 1.0 / m
    ph = np.zeros(n)
    flux = np.zeros(n + 1)
    stage = np.empty(n)
    phmax = 0.0
    injected = 0.0
    for k in range(m):
        theta = k * dth
        phmax = max(phmax, _fluxes(N, V_old, V_new, theta, kappa, kappa_r, swept, kappa_in,
                                   phi_in, dt, phstar, flux_code, ph, flux, u))
        if flux_code == MUSCL:
            # Heun (SSP-RK2): the mean of the state and of two forward-Euler stages, a convex
            # combination of forward-Euler steps, so as bounded as one of them (Shu & Osher)
            for i in range(u):
                stage[i] = N[i] + dth * (flux[i] - flux[i + 1])
            injected += 0.5 * dth * flux[0]
            _fluxes(stage, V_old, V_new, theta + dth, kappa, kappa_r, swept, kappa_in, phi_in,
                    dt, phstar, flux_code, ph, flux, u)
            injected += 0.5 * dth * flux[0]
            for i in range(u):
                N[i] = 0.5 * (N[i] + stage[i] + dth * (flux[i] - flux[i + 1]))
        else:
            injected += dth * flux[0]
            for i in range(u):
                N[i] += dth * (flux[i] - flux[i + 1])
        if flux_code == GODUNOV or flux_code == MUSCL:
            injected -= squeeze(N, V_old, V_new, theta + dth, u)
    for i in range(n):
        ph[i] = N[i] / V_new[i] if V_new[i] > 0.0 else 0.0
        if ph[i] > phmax:
            phmax = ph[i]
    return N, ph, m, phmax, injected


@njit(cache=True, nogil=True)
def _fluxes(N, V_old, V_new, theta, kappa, kappa_r, swept, kappa_in, phi_in, dt, phstar,
            flux_code, ph, flux, n):
    """The face fluxes (times dt; flux[0] the injected one) of contents N at the fraction theta
    of the step, into `flux`; phibar into `ph`; over the first n cells (the faces beyond carry
    0: reach_substeps). Returns the largest phibar."""
    phmax = 0.0
    for i in range(n):
        V = V_old[i] + theta * (V_new[i] - V_old[i])
        ph[i] = N[i] / V if V > 0.0 else 0.0
        if ph[i] > phmax:
            phmax = ph[i]
    if flux_code == DONOR or flux_code == PAPER:
        flux[0] = dt * donor_flux(kappa_in, phi_in, ph[0])
    else:
        flux[0] = dt * godunov(kappa_in, phi_in, ph[0], phstar)
    for f in range(1, n):
        phl, phr = ph[f - 1], ph[f]
        if flux_code == MUSCL:
            phl, phr = muscl_states(ph, f)     # ph beyond n: 0, as those cells hold
        if flux_code == PAPER:
            flux[f] = dt * paper_flux(kappa[f], kappa_r[f], ph[f - 1], ph[f])
        elif flux_code == DONOR:
            flux[f] = dt * donor_flux(kappa[f], ph[f - 1], ph[f])
        else:
            flux[f] = dt * godunov(kappa[f], phl, phr, phstar)
        # ALE: a face moving towards +x hands the content of the cell ahead to the one behind
        s = swept[f]
        flux[f] -= s * (phr if s > 0.0 else phl)
    flux[n] = 0.0
    return phmax


@njit(cache=True, nogil=True)
def _minmod(a, b):
    if a * b <= 0.0:
        return 0.0
    return a if abs(a) < abs(b) else b


@njit(cache=True, nogil=True)
def cell_slope(ph, i):
    """(minmod slope of cell i, its derivatives in phibar_{i-1}, phibar_i, phibar_{i+1}): the
    smaller of the two neighbour differences where they share a sign, else 0; zero in the first
    and last cells."""
    n = ph.size
    if i < 1 or i + 1 >= n:
        return 0.0, 0.0, 0.0, 0.0
    a = ph[i] - ph[i - 1]
    b = ph[i + 1] - ph[i]
    if a * b <= 0.0:
        return 0.0, 0.0, 0.0, 0.0
    if abs(a) < abs(b):
        return a, -1.0, 1.0, 0.0
    return b, 0.0, -1.0, 1.0


@njit(cache=True, nogil=True)
def muscl_states(ph, f):
    """Face f's left and right states, each cell's phibar moved to the face by half its minmod
    slope (cell_slope): between their neighbours' values, so in [0, 1]."""
    return ph[f - 1] + 0.5 * cell_slope(ph, f - 1)[0], ph[f] - 0.5 * cell_slope(ph, f)[0]


@njit(cache=True, nogil=True)
def squeeze(N, V_old, V_new, theta, n=-1):
    """The compaction flux: a packed cell whose slurry volume shrinks cannot hold its particles
    (phibar = 1 is the packing limit, and Q^p(1) = 0 lets none leave through its faces), so the
    excess over the packed content is squeezed into the neighbour on the inlet side, where the
    pack came from; what cell 0 cannot hold returns to the wellbore. Conservative: what leaves
    a cell enters another, or the wellbore (counted as negative injection). n: the first n
    cells only (all by default; the others hold nothing). Returns that."""
    if n < 0:
        n = N.size
    returned = 0.0
    for i in range(n - 1, -1, -1):               # inward sweep: excess moves toward the inlet
        # at the end of the step exactly V_new (the interpolation is off by an ulp there)
        V = V_new[i] if theta >= 1.0 else V_old[i] + theta * (V_new[i] - V_old[i])
        e = N[i] - V
        if e > 0.0:
            N[i] = V
            if i == 0:
                returned += e
            else:
                N[i - 1] += e
    return returned


@njit(cache=True, nogil=True)
def deposit_shares(phib, dxi, deposit_phib, span):
    """Each (sub-)cell's part of a deposit's packed length, in xi: dxi clip((phib -
    deposit_phib) / span, 0, 1) (solver.simulate's packed_share and plug_length)."""
    out = np.empty(phib.size)
    for i in range(phib.size):
        out[i] = min(max((phib[i] - deposit_phib) / span, 0.0), 1.0) * dxi[i]
    return out


@njit(cache=True, nogil=True)
def pile_summary(phib, xi_c, front_phib):
    """What a run records of the particles each step, in one pass over the (sub-)cells:
    (xi of the farthest centre with phib > front_phib, or -1 when none; the largest phib; xi
    of its centre)."""
    front, peak, at = -1.0, -np.inf, 0
    for i in range(phib.size):
        if phib[i] > front_phib:
            front = xi_c[i]
        if phib[i] > peak:
            peak, at = phib[i], i
    return front, peak, xi_c[at]
