"""Plug predictions answered from a cube (never by running the solver, never extrapolated).

Inputs: (lam, Phi), (K, A, Phi) or a physical set (solver.params.Physical, its a and Phi),
and the leak-off number C (C0/K0^2; from a physical set, Physical.groups()["Cn"] of its C_L).
The answer: the paper's region at that state (for K, A), lam against lam_c(Phi, C) with its
bracket, the plug kind expected, and, where the cube has a ray there, when and at what
length the plug forms. lam_c between bisected Phi values is interpolated linearly in Phi
(brackets too). In C the cube is used only where it is valid: on a C slice of the cube, or
between the two slices that bracket C when both give the same plug kind (lam_c then linear in
C between them; otherwise the kind is "uncertain"). Outside the cube's lam, Phi or C range the
answer is an OutOfRange error that carries the `phasemap bisect` / `phasemap run` command
which would answer it.
"""
import json
import math

import numpy as np

from solver.params import InputError, Physical
from sweeps.plan import SCHEME_DEFAULTS, Plan

from . import regimes


class OutOfRange(InputError):
    """The cube does not cover the query; `command` would answer it."""

    def __init__(self, param, valid, value, command):
        super().__init__(param, valid, value)
        self.command = command

    def __str__(self):
        return f"{super().__str__()}; the cube cannot answer it, this would: {self.command}"


def _bisect_cmd(ds, Phi):
    """The bisect command for Phi on this C slice (--C only with leak-off)."""
    C = float(ds["C"]) if "C" in ds.coords else 0.0
    return f"phasemap bisect --Phi {Phi:g}" + (f" --C {C:g}" if C else "")


def _cube_lambda_c(ds, Phi):
    """(lam_c, lo, hi, outcome) at Phi from the bisected Phi_c (linear between them)."""
    if "Phi_c" not in ds.coords or ds["Phi_c"].size == 0:
        raise OutOfRange("Phi", "a Phi whose lambda_c the cube holds (it holds none)", Phi,
                         _bisect_cmd(ds, Phi))
    from sweeps.cube import decode
    oc = decode(ds["bisect_outcome"])
    done = [k for k, c in enumerate(ds["bisect_outcome"].values) if oc[int(c)] != "not_run"]
    if not done:                         # bisected at other C only
        raise OutOfRange("Phi", "a Phi whose lambda_c the cube holds at this C (it holds none)",
                         Phi, _bisect_cmd(ds, Phi))
    ds = ds.isel(Phi_c=done)
    P = ds["Phi_c"].values
    outcome = [oc[int(c)] for c in ds["bisect_outcome"].values]
    if not (P.min() - 1e-12 <= Phi <= P.max() + 1e-12):
        raise OutOfRange("Phi", f"in the cube's bisected range [{P.min():g}, {P.max():g}]", Phi,
                         _bisect_cmd(ds, Phi))
    i = int(np.searchsorted(P, Phi))
    lo_i, hi_i = (i, i) if i < P.size and math.isclose(P[i], Phi) else (max(i - 1, 0), min(i, P.size - 1))
    picks = {outcome[lo_i], outcome[hi_i]}
    if picks != {"found"}:
        return None, None, None, "no_switch" if "no_switch" in picks else sorted(picks)[0]
    f = 0.0 if hi_i == lo_i else (Phi - P[lo_i]) / (P[hi_i] - P[lo_i])

    def at(var):
        v = ds[var].values
        return float((1 - f) * v[lo_i] + f * v[hi_i])

    return at("lambda_c"), at("lambda_c_lo"), at("lambda_c_hi"), "found"


def _ray(ds, lam, Phi):
    """The cube's ray nearest to (lam, Phi), if it lies within 5 % in lam and on a cube Phi."""
    P = ds["Phi"].values
    L = ds["lam"].values
    i = int(np.argmin(np.abs(P - Phi)))
    j = int(np.argmin(np.abs(np.log(L / lam))))
    if abs(P[i] - Phi) > 1e-9 or abs(math.log(L[j] / lam)) > math.log(1.05):
        return None
    return ds.isel(Phi=i, lam=j)


