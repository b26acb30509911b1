"""Particle transport (eq. 2.4, upwind rule 4.2) on frozen-coefficient Riemann problems.

With w, dp/dx and B frozen, the scheme solves phibar_t + kappa Q^p(phibar)_x = 0. Q^p is
concave over most of [0, 1] but convex near 1 (Q^p ~ (1 - phibar)^{3/2}), so the exact entropy
solution is built from the convex hull of the flux (Oleinik): for u_L < u_R the lower convex
envelope on [u_L, u_R], for u_L > u_R the upper concave one on [u_R, u_L]; u(x/t) is where the
envelope's slope equals x/t. Errors are L1 over the wave region; a monotone first-order scheme
converges at order 1/2 to 1 in L1 (shocks: 1, rarefactions: about 1 with log factors).
The explicit kernel (CFL sub-steps) and the implicit one (backward Euler, solver.transport_implicit,
at Courant numbers far past the explicit limit) are both tested; the implicit one also for
conservation, bounds and order preservation on random hard steps and for steady states.
"""
import numpy as np
import pytest

from solver.rheology import Qp
from solver.simulate import IMPLICIT_MAX_NEWTON, IMPLICIT_MIN_FRACTION
from solver.transport import (DONOR, DQP_MAX, GODUNOV, MUSCL, PHIB_STAR, godunov, muscl_states,
                              transport_step)
from solver.transport_implicit import godunov_d, transport_implicit


def _hull(u, f, lower):
    """Indices of the lower (or upper) hull of the points (u, f), u increasing."""
    out = []
    for i in range(u.size):
        while len(out) >= 2:
            a, b = out[-2], out[-1]
            cross = (u[b] - u[a]) * (f[i] - f[a]) - (f[b] - f[a]) * (u[i] - u[a])
            if (cross <= 0) if lower else (cross >= 0):
                out.pop()
            else:
                break
        out.append(i)
    return np.array(out)


def exact_riemann(uL, uR, kappa, xi):
    """Entropy solution u(x/t = xi) of u_t + kappa Q^p(u)_x = 0 from u_L | u_R (kappa > 0)."""
    lo, hi = min(uL, uR), max(uL, uR)
    u = np.linspace(lo, hi, 20001)
    f = kappa * np.array([Qp(v) for v in u])
    if uL < uR:
        h = _hull(u, f, lower=True)
        uh, fh = u[h], f[h]
    else:
        h = _hull(u, f, lower=False)
        uh, fh = u[h][::-1], f[h][::-1]            # ordered from u_L to u_R
    # slopes of the envelope from u_L to u_R increase with x/t
    slopes = np.diff(fh) / np.diff(uh)
    out = np.empty_like(xi)
    for k, s in enumerate(xi):
        j = np.searchsorted(slopes, s)
        out[k] = uh[min(j, uh.size - 1)] if j < slopes.size else uh[-1]
        if j == 0:
            out[k] = uh[0]
    return out


def implicit(N, V_old, V_new, kap, swept, kappa_in, phi_in, dt):
    """One implicit transport step with the solver's Newton controls."""
    return transport_implicit(N, V_old, V_new, kap, swept, kappa_in, phi_in, dt, PHIB_STAR,
                              IMPLICIT_MAX_NEWTON, IMPLICIT_MIN_FRACTION, 0.5, DQP_MAX)


