"""Particle sub-cells (solver.subgrid, Options.subcells): the reconstruction conserves and stays
positive, the fluid sees the sub-cells' resistances in series, and whole runs keep the particle
mass to round-off and 0 <= phibar <= 1."""
import numpy as np
import pytest

from solver.rheology import Qs_hat
from solver.simulate import Options, simulate, tip_graded_faces
from solver.params import Dimensionless, InputError
from solver.subgrid import cell_sums, flow_phib, sub_faces, sub_openings, uniform_offsets


def _profiles(rng, n):
    """Positive cell means: Griffith-like with noise, a kink and a step (the limiter's cases)."""
    xi = tip_graded_faces(n, 6, 1.5)
    xc = 0.5 * (xi[:-1] + xi[1:])
    base = np.sqrt(np.maximum(1.0 - xc ** 2, 1e-12))
    yield xi, base
    yield xi, base * (1.0 + 0.3 * rng.random(xc.size))
    yield xi, np.where(xc < 0.4, 2.0, 0.1) * base
    yield xi, np.abs(np.sin(9.0 * xc)) + 1e-6


@pytest.mark.parametrize("k", [2, 5, 16])
def test_sub_openings_conserve_each_cell_and_stay_positive(k):
    """Sum of the sub-cells' w dxi = the cell's w dxi to 1e-14 relative (exact up to round-off:
    a linear function's sub-cell means average to its cell mean); every sub-cell mean and every
    sub-face opening > 0; openings inside a cell lie between its neighbours' means (minmod)."""
    rng = np.random.default_rng(3)
    for xi, w in _profiles(rng, 20):
        ws, wf = sub_openings(w, xi, uniform_offsets(w.size, k))
        xs = sub_faces(xi, uniform_offsets(w.size, k))
        V = cell_sums(ws * np.diff(xs), uniform_offsets(w.size, k))
        assert np.allclose(V, w * np.diff(xi), rtol=1e-14, atol=0.0)
        assert ws.min() > 0.0 and wf[:-1].min() > 0.0 and wf[-1] == 0.0
        for i in range(1, w.size - 1):
            lo, hi = min(w[i - 1:i + 2]), max(w[i - 1:i + 2])
            inner = ws[k * i:k * (i + 1)]
            assert inner.min() >= lo * (1 - 1e-14) and inner.max() <= hi * (1 + 1e-14)


def test_sub_faces_and_flux_interpolate_linearly():
    """Sub-faces cut each cell into k equal parts; the slurry flux is linear between the
    fluid faces and takes their values there (exactly)."""
    xi = np.array([0.0, 0.5, 0.8, 1.0])
    k = 4
    xs = sub_faces(xi, uniform_offsets(xi.size - 1, k))
    assert np.allclose(np.diff(xs), np.repeat(np.diff(xi) / k, k), rtol=1e-14)
    q = np.array([1.0, 0.6, 0.2, 0.0])
    qs = sub_faces(q, uniform_offsets(q.size - 1, k))
    assert np.array_equal(qs[::k], q)
    assert qs[k + 2] == pytest.approx(0.4, abs=1e-15)


def test_flow_phib_is_the_series_resistance():
    """Qhat^s(phibar_eff, x) = k / sum_j 1/Qhat^s(phibar_j, x) to 1e-10 relative (60 bisection
    steps resolve phibar to 1e-18; the residual is Qhat^s's round-off), and a uniform cell
    shows its own phibar exactly."""
    rng = np.random.default_rng(7)
    k, n = 8, 12
    phf = rng.random(k * n)
    phf[:k] = 0.37                                          # cell 0 uniform
    phf[k:2 * k] = np.r_[np.full(k - 1, 0.2), 1.0]          # cell 1: one packed sub-cell
    w = 6.0 + 4.0 * rng.random(n)
    A = 1.0
    eff = flow_phib(phf, w, A, uniform_offsets(n, k))
    assert eff[0] == 0.37
    for i in range(n):
        hm = k / np.sum([1.0 / Qs_hat(p, w[i] / A) for p in phf[k * i:k * (i + 1)]])
        assert Qs_hat(eff[i], w[i] / A) == pytest.approx(hm, rel=1e-10)
        assert phf[k * i:k * (i + 1)].mean() <= eff[i] + 1e-15   # series: never less choked
    # one packed sub-cell of eight chokes its cell far more than its mean concentration says
    assert eff[1] > 0.9


