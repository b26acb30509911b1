"""phasemap's command line: a thin layer over solver.simulate.simulate(params, Options).

    phasemap run   --E --nu --KIc --mu --Pw --l0 [--a --Phi] [--inlet pressure|rate --Q0]
                   [--CL m/s^0.5] [--Qmax m^2/s]
                   [--t-end s] [--l-end m] [--n N | --dx m] [--mesh bounded|fixed]
                   [--start closed|griffith] [--scheme converged|paper] [--case NAME] [--json]
                   [--series FILE.csv]
    phasemap cases [--json]          the named parameter sets of phasemap/cases.py

All values are SI (s, m, Pa, Pa s; Q0 in m^2/s, the total rate into both wings). The solver
works in the dimensionless units of solver/__init__; this module converts in and out.

Exit status: 0 the run reached its end (status "success") or is static (O-regime, "static");
1 the run failed numerically ("failed") or the CSV could not be written; 2 bad input (one line
on stderr naming the parameter and its valid range; nothing run, no file written);
3 the step budget ran out before the end ("max_steps").
"""
import argparse
import json
import math
import os
import sys

from solver.params import InputError
from sweeps.plan import load as _load_plan

from . import cases as _cases
from .cli_maps import PLANS, plan_of

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_MAX_STEPS = 0, 1, 2, 3

# particle sub-cells per cell and transport of the leak-off cube (its plan's own keys): a single
# leak-off run at fewer sub-cells or with another transport says so in its summary
_LEAKOFF_PLAN = _load_plan(PLANS / "leakoff.toml")
LEAKOFF_SUBCELLS = _LEAKOFF_PLAN.subcells
LEAKOFF_TRANSPORT = (_LEAKOFF_PLAN.transport, _LEAKOFF_PLAN.transport_stepping)  # resolved

# the valid range of every numeric `run` flag, as said in error messages (the solver enforces the
# ranges of the physical inputs itself; these strings are for messages about text that is not a
# finite number, or is missing)
VALID = {
    "E": "> 0 [Pa]",
    "nu": "in [0, 0.5)",
    "KIc": ">= 0 [Pa m^0.5]",
    "mu": "> 0 [Pa s]",
    "Pw": "> 0 [Pa]",
    "l0": "> 0 [m]",
    "a": "> 0 [m]",
    "Phi": "in [0, 1)",
    "Q0": "> 0 [m^2/s, total into both wings]",
    "CL": ">= 0 [m/s^0.5, Carter coefficient of each wall]",
    "Qmax": "> 0 [m^2/s, pump limit on the total inflow; pressure inlet only]",
    "t-end": "> 0 [s]",
    "l-end": "> l0 [m]",
    "n": "an integer in [4, 2000]",
    "n-tip": "an integer >= 0 (the smallest tip cell must stay >= 1e-9 of l, about 40 cells; "
             "with --transport-stepping explicit at most 27 at n = 24, 24 at n = 96, the "
             "sub-step budget solver.simulate.SUBSTEP_BUDGET)",
    "dx": "> 0 [m], with l0/dx an integer in [4, 2000]",
    "subcells": "an integer in [1, 256] (bounded mesh only)",
}
REQUIRED = ("E", "nu", "KIc", "mu", "Pw", "l0")
FLOATS = ("E", "nu", "KIc", "mu", "Pw", "l0", "a", "Phi", "Q0", "CL", "Qmax", "t_end", "l_end",
          "dx")
# solver parameter names (InputError.param) -> the CLI flag (without dashes)
FLAG_OF = {"t_end": "t-end", "l_end": "l-end", "n_tip": "n-tip", "K": "KIc", "K0": "KIc",
           "A": "a", "A0": "a", "Q": "Q0", "C": "CL", "C0": "CL"}
SERIES_HEADER = "t_s,l_m,w0_m,p0_Pa,q0_m2_s,lp_m"
STATUS_NAMES = {0: "success", 1: "static", 2: "max_steps", -1: "failed"}


class UsageError(Exception):
    """Bad input: exit status 2 with this one-line message on stderr."""


class _Parser(argparse.ArgumentParser):
    """argparse, but its errors are ONE line on stderr (they already name the argument)."""

    def error(self, message):
        text = " ".join(str(message).split())
        if text.startswith("unrecognized arguments") and "=" in text:
            text += (" (plan overrides key=value go right after the plan, before the options: "
                     "phasemap sweep PLAN key=value ... --out CUBE.nc)")
        self.exit(EXIT_USAGE, f"{self.prog}: error: {text}\n")


def flag_name(param):
    return FLAG_OF.get(param, param)