def run(uL, uR, M, T, kappa=1.0, wall=None, L=2.0, x0=1.0, implicit_courant=None,
        flux=GODUNOV, profile=None):
    """March cells of width dx = L/M (w = 1, so V = dx) to time T with the project's kernel:
    the explicit one at Courant number 0.4 (flux GODUNOV or MUSCL), or, with implicit_courant,
    the implicit one (solver.transport_implicit) at that Courant number kappa max|Q^p'| dt/dx.
    profile: an initial phibar(x) instead of the step u_L | u_R."""
    dx = L / M
    xc = (np.arange(M) + 0.5) * dx
    ph = np.where(xc < x0, uL, uR) if profile is None else profile(xc)
    V = np.full(M, dx)
    N = ph * V
    kap = np.full(M + 1, kappa)
    if wall is not None:
        kap[wall] = 0.0                                 # a blocked face, B = 0
    swept = np.zeros(M + 1)
    dt = (implicit_courant or 0.4) * dx / (kappa * DQP_MAX)
    steps = int(np.ceil(T / dt))
    dt = T / steps
    total_in = 0.0
    for _ in range(steps):
        if implicit_courant is None:
            N, ph, m, phmax, inj = transport_step(N, V, V, kap, swept, kappa, uL, dt, 0.9,
                                                  PHIB_STAR, DQP_MAX, flux, kap)
        else:
            N, ph, m, phmax, inj, work, expl = implicit(N, V, V, kap, swept, kappa, uL, dt)
            assert expl == 0                 # Newton converged: no explicit fallback
        total_in += inj
    return xc, ph, N, total_in


def pile_front_speed(uL):
    """The exact speed of the front of a pile growing from inflow u_L against a blocked face:
    the slope of the first segment of the lower hull of Q^p between u_L and 1."""
    u = np.linspace(uL, 1.0, 20001)
    f = np.array([Qp(v) for v in u])
    h = _hull(u, f, lower=True)
    return (f[h[1]] - f[h[0]]) / (u[h[1]] - u[h[0]])


@pytest.mark.parametrize("uL,uR", [(0.2, 0.0), (0.0, 0.6), (0.3, 0.9), (0.9, 0.2), (0.6, 0.1)])
def test_riemann_problems_converge(uL, uR):
    """L1 error against the exact entropy solution falls with refinement (observed order >= 0.5)
    and, on 1200 cells (dx = 0.005), is below 3 % of |u_L - u_R| over the unit-length-scaled
    band (measured at most 2.3 %, for the 0.2 | 0 rarefaction-shock pair: a first-order monotone
    scheme smears a shock over a few cells); particle content changes exactly by the inflow;
    0 <= phibar <= 1."""
    T, L, x0 = 2.0, 6.0, 3.0          # the end walls' waves stay out of |x - x0| < 1.5 by T
    errs = []
    for M in (300, 600, 1200):
        xc, ph, N, total_in = run(uL, uR, M, T, L=L, x0=x0)
        ex = exact_riemann(uL, uR, 1.0, (xc - x0) / T)
        band = np.abs(xc - x0) < 1.5
        errs.append(np.sum(np.abs(ph - ex)[band]) * (L / M))
        assert ph.min() >= -1e-14 and ph.max() <= 1.0 + 1e-14
        x0_content = np.where(xc < x0, uL, uR).sum() * (L / M)
        assert abs(N.sum() - (x0_content + total_in)) < 1e-12
    order = np.log2(errs[0] / errs[1]), np.log2(errs[1] / errs[2])
    assert min(order) > 0.5, (errs, order)
    assert errs[-1] < 0.03 * abs(uL - uR)


def test_shock_forms_at_a_blocked_face_and_runs_upstream():
    """Inflow u_L = 0.2 towards a blocked face (B = 0) at x = 1.5: a packed zone phibar -> 1
    builds against it and its front runs back upstream at the Rankine-Hugoniot-type speed of the
    hull construction; the packed state is reached without overshoot (phibar <= 1) and all
    injected particles are accounted for."""
    uL, M, T = 0.2, 800, 3.0
    dx = 2.0 / M
    wall = int(round(1.5 / dx))
    xc, ph, N, total_in = run(uL, uL, M, T, wall=wall)
    assert ph.max() <= 1.0 + 1e-12 and ph.min() >= 0.0
    assert abs(N.sum() - (uL * 2.0 + total_in)) < 1e-10
    # packed zone behind the face, front upstream of it
    packed = ph[:wall] > 0.99
    assert packed[-5:].all()
    front = xc[:wall][np.argmax(ph[:wall] > 0.6)]
    # exact: envelope of Q^p between u_L and 1; the front where the solution leaves u_L moves
    # at the slope of the first hull segment from u_L (negative: upstream)
    s1 = pile_front_speed(uL)
    assert s1 < 0
    x_front = 1.5 + s1 * T
    assert abs(front - x_front) < 0.05 * abs(s1 * T) + 4 * dx


