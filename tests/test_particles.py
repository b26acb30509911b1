"""Particles coupled to the fracture: conservation, bounds, entry, invariance."""
import numpy as np
import pytest

from solver.params import Dimensionless, Physical
from solver.reference import exponential_Omega0
from solver.simulate import SUCCESS, Options, simulate

TABLE5 = dict(E=20e9, nu=0.2, KIc=1.1e6, mu=0.05, Pw=2e6, l0=0.1, a=1.183e-4, Phi=0.2)


@pytest.fixture(scope="module")
def table5_run():
    ph = Physical(**TABLE5)
    return ph, simulate(ph, Options(n=48, start="griffith", t_end=80.0 / ph.T_star))


def test_particle_mass_balance(table5_run):
    """Particles injected = particles in the fracture to 1e-12 relative (measured 1e-15: the
    update is conservative face by face, so round-off), and the fluid balance to 1e-10
    (measured 4e-12, the Newton tolerance)."""
    ph, r = table5_run
    assert r.status == SUCCESS
    assert r.particles_injected > 0
    assert r.particle_mass_error < 1e-12
    assert r.mass_error < 1e-10


def test_concentration_bounds(table5_run):
    """0 <= phibar <= 1 at every sub-step, by construction (Godunov inlet and faces)."""
    _, r = table5_run
    assert r.phib.min() >= 0.0
    assert r.phib_max <= 1.0


def test_entry_when_the_mouth_reaches_six_radii(table5_run):
    """With inlet blocking, particles enter when w(0) = 6a (eq. 2.7). In the viscous regime
    w(0) = Omega(0) P_w l / E' with Omega(0) = 3.2903 (the exponential self-similar solution),
    so l_entry / L_a = 6 / Omega(0) = 1.824 (the paper's 1.875 corresponds to Omega(0) = 3.2).
    Measured 1.8186 at n = 48, 0.27 % below (K = 0.58 at entry: near the viscous limit, not at
    it, and the mesh's own error in the exponential rate is 0.16 %, tests/test_validation.py);
    required within 0.5 %."""
    ph, r = table5_run
    e = r.event("entry")
    assert e is not None
    ratio = e["l"] * ph.l0 / ph.L_a
    assert ratio == pytest.approx(6.0 / exponential_Omega0(), rel=5e-3)


def test_no_particle_work_before_entry():
    """The H-regime part of a run does no transport at all (no sub-steps before entry)."""
    ph = Physical(**TABLE5)
    r = simulate(ph, Options(n=24, start="griffith", t_end=30.0 / ph.T_star))
    assert r.event("entry") is None and r.substeps == 0 and r.regime == "H"


def test_dimensionless_invariance_with_particles():
    """Two SI sets with the same (K0, A0, Phi) give the same run in T* and l0, to round-off
    (K0 and A0 differ in their last digits, so not bit for bit): the entry time to 1e-12, the
    final concentrations to 1e-10."""
    a = Physical(**TABLE5)
    b = Physical(E=40e9 * (1 - 0.3 ** 2) / (1 - 0.2 ** 2), nu=0.3, KIc=1.1e6 * 2 * 2 ** 0.5,
                 mu=0.2, Pw=4e6, l0=0.2, a=1.183e-4 * 2 * 0.5 * 2, Phi=0.2)
    da, db = a.dimensionless(), b.dimensionless()
    assert da.K0 == pytest.approx(db.K0, rel=1e-13) and da.A0 == pytest.approx(db.A0, rel=1e-13)
    ra = simulate(a, Options(n=24, start="griffith", t_end=2.0))
    rb = simulate(b, Options(n=24, start="griffith", t_end=2.0))
    assert ra.n_steps == rb.n_steps
    assert ra.event("entry")["t"] == pytest.approx(rb.event("entry")["t"], rel=1e-12)
    assert np.allclose(ra.phib, rb.phib, rtol=1e-10, atol=1e-14)


def test_profiles_only_at_requested_times():
    """Profiles are kept at the requested times only (the run lands on them exactly)."""
    ph = Physical(**TABLE5)
    r = simulate(ph, Options(n=24, start="griffith", t_end=1.5, profile_times=(0.5, 1.0)))
    assert [p["t"] for p in r.profiles] == pytest.approx([0.5, 1.0], rel=1e-9)
    assert all(p["w"].size == 24 and np.all(p["w"] > 0) for p in r.profiles)
    assert simulate(ph, Options(n=24, start="griffith", t_end=0.5)).profiles == []


