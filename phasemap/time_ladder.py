"""The plug times of the leak-off plan under the time step alone (the mesh fixed).

phasemap.plug_ladder halves the cells and the step together (issue 12's "default resolution
and twice it"); this splits off the time step: each ray at the plan's mesh with the step
limiters growth, dphib_max, dw_max divided by 1, 2, 4 (sweeps.rays.refine_step), in two
transport steppings:
- "mixed", the plan's: backward-Euler MUSCL, except a step that the explicit MUSCL kernel covers
  in at most IMPLICIT_EXPLICIT_UPTO CFL sub-steps, which that kernel takes (Options.explicit_upto);
- "implicit": every step backward Euler (explicit_upto = 0);
- "midpoint": the plan's stepping with kappa at the step's midpoint (Options.coupling).
From the three rungs: the observed order p = log2(|t1 - t2| / |t2 - t4|), and where the
differences shrink (p >= P_MIN) the Richardson limit t4 + (t4 - t2) / (2^p - 1) and the default
step's distance from it (rungs within SETTLED of each other: the finest is the limit). Then the sub-cell limit relaxed at the default step (dphib_max on the
concentration the fluid sees, dphib_sub_max on the sub-cells: Options.dphib_sub_max), which is
what the step count would be if only the fluid's frozen phibar (eq. 4.1) limited the step.

    python3 -m phasemap.time_ladder [--rays lam:C,...] [--workers 2] > outputs/time_ladder.md
"""
import math

from .plug_ladder import _run_all, plan_lam

STEPS = (1, 2, 4)
STEPPINGS = (("mixed", {}), ("implicit", {"explicit_upto": 0}),
             ("midpoint", {"coupling": "midpoint"}))
SUB_LIMITS = (0.05, 0.2)     # the sub-cells' phibar change per step, relaxed from dphib_max
P_MIN = 0.5                  # an observed order below this: no Richardson limit
SETTLED = 1e-3               # rungs within this of each other: the finest taken as the limit
# static-crack entry, mid and tip plugs and two propagating tip plugs of the leak-off plan
# (the long propagating rays, lam <= 9.5, cost minutes per rung and are left out)
DEFAULT_RAYS = ((126.5, 0.03), (22.5, 0.1), (53.35, 0.1), (300.0, 0.1), (53.35, 0.2),
                (126.5, 0.2), (300.0, 0.2), (126.5, 0.3), (300.0, 0.3))


def jobs(plan, rays=DEFAULT_RAYS):
    """(key, spec) of every run: key = (lam, C, stepping, step factor) or (lam, C, "sub", limit)."""
    from sweeps.rays import ray_spec
    out = []
    for lam, C in rays:
        lam = plan_lam(plan, lam)
        base = ray_spec(plan, lam, plan.Phi[0], C, what="plug")
        for name, extra in STEPPINGS:
            for f in STEPS:
                out.append(((lam, C, name, f), dict(base, refine_step=f, **extra)))
        for s in SUB_LIMITS:
            out.append(((lam, C, "sub", s), dict(base, dphib_sub_max=s)))
    return out


def richardson(t1, t2, t4):
    """(order, limit, relative distance of t1 from the limit); None where it does not apply."""
    if None in (t1, t2, t4):
        return None, None, None
    d1, d2 = t2 - t1, t4 - t2
    if max(abs(d1), abs(d2)) <= SETTLED * abs(t4):    # settled: the finest is the limit
        return (math.log2(abs(d1 / d2)) if d1 and d2 else None), t4, abs(t1 / t4 - 1.0)
    p = math.log2(abs(d1 / d2))
    if p < P_MIN or d1 * d2 < 0.0:            # not shrinking, or not monotone
        return p, None, None
    lim = t4 + d2 / (2.0 ** p - 1.0)
    return p, lim, abs(t1 / lim - 1.0)


