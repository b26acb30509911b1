"""One ray of a sweep: the run a worker does, reduced to what the cube and the bisection need.

`run_ray(spec)` is a pure function of its spec (a plain dict, see `ray_spec`), so that a run
store can key it by content and any worker can do it. It never raises for physics: a solver
failure comes back as status "failed" with the solver's message.
"""
import dataclasses
import math
import time

import numpy as np

from solver.flow import DW_THIN
from solver.params import Dimensionless, InputError
from solver.simulate import (FAILED, JAM_MECHANISMS, n_tip_max, scheme_options, simulate,
                             tip_graded_faces)

# state along a ray (cube variable `state`): integer codes with a not_run code 0, each name one
# CF flag_meanings word; new codes only ever go at the end, so old cubes decode
STATE_CODES = {"not_run": 0, "O": 1, "H": 2, "transport": 3, "entry_plugged": 4, "tip_plugged": 5,
               "mid_plugged": 6, "leakoff_arrested": 7}
# what a ray ends in (cube variable `plug`): a plug kind, or a leak-off arrest (not a plug)
PLUG_CODES = {"not_run": 0, "none": 1, "entry": 2, "tip": 3, "failed": 4, "mid": 5,
              "leakoff_arrest": 6}
# what holds the jammed cell's particles (solver.simulate.jam_mechanism); not_recorded: a plug
# of a record written before the mechanism was
JAM_CODES = {"not_run": 0, "no_jam": 1, **{m: k + 2 for k, m in enumerate(JAM_MECHANISMS)},
             "not_recorded": 2 + len(JAM_MECHANISMS)}
STATUS_NAMES = {0: "success", 1: "static", 2: "max_steps", -1: "failed"}


def tip_cells(n, n_tip, l_end, tip_cell, ratio=1.5):
    """The number of tip-graded cells (at least n_tip) that makes the smallest cell no larger
    than tip_cell (in l0) when the fracture reaches l_end."""
    k, most = n_tip, n_tip_max(n, ratio)
    while k < most and l_end * (1.0 - tip_graded_faces(n, k, ratio)[-2]) > tip_cell:
        k += 1
    return k


def ray_end(plan, lam):
    """l_end (in l0) of the ray lam: l_max, or where l/L_a reaches La_max (a leak-off ray may
    also end earlier, at the plan's t_max or, with stop_at_arrest, at an arrest)."""
    return float(min(plan.l_max, plan.La_max * (plan.K0 * plan.K0 / lam)))   # La_max A0


def ray_n_tip(plan, l_end):
    """The tip-graded cells of a ray to l_end: plan.n_tip, or more as tip_cell needs."""
    return plan.n_tip if math.isinf(plan.tip_cell) else tip_cells(plan.n, plan.n_tip, l_end,
                                                                  plan.tip_cell, plan.tip_ratio)


def ray_spec(plan, lam, Phi, C=0.0, *, what="trajectory"):
    """The inputs of one run of `plan` on the ray lam at Phi and leak-off number C (all that
    decides its result).

    what="trajectory" samples the series along the ray (figures); "plug" keeps only the plug
    kind, time and place (bisection), and both stop at the plug. A spec written before the
    leak-off keys existed lacks them: `run_ray` reads it as C = 0 with the paper's inlet."""
    K0 = plan.K0
    A0 = K0 * K0 / lam
    l_end = ray_end(plan, lam)
    spec = dict(lam=float(lam), Phi=float(Phi), K0=K0, A0=A0, l_end=l_end,
                inlet=plan.inlet, plug_phib=plan.plug_phib, transport=plan.transport,
                blocking_at=plan.blocking_at, transport_stepping=plan.transport_stepping,
                positions=plan.positions if what == "trajectory" else 0,
                logl_max=math.log10(plan.l_max),
                C=float(C), fluid_inlet=plan.fluid_inlet, Qr=plan.Qr, Qn=plan.Qn,
                start=plan.start, t_max=plan.t_max, stop_at_arrest=plan.stop_at_arrest,
                plug_entry_max=plan.plug_entry_max, plug_tip_min=plan.plug_tip_min)
    if plan.scheme == "paper":           # the paper's fixed elements: no n, n_tip
        spec.update(scheme="paper", dx=plan.dx)
    else:
        spec.update(n=plan.n, n_tip=ray_n_tip(plan, l_end), tip_ratio=plan.tip_ratio)
        if plan.subcells != 1:           # written only when used: other specs keep their hash
            spec["subcells"] = plan.subcells
        if plan.coupling != "split":
            spec["coupling"] = plan.coupling
        if plan.dphib_fall_max != 0.0:   # likewise
            spec["dphib_fall_max"] = plan.dphib_fall_max
        if plan.dw_thin != DW_THIN:      # likewise
            spec["dw_thin"] = plan.dw_thin
    if plan.plug_length > 0.0:           # likewise: the jammed cell's specs keep their hash
        spec["plug_length"] = plan.plug_length
    return spec