def predict(ds, *, lam=None, Phi=None, K=None, A=None, physical=None, C=None):
    """A prediction (dict) from the cube ds; raises InputError / OutOfRange for bad queries.

    C: the leak-off number (default 0, or that of `physical`'s C_L); it must lie in the cube's
    C range (sweeps.cube.read gives an old cube a C = 0 axis)."""
    if physical is not None:
        if not isinstance(physical, Physical) or physical.a is None:
            raise InputError("a", "a particle radius > 0 [m] for a physical query", None)
        Cp = physical.groups()["Cn"]
        if C is not None and not math.isclose(C, Cp, rel_tol=1e-9, abs_tol=1e-300):
            raise InputError("C", f"equal to the physical set's leak-off number {Cp:.6g} "
                             "(or left out)", C)
        C = Cp
        d = physical.dimensionless()
        if not d.K0 > 0.0:
            raise InputError("KIc", "> 0 for a prediction (a ray is labelled by lam = K0^2/A0 "
                             "and starts at K0 > 0)", physical.KIc)
        K, A, Phi = d.K0, d.A0, physical.Phi
    C = 0.0 if C is None else C
    if not (isinstance(C, (int, float)) and math.isfinite(C) and C >= 0.0):
        raise InputError("C", ">= 0 (the leak-off number C0/K0^2)", C)
    C = float(C)
    slices = _C_slices(ds, C, lam, Phi)
    outs = [_predict_slice(ds.isel(C=c), lam=lam, Phi=Phi, K=K, A=A, physical=physical)
            for c in slices]
    Cs = [float(ds["C"].values[c]) for c in slices]
    out = outs[0] if len(outs) == 1 else _between(outs, Cs, C)
    if len(Cs) == 1 and Cs[0] != C:
        near = (f"C = {C:.6g} answered on the cube's slice C = {Cs[0]:g} (within "
                f"{C_SLICE_RTOL:.0%})")
        out["note"] = near + ("; " + out["note"] if out.get("note") else "")
    out["C"] = C
    out["C_slices"] = Cs
    for k, a in (("cube_fluid_inlet", "fluid_inlet"), ("cube_Qn", "pump_number_Qn")):
        if a in ds.attrs:
            v = ds.attrs[a]
            out[k] = v if isinstance(v, str) else (None if math.isinf(float(v)) else float(v))
    out["cube_resolution"] = cube_resolution(ds)
    out["check_command"], out["check_note"] = ((None, None) if physical is None else
                                               check_command(ds, physical))
    return out


def _arg(x):
    return f"{x:.12g}"


def check_command(ds, physical):
    """(argv, note): the `phasemap run` argv that simulates the queried physical fracture as the cube's rays
    ran: at its plan's numerics (--plan, when the cube's plan has the numerics of the shipped
    plan of that name), its inlet (the pump number Qn or the rate number Qr as this fracture's
    SI Qmax / Q0) and its ray end (l/L_k = l_max start_Lk or l/L_a = La_max, t_max T*),
    stopping at the plug; argv None for a cube without a plan or with numerics of no shipped
    plan. The run starts at this fracture's own l0: where that is not the cube rays' start
    (l0/L_k = start_Lk), it follows the same ray (lam, Phi, C, Qn) from another point, and its
    times count from there, which the note says (else None)."""
    from sweeps.rays import plan_numerics, ray_end
    from .cli import load_run_plan, plan_names
    try:
        plan = Plan.from_resolved(ds.attrs["plan"])
    except (KeyError, TypeError, ValueError):
        return None, None
    if plan.name not in plan_names():
        return None, None
    d = physical.dimensionless()
    # the ray's end in the cube rays' l0 (start_Lk L_k), here in metres
    l_end = ray_end(plan, d.lam) * plan.start_Lk * physical.L_k
    at = l_end / physical.l0 if l_end > physical.l0 else math.inf
    if plan_numerics(load_run_plan(plan.name), at) != plan_numerics(plan, at):
        return None, None
    # the per-wing pump / rate numbers of the ray as this fracture's totals over both wings
    Q_si = 2.0 * d.K0 ** 4 * physical.Q_scale
    argv = ["phasemap", "run"] + [x for f in ("E", "nu", "KIc", "mu", "Pw", "l0", "a", "Phi")
                                  for x in (f"--{f}", _arg(getattr(physical, f)))]
    if physical.CL > 0.0:
        argv += ["--CL", _arg(physical.CL)]
    if plan.fluid_inlet == "rate":
        argv += ["--inlet", "rate", "--Q0", _arg(plan.Qr * Q_si)]
    elif math.isfinite(plan.Qn):
        argv += ["--Qmax", _arg(plan.Qn * Q_si)]
    if l_end > physical.l0:
        argv += ["--l-end", _arg(l_end)]
    if math.isfinite(plan.t_max):
        argv += ["--t-end", _arg(plan.t_max * physical.T_star)]
    here = physical.l0 / physical.L_k
    note = (None if math.isclose(here, plan.start_Lk, rel_tol=0.01) else
            f"this fracture starts at l0/L_k = {here:.4g}, the cube's rays at "
            f"{plan.start_Lk:.4g}: the run follows the same ray from another point, its times "
            "counted from there")
    return argv + ["--plan", plan.name, "--stop-at-plug"], note


