"""The solver core against analytic and self-similar solutions (issue: solver core, §5-§6.1).

Errors are measured at the stated resolutions (the figures in each docstring); where a test
compares with a reference it states the error it measured at that n and allows a margin of
about 1.5x over it, so the test fails on a regression but not on the last digit.
"""
import math

import numpy as np
import pytest

from solver.params import K_STATIC, Dimensionless, Physical
from solver.reference import exponential_growth, kgd_solution
from solver.simulate import STATIC, SUCCESS, Options, simulate

TABLE2 = dict(E=30e9, nu=0.35, KIc=1e6, mu=0.01, Pw=1e6, l0=0.5, inlet="rate", Q0=5e-4)
TABLE4 = dict(E=50e9, nu=0.2, KIc=2.4e6, mu=0.05, Pw=16e6, l0=0.1)
C_EXP = exponential_growth()[0]          # 3.579107 (solver.reference, relative error ~2e-6)


def exponential_rate(n, growth):
    """d ln l / d tau over l = 100 .. 1000 l0 with (vanishing) toughness K0 = 0."""
    r = simulate(Dimensionless(K0=0.0), Options(n=n, growth=growth, start="griffith", l_end=1e3))
    assert r.status == SUCCESS
    i = np.searchsorted(r.l, 100.0)
    return math.log(r.l[-1] / r.l[i]) / (r.t[-1] - r.t[i]), r


@pytest.fixture(scope="module")
def exp_ladder():
    """Rates for n = 24, 48, 96, each extrapolated to dt -> 0 from growth 0.004 and 0.002
    (backward Euler is first order in dt)."""
    out = {}
    for n in (24, 48, 96):
        c1, _ = exponential_rate(n, 0.004)
        c2, r = exponential_rate(n, 0.002)
        out[n] = (2.0 * c2 - c1, r)
    return out


def test_exponential_growth_rate(exp_ladder):
    """Zero toughness, constant inlet pressure: l grows exactly like exp(c t/T*), c = 3.579107.
    Measured errors of c (dt -> 0): +0.12 % (n=24), +0.16 % (48), +0.15 % (96). Without the
    viscous-tip cell shapes they were -1.17 / -0.85 / -0.61 % (order 0.5). The remaining
    plateau is the next-order term of the tip asymptote inside the tip cell. Required: |error|
    < 0.25 % at every n."""
    for n, (c, _) in exp_ladder.items():
        assert abs(c / C_EXP - 1.0) < 2.5e-3, (n, c)


def test_exponential_profile_is_self_similar(exp_ladder):
    """w(0)/l -> Omega(0) = 3.2903 and the profile w/l against the cell means of Omega(xi) at
    n = 96, l = 1000 l0: measured largest deviation 0.098 % of Omega(0) (0.12 % at n = 48) and
    w(0)/l -0.069 %; required 0.15 % and 0.1 % (the file's 1.5x margin)."""
    from solver.reference import exponential_profile
    _, r = exp_ladder[96]
    l = r.l[-1]
    xi_f = np.linspace(0.0, 1.0, r.w.size + 1)
    means = np.array([np.mean(exponential_profile(np.linspace(a, b, 201)[1:-1])[0])
                      for a, b in zip(xi_f[:-1], xi_f[1:])])
    dev = np.max(np.abs(r.w / l - means)) / means[0]
    assert dev < 1.5e-3
    assert abs(r.w0[-1] / l / means[0] - 1.0) < 1e-3