# ---------------------------------------------------------------------------------- parser
def build_parser():
    parser = _Parser(prog="phasemap", allow_abbrev=False,
                     description="Slurry-driven plane-strain hydraulic fracture: runs and maps.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    run = sub.add_parser("run", allow_abbrev=False, help="simulate one fracture (SI in, SI out)",
                         description="Simulate one fracture from its start to --t-end / --l-end. "
                         "SI units throughout. Explicit flags override --case values; giving "
                         "--t-end or --l-end replaces the case's end condition. Without either, "
                         "the run ends at l = 100 l0.")
    g = run.add_argument_group("material and injection (SI)")
    g.add_argument("--case", metavar="NAME",
                   help="fill the parameters from a paper table: " + ", ".join(_cases.names()))
    g.add_argument("--E", metavar="PA", help="Young's modulus [Pa], > 0")
    g.add_argument("--nu", metavar="NU", help="Poisson's ratio, in [0, 0.5)")
    g.add_argument("--KIc", metavar="PA_M05", help="fracture toughness [Pa m^0.5], >= 0")
    g.add_argument("--mu", metavar="PAS", help="fluid viscosity [Pa s], > 0")
    g.add_argument("--Pw", metavar="PA", help="wellbore net pressure [Pa], > 0 (with --inlet "
                   "rate: the pressure scale)")
    g.add_argument("--l0", metavar="M", help="initial half-length [m], > 0")
    g.add_argument("--a", metavar="M", help="particle radius [m], > 0 (omit: clean fluid)")
    g.add_argument("--Phi", metavar="PHI", help="injected particle concentration, in [0, 1)")
    g.add_argument("--inlet", choices=("pressure", "rate"),
                   help="inlet condition (default: rate if --Q0 is given, else pressure)")
    g.add_argument("--Q0", metavar="M2_S", help="injection rate [m^2/s], total into both wings "
                   "(--inlet rate)")
    g.add_argument("--CL", metavar="M_S05", help="Carter leak-off coefficient of each wall "
                   "[m/s^0.5], >= 0 (default 0: no leak-off)")
    g.add_argument("--Qmax", metavar="M2_S", help="pump limit on the total inflow into both "
                   "wings [m^2/s], > 0 (pressure inlet only; default: none)")
    g = run.add_argument_group("end of the run and numerics")
    g.add_argument("--t-end", dest="t_end", metavar="S", help="end time [s]")
    g.add_argument("--l-end", dest="l_end", metavar="M", help="end half-length [m], > l0")
    m = g.add_mutually_exclusive_group()
    m.add_argument("--n", metavar="N", help="cells on the bounded (moving) mesh, >= 4")
    m.add_argument("--dx", metavar="M", help="cell size [m] of the fixed mesh; l0/dx an integer")
    g.add_argument("--n-tip", dest="n_tip", metavar="K",
                   help="tip-graded cells added to the bounded mesh, >= 0 (at most about 40: "
                   "the smallest cell stays >= 1e-9 of l; with --transport-stepping explicit at "
                   "most 27 at n = 24, the sub-step budget). "
                   "Default: 0 for clean fluid (with n = 48); with particles the sweeps' "
                   "resolution (n = 24 and at least 8 tip cells, as many as make the smallest "
                   "<= 0.1 l0 at --l-end), "
                   "which resolves the blocked zone behind the tip")
    g.add_argument("--mesh", choices=("bounded", "fixed"),
                   help="bounded: N cells on x/l (default); fixed: the paper's cells of size dx")
    g.add_argument("--start", choices=("closed", "griffith"),
                   help="closed crack pressurised at t=0 (default) or uniformly pressurised")
    g.add_argument("--particle-inlet", dest="particle_inlet", choices=("blocked", "printed"),
                   help="blocked (default): particles enter at rate Phi q B(w(0)/a), held in the "
                   "wellbore while the mouth is narrower than 6a; printed: Phi q as eq. 2.12 "
                   "is printed")
    g.add_argument("--scheme", metavar="NAME",
                   help="converged (default: our converged model) or paper: the paper's scheme "
                   "of its section 4 as a labelled diagnostic (fixed elements of 0.1 l0 = 0.01 m "
                   "on its l0 = 0.1 m, closed start, its printed flux rule with each element's "
                   "own B, explicit CFL sub-steps, plug at phibar = 1); --dx, --start, "
                   "--particle-inlet still override")
    g.add_argument("--transport", choices=("godunov", "muscl"),
                   help="the particle flux of the converged scheme: godunov (default; first "
                   "order, monotone) or muscl (minmod slopes, second order on smooth data; "
                   "explicit CFL sub-steps unless --transport-stepping implicit: with "
                   "--subcells 32 the resolution at which plug times converge, README)")
    g.add_argument("--transport-stepping", dest="transport_stepping",
                   choices=("implicit", "explicit"),
                   help="implicit (default for godunov): one bounded backward-Euler particle "
                   "update per step; explicit (default for muscl): CFL sub-steps (their number, "
                   "set by the smallest tip cell, is budgeted: --n-tip is refused above it)")
    g.add_argument("--subcells", metavar="K",
                   help="particle sub-cells per cell of the bounded mesh (default 1): the "
                   "transport and the jammed cell on K equal parts of every cell, the fluid on "
                   "the cells (solver.subgrid); resolves the deposit's onset in the blocking "
                   "ramp (README, 'Particle sub-cells')")
    g.add_argument("--coupling", choices=("split", "midpoint"),
                   help="with --subcells K > 1: the particle flux coefficient at the step's "
                   "start (split, default; first order in the step) or at its midpoint from a "
                   "predictor transport (midpoint: twice the transport work, plug times' step "
                   "error 0.03-0.6 %% on 7 of 9 plan rays where split has 0.5-5 %%, README "
                   "'Time steps of the transport')")
    g.add_argument("--plan", metavar="PLAN",
                   help="run at the numerics of a sweep plan, as its cube's rays run: a name "
                   "in sweeps/plans (" + ", ".join(plan_names()) + ") or a PLAN.toml; "
                   "its mesh (n and the tip-cell rule at --l-end, or the paper's elements), "
                   "particle sub-cells, transport and stepping, coupling, jammed-cell and "
                   "plug-kind thresholds, start and particle inlet (e.g. --plan leakoff: the "
                   "leak-off cube's). The flags above and below override it; a --case's "
                   "mesh and start give way to it")
    g.add_argument("--stop-at-plug", dest="stop_at_plug", action="store_true",
                   help="end the run at the plug (only the plug kind is needed)")
    g.add_argument("--stop-at-arrest", dest="stop_at_arrest", action="store_true",
                   help="end the run at the first arrest after a plug or caused by leak-off")
    g = run.add_argument_group("output")
    g.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    g.add_argument("--series", metavar="FILE.csv",
                   help="write the SI series (" + SERIES_HEADER + ") atomically to FILE.csv")
    run.set_defaults(func=cmd_run)

    b = sub.add_parser("bench", allow_abbrev=False, help="time the table 4 fracture, bounded vs "
                       "the paper's fixed elements, at measured error in l(t)")
    one = b.add_mutually_exclusive_group()       # each flag picks one bench: at most one of them
    one.add_argument("--quick", action="store_true", help="a smoke run, printed only: the "
                     "bounded table 4 rows and a shorter table 5 ladder, no fixed elements and "
                     "no plugged rays (the full bench, without flags, writes outputs/bench.md)")
    one.add_argument("--paper", action="store_true", help="also run the fixed elements to 100 l0 "
                     "(dx = 0.02 and 0.01 m; each takes more than 25 minutes)")
    one.add_argument("--substeps", action="store_true", help="only the explicit transport "
                     "sub-step ladder behind the --n-tip budget (table 5's ray, about 2.5 min)")
    one.add_argument("--plan-rays", action="store_true", help="only every ray of the leak-off "
                     "plan at its own resolution, one core: the plugging runs' walls (about 2.5 "
                     "min; written to outputs/bench_plan_rays.md)")
    b.add_argument("--subcells", type=int, default=None, metavar="K", help="with --plan-rays: "
                   "every ray at K particle sub-cells per fluid cell (full only near the "
                   "particles) instead of the plan's; written to "
                   "outputs/bench_plan_rays_subcellsK.md")
    b.set_defaults(func=cmd_bench)

    cs = sub.add_parser("cases", allow_abbrev=False, help="list the named --case parameter sets")
    cs.add_argument("--json", action="store_true", help="print the case table as JSON")
    cs.set_defaults(func=cmd_cases)
    from . import cli_maps, stress
    cli_maps.add_parsers(sub)
    stress.add_parser(sub)
    return parser