def test_godunov_is_the_papers_upwind_rule():
    """Same-sign characteristic speeds: upwind value; opposing (a blocked pile meeting inflow):
    the smaller flux (paper §4, eq. 4.2)."""
    k = 1.0
    assert godunov(k, 0.1, 0.2, PHIB_STAR) == pytest.approx(Qp(0.1))     # both speeds > 0
    assert godunov(k, 0.8, 0.9, PHIB_STAR) == pytest.approx(Qp(0.9))     # both < 0: downwind cell
    assert godunov(k, 0.2, 0.95, PHIB_STAR) == pytest.approx(min(Qp(0.2), Qp(0.95)))
    assert godunov(k, 0.9, 0.1, PHIB_STAR) == pytest.approx(Qp(PHIB_STAR))  # transonic rarefaction
    assert godunov(-k, 0.2, 0.1, PHIB_STAR) == pytest.approx(-Qp(0.1))


def test_donor_cell_reading_overfills_a_blocked_cell_godunov_does_not():
    """The paper's upwind rule read literally (donor-cell flux kappa Q^p(upwind), solver option
    transport="donor") keeps feeding a cell whose outlet is blocked, so it passes phibar = 1 in
    finite time (the mechanism that makes that reading plug); the Godunov flux shuts as the
    cell packs and stays <= 1. Both conserve particles to round-off (1e-12 relative)."""
    M, kappa, uL = 40, 1.0, 0.3
    V = np.full(M, 1.0 / M)
    kap = np.full(M + 1, kappa)
    kap[M - 10] = 0.0                                   # a blocked face: B = 0
    dt = 0.4 * (1.0 / M) / (kappa * DQP_MAX)
    out = {}
    for donor in (False, True):
        N = np.zeros(M)
        total_in = 0.0
        peak = 0.0
        for _ in range(3000):
            N, ph, m, phmax, inj = transport_step(N, V, V, kap, np.zeros(M + 1), kappa, uL, dt,
                                                  0.9, PHIB_STAR, DQP_MAX,
                                                  DONOR if donor else GODUNOV, kap)
            total_in += inj
            peak = max(peak, phmax)
        assert abs(N.sum() - total_in) <= 1e-12 * total_in
        out[donor] = peak
    assert out[False] <= 1.0 + 1e-12
    assert out[True] > 1.0


# ----------------------------------------------------------- the explicit sub-step budget
def test_substep_estimate_against_the_measured_ladder():
    """solver.simulate.transport_substeps against the sub-steps measured on table 5's ray to
    200 m (the calibration in solver/simulate.py): within 35 % everywhere and 10 % on the fine
    gradings where the budget bites (the fit's spread over the twelve measured, 31 % and 9 %,
    rounded up). Re-measure with `phasemap bench --substeps`."""
    from solver.simulate import transport_substeps
    measured = {(12, 4): 3197, (24, 8): 22858, (48, 16): 489318, (24, 20): 1276122,
                (12, 22): 1542945, (24, 26): 14212332}
    for (n, k), m in measured.items():
        tol = 0.10 if k >= 16 else 0.35
        assert transport_substeps(n, k) == pytest.approx(m, rel=tol), (n, k)
    assert transport_substeps(24, 8, cfl=0.25) == pytest.approx(2 * transport_substeps(24, 8))


