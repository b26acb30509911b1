"""The paper scheme (issue 13): its flux rule on hand-checked cells, the preset, the CLI label.

The flux rule (paper §4 after eq. 4.2, solver.transport.paper_flux): the face flux is the mean
of the two adjacent elements' own fluxes F = k Q^p(phibar) where their signs
k dQ^p/dphibar agree, and the smaller of the two where they disagree (or one is zero: a
blocked element). The Q^p values below are the rheology table's (solver.rheology), written
out to 7 digits and checked against it first; every expected flux is then hand arithmetic on
those digits, so the tolerance is 1e-6 relative (the rounding of the written digits).
"""
import json
import subprocess
import sys

import numpy as np
import pytest

from solver.params import InputError
from solver.rheology import PHI_M, Qp_d
from solver.simulate import PAPER, Options, scheme_options
from solver.transport import DQP_MAX, PAPER as PAPER_CODE, PHIB_STAR, element_coefficients, \
    paper_flux, transport_step

# Q^p(phibar) and the sign of dQ^p/dphibar (Q^p peaks at phibar 0.4525)
QP = {0.0: 0.0, 0.1: 0.06270894, 0.2: 0.1103133, 0.3: 0.1423780, 0.6: 0.1440294,
      0.8: 0.07412976}
RTOL = 1e-6


def test_the_written_digits_are_the_rheology_tables():
    for ph, q in QP.items():
        got, dq = Qp_d(ph)
        assert got == pytest.approx(q, rel=RTOL, abs=1e-12)
        assert (dq > 0) == (ph < 0.4525)            # the sign each element carries (eq. 4.2)


def test_signs_agree_the_mean():
    # both dilute (dQ^p > 0), k = 2 on both sides: (2 * 0.06270894 + 2 * 0.1103133) / 2
    assert paper_flux(2.0, 2.0, 0.1, 0.2) == pytest.approx(0.17302224, rel=RTOL)
    # both dense (dQ^p < 0, signs both negative): (2 * 0.1440294 + 2 * 0.07412976) / 2
    assert paper_flux(2.0, 2.0, 0.6, 0.8) == pytest.approx(0.21815916, rel=RTOL)
    # flow towards the inlet (k < 0): both signs negative, the mean again
    assert paper_flux(-2.0, -2.0, 0.1, 0.2) == pytest.approx(-0.17302224, rel=RTOL)
    # each element's own B (B = 1 left, B = 0.5 right, i.e. w/a = 7): (0.2206266 + 0.0627089)/2
    assert paper_flux(2.0, 1.0, 0.2, 0.1) == pytest.approx(0.14166777, rel=RTOL)


def test_signs_disagree_the_smaller():
    # dilute 0.3 (+) against dense 0.8 (-): min(2 * 0.1423780, 2 * 0.07412976) = 0.14825952
    assert paper_flux(2.0, 2.0, 0.3, 0.8) == pytest.approx(0.14825952, rel=RTOL)
    # the mirror case: dense upstream, dilute downstream: min(0.1440294, 0.06270894)
    assert paper_flux(1.0, 1.0, 0.6, 0.1) == pytest.approx(0.06270894, rel=RTOL)


def test_a_blocked_element_passes_nothing():
    # right element blocked (B = 0: its sign is 0, not the left's): the smaller flux, 0
    assert paper_flux(2.0, 0.0, 0.3, 0.0) == 0.0
    assert paper_flux(2.0, 0.0, 0.3, 0.5) == 0.0
    # left blocked, right open and full of particles: still 0 (F_L = 0 is the smaller)
    assert paper_flux(0.0, 2.0, 0.2, 0.3) == 0.0


def _one_substep(ph, kL, kR, kappa_in, phi_in, dt=0.1):
    """One transport_step of unit-volume cells; dt small enough for one sub-step."""
    n = len(ph)
    V = np.ones(n)
    N, ph1, m, phmax, inj = transport_step(np.array(ph, float), V, V, np.array(kL, float),
                                           np.zeros(n + 1), kappa_in, phi_in, dt, 0.5,
                                           PHIB_STAR, DQP_MAX, PAPER_CODE, np.array(kR, float))
    assert m == 1                 # the hand sums below are one explicit Euler step
    return N, inj


