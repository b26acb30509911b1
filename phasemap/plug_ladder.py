"""The plugs of a plan under refinement (issue 12: "on every plugged ray of a small plan, the
kind is the same and t_plug, l_plug agree within 2 % at the default resolution and at twice it").

Every ray of a plan that plugs at the plan's own resolution is run again with every cell and the
time step divided by f (sweeps.rays.refine_options: n, n_tip times f, tip_ratio^(1/f), the step
limiters growth, dphib_max, dw_max over f; the spec key `refine`). The rows have the shape of
phasemap.convergence's (quantity, mesh, resolution, value, reference, error, wall_s), t_plug in
T* and l_plug in l0, against the finest rung: error = |value/reference - 1|.
`phib_trace` follows a run's largest phibar step by step (a diagnostic of why a plug time moves).
"""
import json

import numpy as np

from solver.simulate import load_kernels, simulate
from sweeps.rays import ray_kind, ray_options, ray_params, ray_spec, run_ray

DEFAULT_LADDER = (1, 2)      # the plan's resolution and twice it (issue 12); (1, 2, 4) adds 4x
AGREE = 0.02                 # issue 12's "within 2 %"


def _run_all(specs, client):
    """Records of the specs: one after the other, or on a dask client when one is given."""
    if client is None:
        return [run_ray(s) for s in specs]
    return client.gather(client.map(run_ray, specs, pure=False))


def plan_rays(plan):
    """Every (Phi, lam, C) of the plan."""
    return [(Phi, lam, C) for Phi in plan.Phi for C in plan.C for lam in plan.lams()]


def plugged_rays(plan, client=None):
    """The rays of the plan that plug at its own resolution: (Phi, lam, C, record) each."""
    rays = plan_rays(plan)
    recs = _run_all([ray_spec(plan, lam, Phi, C, what="plug") for Phi, lam, C in rays], client)
    return [(Phi, lam, C, rec) for (Phi, lam, C), rec in zip(rays, recs)
            if rec["t_plug"] is not None]


def resolution_label(rec):
    """A rung's mesh and step, and the ray's outcome on it."""
    o = ray_options(rec["spec"])
    fall = f" fall={o.dphib_fall_max:g}" if o.dphib_fall_max else ""
    return (f"n={o.n}+{o.n_tip} r={o.tip_ratio:.4g} growth={o.growth:g} dphib={o.dphib_max:g}"
            f"{fall} dw={o.dw_max:g}: {ray_kind(rec)}")


def ray_rows(lam, Phi, C, recs, multi_Phi=False):
    """Rows of one ray's ladder (records coarse to fine): t_plug [T*] and l_plug [l0] against
    the finest rung; NaN where a rung did not plug."""
    kinds = [ray_kind(r) for r in recs]
    kind = kinds[0] if len(set(kinds)) == 1 else "/".join(kinds)
    name = f"leak-off plan ray lam={lam:g} C={C:g}" + (f" Phi={Phi:g}" if multi_Phi else "")
    rows = []
    for key, unit in (("t_plug", "T*"), ("l_plug", "l0")):
        vals = [np.nan if r[key] is None else float(r[key]) for r in recs]
        ref = vals[-1]
        for rec, v in zip(recs, vals):
            err = abs(v / ref - 1.0) if np.isfinite(v) and np.isfinite(ref) and ref != 0 else np.nan
            rows.append((f"{name} {key} [{unit}] -> {kind}", "bounded", resolution_label(rec),
                         v, ref, err, float(rec["wall_s"])))
    return rows


def plan_lam(plan, lam, rel=1e-5):
    """The plan's own ray slope nearest lam when within rel (so that lam=53.3484, as the rows
    print it, is the plan's 53.34838...), else lam itself."""
    near = min(plan.lams(), key=lambda v: abs(v / lam - 1.0))
    return near if abs(near / lam - 1.0) <= rel else float(lam)


