"""The implicit step's Jacobian against central finite differences of its residual.

Newton converges quadratically only with the exact Jacobian; an inexact one shows up not as a
wrong answer but as slow convergence, stalls and fallbacks. So every mode, both inlets and a
slurry state are checked entry by entry, on states where every face carries a flux: each
entry within 1e-5 of itself (central differences with a relative step of 1e-4 carry a
truncation error ~1e-8 and round-off ~1e-12 of the row here), with a floor of 1e-8
of its row's largest entry for entries that cancel to ~0.
"""
import numpy as np
import pytest

from solver import flow, tip_leakoff
from solver.leakoff import step_prefixes
from solver.simulate import _griffith_means, _Mesh, tip_graded_faces

K0 = 1.5          # a propagating front: the speed is positive and smooth in the tip opening


def _leak(on):
    """Carter leak-off with a front history (the initial crack, then a front at 1.0 l0 since
    t = 0.3); C0 = 0: the term is off."""
    X = np.array([0.0, 1.0])
    T0 = np.zeros(2)
    return (0.3 if on else 0.0, 0.5, X, T0, 2, tip_leakoff.tables() if on else tip_leakoff.NO_TABLES)


def _residual_jacobian(w, l, dt, mode, args, leak):
    """flow.residual_jacobian with the leak-off term evaluated at (l, dt), as Newton does."""
    xi_f, l_old, phib, A = args[1], args[4], args[10], args[11]
    C0, t_old, X, T0, m, _ = leak
    prefixes = step_prefixes(X, T0, m, t_old, dt) if C0 > 0.0 else np.zeros(0)
    loss, dloss = flow.step_losses(l, dt, mode, xi_f, leak, l_old, prefixes)
    args = args[:10] + (flow.cell_mobility(phib, A),) + args[11:]
    return flow.residual_jacobian(w, l, dt, mode, *args, loss, dloss, leak[0], leak[5],
                                  np.zeros(w.size), True)[:2]


def _state(mode, inlet, slurry):
    rng = np.random.default_rng(3)
    if mode == flow.PROPAGATE_DT:          # the paper's fixed mesh just after a one-cell advance
        n_old, dx = 10, 0.1
        new = _Mesh(np.linspace(0.0, 1.0, n_old + 2))
        l_old, l = 1.0, 1.0 + dx
        w_old = 4.0 * _griffith_means(np.linspace(0.0, 1.0, n_old + 1), l_old)
        x_old = l * new.xi_f
        V_old = np.append(w_old * dx, 0.0)
        mesh, dt = new, 0.02
        # perturbed off the uniform-pressure Griffith shape, so that every face carries a flux
        w = 4.2 * _griffith_means(new.xi_f, l) * (1.0 + 0.05 * rng.random(n_old + 1))
    else:
        mesh = _Mesh(tip_graded_faces(12, 4, 1.5), blend_tip=True)
        mesh.blend(1.0, 2.0, K0)           # a partly viscous tip: the blended shapes are used
        l_old = 1.0
        w_old = 4.0 * _griffith_means(mesh.xi_f, l_old)
        x_old = l_old * mesh.xi_f
        V_old = w_old * l_old * mesh.dxi
        l = 1.01 if mode == flow.PROPAGATE_L else l_old
        dt = 0.005
        w = w_old * (1.0 + 0.05 * rng.random(w_old.size))
    phib = 0.3 + 0.3 * rng.random(w.size) if slurry else np.zeros(w.size)
    A = 0.2 if slurry else 0.0
    iv = 1.0 if inlet == flow.INLET_PRESSURE else 3.0
    args = (mesh.C, mesh.xi_f, x_old, V_old, l_old, K0, inlet, iv, mesh.tip_scale, mesh.row0,
            phib, A)
    return w, l, dt, args


@pytest.mark.parametrize("mode", [flow.PROPAGATE_L, flow.PROPAGATE_DT, flow.FROZEN])
@pytest.mark.parametrize("inlet", [flow.INLET_PRESSURE, flow.INLET_RATE])
@pytest.mark.parametrize("slurry", [False, True])
@pytest.mark.parametrize("leakoff", [False, True])
def test_jacobian_matches_finite_differences(mode, inlet, slurry, leakoff):
    w, l, dt, args = _state(mode, inlet, slurry)
    leak = _leak(leakoff)
    n = w.size
    extra = {flow.PROPAGATE_L: l, flow.PROPAGATE_DT: dt}.get(mode)
    X = np.append(w, extra) if extra is not None else w.copy()

    def residual(X):
        ll = X[n] if mode == flow.PROPAGATE_L else l
        tt = X[n] if mode == flow.PROPAGATE_DT else dt
        return _residual_jacobian(X[:n], ll, tt, mode, args, leak)[0]

    R, J = _residual_jacobian(w, l, dt, mode, args, leak)
    assert np.all(np.isfinite(R)) and np.all(np.isfinite(J))
    if mode != flow.FROZEN:
        # the front is moving in this state, so the tip row is not the clamped V = 0 branch
        assert flow.front_speed(l * (args[1][-1] - args[1][-2]), args[8] * w[-1], K0)[0] > 0.0
    J_fd = np.empty_like(J)
    for k in range(X.size):
        h = 1e-4 * abs(X[k])
        Xp, Xm = X.copy(), X.copy()
        Xp[k] += h
        Xm[k] -= h
        J_fd[:, k] = (residual(Xp) - residual(Xm)) / (2.0 * h)
    # entry by entry: relative to the entry itself, with a floor of 1e-8 of its row's largest
    # entry, the round-off level of central differences on a row of that size (~1e-10)
    floor = 1e-8 * np.max(np.abs(J_fd), axis=1, keepdims=True)
    err = np.abs(J - J_fd) / (np.abs(J_fd) + floor)
    assert np.max(err) < 1e-5, np.unravel_index(np.argmax(err), err.shape)


