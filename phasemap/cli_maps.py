"""The mapping commands: sweep, bisect, status (sweeps/ does the work; this parses and prints).

    phasemap sweep PLAN.toml [key=value ...] [--out CUBE.nc] [--workers N] [--scheduler ADDR]
    phasemap bisect --Phi 0.25 [--C 0.1] [--tol 0.01] [--cube CUBE.nc] [--plan PLAN.toml] [--json]
    phasemap status CUBE.nc [--prune] [--json]

Exit status: 0 done; 1 some runs failed (the sweep still finished and recorded them);
2 bad input (one line on stderr naming the parameter and its valid range, nothing written).
"""
import json
import math
import os
import sys
from pathlib import Path

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2
PLANS = Path(__file__).resolve().parent.parent / "sweeps" / "plans"


def default_store():
    """Where `bisect` keeps its runs when no cube is named."""
    return Path(os.environ.get("PHASEMAP_STORE", Path.home() / ".cache" / "phasemap" / "runs"))


def add_parsers(sub):
    s = sub.add_parser("sweep", allow_abbrev=False, help="run a plan's rays on dask, write a cube",
                       description="Run every (lam, Phi) ray of PLAN.toml on a dask cluster, "
                       "bisect lam_c for its bisect_Phi, and write the cube (netCDF4). Finished "
                       "runs are kept in CUBE.runs/; a re-run resumes.")
    s.add_argument("plan", metavar="PLAN.toml", help="a plan file (sweeps/plans/*.toml), or 'default'")
    s.add_argument("overrides", nargs="*", metavar="key=value", help="plan overrides (TOML values)")
    _cluster_args(s)
    s.add_argument("--out", metavar="CUBE.nc", default="outputs/cube.nc", help="the cube to write")
    s.add_argument("--no-bisect", action="store_true", help="skip the lam_c bisections")
    s.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    s.set_defaults(func=cmd_sweep)

    b = sub.add_parser("bisect", allow_abbrev=False,
                       help="lam_c for one (Phi, C): where the plug kind switches",
                       description="Bisect the critical slope lam_c at this Phi and leak-off "
                       "number C where the plug kind switches from the plan's bisect_below "
                       "kinds (default entry, the paper's lam_c) to any other, with a resolution "
                       "error bar (the same bisection at the next coarser mesh); no_switch "
                       "with the reason when the plan's lam range holds none.")
    b.add_argument("--Phi", required=True, metavar="PHI", help="injected concentration, in (0, 1)")
    b.add_argument("--C", metavar="C", default="0", help="leak-off number Cn = C0/K0^2 >= 0 "
                   "(default 0; with --cube, one of the cube's C values)")
    b.add_argument("--tol", metavar="TOL", help="relative bracket width to stop at, in (0, 1) (default: the plan's)")
    b.add_argument("--plan", metavar="PLAN.toml", help="resolution, inlet and search range "
                   "(default: sweeps/plans/default.toml, or leakoff.toml when --C > 0)")
    b.add_argument("overrides", nargs="*", metavar="key=value", help="plan overrides (TOML values)")
    b.add_argument("--cube", metavar="CUBE.nc", help="merge lam_c into this cube (and use its run store)")
    b.add_argument("--no-error-bar", action="store_true", help="skip the coarser-mesh bisection")
    _cluster_args(b)
    b.add_argument("--json", action="store_true", help="print one JSON object on stdout "
                   "(outcome found | no_switch | failed, lambda_c, lo, hi, err; n_runs: every run "
                   "the bisection made, finished and failed, n_failed of them failed)")
    b.set_defaults(func=cmd_bisect)

    f = sub.add_parser("figures", allow_abbrev=False, help="draw figs. 9, 10, 13, 14 (and the plug map) from a cube",
                       description="Draw the paper's figures 9, 10, 13, 14 (PNG and PDF) from a cube, "
                       "one set per leak-off slice C (fig13.png for C = 0 or the only slice, "
                       "fig13_C0.1.png ...), and the plug map over (lam, C) per Phi "
                       "(fig_plugmap_Phi0.2.png; by default only for a cube with several C).")
    f.add_argument("which", nargs="*", metavar="FIG", help="figure names among 9 10 13 14 plugmap "
                   "(default: 9 10 13 14, and plugmap when the cube has several C)")
    f.add_argument("--cube", metavar="CUBE.nc", default="outputs/cube.nc")
    f.add_argument("--out", metavar="DIR", default="outputs")
    f.set_defaults(func=cmd_figures)

    p = sub.add_parser("predict", allow_abbrev=False, help="plug kind (and time) from the cube",
                       description="Answer a plug prediction from the cube: give --lam --Phi, or "
                       "--K --A --Phi, or the physical --E --nu --KIc --mu --Pw --l0 --a --Phi.")
    for flag, h in (("lam", "ray slope lambda = K^2/A, > 0"), ("K", "dimensionless toughness, > 0"),
                    ("A", "dimensionless particle size, > 0"),
                    ("Phi", "injected concentration phibar_0, in (0, 1)"),
                    ("phi0", "injected volume fraction phi_0 (= 0.585 Phi), in (0, 0.585)"),
                    ("E", "[Pa]"), ("nu", ""), ("KIc", "[Pa m^0.5]"), ("mu", "[Pa s]"),
                    ("Pw", "[Pa]"), ("l0", "[m]"), ("a", "particle radius [m]"),
                    ("C", "leak-off number Cn = C0/K0^2 >= 0 (default 0), within the cube's C range"),
                    ("CL", "Carter leak-off coefficient of each wall [m/s^0.5] >= 0, with the "
                           "physical flags (converted to Cn)")):
        p.add_argument(f"--{flag}", metavar="X", help=h or None)
    p.add_argument("--cube", metavar="CUBE.nc", default="outputs/cube.nc",
                   help="default: ./outputs/cube.nc, else the cube shipped in phasemap's outputs/")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_predict)

    r = sub.add_parser("reproduce", allow_abbrev=False, help="the main job: cubes and figures into outputs/",
                       description="Run the default plan on the local cluster (resuming if "
                       "interrupted), write outputs/cube.nc and figures 9, 10, 13, 14; then the "
                       "paper scheme's (sweeps/plans/paper.toml, a labelled diagnostic) into "
                       "outputs/paper/, and the leak-off plan into outputs/leakoff/ with its "
                       "figures (per C and the plug map).")
    r.add_argument("--plan", metavar="PLAN.toml", help="default: sweeps/plans/default.toml")
    r.add_argument("--leakoff-plan", metavar="PLAN.toml", help="default: sweeps/plans/leakoff.toml")
    r.add_argument("overrides", nargs="*", metavar="key=value",
                   help="plan overrides, applied to every part run")
    r.add_argument("--out", metavar="DIR", default="outputs")
    r.add_argument("--only", metavar="PART", action="append",
                   help="run only this part: converged (the default plan into DIR), paper "
                   "(the paper scheme into DIR/paper) or leakoff (the leak-off cube into "
                   "DIR/leakoff); repeatable. Default: all parts")
    _cluster_args(r)
    r.set_defaults(func=cmd_reproduce)

    c = sub.add_parser("convergence", allow_abbrev=False, help="error against run time, per quantity",
                       description="Measure each quantity's error against the wall time it cost over "
                       "resolution ladders (both meshes); write outputs/convergence.csv and "
                       "outputs/work_precision.png.")
    c.add_argument("--quick", action="store_true", help="shorter ladders (about a minute)")
    c.add_argument("--only", metavar="PART", action="append", default=None,
                   help="run only this part (repeatable; e.g. leakoff_plan): its rows replace "
                   "theirs in DIR/convergence.csv, the other parts' rows stay. Parts: griffith, "
                   "kgd, exponential, table4, fig6, table5, table5_200m, plug_phib, frozen_ramp, "
                   "leakoff, leakoff_muscl, leakoff_plan_resolution, leakoff_plan, lambda_c, paper, "
                   "paper_lambda_c")
    c.add_argument("--out", metavar="DIR", default="outputs")
    c.set_defaults(func=cmd_convergence)

    st = sub.add_parser("status", allow_abbrev=False, help="what a cube holds: done, failed, missing")
    st.add_argument("cube", metavar="CUBE.nc")
    st.add_argument("--prune", action="store_true", help="delete the cube's stale run records "
                    "(CUBE.runs/ records of another solver version, which no sweep reads again)")
    st.add_argument("--json", action="store_true")
    st.set_defaults(func=cmd_status)


