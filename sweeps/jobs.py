"""The jobs the CLI runs: a sweep of rays into a cube, lam_c bisections, a cube's status."""
import itertools
import json
import math
import time
from dataclasses import replace
from pathlib import Path

from . import cube as _cube
from .atomic import atomic_text
from .bisect import Bracket, search
from .driver import DaskEvaluator, cluster, run_specs
from .plan import Plan
from .rays import PLUG_CODES, ray_spec
from .store import RunStore


def store_for(out):
    """The run store kept beside a cube: CUBE.nc -> CUBE.runs/."""
    out = Path(out)
    return RunStore(out.with_suffix(".runs"))


def write_plan(plan, out):
    """The fully resolved plan, next to the output (CUBE.plan.json)."""
    p = Path(out).with_suffix(".plan.json")
    with atomic_text(p) as f:
        f.write(json.dumps(plan.resolved(), indent=2, sort_keys=True) + "\n")
    return p


def sweep_specs(plan):
    return [ray_spec(plan, lam, Phi, C) for Phi in plan.Phi for C in plan.C for lam in plan.lams()]


def coarser(plan):
    """The next coarser resolution (half the cells, a twice larger smallest tip cell; on the
    paper scheme twice larger elements, at most l0/4), for the resolution error bar."""
    if plan.scheme == "paper":
        return replace(plan, dx=1.0 / max(4, round(0.5 / plan.dx)))
    return replace(plan, n=max(4, plan.n // 2), n_tip=plan.n_tip // 2, tip_cell=2.0 * plan.tip_cell)


def bisect_with(client, store, plan, Phis, tol=None, slots=2, error_bar=True, Cs=(0.0,)):
    """lam_c for each (Phi, C) of Phis x Cs (all advanced concurrently); each report (also
    `phasemap bisect --json`) has Phi, C, outcome ("found", "no_switch" or "failed"), lambda_c,
    lo, hi; n_runs: every run the search made for this (Phi, C), finished and failed (n_failed
    of them failed; see sweeps.bisect.Bracket.report), and n_runs_coarse, n_failed_coarse the
    same for the error bar's search; err (|lambda_c - the coarser mesh's|); computed: the runs
    of all these searches computed now rather than found in the run store; wall_s."""
    tol = plan.bisect_tol if tol is None else tol
    t0 = time.perf_counter()
    targets = list(itertools.product(Phis, Cs))

    def one(pl):
        brs = [Bracket(P, pl.bisect_lo, pl.bisect_hi, tol, pl.bisect_lam_min, pl.bisect_lam_max,
                       C=C, below=pl.bisect_below, points=pl.bisect_points) for P, C in targets]
        ev = DaskEvaluator(client, store,
                           lambda i, lam: ray_spec(pl, lam, *targets[i], what="plug"))
        search(brs, ev, slots)
        return [b.report() for b in brs], ev.n_computed

    reports, computed = one(plan)
    if error_bar:
        coarse, c2 = one(coarser(plan))
        computed += c2
        for r, c in zip(reports, coarse):
            r["coarse_lambda_c"] = c["lambda_c"]
            r["err"] = (abs(r["lambda_c"] - c["lambda_c"])
                        if r["lambda_c"] is not None and c["lambda_c"] is not None else None)
            r["n_runs_coarse"] = c["n_runs"]
            r["n_failed_coarse"] = c["n_failed"]
    wall = time.perf_counter() - t0
    for r in reports:
        r["wall_s"] = wall
        r["computed"] = computed
        r["tol"] = tol
    return reports


def sweep(plan, out, workers=2, scheduler=None, quiet=False, bisect=True):
    """Run every ray of the plan (resuming from the store), bisect plan.bisect_Phi, write the
    cube atomically; returns (dataset, summary)."""
    t0 = time.perf_counter()
    specs = sweep_specs(plan)
    with cluster(workers, scheduler, quiet=quiet) as client:
        # written only once the cluster is there: a scheduler that cannot be reached leaves
        # nothing behind
        store = store_for(out)
        write_plan(plan, out)
        n_workers = len(client.scheduler_info()["workers"])
        records, computed = run_specs(client, specs, store, quiet=quiet)
        reports = []
        if bisect and plan.bisect_Phi:
            reports = bisect_with(client, store, plan, list(plan.bisect_Phi), slots=n_workers,
                                  Cs=plan.C)
    ds = _cube.build(plan, records, reports)
    _cube.write(ds, out)
    failed = sum(r["plug"] == "failed" for r in records)
    return ds, dict(cube=str(out), runs=len(specs), computed=computed, failed=failed,
                    workers=n_workers, wall_s=time.perf_counter() - t0, lambda_c=reports)


def status(path, prune=False):
    """What a cube holds: rays done / failed / missing, and lam_c per bisected (Phi, C); and its
    run store (CUBE.runs/): records, and how many are stale (another solver version's), which
    prune=True deletes first."""
    ds = _cube.read(path)                 # first: a file that is no cube prunes nothing
    store = store_for(path)
    stale = store.stale()
    pruned = store.prune(stale) if prune else 0
    codes = _cube.decode(ds["plug"])
    plug = ds["plug"].values
    kinds = {codes[c]: int((plug == c).sum()) for c in codes}
    out = dict(cube=str(path), scheme=ds.attrs.get("scheme", "converged"), rays=int(plug.size), done=int(((plug != 0) & (plug != PLUG_CODES["failed"])).sum()),
               failed=kinds.get("failed", 0), missing=kinds.get("not_run", 0),
               plug_kinds={k: v for k, v in kinds.items() if k not in ("not_run", "failed")},
               Phi=ds["Phi"].values.tolist(), C=ds["C"].values.tolist(),
               lam_range=[float(ds["lam"].min()), float(ds["lam"].max())],
               store=dict(path=str(store.root), records=len(store) + len(store.failures()),
                          stale=len(stale) - pruned, pruned=pruned))
    if "Phi_c" in ds.coords:
        oc = _cube.decode(ds["bisect_outcome"])
        out["lambda_c"] = [dict(Phi=float(P), C=float(C), lambda_c=_f(ds["lambda_c"].values[i, c]),
                                lo=_f(ds["lambda_c_lo"].values[i, c]), hi=_f(ds["lambda_c_hi"].values[i, c]),
                                err=_f(ds["lambda_c_err"].values[i, c]),
                                outcome=oc[int(ds["bisect_outcome"].values[i, c])])
                           for i, P in enumerate(ds["Phi_c"].values)
                           for c, C in enumerate(ds["C"].values)
                           if oc[int(ds["bisect_outcome"].values[i, c])] != "not_run"]
    return out


def _f(v):
    v = float(v)
    return None if math.isnan(v) else v
