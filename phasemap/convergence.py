"""`phasemap convergence`: each reported quantity's error against the wall time it cost.

For a ladder of resolutions (cells n, tip cells, growth per step; the paper's element size dx)
it measures, against analytic or self-similar references (or, for the plugging case, against
the finest run with a Richardson estimate where the observed order is clear):
  griffith     opening (max relative, away from the tip cell) and K_I vs Sneddon (eqs. 6.1-6.2);
  chebyshev    opening under p = (12x^2 + 2)/16 (closed form sqrt(1 - x^2)(1 + x^2));
  kgd          l, w(0), p(0) at t = 100 s, table 2, vs solver.reference.kgd_solution (bounded
               mesh; the fixed one needs 240 elements by then and is compared on table 4);
  exponential  growth rate c of l ~ exp(c t/T*) at K = 0 vs solver.reference (c = 3.579107);
  table4       l(t) from l0 to 10 l0, bounded and fixed meshes, vs a Richardson reference;
  table5       t_entry (and t_plug / l_plug when a plug forms) and the tip pile's peak phibar vs
               the finest run: closed start to 40 m up to n = 96 + 32 at tip_ratio 1.5, and
               table 5's ray to 200 m (Griffith start) from 48 + 16 on by halving every cell
               (96 + 32, 192 + 64 with tip_ratio -> sqrt(tip_ratio): bench.RATIO_LADDER);
  fig6         the paper's mesh study (table 3, Pw = 2 MPa, a = 0.01 mm, Griffith start):
               l and w(0) at t = 70.1 s on its fixed elements 0.02 / 0.01 / 0.005 m and on the
               bounded mesh, vs the finest bounded run;
  plug_phib    the plug's kind and time against its jamming threshold (0.95, 0.99, 0.999);
  frozen ramp  the jammed-cell time with the fluid frozen (phasemap.ramp_jam): the first
               crossings of phibar = 0.5 ... 0.99 on 50 ... 800 cells, against their Richardson
               limits (how fast a jammed cell can converge when only the transport errs);
  leak-off     the named leak-off plugs (table2-screenout, table2-midplug) on a ladder that
               halves every cell and the step (24 + 8 -> 96 + 32), Godunov and MUSCL without
               sub-cells (parts leakoff, leakoff_muscl), and at the leak-off plan's resolution
               (32 sub-cells, implicit MUSCL) and twice it, with table5-leakoff too
               (leakoff_plan_resolution); and
               every plugged ray of the leak-off plan at its resolution and twice it
               (phasemap.plug_ladder; leakoff_plan);
  lambda_c     lam_c(Phi = 0.2) by bisection at three resolutions;
  paper        the paper scheme (solver.simulate.PAPER, a diagnostic) at its element sizes
               0.02 / 0.01 / 0.005 m: table 5 (lam = 2.50 and 4.00) and the rays either side
               of its lam_c(0.6) (lam = 100, 300): plug kind (in the resolution column),
               t_entry, t_plug, l_plug, x_plug against the finest; lam_c(Phi) per element size.
Writes outputs/convergence.csv (its first column the part: `parts`), outputs/work_precision.png
and outputs/fig6_mesh.png (the paper's fig. 6 panels from the fig6 runs); figures are printed,
never asserted. `run(only=...)` recomputes some parts and keeps the other parts' rows.
"""
import csv
import math
import time
from pathlib import Path

import numpy as np

from solver.elasticity import influence_matrix, opening_profile, stress_intensity
from solver.params import Dimensionless, InputError, Physical
from solver.reference import exponential_growth, griffith_KI, kgd_solution, sneddon_opening
from solver.simulate import Options, load_kernels, simulate
from sweeps.atomic import atomic_text
from . import ramp_jam

TABLE2 = dict(E=30e9, nu=0.35, KIc=1e6, mu=0.01, Pw=1e6, l0=0.5, inlet="rate", Q0=5e-4)
TABLE4 = dict(E=50e9, nu=0.2, KIc=2.4e6, mu=0.05, Pw=16e6, l0=0.1)
TABLE5 = dict(E=20e9, nu=0.2, KIc=1.1e6, mu=0.05, Pw=2e6, l0=0.1, a=1.183e-4, Phi=0.2)
COLUMNS = ("part", "quantity", "mesh", "resolution", "value", "reference", "error", "wall_s")


def _timed(fn, *a, **k):
    t0 = time.perf_counter()
    out = fn(*a, **k)
    return out, time.perf_counter() - t0


def event_si(r, ph, kind, key="t"):
    """An event's time [s] or length [m] (key "t" or "l") in SI; NaN when it did not happen."""
    e = r.event(kind)
    return np.nan if e is None else e[key] * (ph.T_star if key == "t" else ph.l0)