@pytest.fixture(scope="module")
def leakoff_runs():
    prm = Dimensionless(K0=5.55, A0=12.32, Phi=0.2, C0=0.03)
    base = dict(n=16, n_tip=4, start="griffith", l_end=40.0)      # entry at ~22 l0
    runs = {k: simulate(prm, Options(subcells=k, **base)) for k in (1, 8)}
    # every step implicit (explicit_upto = 0): see test_subcells_only_near_particles_...
    for key, extra in (("8/all", {}), ("8/1", dict(subcells_empty=1))):
        runs[key] = simulate(prm, Options(subcells=8, explicit_upto=0, **extra, **base))
    return runs


def test_subcell_run_keeps_particle_mass_and_bounds(leakoff_runs):
    """With sub-cells: particles in the fracture = particles injected to 1e-12 (the transport
    is conservative face by face on the sub-cells; the cells hold their sums), the fluid
    balance to 1e-10 as without them, and 0 <= phibar <= 1."""
    r = leakoff_runs[8]
    assert r.success, r.message
    assert r.particles_injected > 0.0
    assert r.particle_mass_error < 1e-12
    assert r.mass_error < 1e-10
    assert r.phib.min() >= 0.0 and r.phib_max <= 1.0


def test_subcells_change_only_the_particles(leakoff_runs):
    """Before the particles enter, a run with sub-cells is the run without them, bit for bit
    (the sub-cells touch nothing else); the entry is the same event."""
    a, b = leakoff_runs[1], leakoff_runs[8]
    ea, eb = a.event("entry"), b.event("entry")
    assert ea is not None and ea["t"] == eb["t"] and ea["l"] == eb["l"]
    m = int(np.searchsorted(a.t, ea["t"]))
    assert np.array_equal(a.t[:m], b.t[:m]) and np.array_equal(a.l[:m], b.l[:m])