def plan_plug_rows(plan, ladder=DEFAULT_LADDER, rays=None, client=None):
    """Rows (quantity, mesh, resolution, value, reference, error, wall_s) for every ray of the
    plan that plugs at its own resolution, on each rung of `ladder` (refine factors, coarse to
    fine; the reference is the finest). rays: a list of (lam, C) pairs to take as the plugged
    ones instead of running the whole plan (each at every Phi of the plan, lam snapped to the
    plan's own value by `plan_lam`; a pair that does not plug at the plan's resolution still
    gets its rows, with NaN values)."""
    if list(ladder) != sorted(set(ladder)) or ladder[0] < 1:
        raise ValueError(f"ladder: increasing refine factors >= 1, got {ladder}")
    if rays is None:
        todo = [(Phi, lam, C, rec) for Phi, lam, C, rec in plugged_rays(plan, client)]
    else:
        todo = [(Phi, plan_lam(plan, lam), float(C), None) for Phi in plan.Phi for lam, C in rays]
    # every rung of every ray in one batch (on a client, all at once rather than ray by ray)
    jobs = [(k, f) for k, (_, _, _, base) in enumerate(todo) for f in ladder
            if not (f == 1 and base is not None)]
    specs = [dict(ray_spec(plan, todo[k][1], todo[k][0], todo[k][2], what="plug"),
                  **({"refine": f} if f != 1 else {})) for k, f in jobs]
    got = dict(zip(jobs, _run_all(specs, client)))
    rows = []
    for k, (Phi, lam, C, base) in enumerate(todo):
        recs = [base if f == 1 and base is not None else got[k, f] for f in ladder]
        rows += ray_rows(lam, Phi, C, recs, multi_Phi=len(plan.Phi) > 1)
    return rows


def agreement(rows, tol=AGREE, pair=None):
    """Per ray (the quantity without its t_plug/l_plug part): whether the rungs have the same
    kind and t_plug, l_plug agree within tol. pair=None: every rung against the finest (the
    rows' error column); pair=(i, j): rung i against rung j (issue 12's test is (0, 1), the
    plan's resolution against twice it)."""
    runs = {}
    for q, _, res, v, ref, err, _ in rows:
        ray, quantity = q.split(" -> ")[0].rsplit(" ", 2)[0], q.split(" -> ")[0]
        # the kind follows the rung's label ("...: tip", or "...: mid (x/l=...; ...)" for the
        # named cases' rows)
        kind = res.split(": ", 1)[-1].split(" ")[0]
        runs.setdefault(ray, {}).setdefault(quantity, []).append((kind, v, err))
    out = {}
    for ray, quantities in runs.items():
        ok = True
        for got in quantities.values():
            if pair is None:
                ok &= len({k for k, _, _ in got}) == 1 and all(np.isfinite(e) and e <= tol
                                                                for _, _, e in got)
            elif len(got) <= max(pair):
                ok = False
            else:
                (ki, vi, _), (kj, vj, _) = got[pair[0]], got[pair[1]]
                ok &= ki == kj and np.isfinite(vi) and np.isfinite(vj) and abs(vi / vj - 1) <= tol
        out[ray] = bool(ok)
    return out


def phib_trace(spec):
    """A diagnostic: (solver Result, array of (t [T*], l [l0], max phibar, its x/l) per recorded
    state: every accepted step) of one ray spec, run as run_ray runs it (Result.phib_peak and
    phib_peak_xi)."""
    res = simulate(ray_params(spec), ray_options(spec))
    return res, np.column_stack([res.t, res.l, res.phib_peak, res.phib_peak_xi])


def diagnose(spec):
    """What the largest phibar and the front do on one ray spec, up to its plug: the plug
    (kind, t, l, x/l), the particle front l_p/l and the largest phibar in each third of the
    crack at the end, `trace_summary`, and the step-by-step largest phibar at 25 / 50 / 75 /
    90 / 95 % of the run's time."""
    res, tr = phib_trace(spec)
    p, l = res.event("plug"), res.l[-1]
    xl = res.x / l
    thirds = [float(res.phib[(xl >= a) & (xl < b)].max(initial=0.0))
              for a, b in ((0.0, 1 / 3), (1 / 3, 2 / 3), (2 / 3, 1.01))]
    at = {fr: float(tr[min(np.searchsorted(tr[:, 0], fr * tr[-1, 0]), len(tr) - 1), 2])
          if tr.size else 0.0 for fr in (0.25, 0.5, 0.75, 0.9, 0.95)}
    return dict(kind=res.plug, t_plug=p["t"] if p else None, l_plug=p["l"] if p else None,
                x_over_l=p["x"] / p["l"] if p else None, lp_over_l=float(res.lp[-1] / l),
                propagated=bool(np.any(res.propagating)), thirds_max=thirds,
                t_entry=(res.event("entry") or {}).get("t"), steps=int(res.n_steps),
                phib_max_at=at, **trace_summary(tr))


