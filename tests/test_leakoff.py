"""Carter leak-off (solver/leakoff.py) and the pump-limited inlet: exactness of the Carter
integral, the volume balance injected = stored + leaked, particle mass, dimensionless invariance
of a ray (K0, lam, Phi, Cn, Qn), and the pump limit's switch events."""
import math

import numpy as np
import pytest
from scipy.integrate import quad

from solver.leakoff import FrontHistory, carter_losses, carter_volume, exposure_integrals
from solver.params import Dimensionless, InputError, Physical
from solver.simulate import SUCCESS, Options, simulate

TABLE5 = dict(E=20e9, nu=0.2, KIc=1.1e6, mu=0.05, Pw=2e6, l0=0.1)


def _t0(x, X, T0):
    """The exposure time of a point, straight from its definition (inf ahead of the front)."""
    if x <= X[1]:
        return 0.0
    if x > X[-1]:
        return math.inf
    return float(np.interp(x, X, T0))


def test_exposure_integral_matches_quadrature():
    """int (T - t0(x))^{1/2}_+ over cells, against adaptive quadrature of the definition on a
    random front history (quad's tolerance 1e-12, far below the 1e-9 asked here)."""
    rng = np.random.default_rng(7)
    xs = 1.0 + np.cumsum(rng.uniform(0.05, 0.4, 12))
    ts = np.cumsum(rng.uniform(0.01, 0.3, 12))
    X = np.concatenate([[0.0, 1.0], xs])
    T0 = np.concatenate([[0.0, 0.0], ts])
    x_f = np.sort(np.concatenate([[0.0, X[-1]], rng.uniform(0.0, X[-1], 9)]))
    for T in (0.5 * ts[-1], ts[-1], 1.3 * ts[-1]):
        got = exposure_integrals(x_f, X, T0, X.size, T)
        ref = [quad(lambda x: math.sqrt(max(T - _t0(x, X, T0), 0.0)), a, b,
                    points=[p for p in X if a < p < b], epsabs=1e-13, epsrel=1e-12, limit=200)[0]
               for a, b in zip(x_f[:-1], x_f[1:])]
        assert np.allclose(got, ref, rtol=1e-9, atol=1e-12)


def _sqrt_piece_reference(a, b, xa, ta, xb, tb, T):
    """int_a^b (T - t0(x))^{1/2}_+ dx, t0 linear through (xa, ta), (xb, tb): the case analysis
    written out with branches, in the kernel's floating-point operations."""
    if b <= a:
        return 0.0
    s = (tb - ta) / (xb - xa) if xb > xa else 0.0
    ua = T - (ta + s * (a - xa))
    ub = T - (ta + s * (b - xa))
    if ua <= 0.0:
        return 0.0                      # exposed after T over the whole piece
    if ub < 0.0:                        # exposed up to x* only, where t0 = T
        b, ub = a + ua / s, 0.0
    ra, rb = math.sqrt(ua), math.sqrt(ub)
    return (b - a) * ((2.0 / 3.0) * (ua + ra * rb + ub) / (ra + rb))


def test_sqrt_piece_without_branches_is_the_case_analysis_bit_for_bit():
    """The kernel's _sqrt_piece is written with selects so that the history loops run on SIMD
    lanes; it must return exactly (==) what the case analysis returns: empty and reversed
    pieces, a piece not yet exposed, one exposed in part (the cut at t0 = T), a vertical piece
    (xb = xa) and ordinary ones, and the exposure it integrates against quadrature."""
    from solver.leakoff import _sqrt_piece
    rng = np.random.default_rng(12)
    cases = rng.uniform(0.0, 2.0, (4000, 7))
    cases[::5, 1] = cases[::5, 0]                # empty
    cases[1::5, 1] = cases[1::5, 0] - 0.1        # reversed
    cases[2::7, 4] = cases[2::7, 2]              # xb = xa
    cases[3::9, 6] = 0.0                         # before any exposure
    kinds = set()
    for a, b, xa, ta, xb, tb, T in cases:
        got = _sqrt_piece(a, b, xa, ta, xb, tb, T)
        assert got == _sqrt_piece_reference(a, b, xa, ta, xb, tb, T)
        s = (tb - ta) / (xb - xa) if xb > xa else 0.0
        kinds.add("empty" if b <= a else "unexposed" if T - (ta + s * (a - xa)) <= 0.0 else
                  "cut" if T - (ta + s * (b - xa)) < 0.0 else "whole")
    assert kinds == {"empty", "unexposed", "cut", "whole"}
    xa, ta, xb, tb, T = 1.0, 0.2, 1.5, 0.9, 0.6                 # cut at x* = 1 + 0.4 / 1.4
    ref = quad(lambda x: math.sqrt(max(T - (ta + (tb - ta) * (x - xa) / (xb - xa)), 0.0)),
               1.1, 1.45, points=[1.0 + 0.4 / 1.4], epsabs=1e-14)[0]
    assert _sqrt_piece(1.1, 1.45, xa, ta, xb, tb, T) == pytest.approx(ref, rel=1e-12)