def test_three_cells_dilute_dense_empty():
    """Cells 0.3 | 0.8 | 0.0, k = 1 on both interior faces, inlet k_in = 0.5 at phibar 0.2,
    dt = 0.1. Inlet: a source 0.5 * 0.1103133 = 0.05515665 (x = 0: the wings' elements have
    opposite signs, the rule passes nothing, the wellbore source feeds). Face 1: + against -,
    the smaller: min(0.1423780, 0.07412976) = 0.07412976. Face 2: - against + (an empty cell
    has dQ^p > 0): the smaller, Q^p(0) = 0. So N0 = 0.3 + 0.1 (0.05515665 - 0.07412976)
    = 0.29810269, N1 = 0.8 + 0.1 * 0.07412976 = 0.80741298, N2 = 0."""
    k = [0.0, 1.0, 1.0, 0.0]
    N, inj = _one_substep([0.3, 0.8, 0.0], k, k, 0.5, 0.2)
    assert N == pytest.approx([0.29810269, 0.80741298, 0.0], rel=RTOL, abs=1e-12)
    assert inj == pytest.approx(0.1 * 0.05515665, rel=RTOL)
    assert N.sum() - 1.1 == pytest.approx(inj, rel=1e-12)        # particles conserved


def test_three_cells_with_a_blocked_element():
    """Cells 0.2 | 0.1 | 0.2, each element's own B = 1, 1, 0 (k = B g, g = 1), inlet k_in = 1 at
    0.2, dt = 0.1. Face 1: both +, the mean (0.1103133 + 0.06270894)/2 = 0.08651112. Face 2:
    the right element blocked, the smaller, 0. Inlet 0.1103133. N0 = 0.2 + 0.1 (0.1103133 -
    0.08651112) = 0.20238022, N1 = 0.1 + 0.1 * 0.08651112 = 0.10865111, N2 = 0.2."""
    kL = [0.0, 1.0, 1.0, 0.0]
    kR = [0.0, 1.0, 0.0, 0.0]
    N, _ = _one_substep([0.2, 0.1, 0.2], kL, kR, 1.0, 0.2)
    assert N == pytest.approx([0.20238022, 0.10865111, 0.2], rel=RTOL)


def test_element_coefficients_carry_each_elements_own_B():
    """w = 0.8 | 0.7 with a = 0.1: B(8) = 1, B(7) = 0.5 (eq. 2.7, M = 3). p = 1 | 0.5 on
    xi_f = 0, 0.5, 1 (l = 1): w_f = 0.75, dp/dx = -0.5/0.5 = -1, g = 0.75^3 = 0.421875."""
    kL, kR = element_coefficients(np.array([0.8, 0.7]), np.array([1.0, 0.5]), 1.0,
                                  np.array([0.0, 0.5, 1.0]), 0.1)
    assert kL[1] == pytest.approx(0.421875 / PHI_M, rel=1e-12)
    assert kR[1] == pytest.approx(0.5 * 0.421875 / PHI_M, rel=1e-12)
    assert kL[0] == kL[2] == kR[0] == kR[2] == 0.0          # inlet and tip faces unused


def test_the_preset_expands_as_documented():
    o = Options.paper(l_end=10.0)
    assert (o.scheme, o.mesh, o.dx, o.start, o.transport, o.blocking_at, o.plug_phib) == \
        ("paper", "fixed", 0.1, "closed", "paper", "element", 1.0)
    assert {k: getattr(o, k) for k in PAPER} == PAPER
    assert scheme_options("paper", dx=0.05, blocking_at="face", l_end=10.0) == \
        Options.paper(dx=0.05, blocking_at="face", l_end=10.0)
    assert scheme_options("converged", l_end=10.0) == Options(l_end=10.0)
    assert Options(l_end=10.0).scheme == "converged"
    for bad in (dict(scheme="paper"), dict(transport="paper"), dict(scheme="nonsense"),
                dict(blocking_at="element")):
        with pytest.raises(InputError) as e:
            Options(l_end=10.0, **bad)
        assert e.value.param in ("scheme", "blocking_at")
    with pytest.raises(InputError, match="scheme"):
        scheme_options("nonsense", l_end=10.0)