def cube_resolution(ds):
    """The mesh the cube's rays ran on (its plan's n, n_tip, tip_cell and particle sub-cells
    per cell) and their particle transport, so that an answer says what resolution it stands
    for; None for a cube that does not record its plan."""
    try:
        plan = json.loads(ds.attrs["plan"])
    except (KeyError, TypeError, ValueError):
        return None
    keys = ("dx",) if plan.get("scheme") == "paper" else ("n", "n_tip", "tip_cell", "tip_ratio")
    out = {k: plan[k] for k in keys if k in plan}
    if plan.get("scheme") != "paper":
        out["subcells"] = int(plan.get("subcells", 1))
        # a plan that left them unset ran on its scheme's and the Plan's defaults
        out["transport"] = (plan.get("transport")
                            or SCHEME_DEFAULTS[plan.get("scheme", "converged")]["transport"])
        out["transport_stepping"] = plan.get("transport_stepping") or Plan.transport_stepping
        out["coupling"] = plan.get("coupling") or Plan.coupling
        # a sub-cell's phibar fall per step: 0 = the rise limit's (a plan from before the key)
        fall = float(plan.get("dphib_fall_max", Plan.dphib_fall_max))
        out["dphib_fall_max"] = None if math.isinf(fall) else fall
        out["dw_thin"] = float(plan.get("dw_thin", Plan.dw_thin))
    return out


# a leak-off number within this relative distance of a cube slice is answered on that slice (with
# a note): a C from physical inputs (C_L, E', mu', P_w, K') is never a slice's value to 1e-9, and
# those inputs are rarely known to 1 %; the leak-off cube's slices are >= 1.5x apart. C = 0 (no
# leak-off) is matched exactly.
C_SLICE_RTOL = 0.01


def _C_slices(ds, C, lam, Phi):
    """Indices of the cube's C slices that answer C: the slice itself (within C_SLICE_RTOL), or
    the two around it."""
    Cs = ds["C"].values
    near = np.nonzero(np.isclose(Cs, C, rtol=C_SLICE_RTOL, atol=1e-15))[0]
    if near.size:
        return [int(near[0])]
    if not Cs.min() < C < Cs.max():
        where = f"{Cs.min():g}" if Cs.size == 1 else f"[{Cs.min():g}, {Cs.max():g}]"
        raise OutOfRange("C", f"in the cube's leak-off range {where}", C,
                         f"phasemap bisect --Phi {_g(Phi)} --C {C:g}  (and phasemap sweep with "
                         f"C = [{C:g}] for the rays)")
    i = int(np.searchsorted(Cs, C))
    return [i - 1, i]


def _g(v):
    return "PHI" if v is None else f"{float(v):g}"


def _between(outs, Cs, C):
    """The answer between two C slices: their common plug kind, else "uncertain"; lam_c linear
    in C when both slices found one."""
    a, b = outs
    f = (C - Cs[0]) / (Cs[1] - Cs[0])
    out = {k: v for k, v in a.items() if k not in ("ray", "note", "t_plug_s", "l_plug_m")}
    if a["lambda_c"] is not None and b["lambda_c"] is not None:
        for k in ("lambda_c", "lambda_c_lo", "lambda_c_hi"):
            out[k] = (1 - f) * a[k] + f * b[k]
        out["lambda_c_outcome"] = "found"
    else:
        out.update(lambda_c=None, lambda_c_lo=None, lambda_c_hi=None,
                   lambda_c_outcome=a["lambda_c_outcome"] if a["lambda_c_outcome"] ==
                   b["lambda_c_outcome"] else "differs_between_C_slices")
    kinds = (a["plug"], b["plug"])
    out["plug"] = kinds[0] if kinds[0] == kinds[1] and kinds[0] != "uncertain" else "uncertain"
    out["plug_at_C_slices"] = list(kinds)
    out["note"] = (f"C = {C:g} lies between the cube's slices C = {Cs[0]:g} and {Cs[1]:g}, "
                   f"which give {kinds[0]} and {kinds[1]}" +
                   ("" if out["plug"] != "uncertain" else
                    f": uncertain (phasemap bisect --Phi {out['Phi']:g} --C {C:g} would answer)"))
    return out


