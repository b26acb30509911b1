"""`phasemap stress`: the solver on stiff and extreme cases, checked against its invariants.

    phasemap stress [--n N] [--seed S] [--workers W] [--json]
    phasemap stress --case I [--seed S] [--json]     (one case of the draw, with its events)

`cases(n, seed)` spans, deterministically (numpy default_rng(seed)):
  lam = K0^2/A0 from 1e-2 to 1e3, Phi from 0.01 to 0.99, K0 from 0 (viscous tip) and 0.01 (far
  past the threshold: a violent start) to just below and just above 4 sqrt 2 (above: the
  O-regime, STATIC), particles far smaller and far larger than the opening (A0 from 1e-4 to 1e4),
  and clean fluid (A0 = inf); all under the pressure inlet P_w = 1, on short runs, most on the
  bounded mesh (n = 8..24 cells, n_tip = 0..4, l_end <= 5 and a small t_end, at most 20000
  steps).
  Leak-off and the pump limit on top of every kind: 40 % of the cases leak, C0 log-uniform
  over C0_RANGE (from negligible to the largest meaningful value: at C0 = 1e2 the initial
  crack, opening ~4, loses it within ~1e-3 T*, leak-off dominated from the first step), and
  30 % have a pump limit Qmax log-uniform over QMAX_RANGE per wing (from a trickle far below
  the free inflow to far above it). A quarter of the cases with face blocking run their
  particles on 2 to 32 sub-cells per cell (Options.subcells; their own random stream, so the
  other draws are those of the sample before sub-cells), and 0 <= phibar <= 1 is judged on the
  sub-cells too (Result.phib_sub). A quarter of all cases, drawn on a third stream, run the
  implicit MUSCL transport (transport "muscl", stepping "implicit": the leak-off plan's), and
  a tenth of the cases without sub-cells, on a fourth stream, the fixed elements (mesh "fixed",
  dx from FIXED_DX: the paper's mesh under the converged model's physics), and a quarter, on a
  fifth stream, limit a fall of phibar per step by its own bound (Options.dphib_fall_max from
  FALL_CHOICES: the leak-off plan's 0.05, or unlimited), and a quarter, on a sixth, count thin
  cells against a larger share of the widest opening (Options.dw_thin from THIN_CHOICES).
`check(result)` says which invariant a Result violates (True = violated), see INVARIANTS;
`run_stress(n, seed, workers)` runs them all (in worker processes when workers > 1) and sums up.
A pressure above P_w at a record whose inlet flux is negative is backflow out of the fracture
(fluid pushed back into the wellbore): counted apart, not a violation.

Exit status: 0 no invariant violated; 1 some were (the summary lists them); 2 bad input.
"""
import json
import math
import signal
import sys
import threading
import time

import numpy as np

from solver.params import K_STATIC, InputError

EXIT_OK, EXIT_VIOLATED = 0, 1

INVARIANTS = (
    "raised",          # simulate raised an exception (it must never raise for physics)
    "timeout",         # one case ran past the per-case wall limit (a hang, not a slow case)
    "finite",          # t, l, w0, p0, q0, K and the final w, p, phibar all finite
    "phibar",          # 0 <= phibar <= 1: final phib and phib_max
    "w_nonneg",        # final openings w >= 0
    "pressure",        # p <= P_w = 1 under the pressure inlet (unless backflow)
    "fluid_mass",      # Result.mass_error <= 1e-8
    "particle_mass",   # Result.particle_mass_error <= 1e-8
    "l_monotone",      # the half-length never decreases
    "status",          # status in {0, 1, 2, -1}; FAILED carries a message and no NaN
    "carter",          # leaked - floor_source + leak_withheld = Carter's law over the run's
)                      # front path, relative CARTER_TOL
STATUSES = {0: "success", 1: "static", 2: "max_steps", -1: "failed"}
SERIES = ("t", "l", "w0", "p0", "q0", "K")

PHIB_TOL = 1e-12          # phibar in [-PHIB_TOL, 1 + PHIB_TOL]
P_TOL = 1e-9              # p <= 1 + P_TOL
MASS_TOL = 1e-8           # fluid and particle mass balance
CARTER_TOL = 1e-10        # the steps' exact Carter increments telescope: round-off of <= 2e4 steps