def _value_flags(parser):
    """Option strings (of the parser and its subparsers) that take one value."""
    out = set()
    stack = [parser]
    while stack:
        p = stack.pop()
        for act in p._actions:
            if isinstance(act, argparse._SubParsersAction):
                stack.extend(act.choices.values())
            elif act.nargs is None and act.option_strings:
                out.update(act.option_strings)
    return out


def _is_number(text):
    try:
        float(text)
        return True
    except ValueError:
        return False


def _join_negative_values(argv, flags):
    """`--E -1e9` -> `--E=-1e9`: argparse would take '-1e9' for an option and say only
    'expected one argument'; joined, the value reaches the range check, which names it."""
    out, i = [], 0
    while i < len(argv):
        tok = argv[i]
        if (tok in flags and i + 1 < len(argv) and argv[i + 1].startswith("-")
                and _is_number(argv[i + 1])):
            out.append(f"{tok}={argv[i + 1]}")
            i += 2
        else:
            out.append(tok)
            i += 1
    return out


# ---------------------------------------------------------------------------------- inputs
def plan_names():
    """The plans shipped in sweeps/plans, by name."""
    return sorted(p.stem for p in PLANS.glob("*.toml"))


def load_run_plan(text):
    """--plan: a shipped plan's name or a TOML file -> the Plan. UsageError naming plan."""
    is_file = text.endswith(".toml") or os.sep in text
    if not is_file and text not in plan_names():
        raise UsageError(f"invalid plan={text!r}: plan must be one of " + ", ".join(plan_names())
                         + " or a PLAN.toml file")
    try:
        return plan_of(text if is_file else PLANS / f"{text}.toml", ())
    except InputError as e:
        raise UsageError(" ".join(str(e).split())) from None


def _parse_float(flag, raw):
    try:
        v = float(raw)
    except (TypeError, ValueError):
        raise UsageError(f"invalid {flag}={raw!r}: {flag} must be a finite number "
                         f"{VALID[flag]}") from None
    if not math.isfinite(v):
        raise UsageError(f"invalid {flag}={raw!r}: {flag} must be a finite number {VALID[flag]}")
    return v


def _parse_int(flag, raw):
    try:
        f = float(raw)
        v = int(raw) if f.is_integer() else None
    except (TypeError, ValueError, OverflowError):
        v = None
    if v is None:
        raise UsageError(f"invalid {flag}={raw!r}: {flag} must be {VALID[flag]}")
    return v