def _cluster_args(p):
    p.add_argument("--workers", metavar="N", default="2", help="local worker processes (default 2)")
    p.add_argument("--scheduler", metavar="ADDR", help="use an existing dask scheduler "
                   "(tcp://host:port or a scheduler JSON file) instead of a local cluster")


def workers_of(args):
    from solver.params import InputError
    try:
        n = int(args.workers)
    except ValueError:
        raise InputError("workers", "an integer in [1, 256]", args.workers) from None
    if not 1 <= n <= 256:
        raise InputError("workers", "an integer in [1, 256]", n)
    return n


def plan_of(path, overrides):
    from sweeps.plan import load
    if path in (None, "default"):
        path = PLANS / "default.toml"
    return load(path, overrides)


def _plan_as(flag, path, overrides):
    """plan_of, with a bad plan file reported under the flag that named it."""
    from solver.params import InputError
    try:
        return plan_of(path, overrides)
    except InputError as e:
        if e.param != "plan":
            raise
        raise InputError(flag, str(e).split(" must be ", 1)[-1], path) from None


def _out_path(text, flag="out"):
    from solver.params import InputError
    p = Path(text)
    if p.suffix != ".nc":
        raise InputError(flag, "a path ending in .nc", text)
    if p.exists() and p.is_dir():
        raise InputError(flag, "a file path, not a directory", text)
    parent = p.parent if str(p.parent) else Path(".")
    if parent.exists() and not os.access(parent, os.W_OK):
        raise InputError(flag, "in a writable directory", text)
    if not parent.exists() and parent.parent.exists() and not os.access(parent.parent, os.W_OK):
        raise InputError(flag, "in a writable directory", text)
    return p


