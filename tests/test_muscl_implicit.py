"""Backward Euler with MUSCL face states (solver.muscl_implicit): its Jacobian, its banded
solver, conservation and bounds on hard random steps, and convergence to exact Riemann
solutions at Courant numbers past the explicit limit, less diffusive than the first-order
implicit update on the same steps."""
import numpy as np
import pytest

from solver.muscl_implicit import KL, WIDTH, band_solve, jacobian, residual
from solver.simulate import IMPLICIT_MAX_NEWTON, IMPLICIT_MIN_FRACTION
from solver.transport import DQP_MAX, PHIB_STAR, cell_slope, godunov_d, muscl_states
from solver.transport_implicit import backward_euler, next_update, transport_implicit
from tests.test_transport import _hard_case, exact_riemann


def implicit(N, V_old, V_new, kap, swept, kappa_in, phi_in, dt, muscl=True):
    """One implicit transport step with the solver's Newton controls."""
    return transport_implicit(N, V_old, V_new, kap, swept, kappa_in, phi_in, dt, PHIB_STAR,
                              IMPLICIT_MAX_NEWTON, IMPLICIT_MIN_FRACTION, 0.5, DQP_MAX, 0,
                              muscl)


def _dense(A):
    """The dense matrix of jacobian's row band storage (columns r - KL ... r + KL)."""
    n = A.shape[0]
    M = np.zeros((n, n))
    for r in range(n):
        for c in range(max(0, r - KL), min(n, r + KL + 1)):
            M[r, c] = A[r, c - r + KL]
    return M


def test_jacobian_is_the_residuals_derivative():
    """At random smooth states (no two neighbours' differences equal in size, no minmod
    switch or Godunov min/max switch within the perturbation) the pentadiagonal Jacobian equals
    central differences of H to 1e-6 relative (step 1e-7; the Q^p table is C^1)."""
    rng = np.random.default_rng(5)
    h = 1e-7
    checked = 0
    for _ in range(60):
        n = int(rng.integers(5, 25))
        ph = np.sort(rng.uniform(0.05, 0.95, n))[::rng.choice([-1, 1])].copy()
        ph += rng.normal(0, 0.02, n)           # some extrema, where minmod clips to zero
        V = rng.uniform(0.5, 2.0, n) / n
        N_old = rng.uniform(0, 1, n) * V
        kap = rng.choice([-1.0, 1.0]) * rng.uniform(0.5, 2.0, n + 1)
        swept = rng.uniform(-0.2, 0.2, n + 1) / n
        F, D, H = np.empty(n + 1), np.empty((n + 1, 4)), np.empty(n)
        args = (N_old, V, kap, swept, 1.0, 0.2, 0.3, PHIB_STAR)
        residual(ph, *args, F, D, H)
        A = np.empty((n, WIDTH))
        jacobian(V, D, A)
        J = _dense(A)
        Ffd = np.empty(n + 1)
        for j in range(n):
            Hp, Hm = np.empty(n), np.empty(n)
            p, m = ph.copy(), ph.copy()
            p[j] += h
            m[j] -= h
            Dp, Dm = np.empty((n + 1, 4)), np.empty((n + 1, 4))
            residual(p, *args, Ffd, Dp, Hp)
            residual(m, *args, Ffd, Dm, Hm)
            # a kink inside [ph - h, ph + h] shows as different one-sided Jacobians: skip it
            Ap, Am = np.empty((n, WIDTH)), np.empty((n, WIDTH))
            jacobian(V, Dp, Ap)
            jacobian(V, Dm, Am)
            if not np.allclose(Ap, Am, rtol=1e-4, atol=1e-6):
                continue
            fd = (Hp - Hm) / (2 * h)
            assert np.allclose(J[:, j], fd, rtol=1e-6, atol=1e-8), (j, J[:, j], fd)
            checked += 1
    assert checked > 400