def resolve_inputs(args):
    """Merge --case and explicit flags; return (values dict, case name). Raises UsageError."""
    case = args.case
    values = {}
    if case is not None:
        if case not in _cases.CASES:
            raise UsageError(f"unknown case={case!r}: case must be one of "
                             + ", ".join(_cases.names()))
        values = _cases.get(case)
    explicit = {k: getattr(args, k) for k in ("E", "nu", "KIc", "mu", "Pw", "l0", "a", "Phi",
                                              "Q0", "CL", "Qmax", "t_end", "l_end", "n",
                                              "n_tip", "dx", "inlet", "mesh", "start", "scheme",
                                              "subcells")
                if getattr(args, k) is not None}
    if "t_end" in explicit or "l_end" in explicit:       # a given end replaces the case's
        values.pop("t_end", None)
        values.pop("l_end", None)
    if "n" in explicit or "dx" in explicit or "mesh" in explicit:
        for k in ("n", "n_tip", "dx", "mesh"):
            values.pop(k, None)
    if getattr(args, "plan", None) is not None:
        # the plan's numerics replace the case's (make_options), explicit flags replace both
        values["plan"] = load_run_plan(args.plan)
        values["plan_name"] = args.plan
        for k in ("n", "n_tip", "dx", "mesh", "start"):
            if k not in explicit:
                values.pop(k, None)
    # numbers: text from the command line, numbers from a case; both are checked here
    for k, raw in explicit.items():
        if k in FLOATS:
            values[k] = _parse_float(flag_name(k), raw)
        elif k in ("n", "n_tip", "subcells"):
            values[k] = _parse_int(flag_name(k), raw)
        else:
            values[k] = raw
    for k in FLOATS:
        if k in values and k not in explicit:
            values[k] = _parse_float(flag_name(k), values[k])
    # the switches (argparse already checked them); before this, --particle-inlet and
    # --stop-at-plug were parsed but never reached the Options
    if getattr(args, "particle_inlet", None) is not None:
        values["particle_inlet"] = args.particle_inlet
    if getattr(args, "transport_stepping", None) is not None:
        values["transport_stepping"] = args.transport_stepping
    if getattr(args, "transport", None) is not None:
        values["transport"] = args.transport
    if getattr(args, "coupling", None) is not None:
        values["coupling"] = args.coupling
    for k in ("stop_at_plug", "stop_at_arrest"):
        if getattr(args, k, False):
            values[k] = True
    for k in REQUIRED:
        if k not in values:
            raise UsageError(f"missing {k}: give --{k} ({VALID[k]}) or a --case")
    # inlet and rate
    inlet = values.get("inlet")
    if "Q0" in explicit and inlet is None:
        inlet = "rate"
    inlet = inlet or "pressure"
    values["inlet"] = inlet
    if inlet == "rate":
        if values.get("Q0") is None:
            raise UsageError(f"missing Q0: --inlet rate needs --Q0 {VALID['Q0']}")
        if "Qmax" in explicit:
            raise UsageError("invalid Qmax: Qmax is a pump limit of the pressure inlet "
                             f"(Qmax {VALID['Qmax']}); with --inlet rate the rate is Q0")
    else:
        if "Q0" in explicit:
            raise UsageError("invalid Q0: Q0 is used only with --inlet rate "
                             f"(then Q0 {VALID['Q0']}); the inlet here is pressure")
        values.pop("Q0", None)
    return values, case


def make_physical(values):
    from solver.params import InputError, Physical
    try:
        phys = Physical(E=values["E"], nu=values["nu"], KIc=values["KIc"], mu=values["mu"],
                        Pw=values["Pw"], l0=values["l0"], a=values.get("a"),
                        Phi=values.get("Phi", 0.0), inlet=values["inlet"], Q0=values.get("Q0"),
                        CL=values.get("CL", 0.0), Qmax=values.get("Qmax", math.inf))
    except InputError as e:
        raise UsageError(_input_error_text(e)) from None
    if phys.Phi > 0.0 and phys.a is None:       # else the report shows a Phi that never ran
        raise UsageError(f"invalid Phi={phys.Phi!r}: Phi > 0 needs --a (the particle radius, "
                         f"{VALID['a']}); without it the fluid is clean (Phi 0)")
    return phys


def _input_error_text(e):
    flag = flag_name(getattr(e, "param", "?"))
    text = " ".join(str(e).split())
    param = getattr(e, "param", flag)
    if flag != param:
        head = f"invalid {param}="
        if flag.replace("-", "_") == param and text.startswith(head):
            # the same quantity spelled the solver's way (t_end, l_end, n_tip): the flag's name
            text = f"invalid {flag}=" + text[len(head):].replace(f": {param} must be ",
                                                                 f": {flag} must be ", 1)
        else:                           # a solver quantity (K0, A0, C0, ...) behind the flag
            text = f"invalid {flag}: {text}"
    return text


def _tip_cells(values, kw, phys, plan=None):
    """The bounded mesh's resolution beyond --n: with particles (or a --plan), the sweeps'
    (sweeps.plan.Plan, or the --plan's: n uniform cells and at least n_tip tip cells, the
    smallest no larger than tip_cell l0 at the run's end), so that a single run and the cube
    agree; --n and --n-tip override it."""
    n_tip = values.get("n_tip")
    if n_tip is not None and n_tip < 0:      # the upper bound depends on n: Options checks it
        raise UsageError(f"invalid n-tip={n_tip!r}: n-tip must be {VALID['n-tip']}")
    if plan is None and (phys.a is None or not phys.Phi > 0.0):
        return {} if n_tip is None else dict(n_tip=n_tip)
    from sweeps.plan import Plan
    from sweeps.rays import tip_cells
    plan = plan or Plan()
    n = kw.get("n", plan.n)
    if n_tip is None:
        l_end = kw["l_end"]
        n_tip = plan.n_tip if math.isinf(l_end) else tip_cells(n, plan.n_tip, l_end, plan.tip_cell,
                                                                     plan.tip_ratio)
    return dict(n=n, n_tip=n_tip)