def cmd_sweep(args):
    from sweeps.jobs import sweep
    plan = plan_of(args.plan, args.overrides)
    out = _out_path(args.out)
    n = workers_of(args)
    ds, summary = sweep(plan, out, workers=n, scheduler=args.scheduler, quiet=False,
                        bisect=not args.no_bisect)
    if args.json:
        print(json.dumps(summary, allow_nan=False, default=str))
    else:
        print(f"cube: {out}  ({summary['runs']} rays, {summary['computed']} computed now, "
              f"{summary['failed']} failed, {summary['wall_s']:.1f} s on {summary['workers']} workers)")
        for r in summary["lambda_c"]:
            print(_lambda_line(r))
    return EXIT_FAILED if summary["failed"] else EXIT_OK


def _runs_text(r):
    """n_runs counts every run the bisection made, finished and failed (sweeps.jobs.bisect_with)."""
    return f"{r['n_runs']} runs made, {r.get('n_failed', 0)} of them failed"


def _lambda_line(r):
    at = f"Phi = {r['Phi']:g}" + (f", C = {r['C']:g}" if r.get("C") else "")
    if r["lambda_c"] is None:
        return f"{at}: {r['outcome']}: {r['reason']} ({_runs_text(r)})"
    err = f" +- {r['err']:.3g} (resolution)" if r.get("err") is not None else ""
    return (f"{at}: lambda_c = {r['lambda_c']:.4g} in [{r['lo']:.4g}, {r['hi']:.4g}]"
            f"{err} ({_runs_text(r)})")


def check_mergeable(plan, ds, C, raw_C=None):
    """A bisection of `plan` at leak-off number C can be merged into the cube ds: the same
    switch (the kinds below lambda_c, as sets: a plan keeps them in its own order, the cube
    sorted) and C on the cube's C axis. InputError naming bisect_below or C otherwise."""
    from solver.params import InputError
    from sweeps import cube as _cube
    if "lambda_c" in ds and set(plan.bisect_below) != set(_cube.below_kinds(ds)):
        raise InputError("bisect_below", "the cube's switch (" + " ".join(
            _cube.below_kinds(ds)) + " below lambda_c) to merge into it",
            list(plan.bisect_below))
    cube_C = [float(c) for c in ds["C"].values]
    if not any(abs(c - C) <= 1e-12 * max(1.0, C) for c in cube_C):
        raise InputError("C", "one of the cube's leak-off numbers " +
                         ", ".join(f"{c:g}" for c in cube_C) + " (to merge into it)",
                         C if raw_C is None else raw_C)