def _predict_slice(ds, *, lam=None, Phi=None, K=None, A=None, physical=None):
    """The prediction on one C slice of the cube (no C dimension)."""
    if Phi is None:
        raise InputError("Phi", "given, in (0, 1)", Phi)
    Phi = float(Phi)
    if not (math.isfinite(Phi) and 0.0 < Phi < 1.0):
        raise InputError("Phi", "in (0, 1)", Phi)
    if K is not None or A is not None:
        if K is None or A is None:
            raise InputError("K" if K is None else "A", "given together with the other (K and A)", None)
        for name, v in (("K", K), ("A", A)):
            if not (math.isfinite(v) and v > 0):
                raise InputError(name, "> 0", v)
        if lam is not None and not math.isclose(lam, K * K / A, rel_tol=1e-9):
            raise InputError("lam", f"equal to K^2/A = {K * K / A:.6g} (or left out)", lam)
        lam = K * K / A
    if lam is None or not (math.isfinite(float(lam)) and lam > 0):
        raise InputError("lam", "> 0 (lambda = K^2/A)", lam)
    lam = float(lam)
    Lmin, Lmax = float(ds["lam"].min()), float(ds["lam"].max())
    if not (Lmin * (1 - 1e-9) <= lam <= Lmax * (1 + 1e-9)):
        raise OutOfRange("lam", f"in the cube's range [{Lmin:.4g}, {Lmax:.4g}]", lam,
                         _bisect_cmd(ds, Phi) + "  (and phasemap run for the plug time)")
    lc, lo, hi, outcome = _cube_lambda_c(ds, Phi)
    out = dict(lam=lam, Phi=Phi, K=K, A=A, lambda_c=lc, lambda_c_lo=lo, lambda_c_hi=hi,
               lambda_c_outcome=outcome)
    if K is not None:
        out["regime"] = regimes.region(1.0 / (K * K), 1.0 / A)
        out["l_over_Lk"], out["l_over_La"] = 1.0 / (K * K), 1.0 / A
    else:
        out["regime"] = "S" if lam >= regimes.S_LAMBDA else "H-S"
    ray = _ray(ds, lam, Phi)
    from sweeps.cube import decode
    ray_plug = decode(ds["plug"])[int(ray["plug"])] if ray is not None else None
    if lc is not None:
        if lo <= lam <= hi:
            out["plug"] = "uncertain"
            out["note"] = f"lam lies inside lambda_c's bracket [{lo:.4g}, {hi:.4g}]"
        else:
            from sweeps.cube import below_kinds
            below = set(below_kinds(ds))
            side = below if lam < lc else set(RAY_KINDS) - below
            out["plug"], note = _on_side(ds, lam, Phi, lo if lam < lc else hi, ray_plug, side,
                                         lam < lc)
            if note:
                out["note"] = note
            # the switch assumes one block of each side; the cube's own rays on this side of
            # the bracket may say otherwise (with leak-off the plug's place slides with lam)
            near = _neighbours(ds, lam, Phi, lo if lam < lc else hi, lam < lc)
            wrong = ([] if ray_plug in RAY_KINDS or out["plug"] == "uncertain" else
                     sorted({k for k in near if k not in side}))
            if ray_plug in RAY_KINDS and ray_plug not in side:
                out["plug"] = ray_plug
                out["note"] = (f"the cube's ray here ends in {ray_plug}, not in a kind the bisected "
                               "switch puts on this side: the map is not one block of each kind here")
            elif wrong:
                out["plug"] = "uncertain"
                out["note"] = (f"the cube's rays on either side of lam end in {' and '.join(near)}; "
                               f"the bisected switch puts no {' or '.join(wrong)} here: uncertain "
                               "(phasemap run at this lam would answer)")
    else:
        from sweeps.cube import switch_sides
        sides = switch_sides(ds)
        switch = "entry/tip" if sides[0] == "entry" else "({} -> {})".format(*sides)
        head = f"the cube's bisection found no {switch} switch at this Phi; the plug kind is that"
        near = [] if ray_plug in RAY_KINDS else _neighbours(ds, lam, Phi)
        if ray_plug in RAY_KINDS:
            out["plug"], out["note"] = ray_plug, f"{head} of the cube's ray"
        elif len(near) == 2 and near[0] == near[1]:
            out["plug"] = near[0]
            out["note"] = f"{head} of the cube's rays on either side of lam (both {near[0]})"
        elif near:
            out["plug"] = "uncertain"
            out["note"] = (f"{head} of the cube's rays on either side of lam, which differ ("
                           + " and ".join(near) + "): uncertain (phasemap run at this lam would "
                           "answer)")
        else:
            out["plug"], out["note"] = "uncertain", f"{head} of the cube's rays: none at this Phi"
    if ray is not None:
        K0 = float(ds.attrs["K0"])
        out["ray"] = dict(lam=float(ray["lam"]), plug=ray_plug,
                          t_plug_Tstar=_num(ray["t_plug"]),
                          l_plug_over_Lk=_num(ray["l_plug"] / K0 ** 2),
                          l_plug_over_l0=_num(ray["l_plug"]),
                          t_entry_Tstar=_num(ray["t_entry"]))
        if "jam_mechanism" in ds:        # cubes since 2026-12-23: what holds the jam
            out["ray"]["plug_mechanism"] = decode(ds["jam_mechanism"])[int(ray["jam_mechanism"])]
            out["ray"]["w_plug_over_a"] = _num(ray["plug_w_over_a"])
        if physical is not None and out["ray"]["t_plug_Tstar"] is not None:
            out["t_plug_s"] = out["ray"]["t_plug_Tstar"] * physical.T_star
            out["l_plug_m"] = out["ray"]["l_plug_over_Lk"] * physical.L_k
    return out


