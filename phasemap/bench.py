"""`phasemap bench`: the table 4 fracture from l0 to 100 l0, fixed-element against bounded mesh,
and table 5's entry case to its plug (or its ray's end when none forms).

Each configuration is timed after compilation (a warm-up run first; best of three for the
bounded ones) and its error in l(t) is measured against a reference: bounded n = 64 runs at
growth 5e-4 and 2.5e-4 per step combined by Richardson extrapolation in the step (backward Euler
is first order in dt, and that is the dominant error of the bounded mesh), with the distance of
n = 128 from n = 64 printed as the spatial check:
err = max over the run of |ln l(t) - ln l_ref(t)|, the relative error in l at equal time.
Figures are printed, never asserted.
"""
import time

import numpy as np

from solver.params import Physical
from solver.simulate import Options, simulate

TABLE4 = dict(E=50e9, nu=0.2, KIc=2.4e6, mu=0.05, Pw=16e6, l0=0.1)
GROWTH = 100.0          # l_end / l0


def l_error(t, l, t_ref, l_ref):
    """max |ln l(t) - ln l_ref(t)| over the propagating part of a curve."""
    keep = (l > 1.0 + 1e-9) & (t <= t_ref[-1])
    return float(np.max(np.abs(np.log(l[keep]) - np.interp(t[keep], t_ref, np.log(l_ref)))))


def l_reference(prm, l_end, start="griffith"):
    """l_ref(t) from l0 to l_end: bounded n = 64 at growth 5e-4 and 2.5e-4 per step, combined
    by Richardson extrapolation in the step (backward Euler is first order in dt).
    Returns (t_ref, l_ref, the 5e-4 run, the 2.5e-4 run)."""
    ref_1 = simulate(prm, Options(n=64, growth=5e-4, l_end=l_end, start=start))
    ref_2 = simulate(prm, Options(n=64, growth=2.5e-4, l_end=l_end, start=start))
    l_ref = np.geomspace(1.0 + 1e-6, l_end, 2000)
    t_ref = 2.0 * np.interp(l_ref, ref_2.l, ref_2.t) - np.interp(l_ref, ref_1.l, ref_1.t)
    return t_ref, l_ref, ref_1, ref_2


def _timed(prm, opt, repeat):
    best, r = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        r = simulate(prm, opt)
        best = min(best, time.perf_counter() - t0)
    return r, best


def run_bench(quick=False, paper=False, out=None, path="outputs/bench.md"):
    """Print the table (and write it to `path`, atomically); return its rows."""
    lines = []

    def emit(text):
        lines.append(text)
        print(text, flush=True)

    rows = _bench(quick, paper, out or emit)
    if path and out is None:
        from sweeps.atomic import atomic_text
        with atomic_text(path) as fh:
            fh.write("\n".join(lines) + "\n")
        print(f"# written to {path}")
    return rows


def _bench(quick, paper, out):
    """The measurements (dx in metres; lengths otherwise in units of l0)."""
    prm = Physical(**TABLE4)
    start = "griffith"      # time the propagation, not the closed crack's filling transient
    t0 = time.perf_counter()
    simulate(prm, Options(n=8, l_end=1.5, start=start))
    out(f"# first call in this process (numba cache load or compile): {time.perf_counter() - t0:.2f} s")
    # reference: n = 64 (space converged to ~0.05 %), backward Euler's first-order error in the
    # step removed by Richardson extrapolation in the growth per step
    t_ref, l_ref, ref_1, ref_2 = l_reference(prm, GROWTH, start)
    ref_s = simulate(prm, Options(n=128, growth=5e-4, l_end=GROWTH, start=start))
    out("# reference: bounded n=64, growth 5e-4 and 2.5e-4 per step, Richardson in the step; "
        f"n=128 differs from n=64 by {100 * l_error(ref_s.t, ref_s.l, ref_1.t, ref_1.l):.2f} % "
        f"and the step extrapolation moved l(t) by {100 * l_error(ref_2.t, ref_2.l, t_ref, l_ref):.2f} %")
    rows = []
    out(f"| {'mesh':7s} | {'resolution':28s} | {'steps':>6s} | {'cells':>5s} | {'err l(t)':>8s} | "
        f"{'wall s':>7s} | {'mass err':>8s} |")
    out("|---|---|---:|---:|---:|---:|---:|")

    def row(mesh, res, steps, cells, err, wall, mass):
        r = dict(mesh=mesh, resolution=res, steps=steps, cells=cells, err_l=err, wall_s=wall,
                 mass=mass)
        rows.append(r)
        out(f"| {r['mesh']:7s} | {r['resolution']:28s} | {r['steps']:6d} | {r['cells']:5d} | "
            f"{100 * r['err_l']:7.2f}% | {r['wall_s']:7.3f} | {r['mass']:8.1e} |")

    for n, g in ((12, 0.005), (24, 0.005), (24, 0.002), (48, 0.002), (24, 0.001), (96, 0.001)):
        r, wall = _timed(prm, Options(n=n, growth=g, l_end=GROWTH, start=start), 3)
        row("bounded", f"n={n}, growth={g}", r.n_steps, n, l_error(r.t, r.l, t_ref, l_ref), wall,
            r.mass_error)
    # the fixed elements to 100 l0 take tens of minutes (a dense solve of the growing size per
    # step): by default they stop at 10 l0, and --paper runs them to the end
    fixed = [] if quick else [(0.01, 10.0), (0.02, 10.0)] + (
        [(0.02, GROWTH), (0.01, GROWTH)] if paper else [])
    for dx, l_end in fixed:
        r, wall = _timed(prm, Options(mesh="fixed", dx=dx / TABLE4["l0"], l_end=l_end, start=start), 1)
        row("fixed", f"dx={dx} m (to {l_end:g} l0)", r.n_steps, r.w.size,
            l_error(r.t, r.l, t_ref, l_ref), wall, r.mass_error)
    rows += _bench_table5(quick, out)
    return rows