# the keys a spec from before leak-off lacks, and what they meant then (and before the implicit
# transport, a spec without transport_stepping ran explicitly; before the plan key tip_ratio,
# every ray was graded by 1.5)
SPEC_DEFAULTS = dict(C=0.0, fluid_inlet="pressure", Qr=0.0, Qn=math.inf, start="closed",
                     t_max=math.inf, stop_at_arrest=False, plug_entry_max=0.5, plug_tip_min=0.5,
                     scheme="converged", transport_stepping="explicit", tip_ratio=1.5,
                     subcells=1, coupling="split", plug_length=0.0, dphib_fall_max=0.0,
                     dw_thin=DW_THIN)


def positions(spec):
    """Sample points along the ray, common to every ray of a plan: log10(l/l0) from 0 to
    log10(l_max) (a ray whose l_end is shorter is not_run beyond it)."""
    return np.linspace(0.0, spec["logl_max"], spec["positions"])


def _states(res):
    """State code at every recorded state of a solver Result."""
    t = np.asarray(res.t)
    prop = np.asarray(res.propagating)
    code = np.where(prop, STATE_CODES["H"], STATE_CODES["O"]).astype(np.int8)
    entry, plug = res.event("entry"), res.event("plug")
    if entry is not None:
        code[t >= entry["t"]] = STATE_CODES["transport"]
    if plug is not None:
        code[t >= plug["t"]] = STATE_CODES[plug["where"] + "_plugged"]
    elif res.outcome == "leakoff_arrest":
        code[t >= res.final_arrest["t"]] = STATE_CODES["leakoff_arrested"]
    return code


def _sample(res, spec):
    """The series on the ray's sample points (l is non-decreasing; the last state at or below
    each point is taken, so a categorical state is never interpolated)."""
    pos = positions(spec)
    logl = np.log10(np.maximum(np.asarray(res.l), 1.0))
    idx = np.searchsorted(logl, pos + 1e-12, side="right") - 1
    reached = (pos <= logl[-1] + 1e-12) & (idx >= 0)
    idx = np.clip(idx, 0, logl.size - 1)
    state = _states(res)[idx]
    if res.event("plug") is not None or res.outcome == "leakoff_arrest":
        # past the plug (or the leak-off arrest), to the ray's end: the plugged (arrested) region
        reached = reached | ((pos > logl[-1]) & (pos <= math.log10(spec["l_end"]) + 1e-12))
    state = np.where(reached, state, STATE_CODES["not_run"])
    lp = np.asarray(res.lp)[idx] / np.asarray(res.l)[idx]

    def col(a):
        return [float(v) if r else None for v, r in zip(np.asarray(a)[idx], reached)]

    return dict(state=[int(s) for s in state],
                lp_over_l=[float(v) if r else None for v, r in zip(lp, reached)],
                t=col(res.t), q0=col(res.q0), p0=col(res.p0), logl_reached=float(logl[-1]))


def ray_kind(rec):
    """What a ray record ends in, as a PLUG_CODES name: its plug kind, "leakoff_arrest", "none"
    or "failed" (a record from before leak-off has no outcome: its plug kind)."""
    if rec["plug"] != "none":
        return rec["plug"]
    return "leakoff_arrest" if rec.get("outcome") == "leakoff_arrest" else "none"