def cmd_bisect(args):
    import time
    t_start = time.perf_counter()
    from solver.params import InputError, in_range
    from sweeps import cube as _cube
    from sweeps.driver import cluster
    from sweeps.jobs import bisect_with, store_for
    from sweeps.store import RunStore
    try:
        Phi = float(args.Phi)
    except ValueError:
        raise InputError("Phi", "a number in (0, 1)", args.Phi) from None
    in_range("Phi", Phi, 0.0, 1.0, lo_open=True)
    try:
        C = float(args.C)
    except ValueError:
        raise InputError("C", "a leak-off number >= 0", args.C) from None
    in_range("C", C, 0.0, math.inf)
    tol = None
    if args.tol is not None:
        try:
            tol = float(args.tol)
        except ValueError:
            raise InputError("tol", "a number in (0, 1)", args.tol) from None
        if not (math.isfinite(tol) and 0.0 < tol < 1.0):
            raise InputError("tol", "a number in (0, 1)", args.tol)
    # with leak-off the paper's default plan (closed start) cannot run: the leak-off plan's
    # start, inlet and end rule are the default then
    plan = plan_of(args.plan if args.plan or C == 0.0 else PLANS / "leakoff.toml", args.overrides)
    n = workers_of(args)
    ds = None
    if args.cube:
        cube_path = _out_path(args.cube, "cube")
        if not cube_path.exists():
            raise InputError("cube", "an existing cube (make one with phasemap sweep)", args.cube)
        try:
            ds = _cube.read(cube_path)
        except Exception as e:
            raise InputError("cube", f"a phasemap netCDF cube ({type(e).__name__})", args.cube) from None
        from sweeps.plan import Plan, parse_override
        if args.plan:
            raise InputError("plan", "left out with --cube (the cube's own plan is used)", args.plan)
        plan = Plan.from_resolved(ds.attrs["plan"])     # the cube's plan, then the overrides
        changes = dict(parse_override(o) for o in args.overrides)
        if changes:
            try:
                plan = Plan.from_resolved({**json.loads(plan.to_json()), **changes})
            except TypeError as e:
                raise InputError("override", "plan keys of the right kind", str(e)) from None
        check_mergeable(plan, ds, C, args.C)
        store = store_for(cube_path)
    else:
        store = RunStore(default_store())
    with cluster(n, args.scheduler, quiet=args.json) as client:
        slots = len(client.scheduler_info()["workers"])
        rep = bisect_with(client, store, plan, [Phi], tol=tol, slots=slots,
                          error_bar=not args.no_error_bar, Cs=[C])[0]
    rep["workers"] = slots
    rep["search_s"] = rep["wall_s"]
    rep["wall_s"] = time.perf_counter() - t_start       # cluster start included
    if ds is not None:
        _cube.write(_cube.with_lambda_c(ds, [rep]), cube_path)
        rep["cube"] = str(cube_path)
    if args.json:
        print(json.dumps(rep, allow_nan=False))
    else:
        print(_lambda_line(rep) + f"  [{rep['wall_s']:.1f} s, {rep['computed']} runs computed]")
    return EXIT_OK if rep["outcome"] != "failed" else EXIT_FAILED


def cmd_status(args):
    from solver.params import InputError
    from sweeps.jobs import status
    p = Path(args.cube)
    if not p.is_file():
        raise InputError("cube", "an existing cube file", args.cube)
    try:
        out = status(p, prune=args.prune)
    except Exception as e:
        raise InputError("cube", f"a phasemap netCDF cube ({type(e).__name__})", args.cube) from None
    if args.json:
        print(json.dumps(out, allow_nan=False))
        return EXIT_OK
    label = " (paper scheme, diagnostic)" if out["scheme"] == "paper" else ""
    print(f"{out['cube']}{label}: {out['rays']} rays: {out['done']} done, {out['failed']} failed, "
          f"{out['missing']} missing; plug kinds {out['plug_kinds']}")
    st = out["store"]
    print(f"  run store {st['path']}: {st['records']} records, {st['stale']} stale (another "
          f"solver version's" + (f"; {st['pruned']} pruned" if args.prune else
                                 "; --prune deletes them") + ")")
    for r in out.get("lambda_c", []):
        lc = "n/a" if r["lambda_c"] is None else f"{r['lambda_c']:.4g} in [{r['lo']:.4g}, {r['hi']:.4g}]"
        print(f"  Phi = {r['Phi']:g}, C = {r['C']:g}: lambda_c {lc} ({r['outcome']})")
    return EXIT_OK


def _read_cube(text):
    from solver.params import InputError
    from sweeps import cube as _cube
    p = Path(text)
    if not p.is_file():
        raise InputError("cube", "an existing cube file (make one with phasemap reproduce)", text)
    try:
        ds = _cube.read(p)
        ds["plug"], ds["state"]
    except Exception as e:
        raise InputError("cube", f"a phasemap netCDF cube ({type(e).__name__})", text) from None
    if any(ds.sizes.get(d, 0) == 0 for d in ("Phi", "C", "lam")):
        raise InputError("cube", "a cube with at least one ray (this one has " + ", ".join(
            f"{d} {ds.sizes.get(d, 0)}" for d in ("Phi", "C", "lam")) + ")", text)
    return ds