RAY_KINDS = ("entry", "mid", "tip", "leakoff_arrest", "none")


def _kinds_at(ds, Phi):
    """(lam values, the kind each cube ray ends in) at a cube Phi; None off the Phi axis."""
    from sweeps.cube import decode
    i = np.nonzero(np.isclose(ds["Phi"].values, Phi, rtol=0, atol=1e-9))[0]
    if not i.size:
        return None
    codes = decode(ds["plug"])
    return ds["lam"].values, [codes[int(c)] for c in ds["plug"].values[i[0]]]


def _neighbours(ds, lam, Phi, edge=None, below=True):
    """The kinds of the cube's rays next to lam at a cube Phi: the nearest below and the nearest
    above (only those beyond a bracket's `edge` on lam's side, when given); [] off the Phi axis."""
    at = _kinds_at(ds, Phi)
    if at is None:
        return []
    L, kinds = at
    ok = [j for j in range(L.size) if edge is None or (L[j] < edge if below else L[j] > edge)]
    lower = [j for j in ok if L[j] <= lam]
    upper = [j for j in ok if L[j] > lam]
    return [kinds[j] for j in (lower[-1:] + upper[:1])]


def _on_side(ds, lam, Phi, edge, ray_plug, kinds, below):
    """The kind on one side of lam_c (`kinds`: those the switch puts there): the only one
    there is; else the cube's ray there; else the one kind all the cube's rays beyond the
    bracket's edge show at this Phi; without leak-off and no such rays, the paper's tip plug
    above an entry switch; otherwise uncertain."""
    from sweeps.cube import decode
    if len(kinds) == 1:
        return next(iter(kinds)), None
    if ray_plug in kinds:
        return ray_plug, None
    at = _kinds_at(ds, Phi)
    seen = set()
    if at is not None:
        seen = {k for x, k in zip(*at) if (x < edge if below else x > edge)} & set(RAY_KINDS)
    if len(seen) == 1 and seen <= kinds:
        return seen.pop(), None
    if not seen and not below and kinds == set(RAY_KINDS) - {"entry"} and float(ds["C"]) == 0.0:
        return "tip", None
    return "uncertain", (f"{'below' if below else 'above'} lambda_c the kind is one of "
                         f"{', '.join(sorted(kinds))}, and the cube's rays there show "
                         + (", ".join(sorted(seen)) if seen else "nothing at this Phi"))


def _num(v):
    v = float(v)
    return None if math.isnan(v) else v