def test_residual_fluxes_are_godunov_fluxes_of_the_muscl_states():
    """The residual's face fluxes and their derivatives, formed in passes with one batched Q^p
    lookup, are exactly (==) the face-by-face Godunov fluxes of the MUSCL states with the ALE
    term and their chain rule through the minmod slopes (solver.transport.godunov_d,
    muscl_states and cell_slope, scalar lookups), and H is the cells' balance of them, on random states with extrema, packed and empty cells, pinched cells and both
    signs of kappa and of the swept volumes."""
    rng = np.random.default_rng(8)
    for trial in range(300):
        n = int(rng.integers(1, 50))
        ph = np.where(rng.random(n) < 0.2, rng.choice([0.0, 1.0, 0.99], n),
                      np.clip(np.cumsum(rng.normal(0, 0.1, n)) + 0.4, 0.0, 1.0))
        V = rng.uniform(0.1, 1.0, n)
        V[rng.random(n) < 0.1] = 0.0
        N_old = rng.uniform(0, 1, n) * V
        kap = rng.normal(0, 1, n + 1)
        swept = rng.normal(0, 0.1, n + 1)
        dt, kin, phi_in = rng.uniform(0.01, 1.0), rng.uniform(0, 2), rng.uniform(0, 0.6)
        F, D, H = np.empty(n + 1), np.empty((n + 1, 4)), np.empty(n)
        norm = residual(ph, N_old, V, kap, swept, kin, phi_in, dt, PHIB_STAR, F, D, H)
        g0, _, b0 = godunov_d(kin, phi_in, ph[0], PHIB_STAR)
        assert F[0] == dt * g0 and tuple(D[0]) == (0.0, 0.0, dt * b0, 0.0)
        for f in range(1, n):
            phl, phr = muscl_states(ph, f)
            s = swept[f]
            g, a, b = godunov_d(kap[f], phl, phr, PHIB_STAR)
            if s > 0.0:
                ale, a_l, a_r = s * min(phr, 1.0), dt * a, dt * b - (s if phr < 1.0 else 0.0)
            else:
                ale, a_l, a_r = s * min(phl, 1.0), dt * a - (s if phl < 1.0 else 0.0), dt * b
            assert F[f] == dt * g - ale, (trial, f)
            _, l0, l1, l2 = cell_slope(ph, f - 1)       # the chain rule through the slopes
            _, r0, r1, r2 = cell_slope(ph, f)
            assert tuple(D[f]) == (a_l * 0.5 * l0, a_l * (1.0 + 0.5 * l1) - a_r * 0.5 * r0,
                                   a_l * 0.5 * l2 + a_r * (1.0 - 0.5 * r1), -a_r * 0.5 * r2)
        assert F[n] == 0.0 and not D[n].any()
        balance = np.where(V > 0.0, V * ph - N_old - F[:-1] + F[1:], 0.0)
        assert np.array_equal(H, balance) and norm == sum(abs(float(h)) for h in balance)


def _band_solve_reference(A, b):
    """Banded Gaussian elimination with partial pivoting among the KL rows below each pivot,
    band_solve's general loops written out in Python (the same floating-point operations in
    the same order): x, or None on a zero pivot. A is overwritten."""
    n = b.size
    b = b.copy()
    for k in range(n):
        below = min(KL, n - 1 - k)
        p, best = k, abs(A[k, KL])
        for d in range(1, below + 1):
            if abs(A[k + d, KL - d]) > best:
                p, best = k + d, abs(A[k + d, KL - d])
        if best == 0.0:
            return None
        ce = min(k + 2 * KL + 1, n) - k
        if p != k:
            d = p - k
            for j in range(ce):
                A[k, j + KL], A[p, j + KL - d] = A[p, j + KL - d], A[k, j + KL]
            b[k], b[p] = b[p], b[k]
        for d in range(1, below + 1):
            m = A[k + d, KL - d] / A[k, KL]
            if m == 0.0:
                continue
            A[k + d, KL - d] = 0.0
            for j in range(1, ce):
                A[k + d, j + KL - d] -= m * A[k, j + KL]
            b[k + d] -= m * b[k]
    x = np.empty(n)
    for k in range(n - 1, -1, -1):
        s = b[k]
        for j in range(1, min(k + 2 * KL + 1, n) - k):
            s -= A[k, j + KL] * x[k + j]
        x[k] = s / A[k, KL]
    return x