def test_step_loss_is_the_exact_carter_integral_at_the_front():
    """A front moving steadily at V from l_old: the newly exposed stretch [l_old, l] loses
    2 C0 int sqrt((l - x)/V) dx = (4/3) C0 (l - l_old) dt^{1/2} over the step (t0 linear), the
    singular rate integrated exactly; the old crack loses 2 C0 (sqrt(t+dt) - sqrt(t)) l_old."""
    h = FrontHistory()
    X, T0, m = h.arrays()
    l_old, t_old, dt, l, C0 = 1.0, 0.4, 0.1, 1.3, 0.7
    x_f = np.array([0.0, 1.0, 1.3])
    loss = carter_losses(x_f, X, T0, m, l_old, t_old, l, dt, C0)
    assert loss[0] == pytest.approx(2 * C0 * (math.sqrt(t_old + dt) - math.sqrt(t_old)), rel=1e-13)
    assert loss[1] == pytest.approx(4.0 / 3.0 * C0 * (l - l_old) * math.sqrt(dt), rel=1e-13)


def _graded_history(rng):
    """A random front history beyond l0 = 1 and tip-graded faces on l: the smallest cell 1e-7 l."""
    xs = 1.0 + np.cumsum(rng.uniform(0.01, 0.05, 40))
    ts = 0.02 + np.cumsum(rng.uniform(1e-4, 1e-3, 40))
    X = np.concatenate([[0.0, 1.0], xs])
    T0 = np.concatenate([[0.0, 0.0], ts])
    widths = np.concatenate([np.full(24, 1.0 / 24.0), 1.0 / 24.0 * 1.5 ** -np.arange(1, 33)])
    xi_f = np.concatenate([[0.0], np.cumsum(widths)]) / widths.sum()
    xi_f[-1] = 1.0                        # the front face, exactly (as tip_graded_faces)
    return X, T0, xi_f


def test_loss_derivative_in_l_is_exact():
    """carter_losses_d's l-derivative (analytic) against a central difference of carter_losses
    at a step of 1e-6 of the front's advance (truncation ~1e-12 relative; round-off: the losses'
    ~1e-14 over 1.3e-8), on every cell of a graded mesh whose front crosses faces in the step;
    tolerance 1e-6 relative to the largest derivative. At l = l_old, where a front at rest
    starts to move (a one-sided derivative), the forward difference must converge to it at
    first order: its error falls at least 5-fold from a step of 1e-8 l to 1e-9 l (measured 10x;
    the history's rate varies like 1/sqrt of the distance to the front, so a smaller step meets
    the round-off first) and is below 1e-4 there (measured 6e-5). (A front that has moved
    by 1e-8 l cannot be checked this way: no difference step is both below its advance and
    above the losses' round-off, which is why the solver no longer differences.)"""
    from solver.leakoff import carter_losses_d, step_prefixes
    X, T0, xi_f = _graded_history(np.random.default_rng(3))
    m, C0, t_old, dt = X.size, 160.0, float(T0[-1]), 2e-4
    l_old = float(X[-1])
    D = step_prefixes(X, T0, m, t_old, dt)
    for l in (l_old * (1 + 3e-3),):
        _, dl = carter_losses_d(xi_f, X, T0, m, D, l_old, t_old, l, dt, C0, True)
        h = 1e-6 * (l - l_old)
        lp = carter_losses(l * xi_f + h * xi_f, X, T0, m, l_old, t_old, l + h, dt, C0)
        lm = carter_losses(l * xi_f - h * xi_f, X, T0, m, l_old, t_old, l - h, dt, C0)
        fd = (lp - lm) / (2 * h)
        assert np.allclose(dl, fd, rtol=0, atol=1e-6 * np.max(np.abs(fd))), (l, dl - fd)
    _, dl = carter_losses_d(xi_f, X, T0, m, D, l_old, t_old, l_old, dt, C0, True)
    base = carter_losses(l_old * xi_f, X, T0, m, l_old, t_old, l_old, dt, C0)
    err = []
    for h in (1e-8 * l_old, 1e-9 * l_old):
        fd = (carter_losses((l_old + h) * xi_f, X, T0, m, l_old, t_old, l_old + h, dt, C0)
              - base) / h
        err.append(np.max(np.abs(dl - fd)) / np.max(np.abs(dl)))
    assert err[1] < err[0] / 5 and err[1] < 1e-4, err