# the ranges cases() spans
LAM_RANGE = (1e-2, 1e3)
PHI_RANGE = (0.01, 0.99)
A0_RANGE = (1e-4, 1e4)
K0_MIN = 0.01             # the smallest non-zero K0 (far past the threshold)
THRESHOLD_GAPS = (1e-6, 1e-2)   # relative distance from 4 sqrt 2 of the threshold cases
KINDS = ("lam", "viscous", "threshold", "size", "violent", "clean")
C0_RANGE = (1e-3, 1e2)    # Carter leak-off in solver units (Dimensionless.C0)
QMAX_RANGE = (1e-3, 1e2)  # pump limit per wing in solver units (Dimensionless.Qmax)
LEAK_SHARE, PUMP_SHARE = 0.4, 0.3
SUBCELL_SHARE = 0.25       # cases with particle sub-cells (Options.subcells; face blocking only)
SUBCELL_CHOICES = (2, 4, 8, 16, 32)   # 32: the leak-off cube's
SUBCELL_STREAM = 7         # the sub-cell draws' own random stream (numpy SeedSequence entropy)
MUSCL_SHARE = 0.25         # cases with the implicit MUSCL transport (solver.muscl_implicit)
MUSCL_STREAM = 11          # their own random stream
FIXED_SHARE = 0.1          # cases on the fixed elements (Options mesh "fixed", dx instead of
FIXED_STREAM = 13          # n, n_tip; without sub-cells), on a stream of their own
FIXED_DX = (0.05, 0.1, 0.25)   # element sizes in l0 (l0 / dx an integer, at most l0 / 4)
FALL_SHARE = 0.25          # cases whose step limiter reads a phibar fall by its own bound
FALL_STREAM = 17           # (Options.dphib_fall_max: the leak-off plan's 0.05, or unlimited)
FALL_CHOICES = (0.05, math.inf)
THIN_SHARE = 0.25          # cases whose opening limit counts thin cells against a larger share
THIN_STREAM = 19           # of the widest opening (Options.dw_thin: the leak-off plan's 0.01,
THIN_CHOICES = (0.01, 0.1)     # and ten times that)


# ---------------------------------------------------------------------------------- cases
def _log_uniform(rng, lo, hi):
    return float(10.0 ** rng.uniform(math.log10(lo), math.log10(hi)))


def _options(rng):
    """Short run controls, drawn (bounded mesh; both ends finite, whichever comes first)."""
    return dict(n=int(rng.integers(8, 25)), n_tip=int(rng.integers(0, 5)),
                l_end=round(min(5.0, _log_uniform(rng, 1.2, 6.0)), 6),
                t_end=round(_log_uniform(rng, 0.3, 30.0), 6),
                growth=round(_log_uniform(rng, 0.002, 0.02), 6),
                dw_max=round(_log_uniform(rng, 0.05, 0.2), 6),
                start="closed" if rng.random() < 0.8 else "griffith",
                inlet_blocking=bool(rng.random() < 0.8),
                blocking_at="face" if rng.random() < 0.8 else "upwind", max_steps=20000)


def _k0_for_lam(rng, lam):
    """K0 log-uniform over what keeps A0 = K0^2/lam inside A0_RANGE and K0 in (K0_MIN, 4 sqrt 2)."""
    lo = max(K0_MIN, math.sqrt(A0_RANGE[0] * lam))
    hi = min(K_STATIC * (1.0 - THRESHOLD_GAPS[1]), math.sqrt(A0_RANGE[1] * lam))
    return _log_uniform(rng, lo, hi)


def make_case(K0, A0, Phi, options, kind="given", index=0, C0=0.0, Qmax=math.inf):
    """One case: the solver's inputs (pressure inlet) and Options keywords, all plain numbers."""
    K0, A0, Phi = float(K0), float(A0), float(Phi)
    lam = 0.0 if math.isinf(A0) else K0 * K0 / A0
    return dict(index=int(index), kind=kind, K0=K0, A0=A0, Phi=Phi, lam=lam, options=dict(options),
                C0=float(C0), Qmax=float(Qmax))


def _leak_pump(rng):
    """(C0, Qmax) of one case: leak-off and a pump limit, each on a share of the cases."""
    C0 = _log_uniform(rng, *C0_RANGE) if rng.random() < LEAK_SHARE else 0.0
    Qmax = _log_uniform(rng, *QMAX_RANGE) if rng.random() < PUMP_SHARE else math.inf
    return C0, Qmax


def _phi(rng):
    """Phi over PHI_RANGE, weighted to its ends: dense slurries (0.8..0.99, where cells jam) and
    traces (0.01..0.05) besides the uniform bulk."""
    u = rng.random()
    if u < 0.3:
        return 1.0 - _log_uniform(rng, 1.0 - PHI_RANGE[1], 0.2)
    if u < 0.4:
        return _log_uniform(rng, PHI_RANGE[0], 0.05)
    return float(rng.uniform(*PHI_RANGE))