def griffith_rows(ns=(5, 10, 20, 40, 80)):
    rows = []
    for n in ns:
        def solve(p):
            xi_f = np.linspace(0.0, 1.0, n + 1)
            xc = 0.5 * (xi_f[1:] + xi_f[:-1])
            return xi_f, np.linalg.solve(influence_matrix(xi_f), p(xc))
        (xi_f, w), wall = _timed(solve, np.ones_like)
        x = np.linspace(0.0, 1.0 - 1.0 / n, 200)
        ref = sneddon_opening(x, 1.0, 1.0, 1.0)
        err = float(np.max(np.abs(opening_profile(x, xi_f, w, 1.0) / ref - 1.0)))
        rows.append(("griffith opening", "bounded", f"n={n}", np.nan, np.nan, err, wall))
        K = stress_intensity(w[-1], xi_f, 1.0) / (4 * math.sqrt(2 / math.pi))
        rows.append(("griffith K_I", "bounded", f"n={n}", K, griffith_KI(1.0, 1.0),
                     abs(K / griffith_KI(1.0, 1.0) - 1.0), wall))
        (xi_f, w), wall = _timed(solve, lambda x: (12 * x ** 2 + 2) / 16)
        ref = np.sqrt(1 - x ** 2) * (1 + x ** 2)     # its closed-form opening (tests/test_elasticity)
        err = float(np.max(np.abs(opening_profile(x, xi_f, w, 1.0) - ref)) / ref[0])
        rows.append(("chebyshev opening", "bounded", f"n={n}", np.nan, np.nan, err, wall))
    return rows


def kgd_rows(ns=(12, 24, 48, 96), dxs=()):
    ph = Physical(**TABLE2)
    t_s = 100.0
    lr, wr, pr = kgd_solution(np.array([t_s]), ph.Ep, ph.mup, ph.Kp, ph.Q0)
    rows = []
    configs = [("bounded", f"n={n}", Options(n=n, t_end=t_s / ph.T_star)) for n in ns]
    configs += [("fixed", f"dx={dx} m", Options(mesh="fixed", dx=1.0 / round(ph.l0 / dx),
                                                 t_end=t_s / ph.T_star)) for dx in dxs]
    for mesh, res, opt in configs:
        r, wall = _timed(simulate, ph, opt)
        t = r.t * ph.T_star
        for name, series, scale, ref in (("kgd l", r.l, ph.l0, lr[0]), ("kgd w(0)", r.w0, ph.W_scale, wr[0]),
                                         ("kgd p(0)", r.p0, ph.Pw, pr[0])):
            v = float(np.interp(t_s, t, series)) * scale
            rows.append((name, mesh, res, v, ref, abs(v / ref - 1.0), wall))
    return rows


def exponential_rows(configs=((12, 0.002), (24, 0.004), (24, 0.002), (24, 0.001), (48, 0.002), (96, 0.002))):
    c_ref = exponential_growth()[0]
    rows = []
    for n, g in configs:
        r, wall = _timed(simulate, Dimensionless(K0=0.0), Options(n=n, growth=g, start="griffith", l_end=1e3))
        i = np.searchsorted(r.l, 100.0)
        c = math.log(r.l[-1] / r.l[i]) / (r.t[-1] - r.t[i])
        rows.append(("exponential rate c", "bounded", f"n={n}, growth={g}", c, c_ref, abs(c / c_ref - 1), wall))
    return rows


def table4_rows(l_end=10.0, bounded=((12, 0.005), (24, 0.005), (24, 0.002), (48, 0.002), (48, 0.001)),
                dxs=(0.02, 0.01, 0.005)):
    from .bench import l_error, l_reference
    prm = Physical(**TABLE4)
    start = "griffith"
    t_ref, l_ref, _, _ = l_reference(prm, l_end, start)
    rows = []
    for n, g in bounded:
        r, wall = _timed(simulate, prm, Options(n=n, growth=g, l_end=l_end, start=start))
        rows.append(("table4 l(t)", "bounded", f"n={n}, growth={g}", np.nan, np.nan,
                     l_error(r.t, r.l, t_ref, l_ref), wall))
    for dx in dxs:
        r, wall = _timed(simulate, prm, Options(mesh="fixed", dx=1.0 / round(TABLE4["l0"] / dx),
                                                l_end=l_end, start=start))
        rows.append(("table4 l(t)", "fixed", f"dx={dx} m", np.nan, np.nan,
                     l_error(r.t, r.l, t_ref, l_ref), wall))
    return rows


