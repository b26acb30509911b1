"""Elasticity (eqs. 2.2 / 3.3) against closed-form crack solutions."""
import numpy as np
import pytest
from scipy.integrate import quad

from solver.elasticity import griffith_cell_means, influence_matrix, opening_profile, stress_intensity
from solver.reference import sneddon_opening, griffith_KI


def _solve(n, pressure):
    xi_f = np.linspace(0.0, 1.0, n + 1)
    xc = 0.5 * (xi_f[1:] + xi_f[:-1])
    return xi_f, xc, np.linalg.solve(influence_matrix(xi_f), pressure(xc))


def test_griffith_table1_twenty_elements():
    """Table 1 (E = 20 GPa, nu = 0.2, p0 = 1 MPa, L = 5 m), 20 elements: opening vs Sneddon (6.1)
    away from the tip element and K_I (6.2). The Griffith-weighted elements represent this
    solution exactly, so both errors are at round-off (measured 1.2e-15 and 2.2e-16), and the test
    holds them there (1e-12: a thousand times round-off of a 20 x 20 dense solve); the issue's
    acceptance figures (1 % and 0.5 %, the paper's figure 3 claim) are far looser."""
    E, nu, p0, L = 20e9, 0.2, 1e6, 5.0
    Ep = E / (1 - nu ** 2)
    xi_f, xc, w = _solve(20, lambda x: np.ones_like(x))        # units: w in p0 L / E'
    x = np.linspace(0.0, 0.95, 200) * L
    w_si = opening_profile(x, xi_f, w, L) * p0 * L / Ep
    ref = sneddon_opening(x, L, p0, Ep)
    assert np.max(np.abs(w_si / ref - 1.0)) < 1e-12
    K = stress_intensity(w[-1], xi_f, 1.0)                   # K' / (p0 L^{1/2})
    KIc = K / (4 * np.sqrt(2 / np.pi)) * p0 * np.sqrt(L)
    assert abs(KIc / griffith_KI(p0, L) - 1.0) < 1e-12


def test_cell_means_are_exact_integrals():
    xi_f = np.linspace(0.0, 1.0, 9)
    m = griffith_cell_means(xi_f)
    ref = [quad(lambda s: np.sqrt(1 - s * s), a, b)[0] / (b - a) for a, b in zip(xi_f[:-1], xi_f[1:])]
    assert np.allclose(m, ref, rtol=1e-12)


def test_non_uniform_pressure_converges():
    """Opening w = sqrt(1 - x^2)(1 + x^2) carries p = (12 x^2 + 2)/16 (Chebyshev U_2 expansion:
    sqrt(1-x^2) U_k gives p = (k+1) U_k / 4). The piecewise Griffith-weighted profile is a
    first-order approximation of the varying factor; we require the error to fall at an observed
    order >= 0.7 over 20 -> 160 cells and to stay below 2.5 % (tip cell) / 1.4 % (elsewhere)
    at 20 cells, the values this discretisation reaches (guards against regressions)."""
    errs = []
    for n in (20, 40, 80, 160):
        xi_f, xc, w = _solve(n, lambda x: (12 * x ** 2 + 2) / 16)
        exact = np.array([quad(lambda s: np.sqrt(1 - s * s) * (1 + s * s), a, b)[0] / (b - a)
                          for a, b in zip(xi_f[:-1], xi_f[1:])])
        e = np.abs(w / exact - 1.0)
        errs.append(e.max())
        if n == 20:
            assert e[:-1].max() < 0.014 and e[-1] < 0.025
    order = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(order > 0.7), order


def test_power_weight_quadrature_matches_closed_form():
    """The quadrature influence matrix (used for the viscous-tip weight) reproduces the closed
    form at alpha = 1/2 on uniform and tip-graded meshes (measured 1e-12 relative)."""
    from solver.elasticity import influence_matrix_power
    from solver.simulate import tip_graded_faces
    for xi_f in (np.linspace(0.0, 1.0, 21), tip_graded_faces(20, 8)):
        A = influence_matrix_power(xi_f, 0.5, 32)
        B = influence_matrix(xi_f)
        assert np.max(np.abs(A - B)) < 1e-9 * np.max(np.abs(B))
