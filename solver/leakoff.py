"""Carter leak-off (paper §7; Carter 1957): the one sink term of the fluid balance.

Each wall of a point exposed since t0(x) loses fluid at C_L / (t - t0)^{1/2}; both walls of a
wing together lose opening at C' / (t - t0)^{1/2}, C' = 2 C_L, i.e. at C0 / (t - t0)^{1/2} in
the solver's units (solver.params.Dimensionless.C0). Particles do not leak: the slurry loses
fluid only, so its concentration phibar = N / V rises where it leaks (solver.transport sees
the smaller V and nothing else).

Exposure times come from the front's own history l(t): t0(x) = 0 on the initial crack
(x <= l0 = 1, exposed from the moment the wellbore is pressurised) and t0(x) = the time the front
passed x beyond it, piecewise linear between recorded front positions; over the step being
solved the front runs from l_old (at t_old) to l (at t_old + dt), with t0 linear in between.

The loss over a step is integrated exactly in time, not a rate times dt:
    loss_i = C0 int_cell 2 [ (t_new - t0)^{1/2}_+ - (t_old - t0)^{1/2}_+ ] dx,
and exactly in x on each linear piece of t0 (`_sqrt_piece`), so a cell the front crossed in
the step loses what Carter's law says, including the singular rate at the front.

The floor rule (a cell cannot lose fluid it does not have): leak-off takes Carter's volume
from a cell unless that would leave the cell holding less than its floor, the larger of its
particles' packed volume (phibar = 1: all free fluid gone, the pack keeps its pore fluid, a
filter cake) and an empty opening W_FLOOR; such a cell sits at its floor and leaks only what
flows into it (the complementarity R_i = min(Carter balance, V_i - V_floor) in solver.flow).
So a slurry dehydrates to phibar = 1 and no further, and a stretch of crack whose walls take
more than the inlet can bring (a closing tip during a leak-off arrest, the closed start)
dries out instead of going negative; once Carter's rate, falling like (t - t0)^{-1/2}, drops
below the supply, it fills again.
"""
import math

import numpy as np
from numba import njit

W_FLOOR = 1e-6      # the opening of a dried-out cell, in P_w l0/E' (far below any flowing one)


# _g and _sqrt_piece are written without branches (conditional expressions that LLVM turns
# into selects; error_model="numpy": no zero-division branch either, and the values of a
# division that is not selected do not matter), so that the O(history) loops of
# step_prefixes_from run on SIMD lanes; for finite inputs the values are the former branchy
# code's bit for bit (tests/test_leakoff.py). (With a non-finite a and a vertical piece the
# former code raised ZeroDivisionError where this returns NaN; the history never holds one.)
@njit(cache=True, nogil=True, error_model="numpy")
def _g(ua, ub):
    """(2/3) (ua + sqrt(ua ub) + ub) / (sqrt ua + sqrt ub): the mean of sqrt(u) over an interval
    on which u runs linearly from ua to ub, written without the cancellation of
    (ua^{3/2} - ub^{3/2}) / (ua - ub) when the two are close."""
    ra = np.sqrt(ua)
    rb = np.sqrt(ub)
    den = ra + rb
    v = (2.0 / 3.0) * (ua + ra * rb + ub) / den
    return 0.0 if den == 0.0 else v


@njit(cache=True, nogil=True, error_model="numpy")
def _sqrt_piece(a, b, xa, ta, xb, tb, T):
    """int_a^b (T - t0(x))^{1/2}_+ dx for t0 linear from (xa, ta) to (xb, tb), xa <= a < b <= xb."""
    s = (tb - ta) / (xb - xa) if xb > xa else 0.0
    ua = T - (ta + s * (a - xa))
    ub = T - (ta + s * (b - xa))
    cut = ub < 0.0                      # not yet exposed beyond x* where t0 = T
    bx = a + ua / s if cut else b
    v = (bx - a) * _g(ua, 0.0 if cut else ub)
    # nothing if the piece is empty or t0 >= T over all of it (s >= 0)
    return 0.0 if (b <= a or ua <= 0.0) else v