def _draw(rng, kind):
    """(K0, A0, Phi) of one random case of a kind."""
    Phi = _phi(rng)
    if kind == "lam":
        lam = _log_uniform(rng, *LAM_RANGE)
        K0 = _k0_for_lam(rng, lam)
        return K0, K0 * K0 / lam, Phi
    if kind == "viscous":
        return 0.0, _log_uniform(rng, *A0_RANGE), Phi
    if kind == "threshold":
        gap = _log_uniform(rng, *THRESHOLD_GAPS)
        side = 1.0 if rng.random() < 0.5 else -1.0
        K0 = K_STATIC * (1.0 + side * gap)
        lam = _log_uniform(rng, max(LAM_RANGE[0], K0 * K0 / A0_RANGE[1]), LAM_RANGE[1])
        return K0, K0 * K0 / lam, Phi
    if kind == "size":
        A0 = _log_uniform(rng, *A0_RANGE)
        K0 = float(rng.uniform(K0_MIN, K_STATIC * (1.0 - THRESHOLD_GAPS[1])))
        return K0, A0, Phi
    if kind == "violent":
        K0 = _log_uniform(rng, K0_MIN, 0.1)
        return K0, _log_uniform(rng, *A0_RANGE), Phi
    if kind == "clean":
        K0 = float(rng.uniform(K0_MIN, K_STATIC * (1.0 + THRESHOLD_GAPS[1])))
        return K0, math.inf, (0.0 if rng.random() < 0.5 else Phi)
    raise ValueError(kind)


def _anchors():
    """(kind, K0, A0, Phi): the corners every cases(n) holds (n permitting), so that the ranges
    are reached exactly, not only approached."""
    below, above = K_STATIC * (1.0 - THRESHOLD_GAPS[0]), K_STATIC * (1.0 + THRESHOLD_GAPS[0])
    lo_lam, hi_lam = LAM_RANGE
    return [
        ("lam", 1.0, 1.0 / lo_lam, 0.3),                         # lam = 1e-2
        ("lam", 2.0, 4.0 / hi_lam, 0.3),                         # lam = 1e3
        ("lam", 1.0, 1.0, PHI_RANGE[0]),                         # Phi = 0.01
        ("lam", 1.0, 1.0, PHI_RANGE[1]),                         # Phi = 0.99
        ("violent", K0_MIN, K0_MIN ** 2 / lo_lam, 0.5),          # K0 = 0.01, lam = 1e-2
        ("viscous", 0.0, 1.0, 0.3),                              # K0 = 0
        ("threshold", below, below ** 2, 0.3),                   # just below 4 sqrt 2, lam = 1
        ("threshold", above, above ** 2, 0.3),                   # just above: STATIC
        ("size", 1.0, A0_RANGE[0], 0.3),                         # A0 = 1e-4
        ("size", 1.0, A0_RANGE[1], 0.3),                         # A0 = 1e4
        ("viscous", 0.0, A0_RANGE[0], 0.6),
        ("viscous", 0.0, A0_RANGE[1], 0.6),
        ("clean", 1.0, math.inf, 0.0),                           # clean fluid
        ("clean", 0.0, math.inf, 0.0),
        ("clean", below, math.inf, 0.0),
        ("threshold", below, math.inf, 0.5),                     # Phi given, no particles
    ]


def _leak_anchors():
    """(kind, K0, A0, Phi, C0, Qmax): the leak-off and pump-limit corners."""
    return [
        ("lam", 2.0, 2.0, 0.3, C0_RANGE[1], math.inf),          # the strongest leak-off
        ("lam", 2.0, 2.0, 0.3, C0_RANGE[0], QMAX_RANGE[0]),      # a trickle of a pump
        ("lam", 2.0, 2.0, 0.9, C0_RANGE[1], QMAX_RANGE[0]),      # both, dense slurry
        ("viscous", 0.0, 1.0, 0.3, 1.0, 1.0),
        ("clean", 1.0, math.inf, 0.0, C0_RANGE[1], QMAX_RANGE[1]),
    ]