# the step limiters that `refine` divides (Options.growth, dphib_max, dw_max): together they set
# every fluid step, so dividing all three divides the time step wherever it is controlled
REFINED_STEP = ("growth", "dphib_max", "dw_max", "dphib_sub_max", "dphib_fall_max")
# solver Options a ladder's spec may set (phasemap.time_ladder, space_ladder); ray_spec never
# writes them
LADDER_OPTIONS = ("dphib_sub_max", "explicit_upto", "subcells_empty")


def refine_options(opt, f):
    """Options with every cell and the time step divided by the integer f >= 1: n and n_tip
    times f, tip_ratio -> tip_ratio^(1/f) (the graded zone keeps its span, as
    phasemap.bench.halving_ladder), and the step limiters REFINED_STEP over f (refining space
    alone leaves the backward-Euler transport's time error), and max_steps times f (the step
    budget, not a resolution): `refine_step` for the time half. The bounded mesh only."""
    if not (isinstance(f, (int, np.integer)) and f >= 1):
        raise InputError("refine", "an integer >= 1", f)
    if f == 1:
        return opt
    if opt.mesh != "bounded":
        raise InputError("refine", "1 on the paper scheme's fixed mesh", f)
    return dataclasses.replace(refine_step(opt, f), n=opt.n * f, n_tip=opt.n_tip * f,
                               tip_ratio=opt.tip_ratio ** (1.0 / f))


def refine_step(opt, f):
    """Options with the time step alone divided by the integer f >= 1: the step limiters
    REFINED_STEP over f and max_steps times f, the mesh unchanged (the time half of
    refine_options, which calls it)."""
    if not (isinstance(f, (int, np.integer)) and f >= 1):
        raise InputError("refine_step", "an integer >= 1", f)
    if f == 1:
        return opt
    return dataclasses.replace(opt, max_steps=opt.max_steps * f,
                               **{k: getattr(opt, k) / f for k in REFINED_STEP})


def ray_options(spec):
    """The solver Options of the run of a spec (a spec from before leak-off: SPEC_DEFAULTS).
    Options check the explicit transport sub-step budget (solver.simulate.check_substep_budget),
    so sweeps.plan builds its finest ray's Options here, as the run will. A spec with the key
    `refine` (a resolution ladder's, phasemap.plug_ladder; ray_spec never writes it, so no plan
    changes) runs on `refine_options(..., refine)`; a ladder's keys `refine_step` (the step
    alone, `refine_step`) and LADDER_OPTIONS (solver Options) likewise."""
    s = {**SPEC_DEFAULTS, **spec}
    mesh = (dict(dx=s["dx"]) if s["scheme"] == "paper" else
            dict(n=s["n"], n_tip=s["n_tip"], tip_ratio=s["tip_ratio"], subcells=s["subcells"]))
    opt = scheme_options(s["scheme"], l_end=s["l_end"], t_end=s["t_max"], start=s["start"],
                         inlet_blocking=s["inlet"] == "blocked", plug_phib=s["plug_phib"],
                         plug_entry_max=s["plug_entry_max"], plug_tip_min=s["plug_tip_min"],
                         transport=s["transport"], blocking_at=s["blocking_at"],
                         transport_stepping=s["transport_stepping"], coupling=s["coupling"],
                         plug_length=s["plug_length"], dphib_fall_max=s["dphib_fall_max"],
                         dw_thin=s["dw_thin"], stop_at_plug=True,
                         stop_at_arrest=s["stop_at_arrest"], max_steps=400_000,
                         **mesh,
                         **{k: spec[k] for k in LADDER_OPTIONS if k in spec})
    return refine_options(refine_step(opt, spec.get("refine_step", 1)), spec.get("refine", 1))


# the Options fields a plan decides for every ray beyond its ends and stop_at_plug: the
# numerics, the start and particle inlet, and the ray's step budget and arrest rule
NUMERICS = ("scheme", "mesh", "n", "n_tip", "tip_ratio", "dx", "subcells", "start",
            "inlet_blocking", "plug_phib", "plug_entry_max", "plug_tip_min", "plug_length",
            "transport", "blocking_at", "transport_stepping", "coupling", "dphib_fall_max",
            "dw_thin", "max_steps", "stop_at_arrest")