def test_kgd_constant_rate_against_self_similar_solution():
    """Table 2 (K_m = 0.456), l0 = 0.5 m closed at t = 0, constant total rate Q0: at t = 10,
    50, 100 s, l, w(0), p(0) against solver.reference.kgd_solution (an independent enriched
    collocation solution, ~1e-5 accurate). Measured at n = 48 (largest over the three times):
    l +0.039 %, w(0) -0.024 %, p(0) -0.012 %; required 0.1 % each (the same at n = 24, +0.043 %
    in l: the error is the tip asymptote's next term, not the mesh). The start is forgotten by
    t = 10 s."""
    ph = Physical(**TABLE2)
    ts = np.array([10.0, 50.0, 100.0])
    lr, wr, pr = kgd_solution(ts, ph.Ep, ph.mup, ph.Kp, ph.Q0)
    r = simulate(ph, Options(n=48, t_end=100.0 / ph.T_star))
    assert r.status == SUCCESS
    t = r.t * ph.T_star
    l = np.interp(ts, t, r.l) * ph.l0
    w0 = np.interp(ts, t, r.w0) * ph.W_scale
    p0 = np.interp(ts, t, r.p0) * ph.Pw
    assert np.all(np.abs(l / lr - 1) < 1e-3)
    assert np.all(np.abs(w0 / wr - 1) < 1e-3)
    assert np.all(np.abs(p0 / pr - 1) < 1e-3)


def test_kgd_coarse_mesh():
    """The same table 2 run on 24 cells: l, w(0), p(0) at 100 s within 0.1 % (measured
    +0.03 %, -0.03 %, +0.01 %)."""
    ph = Physical(**TABLE2)
    lr, wr, pr = kgd_solution(100.0, ph.Ep, ph.mup, ph.Kp, ph.Q0)
    r = simulate(ph, Options(n=24, t_end=100.0 / ph.T_star))
    assert abs(r.l[-1] * ph.l0 / lr - 1) < 1e-3
    assert abs(r.w0[-1] * ph.W_scale / wr - 1) < 1e-3
    assert abs(r.p0[-1] * ph.Pw / pr - 1) < 1e-3


def test_toughness_to_viscosity_transition():
    """Clean fluid from l0/L_k = 1.04/32 (table 5's start, K0 = 5.55) to K = 0.2: the growth
    rate must rise monotonically toward the zero-toughness rate of the same mesh (a
    square-root-only tip collapses here). Measured rate/c0: 0.997 at K = 1, 0.9999 at 0.3;
    required >= 0.99 at K <= 1 and within 0.2 % at K = 0.2."""
    K0 = math.sqrt(32 / 1.04)
    n = 48
    r = simulate(Dimensionless(K0=K0), Options(n=n, growth=0.004, start="griffith",
                                               l_end=(K0 / 0.2) ** 2 * 1.01))
    c0, _ = exponential_rate(n, 0.004)
    rate = np.gradient(np.log(r.l), r.t)
    K = K0 / np.sqrt(r.l)

    def rate_at(k):
        j = np.argmin(np.abs(K - k))
        return np.mean(rate[max(j - 20, 0): j + 20]) / c0

    ladder = [rate_at(k) for k in (3.0, 2.0, 1.0, 0.5, 0.3, 0.2)]
    assert all(a < b + 1e-4 for a, b in zip(ladder, ladder[1:])), ladder
    assert ladder[2] > 0.99
    assert abs(ladder[-1] - 1.0) < 2e-3


@pytest.mark.parametrize("mesh", ["bounded", "fixed"])
@pytest.mark.parametrize("start", ["closed", "griffith"])
def test_mass_balance(mesh, start):
    """Injected volume equals fracture volume to 1e-10 relative, the leak-off balance's
    tolerance (the ALE balance telescopes; measured 1e-14 to 2e-13 on the four runs: the
    Newton tolerance, not a discretisation error)."""
    opt = Options(mesh=mesh, n=32, dx=0.1, start=start, l_end=5.0, closed_eps=1e-2)
    r = simulate(Physical(**TABLE4), opt)
    assert r.status == SUCCESS
    assert r.mass_error < 1e-10