@njit(cache=True, nogil=True)
def exposure_prefix(X, T0, m, T):
    """P[k] = int_0^{X[k]} (T - t0(x))^{1/2}_+ dx over the history's m points (X non-decreasing,
    X[0] = 0). O(m), once per time T; exposure_upto then reads any x in O(log m)."""
    P = np.zeros(m)
    for k in range(m - 1):
        P[k + 1] = P[k] + _sqrt_piece(X[k], X[k + 1], X[k], T0[k], X[k + 1], T0[k + 1], T)
    return P


@njit(cache=True, nogil=True)
def exposure_upto(x, X, T0, m, P, T):
    """int_0^x (T - t0)^{1/2}_+ dx with P = exposure_prefix(X, T0, m, T); t0 = inf beyond X[m-1]."""
    if x <= 0.0:
        return 0.0
    if x >= X[m - 1]:
        return P[m - 1]
    k = np.searchsorted(X[:m], x, side="right") - 1      # X[k] <= x < X[k + 1]
    return P[k] + _sqrt_piece(X[k], x, X[k], T0[k], X[k + 1], T0[k + 1], T)


@njit(cache=True, nogil=True)
def exposure_integrals(x_f, X, T0, m, T):
    """I_i = int over cell i = [x_f[i], x_f[i+1]] of (T - t0(x))^{1/2}_+ dx, with t0 piecewise
    linear through the m points (X[k], T0[k]) (X non-decreasing, X[0] = 0), t0 = inf beyond
    X[m-1]."""
    P = exposure_prefix(X, T0, m, T)
    n = x_f.size - 1
    out = np.empty(n)
    g0 = exposure_upto(x_f[0], X, T0, m, P, T)
    for i in range(n):
        g1 = exposure_upto(x_f[i + 1], X, T0, m, P, T)
        out[i] = g1 - g0
        g0 = g1
    return out


@njit(cache=True, nogil=True, error_model="numpy")
def _increment_piece(a, b, xa, ta, xb, tb, t_old, t_new):
    """int_a^b [(t_new - t0)^{1/2}_+ - (t_old - t0)^{1/2}_+] dx on one linear piece of t0."""
    return (_sqrt_piece(a, b, xa, ta, xb, tb, t_new) - _sqrt_piece(a, b, xa, ta, xb, tb, t_old))


@njit(cache=True, nogil=True)
def step_prefixes(X, T0, m, t_old, dt):
    """D[k] = int_0^{X[k]} [(t_new - t0)^{1/2}_+ - (t_old - t0)^{1/2}_+] dx, t_new = t_old + dt:
    the prefix of the step's exposure increments, once per Newton solve (O(m)), so that any
    cell's loss is a difference of two reads in O(log m) (losses_from_prefixes).
    Why increments and not the difference of two exposure prefixes: each prefix is of order
    x t^{1/2}, so their difference carries an absolute round-off of ~1e-17 x (times 2 C0 in
    the loss, C0 up to ~1e2) whatever the cell's size. On a tip cell of 1e-7 l that is a relative
    noise of 1e-8 in its volume balance, above Newton's tolerance: the solve stalled at the noise
    (README, "A known limit", before this). Here each piece's increment is the difference of
    two integrals over that piece alone, so a cell's loss carries a round-off of ~1e-16 t / dt
    relative to the loss itself (1e-7 at dt = 1e-9 t), whatever the crack's length."""
    return step_prefixes_from(X, T0, m, t_old, dt, np.zeros(0), 0, np.zeros(0))