def make_options(values, phys):
    """SI ends and mesh -> dimensionless Options (lengths in l0, times in T*)."""
    from solver.params import InputError
    from solver.simulate import Options
    l0, T = phys.l0, phys.T_star
    t_end, l_end = values.get("t_end"), values.get("l_end")
    if t_end is None and l_end is None:
        l_end = 100.0 * l0
    if t_end is not None and not t_end > 0:
        raise UsageError(f"invalid t-end={t_end!r}: t-end must be {VALID['t-end']}")
    if l_end is not None and not l_end > l0:
        raise UsageError(f"invalid l-end={l_end!r}: l-end must be > l0 = {l0:g} m")
    kw = dict(t_end=math.inf if t_end is None else t_end / T,
              l_end=math.inf if l_end is None else l_end / l0)
    from solver.simulate import SCHEMES, scheme_options
    plan = values.get("plan")
    if plan is not None:
        # the plan's numerics (sweeps.rays.plan_numerics, what its rays run with); the flags
        # below replace them one by one
        from sweeps.rays import plan_numerics
        plan_kw = plan_numerics(plan, kw["l_end"])
        kw.update(plan_kw)
    scheme = values.get("scheme") or kw.get("scheme", "converged")
    kw.pop("scheme", None)
    if scheme not in SCHEMES:
        raise UsageError(f"invalid scheme={scheme!r}: scheme must be one of " + ", ".join(SCHEMES))
    mesh = values.get("mesh")
    n, dx = values.get("n"), values.get("dx")
    if mesh is None and plan is not None and n is None and dx is None:
        mesh = kw["mesh"]                       # the plan's, as plan_numerics gave it
    elif mesh is None:
        mesh = "fixed" if dx is not None or (scheme == "paper" and n is None) else "bounded"
    if mesh == "bounded":
        if dx is not None:
            raise UsageError("invalid dx: dx sets the fixed mesh; with --mesh bounded give --n "
                             f"({VALID['n']})")
        if n is not None:                       # its range: Options checks it
            kw["n"] = n
        kw.update(_tip_cells(values, kw, phys, plan))
    else:
        if values.get("n_tip") is not None:
            raise UsageError(f"invalid n-tip: n-tip grades the bounded mesh; with --mesh fixed "
                             f"give --dx ({VALID['dx']})")
        if n is not None:
            raise UsageError(f"invalid n: n sets the bounded mesh; with --mesh fixed give --dx "
                             f"({VALID['dx']})")
        if dx is not None:
            if not dx > 0:
                raise UsageError(f"invalid dx={dx!r}: dx must be {VALID['dx']}")
            k = l0 / dx
            if abs(round(k) - k) > 1e-9 * max(1.0, k) or not 4 <= round(k) <= 2000:
                raise UsageError(f"invalid dx={dx!r}: dx must be {VALID['dx']} "
                                 f"(l0/dx = {k:.6g})")
            kw["dx"] = 1.0 / round(k)
    kw["mesh"] = mesh
    if values.get("start") is not None:
        kw["start"] = values["start"]
    if values.get("particle_inlet") is not None:
        kw["inlet_blocking"] = values["particle_inlet"] == "blocked"
    if values.get("transport_stepping") is not None:
        kw["transport_stepping"] = values["transport_stepping"]
    if values.get("transport") is not None:
        if scheme == "paper":
            raise UsageError(f"invalid transport={values['transport']!r}: --scheme paper runs "
                             "the paper's own element flux (leave out --transport)")
        kw["transport"] = values["transport"]
    if values.get("stop_at_plug"):
        kw["stop_at_plug"] = True
    if values.get("stop_at_arrest"):
        kw["stop_at_arrest"] = True
    if values.get("subcells") is not None:      # its range and mesh: Options checks them
        kw["subcells"] = values["subcells"]
    if values.get("coupling") is not None:      # needs subcells > 1: Options checks it
        kw["coupling"] = values["coupling"]
    try:
        opt = scheme_options(scheme, **kw)
    except InputError as e:
        text = _input_error_text(e)
        if plan is not None and e.param in plan_kw and kw.get(e.param) == plan_kw[e.param]:
            text += f" ({e.param} = {plan_kw[e.param]!r} is --plan {values['plan_name']}'s; " \
                    "a flag overrides it)"
        elif plan is not None:          # e.g. --scheme paper against the plan's transport
            text += f" (the values no flag gave are --plan {values['plan_name']}'s numerics)"
        raise UsageError(text) from None
    if kw.get("transport_stepping") == "implicit" and opt.transport_stepping != "implicit":
        raise UsageError(f"invalid transport-stepping='implicit': the {opt.transport} flux has "
                         "no implicit update (transport-stepping implicit needs --transport "
                         "godunov or muscl, scheme converged); it steps explicitly")
    return opt


def _check_series_path(path):
    if path is None:
        return None
    full = os.path.abspath(path)
    d = os.path.dirname(full)
    if os.path.isdir(full):
        raise UsageError(f"invalid series={path!r}: series must be a file path, not a directory")
    if not os.path.isdir(d):
        raise UsageError(f"invalid series={path!r}: series must be in an existing directory")
    if not os.access(d, os.W_OK):
        raise UsageError(f"invalid series={path!r}: series must be in a writable directory")
    return full


# ---------------------------------------------------------------------------------- output
def _finite_or_none(x):
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def si_series(res, phys):
    """The Result's series in SI: t [s], l [m], w0 [m], p0 [Pa], q0 [m^2/s, both wings],
    lp [m] (the particle front)."""
    import numpy as np
    return {"t": np.asarray(res.t, float) * phys.T_star,
            "l": np.asarray(res.l, float) * phys.l0,
            "w0": np.asarray(res.w0, float) * phys.W_scale,
            "p0": np.asarray(res.p0, float) * phys.Pw,
            "q0": np.asarray(res.q0, float) * phys.Q_scale,   # Result.q0 is already both wings
            "lp": (np.asarray(res.lp, float) if res.lp is not None else np.zeros(len(res.t))) * phys.l0}