def test_options_refuse_a_grading_over_the_substep_budget():
    """Options name n_tip and the largest allowed; the bound moves with n and cfl; the fixed
    mesh (no grading) is not concerned; n_tip_max still bounds the smallest cell."""
    from solver.params import InputError
    from solver.simulate import SUBSTEP_BUDGET, Options, transport_substeps
    ex = dict(transport_stepping="explicit")        # the budget is the explicit kernel's
    with pytest.raises(InputError) as e:
        Options(n=96, n_tip=32, l_end=10.0, **ex)
    assert e.value.param == "n_tip" and "[0, 24]" in str(e.value)
    assert "sub-steps" in str(e.value) and f"{SUBSTEP_BUDGET:.0e}" in str(e.value)
    Options(n=96, n_tip=24, l_end=10.0, **ex)
    assert transport_substeps(96, 24) <= SUBSTEP_BUDGET < transport_substeps(96, 25)
    Options(n=24, n_tip=27, l_end=10.0, **ex)
    with pytest.raises(InputError) as e:
        Options(n=24, n_tip=27, cfl=0.25, l_end=10.0, **ex)      # twice the sub-steps
    assert e.value.param == "n_tip"
    Options(n=96, n_tip=32, l_end=10.0)          # the implicit default has no sub-step budget
    with pytest.raises(InputError) as e:
        Options(n=96, n_tip=32, l_end=10.0, transport="donor")   # donor steps explicitly
    assert e.value.param == "n_tip"
    Options(mesh="fixed", dx=0.1, l_end=10.0)
    with pytest.raises(InputError) as e:
        Options(n=24, n_tip=80, l_end=10.0)
    assert e.value.param == "n_tip" and "1e-09 of l" in str(e.value)


# --- the implicit (backward-Euler) update, solver.transport_implicit ---------------------------

def test_godunov_derivatives():
    """godunov_d returns godunov's value, one-sided derivatives equal to central differences
    where the flux is smooth (1e-6 relative: the step is 1e-7, the Hermite table is C^1), and
    the monotone signs dG/dL >= 0, dG/dR <= 0 everywhere, ties phL = phR included."""
    rng = np.random.default_rng(3)
    h = 1e-7
    for _ in range(2000):
        k = rng.choice([-1.0, 1.0]) * rng.uniform(0.1, 3.0)
        L, R = rng.uniform(0.0, 1.0, 2)
        if rng.random() < 0.2:
            R = L
        g, dL, dR = godunov_d(k, L, R, PHIB_STAR)
        assert g == godunov(k, L, R, PHIB_STAR)
        assert dL >= 0.0 and dR <= 0.0
        if min(abs(L - R), abs(L - PHIB_STAR), abs(R - PHIB_STAR), L, R, 1 - L, 1 - R) > 1e-3:
            fdL = (godunov(k, L + h, R, PHIB_STAR) - godunov(k, L - h, R, PHIB_STAR)) / (2 * h)
            fdR = (godunov(k, L, R + h, PHIB_STAR) - godunov(k, L, R - h, PHIB_STAR)) / (2 * h)
            if abs(Qp(L) - Qp(R)) > 1e-3:      # away from the min/max switch qL = qR
                assert dL == pytest.approx(fdL, rel=1e-6, abs=1e-9)
                assert dR == pytest.approx(fdR, rel=1e-6, abs=1e-9)


def _hard_case(rng, M):
    """Random coefficients: both flow directions, blocked faces (B = 0), ALE sweeps of either
    sign up to 40 % of a cell, volumes changing by a factor up to 3 (packed cells squeezed),
    pinched cells (V_new = 0), and a step at Courant numbers up to ~1e3."""
    V_old = rng.uniform(0.2, 2.0, M) / M
    V_new = V_old * rng.uniform(0.3, 1.7, M)
    V_new[rng.random(M) < 0.05] = 0.0
    ph = rng.uniform(0.0, 1.0, M)
    ph[rng.random(M) < 0.3] = 1.0
    ph[rng.random(M) < 0.2] = 0.0
    kap = rng.normal(0.0, 1.0, M + 1) * 10.0 ** rng.uniform(-2, 2, M + 1)
    kap[rng.random(M + 1) < 0.2] = 0.0
    swept = rng.uniform(-0.4, 0.4, M + 1) * np.minimum(np.r_[V_old, 1.0], np.r_[1.0, V_old])
    swept[0] = swept[-1] = 0.0
    return ph * V_old, V_old, V_new, kap, swept, abs(rng.normal(0, 3)), rng.uniform(0, 1)