@njit(cache=True, nogil=True)
def step_prefixes_from(X, T0, m, t_old, dt, S_old, m_old, S_new):
    """step_prefixes, with the t_old half of the first m_old - 1 pieces read from S_old instead
    of computed, and the t_new half of every piece written to S_new (when it has room).

    Why: a step's t_old is the last step's t_new, and the history only grows at its end, so
    S_old (the last accepted step's S_new, FrontHistory.prefixes) holds exactly the values
    _sqrt_piece would return again: the same arithmetic, bit for bit, at half the square
    roots. The O(m) prefix, m ~ the steps so far, was 17 % of the longest plan ray's wall.
    S_new must not be S_old: the t_new halves are written before the t_old ones are read."""
    D = np.zeros(m)
    t_new = t_old + dt
    keep = S_new.size >= m - 1
    hi = S_new if keep else np.empty(max(m - 1, 0))
    for k in range(m - 1):              # the t_new halves: independent, on SIMD lanes
        hi[k] = _sqrt_piece(X[k], X[k + 1], X[k], T0[k], X[k + 1], T0[k + 1], t_new)
    for k in range(m - 1):
        lo = (S_old[k] if k < m_old - 1 else
              _sqrt_piece(X[k], X[k + 1], X[k], T0[k], X[k + 1], T0[k + 1], t_old))
        D[k + 1] = D[k] + (hi[k] - lo)       # = _increment_piece(...), the same operations
    return D


@njit(cache=True, nogil=True)
def losses_from_prefixes(x_f, X, T0, m, D, l_old, t_old, l, dt, C0):
    """carter_losses with the step's increment prefix D = step_prefixes(X, T0, m, t_old, dt)
    given, on nondecreasing faces x_f (each read's search starts at the last one's piece):
    O(cells log m). A cell's loss is a difference of two neighbouring reads, so its round-off
    is relative to the increments, not to the exposure since t = 0."""
    t_new = t_old + dt
    n = x_f.size - 1
    loss = np.empty(n)
    k = 0               # the history piece of the last face read: the faces are increasing

    def upto(x, k):
        # int_0^x of the step's increments from D, its piece (the last X[k] <= x) found on
        # from the last face's: a few steps on the sub-cells, a search on the fluid cells
        # (written into this loop: as a compiled call per face it cost 1.5-3x the read)
        if x <= 0.0:
            d = 0.0
        elif x >= X[m - 1]:
            d = D[m - 1]
        else:
            j = 0
            while j < 8 and X[k + 1] <= x:      # k + 1 < m - 1 here: X[m - 1] > x
                k += 1
                j += 1
            if X[k + 1] <= x:
                k += np.searchsorted(X[k:m], x, side="right") - 1
            d = D[k] + _increment_piece(X[k], x, X[k], T0[k], X[k + 1], T0[k + 1], t_old, t_new)
        if l > l_old and x > l_old:
            # the stretch the front crossed in this step: t0 linear from t_old at l_old to
            # t_new at l, exposed only after t_old
            d += _sqrt_piece(l_old, min(x, l), l_old, t_old, l, t_new, t_new)
        return d, k

    d0, k = upto(x_f[0], k)
    for i in range(n):
        d1, k = upto(x_f[i + 1], k)
        loss[i] = max(2.0 * C0 * (d1 - d0), 0.0)
        d0 = d1
    return loss


@njit(cache=True, nogil=True)
def carter_losses(x_f, X, T0, m, l_old, t_old, l, dt, C0):
    """Fluid volume (per wing) each cell of faces x_f would lose by Carter's law over the step
    from t_old to t_old + dt while the front runs from l_old to l (after an arrest it leaves
    l_old at t_old, later than the time it got there): X, T0 hold the front history up to
    l_old in their first m entries. The floor rule (module docstring) is applied by the fluid
    balance, solver.flow."""
    return losses_from_prefixes(x_f, X, T0, m, step_prefixes(X, T0, m, t_old, dt), l_old, t_old,
                                l, dt, C0)


@njit(cache=True, nogil=True)
def withheld(loss, x_f, X, T0, m, D, l_old, t_old, l, dt, C0):
    """Carter's volume of a converged step (per wing, on the faces x_f) that the floor rule
    kept in cells at their floor: sum(carter_i - loss_i), with loss the step's leak-off as the
    fluid balance took it (negative where the floor added fluid). 0 where no cell is at its
    floor, so leaked - floor_source + withheld sums over a run to Carter's law over its front
    path whatever the floor did (carter_volume; phasemap stress)."""
    carter = losses_from_prefixes(x_f, X, T0, m, D, l_old, t_old, l, dt, C0)
    total = 0.0
    for i in range(loss.size):
        total += carter[i] - loss[i]
    return total