def plan_numerics(plan, l_end):
    """The solver Options fields (NUMERICS) with which a ray of `plan` to l_end (in l0; inf:
    open-ended, then the plan's own n_tip) runs: its mesh with the tip-cell rule at l_end,
    sub-cells, transport, coupling, jammed-cell and plug-kind thresholds, start and particle
    inlet, step budget and whether it stops at an arrest. A single run given them (`phasemap run --plan`) is the cube's ray, whatever its
    ends; taken from the Options `ray_options` builds for a ray's spec, so the two cannot
    drift apart (none of them depends on the ray's lam, Phi or C)."""
    spec = ray_spec(plan, 1.0, 0.0, what="plug")
    spec["l_end"] = l_end
    if math.isinf(l_end) and math.isinf(spec["t_max"]):
        spec["t_max"] = 1.0     # some end, for Options' check: the ends are not read here
    if "n_tip" in spec:
        spec["n_tip"] = plan.n_tip if math.isinf(l_end) else ray_n_tip(plan, l_end)
    opt = ray_options(spec)
    return {k: getattr(opt, k) for k in NUMERICS}


def ray_params(spec):
    """The solver's Dimensionless parameters of the run of a spec."""
    s = {**SPEC_DEFAULTS, **spec}
    K0 = s["K0"]
    return Dimensionless.from_ray(K0, s["lam"], s["Phi"], Cn=s["C"], Qn=s["Qn"],
                                  inlet=s["fluid_inlet"], Q=s["Qr"] * K0 ** 4)


def run_ray(spec):
    """Simulate one ray to its plug or its end; a JSON-able record."""
    t0 = time.perf_counter()
    s = {**SPEC_DEFAULTS, **spec}
    res = simulate(ray_params(s), ray_options(s))
    plug, entry, arrest = res.event("plug"), res.event("entry"), res.final_arrest
    pump = [e for e in res.events if e["kind"] == "pump_limit"]
    finite = all(np.all(np.isfinite(getattr(res, k))) for k in ("t", "l", "w0", "p0", "q0"))
    failed = res.status == FAILED or not finite
    rec = dict(spec=spec, status=STATUS_NAMES.get(res.status, "failed") if finite else "failed",
               message=res.message if finite else "non-finite values in the series",
               plug="failed" if failed and plug is None else (plug["where"] if plug else "none"),
               plug_by=plug["by"] if plug else None,
               t_plug=plug["t"] if plug else None, l_plug=plug["l"] if plug else None,
               x_plug=plug["x"] if plug else None,
               plug_w_over_a=plug.get("w_over_a") if plug else None,
               plug_mechanism=plug.get("mechanism") if plug else None,
               t_entry=entry["t"] if entry else None, l_entry=entry["l"] if entry else None,
               t_arrest=arrest["t"] if arrest else None, l_arrest=arrest["l"] if arrest else None,
               arrest_cause=arrest.get("cause") if arrest else None,
               outcome=("failed" if failed and plug is None else "plug" if plug else
                        "leakoff_arrest" if res.outcome == "leakoff_arrest" else "none"),
               n_arrests=sum(e["kind"] == "arrest" for e in res.events),
               pump_switches=len(pump), t_pump=pump[0]["t"] if pump else None,
               efficiency=float(res.efficiency), leaked=float(res.leaked),
               l_end_reached=float(res.l[-1]), t_end_reached=float(res.t[-1]),
               phib_max=float(res.phib_max), n_steps=int(res.n_steps), substeps=int(res.substeps),
               transport_work=int(res.transport_work),
               transport_fallbacks=int(res.transport_fallbacks),
               mass_error=float(res.mass_error), particle_mass_error=float(res.particle_mass_error),
               wall_s=time.perf_counter() - t0)
    if spec["positions"]:
        rec["series"] = _sample(res, spec)
    return rec