def test_history_prefixes_reuse_the_last_step_bit_for_bit():
    """FrontHistory.prefixes reads each piece's t_old half from the step accepted before
    (step_prefixes_from): the prefixes must equal step_prefixes' exactly (array_equal, not a
    tolerance: the cache only skips recomputing the same floating-point values), whether the
    front advanced, stood still or tried several steps before one was accepted."""
    from solver.leakoff import step_prefixes
    rng = np.random.default_rng(7)
    h = FrontHistory()
    t, l = 0.0, 1.0
    for k in range(60):
        X, T0, m = h.arrays()
        for dt in rng.uniform(1e-4, 1e-2, 3):           # steps tried, the last one accepted
            D = h.prefixes(t, dt)
            assert np.array_equal(D, step_prefixes(X, T0, m, t, dt))
        l_new = l * (1.0 + (0.0 if k % 7 == 3 else rng.uniform(0.0, 0.02)))
        h.advance(l, t, l_new, t + dt)
        h.keep(t + dt, dt)
        t, l = t + dt, l_new
        assert h._S_t == t and h._S.size == m - 1       # the halves kept are the next step's
    assert h.m > 40


def test_tiny_tip_cells_lose_without_round_off_noise():
    """The loss of each graded cell (down to 1e-7 l) over a step of 1e-9, against adaptive
    quadrature of Carter's increment in its cancellation-free form dt / ((t_new - t0)^1/2 +
    (t_old - t0)^1/2) over the cell: 1e-9 relative (quad's tolerance 1e-12). A difference of
    two exposure integrals from x = 0 (of order x t^1/2) is wrong here by up to ~1e-3 on the
    smallest cells; it stalled Newton (README "A known limit")."""
    X, T0, xi_f = _graded_history(np.random.default_rng(5))
    m, C0, t_old, dt = X.size, 160.0, float(T0[-1]) + 1e-3, 1e-9
    l = float(X[-1])                      # a front at rest
    loss = carter_losses(l * xi_f, X, T0, m, l, t_old, l, dt, C0)

    def rate(x):
        t0 = _t0(x, X, T0)
        return dt / (math.sqrt(t_old + dt - t0) + math.sqrt(t_old - t0))

    for i in range(xi_f.size - 1):
        a, b = l * xi_f[i], l * xi_f[i + 1]
        ref = 2 * C0 * quad(rate, a, b, points=[p for p in X if a < p < b] or None,
                            epsabs=0.0, epsrel=1e-12, limit=200)[0]
        assert loss[i] == pytest.approx(ref, rel=1e-9), i


def test_extreme_tip_grading_with_leakoff_starts_the_front():
    """table2-midplug on 24 + 26 tip cells at r = 1.5 (smallest 1e-6 l) through the front's
    start at 0.0038 T*, where the step used to collapse (status FAILED): it now succeeds with
    the volume balance to 1e-10."""
    from phasemap import cases
    prm = cases.physical("table2-midplug").dimensionless()
    r = simulate(prm, Options(n=24, n_tip=26, tip_ratio=1.5, t_end=0.0042))
    assert r.status == SUCCESS, r.message
    assert r.t[-1] == pytest.approx(0.0042, rel=1e-12)
    assert any(e["kind"] == "propagation" for e in r.events)
    assert r.mass_error < 1e-10


@pytest.mark.parametrize("mesh", ["bounded", "fixed"])
@pytest.mark.parametrize("inlet", ["pressure", "rate"])
def test_volume_balance_with_leakoff(mesh, inlet):
    """injected = stored + leaked to 1e-10 of the injected volume (the balance telescopes, so
    only the Newton tolerance 1e-11 is left), and the loss is a real part of it."""
    prm = Dimensionless(K0=1.5, inlet=inlet, Q=0.5 if inlet == "rate" else 0.0, C0=0.05)
    kw = dict(n=24) if mesh == "bounded" else dict(mesh="fixed", dx=0.1)
    r = simulate(prm, Options(start="griffith", l_end=3.0, t_end=50.0, **kw))
    assert r.success, r.message
    assert r.leaked > 1e-3 * r.injected
    assert r.mass_error < 1e-10
    assert 0.0 < r.efficiency < 1.0