def cases(n, seed=0):
    """n cases (dicts: index, kind, K0, A0, Phi, lam, options) spanning the stated ranges; the
    same n and seed always give the same list. The anchors come first, then random cases
    cycling through KINDS."""
    n = _count("n", n)
    rng = np.random.default_rng(seed)
    out = []
    for kind, K0, A0, Phi in _anchors()[:n]:
        out.append(make_case(K0, A0, Phi, _options(rng), kind, len(out)))
    for kind, K0, A0, Phi, C0, Qmax in _leak_anchors()[:max(0, n - len(out))]:
        out.append(make_case(K0, A0, Phi, _options(rng), kind, len(out), C0, Qmax))
    while len(out) < n:
        kind = KINDS[len(out) % len(KINDS)]
        K0, A0, Phi = _draw(rng, kind)
        opts = _options(rng)
        out.append(make_case(K0, A0, Phi, opts, kind, len(out), *_leak_pump(rng)))
    # particle sub-cells on a share of the cases that can have them, drawn from a stream of
    # their own so that every other draw of a case stays what it was before they existed
    sub = np.random.default_rng([seed, SUBCELL_STREAM])
    for case in out:
        if sub.random() < SUBCELL_SHARE and case["options"].get("blocking_at") == "face":
            case["options"]["subcells"] = int(sub.choice(SUBCELL_CHOICES))
    mus = np.random.default_rng([seed, MUSCL_STREAM])
    for case in out:
        if mus.random() < MUSCL_SHARE:
            case["options"].update(transport="muscl", transport_stepping="implicit")
    # the fixed elements (the paper's mesh, the converged model's physics) on a share of the
    # cases without sub-cells, likewise on their own stream
    fix = np.random.default_rng([seed, FIXED_STREAM])
    for case in out:
        if fix.random() < FIXED_SHARE and case["options"].get("subcells", 1) == 1:
            opts = case["options"]
            del opts["n"], opts["n_tip"]
            opts.update(mesh="fixed", dx=float(fix.choice(FIXED_DX)))
    _draw_option(out, [seed, FALL_STREAM], FALL_SHARE, "dphib_fall_max", FALL_CHOICES)
    _draw_option(out, [seed, THIN_STREAM], THIN_SHARE, "dw_thin", THIN_CHOICES)
    return out


def _draw_option(out, stream, share, key, choices):
    """Set the solver option `key` to one of `choices` on a `share` of the cases, drawn from a
    random stream of its own (so every other draw of a case stays what it was before it)."""
    rng = np.random.default_rng(stream)
    for case in out:
        if rng.random() < share:
            case["options"][key] = float(rng.choice(choices))


# ---------------------------------------------------------------------------------- checks
def _arr(x):
    return None if x is None else np.asarray(x, dtype=float)


def _all_finite(x):
    return x is None or bool(np.all(np.isfinite(x)))


def _extreme(x, fn):
    """fn (np.nanmin / np.nanmax) of an array: None if absent or empty, NaN if nothing finite."""
    x = _arr(x)
    if x is None or x.size == 0:
        return None
    return float(fn(x)) if np.any(np.isfinite(x)) else float("nan")


def carter_error(result):
    """|(leaked - floor_source + leak_withheld) / Carter's law over the run's own front path
    - 1| (solver.leakoff.carter_volume, withheld): what left the walls, with what the floor rule
    kept in dried cells put back and what it added taken out, is Carter's law exactly. None
    where it does not apply: no leak-off, a path not recorded at every step, or nothing finite
    to compare."""
    from solver.leakoff import carter_volume
    prm = getattr(result, "params", None)
    C0 = _float(getattr(prm, "C0", 0.0))
    t, l = _arr(result.t), _arr(result.l)
    terms = [_float(getattr(result, k, 0.0)) for k in ("leaked", "floor_source", "leak_withheld")]
    if not (C0 > 0.0 and t is not None and l is not None
            and t.size == l.size == int(result.n_steps) + 1 and t.size >= 2
            and _all_finite(t) and _all_finite(l) and all(math.isfinite(v) for v in terms)):
        return None
    carter = 2.0 * carter_volume(t, l, C0)           # both wings, as Result.leaked
    if carter <= 0.0:
        return None
    return abs((terms[0] - terms[1] + terms[2]) / carter - 1.0)