SUBSTEP_LADDER = ((12, 4), (24, 4), (24, 8), (48, 8), (96, 8), (12, 12), (24, 12), (24, 16),
                  (48, 16), (24, 20), (12, 22), (24, 26))


def substep_ladder(out=print, ladder=SUBSTEP_LADDER):
    """`phasemap bench --substeps`: the calibration of solver.simulate.transport_substeps, the
    explicit transport sub-steps of table 5's entry ray to l = 200 m (2000 l0) against the tip
    grading, measured beside the estimate the n_tip budget uses (about 2.5 min in all)."""
    from solver.simulate import SUBSTEP_BUDGET, tip_graded_faces, transport_substeps
    from .convergence import TABLE5
    ph = Physical(**TABLE5)
    simulate(ph, Options(n=8, n_tip=2, start="griffith", l_end=20.0))     # compile / load
    out(f"# explicit transport sub-steps, table 5 entry ray to 200 m (budget {SUBSTEP_BUDGET:.0e})")
    out(f"| {'n + n_tip':9s} | {'l/smallest':>10s} | {'steps':>6s} | {'sub-steps':>9s} | "
        f"{'estimate':>9s} | {'est/meas':>8s} | {'wall s':>7s} |")
    out("|---|---:|---:|---:|---:|---:|---:|")
    rows = []
    for n, nt in ladder:
        r, wall = _timed(ph, Options(n=n, n_tip=nt, start="griffith", l_end=2000.0,
                                     stop_at_plug=True), 1)
        faces = tip_graded_faces(n, nt)
        est = transport_substeps(n, nt)
        rows.append(dict(n=n, n_tip=nt, substeps=r.substeps, estimate=est, wall_s=wall))
        out(f"| {f'{n}+{nt}':9s} | {1.0 / (faces[-1] - faces[-2]):10.0f} | {r.n_steps:6d} | "
            f"{r.substeps:9d} | {est:9.3g} | {est / r.substeps:8.2f} | {wall:7.2f} |")
    return rows


def _bench_table5(quick, out):
    """The issue's speed case: table 5's entry case (lam = 2.5, Phi = 0.2, Griffith start) on
    the bounded mesh, run to its plug or, when none forms, to the end of its ray (l = 200 m, as
    in the cube), stopping at the plug as a bisection does. The error of the event times is
    against the finest run of the ladder."""
    from .convergence import TABLE5, event_si
    ph = Physical(**TABLE5)
    ladder = ((12, 4), (24, 8)) if quick else ((12, 4), (24, 8), (48, 16))
    runs = []
    for n, nt in ladder:
        opt = Options(n=n, n_tip=nt, start="griffith", l_end=2000.0, stop_at_plug=True)
        r, wall = _timed(ph, opt, 1)
        runs.append((n, nt, r, wall))
    out("")
    out("# table 5 entry case (lam = 2.5, Phi = 0.2, Griffith start) to its plug or to l = 200 m; "
        "errors against the finest run")
    out(f"| {'resolution':14s} | {'steps':>6s} | {'substeps':>8s} | {'t_entry s':>9s} | "
        f"{'err':>6s} | {'plug':5s} | {'t_plug s':>8s} | {'end l m':>7s} | {'wall s':>6s} |")
    out("|---|---:|---:|---:|---:|---|---:|---:|---:|")
    te_fin = event_si(runs[-1][2], ph, "entry")
    rows = []
    for n, nt, r, wall in runs:
        te, tp = event_si(r, ph, "entry"), event_si(r, ph, "plug")
        err = abs(te / te_fin - 1.0)
        rows.append(dict(mesh="bounded", resolution=f"table5 n={n}+{nt}", steps=r.n_steps,
                         t_entry=te, err_t_entry=err, plug=r.plug, t_plug=tp, wall_s=wall))
        tp_s = "-" if not np.isfinite(tp) else f"{tp:8.2f}"
        out(f"| {f'n={n}+{nt}':14s} | {r.n_steps:6d} | {r.substeps:8d} | {te:9.2f} | "
            f"{100 * err:5.2f}% | {r.plug:5s} | {tp_s:>8s} | {r.l[-1] * ph.l0:7.1f} | {wall:6.2f} |")
    return rows