def cmd_figures(args):
    from solver.params import InputError
    from .figures import FIGURES, draw
    which = args.which or None
    for w in which or ():
        if w not in FIGURES:
            raise InputError("FIG", "figure numbers among " + " ".join(FIGURES), w)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError("out", "a directory", args.out)
    ds = _read_cube(args.cube)
    for p in draw(ds, out, which):
        print(p)
    return EXIT_OK


def _float_flag(args, name, lo=None, hi=None, valid=None):
    from solver.params import InputError
    raw = getattr(args, name)
    if raw is None:
        return None
    try:
        v = float(raw)
    except ValueError:
        raise InputError(name, "a number", raw) from None
    bounded = lo is not None and math.isfinite(lo)
    rng = (f"in ({lo}, {hi})" if hi is not None else f"> {lo}") if bounded else ""
    if not math.isfinite(v):           # the physical flags' own ranges are Physical's to check
        raise InputError(name, valid or f"a finite number {rng}".strip(), raw)
    if (bounded and v <= lo) or (hi is not None and v >= hi):
        raise InputError(name, rng, raw)
    return v


def cmd_predict(args):
    from solver.params import InputError, Physical
    from .predict import OutOfRange, predict
    phys_flags = ("E", "nu", "KIc", "mu", "Pw", "l0", "a")
    Phi = _float_flag(args, "Phi", 0.0, 1.0)
    phi0 = _float_flag(args, "phi0", 0.0, 0.585)
    if phi0 is not None:
        if Phi is not None:
            raise InputError("phi0", "not given together with --Phi", args.phi0)
        Phi = phi0 / 0.585
    given = [f for f in phys_flags if getattr(args, f) is not None]
    kw = {}
    if given:
        missing = [f for f in phys_flags if getattr(args, f) is None]
        if missing:
            raise InputError(missing[0], "given (a physical query needs --" +
                             " --".join(phys_flags) + " and --Phi or --phi0)", None)
        from .cli import VALID                     # the run command's ranges, one place
        vals = {f: _float_flag(args, f, -math.inf, valid=f"a finite number {VALID[f]}")
                for f in phys_flags}
        if Phi is None:
            raise InputError("Phi", "given (or --phi0)", None)
        CL = _float_flag(args, "CL", -math.inf, valid=">= 0 [m/s^0.5] and finite")
        if CL is not None and args.C is not None:
            raise InputError("CL", "not given together with --C (--CL gives C)", args.CL)
        kw["physical"] = Physical(**vals, Phi=Phi, CL=0.0 if CL is None else CL)
    else:
        if args.CL is not None and args.C is not None:
            raise InputError("CL", "not given together with --C (--CL gives C)", args.CL)
        if args.CL is not None:
            raise InputError("CL", "given with the physical flags --" + " --".join(phys_flags)
                             + " (or give the leak-off number --C)", args.CL)
        kw.update(lam=_float_flag(args, "lam", 0.0), K=_float_flag(args, "K", 0.0),
                  A=_float_flag(args, "A", 0.0))
    C = _float_flag(args, "C", -math.inf, valid=">= 0 and finite (the leak-off number "
                    "C0/K0^2)")
    if C is not None and C < 0.0:
        raise InputError("C", ">= 0 (the leak-off number C0/K0^2)", args.C)
    kw["Phi"], kw["C"] = Phi, C
    cube = args.cube
    if cube == "outputs/cube.nc" and not Path(cube).exists():
        cube = str(PLANS.parent.parent / "outputs" / "cube.nc")   # the cube shipped with phasemap
    ds = _read_cube(cube)
    out = predict(ds, **kw)
    if args.json:
        print(json.dumps(out, allow_nan=False))
        return EXIT_OK
    lc = ("n/a (" + out["lambda_c_outcome"] + ")" if out["lambda_c"] is None else
          f"{out['lambda_c']:.4g} in [{out['lambda_c_lo']:.4g}, {out['lambda_c_hi']:.4g}]")
    print(f"lam = {out['lam']:.4g}, Phi = {out['Phi']:g}, C = {out['C']:.4g}: regime {out['regime']}, lambda_c {lc}; "
          f"plug expected: {out['plug']}")
    if out.get("note"):
        print("  " + out["note"])
    if out.get("ray"):
        r = out["ray"]
        if r["t_plug_Tstar"] is not None:
            held = (f" ({r['plug_mechanism']}, w = {r['w_plug_over_a']:.3g} a at the jam)"
                    if r.get("w_plug_over_a") is not None else "")
            print(f"  cube ray lam = {r['lam']:.4g}: plug at t = {r['t_plug_Tstar']:.4g} T*, "
                  f"l = {r['l_plug_over_Lk']:.4g} L_k{held}")
    res = out.get("cube_resolution")
    if res and "n" in res:
        tc = res.get("tip_cell")
        more = (f" (more where a ray's end needs its smallest <= {tc:g} l0)"
                if isinstance(tc, (int, float)) and math.isfinite(tc) else "")
        print(f"  the cube's resolution: n = {res['n']} + {res.get('n_tip', 0)} tip cells{more}, "
              f"{res['subcells']} particle sub-cell{'s' if res['subcells'] > 1 else ''} per cell")
    if out.get("check_command"):
        print("  one run of this fracture as the cube's rays run (its numerics, inlet and end): "
              + " ".join(out["check_command"]))
        if out.get("check_note"):
            print("  (" + out["check_note"] + ")")
    return EXIT_OK