def observe(result):
    """The observed values the invariants are judged on (floats; None where absent)."""
    series = {k: _arr(getattr(result, k, None)) for k in SERIES}
    nonfinite = [k for k, v in series.items() if not _all_finite(v)]
    nonfinite += [k for k in ("w", "p", "phib") if not _all_finite(_arr(getattr(result, k, None)))]
    nonfinite += [k for k in ("mass_error", "particle_mass_error", "phib_max")
                  if not math.isfinite(_float(getattr(result, k, None)))]
    l, q0, p0 = series["l"], series["q0"], series["p0"]
    dl = np.diff(l) if l is not None and l.size > 1 else np.zeros(0)
    p = _arr(result.p)
    ph = _arr(getattr(result, "phib", None))
    w = _arr(result.w)
    if p is not None and ph is not None and w is not None and ph.size == p.size == w.size:
        # a jammed cell (phibar >= plug_phib) or a cell dried to its floor by leak-off
        # (solver.leakoff): its walls rest on the pack or on each other, so C w / l there is a
        # contact stress, not a fluid pressure
        from solver.leakoff import W_FLOOR
        jam = getattr(getattr(result, "options", None), "plug_phib", 1.0)
        p = np.where((ph >= jam) | (w <= W_FLOOR * (1.0 + 1e-6)), -np.inf, p)
    over_p = bool(p is not None and p.size and np.any(p > 1.0 + P_TOL))   # NaN: "finite"'s job
    q_last = float(q0[-1]) if q0 is not None and q0.size else float("nan")
    # a record with p0 > 1: backflow where the inlet flux there is negative, else a violation
    over_p0 = np.zeros(0, bool) if p0 is None else p0 > 1.0 + P_TOL
    q_neg = (q0 < 0.0) if q0 is not None and q0.size == over_p0.size else np.zeros_like(over_p0)
    return dict(
        status=result.status, message=str(result.message), n_steps=int(result.n_steps),
        wall_s=float(result.wall_s), t_last=_last(series["t"]), l_last=_last(l),
        nonfinite=nonfinite, w_min=_extreme(result.w, np.nanmin), p_max=_extreme(p, np.nanmax),
        p0_max=_extreme(p0, np.nanmax), q0_last=q_last, q0_min=_extreme(q0, np.nanmin),
        p_over_records=int(over_p0.sum()),
        p_over_backflow_records=int((over_p0 & q_neg).sum()),
        p_over_forward_records=int((over_p0 & ~q_neg).sum()),
        final_p_over=over_p, final_p_backflow=bool(over_p and q_last < 0.0),
        phib_min=_extreme(_finest_phib(result), np.nanmin),
        phib_final_max=_extreme(_finest_phib(result), np.nanmax),
        phib_max=_float(result.phib_max), mass_error=_float(result.mass_error),
        particle_mass_error=_float(result.particle_mass_error),
        dl_min=float(dl.min()) if dl.size else 0.0, l_decreases=int(np.sum(~(dl >= 0.0))),
        carter_error=carter_error(result), plug=_plug(result))


def _finest_phib(result):
    """The final phibar of the cells and, with particle sub-cells, of the sub-cells: the bound
    0 <= phibar <= 1 is judged on every transport cell, not only on the cells' sums."""
    cells, sub = _arr(getattr(result, "phib", None)), _arr(getattr(result, "phib_sub", None))
    parts = [a for a in (cells, sub) if a is not None and a.size]
    return np.concatenate(parts) if parts else cells


def _float(x):
    try:
        return float(x)
    except (TypeError, ValueError):
        return float("nan")


def _last(x):
    return None if x is None or x.size == 0 else float(x[-1])


def _plug(result):
    try:
        return result.plug
    except Exception:                # noqa: BLE001 - a broken event list is not this check's job
        return None


def _pressure_inlet(result):
    prm = getattr(result, "params", None)
    return getattr(prm, "inlet", "pressure") == "pressure"


def check(result, obs=None):
    """{invariant: violated} for one Result (every INVARIANTS key; "raised" and "timeout" are
    False here: they belong to the run, see run_case)."""
    o = observe(result) if obs is None else obs
    series_ok = all(_all_finite(_arr(getattr(result, k, None))) for k in SERIES)
    finite = (series_ok and all(_all_finite(_arr(getattr(result, k, None)))
                                for k in ("w", "p", "phib")))
    phib = _finest_phib(result)          # the cells and, with sub-cells, the sub-cells
    phib_ok = (phib is None or bool(np.all((phib >= -PHIB_TOL) & (phib <= 1.0 + PHIB_TOL))))
    phib_ok = phib_ok and _float(result.phib_max) <= 1.0 + PHIB_TOL
    w = _arr(result.w)
    w_ok = w is not None and bool(np.all(w >= 0.0))
    if _pressure_inlet(result):
        p_bad = (o["final_p_over"] and not o["final_p_backflow"]) or o["p_over_forward_records"] > 0
    else:
        p_bad = False
    l = _arr(result.l)
    l_ok = l is not None and l.size >= 1 and bool(np.all(np.diff(l) >= 0.0))
    try:
        status = int(result.status)
    except (TypeError, ValueError):
        status = None
    status_ok = status in STATUSES
    if status == -1:
        status_ok = status_ok and bool(str(result.message or "").strip()) and series_ok
    return {
        "raised": False,
        "timeout": False,
        "finite": not finite,
        "phibar": not phib_ok,
        "w_nonneg": not w_ok,
        "pressure": bool(p_bad),
        "fluid_mass": not (_float(result.mass_error) <= MASS_TOL),
        "particle_mass": not (_float(result.particle_mass_error) <= MASS_TOL),
        "l_monotone": not l_ok,
        "status": not status_ok,
        "carter": o["carter_error"] is not None and not (o["carter_error"] <= CARTER_TOL),
    }