def test_band_solve_is_the_general_elimination_bit_for_bit():
    """band_solve runs the interior rows with loops of constant length (unrolled): its solution
    and its eliminated band must be exactly (==) those of the general loops, on random systems
    with and without pivoting, sparse rows and zero pivots."""
    rng = np.random.default_rng(4)
    pivoted = 0
    for trial in range(400):
        n = int(rng.integers(1, 40))
        A = np.zeros((n, WIDTH))
        A[:, :2 * KL + 1] = rng.normal(size=(n, 2 * KL + 1))
        if trial % 3 == 0:
            A[rng.random((n, WIDTH)) < 0.3] = 0.0
        elif trial % 3 == 1:
            A[:, KL] += 6.0                        # diagonally dominant: no swaps
        b = rng.normal(size=n)
        A1, A2 = A.copy(), A.copy()
        x = np.empty(n)
        ok = band_solve(A1, b, x)
        ref = _band_solve_reference(A2, b)
        assert ok == (ref is not None)
        if ok:
            assert np.array_equal(x, ref) and np.array_equal(A1, A2), trial
            pivoted += trial % 3 != 1
    assert pivoted > 100


def test_band_solve_with_pivoting():
    """band_solve equals a dense solve to 1e-10 on random pentadiagonal systems, also where
    the diagonal vanishes (pivoting needed), and reports a singular column."""
    rng = np.random.default_rng(2)
    for _ in range(200):
        n = int(rng.integers(1, 30))
        A = np.zeros((n, WIDTH))
        for r in range(n):
            for c in range(max(0, r - KL), min(n, r + KL + 1)):
                A[r, c - r + KL] = rng.normal()
            if rng.random() < 0.3:
                A[r, KL] = 0.0
        M = _dense(A)
        if abs(np.linalg.det(M)) < 1e-6:
            continue
        b = rng.normal(size=n)
        x = np.empty(n)
        assert band_solve(A.copy(), b, x)
        assert np.allclose(x, np.linalg.solve(M, b), rtol=1e-10, atol=1e-10)
    A = np.zeros((4, WIDTH))
    A[:, KL] = 1.0
    A[2, :] = 0.0                               # a zero row: no pivot in column 2
    assert not band_solve(A, np.ones(4), np.empty(4))


def test_conserves_and_stays_bounded_on_hard_inputs():
    """On 300 random hard steps (solver.transport_implicit's test cases: both flow directions,
    blocked faces, ALE sweeps, volumes changing threefold, pinched cells, Courant numbers to
    ~1e3): particle content changes by the injected amount to round-off (1e-14 of the content:
    contents come from telescoping fluxes), 0 <= phibar <= 1, whatever the solve needed. Newton
    on the minmod kinks converges in one piece less often than the first-order update's (measured
    185 of 300, against 280; 113 split into smaller pieces, 2 finished by the explicit MUSCL
    kernel): the floors below guard that, with a margin, as a regression of the solver's cost."""
    rng = np.random.default_rng(7)
    whole = explicit = 0
    for _ in range(300):
        M = int(rng.integers(2, 60))
        N, V_old, V_new, kap, swept, kin, phi_in = _hard_case(rng, M)
        N0 = N.sum()
        dt = 10.0 ** rng.uniform(-3, 1)
        N1, ph, pieces, phmax, inj, work, expl = implicit(N.copy(), V_old, V_new, kap, swept,
                                                          kin, phi_in, dt)
        whole += pieces == 1 and expl == 0
        explicit += expl > 0
        assert abs(N1.sum() - N0 - inj) <= 1e-14 * max(N0 + abs(inj), 1e-300)
        assert N1.min() >= 0.0 and ph.min() >= 0.0 and ph.max() <= 1.0 and phmax <= 1.0
    assert whole >= 170 and explicit <= 5, (whole, explicit)