def rows(recs):
    """One dict per ray from the records keyed as `jobs`."""
    out = {}
    for (lam, C, what, f), rec in recs.items():
        r = out.setdefault((lam, C), dict(lam=lam, C=C))
        r[(what, f)] = rec
    for r in out.values():
        for name, _ in STEPPINGS:
            t = [r[(name, f)]["t_plug"] for f in STEPS]
            r[name] = dict(t=t, steps=[r[(name, f)]["n_steps"] for f in STEPS],
                           kinds=[r[(name, f)]["plug"] for f in STEPS],
                           order_limit_error=richardson(*t))
    return list(out.values())


def _fmt(v, spec=".4g"):
    return "-" if v is None else format(v, spec)


def print_table(table, plan, out=print):
    out(f"# plan 'leakoff' mesh (n = {plan.n} + tip cells, subcells = {plan.subcells}, "
        f"transport {plan.transport} {plan.transport_stepping}); t_plug in T* at the step "
        f"limiters / {', '.join(map(str, STEPS))}; order p and Richardson limit from the three; "
        "'error' = the default step's distance from that limit")
    label = {"mixed": "mixed (the plan's)"}
    out("| lam | C | kind | " + "".join(f"{label.get(name, name)}: t_plug | p | limit | error | "
                                        "steps | " for name, _ in STEPPINGS)
        + "relaxed sub-cell limit " + " / ".join(f"{s:g}" for s in SUB_LIMITS)
        + ": t_plug (steps) |")
    out("|---:|---:|---|" + "---|---:|---:|---:|---|" * len(STEPPINGS) + "---|")
    for r in table:
        kinds = sorted(set(k for name, _ in STEPPINGS for k in r[name]["kinds"]))
        cells = [f"{r['lam']:.4g}", f"{r['C']:g}", "/".join(kinds)]
        for name, _ in STEPPINGS:
            s = r[name]
            p, lim, err = s["order_limit_error"]
            cells += [" / ".join(_fmt(v) for v in s["t"]), _fmt(p, ".2f"), _fmt(lim),
                      _fmt(err, ".2%"), " / ".join(map(str, s["steps"]))]
        cells.append(" / ".join(f"{_fmt(r[('sub', s)]['t_plug'])} ({r[('sub', s)]['n_steps']})"
                                for s in SUB_LIMITS))
        out("| " + " | ".join(cells) + " |")


def ladder_main(prog, default_rays, make_jobs, make_rows, print_rows, argv=None):
    """The command line of a ladder over plan rays (this module's, phasemap.space_ladder's):
    --rays lam:C,... (default default_rays) and --workers; runs make_jobs(plan, rays) on a
    local dask cluster and prints print_rows(make_rows(records keyed as the jobs), plan)."""
    import argparse
    from sweeps.driver import cluster
    from sweeps.plan import load
    from solver.simulate import load_kernels
    from .cli_maps import PLANS
    ap = argparse.ArgumentParser(prog=prog)
    ap.add_argument("--rays", default=None, help="lam:C pairs, e.g. 53.35:0.1,300:0.2")
    ap.add_argument("--workers", type=int, default=2, help="local dask workers (default 2)")
    args = ap.parse_args(argv)
    try:
        rays = default_rays if args.rays is None else tuple(
            (float(a), float(b)) for a, b in (p.split(":") for p in args.rays.split(",")))
    except ValueError:
        ap.error(f"--rays: lam:C pairs separated by commas, got {args.rays!r}")
    load_kernels()
    plan = load(PLANS / "leakoff.toml")
    todo = make_jobs(plan, rays)
    with cluster(args.workers) as client:
        recs = _run_all([s for _, s in todo], client)
    print_rows(make_rows(dict(zip([k for k, _ in todo], recs))), plan)


def main(argv=None):
    ladder_main("python3 -m phasemap.time_ladder", DEFAULT_RAYS, jobs, rows, print_table, argv)

if __name__ == "__main__":
    main()