def backflow(result, obs=None):
    """True when p > P_w was seen only where the inlet flux was negative (fluid leaving the
    fracture through the inlet): reported apart, not a violation."""
    o = observe(result) if obs is None else obs
    return bool(_pressure_inlet(result) and (o["final_p_backflow"] or o["p_over_backflow_records"]))


# ---------------------------------------------------------------------------------- running
class CaseTimeout(Exception):
    """The per-case wall limit passed (raised between two solver steps by SIGALRM)."""


def _on_alarm(signum, frame):
    raise CaseTimeout()


def _alarm_ok():
    return hasattr(signal, "setitimer") and threading.current_thread() is threading.main_thread()


def params_of(case):
    from solver.params import Dimensionless
    return Dimensionless(K0=case["K0"], A0=case["A0"], Phi=case["Phi"], inlet="pressure",
                         C0=case.get("C0", 0.0), Qmax=case.get("Qmax", math.inf))


def options_of(case):
    from solver.simulate import Options
    return Options(**case["options"])


def run_case(case, time_limit=60.0):
    """Run one case; its record (plain, picklable): the case, the violated invariants, the
    observed values, backflow, status, wall time. Top-level so worker processes can call it."""
    from solver.simulate import simulate
    violated = dict.fromkeys(INVARIANTS, False)
    rec = dict(case=case, violated=[], obs={}, backflow=False, status=None, error=None,
               wall_s=0.0, events=[])
    use_alarm = time_limit and _alarm_ok()
    t0 = time.perf_counter()
    old = None
    try:
        if use_alarm:
            old = signal.signal(signal.SIGALRM, _on_alarm)
            signal.setitimer(signal.ITIMER_REAL, float(time_limit))
        try:
            res = simulate(params_of(case), options_of(case))
        finally:
            if use_alarm:
                signal.setitimer(signal.ITIMER_REAL, 0.0)
                signal.signal(signal.SIGALRM, old)
    except CaseTimeout:
        violated["timeout"] = True
        rec["error"] = f"no result after {time_limit:g} s"
        rec["status"] = "timeout"
    except Exception as e:          # noqa: BLE001 - any exception is the finding
        if isinstance(e.__cause__ or e.__context__, CaseTimeout):
            # the alarm fired inside a compiled kernel, which numba re-raises as SystemError
            violated["timeout"] = True
            rec["error"] = f"no result after {time_limit:g} s"
            rec["status"] = "timeout"
            rec["wall_s"] = time.perf_counter() - t0
            rec["violated"] = [k for k in INVARIANTS if violated[k]]
            return rec
        violated["raised"] = True
        rec["error"] = f"{type(e).__name__}: {e}"
        rec["status"] = "raised"
    else:
        obs = observe(res)
        violated.update(check(res, obs))
        rec["obs"] = obs
        rec["backflow"] = backflow(res, obs)
        rec["events"] = list(res.events)
        rec["status"] = STATUSES.get(res.status, str(res.status))
    rec["wall_s"] = time.perf_counter() - t0
    rec["violated"] = [k for k in INVARIANTS if violated[k]]
    return rec


def _severity(rec):
    """How bad a record is: (number violated, magnitude) for ranking the worst cases."""
    o, v = rec["obs"], set(rec["violated"])
    mag = 0.0
    if v & {"raised", "timeout", "finite", "status"}:
        mag = math.inf
    for name, val, tol in (("fluid_mass", o.get("mass_error"), MASS_TOL),
                           ("particle_mass", o.get("particle_mass_error"), MASS_TOL),
                           ("phibar", (o.get("phib_max") or 0.0) - 1.0, PHIB_TOL),
                           ("pressure", (o.get("p_max") or 0.0) - 1.0, P_TOL),
                           ("w_nonneg", -(o.get("w_min") or 0.0), 1e-300),
                           ("l_monotone", -(o.get("dl_min") or 0.0), 1e-300)):
        if name in v and val is not None:
            mag = max(mag, abs(val) / tol if math.isfinite(val) else math.inf)
    return (len(v), mag)