def test_implicit_conserves_and_stays_bounded_on_hard_inputs():
    """On 300 random hard steps: particle content changes by the injected amount to round-off
    (1e-14 of the content: the new contents are built from the fluxes, which telescope), and
    0 <= phibar <= 1, N >= 0, with no explicit fallback needed."""
    rng = np.random.default_rng(7)
    fallbacks = 0
    for _ in range(300):
        M = int(rng.integers(2, 60))
        N, V_old, V_new, kap, swept, kin, phi_in = _hard_case(rng, M)
        N0 = N.sum()
        dt = 10.0 ** rng.uniform(-3, 1)
        N1, ph, m, phmax, inj, work, expl = implicit(N.copy(), V_old, V_new, kap, swept, kin,
                                                     phi_in, dt)
        fallbacks += expl > 0
        assert abs(N1.sum() - N0 - inj) <= 1e-14 * max(N0 + abs(inj), 1e-300)
        assert N1.min() >= 0.0 and ph.min() >= 0.0 and ph.max() <= 1.0 and phmax <= 1.0
        assert work >= M
    assert fallbacks == 0


def test_implicit_is_order_preserving():
    """Two initial states N_u <= N_v under the same coefficients stay ordered after one
    backward-Euler step at any Courant number (the update is monotone; so is the compaction
    flux), to round-off (1e-13 of a cell volume). Compared where both states took the step
    in one piece: a piece that Newton cannot converge is split in two, and two half steps
    are a different (also monotone) map. Measured: 185 of 200 pairs compared, none out of order."""
    rng = np.random.default_rng(11)
    compared = 0
    for _ in range(200):
        M = int(rng.integers(2, 40))
        N, V_old, V_new, kap, swept, kin, phi_in = _hard_case(rng, M)
        Nv = np.minimum(N + rng.uniform(0, 0.5, M) * V_old * (rng.random(M) < 0.5), V_old)
        dt = 10.0 ** rng.uniform(-3, 1)
        u = implicit(N.copy(), V_old, V_new, kap, swept, kin, phi_in, dt)
        v = implicit(Nv.copy(), V_old, V_new, kap, swept, kin, phi_in, dt)
        if u[2] == v[2] == 1:
            compared += 1
            assert np.all(u[0] <= v[0] + 1e-13 * np.r_[V_old, V_new].max())
    assert compared >= 180


@pytest.mark.parametrize("uL,uR", [(0.2, 0.0), (0.0, 0.6), (0.3, 0.9), (0.9, 0.2), (0.6, 0.1)])
def test_implicit_riemann_converges_at_fixed_large_courant(uL, uR):
    """At Courant number 4 (8x the explicit default, 3x the explicit stability limit 1 after
    halving), the implicit update converges to the exact entropy solution as dx -> 0 with the
    time step refined in proportion: L1 order >= 0.4 per halving (measured 0.49-1.0; a
    monotone first-order scheme gives 1/2 to 1) and, on 1200 cells, below 8 % of |u_L - u_R|
    over the band (measured at most 7.1 %, the 0.2 | 0 rarefaction-shock pair; the
    backward-Euler smearing is ~(1 + C) times the explicit one's, 2.3 % there); content
    changes exactly by the inflow; 0 <= phibar <= 1."""
    T, L, x0 = 2.0, 6.0, 3.0
    errs = []
    for M in (300, 600, 1200):
        xc, ph, N, total_in = run(uL, uR, M, T, L=L, x0=x0, implicit_courant=4.0)
        ex = exact_riemann(uL, uR, 1.0, (xc - x0) / T)
        band = np.abs(xc - x0) < 1.5
        errs.append(np.sum(np.abs(ph - ex)[band]) * (L / M))
        assert ph.min() >= 0.0 and ph.max() <= 1.0
        assert abs(N.sum() - (np.where(xc < x0, uL, uR).sum() * (L / M) + total_in)) < 1e-12
    order = np.log2(errs[0] / errs[1]), np.log2(errs[1] / errs[2])
    assert min(order) > 0.4, (errs, order)
    assert errs[-1] < 0.08 * abs(uL - uR)