def test_fixed_elements_start_from_the_closed_crack_at_zero_toughness():
    """At K0 = 0 the closed crack's tip is past the threshold from the first step, but holds
    no fluid to open an element with: the one-element advance fails until the crack fills,
    and each failure falls back to a time step. Before 2026-12-24 that fallback also halved
    the step, every step, so dt stayed ~1e-7 and the run spent its budget at l = l0 (found by
    phasemap stress on the fixed elements). Now it reaches l_end, its mass balanced to 1e-10,
    at the time K0 = 0.05 takes to within 2 % (K0 -> 0 is continuous: measured 0.75 %)."""
    opt = Options(mesh="fixed", dx=0.1, l_end=2.0, t_end=5.0, start="closed", max_steps=3000)
    r = simulate(Dimensionless(K0=0.0), opt)
    assert r.status == SUCCESS and r.l[-1] >= 2.0
    assert r.mass_error < 1e-10
    ref = simulate(Dimensionless(K0=0.05), opt)
    assert ref.status == SUCCESS and ref.fallbacks == 0
    assert r.t[-1] == pytest.approx(ref.t[-1], rel=0.02)


def test_fixed_mesh_converges_to_the_bounded_mesh():
    """Table 4 to 5 l0: the time to reach l = 5 l0 on the paper's fixed elements converges, at
    a steady rate, to the bounded mesh's (n = 96, growth 0.2 %: it agrees with itself to
    0.05 % over n = 24-96).

    Measured at dx = 0.2 / 0.1 / 0.05 / 0.025 l0: 10.9 / 6.9 / 4.4 / 2.7 % early, successive
    error ratios 1.58 / 1.59 / 1.60, i.e. order 2/3 (the implicit step alone would give 1;
    where the 2/3 comes from is not established). Early, because one element per
    step is a growth of 1-20 % per implicit step; the bounded mesh stepped at 5 % growth is
    3.3 % early too. Richardson
    extrapolation with the observed p lands 0.3 % from the bounded value (0.08 % one level
    finer), so 1 % is the tolerance; p must lie in (0.4, 1.2), a rate, not a fitted number."""
    b = simulate(Physical(**TABLE4), Options(n=96, start="griffith", l_end=5.0, growth=0.002))
    tb = np.interp(5.0, b.l, b.t)
    t = []
    for dx in (0.2, 0.1, 0.05):
        a = simulate(Physical(**TABLE4), Options(mesh="fixed", dx=dx, start="griffith", l_end=5.0))
        assert a.status == SUCCESS and a.fallbacks == 0     # every one-element advance converged
        t.append(np.interp(5.0, a.l, a.t))
    ratio = (t[0] - t[1]) / (t[1] - t[2])
    p = np.log2(ratio)
    assert 0.4 < p < 1.2
    t_extrapolated = t[2] - (t[1] - t[2]) / (ratio - 1.0)
    assert abs(t_extrapolated / tb - 1.0) < 0.01


def test_fig6_mesh_study_on_fixed_elements():
    """Fig. 6's case (table 3, Pw = 2 MPa, a = 0.01 mm, Griffith start) on the paper's elements
    0.02 / 0.01 / 0.005 m: every one-element advance converges (the run once stalled at
    dx = 0.005 m, 200000 steps without advancing), and l(70.1 s) converges onto the bounded
    mesh's. Measured 1.011 / 0.889 / 0.825 m (differences 0.122, 0.065: ratio 1.89), Richardson
    0.752 m against the bounded 0.741 m (n = 48 + 16; 24 + 8 is 0.8 % off it). Required: the
    difference ratio in (1.4, 2.6), i.e. order 0.5-1.4, and the extrapolation within 3 % of the
    bounded value (1.5 % measured; the three-level extrapolation with its own observed order
    carries a next-order error, and the reference its 0.5 % (Richardson on the bounded
    ladder))."""
    from phasemap.cases import get, physical
    ph = physical("fig6-mesh")
    T = get("fig6-mesh")["t_end"] / ph.T_star
    l70 = []
    for dx in (0.02, 0.01, 0.005):
        r = simulate(ph, Options(mesh="fixed", dx=dx / ph.l0, start="griffith", t_end=1.05 * T))
        assert r.status == SUCCESS and r.n_steps < 500 and r.fallbacks == 0
        l70.append(np.interp(T, r.t, r.l))
    b = simulate(ph, Options(n=48, n_tip=16, start="griffith", t_end=T))
    ratio = (l70[0] - l70[1]) / (l70[1] - l70[2])
    assert 1.4 < ratio < 2.6
    l_extrapolated = l70[2] - (l70[1] - l70[2]) / (ratio - 1.0)
    assert abs(l_extrapolated / b.l[-1] - 1.0) < 0.03