@pytest.mark.parametrize("mesh", ["bounded", "fixed"])
@pytest.mark.parametrize("inlet", ["pressure", "rate", "pump"])
def test_leaked_volume_is_carters_law_over_the_front_history(mesh, inlet):
    """The leak-off of a whole run is Carter's law over the run's own front path: summed over
    the steps, each step's exact increments telescope to 2 C0 int_0^l (t_end - t0(x))^{1/2} dx
    per wing (module docstring of solver.leakoff), with t0 rebuilt from the recorded (t, l)
    of every step (solver.leakoff.carter_volume). No floor is reached on this run (floor_source = 0), so the identity is
    exact but for the round-off of the sum, ~steps x 1e-16: tolerance 1e-12. On the paper's
    fixed elements (dt the unknown) the history's share once used the first guess of dt, off
    by 1.2 % (pressure) and 15 % (rate) here; the volume balance did not see it. "pump": the
    pressure inlet with a pump limit that switches it during the run."""
    prm = (Dimensionless(K0=1.5, C0=0.05, Qmax=0.3) if inlet == "pump" else
           Dimensionless(K0=1.5, inlet=inlet, Q=0.5 if inlet == "rate" else 0.0, C0=0.05))
    kw = dict(n=24) if mesh == "bounded" else dict(mesh="fixed", dx=0.1)
    r = simulate(prm, Options(start="griffith", l_end=3.0, t_end=50.0, **kw))
    assert r.success, r.message
    assert r.floor_source == 0.0 and r.leak_withheld == 0.0     # no cell dried
    assert (inlet == "pump") == any(e["kind"] == "pump_limit" for e in r.events)
    assert len(r.t) == r.n_steps + 1              # every step recorded: the whole front path
    carter = carter_volume(r.t, r.l, prm.C0)
    assert r.leaked == pytest.approx(2.0 * carter, rel=1e-12)    # both wings


@pytest.mark.parametrize("mesh", ["bounded", "fixed"])
def test_what_the_floor_withheld_closes_carters_law(mesh):
    """From the closed start, the initial crack's walls ask for more fluid than it holds: cells
    dry to their floor and leak less than Carter's law (leak_withheld > 0, here about half).
    What left the walls, with the withheld volume put back and the floor's added fluid taken
    out, is still Carter's law over the front path, to the round-off of the sums (1e-12)."""
    prm = Dimensionless(K0=1.5, C0=0.05)
    kw = dict(n=24) if mesh == "bounded" else dict(mesh="fixed", dx=0.1)
    r = simulate(prm, Options(start="closed", l_end=3.0, t_end=50.0, **kw))
    assert r.success, r.message
    carter = 2.0 * carter_volume(r.t, r.l, prm.C0)
    assert r.leak_withheld > 0.1 * carter
    assert r.leaked - r.floor_source + r.leak_withheld == pytest.approx(carter, rel=1e-12)


def test_particle_mass_with_leakoff():
    """Particles do not leak: what entered is in the fracture, to round-off (1e-12)."""
    prm = Dimensionless(K0=5.55, A0=12.32, Phi=0.2, C0=0.03)
    r = simulate(prm, Options(n=16, n_tip=4, start="griffith", l_end=40.0))   # entry at ~22 l0
    assert r.success, r.message
    assert r.particles_injected > 0.0
    assert r.particle_mass_error < 1e-12
    assert r.mass_error < 1e-10


