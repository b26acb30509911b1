"""The space error of the leak-off plan's plug times, split between the fluid mesh and the
particle sub-cells.

phasemap.plug_ladder refines the fluid cells, the sub-cells (k per fluid cell) and the step
together; phasemap.time_ladder splits off the step. This splits the rest. With the step's own
error held small (the midpoint coupling at the step limiters / STEP: time_ladder puts it within
0.03-0.6 % of its limit at / 1 on these rays) every ray runs on
- the fluid axis: the fluid cells divided by f = 1, 2, 4 (n, n_tip times f, tip_ratio^(1/f), as
  sweeps.rays.refine_options) at a fixed sub-cell size (k = k0 / f), so only the openings,
  pressures and slurry fluxes the particles are moved by get finer;
- the sub-cell axis: k = k0, 2 k0, 4 k0, 8 k0 on the plan's fluid cells, so only the transport
  mesh (and the jammed cell, one sub-cell, that a plug is) gets finer; its limit from the three
  finest (the coarse rungs are not yet in the asymptotic range on every ray);
- the diagonal: both at f = 2 (twice the plan's resolution, as plug_ladder's 2x rung but at the
  step / STEP), which checks that the two parts add.
Along each axis: the observed order and the Richardson limit (phasemap.time_ladder.richardson);
their sum estimates the converged plug time, and from it the error of the plan's own value
(the cube's: split coupling, the plan's step) and of the midpoint run on the plan's mesh.
Every rung but the plan's own holds full sub-cells only near the particles
(Options.subcells_empty = 1: the same run, cheaper where the particles never come).

    python3 -m phasemap.space_ladder [--rays lam:C,...] [--workers 2] > outputs/space_ladder.md
"""
from .plug_ladder import plan_lam
from .time_ladder import _fmt, ladder_main, richardson

FACTORS = (1, 2, 4)          # the fluid axis
SUB_FACTORS = (1, 2, 4, 8)   # the sub-cell axis
STEP = 2                     # the step limiters over this on every rung (sweeps.rays.refine_step)
# the static-crack plugs of the leak-off plan (entry, mid and tip; plug_ladder's 2x / 4x rays)
DEFAULT_RAYS = tuple((lam, C) for C in (0.1, 0.2, 0.3) for lam in (53.35, 126.5, 300.0))


def rung_spec(base, f, k):
    """The plan's spec with the fluid cells divided by f, k sub-cells per fluid cell, the
    midpoint coupling and the step limiters over STEP."""
    return dict(base, n=base["n"] * f, n_tip=base["n_tip"] * f,
                tip_ratio=base["tip_ratio"] ** (1.0 / f), subcells=k, coupling="midpoint",
                refine_step=STEP, subcells_empty=1)


def rungs(k0):
    """(axis, f, (fluid factor, sub-cells per cell)) of every rung but the plan's own."""
    out = [("fluid", f, (f, k0 // f)) for f in FACTORS]
    out += [("sub", f, (1, k0 * f)) for f in SUB_FACTORS[1:]]
    return out + [("diagonal", 2, (2, k0))]


def jobs(plan, rays=DEFAULT_RAYS):
    """(key, spec) of every run: key = (lam, C, axis, f); axis "plan" is the cube's own run."""
    from sweeps.rays import ray_spec
    k0 = plan.subcells
    if k0 % FACTORS[-1]:
        raise ValueError(f"the plan's subcells ({k0}) must divide by {FACTORS[-1]}")
    out = []
    for lam, C in rays:
        lam = plan_lam(plan, lam)
        base = ray_spec(plan, lam, plan.Phi[0], C, what="plug")
        out.append(((lam, C, "plan", 1), base))
        out += [((lam, C, axis, f), rung_spec(base, *mesh)) for axis, f, mesh in rungs(k0)]
    return out


def budget(r):
    """The error budget of one ray from its records r[(axis, f)] (t_plug in T*, None where a
    rung did not plug): each axis' order, limit and the base rung's distance from it, the
    estimated converged value, the plan's error against it and the additivity check."""
    t = {key: rec["t_plug"] for key, rec in r.items()}
    base = t[("fluid", 1)]
    axes = {"fluid": [t[("fluid", f)] for f in FACTORS],
            "sub": [base] + [t[("sub", f)] for f in SUB_FACTORS[1:]]}
    out = {}
    for name, ts in axes.items():
        p, lim, _ = richardson(*ts[-3:])
        out[name] = dict(t=ts, order_limit_error=(
            p, lim, None if lim is None or base is None else abs(base / lim - 1.0)))
    lims = [out[name]["order_limit_error"][1] for name in axes]
    limit = None if None in lims or base is None else base + sum(v - base for v in lims)
    diag, f2, s2 = t[("diagonal", 2)], t[("fluid", 2)], t[("sub", 2)]
    out["diagonal"] = diag
    out["additive"] = (None if None in (diag, f2, s2, base) else
                       (diag - (f2 + s2 - base)) / abs(diag))
    out["limit"] = limit
    plan = t[("plan", 1)]
    out["plan"] = plan
    out["plan_error"] = None if None in (limit, plan) else plan / limit - 1.0
    out["mid_error"] = None if limit is None else base / limit - 1.0
    out["kinds"] = sorted({rec["plug"] for rec in r.values()})
    return out


def rows(recs):
    """One (lam, C, budget) per ray from the records keyed as `jobs`."""
    by_ray = {}
    for (lam, C, axis, f), rec in recs.items():
        by_ray.setdefault((lam, C), {})[(axis, f)] = rec
    return [(lam, C, budget(r)) for (lam, C), r in by_ray.items()]


def print_table(table, plan, out=print):
    k0 = plan.subcells
    out(f"# plan 'leakoff' (n = {plan.n} + tip cells, subcells = {k0}); t_plug in T*, midpoint "
        f"coupling at the step limiters / {STEP} on every rung but the plan's own. Fluid axis: "
        f"cells / {', '.join(map(str, FACTORS))} at k = {k0} / f (fixed sub-cell size); "
        f"sub-cell axis: k = {', '.join(str(k0 * f) for f in SUB_FACTORS)} on the plan's cells; "
        "diagonal: both halved; p, limit: observed order and Richardson limit along the axis "
        "(its three finest rungs); "
        "'error': the base rung's distance from it; 'additive': (diagonal - fluid x2 - sub x2 + "
        "base) / diagonal; estimate = base + both corrections; plan error = the cube's value "
        "(split coupling, plan step) against the estimate")
    out("| lam | C | kind | fluid: t_plug | p | limit | error | sub-cells: t_plug | p | limit | "
        "error | diagonal | additive | estimate | midpoint error | plan's t_plug | plan error |")
    out("|---:|---:|---|---|---:|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for lam, C, b in table:
        cells = [f"{lam:.4g}", f"{C:g}", "/".join(b["kinds"])]
        for name in ("fluid", "sub"):
            p, lim, err = b[name]["order_limit_error"]
            cells += [" / ".join(_fmt(v) for v in b[name]["t"]), _fmt(p, ".2f"), _fmt(lim),
                      _fmt(err, ".2%")]
        cells += [_fmt(b["diagonal"]), _fmt(b["additive"], "+.2%"), _fmt(b["limit"]),
                  _fmt(b["mid_error"], "+.2%"), _fmt(b["plan"]), _fmt(b["plan_error"], "+.2%")]
        out("| " + " | ".join(cells) + " |")


def main(argv=None):
    ladder_main("python3 -m phasemap.space_ladder", DEFAULT_RAYS, jobs, rows, print_table, argv)

if __name__ == "__main__":
    main()
