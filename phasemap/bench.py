"""`phasemap bench`: the table 4 fracture from l0 to 100 l0, fixed-element against bounded mesh;
table 5's entry case to its plug (or its ray's end when none forms) with the implicit and the
explicit particle transport side by side; and a plugged ray's t_plug on the paper's fixed
elements beside the bounded mesh (PLUG_CASES; not with --quick).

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
from solver.simulate import FAILED, Options, simulate, tip_graded_faces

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


def run_bench(quick=False, paper=False, out=None, path="outputs/bench.md",
              plug_case=("dense-entry", "table2-midplug", "leakoff-tip")):
    """Print the table (and write it to `path`, atomically); return its rows. plug_case: the
    plugged rays of the fixed-against-bounded t_plug comparison (keys of PLUG_CASES)."""
    if out is not None:
        return _bench(quick, paper, out, plug_case)
    return write_lines(lambda emit: _bench(quick, paper, emit, plug_case), path)


def write_lines(measure, path):
    """Run measure(out) printing each line it emits, then write the lines to `path`
    (atomically; not when path is None); returns what measure returns."""
    lines = []

    def emit(text):
        lines.append(text)
        print(text, flush=True)

    got = measure(emit)
    if path:
        from sweeps.atomic import atomic_text
        with atomic_text(path) as fh:
            fh.write("\n".join(lines) + "\n")
        print(f"# written to {path}")
    return got


def machine_probe(reps=400):
    """A fixed workload that says how fast this machine is running now (shared machines vary
    by 2x within an hour): the best time of one 65 x 65 dense solve (numpy/LAPACK) and of a
    65 x 65 matrix-vector product, in microseconds."""
    rng = np.random.default_rng(0)
    J = rng.random((65, 65)) + 65.0 * np.eye(65)
    R = rng.random(65)
    best = [np.inf, np.inf]
    for _ in range(reps):
        for k, f in enumerate((lambda: np.linalg.solve(J, R), lambda: J @ R)):
            t0 = time.perf_counter()
            f()
            best[k] = min(best[k], time.perf_counter() - t0)
    return 1e6 * best[0], 1e6 * best[1]


def _bench(quick, paper, out, plug_case=("dense-entry",)):
    """The measurements (dx in metres; lengths otherwise in units of l0)."""
    solve_us, matvec_us = machine_probe()
    out(f"# machine probe (best of 400): 65x65 dense solve {solve_us:.1f} us, matrix-vector "
        f"{matvec_us:.2f} us (the timings below scale with it)")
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
    if not quick:
        for case in ((plug_case,) if isinstance(plug_case, str) else plug_case):
            rows += _bench_plug(case, out)
    return rows


def plan_ray_walls(plan_name="leakoff", out=print, subcells=None):
    """Every ray of a plan at the plan's own resolution, one after the other in this process
    after the kernels are loaded (one core; wall of the simulation alone, as run_ray records
    it): outcome, plug time, steps, wall; then the plugging rays' walls against issue 12's
    "a plugging run at the default resolution <= 1 s after JIT". Returns the records.
    subcells: run every ray with this many particle sub-cells per fluid cell instead, full
    only near the particles (Options.subcells_empty = 1: the same run, cheaper)."""
    from sweeps.plan import load
    from sweeps.rays import ray_spec, run_ray
    from .cli_maps import PLANS
    from .plug_ladder import plan_rays
    plan = load(PLANS / f"{plan_name}.toml")
    rays = plan_rays(plan)
    extra = {} if subcells is None else dict(subcells=subcells, subcells_empty=1)

    def spec(Phi, lam, C):
        return dict(ray_spec(plan, lam, Phi, C, what="plug"), **extra)

    run_ray(spec(*rays[-1]))                                # JIT, tables
    solve_us, matvec_us = machine_probe()
    out(f"# machine probe (best of 400): 65x65 dense solve {solve_us:.1f} us, matrix-vector "
        f"{matvec_us:.2f} us (the walls below scale with it)")
    cells = (f"its own resolution (n = {plan.n} + tip cells, subcells = {plan.subcells}"
             if subcells is None else f"the plan mesh (n = {plan.n} + tip cells, subcells = "
             f"{subcells} near the particles, 1 elsewhere")
    out(f"# plan '{plan_name}' at {cells}, transport {plan.transport} "
        f"{plan.transport_stepping}): every ray to its plug or end, one core, after JIT")
    out("| Phi | lam | C | outcome | t_plug T* | steps | wall s |")
    out("|---:|---:|---:|---|---:|---:|---:|")
    recs = []
    for Phi, lam, C in rays:
        rec = run_ray(spec(Phi, lam, C))
        recs.append(rec)
        t = "-" if rec["t_plug"] is None else f"{rec['t_plug']:.4g}"
        what = rec["plug"] if rec["t_plug"] is not None else rec["outcome"]
        out(f"| {Phi:g} | {lam:.4g} | {C:g} | {what} | {t} | {rec['n_steps']} | "
            f"{rec['wall_s']:.2f} |")
    walls = np.array([r["wall_s"] for r in recs if r["t_plug"] is not None])
    if walls.size:
        out(f"# plugging rays: {walls.size}; wall min / median / max {walls.min():.2f} / "
            f"{np.median(walls):.2f} / {walls.max():.2f} s; within 1 s: "
            f"{int(np.sum(walls <= 1.0))}")
    every = np.array([r["wall_s"] for r in recs])
    out(f"# all {every.size} rays: {every.sum():.1f} s in all")
    return recs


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


# the explicit transport sub-steps every cell at the smallest tip cell's CFL limit: at n = 96 + 32
# (tip_ratio 1.5, smallest cell 2e-8 l) that is hours per run, so the bench does not run it
EXPLICIT_MAX_N = 64


def halving_ladder(n, n_tip, ratio, levels):
    """Meshes (n, n_tip, tip_ratio) on which every cell, uniform or graded, halves per level:
    n and n_tip double and ratio -> sqrt(ratio), which keeps the graded zone's span (in uniform
    cells) and ratio^-n_tip fixed. At a fixed ratio, doubling n_tip instead shrinks the zone
    with the uniform cell and makes the smallest cell fall like ratio^-n_tip (past the 1e-9 l
    floor of solver.simulate.n_tip_max by 192 + 64 at 1.5): not a refinement of one mesh."""
    return tuple((n * 2 ** k, n_tip * 2 ** k, ratio ** (0.5 ** k)) for k in range(levels))


LADDER = ((12, 4, 1.5), (24, 8, 1.5), (48, 16, 1.5), (96, 32, 1.5))     # the meshes
# from 48 + 16 (whose smallest cell, 6 mm at 200 m, resolves the tip pile ~0.2 m behind the
# front) on by halving every cell: 96 + 32 at 1.5^(1/2), 192 + 64 at 1.5^(1/4)
RATIO_LADDER = halving_ladder(48, 16, 1.5, 3)


def _bench_table5(quick, out, ladder=None, repeat=3):
    """The issue's speed case: table 5's entry case (lam = 2.5, Phi = 0.2, Griffith start) on
    the bounded mesh, run to its plug or, when none forms, to the end of its ray (l = 200 m, as
    in the cube), stopping at the plug as a bisection does; implicit (default) and explicit
    transport side by side on each mesh (n, n_tip, tip_ratio). Errors of t_entry, peak phibar
    and t_plug against the finest implicit run. Wall: best of `repeat` (after compilation)."""
    from .convergence import TABLE5, event_si
    ph = Physical(**TABLE5)
    ladder = ladder or (LADDER[:2] if quick else LADDER)
    runs = []
    for n, nt, ratio in ladder:
        for stepping in ("implicit", "explicit"):
            res = f"n={n}+{nt}" + ("" if ratio == 1.5 else f" r={ratio:.4g}")
            if stepping == "explicit" and n > EXPLICIT_MAX_N:
                out(f"# {res} explicit: not run (CFL sub-steps of its smallest tip cell, "
                    f"{1.0 - tip_graded_faces(n, nt, ratio)[-2]:.1e} l, take hours)")
                continue
            opt = Options(n=n, n_tip=nt, tip_ratio=ratio, start="griffith", l_end=2000.0,
                          stop_at_plug=True, transport_stepping=stepping)
            r, wall = _timed(ph, opt, repeat if n <= 48 else 1)
            runs.append((res, stepping, r, wall))
    out("")
    out("# table 5 entry case (lam = 2.5, Phi = 0.2, Griffith start) to its plug or to l = 200 m; "
        f"errors against the finest implicit run; wall: best of {repeat} (1 above n = 48)")
    out(f"| {'resolution':24s} | {'transport':9s} | {'steps':>5s} | {'substeps':>8s} | "
        f"{'work':>9s} | {'t_entry s':>9s} | {'err':>7s} | {'peak phib':>9s} | {'err':>6s} | "
        f"{'plug':5s} | {'t_plug s':>8s} | {'wall s':>6s} |")
    out("|---|---|---:|---:|---:|---:|---:|---:|---:|---|---:|---:|")
    fin = [r for _, st, r, _ in runs if st == "implicit"][-1]
    te_fin, pk_fin, tp_fin = event_si(fin, ph, "entry"), fin.phib_max, event_si(fin, ph, "plug")
    rows = []
    for res, stepping, r, wall in runs:
        te, tp = event_si(r, ph, "entry"), event_si(r, ph, "plug")
        row = dict(mesh="bounded", resolution=f"table5 {res}", transport=stepping,
                   steps=r.n_steps, substeps=r.substeps, work=r.transport_work, t_entry=te,
                   err_t_entry=abs(te / te_fin - 1.0), phib_max=r.phib_max,
                   err_phib_max=abs(r.phib_max - pk_fin), plug=r.plug, t_plug=tp,
                   err_t_plug=abs(tp / tp_fin - 1.0) if np.isfinite(tp_fin) else np.nan,
                   wall_s=wall)
        rows.append(row)
        tp_s = "-" if not np.isfinite(tp) else f"{tp:8.2f}"
        out(f"| {res:24s} | {stepping:9s} | {r.n_steps:5d} | {r.substeps:8d} | "
            f"{r.transport_work:9d} | {te:9.3f} | {100 * row['err_t_entry']:6.3f}% | "
            f"{r.phib_max:9.5f} | {row['err_phib_max']:6.4f} | {r.plug:5s} | {tp_s:>8s} | "
            f"{wall:6.3f} |")
    by = {(row["resolution"], row["transport"]): row for row in rows}
    for row in rows:
        e = by.get((row["resolution"], "explicit"))
        if row["transport"] == "implicit" and e is not None:
            out(f"# {row['resolution']}: implicit - explicit: t_entry "
                f"{100 * abs(row['t_entry'] / e['t_entry'] - 1):.2e} %, peak phibar "
                f"{row['phib_max'] - e['phib_max']:+.2e}; explicit/implicit: transport work "
                f"{e['work'] / max(row['work'], 1):.3g}x, wall {e['wall_s'] / row['wall_s']:.2g}x")
    return rows


# Plugged rays for the t_plug comparison, in the solver's units (lengths in l0). Without leak-off
# the converged model does not plug on table 5 (README), so the default is a dense slurry that
# entry-plugs with the Godunov flux (phasemap stress case #60, closed start), and the named
# leak-off mid plug (case: a phasemap.cases name, its horizon t_end_s in seconds). paper_dx: the
# paper's element size (0.01 m on l0 = 0.1 m, §6; 0.05 m on table 2's l0 = 0.5 m).
PLUG_CASES = {
    "dense-entry": dict(prm=dict(K0=0.1262789179401319, A0=0.05481467450925798,
                                 Phi=0.9897146955263355),
                        options=dict(l_end=1.346151, t_end=10.958012), paper_dx=0.1),
    # 24 + 8 with every cell and the step divided by 1, 2, 4 (sweeps.rays.refine_options, as
    # the convergence ladder): at a fixed step the mesh's and the step's errors cancel here
    "table2-midplug": dict(case="table2-midplug", t_end_s=12.0, paper_dx=0.1,
                           bounded=((24, 8, 1.5, 1), (24, 8, 1.5, 2), (24, 8, 1.5, 4))),
    # a ray of the leak-off plan (sweeps/plans/<plan>.toml, its own mesh, steps and ends) whose
    # plug time converges on the bounded mesh with particle sub-cells (README, "Particle
    # sub-cells"): a tip plug of a barely grown crack; the fixed elements carry no sub-cells
    # (Options.subcells is a bounded-mesh option), so they resolve the transport on the
    # elements themselves, as the paper does. refine: the bounded rungs' refine factors.
    # the first-order flux the plan ran with when this case was measured (outputs/bench.md,
    # 2026-12-21); the plan itself runs MUSCL since (sweeps/plans/leakoff.toml)
    "leakoff-tip": dict(plan="leakoff", lam=300.0, Phi=0.2, C=0.03, subcells=16,
                        refine=(1, 2, 4), paper_dx=0.1, halvings=4,
                        options=dict(transport="godunov", transport_stepping="implicit")),
}

# the Options fields each rung of _bench_plug sets itself (its mesh, and stop_at_plug): a plan
# ray's other options carry over to both meshes
MESH_FIELDS = ("mesh", "n", "n_tip", "tip_ratio", "dx", "subcells", "stop_at_plug")


def _plug_case(spec):
    """(Dimensionless, Options keywords, bounded rungs or None) of a PLUG_CASES entry."""
    from solver.params import Dimensionless
    if "plan" in spec:
        return _plan_ray(spec)
    if "case" not in spec:
        return Dimensionless(**spec["prm"]), spec["options"], spec.get("bounded")
    from . import cases as named
    ph = named.physical(spec["case"])
    return ph.dimensionless(), dict(t_end=spec["t_end_s"] / ph.T_star), spec.get("bounded")


def _plan_ray(spec):
    """(Dimensionless, Options keywords but the mesh's, bounded rungs: the ray's own mesh
    refined by each of the entry's `refine` factors) of a PLUG_CASES entry that names a plan
    ray."""
    import dataclasses
    from sweeps.plan import load
    from sweeps.rays import ray_options, ray_params, ray_spec
    from .cli_maps import PLANS
    from .plug_ladder import plan_lam
    plan = load(PLANS / f"{spec['plan']}.toml")
    s = ray_spec(plan, plan_lam(plan, spec["lam"]), spec["Phi"], spec["C"], what="plug")
    opt = ray_options(s)
    kw = {f.name: getattr(opt, f.name) for f in dataclasses.fields(opt)
          if f.name not in MESH_FIELDS}
    kw.update(spec.get("options", {}))          # what the entry pins beside the plan's ray
    return ray_params(s), kw, tuple((opt.n, opt.n_tip, opt.tip_ratio, f) for f in spec["refine"])


def _bench_plug(case, out, bounded=LADDER, halvings=4):
    """t_plug of a plugged ray on the paper's fixed elements (paper_dx, halved `halvings` - 1
    times) beside the bounded mesh (implicit transport; (n, n_tip, tip_ratio[, f]) meshes, the
    case's own `bounded` if it has one, f refining every cell and the step by
    sweeps.rays.refine_options), errors against the finest bounded run that plugged;
    then the cheapest run of each mesh within 1 % (or that it was not reached). A run that
    fails is shown with its status, not as a plug time."""
    spec = PLUG_CASES[case]
    prm, options, own = _plug_case(spec)
    from sweeps.rays import refine_options
    bounded = own or bounded
    run = dict(stop_at_plug=True, **options)
    K = spec.get("subcells", 1)
    configs = []
    for n, nt, r, f in (b if len(b) == 4 else (*b, 1) for b in bounded):
        o = refine_options(Options(n=n, n_tip=nt, tip_ratio=r, subcells=K, **run), f)
        configs.append(("bounded", f"n={o.n}+{o.n_tip}" + ("" if K == 1 else f" K={K}") +
                        ("" if f == 1 else f" r={o.tip_ratio:.4g} step/{f}"), o))
    configs += [("fixed", f"dx={spec['paper_dx'] / 2 ** k:g} l0",
                 Options(mesh="fixed", dx=spec["paper_dx"] / 2 ** k, **run))
                for k in range(spec.get("halvings", halvings))]
    # untimed runs first: the leak-off tip tables and the kernels a case loads on first use
    simulate(prm, configs[0][2])
    simulate(prm, next(o for mesh, _, o in configs if mesh == "fixed"))
    runs = []
    for mesh, res, opt in configs:
        r, wall = _timed(prm, opt, 1)
        p = r.event("plug")
        kind = p["where"] if p else ("FAILED" if r.status == FAILED else r.plug)
        runs.append((mesh, res, r, p["t"] if p else np.nan, p["l"] if p else np.nan, kind, wall))
    ref, l_ref = [(t, l) for mesh, _, _, t, l, _, _ in runs
                  if mesh == "bounded" and np.isfinite(t)][-1]
    out("")
    out(f"# plugged ray '{case}' ({spec.get('prm', spec.get('case', spec.get('plan')))}"
        + (f" lam={spec['lam']:g} C={spec['C']:g} Phi={spec['Phi']:g}" if "plan" in spec else "")
        + "): t_plug on the paper's fixed elements and the bounded mesh, errors against the "
        "finest bounded run; wall: one run")
    out(f"| {'mesh':7s} | {'resolution':28s} | {'steps':>5s} | {'plug':6s} | {'t_plug T*':>9s} | "
        f"{'err':>7s} | {'l_plug l0':>9s} | {'err':>7s} | {'wall s':>6s} |")
    out("|---|---|---:|---|---:|---:|---:|---:|---:|")
    rows = []
    for mesh, res, r, t, l, kind, wall in runs:
        err = abs(t / ref - 1.0) if np.isfinite(t) else np.nan
        err_l = abs(l / l_ref - 1.0) if np.isfinite(l) else np.nan
        rows.append(dict(mesh=mesh, resolution=f"plug {case} {res}", steps=r.n_steps, plug=kind,
                         t_plug=t, err_t_plug=err, l_plug=l, err_l_plug=err_l, wall_s=wall))
        out(f"| {mesh:7s} | {res:28s} | {r.n_steps:5d} | {kind:6s} | {t:9.5f} | "
            f"{100 * err:6.2f}% | {l:9.4f} | {100 * err_l:6.2f}% | {wall:6.3f} |")
    finest = [row for row in rows if row["mesh"] == "bounded" and row["t_plug"] == ref][-1]
    best = {}
    for mesh in ("bounded", "fixed"):
        ok = [row for row in rows if row is not finest and row["mesh"] == mesh
              and row["err_t_plug"] <= 0.01]
        best[mesh] = min(ok, key=lambda row: row["wall_s"]) if ok else None
        b = best[mesh]
        out(f"# {mesh}: t_plug within 1 % " + (f"at {b['resolution']} in {b['wall_s']:.3f} s"
                                                if b else "not reached on this ladder"))
    if best["bounded"]:
        # the cost ratio the issue asks for, or its lower bound when the fixed elements never
        # get there: their dearest rung, still outside 1 %, against the bounded mesh's cheapest
        fixed = [row for row in rows if row["mesh"] == "fixed"]
        cost = best["fixed"]["wall_s"] if best["fixed"] else max(r["wall_s"] for r in fixed)
        out(f"# fixed / bounded cost at 1 % in t_plug: "
            + ("" if best["fixed"] else "> ")
            + f"{cost / best['bounded']['wall_s']:.0f}x")
    return rows
