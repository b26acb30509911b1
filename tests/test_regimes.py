"""The paper's regions (fig. 9) and run states."""
import numpy as np

from phasemap.regimes import STATES, region, states
from solver.params import Physical
from solver.simulate import Options, simulate


def test_regions_match_the_papers_thresholds():
    assert region(1 / 40, 0.5) == "O"
    assert region(1 / 31, 1.0) == "H"           # past the threshold, mouth still narrow
    assert region(1.0, 1.0, lam=100.0) == "S"
    assert region(1.0, 3.0) == "H-S"
    r = region(np.array([0.01, 0.1, 1.0]), np.array([0.5, 1.0, 5.0]))
    assert list(r) == ["O", "H", "H-S"]


def test_states_along_a_run():
    """Table 5 with Griffith start: H until particles enter, transport after."""
    ph = Physical(E=20e9, nu=0.2, KIc=1.1e6, mu=0.05, Pw=2e6, l0=0.1, a=1.183e-4, Phi=0.2)
    r = simulate(ph, Options(n=24, start="griffith", t_end=60.0 / ph.T_star))
    s = states(r)
    e = r.event("entry")
    assert s[0] == STATES.index("H") or s[0] == STATES.index("O")
    assert np.all(s[r.t >= e["t"]] == STATES.index("transport"))
    assert np.all(s[(r.t < e["t"]) & r.propagating] == STATES.index("H"))


def test_state_codes_match_the_cube():
    """The run's state indices are the cube's codes minus its not_run code 0."""
    from sweeps.rays import STATE_CODES
    assert all(STATE_CODES[k] == i + 1 for i, k in enumerate(STATES))