@njit(cache=True, nogil=True)
def _history_rate(x, X, T0, m, t_old, t_new):
    """d/dx of the history's exposure increment over the step at x: (t_new - t0(x))^{1/2}_+ -
    (t_old - t0(x))^{1/2}_+ for x inside the history (t0 = inf beyond X[m-1])."""
    if x <= 0.0 or x >= X[m - 1]:
        return 0.0
    k = np.searchsorted(X[:m], x, side="right") - 1
    s = (T0[k + 1] - T0[k]) / (X[k + 1] - X[k]) if X[k + 1] > X[k] else 0.0
    t0 = T0[k] + s * (x - X[k])
    return np.sqrt(max(t_new - t0, 0.0)) - np.sqrt(max(t_old - t0, 0.0))


@njit(cache=True, nogil=True)
def _crossed_dl(xi, l_old, l, dt):
    """d/dl, at fixed dt, of the crossed stretch's exposure up to the face x = l xi
    (losses_from_prefixes: int_{l_old}^{min(x, l)} (t_new - t0)^{1/2} dx with t0 linear from
    t_old at l_old to t_new at l). With U = (x - l_old)/(l - l_old), r = 1 - U it is
    (2/3) (l - l_old) dt^{1/2} (1 - r^{3/2}), whose l-derivative (dU/dl = l_old (1 - xi) /
    (l - l_old)^2) is below; at the front itself (xi = 1) it is (2/3) dt^{1/2}, also as the
    right derivative at l = l_old, where a front at rest starts to move."""
    x = l * xi
    if xi >= 1.0:
        return (2.0 / 3.0) * np.sqrt(dt) if l >= l_old else 0.0
    if not (l > l_old and x > l_old):
        return 0.0
    r = max(1.0 - (x - l_old) / (l - l_old), 0.0)
    return np.sqrt(dt) * ((2.0 / 3.0) * (1.0 - r ** 1.5) + np.sqrt(r) * l_old * (1.0 - xi) / (l - l_old))


@njit(cache=True, nogil=True)
def carter_losses_d(xi_f, X, T0, m, D, l_old, t_old, l, dt, C0, wrt_l):
    """carter_losses on the faces l xi_f and its derivative in the step's last unknown.

    D: the step's increment prefix (step_prefixes) at this dt (read with wrt_l only).
    wrt_l (the front position, dt fixed; D is reused): exact, from the faces' motion
    x_f = l xi_f through the history's exposure rate (_history_rate) and the crossed stretch
    (_crossed_dl); a difference quotient would divide the losses' round-off by a step of order
    1e-13 l when the front has barely moved (with the former difference of exposure prefixes,
    an absolute round-off ~1e-15: an error of order 1e-2), which stalled Newton on tip cells below
    ~3e-6 l (README, "A known limit", before this). A cell whose loss is clamped at 0 has
    derivative 0.
    Otherwise (dt the unknown, the paper's fixed elements): D is recomputed at this dt (the
    solve's D belongs to its first dt; reused here it charged the history the loss of the
    guessed step, 1-15 % of the leaked volume on a run, before 2026-12-24), and the derivative
    is a central difference at relative step 1e-7 with D at each dt recomputed too (the loss
    is smooth in dt and of order dt / t^{1/2} times the cell, so the quotient is good to
    ~1e-8)."""
    if wrt_l:
        x_f = l * xi_f
        loss = losses_from_prefixes(x_f, X, T0, m, D, l_old, t_old, l, dt, C0)
        t_new = t_old + dt
        n = xi_f.size - 1
        dloss = np.zeros(n)
        d0 = xi_f[0] * _history_rate(x_f[0], X, T0, m, t_old, t_new) + _crossed_dl(
            xi_f[0], l_old, l, dt)
        for i in range(n):
            d1 = xi_f[i + 1] * _history_rate(x_f[i + 1], X, T0, m, t_old, t_new) + _crossed_dl(
                xi_f[i + 1], l_old, l, dt)
            if loss[i] > 0.0:
                dloss[i] = 2.0 * C0 * (d1 - d0)
            d0 = d1
        return loss, dloss
    x_f = l * xi_f
    h = 1e-7 * dt
    loss = losses_from_prefixes(x_f, X, T0, m, step_prefixes(X, T0, m, t_old, dt), l_old, t_old,
                                l, dt, C0)
    lp = losses_from_prefixes(x_f, X, T0, m, step_prefixes(X, T0, m, t_old, dt + h), l_old,
                              t_old, l, dt + h, C0)
    lm = losses_from_prefixes(x_f, X, T0, m, step_prefixes(X, T0, m, t_old, dt - h), l_old,
                              t_old, l, dt - h, C0)
    return loss, (lp - lm) / (2.0 * h)