def test_static_regime_needs_no_time_stepping():
    """K0 >= 4 sqrt 2: Griffith solution (6.1-6.2) returned at once."""
    r = simulate(Dimensionless(K0=K_STATIC * 1.0001), Options(l_end=10.0))
    assert r.status == STATIC and r.n_steps == 0 and r.regime == "O"
    assert r.w0[0] == pytest.approx(4.0)


def test_dimensionless_invariance():
    """Two physical parameter sets with the same K0 give the same dimensionless run, bit for bit."""
    a = Physical(**TABLE4)
    b = Physical(E=70e9, nu=0.3, KIc=2.4e6 * 4, mu=0.3, Pw=32e6, l0=0.4)
    assert a.dimensionless().K0 == b.dimensionless().K0
    ra = simulate(a, Options(n=24, l_end=3.0))
    rb = simulate(b, Options(n=24, l_end=3.0))
    assert np.array_equal(ra.l, rb.l) and np.array_equal(ra.t, rb.t)


def test_arrest_and_restart_under_pressure_inlet():
    """A closed crack under a pressure inlet (table 4) starts at once, is arrested (K_I < K_Ic)
    while the pressure spreads into it, and restarts: the events are propagation, arrest,
    propagation in that order and at increasing times (measured 5.5e-6, 1.0e-5, 0.63 T*), the
    run reaches l_end, and l never decreases."""
    r = simulate(Physical(**TABLE4), Options(n=24, l_end=2.0, closed_eps=1e-2))
    assert r.status == SUCCESS
    kinds = [e["kind"] for e in r.events if e["kind"] in ("propagation", "arrest")]
    times = [e["t"] for e in r.events if e["kind"] in ("propagation", "arrest")]
    assert kinds[:3] == ["propagation", "arrest", "propagation"], kinds
    assert 0.0 < times[0] < times[1] < times[2]
    assert r.l[-1] >= 2.0
    assert np.all(np.diff(r.l) >= 0)


def test_tip_graded_mesh():
    """The bounded mesh with n_tip cells shrinking toward the front (for the blocked zone behind
    the tip): faces increase to 1, the last cell is ratio^-n_tip of a uniform one, and the
    zero-toughness growth rate stays as accurate (measured +0.39 % at growth 0.004 with 16 tip
    cells against +0.47 % uniform; required < 0.6 %)."""
    from solver.simulate import tip_graded_faces
    f = tip_graded_faces(48, 16, 1.5)
    assert f[0] == 0.0 and f[-1] == pytest.approx(1.0) and np.all(np.diff(f) > 0)
    d = np.diff(f)
    assert d[-1] / d[0] == pytest.approx(1.5 ** -16)
    r = simulate(Dimensionless(K0=0.0), Options(n=48, n_tip=16, growth=0.004, start="griffith",
                                                l_end=1e3))
    i = np.searchsorted(r.l, 100.0)
    c = math.log(r.l[-1] / r.l[i]) / (r.t[-1] - r.t[i])
    assert abs(c / C_EXP - 1.0) < 6e-3


def test_fig6_panels_are_drawn(tmp_path):
    """`phasemap convergence` draws the paper's fig. 6 panels from its fig6 runs (plumbing: one
    fixed and one bounded run, a PNG written, finite rows against the finest run)."""
    from phasemap.convergence import fig6_rows
    png = tmp_path / "fig6.png"
    rows = fig6_rows(dxs=(0.02,), ladder=((12, 4),), plot_path=png)
    assert png.stat().st_size > 10_000
    assert len(rows) == 4 and all(np.isfinite(r[3]) and r[3] > 0 for r in rows)