def fig6_rows(dxs=(0.02, 0.01, 0.005), ladder=((12, 4), (24, 8), (48, 16)), t_s=70.1,
              plot_path=None):
    """Fig. 6's mesh study: l and w(0) at t = 70.1 s, the paper's fixed elements and the bounded
    mesh, against the finest bounded run (the fixed mesh is first order in dx, so its own
    ladder converges onto that value only slowly; the rows show it). With plot_path, also the
    paper's two panels: w(0) against t, and phibar along the crack at 70.1 s."""
    from .cases import physical
    ph = physical("fig6-mesh")
    t_end = t_s / ph.T_star
    configs = [("fixed", f"dx={dx} m", Options(mesh="fixed", dx=dx / ph.l0, start="griffith",
                                                t_end=1.05 * t_end, profile_times=(t_end,)))
               for dx in dxs]
    configs += [("bounded", f"n={n}, n_tip={nt}", Options(n=n, n_tip=nt, start="griffith",
                                                          t_end=t_end, profile_times=(t_end,)))
                for n, nt in ladder]
    runs = []
    for mesh, res, opt in configs:
        r, wall = _timed(simulate, ph, opt)
        # the fixed scheme's last step overshoots t_end (dt is its unknown): read l(t) there
        runs.append((mesh, res, np.interp(t_end, r.t, r.l) * ph.l0,
                     np.interp(t_end, r.t, r.w0) * ph.W_scale, wall, r))
    l_fin, w_fin = runs[-1][2], runs[-1][3]
    rows = []
    for mesh, res, l70, w70, wall, _ in runs:
        rows.append(("fig6 l(70.1 s) [m]", mesh, res, l70, l_fin, abs(l70 / l_fin - 1), wall))
        rows.append(("fig6 w(0, 70.1 s) [m]", mesh, res, w70, w_fin, abs(w70 / w_fin - 1), wall))
    if plot_path is not None:
        _plot_fig6([(mesh, res, r) for mesh, res, _, _, _, r in runs], ph, t_s, plot_path)
    return rows


