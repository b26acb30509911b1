"""The jammed-cell plug time on a frozen blocking ramp: how fast can it converge at all?

A model problem for issue 12's non-converging plug times, with the fluid taken out of it. The
opening and the slurry flux are frozen, so the only error left is the particle transport's and
the only question is how the first time a cell's phibar reaches the plug threshold behaves as the
cells shrink. One wing on [0, 1] (x in units of the ramp problem's length):
  w/a = 10 - 6 x                 (the blocking ramp w/a = 8 -> 6 of eq. 2.7 spans x = 1/3 ... 2/3;
                                  beyond it B = 0 and no particle passes: the jam forms there)
  q^s(x) = 1 - x/2               (half the slurry leaks off before x = 1: the slurry keeps moving
                                  into the ramp while its particles cannot follow, as with leak-off)
  phibar_in = 0.3                (the injected normalised concentration; the particle flux of a
                                  face is B(w_f/a) q^s(x_f) Q^p(phibar), transport.py's kappa_f)
It runs the solver's own explicit Godunov kernel (solver.transport.transport_step) with frozen
volumes, so its conservation and bounds are the production code's. Time is in units of
a w / q^s (the slurry's transit time over the ramp problem's length, up to the width scale).
What it shows (README, "Why a jammed cell converges slowly"): the crossings of phibar = 0.5 ...
0.99 converge, but at order < 1 and more slowly the nearer the threshold is to packing, because
Q^p(phibar) -> 0 as phibar -> 1 (Q^p(0.98) = 2.5e-3, Q^p(0.99) = 1.0e-3): the last per cent takes
a third of the time, so the crossing of 0.99 lies in the slow tail of the pile's approach to
packing and inherits the cell average's error divided by that slow rate. Two criteria that
are crossed with a non-zero slope (deposit_times: the deposit's particle content, its packed
length) are printed beside it for comparison; they are not the solver's plug criterion.
"""
import numpy as np

from solver.rheology import blocking
from solver.simulate import DEPOSIT_PHIB     # the packed length's lower end (Options.plug_length)
from solver.transport import DQP_MAX, GODUNOV, PHIB_STAR, transport_step

THRESHOLDS = (0.5, 0.9, 0.95, 0.98, 0.99)
WA_IN, WA_OUT = 10.0, 4.0      # w/a at x = 0 and x = 1
LEAK = 0.5                     # fraction of the slurry flux lost over [0, 1]
PHI_IN = 0.3


def ramp_fields(n):
    """Cell volumes (w h, a = 1) and face coefficients B(w_f/a) q^s(x_f) of the frozen ramp."""
    xf = np.linspace(0.0, 1.0, n + 1)
    xc = 0.5 * (xf[1:] + xf[:-1])
    V = (WA_IN + (WA_OUT - WA_IN) * xc) / n
    wf = WA_IN + (WA_OUT - WA_IN) * xf
    kappa = np.array([blocking(w)[0] for w in wf]) * (1.0 - LEAK * xf)
    return V, kappa


def _march(n, dt, t_max):
    """Yield (t, phibar, largest phibar over the reporting step, contents N, injected so far)
    every dt on n cells of the frozen ramp until t_max."""
    V, kappa = ramp_fields(n)
    N = np.zeros(n)
    swept = np.zeros(n + 1)
    injected, t = 0.0, 0.0
    while t < t_max:
        N, ph, m, phmax, inj = transport_step(N, V, V, kappa, swept, kappa[0], PHI_IN, dt, 0.5,
                                              PHIB_STAR, DQP_MAX, GODUNOV, kappa)
        t += dt
        injected += inj
        yield t, ph, phmax, N, injected


def jam_times(n, thresholds=THRESHOLDS, dt=0.005, t_max=400.0):
    """First times the largest cell phibar reaches each threshold on n cells (NaN if not by
    t_max), and the particle mass balance's relative error at the end.
    dt: the reporting step (the kernel sub-steps inside it at its CFL limit); the crossing time
    is resolved to dt (4e-4 of the earliest crossing measured here)."""
    th = np.asarray(thresholds, float)
    first = np.full(th.size, np.nan)
    for t, ph, phmax, N, injected in _march(n, dt, t_max):
        first[np.isnan(first) & (phmax >= th)] = t
        if not np.isnan(first[-1]):
            break
    return first, abs(N.sum() - injected) / max(injected, 1e-300)


CONTENTS = (0.2, 0.5, 1.0)          # particle content of the deposit (model units; 5.1 by t(0.99))
LENGTHS = (0.01, 0.02, 0.04)        # packed length (fraction of the wing; 0.53 by t(0.99))


