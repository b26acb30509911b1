"""The named leak-off plugs with particle sub-cells (Options.subcells, solver.subgrid).

`python3 -m phasemap.subcell_ladder [--out FILE.md]` (about 5 minutes on 2 cores) runs
table2-midplug and table2-screenout to their plug on fluid meshes 24 + 8, 48 + 16 and 96 + 32
(each rung halving cells, tip ratio exponent and step: sweeps.rays.refine_options) with k
sub-cells per cell, and prints, per rung, the plug (kind, x/l, time, length) and the first times
the largest sub-cell phibar reaches 0.5 / 0.9 / 0.95 (the deposit's onset). With --tip (about
5 minutes on one core) it runs table 5's entry ray without leak-off instead (the paper's model,
the tip pile, Griffith start, to l = 200 m) on sub-cells k = 1 … 256.

Two readings of the table: along k at a fixed fluid mesh (does the transport converge?) and
along the fluid mesh at a fixed sub-cell size l / (n k) (does the fluid converge under it?).
"""
import argparse
import dataclasses
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

ONSETS = (0.5, 0.9, 0.95)
BASE = dict(n=24, n_tip=8)        # refine f = 1; f = 2, 4 are 48 + 16 and 96 + 32
# (case, refine f, k)
RUNGS = (
    ("table2-midplug", 1, 1), ("table2-midplug", 1, 4), ("table2-midplug", 1, 16),
    ("table2-midplug", 1, 32), ("table2-midplug", 1, 64), ("table2-midplug", 2, 16),
    ("table2-midplug", 2, 32), ("table2-midplug", 4, 8), ("table2-midplug", 4, 16),
    ("table2-screenout", 1, 1), ("table2-screenout", 1, 16), ("table2-screenout", 1, 32),
    ("table2-screenout", 1, 64), ("table2-screenout", 2, 16), ("table2-screenout", 2, 32),
)
# table 5's entry ray without leak-off (the paper's model): (refine f, k)
TIP_RUNGS = ((1, 1), (1, 4), (1, 16), (1, 32), (1, 64), (1, 128), (1, 256), (2, 16), (2, 32),
             (2, 64), (2, 128))
TIP_RAY = dict(start="griffith", l_end=200.0)


def _run(name, f, k, **over):
    """A named case to its plug on BASE refined f times (sweeps.rays.refine_options: cells,
    tip exponent and step) with k sub-cells: (Result, Physical, Options, wall s)."""
    from phasemap import cases
    from phasemap.cli import make_options, make_physical
    from solver.simulate import simulate
    from sweeps.rays import refine_options
    vals = dict(cases.CASES[name]["params"], **BASE, stop_at_plug=True)
    if over:                         # a given end or mesh replaces the case's
        for key in ("t_end", "l_end", "dx", "mesh"):
            vals.pop(key, None)
        vals.update(over)
    phys = make_physical(vals)
    opt = dataclasses.replace(refine_options(make_options(vals, phys), f), subcells=k)
    t0 = time.perf_counter()
    res = simulate(phys, opt)
    return res, phys, opt, time.perf_counter() - t0


def _first_time(res, c, T):
    i = np.nonzero(res.phib_peak >= c)[0]
    return float(res.t[i[0]] * T) if i.size else None


def _common(rung, res, phys, opt, wall):
    plug = res.event("plug")
    return dict(rung=rung, mesh=f"{opt.n} + {opt.n_tip} (r = {opt.tip_ratio:.4g})",
                n=opt.n, status=res.status, steps=res.n_steps, wall=wall,
                particle_mass_error=float(res.particle_mass_error),
                kind=plug["where"] if plug else "none",
                x=plug["x"] / plug["l"] if plug else None,
                t=plug["t"] * phys.T_star if plug else None,
                l=plug["l"] * phys.l0 if plug else None)


def run_rung(rung):
    """One (case, f, k) rung: its plug and onset times, in SI."""
    name, f, k = rung
    res, phys, opt, wall = _run(name, f, k)
    return dict(_common(rung, res, phys, opt, wall),
                onset=[_first_time(res, c, phys.T_star) for c in ONSETS])


def run_tip_rung(rung):
    """One (f, k) rung of table5-entry to l = 200 m: peak phibar, where it ends, the plug if
    the pile jams."""
    f, k = rung
    res, phys, opt, wall = _run("table5-entry", f, k, **TIP_RAY)
    return dict(_common(rung, res, phys, opt, wall), peak=float(res.phib_max),
                xi=float(res.phib_peak_xi[-1]), t_entry=res.event("entry")["t"] * phys.T_star)


def _fmt(v):
    return "-" if v is None else f"{v:.3f}"


def tip_table(rows):
    out = ["| fluid mesh | step | k | peak phibar | x/l of the last peak | plug (t s, l m, x/l) | "
           "t_entry s | steps | wall s |", "|---|---|---:|---:|---:|---|---:|---:|---:|"]
    for r in rows:
        f, k = r["rung"]
        ps = ("none (l = 200 m)" if r["t"] is None else
              f"{r['kind']} ({r['t']:.1f}, {r['l']:.1f}, {r['x']:.4f})")
        out.append(f"| {r['mesh']} | / {f} | {k} | {r['peak']:.4f} | {r['xi']:.4f} | {ps} | "
                   f"{r['t_entry']:.3f} | {r['steps']} | {r['wall']:.1f} |")
    return "\n".join(out)


def table(rows):
    head = ("| case | fluid mesh | step | k | sub-cell / l | plug (x/l) | t_plug s | l_plug m | "
            + " | ".join(f"peak >= {c} s" for c in ONSETS) + " | steps | wall s |")
    out = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        name, f, k = r["rung"]
        out.append(f"| {name} | {r['mesh']} | / {f} | {k} | 1/{r['n'] * k} | {r['kind']} "
                   f"({_fmt(r['x'])}) | {_fmt(r['t'])} | {_fmt(r['l'])} | "
                   + " | ".join(_fmt(v) for v in r["onset"])
                   + f" | {r['steps']} | {r['wall']:.1f} |")
    return "\n".join(out)


def _ladder(rungs, run, tabulate, workers, out, command):
    """Run the rungs (the costliest first, f x k, so that the workers finish together), print
    the table and write it to `out` when given."""
    order = sorted(rungs, key=lambda r: -r[-2] * r[-1])
    with ProcessPoolExecutor(max_workers=max(1, workers)) as ex:
        got = dict(zip(order, ex.map(run, order)))
    text = tabulate([got[r] for r in rungs])
    print(text)
    if out:
        with open(out, "w") as fh:
            fh.write(f"# {command}\n\n{text}\n")


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python3 -m phasemap.subcell_ladder")
    ap.add_argument("--out", help="also write the table to this file")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--tip", action="store_true",
                    help="instead: table 5's entry ray without leak-off (the tip pile)")
    args = ap.parse_args(argv)
    from solver.simulate import load_kernels
    load_kernels()
    if args.tip:
        _ladder(TIP_RUNGS, run_tip_rung, tip_table, args.workers, args.out,
                "python3 -m phasemap.subcell_ladder --tip")
    else:
        _ladder(RUNGS, run_rung, table, args.workers, args.out,
                "python3 -m phasemap.subcell_ladder")


if __name__ == "__main__":
    main()
