"""The plugs of a plan under refinement (issue 12: "on every plugged ray of a small plan, the
kind is the same and t_plug, l_plug agree within 2 % at the default resolution and at twice it").

Every ray of a plan that plugs at the plan's own resolution is run again with every cell and the
time step divided by f (sweeps.rays.refine_options: n, n_tip times f, tip_ratio^(1/f), the step
limiters growth, dphib_max, dw_max over f; the spec key `refine`). The rows have the shape of
phasemap.convergence's (quantity, mesh, resolution, value, reference, error, wall_s), t_plug in
T* and l_plug in l0, against the finest rung: error = |value/reference - 1|.
`phib_trace` follows a run's largest phibar step by step (a diagnostic of why a plug time moves).
"""
import contextlib
import math

import numpy as np

from solver import simulate as _simulate
from sweeps.rays import ray_kind, ray_options, ray_spec, run_ray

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


def ladder_records(plan, lam, Phi, C, ladder=DEFAULT_LADDER, client=None, base=None):
    """One ray's records on each rung of the ladder (refine factors; base: the record of
    refine = 1, when already run)."""
    spec = ray_spec(plan, lam, Phi, C, what="plug")
    todo = [f for f in ladder if not (f == 1 and base is not None)]
    got = dict(zip(todo, _run_all([dict(spec, refine=f) if f != 1 else spec for f in todo],
                                  client)))
    if base is not None and 1 in ladder:
        got[1] = base
    return [got[f] for f in ladder]


def resolution_label(rec):
    """A rung's mesh and step, and the ray's outcome on it."""
    o = ray_options(rec["spec"])
    return (f"n={o.n}+{o.n_tip} r={o.tip_ratio:.4g} growth={o.growth:g} dphib={o.dphib_max:g} "
            f"dw={o.dw_max:g}: {ray_kind(rec)}")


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


def plan_plug_rows(plan, ladder=DEFAULT_LADDER, rays=None, client=None):
    """Rows (quantity, mesh, resolution, value, reference, error, wall_s) for every ray of the
    plan that plugs at its own resolution, on each rung of `ladder` (refine factors, coarse to
    fine; the reference is the finest). rays: a list of (lam, C) pairs to take as the plugged
    ones instead of running the whole plan (each at every Phi of the plan; a pair that does not
    plug at the plan's resolution still gets its rows, with NaN values)."""
    if list(ladder) != sorted(set(ladder)) or ladder[0] < 1:
        raise ValueError(f"ladder: increasing refine factors >= 1, got {ladder}")
    if rays is None:
        todo = [(Phi, lam, C, rec) for Phi, lam, C, rec in plugged_rays(plan, client)]
    else:
        todo = [(Phi, float(lam), float(C), None) for Phi in plan.Phi for lam, C in rays]
    rows = []
    for Phi, lam, C, base in todo:
        recs = ladder_records(plan, lam, Phi, C, ladder, client, base)
        rows += ray_rows(lam, Phi, C, recs, multi_Phi=len(plan.Phi) > 1)
    return rows


def agreement(rows, tol=AGREE):
    """Per ray (quantity without its t_plug/l_plug part): whether every rung has the same kind
    and both t_plug and l_plug agree with the finest rung within tol."""
    out = {}
    for q, _, res, v, ref, err, _ in rows:
        ray = q.split(" t_plug")[0].split(" l_plug")[0]
        same_kind = "/" not in q.split(" -> ")[-1]
        ok = same_kind and np.isfinite(err) and err <= tol
        out[ray] = out.get(ray, True) and ok
    return out


@contextlib.contextmanager
def _traced(trace):
    """Within the block, every accepted step of solver.simulate appends (t, l, max phibar,
    x/l of that cell) to `trace` (wraps the particle update, which runs once per step and sees
    dt, l and the mesh; the run itself is unchanged)."""
    advance = _simulate._Particles.advance
    clock = {"t": 0.0}

    def traced(self, mesh, w, l, dt, *a):
        out = advance(self, mesh, w, l, dt, *a)
        clock["t"] += dt
        if self.on and self.phib.size:
            i = int(np.argmax(self.phib))
            trace.append((clock["t"], l, float(self.phib[i]),
                          0.5 * (mesh.xi_f[i] + mesh.xi_f[i + 1])))
        return out

    _simulate._Particles.advance = traced
    try:
        yield trace
    finally:
        _simulate._Particles.advance = advance


def phib_trace(spec):
    """A diagnostic: (record, array of (t [T*], l [l0], max phibar, its x/l) per step) of one
    ray spec (run_ray under _traced)."""
    trace = []
    with _traced(trace):
        rec = run_ray(spec)
    return rec, np.array(trace).reshape(-1, 4)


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


def print_rows(rows, out=print):
    """The rows as a markdown table, then the verdict per ray."""
    out("| quantity | resolution | value | reference | error | wall s |")
    out("|---|---|---:|---:|---:|---:|")
    for q, _, res, v, ref, err, wall in rows:
        e = "n/a" if not np.isfinite(err) else f"{err:.2%}"
        out(f"| {q} | {res} | {v:.6g} | {ref:.6g} | {e} | {wall:.2f} |")
    for ray, ok in agreement(rows).items():
        out(f"- {ray}: {'agrees' if ok else 'does NOT agree'} within {AGREE:.0%}")


def main(argv=None):
    """python3 -m phasemap.plug_ladder [PLAN.toml] [--ladder 1,2,4] [--rays lam:C,...]"""
    import argparse
    from sweeps.plan import load
    from .cli_maps import PLANS
    ap = argparse.ArgumentParser(prog="python3 -m phasemap.plug_ladder")
    ap.add_argument("plan", nargs="?", default=str(PLANS / "leakoff.toml"))
    ap.add_argument("--ladder", default="1,2", help="refine factors, e.g. 1,2,4")
    ap.add_argument("--rays", default=None, help="lam:C pairs, e.g. 53.3484:0.1,4.00056:0.2")
    args = ap.parse_args(argv)
    ladder = tuple(int(f) for f in args.ladder.split(","))
    rays = None if args.rays is None else [tuple(map(float, p.split(":")))
                                           for p in args.rays.split(",")]
    _simulate.load_kernels()
    print_rows(plan_plug_rows(load(args.plan), ladder, rays))


if __name__ == "__main__":
    main()