def trace_summary(tr, phib=0.99, near=0.98):
    """What the step-by-step max phibar does: its first crossings of `near` and of `phib`
    (t, l, x/l), how often it falls back below `near` after reaching it (releases), and its
    largest value."""
    if tr.size == 0:
        return dict(phib_max=0.0, first_near=None, first_jam=None, releases=0)
    above = tr[:, 2] >= near

    def first(mask):
        i = np.flatnonzero(mask)
        return None if i.size == 0 else dict(t=tr[i[0], 0], l=tr[i[0], 1], x_over_l=tr[i[0], 3])

    releases = int(np.sum(above[:-1] & ~above[1:]))
    return dict(phib_max=float(tr[:, 2].max()), first_near=first(above),
                first_jam=first(tr[:, 2] >= phib), releases=releases)


def summary(rows, tol=AGREE):
    """One markdown line per ray: the kind, t_plug and l_plug on each rung, the plan's
    resolution against twice it (issue 12's test), the last rung but one against the finest,
    and the wall time per rung."""
    runs = {}
    for q, _, res, v, ref, err, wall in rows:
        ray, quantity = q.split(" -> ")[0].rsplit(" ", 2)[0], q.split(" -> ")[0].rsplit(" ", 2)[1]
        r = runs.setdefault(ray, {"kind": [], "wall": []})
        r.setdefault(quantity, []).append(v)
        if quantity == "t_plug":
            r["kind"].append(res.split(": ")[-1])
            r["wall"].append(wall)
    twice = agreement(rows, tol, pair=(0, 1))

    def rel(a, b):
        return "n/a" if not (np.isfinite(a) and np.isfinite(b)) else f"{abs(a / b - 1):.2%}"

    lines = ["| ray | kind | t_plug [T*] | l_plug [l0] | t, l: 1x vs 2x | t, l: finest but one "
             "vs finest | 1x vs 2x within 2 % | wall s |", "|---|---|---|---|---|---|---|---|"]
    for ray, r in runs.items():
        t, l = r["t_plug"], r["l_plug"]
        fmt = " / ".join
        head = (f"| {ray.replace('leak-off plan ray ', '')} | {fmt(r['kind'])} | "
                f"{fmt(f'{v:.4g}' for v in t)} | {fmt(f'{v:.4g}' for v in l)} | ")
        walls = f"{fmt(f'{w:.2g}' for w in r['wall'])} |"
        if len(t) < 2:
            lines.append(head + "n/a | n/a | n/a | " + walls)
            continue
        lines.append(head + f"{rel(t[0], t[1])}, {rel(l[0], l[1])} | {rel(t[-2], t[-1])}, "
                     f"{rel(l[-2], l[-1])} | {'yes' if twice[ray] else 'no'} | " + walls)
    return lines


def print_rows(rows, out=print):
    """The rows as a markdown table, then the verdicts per ray: the plan's resolution against
    twice it (issue 12), and every rung against the finest; then the summary per ray."""
    out("| quantity | resolution | value | reference | error | wall s |")
    out("|---|---|---:|---:|---:|---:|")
    for q, _, res, v, ref, err, wall in rows:
        e = "n/a" if not np.isfinite(err) else f"{err:.2%}"
        out(f"| {q} | {res} | {v:.6g} | {ref:.6g} | {e} | {wall:.2f} |")
    twice, finest = agreement(rows, pair=(0, 1)), agreement(rows)
    for ray in twice:
        out(f"- {ray}: default vs 2x {'agree' if twice[ray] else 'do NOT agree'} within "
            f"{AGREE:.0%} (kind, t_plug, l_plug); every rung vs the finest: "
            f"{'agree' if finest[ray] else 'do NOT agree'}")
    out("")
    for line in summary(rows):
        out(line)


