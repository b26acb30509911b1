"""The named leak-off plugs with particle sub-cells (Options.subcells, solver.subgrid).

`python3 -m phasemap.subcell_ladder [--out FILE.md]` (about 5 minutes on 2 cores) runs
table2-midplug and table2-screenout to their plug on fluid meshes 24 + 8, 48 + 16 and 96 + 32
(each rung halving cells, tip ratio exponent and step, as phasemap.convergence's ladder) with k
sub-cells per cell, and prints, per rung, the plug (kind, x/l, time, length) and the first times
the largest sub-cell phibar reaches 0.5 / 0.9 / 0.95 (the deposit's onset). With --tip (about
5 minutes on one core) it runs table 5's entry ray without leak-off instead (the paper's model,
the tip pile) on sub-cells k = 1 … 128.

Two readings of the table: along k at a fixed fluid mesh (does the transport converge?) and
along the fluid mesh at a fixed sub-cell size l / (n k) (does the fluid converge under it?).
"""
import argparse
import dataclasses
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

ONSETS = (0.5, 0.9, 0.95)
# (case, n, n_tip, refine f: tip ratio 1.5^(1/f), step / f, k)
RUNGS = (
    ("table2-midplug", 24, 8, 1, 1), ("table2-midplug", 24, 8, 1, 4),
    ("table2-midplug", 24, 8, 1, 16), ("table2-midplug", 24, 8, 1, 32),
    ("table2-midplug", 24, 8, 1, 64), ("table2-midplug", 48, 16, 2, 16),
    ("table2-midplug", 48, 16, 2, 32), ("table2-midplug", 96, 32, 4, 8),
    ("table2-midplug", 96, 32, 4, 16),
    ("table2-screenout", 24, 8, 1, 1), ("table2-screenout", 24, 8, 1, 16),
    ("table2-screenout", 24, 8, 1, 32), ("table2-screenout", 24, 8, 1, 64),
    ("table2-screenout", 48, 16, 2, 16), ("table2-screenout", 48, 16, 2, 32),
)


def run_rung(rung):
    """One rung: its plug and onset times, in SI."""
    from phasemap import cases
    from phasemap.cli import make_options, make_physical
    from solver.simulate import simulate
    name, n, n_tip, f, k = rung
    vals = dict(cases.CASES[name]["params"], n=n, n_tip=n_tip, stop_at_plug=True)
    phys = make_physical(vals)
    opt = make_options(vals, phys)
    opt = dataclasses.replace(opt, subcells=k, tip_ratio=1.5 ** (1.0 / f), growth=opt.growth / f,
                              dphib_max=opt.dphib_max / f, dw_max=opt.dw_max / f)
    t0 = time.perf_counter()
    res = simulate(phys, opt)
    wall = time.perf_counter() - t0
    T, l0 = phys.T_star, phys.l0
    plug = res.event("plug")
    onset = []
    for c in ONSETS:
        i = np.nonzero(res.phib_peak >= c)[0]
        onset.append(float(res.t[i[0]] * T) if i.size else None)
    return dict(rung=rung, status=res.status, steps=res.n_steps, wall=wall, onset=onset,
                kind=plug["where"] if plug else "none",
                x=plug["x"] / plug["l"] if plug else None,
                t=plug["t"] * T if plug else None, l=plug["l"] * l0 if plug else None)


# table 5's entry ray without leak-off (the paper's model), to l = 200 m: (n, n_tip, f, k)
TIP_RUNGS = ((24, 8, 1, 1), (24, 8, 1, 4), (24, 8, 1, 16), (24, 8, 1, 32), (24, 8, 1, 64),
             (24, 8, 1, 128), (24, 8, 1, 256), (48, 16, 2, 16), (48, 16, 2, 32), (48, 16, 2, 64),
             (48, 16, 2, 128))