def _plot_fig6(runs, ph, t_s, path):
    """The paper's fig. 6 panels from our runs: (a) w(0, t), (b) phibar(x) at t = t_s."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    with plt.rc_context({"font.size": 8}):
        fig, (a, b) = plt.subplots(1, 2, figsize=(8, 3.2))
        for k, (mesh, res, r) in enumerate(runs):
            style = dict(ls="--" if mesh == "fixed" else "-", lw=1.0,
                         color=plt.get_cmap("tab10").colors[k % 10], label=f"{mesh} {res}")
            keep = r.t <= t_s / ph.T_star * (1 + 1e-9)
            a.plot(r.t[keep] * ph.T_star, r.w0[keep] * ph.W_scale * 1e3, **style)
            pr = r.profiles[0]
            b.plot(pr["x"] * ph.l0, pr["phib"], **style)
        a.set_xlabel("t [s]")
        a.set_ylabel("w(0) [mm]")
        a.set_title("(a) opening at the inlet")
        b.set_xlabel("x [m]")
        b.set_ylabel(r"$\bar\phi$")
        b.set_title(f"(b) concentration at t = {t_s:g} s")
        a.legend(fontsize=6)
        fig.suptitle("fig. 6 mesh study (table 3, Pw = 2 MPa, a = 0.01 mm, Griffith start)",
                     fontsize=8)
        fig.tight_layout()
        fig.savefig(path, metadata={"Software": None})
        plt.close(fig)


def table5_rows(ladder=((12, 4, 1.5), (24, 8, 1.5), (48, 16, 1.5), (96, 32, 1.5)), l_end=400.0,
                start="closed", label="table5"):
    """Table 5 (the paper's entry case): entry, plug, and the tip pile, vs the finest run.
    ladder: (n, n_tip, tip_ratio) triples (bench.RATIO_LADDER halves every cell per level);
    implicit transport (the default)."""
    ph = Physical(**TABLE5)
    runs = []
    for n, nt, ratio in ladder:
        r, wall = _timed(simulate, ph, Options(n=n, n_tip=nt, tip_ratio=ratio, l_end=l_end,
                                               start=start, stop_at_plug=True))
        runs.append((f"n={n}, n_tip={nt}" + ("" if ratio == 1.5 else f", r={ratio:.4g}"), r, wall))
    fin = runs[-1][1]
    rows = []

    quantities = ((f"{label} t_entry [s]", lambda r: event_si(r, ph, "entry", "t")),
                  (f"{label} t_plug [s]", lambda r: event_si(r, ph, "plug", "t")),
                  (f"{label} l_plug [m]", lambda r: event_si(r, ph, "plug", "l")),
                  (f"{label} tip pile phibar_max", lambda r: r.phib_max))
    for name, f in quantities:
        vals = [f(r) for _, r, _ in runs]
        ref = vals[-1]
        if len(vals) >= 3 and all(np.isfinite(vals[-3:])):
            d1, d2 = vals[-2] - vals[-3], vals[-1] - vals[-2]
            if d1 != 0 and 0 < d2 / d1 <= 0.6:    # a clear order (> 0.7): Richardson
                ref = vals[-1] + d2 * (d2 / d1) / (1 - d2 / d1)
        for (res, r, wall), v in zip(runs, vals):
            err = abs(v / ref - 1.0) if np.isfinite(v) and np.isfinite(ref) and ref != 0 else np.nan
            rows.append((name, "bounded", res, v, ref, err, wall))
    return rows


def plug_threshold_rows(thresholds=(0.95, 0.99, 0.999)):
    """Sensitivity of the plug to its jamming threshold plug_phib: the kind must not move, the
    time may. Two runs that plug: the donor-cell reading of table 5 (tip) and a dense slurry
    far past threshold (entry, stress case #60). Error = relative change of t_plug from 0.99."""
    ph = Physical(**TABLE5)
    runs = {
        "table5 donor (tip)": (ph, dict(n=24, n_tip=8, start="griffith", transport="donor",
                                        blocking_at="upwind", t_end=150.0 / ph.T_star, l_end=2000.0)),
        "dense slurry #60 (entry)": (Dimensionless(K0=0.1262789179401319, A0=0.05481467450925798,
                                                   Phi=0.9897146955263355),
                                     dict(n=14, n_tip=4, l_end=1.346151, t_end=10.958012)),
    }
    rows = []
    for name, (prm, kw) in runs.items():
        got = []
        for th in thresholds:
            r, wall = _timed(simulate, prm, Options(plug_phib=th, stop_at_plug=True, **kw))
            p = r.event("plug")
            got.append((th, r.plug, p["t"] if p else np.nan, wall))
        ref = dict((th, t) for th, _, t, _ in got).get(0.99, np.nan)
        for th, kind, t, wall in got:
            err = abs(t / ref - 1) if np.isfinite(t) and np.isfinite(ref) else np.nan
            rows.append((f"plug_phib sensitivity: {name} -> {kind}", "bounded", f"plug_phib={th}",
                         t, ref, err, wall))
    return rows


# the named leak-off cases: how far (in s) their ladder runs (past the first jam and the first
# arrest at every rung; the screen-out jams, releases and re-jams: a stick-slip) and when the
# tip pile's peak phibar is compared (while it grows, before any rung jams)
LEAKOFF_CASES = {"table2-screenout": (25.0, 5.0), "table2-midplug": (12.0, 7.0)}
# at the plan's resolution also table 5 with leak-off (pressure inlet, pump limit, Griffith
# start; its tip plug near 1266 s at 1x, 30 s per run there)
LEAKOFF_PLAN_CASES = {**LEAKOFF_CASES, "table5-leakoff": (4000.0, 1000.0)}
# the default resolution of a run with particles, then every cell and the step divided by
# 2 and 4 (sweeps.rays.refine_options, as the plan ladder: n, n_tip doubled, tip_ratio -> its
# square root, growth, dphib_max, dw_max halved; refining space alone leaves backward Euler's
# own time diffusion behind); (refine factor, transport) per rung, the last is the reference
LEAKOFF_BASE = dict(n=24, n_tip=8, tip_ratio=1.5)
LEAKOFF_LADDER = ((1, "godunov"), (2, "godunov"), (4, "godunov"))
# the same with the second-order MUSCL transport (explicit CFL sub-steps): it resolves the
# deposit about as the first-order flux does on twice the cells, and the plug still moves
LEAKOFF_LADDER_MUSCL = tuple((f, "muscl") for f, _ in LEAKOFF_LADDER)
LEAKOFF_CROSSINGS = (0.9, 0.95)   # the pile's peak phibar: first crossings (beside plug_phib)
KIND_THRESHOLDS = ((1.0 / 3.0, 2.0 / 3.0), (0.25, 0.75), (0.4, 0.6))


def _first_arrest(res):
    """The first arrest after particles entered (the jam or the choking pile stops the front),
    or None."""
    entry = res.event("entry")
    return next((e for e in res.events if e["kind"] == "arrest" and entry is not None
                 and e["t"] >= entry["t"]), None)


def _relative_error(v, ref):
    """|v / ref - 1|; NaN where either is missing, or where ref = 0 and v is not (0 if both)."""
    if not (np.isfinite(v) and np.isfinite(ref)):
        return np.nan
    if ref == 0.0:
        return 0.0 if v == 0.0 else np.nan
    return abs(v / ref - 1.0)


def _first_crossing(r, c):
    """The first recorded time at which the largest cell phibar reaches c, or NaN."""
    k = int(np.argmax(r.phib_peak >= c))
    return float(r.t[k]) if r.phib_peak[k] >= c else np.nan


def _at(series, t, when):
    """The series' value at the last recorded state at or before `when` (no interpolation)."""
    k = int(np.searchsorted(np.asarray(t), when, side="right")) - 1
    return float(np.asarray(series)[max(k, 0)])


def leakoff_rows(cases=LEAKOFF_CASES, ladder=LEAKOFF_LADDER, sensitivity=True, base=LEAKOFF_BASE,
                 resolution=None):
    """The named leak-off plugs on a ladder (issue 12: at the default resolution and finer,
    errors against the last rung, in SI): the plug (first cell at phibar >= plug_phib) with its
    kind, time and length; the first arrest after entry; the pile's peak phibar at the case's
    probe time (LEAKOFF_CASES); the plug's kind under other entry/mid/tip thresholds on x_plug/l
    (plug_entry_max, plug_tip_min), and t_plug against the jamming threshold plug_phib.
    resolution: Options of every rung (a dict with subcells and transport_stepping, which the
    rows' names then carry, and any other), by default none (Godunov implicit, MUSCL explicit)."""
    from . import cases as named
    rows = []
    for name, (horizon, probe) in cases.items():
        ph = named.physical(name)
        start = named.get(name).get("start", "closed")     # the case's own start
        got = []
        for f, transport in ladder:
            extra = resolution or dict(transport_stepping="implicit" if transport == "godunov"
                                       else "explicit")
            extra = dict(extra, start=start)
            opt = _leakoff_options(base, f, horizon / ph.T_star, transport=transport, **extra)
            r, wall = _timed(simulate, ph, opt)
            res = (f"{transport} n={opt.n}+{opt.n_tip} r={opt.tip_ratio:.3g} growth="
                   f"{opt.growth:g} dphib={opt.dphib_max:g}"
                   + (f" fall={opt.dphib_fall_max:g}" if opt.dphib_fall_max else ""))
            got.append((f"{res}: {_plug_kind(r)}", r, wall, _leakoff_quantities(r, ph, probe)))
        ref = got[-1][3]
        if resolution:
            tag = (f" [{ladder[-1][1]} {resolution['transport_stepping']} K="
                   f"{resolution['subcells']}]")
        else:
            tag = "" if ladder[-1][1] == "godunov" else f" [{ladder[-1][1]}]"
        for res, r, wall, qs in got:
            for q, v in qs.items():
                rv = ref.get(q, np.nan)
                rows.append((f"leak-off {name}{tag} {q}", "bounded", res, v, rv,
                             _relative_error(v, rv), wall))
        for th in (0.95, 0.999) if sensitivity else ():
            r, wall = _timed(simulate, ph, _leakoff_options(base, ladder[0][0], horizon / ph.T_star,
                                                            plug_phib=th, stop_at_plug=True))
            p, p0 = r.event("plug"), got[0][1].event("plug")
            v = p["t"] * ph.T_star if p else np.nan
            rv = p0["t"] * ph.T_star if p0 else np.nan
            err = abs(v / rv - 1) if np.isfinite(v) and np.isfinite(rv) else np.nan
            rows.append((f"leak-off {name} plug_phib sensitivity -> {r.plug}", "bounded",
                         f"plug_phib={th}", v, rv, err, wall))
    return rows


def leakoff_plan_rows():
    """Every plugged ray of the leak-off plan (sweeps/plans/leakoff.toml) at its resolution
    and at twice it (phasemap.plug_ladder.plan_plug_rows, on a 2-worker local dask cluster)."""
    from sweeps.driver import cluster
    from sweeps.plan import load
    from .cli_maps import PLANS
    from .plug_ladder import plan_plug_rows
    with cluster(2, quiet=True) as client:       # the rays are independent: a local cluster
        return plan_plug_rows(load(PLANS / "leakoff.toml"), ladder=(1, 2), client=client)


def leakoff_plan_resolution_rows(ladder=(1, 2), cases=LEAKOFF_PLAN_CASES):
    """The named leak-off plugs at the leak-off plan's particle sub-cells and transport (the
    resolution its cube runs at: sweeps/plans/leakoff.toml, 32 sub-cells, implicit MUSCL) and
    at twice it (issue 12's "at the default resolution and at twice it"), the same ladder as
    leakoff_rows otherwise (to the plug: its quantities after it are not the question here)."""
    from sweeps.plan import load
    from .cli_maps import PLANS
    plan = load(PLANS / "leakoff.toml")
    return leakoff_rows(cases, ladder=tuple((f, plan.transport) for f in ladder), sensitivity=False,
                        resolution=dict(subcells=plan.subcells, stop_at_plug=True,
                                        transport_stepping=plan.transport_stepping,
                                        dphib_fall_max=plan.dphib_fall_max,
                                        dw_thin=plan.dw_thin))


def _leakoff_options(base, f, t_end, **kw):
    """The Options of a leak-off ladder rung: `base` (and kw) refined by f."""
    from sweeps.rays import refine_options
    return refine_options(Options(**base, t_end=t_end, max_steps=200_000, **kw), f)


def _plug_kind(r):
    """The plug's kind, with x_plug/l and the kinds under the other place thresholds."""
    p = r.event("plug")
    if p is None:
        return r.plug
    xl = p["x"] / p["l"]
    other = "/".join(("entry" if xl < lo else "tip" if xl > hi else "mid")
                     for lo, hi in KIND_THRESHOLDS[1:])
    return f"{r.plug} (x/l={xl:.2f}; at 1/4-3/4, 0.4-0.6: {other})"


def _leakoff_quantities(r, ph, probe):
    """The ladder's quantities of one leak-off run, in SI (NaN where the event is missing)."""
    p, a = r.event("plug"), _first_arrest(r)
    nan = np.nan
    return {"t_plug [s]": p["t"] * ph.T_star if p else nan,
            "l_plug [m]": p["l"] * ph.l0 if p else nan,
            "t_arrest [s] (first after entry)": a["t"] * ph.T_star if a else nan,
            "l_arrest [m] (first after entry)": a["l"] * ph.l0 if a else nan,
            **{f"t of peak phibar >= {c:g} [s]": _first_crossing(r, c) * ph.T_star
               for c in LEAKOFF_CROSSINGS},
            f"peak phibar at {probe:g} s": _at(r.phib_peak, r.t * ph.T_star, probe)}


def lambda_c_rows(ladder=((8, 2), (12, 4), (24, 8)), Phi=0.2):
    from sweeps.bisect import Bracket
    from sweeps.plan import Plan
    from sweeps.rays import ray_spec, run_ray
    rows = []
    for n, nt in ladder:
        plan = Plan(n=n, n_tip=nt, tip_cell=0.1 * 24 / n)
        b = Bracket(Phi, plan.bisect_lo, plan.bisect_hi, plan.bisect_tol, plan.bisect_lam_min,
                    plan.bisect_lam_max)
        t0 = time.perf_counter()
        while b.outcome is None:
            for lam in b.wants(1):
                b.took(lam, run_ray(ray_spec(plan, lam, Phi, what="plug"))["plug"])
        wall = time.perf_counter() - t0
        lc = b.lambda_c if b.lambda_c is not None else np.nan
        rows.append((f"lambda_c(Phi={Phi}) [{b.outcome}]", "bounded", f"n={n}, n_tip={nt}", lc,
                     np.nan, np.nan, wall))
    fin = rows[-1][3]
    return [r[:4] + (fin, abs(r[3] / fin - 1) if np.isfinite(r[3]) and np.isfinite(fin) else np.nan, r[6])
            for r in rows]


PAPER_DXS = (0.02, 0.01, 0.005)         # m, on l0 = 0.1 m: the paper's fig. 6 element sizes


def paper_rows(dxs=PAPER_DXS, rays=((0.6, 100.0), (0.6, 300.0))):
    """The paper scheme under refinement: does its plug persist, drift or vanish as the elements
    shrink? Table 5's two cases (SI) and two rays of the paper plan (dimensionless, the same
    l0 = 0.1 m element sizes), each to its plug; errors against the finest element size."""
    from .cases import physical
    from sweeps.plan import load
    from sweeps.rays import ray_spec, run_ray
    from .cli_maps import PLANS
    rows = []
    for case in ("table5-entry", "table5-tip"):
        ph = physical(case)
        runs = []
        for dx in dxs:
            r, wall = _timed(simulate, ph, Options.paper(dx=dx / ph.l0, stop_at_plug=True,
                                                         t_end=300.0 / ph.T_star))
            ev = {k: event_si(r, ph, *k) for k in (("entry", "t"), ("plug", "t"), ("plug", "l"))}
            ev[("plug", "x")] = event_si(r, ph, "plug", "x") if r.event("plug") else np.nan
            runs.append((f"dx={dx} m: {r.plug}", ev, wall))
        rows += _paper_ladder(f"paper {case} (lam={ph.groups()['lam']:.2f})", runs, "s", "m")
    for Phi, lam in rays:
        runs = []
        for dx in dxs:
            pl = load(PLANS / "paper.toml", [f"dx={dx / 0.1:.12g}"])
            rec = run_ray(ray_spec(pl, lam, Phi, what="plug"))
            ev = {("entry", "t"): rec["t_entry"], ("plug", "t"): rec["t_plug"],
                  ("plug", "l"): rec["l_plug"], ("plug", "x"): rec["x_plug"]}
            runs.append((f"dx={dx / 0.1:.12g} l0: {rec['plug']}",
                         {k: np.nan if v is None else v for k, v in ev.items()}, rec["wall_s"]))
        rows += _paper_ladder(f"paper ray Phi={Phi} lam={lam:g}", runs, "T*", "l0")
    return rows


def _paper_ladder(name, runs, tu, lu):
    """Rows of one refinement ladder: each event quantity against the finest run."""
    rows = []
    for (kind, key), label in ((("entry", "t"), f"t_entry [{tu}]"), (("plug", "t"), f"t_plug [{tu}]"),
                               (("plug", "l"), f"l_plug [{lu}]"), (("plug", "x"), f"x_plug [{lu}]")):
        ref = runs[-1][1][(kind, key)]
        for res, ev, wall in runs:
            v = ev[(kind, key)]
            err = abs(v / ref - 1.0) if np.isfinite(v) and np.isfinite(ref) and ref != 0 else np.nan
            rows.append((f"{name} {label}", "fixed (paper)", res, v, ref, err, wall))
    return rows


def paper_lambda_c_rows(dxs=(0.2, 0.1, 0.05), Phis=(0.2, 0.6)):
    """lam_c(Phi) of the paper scheme per element size (dx in l0 = 0.02 / 0.01 / 0.005 m on
    l0 = 0.1 m), by the plan's own bisection (sweeps/plans/paper.toml), run serially here."""
    from sweeps.bisect import Bracket
    from sweeps.plan import load
    from sweeps.rays import ray_spec, run_ray
    from .cli_maps import PLANS
    rows = []
    for Phi in Phis:
        got = []
        for dx in dxs:
            plan = load(PLANS / "paper.toml", [f"dx={dx}"])
            b = Bracket(Phi, plan.bisect_lo, plan.bisect_hi, plan.bisect_tol,
                        plan.bisect_lam_min, plan.bisect_lam_max)
            t0 = time.perf_counter()
            while b.outcome is None:
                for lam in b.wants(1):
                    b.took(lam, run_ray(ray_spec(plan, lam, Phi, what="plug"))["plug"])
            got.append((dx, b, time.perf_counter() - t0))
        fin = got[-1][1].lambda_c
        for dx, b, wall in got:
            lc = np.nan if b.lambda_c is None else b.lambda_c
            ref = np.nan if fin is None else fin
            err = abs(lc / ref - 1) if np.isfinite(lc) and np.isfinite(ref) else np.nan
            rows.append((f"paper lambda_c(Phi={Phi}) [{b.outcome}: {b.reason or 'bracket'}]",
                         "fixed (paper)", f"dx={dx:g} l0 ({b.lo:.4g}, {b.hi:.4g})", lc, ref, err,
                         wall))
    return rows


def parts(out, quick=False):
    """The ladders of `phasemap convergence` by name, in the CSV's order (quick: the shorter
    ones of --quick, a subset)."""
    fig6 = Path(out) / "fig6_mesh.png"
    from .bench import RATIO_LADDER
    if quick:
        return {
            "griffith": griffith_rows, "kgd": lambda: kgd_rows(ns=(12, 24, 48)),
            "exponential": lambda: exponential_rows(((12, 0.002), (24, 0.002), (48, 0.002))),
            "table4": lambda: table4_rows(bounded=((12, 0.005), (24, 0.002), (48, 0.002)),
                                          dxs=(0.02, 0.01)),
            "fig6": lambda: fig6_rows(dxs=(0.02, 0.01), ladder=((24, 8), (48, 16)),
                                      plot_path=fig6),
            "table5": lambda: table5_rows(ladder=((12, 4, 1.5), (24, 8, 1.5)), l_end=200.0),
            "plug_phib": plug_threshold_rows,
            "leakoff": lambda: leakoff_rows(ladder=LEAKOFF_LADDER[:2]),
            "lambda_c": lambda: lambda_c_rows(ladder=((8, 2), (12, 4))),
            "paper": lambda: paper_rows(dxs=(0.02, 0.01)),
            "paper_lambda_c": lambda: paper_lambda_c_rows(dxs=(0.2, 0.1))}
    return {
        "griffith": griffith_rows, "kgd": kgd_rows, "exponential": exponential_rows,
        "table4": table4_rows, "fig6": lambda: fig6_rows(plot_path=fig6),
        "table5": table5_rows,
        "table5_200m": lambda: table5_rows(RATIO_LADDER, l_end=2000.0, start="griffith",
                                           label="table5 200 m (halving)"),
        "plug_phib": plug_threshold_rows, "frozen_ramp": ramp_jam.rows,
        "leakoff": leakoff_rows,
        "leakoff_muscl": lambda: leakoff_rows(ladder=LEAKOFF_LADDER_MUSCL, sensitivity=False),
        "leakoff_plan_resolution": leakoff_plan_resolution_rows,
        "leakoff_plan": leakoff_plan_rows, "lambda_c": lambda_c_rows, "paper": paper_rows,
        "paper_lambda_c": paper_lambda_c_rows}


PART_NAMES = tuple(parts("outputs"))


def run(quick=False, out="outputs", only=None):
    """All ladders (or the parts named in `only`, whose rows replace theirs in the CSV already
    in `out` while the other parts' rows stay); writes the CSV and the plot; returns the rows."""
    out = Path(out)
    todo = parts(out, quick)
    kept = {}
    if only:                            # checked before anything is computed or written
        unknown = [p for p in only if p not in todo]
        if unknown:
            raise InputError("only", "one of " + ", ".join(todo), ",".join(unknown))
        kept = _read_csv(out / "convergence.csv")
        todo = {k: v for k, v in todo.items() if k in only}
    load_kernels()
    out.mkdir(parents=True, exist_ok=True)
    got = {}
    for name, part in todo.items():
        got[name] = [(name,) + tuple(r) for r in part()]
        for r in got[name]:
            print(_fmt(r[1:]), flush=True)
    order = list(PART_NAMES) + [p for p in kept if p not in PART_NAMES]
    rows = [r for p in order for r in got.get(p, kept.get(p, []))]
    _write_csv(rows, out / "convergence.csv")
    plot([r[1:] for r in rows], out / "work_precision.png")
    print(f"# written {out / 'convergence.csv'}, {out / 'work_precision.png'}"
          + (f" and {out / 'fig6_mesh.png'}" if "fig6" in todo else ""))
    return rows


def _read_csv(path):
    """The rows of an existing convergence.csv by part (for --only); its numbers as floats."""
    if not path.exists():
        raise InputError("out", f"a directory holding {path.name} for --only to update (run "
                         "`phasemap convergence` once, or give --out where it is)", str(path.parent))
    with open(path, newline="") as f:
        lines = list(csv.reader(f))
    if not lines or tuple(lines[0]) != COLUMNS:
        raise InputError("out", f"a directory whose {path.name} has the columns "
                         f"{','.join(COLUMNS)} (for --only to update)",
                         ",".join(lines[0]) if lines else "an empty file")
    kept = {}
    for r in lines[1:]:
        kept.setdefault(r[0], []).append(
            tuple(r[:4]) + tuple(float(x) if x != "" else np.nan for x in r[4:]))
    return kept


def _fmt(r):
    q, mesh, res, v, ref, err, wall = r
    e = "n/a" if not np.isfinite(err) else f"{err:.2e}"
    return f"{q:32s} {mesh:7s} {res:22s} value={v:.6g} ref={ref:.6g} err={e} wall={wall:.3f}s"


def _write_csv(rows, path):
    with atomic_text(path, newline="") as f:
        w = csv.writer(f)
        w.writerow(COLUMNS)
        for r in rows:
            w.writerow(list(r[:4]) + [("" if not np.isfinite(x) else f"{x:.10g}") for x in r[4:]])


def plot(rows, path):
    """Error against wall time, log-log, one line per quantity and mesh."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    groups = {}
    for q, mesh, res, v, ref, err, wall in rows:
        if np.isfinite(err) and err > 0 and not q.startswith(("plug_phib", "paper", "frozen ramp")):
            # (not a resolution ladder; the paper scheme's rows are a diagnostic; the frozen
            # ramp is a model problem, not a run)
            groups.setdefault((q, mesh), []).append((wall, err))
    with plt.rc_context({"font.size": 8}):
        fig, ax = plt.subplots(figsize=(7, 5))
        colours = plt.get_cmap("tab20").colors
        for k, ((q, mesh), pts) in enumerate(sorted(groups.items())):
            pts.sort()
            ax.plot(*zip(*pts), "o-" if mesh == "bounded" else "s--", ms=3,
                    color=colours[(2 * k) % 20 if k < 10 else (2 * k + 1) % 20],
                    label=f"{q} ({mesh})")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("wall time [s] (after compilation)")
        ax.set_ylabel("relative error")
        ax.set_title("phasemap work-precision: error against run time")
        ax.legend(fontsize=6, ncol=2)
        fig.tight_layout()
        fig.savefig(path, metadata={"Software": None})
        plt.close(fig)