def _si_events(events, phys):
    out = []
    for ev in events or []:
        e = dict(ev)
        if "t" in e:
            e["t"] = _finite_or_none(e["t"] * phys.T_star)
        for k in ("l", "x"):
            if k in e:
                e[k] = _finite_or_none(e[k] * phys.l0)
        out.append({k: (_finite_or_none(v) if isinstance(v, float) else v)
                    for k, v in e.items()})
    return out


def _plug_report(res, phys):
    """plug, t_plug, l_plug, x_plug, t_entry, l_entry, t_arrest and l_arrest (the final arrest,
    Result.final_arrest, as the cube's: an arrest the front propagated on from, e.g. a
    start-up transient, is not it; t_first_arrest, l_first_arrest the first one) (SI; null when
    absent); what
    holds the jammed cell's particles, plug_mechanism (solver.simulate.jam_mechanism), and its
    opening over the particle size, w_plug_over_a; how the jam was approached: t_near_jam
    (first time the largest phibar came within 0.01 of plug_phib) and near_jam_releases (falls
    back below that before the plug; Result.near_jam)."""
    out = dict(plug="none", t_plug=None, l_plug=None, x_plug=None, plug_mechanism=None,
               w_plug_over_a=None, t_entry=None, l_entry=None, t_arrest=None, l_arrest=None,
               t_first_arrest=None, l_first_arrest=None, particle_mass_error=None, phib_max=None, t_near_jam=None, near_jam_releases=0)
    if res is None or res.status == 1:
        return out
    out["plug"] = res.plug
    events = ((res.event("plug"), ("t_plug", "l_plug", "x_plug")),
              (res.event("entry"), ("t_entry", "l_entry")),
              (res.final_arrest, ("t_arrest", "l_arrest")),
              (res.event("arrest"), ("t_first_arrest", "l_first_arrest")))
    for e, keys in events:
        if e is None:
            continue
        vals = dict(t=e["t"] * phys.T_star, l=e["l"] * phys.l0, x=e.get("x", 0.0) * phys.l0)
        for k in keys:
            out[k] = _finite_or_none(vals[k[0]])
    plug = res.event("plug")
    if plug is not None and "mechanism" in plug:
        out["plug_mechanism"] = plug["mechanism"]
        out["w_plug_over_a"] = _finite_or_none(plug["w_over_a"])
    out["particle_mass_error"] = _finite_or_none(res.particle_mass_error)
    out["phib_max"] = _finite_or_none(res.phib_max)
    t_near, releases = res.near_jam()
    out["t_near_jam"] = None if t_near is None else _finite_or_none(t_near * phys.T_star)
    out["near_jam_releases"] = releases
    return out


def _leakoff_report(res, phys):
    """outcome, arrest_cause, efficiency, leaked, floor_source and leak_withheld (SI, m^2 both
    wings), pump switches."""
    if res is None or res.status == 1:
        return dict(outcome="none", arrest_cause=None, efficiency=None, leaked=None,
                    floor_source=None, leak_withheld=None, pump_switches=0)
    a = res.final_arrest
    return dict(outcome=res.outcome, arrest_cause=a.get("cause") if a else None,
                efficiency=_finite_or_none(res.efficiency),
                leaked=_finite_or_none(res.leaked * phys.W_scale * phys.l0),
                floor_source=_finite_or_none(res.floor_source * phys.W_scale * phys.l0),
                leak_withheld=_finite_or_none(res.leak_withheld * phys.W_scale * phys.l0),
                pump_switches=sum(e["kind"] == "pump_limit" for e in res.events))