def test_tip_row_stays_regular_below_the_lefm_opening():
    """The fixed mesh's advance: an iterate whose tip cell is narrower than the LEFM opening
    (front_speed clamps to 0 there) still has a non-singular Jacobian, so Newton can recover."""
    w, l, dt, args = _state(flow.PROPAGATE_DT, flow.INLET_PRESSURE, False)
    w = w.copy()
    w[-1] *= 0.01
    assert flow.front_speed(l * (args[1][-1] - args[1][-2]), args[8] * w[-1], K0)[0] == 0.0
    _, J = _residual_jacobian(w, l, dt, flow.PROPAGATE_DT, args, _leak(False))
    assert np.linalg.cond(J) < 1e12


def test_newton_predictor_does_not_change_the_steps(monkeypatch):
    """Newton starts each bounded-mesh step from a predictor (solver.simulate._Predictor) and,
    if that fails, from the old state at the same dt: the run is then the one without the
    predictor, step for step: the same step count, and times, l, w(0) and phibar equal to
    1e-10 relative (both converge each step to the Newton tolerance 1e-11, and the next step
    size is computed from the converged openings, so the times carry that difference too;
    measured <= 1.2e-12 in t, 4e-14 in l, w(0), phibar), in fewer Newton iterations. Table 4 to 3 l0 and table 5 with particles
    to 5 m."""
    from solver import simulate as S
    from solver.params import Physical
    cases = ((Physical(E=50e9, nu=0.2, KIc=2.4e6, mu=0.05, Pw=16e6, l0=0.1),
              S.Options(n=24, start="griffith", l_end=3.0)),
             (Physical(E=20e9, nu=0.2, KIc=1.1e6, mu=0.05, Pw=2e6, l0=0.1, a=1.183e-4, Phi=0.2),
              S.Options(n=24, n_tip=8, start="griffith", l_end=50.0)))
    for prm, opt in cases:
        with_predictor = S.simulate(prm, opt)
        with monkeypatch.context() as m:
            m.setattr(S._Predictor, "__call__", lambda self, dt: None)
            without = S.simulate(prm, opt)
        assert with_predictor.n_steps == without.n_steps
        assert np.allclose(with_predictor.t, without.t, rtol=1e-10, atol=0.0)
        assert np.allclose(with_predictor.l, without.l, rtol=1e-10)
        assert np.allclose(with_predictor.w0, without.w0, rtol=1e-10)
        assert np.allclose(with_predictor.phib, without.phib, rtol=1e-10, atol=1e-12)
        assert with_predictor.n_newton < without.n_newton


def test_chord_iterations_give_the_newton_steps():
    """Chord iterations (Options.chord, the default: the last inverse Jacobian kept while it
    contracts the residual, Broyden-corrected; solver.flow.newton_solve) against a fresh
    Jacobian at every iteration: the same steps, and t, l, w(0), phibar equal to 1e-8 relative.
    Each step converges to the Newton tolerance 1e-11 on the scaled residual either way, which
    bounds the step's solution only to that times the Jacobian's condition number (1e3-1e5),
    and the next step size is computed from the converged openings, so the runs differ by
    that carried over the steps (measured: 2e-11 on table 5's 3900 steps to 200 m, 3e-9 in t
    with leak-off). Table 4 to 3 l0, table 5 with particles to 5 m, and table 5 with leak-off
    and a pump limit to 3 l0. (A front that creeps at the LEFM threshold with leak-off, arrest
    and propagation flipping step by step, amplifies any 1e-15 difference: no such run here.)"""
    from solver import simulate as S
    from solver.params import Physical
    slurry = dict(E=20e9, nu=0.2, KIc=1.1e6, mu=0.05, Pw=2e6, l0=0.1, a=1.183e-4, Phi=0.2)
    cases = ((Physical(E=50e9, nu=0.2, KIc=2.4e6, mu=0.05, Pw=16e6, l0=0.1),
              dict(n=24, start="griffith", l_end=3.0)),
             (Physical(**slurry), dict(n=24, n_tip=8, start="griffith", l_end=50.0)),
             (Physical(**slurry, CL=2e-6, Qmax=1e-4),
              dict(n=24, n_tip=8, start="griffith", l_end=3.0)))
    for prm, kw in cases:
        chord = S.simulate(prm, S.Options(**kw))
        newton = S.simulate(prm, S.Options(**kw, chord=False))
        assert chord.status == newton.status == S.SUCCESS
        assert chord.n_steps == newton.n_steps
        for a, b in ((chord.t, newton.t), (chord.l, newton.l), (chord.w0, newton.w0)):
            assert np.allclose(a, b, rtol=1e-8, atol=0.0)
        assert np.allclose(chord.phib, newton.phib, rtol=1e-8, atol=1e-12)