def test_ray_is_one_dimensionless_run():
    """Two physical sets with the same (K0, lam, Phi, Cn, Qn): the same dimensionless inputs
    (1e-12) and, simulated from the SI sets themselves, the same run (the same steps; l to
    1e-12, measured 3e-14 on one machine and 4.3e-13 on another; w(0) to 1e-11, the size of
    Newton's tolerance newton_tol on each step's scaled residual: K0, A0 differ in their last
    digits, so the two runs' iterates stop at different points inside it. Measured: median
    8e-15 over the 704 records, at most 8e-14 on one machine and 2.3e-12 at a single step on
    another, whose OpenBLAS picks other kernels, hence another summation order, at run time)."""
    a = Physical(**TABLE5, a=1.183e-4, Phi=0.2, CL=2e-7, Qmax=1e-3)
    # the same groups from other rock, fluid and wellbore values: scale E', mu' and P_w, then
    # pick KIc, a, CL, Qmax and l0 that restore K0, A0, C0 and Qmax in solver units
    s = 1.7
    b0 = Physical(E=a.E * s, nu=a.nu, KIc=a.KIc, mu=a.mu * 3.0, Pw=a.Pw * s, l0=a.l0 * 2.0)
    K = a.dimensionless().K0 * b0.Pw * math.sqrt(b0.l0) / (4 * math.sqrt(2 / math.pi))
    ab = a.dimensionless().A0 * b0.Pw * b0.l0 / b0.Ep
    CL = a.C0 * b0.Pw * b0.l0 / (2 * b0.Ep * math.sqrt(b0.T_star))
    Qmax = 2 * a.dimensionless().Qmax * b0.Q_scale
    b = Physical(E=b0.E, nu=b0.nu, KIc=K, mu=b0.mu, Pw=b0.Pw, l0=b0.l0, a=ab, Phi=0.2, CL=CL,
                 Qmax=Qmax)
    da, db = a.dimensionless(), b.dimensionless()
    for k in ("K0", "A0", "C0", "Qmax"):
        assert getattr(db, k) == pytest.approx(getattr(da, k), rel=1e-12)
    assert (a.groups()["Cn"], a.groups()["Qn"]) == pytest.approx((b.groups()["Cn"],
                                                                  b.groups()["Qn"]), rel=1e-12)
    opt = Options(n=12, n_tip=2, start="griffith", l_end=4.0)
    ra, rb = simulate(a, opt), simulate(b, opt)
    assert ra.n_steps == rb.n_steps
    np.testing.assert_allclose(rb.l, ra.l, rtol=1e-12)
    np.testing.assert_allclose(rb.w0, ra.w0, rtol=opt.newton_tol)
    # and a ray's own constructor gives that run (to round-off: from_ray rebuilds A0, C0, Qmax)
    rr = simulate(Dimensionless.from_ray(da.K0, da.lam, 0.2, da.Cn, da.Qn), opt)
    assert rr.n_steps == ra.n_steps
    np.testing.assert_allclose(rr.l, ra.l, rtol=1e-12)


def test_pump_limit_switches_and_holds_the_inflow():
    """Under a pump limit the inflow never exceeds Qmax (to the Newton tolerance), the switch is
    an event, and with the inflow capped p(0) < P_w."""
    free = simulate(Dimensionless(K0=1.5), Options(n=16, start="griffith", l_end=3.0))
    Qmax = 0.5 * float(np.max(free.q0[1:])) / 2.0          # per wing, half the free peak
    r = simulate(Dimensionless(K0=1.5, Qmax=Qmax), Options(n=16, start="griffith", l_end=3.0,
                                                           t_end=20.0))
    assert r.success, r.message
    on = [e for e in r.events if e["kind"] == "pump_limit"]
    assert on and on[0]["on"] is True
    assert np.max(r.q0[1:]) <= 2.0 * Qmax * (1 + 1e-9)
    capped = np.isclose(r.q0, 2.0 * Qmax, rtol=1e-12)
    assert capped.any() and np.all(r.p0[capped] <= 1.0 + 1e-9)
    assert r.mass_error < 1e-10


@pytest.mark.parametrize("kw, name", [(dict(CL=-1e-6), "CL"), (dict(CL=float("nan")), "CL"),
                                      (dict(Qmax=0.0), "Qmax"), (dict(Qmax=float("nan")), "Qmax"),
                                      (dict(Qmax=1e-3, inlet="rate", Q0=1e-4), "Qmax")])
def test_bad_leakoff_inputs_name_the_parameter(kw, name):
    with pytest.raises(InputError) as e:
        Physical(**TABLE5, **kw)
    assert e.value.param == name


TABLE2 = dict(E=30e9, nu=0.35, KIc=1e6, mu=0.01, Pw=1e6, l0=0.5, inlet="rate", Q0=5e-4)


def _kgd_leak(CL, t_end, n=24):
    ph = Physical(**TABLE2, CL=CL)
    r = simulate(ph, Options(n=n, t_end=t_end / ph.T_star))          # the closed start
    assert r.success, r.message
    return ph, r