def _riemann(uL, uR, M, T, courant, muscl, L=6.0, x0=3.0):
    dx = L / M
    xc = (np.arange(M) + 0.5) * dx
    ph = np.where(xc < x0, uL, uR)
    V = np.full(M, dx)
    N = ph * V
    kap = np.ones(M + 1)
    swept = np.zeros(M + 1)
    steps = int(np.ceil(T / (courant * dx / DQP_MAX)))
    dt = T / steps
    total = N.sum()
    for _ in range(steps):
        N, ph, pieces, phmax, inj, work, expl = implicit(N, V, V, kap, swept, 1.0, uL, dt, muscl)
        total += inj
        assert ph.min() >= 0.0 and ph.max() <= 1.0
    assert abs(N.sum() - total) < 1e-12
    ex = exact_riemann(uL, uR, 1.0, (xc - x0) / T)
    band = np.abs(xc - x0) < 1.5
    return np.sum(np.abs(ph - ex)[band]) * dx


@pytest.mark.parametrize("uL,uR", [(0.2, 0.0), (0.0, 0.6), (0.3, 0.9), (0.9, 0.2), (0.6, 0.1)])
def test_riemann_converges_at_large_courant_and_smears_less(uL, uR):
    """At Courant number 4 (past the explicit limit) the implicit MUSCL update converges to the
    exact entropy solution with the step refined with the cells: L1 order >= 0.4 per halving
    (1/2 is what a limited scheme guarantees on discontinuous data; measured 0.51-1.01),
    content changes by the inflow exactly, 0 <= phibar <= 1; and its error on 1200 cells is
    below the first-order implicit update's on the same steps (measured 0.74-0.86 of it: at
    Courant 4 backward Euler's own smearing, ~C times the spatial one, dominates both)."""
    errs = [_riemann(uL, uR, M, 2.0, 4.0, True) for M in (300, 600, 1200)]
    order = np.log2(errs[0] / errs[1]), np.log2(errs[1] / errs[2])
    assert min(order) > 0.4, (errs, order)
    first = _riemann(uL, uR, 1200, 2.0, 4.0, False)
    assert errs[-1] < first, (errs[-1], first)


@pytest.mark.parametrize("muscl", [False, True])
def test_window_solves_the_whole_mesh_bit_for_bit(muscl):
    """Newton on the cells of `window` (those up to the first face past the particles that
    nothing crosses) gives the whole mesh's update bit for bit: contents, concentrations,
    injected volume and largest phibar equal exactly, on 200 hard random steps whose tail past a
    blocked face (kappa = 0, swept >= 0) starts empty (a fifth of them empty throughout, the
    particles only entering at the inlet); and the window is smaller than the mesh
    in most of them (else the test would compare the whole mesh with itself)."""
    rng = np.random.default_rng(11)
    smaller = 0
    for _ in range(200):
        M = int(rng.integers(6, 60))
        N, V_old, V_new, kap, swept, kin, phi_in = _hard_case(rng, M)
        cut = int(rng.integers(1, M - 1))     # particles only before face `cut`, blocked there
        N[cut:] = 0.0
        if rng.random() < 0.2:
            N[:] = 0.0                        # particles only coming in at the inlet
        kap[cut] = 0.0
        swept[cut] = abs(swept[cut])
        dt = 10.0 ** rng.uniform(-3, 1)
        args = (V_old, V_new, kap, swept, kin, phi_in, dt, PHIB_STAR, IMPLICIT_MAX_NEWTON,
                IMPLICIT_MIN_FRACTION, 0.5, DQP_MAX, 0, muscl)
        win = transport_implicit(N.copy(), *args, True)
        full = transport_implicit(N.copy(), *args, False)
        for a, b in zip(win[:2], full[:2]):
            assert np.array_equal(a, b)
        assert win[3] == full[3] and win[4] == full[4] and win[6] == full[6]
        smaller += win[5] < full[5]
    assert smaller >= 150, smaller