def deposit_times(n, contents=CONTENTS, lengths=LENGTHS, dt=0.005, t_max=400.0):
    """Two plug criteria crossed with a non-zero slope, for comparison with the jammed cell:
    the first times (a) the particle content of the deposit's cells (phibar >= DEPOSIT_PHIB)
    and (b) its packed length, sum of h clip((phibar - 0.9) / 0.09, 0, 1) (a cell counts in
    full from 0.99), reach each value."""
    c, L = np.asarray(contents, float), np.asarray(lengths, float)
    tc, tL = np.full(c.size, np.nan), np.full(L.size, np.nan)
    for t, ph, phmax, N, injected in _march(n, dt, t_max):
        tc[np.isnan(tc) & (N[ph >= DEPOSIT_PHIB].sum() >= c)] = t
        packed = np.clip((ph - DEPOSIT_PHIB) / (0.99 - DEPOSIT_PHIB), 0.0, 1.0).sum() / n
        tL[np.isnan(tL) & (packed >= L)] = t
        if not (np.isnan(tc[-1]) or np.isnan(tL[-1])):
            break
    return tc, tL


def ladder(ns=(50, 100, 200, 400, 800), thresholds=THRESHOLDS):
    """jam_times on each n; returns (ns, times [len(ns) x len(thresholds)], mass errors)."""
    got = [jam_times(n, thresholds) for n in ns]
    return np.array(ns), np.array([g[0] for g in got]), np.array([g[1] for g in got])


def deposit_ladder(ns=(50, 100, 200, 400, 800)):
    """deposit_times on each n: (ns, content times, packed-length times)."""
    got = [deposit_times(n) for n in ns]
    return np.array(ns), np.array([g[0] for g in got]), np.array([g[1] for g in got])


def observed_order(times):
    """The order p of a sequence on meshes halved each time, from its last three members:
    (t1 - t2) / (t2 - t3) = 2^p; and the Richardson limit t3 - (t2 - t3) / (2^p - 1)
    (NaN, NaN when the differences do not shrink, or vanish to the reporting step.)"""
    t1, t2, t3 = (float(v) for v in times[-3:])
    if not (abs(t2 - t3) > 0.0 and (t1 - t2) / (t2 - t3) > 1.0):
        return np.nan, np.nan
    ratio = (t1 - t2) / (t2 - t3)
    return float(np.log2(ratio)), t3 - (t2 - t3) / (ratio - 1.0)


def rows(ns=(50, 100, 200, 400, 800)):
    """phasemap.convergence rows: each threshold's first crossing per n against its Richardson
    limit from the three finest (the observed order is in the quantity's name)."""
    import time
    times, walls = [], []
    for n in ns:
        t0 = time.perf_counter()
        times.append(jam_times(n)[0])
        walls.append(time.perf_counter() - t0)
    times = np.array(times)
    out = []
    for k, c in enumerate(THRESHOLDS):
        p, lim = observed_order(times[:, k])
        for n, v, wall in zip(ns, times[:, k], walls):
            err = abs(v / lim - 1.0) if np.isfinite(lim) else np.nan
            out.append((f"frozen ramp: first phibar >= {c:g} (order {p:.2f})", "ramp",
                        f"n={n}", float(v), lim, err, wall))
    _, tc, tL = deposit_ladder(ns)
    for name, vals, series in (("deposit content", CONTENTS, tc), ("packed length", LENGTHS, tL)):
        for k, c in enumerate(vals):
            p, lim = observed_order(series[:, k])
            for n, v in zip(ns, series[:, k]):
                err = abs(v / lim - 1.0) if np.isfinite(lim) else np.nan
                out.append((f"frozen ramp: {name} >= {c:g} (order {p:.2f})", "ramp", f"n={n}",
                            float(v), lim, err, np.nan))
    return out


if __name__ == "__main__":
    ns, times, mass = ladder()
    print("n    " + "  ".join(f"t({c:g})" for c in THRESHOLDS) + "  mass err")
    for n, t, m in zip(ns, times, mass):
        print(f"{n:4d} " + "  ".join(f"{v:8.3f}" for v in t) + f"  {m:.1e}")
    for k, c in enumerate(THRESHOLDS):
        p, lim = observed_order(times[:, k])
        errs = ", ".join(f"{100 * abs(v / lim - 1):.2f} %" for v in times[:, k])
        print(f"t({c:g}): observed order {p:.2f}, Richardson limit {lim:.3f}; errors {errs}")
    ns, tc, tL = deposit_ladder()
    for name, vals, series in (("deposit content", CONTENTS, tc), ("packed length", LENGTHS, tL)):
        for k, v in enumerate(vals):
            p, lim = observed_order(series[:, k])
            errs = ", ".join("n/a" if not np.isfinite(lim) else f"{100 * abs(x / lim - 1):.2f} %"
                             for x in series[:, k])
            print(f"{name} >= {v:g}: t = " + " / ".join(f"{x:.3f}" for x in series[:, k]) +
                  f"; order {p:.2f}, limit {lim:.3f}; errors {errs}")