def test_kgd_with_leakoff_starts_as_table2():
    """Early on, while the efficiency is still ~1, leak-off changes nothing to first order: at
    10 s with C_L = 1e-7 m/s^0.5 (efficiency 0.998) l, w(0) lie within 1.5 (1 - efficiency)
    + 0.1 % of the no-leak-off self-similar solution of table 2 (the 0.1 % is the solver's
    measured accuracy on table 2, the rest the first-order volume deficit). That alone cannot
    tell leak-off from none (the mesh's own error is of the deficit's size), so the same run
    without leak-off on the same mesh takes the mesh error out: the stored volume ~ l w(0) at a
    nearly unchanged profile shape, so dl/l + dw(0)/w(0) = -(1 - efficiency) to first order,
    required within 10 % (measured -1.02 (1 - efficiency): the shape's own change is second
    order), with both l and w(0) below the run without leak-off."""
    from solver.reference import kgd_solution
    ph, r = _kgd_leak(1e-7, 10.0)
    _, r0 = _kgd_leak(0.0, 10.0)
    lr, wr, _pr = kgd_solution(10.0, ph.Ep, ph.mup, ph.Kp, ph.Q0)
    deficit = 1.0 - r.efficiency
    assert 0.0 < deficit < 0.02
    assert abs(r.l[-1] * ph.l0 / lr - 1.0) < 1.5 * deficit + 1e-3
    assert abs(r.w0[-1] * ph.W_scale / wr - 1.0) < 1.5 * deficit + 1e-3
    dl, dw = r.l[-1] / r0.l[-1] - 1.0, r.w0[-1] / r0.w0[-1] - 1.0
    assert dl < 0.0 and dw < 0.0
    assert (dl + dw) / -deficit == pytest.approx(1.0, abs=0.1)


def test_kgd_tends_to_the_leakoff_vertex():
    """Late, leak-off dominates: the global balance Q0 t = stored + pi C' l t^{1/2} (Carter over
    an exposure history t0 = t (x/l)^2) gives l_mt = Q0 t^{1/2}/(pi C'). The shortfall of l
    below l_mt is the stored fraction (efficiency eta) to first order; the rest is the
    exposure history, which lags the t^{1/2} law by a relative O(eta) too, so the shortfall is
    c eta with c constant to first order: measured 0.101 at eta = 0.111 and 0.074 at eta =
    0.082 (500 and 2000 s), c = 0.91 at both; required 0.8 eta <= 1 - l/l_mt <= eta at each time
    and the two c within 5 % of each other (the first-order law), eta falling."""
    shortfall, eta = [], []
    for t_end in (500.0, 2000.0):
        ph, r = _kgd_leak(1e-4, t_end)
        l_mt = ph.Q0 * np.sqrt(t_end) / (np.pi * ph.Cp)
        shortfall.append(1.0 - r.l[-1] * ph.l0 / l_mt)
        eta.append(r.efficiency)
        assert r.mass_error < 1e-10
    assert eta[1] < eta[0] < 0.2
    c = [s / e for s, e in zip(shortfall, eta)]
    assert all(0.8 <= ci <= 1.0 for ci in c), c
    assert c[1] == pytest.approx(c[0], rel=0.05)
    assert shortfall[1] < shortfall[0]


def test_step_changes_measures_thin_cells_against_a_share_of_the_widest():
    """The step controller's opening change (flow.step_changes): relative per cell without
    leak-off (thin_share = 0); with it, a cell thinner than DW_THIN of the widest counts its
    change against that share, so a cell leak-off drains to its floor no longer sets the step
    (README "Speed"), while a cell above the share is measured as before."""
    from solver.flow import DW_THIN, step_changes
    w = np.array([2.0, 0.5, 1e-5])
    loss = np.array([1e-3, -2e-4, 0.0])
    w_new = np.array([2.0, 0.5, 0.9e-5])                 # the thin cell loses 10 %
    dw, leaked, supplied = step_changes(w_new, w, loss, 0.0)
    assert dw == pytest.approx(0.1, rel=1e-12)
    assert (leaked, supplied) == (1e-3, 2e-4)
    dw, _, _ = step_changes(w_new, w, loss, DW_THIN)
    assert dw == pytest.approx(1e-6 / (DW_THIN * 2.0), rel=1e-12)
    w_new = np.array([2.0, 0.45, 1e-5])                  # a cell above the share: 10 % as before
    assert step_changes(w_new, w, loss, DW_THIN)[0] == pytest.approx(0.1, rel=1e-12)