@pytest.fixture(scope="module")
def plugging_runs():
    """Runs that plug: a Godunov entry plug (a dense slurry, Phi = 0.99, far past threshold:
    phasemap stress case #60) and the donor-cell reading of table 5 (a tip plug, README)."""
    entry = simulate(Dimensionless(K0=0.1262789179401319, A0=0.05481467450925798,
                                   Phi=0.9897146955263355),
                     Options(n=14, n_tip=4, l_end=1.346151, t_end=10.958012))
    ph = Physical(**TABLE5)
    tip = simulate(ph, Options(n=24, n_tip=8, start="griffith", transport="donor",
                               blocking_at="upwind", t_end=150.0 / ph.T_star, l_end=2000.0))
    return entry, tip


def test_particle_mass_over_whole_plugging_runs(plugging_runs):
    """Injected = in the fracture to 1e-12 relative (round-off) over runs that go through their
    plug (the Godunov one goes on past it to its end; the compaction flux returns what a
    squeezed inlet cell cannot hold to the wellbore and counts it). Fluid mass to 1e-10 (the
    Newton tolerance)."""
    for r in plugging_runs:
        assert r.plug in ("entry", "tip")
        assert r.particle_mass_error < 1e-12, r.particle_mass_error
        assert r.mass_error < 1e-10, r.mass_error


def test_plug_event_kind_place_and_states(plugging_runs):
    """The plug event carries t, l, x and its kind from its place: entry in the inner half of
    the wing, tip otherwise; the states along the run switch to the plugged code at t_plug."""
    from sweeps.rays import STATE_CODES, _states
    for r, kind in zip(plugging_runs, ("entry", "tip")):
        p = r.event("plug")
        assert p["where"] == kind and r.plug == kind
        assert (p["x"] < 0.5 * p["l"]) == (kind == "entry")
        s = _states(r)
        assert np.all(s[r.t >= p["t"]] == STATE_CODES[kind + "_plugged"])
        assert np.all(s[r.t < p["t"]] != STATE_CODES[kind + "_plugged"])
    assert plugging_runs[0].phib_max <= 1.0                 # Godunov: bounded by construction


def test_plug_is_dimensionless_invariant():
    """Two physical sets with the same (K0, lam, Phi): the same plug kind, and t_plug/T* and
    l_plug/L_k equal to round-off (1e-9 asked, measured 1.4e-13 and 2.4e-13: the solver works in
    these variables and the two sets differ only in the last digits of K0, A0; the issue asks
    1 %)."""
    a = Physical(**TABLE5)
    b = Physical(E=40e9 * (1 - 0.3 ** 2) / (1 - 0.2 ** 2), nu=0.3, KIc=1.1e6 * 2 * 2 ** 0.5,
                 mu=0.2, Pw=4e6, l0=0.2, a=1.183e-4 * 2, Phi=0.2)
    assert a.dimensionless().lam == pytest.approx(b.dimensionless().lam, rel=1e-12)
    out = []
    for ph in (a, b):
        r = simulate(ph, Options(n=16, n_tip=4, start="griffith", transport="donor",
                                 blocking_at="upwind", t_end=150.0 / ph.T_star, l_end=2000.0,
                                 stop_at_plug=True))
        p = r.event("plug")
        assert p is not None
        out.append((p["where"], p["t"], p["l"] * ph.l0 / ph.L_k))
    assert out[0][0] == out[1][0]
    assert out[0][1] == pytest.approx(out[1][1], rel=1e-9)
    assert out[0][2] == pytest.approx(out[1][2], rel=1e-9)


def _co_moving_phib(x):
    """The concentration phib* at which particles move exactly with the slurry where the
    opening is x = w/a: B(x) Qhat^p(phib*, x) / (phi_m phib*) = 1 (eqs. 2.6-2.8). Below it they
    outrun the slurry (1.2 B times it when dilute); above it the filtration term of Qhat^s
    lets the fluid pass them. None where 1.2 B < 1: slower than the slurry at every phib."""
    from scipy.optimize import brentq
    from solver.rheology import PHI_M, Qp_hat, blocking
    f = lambda ph: blocking(x)[0] * Qp_hat(ph, x) / (PHI_M * ph) - 1.0
    lo, hi = 1e-9, 1.0 - 1e-9
    return brentq(f, lo, hi) if f(lo) > 0.0 > f(hi) else None