def test_implicit_blocked_face_pile_at_large_courant():
    """The blocked-face pile of test_shock_forms_at_a_blocked_face_and_runs_upstream, stepped
    implicitly at Courant number 8: packed behind the face, bounded, all particles accounted
    for, and the front upstream at the hull speed within the same window plus the extra
    smearing of the larger step (8 dx)."""
    uL, M, T = 0.2, 800, 3.0
    dx = 2.0 / M
    wall = int(round(1.5 / dx))
    xc, ph, N, total_in = run(uL, uL, M, T, wall=wall, implicit_courant=8.0)
    assert ph.max() <= 1.0 and ph.min() >= 0.0
    assert abs(N.sum() - (uL * 2.0 + total_in)) < 1e-10
    assert (ph[:wall] > 0.99)[-5:].all()
    front = xc[:wall][np.argmax(ph[:wall] > 0.6)]
    s1 = pile_front_speed(uL)
    assert abs(front - (1.5 + s1 * T)) < 0.05 * abs(s1 * T) + 8 * dx


def test_steady_travelling_pile_is_a_fixed_point():
    """A discrete steady state is a fixed point of the update at any Courant number: a pile
    rising from phibar 0.2 to 0.93 (through the sonic point, so both the min and the max
    branches of the Godunov flux and downwind dependence occur) on cells that the faces sweep
    backwards (ALE, s > 0: the mesh moves with the pile, as the tip cells do), with kappa_f
    chosen so that every face carries the same flux F, and the tip cell growing by F/phibar
    so that it keeps its concentration. Both updates must return the pile to 1e-12 (round-off
    of the Newton solve; explicit: of its sub-steps), the implicit one at Courant ~ 50."""
    M = 40
    ph = 0.2 + 0.73 * (np.arange(M) / (M - 1)) ** 2
    V = np.full(M, 1.0 / M)
    dt, s, F = 1.0, 0.3 / M, 0.01
    kap = np.zeros(M + 1)
    swept = np.zeros(M + 1)
    for f in range(1, M):
        kap[f] = (F + s * ph[f]) / (dt * min(Qp(ph[f - 1]), Qp(ph[f])))
        swept[f] = s
    kin = F / (dt * Qp(ph[0]))                   # inlet state Phi = phibar_0: G_in = kin Q^p
    V_new = V.copy()
    V_new[-1] += F / ph[-1]                       # the tip face is shut: the last cell grows
    courant = dt * np.max(kap) * DQP_MAX / V[0]
    assert courant > 20
    for kernel in ("implicit", "explicit"):
        N = ph * V
        if kernel == "implicit":
            N1, ph1 = implicit(N, V, V_new, kap, swept, kin, ph[0], dt)[:2]
        else:
            N1, ph1 = transport_step(N, V, V_new, kap, swept, kin, ph[0], dt, 0.5, PHIB_STAR,
                                     DQP_MAX, GODUNOV, kap)[:2]
        assert np.max(np.abs(ph1 - ph)) < 1e-12, (kernel, np.max(np.abs(ph1 - ph)))


# --- MUSCL (minmod slopes, explicit): the diagnostic that shows the leak-off pile is smeared --

def test_muscl_face_states_stay_between_neighbours():
    """The reconstructed states lie between the face's neighbour values (hence in [0, 1]) and
    are the cell values at a local extremum and in the first and last cells."""
    rng = np.random.default_rng(3)
    for _ in range(200):
        ph = rng.random(12)
        for f in range(1, 12):
            a, b = muscl_states(ph, f)
            i = f - 1
            lo_l, hi_l = sorted((ph[i], ph[i + 1]))
            assert min(lo_l, ph[i]) - 1e-15 <= a <= max(hi_l, ph[i]) + 1e-15
            lo_r, hi_r = sorted((ph[f - 1], ph[f]))
            assert min(lo_r, ph[f]) - 1e-15 <= b <= max(hi_r, ph[f]) + 1e-15
    ph = np.array([0.1, 0.5, 0.2, 0.2, 0.7])
    assert muscl_states(ph, 1) == (0.1, 0.5)          # first cell; cell 1 a local maximum
    assert muscl_states(ph, 4)[1] == 0.7              # last cell