def test_plan_key_scheme_sets_its_defaults_and_reaches_the_ray():
    from sweeps.plan import Plan
    from sweeps.rays import ray_spec
    p = Plan(scheme="paper")
    assert (p.transport, p.blocking_at, p.plug_phib, p.l_max, p.dx) == \
        ("paper", "element", 1.0, 40.0, 0.1)
    c = Plan()
    assert (c.transport, c.blocking_at, c.plug_phib, c.l_max) == ("godunov", "face", 0.99, 2000.0)
    assert Plan(scheme="paper", l_max=30.0, blocking_at="face").l_max == 30.0
    spec = ray_spec(p, 2.5, 0.2, what="plug")
    assert spec["scheme"] == "paper" and spec["dx"] == 0.1 and "n" not in spec
    assert "scheme" not in ray_spec(c, 2.5, 0.2)      # converged specs (and store keys) unchanged
    for bad in (dict(scheme="nonsense"), dict(scheme="paper", transport="godunov"),
                dict(transport="paper"), dict(scheme="paper", dx=0.3)):
        with pytest.raises(InputError):
            Plan(**bad)


def test_cli_run_scheme_paper_gives_a_labelled_plug():
    """`phasemap run --case table5-entry --scheme paper --json` (stopped at the plug): the
    structure and the label, not a physics number."""
    from pathlib import Path
    root = Path(__file__).resolve().parents[1]
    p = subprocess.run([sys.executable, "-m", "phasemap", "run", "--case", "table5-entry",
                        "--scheme", "paper", "--stop-at-plug", "--json"], capture_output=True,
                       text=True, timeout=300, cwd=root)
    assert p.returncode == 0, p.stderr[-300:]
    r = json.loads(p.stdout)
    assert r["scheme"] == "paper" and r["options"]["scheme"] == "paper"
    assert r["options"]["mesh"] == "fixed" and r["options"]["dx"] == pytest.approx(0.01)
    assert r["plug"] in ("entry", "tip")
    assert isinstance(r["t_plug"], float) and r["t_plug"] > r["t_entry"] > 0.0
    human = subprocess.run([sys.executable, "-m", "phasemap", "run", "--case", "table5-entry",
                            "--scheme", "paper", "--t-end", "1"], capture_output=True,
                           text=True, timeout=300, cwd=root)
    assert human.returncode == 0 and "paper scheme (diagnostic)" in human.stdout


def test_cli_bad_scheme_exits_2_naming_it(tmp_path):
    from pathlib import Path
    root = Path(__file__).resolve().parents[1]
    out = tmp_path / "s.csv"
    p = subprocess.run([sys.executable, "-m", "phasemap", "run", "--case", "table5-entry",
                        "--scheme", "nonsense", "--series", str(out)], capture_output=True,
                       text=True, timeout=120, cwd=root)
    assert p.returncode == 2
    assert "scheme" in p.stderr and "paper" in p.stderr
    assert not out.exists()


def test_the_printed_rule_is_unstable_explicit_and_plugs_a_free_channel():
    """Why the paper scheme plugs (notes/README-i13.md): its central difference, advanced by
    explicit (forward Euler) sub-steps, is linearly unstable at every Courant number nu (the
    amplification factor of centred fluxes is sqrt(1 + nu^2 sin^2 theta) > 1). On a uniform
    channel (B = 0.8 everywhere, nothing blocked, g = 1) fed at phibar_0 = 0.2 behind a wall,
    the printed rule makes phibar oscillate from cell to cell, negative in places, and a cell
    near the inlet passes phibar = 1 long before the front reaches the wall (measured: after
    928 sub-steps, at cell 5, min phibar -0.26, the front at cell 262 of 300). The Godunov flux
    on the same channel stays in [0, 1] (and, run on, carries the front to the wall). Thresholds: a plug
    within 2000 sub-steps and min phibar < -0.05 (an oscillation, not round-off), against
    Godunov's bounds to 1e-12."""
    M = 300
    V = np.ones(M)
    k = np.zeros(M + 1)
    k[1:M] = 0.8
    out = {}
    for code in (PAPER_CODE, 0):
        N = np.zeros(M)
        lo, hi, steps = 0.0, 0.0, 0
        while steps < 2000 and hi < 1.0:
            N, ph, m, phmax, inj = transport_step(N, V, V, k, np.zeros(M + 1), 0.8, 0.2, 0.5, 0.5,
                                                  PHIB_STAR, DQP_MAX, code, k)
            steps += m
            lo, hi = min(lo, ph.min()), max(hi, phmax)
        front = int(np.nonzero(ph > 1e-3)[0][-1])
        out[code] = (lo, hi, steps, front)
    lo, hi, steps, front = out[PAPER_CODE]
    assert hi >= 1.0 and steps < 2000 and lo < -0.05 and front < M - 1
    lo, hi, steps, front = out[0]
    assert lo >= -1e-12 and hi <= 1.0 + 1e-12