def test_next_update_is_the_contraction_carried_on():
    """The stopping rule's estimate of the update Newton would take next: last^2 / before after
    two full steps that contract (the same rate once more, which bounds Newton's quadratic
    last^3 / before^2 too: 1.2e-4 -> 3.8e-9, the typical end of a plan ray's solve, gives
    1.2e-13, where the quadratic model says 4e-18), else the last update itself (a first,
    damped or clipped step, or no contraction)."""
    assert next_update(3.8e-9, 1.2e-4) == pytest.approx(3.8e-9 ** 2 / 1.2e-4, rel=1e-12)
    assert 3.8e-9 ** 3 / 1.2e-4 ** 2 < next_update(3.8e-9, 1.2e-4) < 1e-10
    assert next_update(1e-9, 1e-8) == pytest.approx(1e-10, rel=1e-12)   # linear, rate 0.1
    assert next_update(1e-4, 1e-5) == 1e-4                 # growing: no estimate
    assert next_update(1e-3, np.inf) == 1e-3               # first, damped or clipped step
    assert next_update(np.inf, np.inf) == np.inf


@pytest.mark.parametrize("muscl", [False, True])
def test_newton_stops_where_the_next_update_is_below_its_tolerance(muscl):
    """Where the solve stops on the estimate of the next update, one more Newton update moves
    no cell by more than the rule's 1e-10 (phibar units): on 300 hard random steps (one piece,
    the whole step) the solve is continued from its result and compared. Measured: at most
    2.9e-14 (the skipped update is at round-off, as the estimate says). And the estimate is
    what stopped them: replayed iteration by iteration, 114 (Godunov) and 77 (MUSCL) of the
    compared solves stop after a last update above 1e-10, where only the estimate can stop
    (0 with the estimate disabled; at least 50 asserted)."""
    rng = np.random.default_rng(3)
    compared = 0
    by_estimate = 0
    worst = 0.0
    for _ in range(300):
        M = int(rng.integers(2, 60))
        N, V_old, V_new, kap, swept, kin, phi_in = _hard_case(rng, M)
        dt = 10.0 ** rng.uniform(-3, 1)
        V = V_new.copy()
        V[V <= 1e-12 * V.max()] = 0.0
        ph0 = np.where(V > 0.0, N / np.where(V > 0.0, V, 1.0), 0.0)
        scale = float(np.sum(V + N))

        def solve(iterations):
            ph = ph0.copy()
            ok, _ = backward_euler(ph, N, V, kap, swept, kin, phi_in, dt, PHIB_STAR, iterations,
                                   np.empty(M + 1), muscl, scale)
            return ok, ph

        ok, ph = solve(IMPLICIT_MAX_NEWTON)
        if not ok:
            continue
        ph_start, ph0 = ph0, ph          # the solve continued from its result: one update
        ok2, again = solve(IMPLICIT_MAX_NEWTON)
        assert ok2
        worst = max(worst, float(np.max(np.abs(again - ph) / np.maximum(1.0, ph))))
        compared += 1
        # which rule stopped it: replay with 1, 2, ... iterations; the first that reports
        # converged ends on the stop rule, and if its last update was above the update's
        # tolerance 1e-10 only the estimate could stop it (what this test is about)
        ph0 = ph_start
        prev = ph0
        for j in range(1, IMPLICIT_MAX_NEWTON + 1):
            okj, phj = solve(j)
            if okj:
                last = float(np.max(np.abs(phj - prev) / np.maximum(1.0, phj)))
                by_estimate += last > 1e-10
                break
            prev = phj
    assert compared >= 150, compared
    print(f"compared {compared}, stopped by the estimate {by_estimate}, worst {worst:.2g}")
    assert by_estimate >= 50, by_estimate
    assert worst <= 1e-10, worst