REPRODUCE_PARTS = ("converged", "paper", "leakoff")


def cmd_reproduce(args):
    """Every part into its directory: converged (the plan, default sweeps/plans/default.toml;
    the paper's cube, C = 0) into DIR, paper (sweeps/plans/paper.toml, the paper scheme) into
    DIR/paper, leakoff (sweeps/plans/leakoff.toml, the cube with a leak-off axis) into
    DIR/leakoff."""
    import time
    from solver.params import InputError
    t0 = time.perf_counter()
    parts = args.only or list(REPRODUCE_PARTS)
    for part in parts:
        if part not in REPRODUCE_PARTS:
            raise InputError("only", "one of " + ", ".join(REPRODUCE_PARTS), part)
    if args.plan and "converged" not in parts:
        raise InputError("plan", "left out with --only paper/leakoff (their plans are "
                         "sweeps/plans/paper.toml, leakoff.toml)", args.plan)
    if args.leakoff_plan and "leakoff" not in parts:
        raise InputError("leakoff-plan", "given only when the leakoff part runs",
                         args.leakoff_plan)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError("out", "a directory", args.out)
    n = workers_of(args)
    jobs = dict(converged=(plan_of(args.plan, args.overrides), out),
                paper=(plan_of(str(PLANS / "paper.toml"), args.overrides), out / "paper"),
                leakoff=(_plan_as("leakoff-plan", str(args.leakoff_plan or
                                                       PLANS / "leakoff.toml"), args.overrides),
                         out / "leakoff"))
    failed = 0
    for part in parts:                  # every plan is checked before any run starts
        plan, where = jobs[part]
        failed += _reproduce_one(plan, where, n, args.scheduler, part)
    print(f"wall time {time.perf_counter() - t0:.1f} s on {n} workers")
    return EXIT_FAILED if failed else EXIT_OK


def _reproduce_one(plan, out, workers, scheduler, part):
    """One part of reproduce: the sweep (cube, plan, run store) and figures 9, 10, 13, 14."""
    import time
    from sweeps.jobs import sweep
    from .figures import draw
    t0 = time.perf_counter()
    cube_path = out / "cube.nc"
    ds, summary = sweep(plan, cube_path, workers=workers, scheduler=scheduler)
    figs = draw(ds, out)
    label = " - paper scheme (diagnostic)" if plan.scheme == "paper" else ""
    print(f"[{part}{label}]")
    print(f"cube:    {cube_path}  ({summary['runs']} rays, {summary['computed']} computed now, "
          f"{summary['failed']} failed)")
    print(f"plan:    {cube_path.with_suffix('.plan.json')}")
    print(f"runs:    {cube_path.with_suffix('.runs')}/")
    print("figures: " + " ".join(str(p) for p in figs))
    for r in summary["lambda_c"]:
        print(_lambda_line(r))
    print(f"{part}: {time.perf_counter() - t0:.1f} s")
    return summary["failed"]


def cmd_convergence(args):
    from solver.params import InputError
    from .convergence import run
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError("out", "a directory", args.out)
    run(quick=args.quick, out=out, only=args.only)
    return EXIT_OK