def test_subcells_only_near_particles_is_the_uniform_run(leakoff_runs):
    """Options.subcells_empty = 1: the cells the particles have not come within REFINE_MARGIN
    cells of hold one sub-cell, and are cut into 8 before particles reach them. Sub-cells
    carry only particles and an empty cell's cut is exact, so with every transport step
    implicit the run is the uniform one bit for bit (times, lengths, openings, the sub-cells'
    phibar, the events), with fewer sub-cells where the particles never came. (With the
    default explicit_upto the choice of the explicit kernel for a cheap step counts CFL
    sub-steps over every sub-cell, empty ones too, so a few steps may go the other way: here
    t at l_end then differs by 1e-5 relative; on three leak-off plan rays, none did.)"""
    a, b = leakoff_runs["8/all"], leakoff_runs["8/1"]
    assert b.success and b.particles_injected > 0.0
    for name in ("t", "l", "w", "phib", "phib_peak"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.events == b.events
    assert b.phib_sub.size < a.phib_sub.size          # the tip's cells were never cut
    held = np.nonzero(b.phib_sub > 0.0)[0]
    assert np.array_equal(a.phib_sub[: held[-1] + 1], b.phib_sub[: held[-1] + 1])
    assert b.particle_mass_error < 1e-12


def test_refine_cells_keeps_every_cells_content_and_phibar():
    """subgrid.refine_cells cuts the chosen cells from 4 to 16 sub-cells: the new offsets,
    each sub-cell's content shared by its 4 children (sum kept to 1e-15 relative), each child
    at its parent's phibar, and the children's contents over their reconstructed volumes
    equal to that phibar to 1e-13 (the shares follow the reconstruction the transport uses)."""
    from solver.subgrid import refine_cells
    rng = np.random.default_rng(5)
    n, k = 10, 4
    xi = tip_graded_faces(n - 3, 3, 1.5)
    w = np.sqrt(np.maximum(1.0 - (0.5 * (xi[:-1] + xi[1:])) ** 2, 1e-12)) * (
        1.0 + 0.2 * rng.random(n))
    off = uniform_offsets(n, k)
    ws = sub_openings(w, xi, off)[0]
    V = ws * np.diff(sub_faces(xi, off))
    ph = rng.random(k * n)
    N = ph * V
    cut = np.zeros(n, dtype=np.bool_)
    cut[[0, 3, 4, 9]] = True
    N2, ph2, off2 = refine_cells(N, ph, off, cut, 16, w, xi)
    assert np.array_equal(np.diff(off2), np.where(cut, 16, 4))
    assert np.allclose(cell_sums(N2, off2), cell_sums(N, off), rtol=1e-15, atol=0.0)
    V2 = sub_openings(w, xi, off2)[0] * np.diff(sub_faces(xi, off2))
    for i in range(n):
        r = (off2[i + 1] - off2[i]) // k
        for j in range(k):
            kids = slice(off2[i] + j * r, off2[i] + (j + 1) * r)
            assert np.all(ph2[kids] == ph[off[i] + j])
            assert np.sum(N2[kids]) == pytest.approx(N[off[i] + j], rel=1e-15)
            assert np.allclose(N2[kids] / V2[kids], ph[off[i] + j], rtol=1e-13, atol=0.0)


def test_subcells_refused_where_they_do_not_apply():
    with pytest.raises(InputError, match="subcells"):
        Options(subcells=0)
    with pytest.raises(InputError, match="subcells"):
        Options(subcells=4, mesh="fixed", dx=0.1)
    for bad in (dict(subcells=8, subcells_empty=3), dict(subcells=8, subcells_empty=8),
                dict(subcells=1, subcells_empty=1),
                dict(subcells=8, subcells_empty=2, transport_stepping="explicit")):
        with pytest.raises(InputError, match="subcells_empty"):
            Options(**bad)


@pytest.mark.slow
def test_deposit_onset_converges_in_the_fluid_mesh_under_fixed_subcells():
    """The mid plug's deposit onset, the first time the largest sub-cell phibar reaches 0.9, on
    fluid meshes 24 + 8 and 48 + 16 (cells, tip exponent and step halved) at the same sub-cell
    size l/768 (k = 32 and 16): within 2 % (issue 12's agreement; measured 0.5 %), where without
    sub-cells the same two meshes put it 5.5 % apart (7.50 / 7.09 s, README). Both plug mid,
    and the particle mass holds to round-off. (~25 s.)"""
    from phasemap.subcell_ladder import ONSETS, run_rung
    a = run_rung(("table2-midplug", 1, 32))
    b = run_rung(("table2-midplug", 2, 16))
    for r in (a, b):
        assert r["status"] == 0
        assert r["kind"] == "mid"
        assert r["particle_mass_error"] < 1e-12
    c = ONSETS.index(0.9)
    assert abs(a["onset"][c] / b["onset"][c] - 1.0) < 0.02


def test_sub_fluxes_close_every_sub_cell_balance():
    """The sub-face fluxes satisfy each sub-cell's volume balance V_new = V_old - loss_j
    + dt (q_j - q_j+1) + swept_j+1 - swept_j to round-off (1e-13 of the largest term), and take
    the fluid faces' fluxes where the cell balances hold; where a cell balance misses by r the
    miss is spread linearly, so the fluid faces still carry their own fluxes exactly."""
    from solver.subgrid import share_losses, sub_fluxes
    rng = np.random.default_rng(11)
    n, k, dt = 7, 5, 0.3
    off = uniform_offsets(n, k)
    Vo = rng.random(k * n) + 0.5
    Vn = rng.random(k * n) + 0.5
    sw = np.r_[0.0, 0.1 * rng.standard_normal(k * n - 1), 0.0]
    loss = 0.05 * rng.random(n)
    q = np.zeros(n + 1)
    q[0] = 2.0
    for i in range(n):              # fluid faces that close the cell balances exactly
        s = slice(k * i, k * (i + 1))
        q[i + 1] = q[i] + (Vo[s].sum() - Vn[s].sum() - loss[i] + sw[k * (i + 1)] - sw[k * i]) / dt
    share = share_losses(rng.random(k * n), loss, off)
    assert np.allclose(cell_sums(share, off), loss, rtol=1e-14, atol=0.0)
    qs = sub_fluxes(q, dt, Vo, Vn, sw, share, off)
    assert np.array_equal(qs[::k], q)
    bal = Vo - share + dt * (qs[:-1] - qs[1:]) + sw[1:] - sw[:-1] - Vn
    assert np.max(np.abs(bal)) < 1e-13 * np.max(np.abs(Vo))
    q2 = q.copy()
    q2[3] += 0.01                   # a cell balance that misses: faces kept, sub-faces adjusted
    qs2 = sub_fluxes(q2, dt, Vo, Vn, sw, share, off)
    assert np.array_equal(qs2[::k], q2)
    bal2 = (Vo - share + dt * (qs2[:-1] - qs2[1:]) + sw[1:] - sw[:-1] - Vn).reshape(n, k)
    scale = 1e-13 * np.max(np.abs(Vo))
    assert np.max(np.abs(np.delete(bal2, [2, 3], axis=0))) < scale    # the other cells close
    for i, sign in ((2, 1.0), (3, -1.0)):   # face 3 carries 0.01 more: out of 2, into 3
        assert np.allclose(bal2[i], bal2[i].mean(), rtol=0.0, atol=scale)  # equal shares
        assert bal2[i].sum() == pytest.approx(-sign * dt * 0.01, rel=1e-10)


def test_subcells_count_in_the_explicit_substep_budget():
    """Sub-cells divide the smallest cell by K, so the explicit transport's CFL sub-steps grow
    by K: a grading at the budget's edge (24 + 27, explicit) is refused with sub-cells, naming
    subcells; the implicit stepping (no sub-steps) takes it."""
    Options(n=24, n_tip=27, transport_stepping="explicit", l_end=10.0)
    with pytest.raises(InputError, match="subcells"):
        Options(n=24, n_tip=27, transport_stepping="explicit", subcells=4, l_end=10.0)
    assert Options(n=24, n_tip=27, subcells=4, l_end=10.0).subcells == 4


@pytest.mark.slow
def test_tip_pile_depends_on_the_subcell_size_not_on_the_fluid_mesh():
    """The paper's model (no leak-off), table 5's entry ray to 200 m: with the fluid converged,
    the tip pile's peak depends on the transport's resolution alone, so 24 + 8 cells with
    K = 32 and 48 + 16 (r = 1.5^1/2, step / 2) with K = 16 (the same sub-cell size, l/768) give the same
    peak within 2e-3, a quarter of what one halving of the sub-cells moves it (0.0076;
    measured: 0.9742 on both). A sub-grid whose slurry flux is not consistent with the fluid's
    volume balance fails this (an interpolated flux gave 0.9899 against 0.9802). (~20 s.)"""
    from phasemap.subcell_ladder import run_tip_rung
    a = run_tip_rung((1, 32))
    b = run_tip_rung((2, 16))
    for r in (a, b):
        assert r["status"] == 0 and r["kind"] == "none"
    assert abs(a["peak"] - b["peak"]) < 2e-3
    assert 0.9 < a["peak"] < 0.99