def run_tip_rung(rung):
    """table5-entry (Griffith start, l_end 200 m) on n + n_tip at tip ratio 1.5^(1/f) (the step
    kept) with k sub-cells: peak phibar, where it ends, and the plug if the pile jams."""
    from phasemap import cases
    from phasemap.cli import make_options, make_physical
    from solver.simulate import simulate
    n, n_tip, f, k = rung
    vals = {key: v for key, v in cases.CASES["table5-entry"]["params"].items()
            if key not in ("t_end", "dx", "mesh")}
    vals.update(n=n, n_tip=n_tip, start="griffith", l_end=200.0, stop_at_plug=True)
    phys = make_physical(vals)
    opt = dataclasses.replace(make_options(vals, phys), subcells=k, tip_ratio=1.5 ** (1.0 / f))
    t0 = time.perf_counter()
    res = simulate(phys, opt)
    plug = res.event("plug")
    return dict(rung=rung, status=res.status, steps=res.n_steps, wall=time.perf_counter() - t0,
                peak=float(res.phib_max), xi=float(res.phib_peak_xi[-1]),
                t_entry=res.event("entry")["t"] * phys.T_star,
                plug=(plug["where"], plug["t"] * phys.T_star, plug["l"] * phys.l0,
                      plug["x"] / plug["l"]) if plug else None)


def tip_table(rows):
    out = ["| fluid mesh | k | peak phibar | x/l of the last peak | plug (t s, l m, x/l) | "
           "t_entry s | steps | wall s |", "|---|---:|---:|---:|---|---:|---:|---:|"]
    for r in rows:
        n, n_tip, f, k = r["rung"]
        p = r["plug"]
        ps = "none (l = 200 m)" if p is None else f"{p[0]} ({p[1]:.1f}, {p[2]:.1f}, {p[3]:.4f})"
        out.append(f"| {n} + {n_tip} (r = 1.5^(1/{f})) | {k} | {r['peak']:.4f} | {r['xi']:.4f} | "
                   f"{ps} | {r['t_entry']:.3f} | {r['steps']} | {r['wall']:.1f} |")
    return "\n".join(out)


def table(rows):
    head = ("| case | fluid mesh | step | k | sub-cell / l | plug (x/l) | t_plug s | l_plug m | "
            + " | ".join(f"peak >= {c} s" for c in ONSETS) + " | steps | wall s |")
    out = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        name, n, n_tip, f, k = r["rung"]
        fmt = (lambda v: "-" if v is None else f"{v:.3f}")
        out.append(f"| {name} | {n} + {n_tip} (r = 1.5^(1/{f})) | / {f} | {k} | "
                   f"1/{n * k} | {r['kind']} ({fmt(r['x'])}) | {fmt(r['t'])} | {fmt(r['l'])} | "
                   + " | ".join(fmt(v) for v in r["onset"])
                   + f" | {r['steps']} | {r['wall']:.1f} |")
    return "\n".join(out)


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
        order = sorted(TIP_RUNGS, key=lambda r: -r[0] * r[3])
        with ProcessPoolExecutor(max_workers=max(1, args.workers)) as ex:
            got = dict(zip(order, ex.map(run_tip_rung, order)))
        text = tip_table([got[r] for r in TIP_RUNGS])
        print(text)
        if args.out:
            with open(args.out, "w") as fh:
                fh.write("# python3 -m phasemap.subcell_ladder --tip\n\n" + text + "\n")
        return
    # the longest rungs first, so that two workers finish together
    order = sorted(RUNGS, key=lambda r: -r[1] * r[4] * r[3])
    with ProcessPoolExecutor(max_workers=max(1, args.workers)) as ex:
        got = dict(zip(order, ex.map(run_rung, order)))
    text = table([got[r] for r in RUNGS])
    print(text)
    if args.out:
        with open(args.out, "w") as fh:
            fh.write("# python3 -m phasemap.subcell_ladder\n\n" + text + "\n")


if __name__ == "__main__":
    main()