@pytest.mark.parametrize("uL,uR", [(0.2, 0.0), (0.0, 0.6), (0.3, 0.9), (0.9, 0.2), (0.6, 0.1)])
def test_muscl_riemann_problems_converge_conservative_and_bounded(uL, uR):
    """The Riemann problems of test_riemann_problems_converge with MUSCL: the L1 error against
    the exact entropy solution falls (observed order >= 0.5, the bound for any consistent
    monotone-limited scheme on discontinuous data), content changes exactly by the inflow, and
    0 <= phibar <= 1 (minmod at Courant 0.4 <= 1/2, the TVD limit of the forward-Euler MUSCL
    step)."""
    T, L, x0 = 2.0, 6.0, 3.0
    errs = []
    for M in (300, 600, 1200):
        xc, ph, N, total_in = run(uL, uR, M, T, L=L, x0=x0, flux=MUSCL)
        ex = exact_riemann(uL, uR, 1.0, (xc - x0) / T)
        band = np.abs(xc - x0) < 1.5
        errs.append(np.sum(np.abs(ph - ex)[band]) * (L / M))
        assert ph.min() >= -1e-14 and ph.max() <= 1.0 + 1e-14
        assert abs(N.sum() - (np.where(xc < x0, uL, uR).sum() * (L / M) + total_in)) < 1e-12
    order = np.log2(errs[0] / errs[1]), np.log2(errs[1] / errs[2])
    assert min(order) > 0.5, (errs, order)


def test_muscl_is_second_order_on_a_smooth_profile_godunov_first():
    """A smooth bump phibar = 0.3 + 0.1 sin^2 (pi x / 2) on a periodic-free interior, advected for
    a time short of shock formation (|Q^p''| max phibar_x T ~ 0.2): the L1 error over the bump's
    band (away from the closed end face, where a pile forms) against an 8x finer run of the same
    flux falls at observed order >= 1.7 for MUSCL (second order away from the extremum, where
    minmod clips; measured 1.88 / 1.93) and < 1.5 for Godunov (first order; measured 1.02 / 1.09,
    a little above 1 from the reference's own error)."""
    prof = lambda x: 0.3 + 0.1 * np.sin(0.5 * np.pi * np.clip(x - 2.0, 0.0, 2.0)) ** 2
    T, L = 0.5, 6.0
    orders = {}
    for flux in (GODUNOV, MUSCL):
        ref = run(0.3, 0.3, 6400, T, L=L, profile=prof, flux=flux)[1]
        errs = []
        for M in (200, 400, 800):
            xc, ph = run(0.3, 0.3, M, T, L=L, profile=prof, flux=flux)[:2]
            r = ref.reshape(M, -1).mean(axis=1)          # the fine run's cell means
            band = np.abs(xc - 3.0) < 1.5
            errs.append(np.sum(np.abs(ph - r)[band]) * (L / M))
        orders[flux] = np.log2(errs[0] / errs[1]), np.log2(errs[1] / errs[2])
    assert min(orders[MUSCL]) >= 1.7, orders
    assert max(orders[GODUNOV]) < 1.5, orders


def test_frozen_ramp_jam_times_converge_conservatively():
    """The jammed-cell plug time with the fluid frozen (phasemap.ramp_jam): on 200 / 400 / 800
    cells (67 ... 267 across the blocking ramp; 100 cells are pre-asymptotic, order 0.42 at 0.9
    on 100 / 200 / 400) the first crossings of phibar = 0.9 ... 0.99 converge at an observed order of at least
    1/2, the L1 rate Kuznetsov's theorem guarantees any monotone scheme on a discontinuous
    solution (the pile's edge is a shock); the particles injected are the particles held to
    1e-12 relative (round-off over ~1e5 sub-steps). The README records the orders themselves
    (falling from 1.1 at 0.9 to 0.74 at 0.99): they are what makes the jammed cell slow."""
    from phasemap.ramp_jam import jam_times, observed_order
    th = (0.9, 0.95, 0.98, 0.99)
    got = [jam_times(n, th) for n in (200, 400, 800)]
    times = np.array([g[0] for g in got])
    assert np.all(np.isfinite(times))
    assert max(g[1] for g in got) < 1e-12
    for k, c in enumerate(th):
        p, lim = observed_order(times[:, k])
        assert p >= 0.5, (c, times[:, k], p)
        assert abs(times[-1, k] / lim - 1.0) < 0.03, (c, times[:, k], lim)