def case_lines(rows, tol=AGREE):
    """The named cases' plug rows (phasemap.convergence.leakoff_rows: quantity, mesh, resolution,
    value, reference, error, wall) as a markdown table of t_plug and l_plug, then one line per
    case: its kinds, and for each pair of neighbouring rungs the relative changes and
    `agreement`'s verdict on that pair."""
    plug = [r for r in rows if r[0].split("] ")[-1].startswith(("t_plug", "l_plug"))]
    out = ["| quantity | resolution | value | wall s |", "|---|---|---:|---:|"]
    out += [f"| {q} | {res} | {v:.6g} | {wall:.1f} |" for q, _, res, v, _, _, wall in plug]
    cases = {}
    for q, _, res, v, _, _, _ in plug:
        c = cases.setdefault(q.rsplit(" ", 2)[0], {"kind": [], "t_plug": [], "l_plug": []})
        quantity = q.split("] ")[-1].split(" ")[0]
        c[quantity].append(v)
        if quantity == "t_plug":
            c["kind"].append(res.split(": ", 1)[1].split(" ")[0])
    verdicts = [agreement(plug, tol, pair=(i, i + 1))
                for i in range(max(len(c["kind"]) for c in cases.values()) - 1)] if cases else []
    for ray, c in cases.items():
        pairs = []
        for i in range(len(c["kind"]) - 1):
            dt = abs(c["t_plug"][i] / c["t_plug"][i + 1] - 1.0)
            dl = abs(c["l_plug"][i] / c["l_plug"][i + 1] - 1.0)
            same = c["kind"][i] == c["kind"][i + 1]
            pairs.append(f"rungs {i + 1}/{i + 2}: t {dt:.2%}, l {dl:.2%}, "
                         f"{'same kind' if same else 'kind changes'}: "
                         f"{'within' if verdicts[i][ray] else 'NOT within'} {tol:.0%}")
        out.append(f"- {ray.split(' [')[0]}: {' / '.join(c['kind'])}; " + "; ".join(pairs))
    return out


def main(argv=None):
    """python3 -m phasemap.plug_ladder [PLAN.toml] [--ladder 1,2,4] [--rays lam:C,...]
    [--cases NAME,...]"""
    import argparse
    from sweeps.plan import load
    from .cli_maps import PLANS
    ap = argparse.ArgumentParser(prog="python3 -m phasemap.plug_ladder")
    ap.add_argument("plan", nargs="?", default=str(PLANS / "leakoff.toml"))
    ap.add_argument("--ladder", default="1,2", help="refine factors, e.g. 1,2,4")
    ap.add_argument("--rays", default=None, help="lam:C pairs, e.g. 53.3484:0.1,4.00056:0.2")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a plan override, e.g. subcells=16 (sweeps.plan)")
    ap.add_argument("--workers", type=int, default=2, help="local dask workers (default 2)")
    ap.add_argument("--cases", default=None, metavar="NAME,...",
                    help="instead of the plan's rays: these named leak-off cases (of "
                    "phasemap.convergence.LEAKOFF_PLAN_CASES) at the leak-off plan's resolution "
                    "on the ladder, one after the other on one core")
    ap.add_argument("--diagnose", action="store_true",
                    help="instead of the rows: `diagnose` per ray and rung (one JSON line each)")
    args = ap.parse_args(argv)
    try:
        ladder = tuple(int(f) for f in args.ladder.split(","))
        if list(ladder) != sorted(set(ladder)) or ladder[0] < 1:
            raise ValueError
    except ValueError:
        ap.error(f"--ladder: increasing integers >= 1 separated by commas, got {args.ladder!r}")
    try:
        rays = None if args.rays is None else [(float(a), float(b)) for a, b in
                                               (p.split(":") for p in args.rays.split(","))]
    except ValueError:
        ap.error(f"--rays: lam:C pairs separated by commas, got {args.rays!r}")
    load_kernels()
    if args.cases is not None:
        from .convergence import LEAKOFF_PLAN_CASES, leakoff_plan_resolution_rows
        names = args.cases.split(",")
        unknown = [n for n in names if n not in LEAKOFF_PLAN_CASES]
        if unknown:
            ap.error(f"--cases: names among {', '.join(LEAKOFF_PLAN_CASES)}, got {unknown[0]!r}")
        rows = leakoff_plan_resolution_rows(ladder, {n: LEAKOFF_PLAN_CASES[n] for n in names})
        for line in case_lines(rows):
            print(line, flush=True)
        return
    plan = load(args.plan, overrides=args.set)
    if not args.diagnose:
        from sweeps.driver import cluster
        with cluster(args.workers) as client:
            print_rows(plan_plug_rows(plan, ladder, rays, client))
        return
    todo = ([(Phi, lam, C) for Phi, lam, C, _ in plugged_rays(plan)] if rays is None else
            [(Phi, plan_lam(plan, lam), C) for Phi in plan.Phi for lam, C in rays])
    for Phi, lam, C in todo:
        for f in ladder:
            spec = dict(ray_spec(plan, lam, Phi, C, what="plug"), refine=f)
            print(json.dumps(dict(lam=lam, Phi=Phi, C=C, refine=f, **diagnose(spec))), flush=True)


if __name__ == "__main__":
    main()