class FrontHistory:
    """The front's history l(t) as the piecewise-linear exposure map t0(x) of carter_losses
    (arrays grown by doubling; only advances of the front add a point)."""

    def __init__(self, l0=1.0):
        self.X = np.zeros(64)
        self.T0 = np.zeros(64)
        self.X[1] = l0                 # the initial crack: exposed from t = 0
        self.m = 2
        # the accepted step's t_new halves of the pieces (step_prefixes_from), at time _S_t,
        # and the halves of the steps being tried, by their dt
        self._S, self._S_t, self._tried = np.zeros(0), math.nan, {}

    def arrays(self):
        """(X, T0, m): the history's points so far in the first m entries."""
        return self.X, self.T0, self.m

    def prefixes(self, t_old, dt):
        """step_prefixes(X, T0, m, t_old, dt), bit for bit, reading the t_old halves of the
        pieces from the accepted step that ended at t_old (`keep`)."""
        S_old = self._S if self._S_t == t_old else np.zeros(0)
        S_new = np.empty(max(self.m - 1, 0))
        D = step_prefixes_from(self.X, self.T0, self.m, t_old, dt, S_old, S_old.size + 1, S_new)
        self._tried[dt] = S_new
        return D

    def keep(self, t_new, dt):
        """The step of length dt that ends at t_new was accepted: its t_new halves (if its
        prefixes were formed) serve the next step's t_old."""
        S = self._tried.get(dt)
        self._S, self._S_t = (S, t_new) if S is not None else (np.zeros(0), math.nan)
        self._tried = {}

    def _room(self):
        if self.m + 2 >= self.X.size:
            self.X = np.concatenate([self.X, np.zeros(self.X.size)])
            self.T0 = np.concatenate([self.T0, np.zeros(self.T0.size)])

    def advance(self, l_old, t_old, l, t):
        """The step from t_old to t took the front from l_old to l."""
        if l > l_old:
            self._room()
            if self.T0[self.m - 1] < t_old:       # it stood at l_old until t_old
                self.X[self.m] = l_old
                self.T0[self.m] = t_old
                self.m += 1
            self.X[self.m] = l
            self.T0[self.m] = t
            self.m += 1


def carter_volume(t, l, C0, l0=1.0):
    """Carter's law over a recorded front path: the fluid both walls of one wing lose from
    t = 0 to t[-1], 2 C0 int_0^l (t[-1] - t0(x))^{1/2} dx, with t0 rebuilt from the path
    (t[k], l[k]) as the solver builds it step by step (FrontHistory.advance). A run that
    records every step leaks exactly this, less what the floor rule withheld
    (Result.leak_withheld) and plus what it added (Result.floor_source), but for round-off,
    since its steps' exact increments telescope (tests/test_leakoff.py; phasemap stress)."""
    t, l = np.asarray(t, float), np.asarray(l, float)
    hist = FrontHistory(l0)
    for k in range(1, t.size):
        hist.advance(l[k - 1], t[k - 1], l[k], t[k])
    X, T0, m = hist.arrays()
    faces = np.array([0.0, l[-1]])
    return 2.0 * C0 * exposure_integrals(faces, X[:m].copy(), T0[:m].copy(), m, t[-1])[0]