def _map(fn, items, workers):
    if workers <= 1 or len(items) <= 1:
        return [fn(c) for c in items]
    from concurrent.futures import ProcessPoolExecutor
    with ProcessPoolExecutor(max_workers=workers) as ex:
        return list(ex.map(fn, items, chunksize=max(1, min(8, len(items) // (4 * workers)))))


def run_stress(n=500, seed=0, workers=1, worst=5, records=False):
    """Run cases(n, seed) (on `workers` processes when > 1) and sum up: cases, violations (total
    count of violated invariants), counts per invariant, cases_violating, backflow, statuses,
    worst (the `worst` worst violating cases, with params, options and what failed), slowest,
    wall_s and case-time quantiles. records=True also returns every record."""
    n = _count("n", n)
    workers = _count("workers", workers, hi=256)        # as sweep and bisect
    t0 = time.perf_counter()
    cs = cases(n, seed)
    recs = _map(run_case, cs, workers)
    wall = time.perf_counter() - t0
    counts = {k: sum(k in r["violated"] for r in recs) for k in INVARIANTS}
    statuses = {s: 0 for s in (*STATUSES.values(), "raised", "timeout")}
    for r in recs:
        statuses[r["status"]] = statuses.get(r["status"], 0) + 1
    bad = sorted((r for r in recs if r["violated"]), key=_severity, reverse=True)
    times = np.array([r["wall_s"] for r in recs])
    out = dict(
        cases=len(recs), seed=seed, workers=workers,
        violations=int(sum(counts.values())), cases_violating=len(bad), counts=counts,
        backflow=sum(bool(r["backflow"]) for r in recs), statuses=statuses,
        worst=[_brief(r) for r in bad[:worst]],
        slowest=[_brief(r) for r in sorted(recs, key=lambda r: -r["wall_s"])[:3]],
        case_wall_s=dict(median=float(np.median(times)), p90=float(np.quantile(times, 0.9)),
                         max=float(times.max()), total=float(times.sum())),
        wall_s=wall)
    if records:
        out["records"] = recs
    return out


def run_one(index, seed=0):
    """Case `index` of the draw cases(index + 1, seed) (the same case as in any larger sample:
    every draw is prefix-stable), run and judged as in the sample, with the run's events (the
    record a failing case is looked at with: `phasemap stress --case I`)."""
    index = _count("case", index, lo=0)
    rec = run_case(cases(index + 1, seed)[index])
    return dict(_brief(rec), seed=seed, events=rec["events"])


def format_one(r):
    lines = [f"phasemap stress --case {r['case']['index']} (seed {r['seed']}): "
             f"{_fmt_case(r['case'])}",
             f"status {r['status']} in {r['wall_s']:.3f} s"
             + (f"; {r['observed'].get('message')}" if r["observed"].get("message") else "")
             + (f"; {r['error']}" if r["error"] else ""),
             "violated: " + (", ".join(r["violated"]) or "none")
             + ("; backflow" if r["backflow"] else "")]
    for e in r["events"]:
        lines.append("  event " + ", ".join(f"{k}={v:.6g}" if isinstance(v, float) else
                                            f"{k}={v}" for k, v in e.items()))
    if r["observed"]:
        lines.append("observed: " + ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else
                                              f"{k}={v!r}" for k, v in r["observed"].items()
                                              if k not in ("status", "message")))
    return "\n".join(lines)


def _brief(rec):
    o = rec["obs"]
    keep = ("status", "message", "n_steps", "t_last", "l_last", "nonfinite", "w_min", "p_max",
            "p0_max", "q0_last", "phib_min", "phib_final_max", "phib_max", "mass_error",
            "particle_mass_error", "dl_min", "plug")
    return dict(case=rec["case"], violated=rec["violated"], error=rec["error"],
                backflow=rec["backflow"], status=rec["status"], wall_s=rec["wall_s"],
                observed={k: o[k] for k in keep if k in o})


# ---------------------------------------------------------------------------------- CLI
def _count(name, value, lo=1, hi=None):
    """An integer in [lo, hi] (hi None: no bound) from an int or its text; InputError(name,
    the range) else."""
    valid = f"an integer >= {lo}" if hi is None else f"an integer in [{lo}, {hi}]"
    if isinstance(value, bool):
        raise InputError(name, valid, value)
    if isinstance(value, (int, np.integer)):
        v = int(value)
    else:
        try:
            v = int(str(value).strip())
        except (TypeError, ValueError):
            raise InputError(name, valid, value) from None
    if v < lo or (hi is not None and v > hi):
        raise InputError(name, valid, value)
    return v


def add_parser(sub):
    """Register `stress` on an argparse subparsers object."""
    s = sub.add_parser("stress", allow_abbrev=False, help="the solver on stiff and extreme "
                       "cases, checked against its invariants",
                       description="Run N short cases spanning lam = K^2/A in [1e-2, 1e3], Phi "
                       "in [0.01, 0.99], K from 0 to both sides of 4 sqrt 2, A in [1e-4, 1e4] "
                       "and clean fluid, and check every run: finite series, 0 <= phibar <= 1, "
                       "w >= 0, p <= P_w (backflow apart), fluid and particle mass balance, l "
                       "non-decreasing, a status on every run, no exception. Exit 0 if none is "
                       "violated, 1 otherwise.")
    s.add_argument("--n", metavar="N", default="500", help="number of cases, an integer >= 1 "
                   "(default 500)")
    s.add_argument("--seed", metavar="S", default="0", help="seed of the case draw, an integer "
                   ">= 0 (default 0)")
    s.add_argument("--workers", metavar="W", default="2", help="worker processes, an integer "
                   ">= 1 (default 2)")
    s.add_argument("--case", metavar="I", default=None, help="run only case I of the draw "
                   "(an integer >= 0; the same case as in any sample of more than I cases) and "
                   "print it with its events and what it violated")
    s.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    s.set_defaults(func=cmd_stress)
    return s


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    return x


def _fmt_case(c):
    o = c["options"]
    A0 = "inf" if math.isinf(c["A0"]) else repr(c["A0"])
    opts = ", ".join(f"{k}={o[k]!r}" for k in o)
    return (f"#{c['index']} [{c['kind']}] K0={c['K0']!r} A0={A0} Phi={c['Phi']!r} "
            f"lam={c['lam']:.4g} C0={c.get('C0', 0.0)!r} Qmax={c.get('Qmax', math.inf)!r}; "
            f"Options({opts})")


def format_summary(s):
    lines = [f"phasemap stress: {s['cases']} cases (seed {s['seed']}, {s['workers']} workers) in "
             f"{s['wall_s']:.1f} s; case time median {s['case_wall_s']['median']:.3f} s, "
             f"p90 {s['case_wall_s']['p90']:.3f} s, max {s['case_wall_s']['max']:.3f} s",
             "statuses: " + ", ".join(f"{k} {v}" for k, v in s["statuses"].items()),
             f"violations: {s['violations']} in {s['cases_violating']} cases",
             "per invariant:"]
    for k, v in s["counts"].items():
        lines.append(f"  {k:<14} {v}")
    lines.append(f"backflow (p > P_w with inlet flux < 0; not a violation): {s['backflow']}")
    if s["worst"]:
        lines.append("worst cases:")
        for r in s["worst"]:
            lines.append(f"  {_fmt_case(r['case'])}")
            lines.append(f"    violated: {', '.join(r['violated'])}; status {r['status']}"
                         + (f"; {r['error']}" if r["error"] else ""))
            if r["observed"]:
                lines.append("    observed: " + ", ".join(f"{k}={v!r}" if not isinstance(v, float)
                                                          else f"{k}={v:.4g}"
                                                          for k, v in r["observed"].items()))
    lines.append("slowest cases:")
    for r in s["slowest"]:
        lines.append(f"  {r['wall_s']:.3f} s {_fmt_case(r['case'])}; status {r['status']}")
    return "\n".join(lines)


def cmd_stress(args):
    n = _count("n", args.n)
    seed = _count("seed", args.seed, lo=0)
    if args.case is not None:
        r = run_one(args.case, seed)
        if args.json:
            sys.stdout.write(json.dumps(_jsonable(r), allow_nan=False) + "\n")
        else:
            print(format_one(r))
        return EXIT_OK if not r["violated"] else EXIT_VIOLATED
    workers = _count("workers", args.workers)
    s = run_stress(n=n, seed=seed, workers=workers)
    if args.json:
        sys.stdout.write(json.dumps(_jsonable(s), allow_nan=False) + "\n")
    else:
        print(format_summary(s))
    return EXIT_OK if s["violations"] == 0 else EXIT_VIOLATED


if __name__ == "__main__":           # python -m phasemap.stress [flags]: before cli.py wires it
    import argparse
    _p = argparse.ArgumentParser(prog="phasemap")
    add_parser(_p.add_subparsers(dest="command"))
    _a = _p.parse_args(["stress", *sys.argv[1:]])
    try:
        sys.exit(cmd_stress(_a))
    except InputError as _e:
        print(f"phasemap stress: error: {_e}", file=sys.stderr)
        sys.exit(2)