def build_report(phys, opt, res, values, case, error=None):
    """The JSON-able record of one run (SI). `res` None when the solver raised `error`."""
    import numpy as np
    g = phys.groups()
    notes = []
    if res is None:
        status, message = "failed", f"the solver raised {type(error).__name__}: {error}"
        series = {k: [] for k in ("t", "l", "w0", "p0", "q0", "lp")}
        n_steps = n_newton = fallbacks = 0
        wall = mass_error = None
        events, regime = [], None
    else:
        status = STATUS_NAMES.get(int(res.status), str(res.status))
        message = str(res.message)
        si = si_series(res, phys)
        bad = {k: int(v.size - np.isfinite(v).sum()) for k, v in si.items()}
        series = {k: [_finite_or_none(x) for x in v.tolist()] for k, v in si.items()}
        if any(bad.values()):
            notes.append("non-finite values replaced by null in series: "
                         + ", ".join(f"{k} x{c}" for k, c in bad.items() if c))
            if status in ("success", "static"):
                status = "failed"
                notes.append("status set to failed")
        n_steps, n_newton, wall = int(res.n_steps), int(res.n_newton), float(res.wall_s)
        fallbacks = int(res.fallbacks)
        mass_error = _finite_or_none(res.mass_error)
        if mass_error is None and res.status not in (1,):
            notes.append("mass_error not finite (null)")
        events = _si_events(res.events, phys)
        regime = res.regime
    if notes:
        message = message + " [" + "; ".join(notes) + "]"
    t_last = series["t"][-1] if series["t"] else None
    l_last = series["l"][-1] if series["l"] else None
    return {
        "status": status,
        "message": message,
        "scheme": opt.scheme,
        "case": case,
        "regime": regime,
        "K0": _finite_or_none(g["K0"]),
        "A0": _finite_or_none(g["A0"]),
        "lam": _finite_or_none(g["lam"]),
        "Phi": _finite_or_none(g["Phi"]),
        "CL": _finite_or_none(phys.CL),
        "C": _finite_or_none(g["Cn"]) if g["C0"] > 0 else 0.0,
        "C0": _finite_or_none(g["C0"]),
        "Qmax": _finite_or_none(phys.Qmax),
        "Qn": _finite_or_none(g["Qn"]),
        "T_star": _finite_or_none(g["T_star"]),
        "L_k": _finite_or_none(g["L_k"]),
        "L_a": _finite_or_none(g["L_a"]),
        "Ep": _finite_or_none(g["Ep"]),
        "mup": _finite_or_none(g["mup"]),
        "Kp": _finite_or_none(g["Kp"]),
        "t_end": t_last,
        "l_end": l_last,
        "t_end_requested": _finite_or_none(opt.t_end * phys.T_star),
        "l_end_requested": _finite_or_none(opt.l_end * phys.l0),
        "n_steps": n_steps,
        "n_newton": n_newton,
        "fallbacks": fallbacks,
        "wall_s": wall,
        "mass_error": mass_error,
        "events": events,
        **_plug_report(res, phys),
        **_leakoff_report(res, phys),
        "inputs": {k: (_finite_or_none(v) if isinstance(v, (int, float)) and
                       not isinstance(v, bool) else v)
                   for k, v in dict(E=phys.E, nu=phys.nu, KIc=phys.KIc, mu=phys.mu, Pw=phys.Pw,
                                    l0=phys.l0, a=phys.a, Phi=phys.Phi, inlet=phys.inlet,
                                    Q0=phys.Q0, CL=phys.CL, Qmax=phys.Qmax).items()},
        "options": {"mesh": opt.mesh, "n": int(opt.n) if opt.mesh == "bounded" else None,
                    "n_tip": int(opt.n_tip) if opt.mesh == "bounded" else None,
                    "dx": opt.dx * phys.l0 if opt.mesh == "fixed" else None,
                    "start": opt.start, "scheme": opt.scheme, "transport": opt.transport,
                    "transport_stepping": opt.transport_stepping,
                    "blocking_at": opt.blocking_at, "inlet_blocking": opt.inlet_blocking,
                    "plug_phib": opt.plug_phib, "subcells": int(opt.subcells),
                    "coupling": opt.coupling,
                    # the step limiter's bound on a fall of phibar: 0 = dphib_max's, null = none
                    "dphib_fall_max": _finite_or_none(opt.dphib_fall_max),
                    "dw_thin": opt.dw_thin,
                    "plan": values.get("plan_name")},
        "series": series,
    }


def write_series_csv(path, series):
    """Write the SI series with a header line, atomically (sweeps.atomic); a value the run did
    not produce (None in the report: a failed step's non-finite state) is an empty field,
    never the text nan."""
    from sweeps.atomic import atomic_text
    with atomic_text(path, newline="") as f:
        f.write(SERIES_HEADER + "\n")
        cols = [series[k] for k in ("t", "l", "w0", "p0", "q0", "lp")]
        for row in zip(*cols):
            f.write(",".join("" if v is None else repr(float(v)) for v in row) + "\n")


def _fmt(v, unit="", none="n/a"):
    if v is None:
        return none
    return f"{v:.4g}{(' ' + unit) if unit else ''}"


def human_summary(rep):
    lines = []
    head = "phasemap run" + (f" (case {rep['case']})" if rep["case"] else "")
    if rep.get("scheme") == "paper":
        head += " - paper scheme (diagnostic)"
    inp = rep["inputs"]
    lines.append(f"{head}: inlet {inp['inlet']}"
                 + (f", Q0 = {inp['Q0']:.4g} m^2/s" if inp["inlet"] == "rate" else "")
                 + f", l0 = {inp['l0']:.4g} m, Pw = {inp['Pw']:.4g} Pa")
    lines.append(f"groups: K0 = {_fmt(rep['K0'])}, A0 = {_fmt(rep['A0'], none='inf')}, "
                 f"lam = {_fmt(rep['lam'])}, Phi = {_fmt(rep['Phi'])}; "
                 f"T* = {_fmt(rep['T_star'], 's')}, L_k = {_fmt(rep['L_k'], 'm')}, "
                 f"L_a = {_fmt(rep['L_a'], 'm', none='inf')}")
    lines.append(f"status: {rep['status']} ({rep['message']}); regime {rep['regime']}")
    if rep["CL"]:
        pump = (f", pump limit {_fmt(rep['Qmax'], 'm^2/s')} (switched {rep['pump_switches']}x)"
                if rep["Qmax"] is not None else "")
        lines.append(f"leak-off: CL = {_fmt(rep['CL'], 'm/s^0.5')}, C = {_fmt(rep['C'])}; "
                     f"efficiency {_fmt(rep['efficiency'])}; outcome {rep['outcome']}"
                     + (f" (arrest: {rep['arrest_cause']})" if rep["arrest_cause"] else "")
                     + pump)
    if rep["events"]:
        ev = ", ".join(f"{e.get('kind')} at t = {_fmt(e.get('t'), 's')}, "
                       f"l = {_fmt(e.get('l'), 'm')}" for e in rep["events"][:5])
        more = f" (+{len(rep['events']) - 5} more)" if len(rep["events"]) > 5 else ""
        lines.append(f"events: {ev}{more}")
    s = rep["series"]
    if s["t"]:
        lines.append(f"final: t = {_fmt(rep['t_end'], 's')}, l = {_fmt(rep['l_end'], 'm')}, "
                     f"w0 = {_fmt(s['w0'][-1], 'm')}, p0 = {_fmt(s['p0'][-1], 'Pa')}, "
                     f"q0 = {_fmt(s['q0'][-1], 'm^2/s')}")
    if rep["Phi"] and rep["A0"] is not None:
        plug = ("none" if rep["plug"] == "none" and rep["status"] != "failed" else
                "none before the failure" if rep["plug"] == "none" else
                f"{rep['plug']} at t = {_fmt(rep['t_plug'], 's')}, l = {_fmt(rep['l_plug'], 'm')}, "
                f"x = {_fmt(rep['x_plug'], 'm')}"
                + (f" ({rep['plug_mechanism']}, w = {_fmt(rep['w_plug_over_a'])} a)"
                   if rep["plug_mechanism"] else ""))
        lines.append(f"particles: plug {plug}; peak phibar {_fmt(rep['phib_max'])}; "
                     f"particle mass error {_fmt(rep['particle_mass_error'])}")
        opts = rep["options"]
        transport = (opts["transport"], opts["transport_stepping"])
        if rep["CL"] and opts["mesh"] == "bounded" and (opts["subcells"] < LEAKOFF_SUBCELLS
                                                        or transport != LEAKOFF_TRANSPORT):
            # the leak-off map's plug kinds are stable from 32 sub-cells on, not at 1, and its
            # plug times converge with the MUSCL transport (README)
            lines.append(f"note: {opts['subcells']} particle sub-cell(s) per cell, transport "
                         f"{transport[0]} ({transport[1]}); the leak-off cube runs at "
                         f"{LEAKOFF_SUBCELLS} sub-cells with the {LEAKOFF_TRANSPORT[0]} "
                         f"transport ({LEAKOFF_TRANSPORT[1]}), where plug kinds are stable "
                         "under refinement (README, \"Particle sub-cells\"): --plan leakoff "
                         "runs at the cube's numerics")
    held = (f", {rep['fallbacks']} held by a failed one-element advance"
            if rep.get("fallbacks") else "")
    lines.append(f"steps: {rep['n_steps']} ({rep['n_newton']} Newton iterations{held}), "
                 f"mass error {_fmt(rep['mass_error'])}, wall {_fmt(rep['wall_s'], 's')}")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------- commands
