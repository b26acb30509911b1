"""The paper's regime definitions (§3, §6.1) as pure functions, and the state along a run.

Parameter-space regions of figs. 9, 10, 13 at a point (l/L_k, l/L_a) of a ray of slope lam:
    O    l/L_k <= 1/32                     (the crack cannot propagate, eq. 6.2)
    H    l/L_a <= 1.875 and l/L_k > 1/32   (the mouth is narrower than 2Ma, eq. 2.7)
    S    lam >= 60 and l/L_k > 1/32        (particles enter from the onset)
    H-S  otherwise.
These are the paper's thresholds, kept as printed so that the simulated boundaries can be
compared with them; the solver's own entry point is l/L_a = 6/Omega(0) = 1.824 (README).
"""
import numpy as np

O_THRESHOLD = 1.0 / 32.0
H_THRESHOLD = 1.875
S_LAMBDA = 60.0
REGIONS = ("O", "H", "S", "H-S")

# states along a run (Result series); the cube stores the same states with a not_run code 0
STATES = ("O", "H", "transport", "entry_plugged", "tip_plugged", "mid_plugged",
          "leakoff_arrested")


def region(l_over_Lk, l_over_La, lam=None):
    """The paper's region at (l/L_k, l/L_a); lam defaults to (l/L_a)/(l/L_k) (eq. 3.15)."""
    x = np.asarray(l_over_Lk, dtype=float)
    y = np.asarray(l_over_La, dtype=float)
    lam = y / x if lam is None else np.broadcast_to(np.asarray(lam, dtype=float), x.shape)
    out = np.full(np.broadcast(x, y).shape, "H-S", dtype=object)
    out[lam >= S_LAMBDA] = "S"
    out[(y <= H_THRESHOLD) & (lam < S_LAMBDA)] = "H"
    out[x <= O_THRESHOLD] = "O"
    return out if out.ndim else out.item()


def states(result):
    """State code (index into STATES) at every recorded state of a solver Result."""
    from sweeps.rays import _states
    return (_states(result) - 1).astype(np.int8)