def test_tip_pile_stays_below_the_co_moving_concentration():
    """Why the pile behind the tip does not jam (README, "Why nothing plugs").

    Near a front moving steadily at V with no leak-off, the slurry balance makes q^s = V w, so
    the slurry moves at V; the relation holds to O(s/l) at a distance s behind the tip (the
    tip region is not exactly steady), i.e. to 2.5 % within s = 5 m of this 200 m crack, the
    tolerance (measured, with the solver's face mobility: 0.14 % at 0.26 m to 1.07 % at 4.7 m).
    Particles move at B Qhat^p/(phi_m phib) times the slurry, faster than the front until
    phib reaches phib*(w/a) (0.891 at w/a = 8, where B reaches 1; 0.908 at 10), so they gather
    at the blocking edge, but the pile cannot pass phib*: there the fluid filters through it
    and the pile rides with the front. So phib stays below phib*(w/a) in every cell where
    B = 1 (w/a >= 8; measured: peak 0.809 at w/a = 8.96, where phib* = 0.900), and no cell
    reaches the plug threshold 0.99, for as long as the front does not slow down."""
    from solver import flow
    from sweeps.rays import tip_cells
    ph = Physical(**TABLE5)
    l_end = 200.0 / ph.l0
    r = simulate(ph, Options(n=24, n_tip=tip_cells(24, 8, l_end, 0.1), start="griffith",
                             l_end=l_end))
    assert r.status == SUCCESS and r.plug == "none"
    x, w, p, phib, l = r.x, r.w, r.p, r.phib, r.l[-1]
    V = (r.l[-1] - r.l[-3]) / (r.t[-1] - r.t[-3])
    A = ph.a / ph.W_scale
    x_over_a = w * ph.W_scale / ph.a
    checked = 0
    for k in range(w.size - 1):
        s_tip = (l - 0.5 * (x[k] + x[k + 1])) * ph.l0
        if s_tip < 5.0 and 0.5 * (x_over_a[k] + x_over_a[k + 1]) >= 8.0:
            wf = 0.5 * (w[k] + w[k + 1])
            mf = flow.face_mobility(phib[k], phib[k + 1], wf, A)[0]
            u = -mf * wf ** 2 * (p[k + 1] - p[k]) / (x[k + 1] - x[k])
            assert abs(u / V - 1.0) < 0.025
            checked += 1
    assert checked >= 6
    bound = [(phib[k], _co_moving_phib(x_over_a[k])) for k in range(w.size) if x_over_a[k] >= 8.0]
    assert all(b is not None and f < b for f, b in bound)
    assert phib.max() < 0.99


def test_transport_stepping_implicit_against_explicit():
    """The implicit transport (the default) against the explicit CFL sub-steps on table 5's
    ray to 40 m (n = 24 + 8, Griffith start): the same entry (the fluid step is the same
    before particles enter: 1e-12), the peak phibar within 0.005 (the issue's tolerance;
    measured 5.3e-4, since the pile is near-steady in the mesh's frame, where backward Euler is
    exact), particle mass to 1e-12 in both (round-off), and less transport work implicitly. The donor flux
    is not monotone, so it always steps explicitly: the same run whichever stepping is asked.
    A bad value is an InputError naming transport_stepping."""
    from solver.params import InputError
    ph = Physical(**TABLE5)
    runs = {}
    for mode in ("implicit", "explicit"):
        runs[mode] = simulate(ph, Options(n=24, n_tip=8, start="griffith", l_end=400.0,
                                          transport_stepping=mode))
    imp, exp = runs["implicit"], runs["explicit"]
    assert imp.event("entry")["t"] == pytest.approx(exp.event("entry")["t"], rel=1e-12)
    assert abs(imp.phib_max - exp.phib_max) < 0.005
    assert imp.particle_mass_error < 1e-12 and exp.particle_mass_error < 1e-12
    assert imp.transport_work < exp.transport_work
    assert imp.transport_fallbacks == 0               # every Newton solve converged
    donor = [simulate(ph, Options(n=16, n_tip=4, start="griffith", transport="donor",
                                  blocking_at="upwind", t_end=60.0 / ph.T_star,
                                  transport_stepping=mode)) for mode in ("implicit", "explicit")]
    assert donor[0].substeps == donor[1].substeps > 0
    assert np.array_equal(donor[0].phib, donor[1].phib)
    with pytest.raises(InputError) as e:
        Options(transport_stepping="crank-nicolson")
    assert e.value.param == "transport_stepping"