PARTICLE_FLAGS = ("subcells", "transport", "transport_stepping", "coupling", "particle_inlet",
                  "stop_at_plug")


def unused_particle_flags(values, phys):
    """The particle-only flags given to a run without particles (Phi 0 or no --a): they change
    nothing, which the user is told (a note on stderr) rather than left to find out."""
    if phys.a is not None and phys.Phi > 0.0:
        return []
    return ["--" + flag_name(k).replace("_", "-") for k in PARTICLE_FLAGS
            if values.get(k) not in (None, False)]


def cmd_run(args):
    values, case = resolve_inputs(args)
    phys = make_physical(values)
    opt = make_options(values, phys)
    unused = unused_particle_flags(values, phys)
    if unused:
        verb = "acts" if len(unused) == 1 else "act"
        print(f"phasemap run: note: {', '.join(unused)} {verb} on particles; this run has none "
              "(Phi 0 or no --a), so nothing changes", file=sys.stderr)
    series_path = _check_series_path(args.series)
    from solver.params import InputError
    from solver.simulate import simulate
    try:
        res, err = simulate(phys, opt), None
    except InputError as e:
        raise UsageError(_input_error_text(e)) from None
    except (ArithmeticError, ValueError, RuntimeError, FloatingPointError, IndexError) as e:
        res, err = None, e
    rep = build_report(phys, opt, res, values, case, err)
    code = {"success": EXIT_OK, "static": EXIT_OK, "max_steps": EXIT_MAX_STEPS}.get(
        rep["status"], EXIT_FAILED)
    if series_path is not None:
        try:
            write_series_csv(series_path, rep["series"])
        except OSError as e:
            print(f"phasemap run: error: could not write series={args.series!r}: {e}",
                  file=sys.stderr)
            code = EXIT_FAILED
    if args.json:
        sys.stdout.write(json.dumps(rep, allow_nan=False) + "\n")
    else:
        print(human_summary(rep))
    return code


def cmd_bench(args):
    from . import bench
    if args.substeps:
        bench.substep_ladder()
        return EXIT_OK
    if args.subcells is not None and not (args.plan_rays and 2 <= args.subcells <= 256):
        raise UsageError(f"--subcells must be an integer in [2, 256], with --plan-rays only "
                         f"(got {args.subcells})")
    if args.plan_rays:
        k = args.subcells
        bench.write_lines(lambda out: bench.plan_ray_walls(out=out, subcells=k),
                          "outputs/bench_plan_rays.md" if k is None else
                          f"outputs/bench_plan_rays_subcells{k}.md")
        return EXIT_OK
    if args.quick:                      # printed only: outputs/bench.md keeps the full bench
        bench.run_bench(quick=True, out=print)
    else:
        bench.run_bench(paper=args.paper)
    return EXIT_OK


def cmd_cases(args):
    if args.json:
        print(json.dumps(_cases.CASES, allow_nan=False))
        return EXIT_OK
    for name in _cases.names():
        c = _cases.CASES[name]
        p = ", ".join(f"{k}={v}" for k, v in c["params"].items())
        print(f"{name}  [{c['table']}]  {c['description']}\n    {p}")
    return EXIT_OK


def main(argv=None):
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(_join_negative_values(argv, _value_flags(parser)))
    try:
        return args.func(args)
    except UsageError as e:
        print(f"phasemap {args.command}: error: {' '.join(str(e).split())}", file=sys.stderr)
        return EXIT_USAGE
    except InputError as e:
        print(f"phasemap {args.command}: error: {' '.join(str(e).split())}", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
