"""Sampling plans: which rays (lam, Phi, C) to run, at which resolution, and which Phi to bisect.

A run starts at (K0, A0) and, as the fracture grows, follows a ray of slope lam = K^2/A in the
(l/L_k, l/L_a) plane of figs. 9, 10, 13 (l/L_k = l/(l0 K0^2), l/L_a = l/(l0 A0), eq. 3.15).
By default every ray starts just past the propagation threshold, l0/L_k = 1.04/32 (table 5).

A plan is a TOML file (sweeps/plans/*.toml) with these keys, any of which `key=value`
overrides replace (values in TOML syntax: `Phi=[0.1,0.2]`, `n=32`, `name="x"`):

    name        a label (written into the cube)
    Phi         list of injected concentrations phibar_0, each in (0, 1)
    lam         explicit list of ray slopes, or
    lam_min, lam_max, lam_num   log-spaced slopes (used when lam is empty)
    K, A        optional (K, A) grid: each pair is mapped to the ray lam = K^2/A (added to lam)
    start_Lk    l0/L_k at the start of every ray (> 1/32, the O-regime boundary)
    l_max       [scheme] the largest l/l0 a ray is followed to (2000 converged; 40 paper: the
                fixed mesh solves a dense system of l/dx elements every step, so its rays end
                at their plug or at 400 elements);  La_max  the largest l/L_a
    n, n_tip    resolution of the bounded mesh (uniform cells, at least n_tip tip-graded cells);
                refused (n_tip named) when the finest ray's grading needs more explicit
                transport sub-steps than solver.simulate.SUBSTEP_BUDGET
    tip_ratio   the tip grading's ratio of neighbouring cells (default 1.5; in (1, 3]): the
                tip pile's peak phibar depends on it, not on n (README, "The tip pile is not
                converged in the tip grading"); 1.5 ** 0.25 halves every graded cell twice
    subcells    particle sub-cells per cell of the bounded mesh (default 1: none; an integer in
                [1, 256]; scheme "converged" only): the transport and the jammed cell on k parts
                of every cell, the fluid on the cells (solver.subgrid; README "Particle
                sub-cells")
    tip_cell    the largest size (in l0) of the smallest tip cell at the end of a ray: more
                graded cells are added until it holds, so that the blocked zone behind the tip
                (where w < 6a, of a fixed physical size) stays resolved as l grows; inf: off
    inlet       "blocked" (B(w(0)/a) on the injected flux, the default) or "printed" (eq. 2.12)
    scheme      "converged" (default: our converged model on the bounded mesh) or "paper" (the
                paper's scheme of §4 as a labelled diagnostic, solver.simulate.PAPER: its fixed
                elements of size dx, closed start, its printed flux rule, plug at phibar = 1;
                n, n_tip, tip_cell do not apply). The scheme sets the defaults of the keys
                below marked [scheme]; a value given in the plan wins.
    dx          the fixed element size in l0 (scheme "paper" only; default 0.1 = 0.01 m on
                the paper's l0 = 0.1 m); l0/dx an integer
    transport   [scheme] "godunov" (converged default), "muscl" (minmod face states, second
                order: with subcells the flux at which plug times converge) or "donor" (the
                paper's upwind rule read literally, a diagnostic: README "Particles and
                plugging"); "paper" for and only for scheme "paper"
    blocking_at [scheme] "face" (converged default) or "upwind" (where B(w/a) is evaluated);
                with scheme "paper" also "element" (its default: each element's own B)
    plug_phib   [scheme] the jamming concentration that marks a plug (solver.simulate.Options;
                0.99 converged, 1.0 paper)
    transport_stepping  "implicit" (default: one monotone backward-Euler update per
                step, solver.transport_implicit) or "explicit" (CFL sub-steps, whose work
                grows like 1/(smallest tip cell)); the donor and paper fluxes always step
                explicitly; the Godunov and MUSCL fluxes step as given
    coupling    "split" (default) or "midpoint": the particle sub-cells' flux coefficient at the
                step's start or at its midpoint from a predictor transport (Options.coupling;
                midpoint needs subcells > 1; README "Time steps of the transport")
    dphib_fall_max  0 (default): the step limiter dphib_max on a fall of a sub-cell's phibar
                as on a rise; > 0 (inf: unlimited): the largest fall per step instead
                (Options.dphib_fall_max; README "Time steps of the transport")
    dw_thin     with leak-off, the share of the widest cell's opening below which a cell's
                opening change counts against dw_max relative to that share, not to itself
                (Options.dw_thin; default 1e-3, solver.flow.DW_THIN)
    plug_length 0 (default): the plug is the first jammed cell (phibar >= plug_phib); > 0, in
                [0, 1): instead the deposit's packed length reaching plug_length l
                (Options.plug_length; a comparison criterion, README "Second-order transport
                on the sub-cells")
    plug_entry_max, plug_tip_min   where a plug is entry (x_plug/l < plug_entry_max), tip
                (x_plug/l > plug_tip_min) or mid (in between), 0 <= entry_max <= tip_min <= 1
    start       "closed" (default, the paper's closed initial crack) or "griffith" (uniformly
                pressurised at t = 0; leak-off drains a closed crack at once, so leak-off plans
                start open)
    C           list of leak-off numbers Cn = C0/K0^2 = C' E' T*^{1/2}/(P_w L_k) >= 0, C' = 2 C_L
                (solver.params.Dimensionless.from_ray); every ray is run at every C. Default
                [0.0]: no leak-off, the paper's model
    fluid_inlet "pressure" (default: p(0) = P_w, eq. 2.12) or "rate" (a constant inflow)
    Qr          the rate inlet's rate number Q/K0^4 per wing (Q in P_w^4 l0^2/(E'^3 mu')),
                > 0; only with fluid_inlet = "rate" (0, the default, otherwise)
    Qn          the pump number Qmax/K0^4 per wing (pressure inlet only): the inflow is capped
                at Qmax, p(0) falls below P_w while capped; inf (default): no pump limit
    t_max       the largest time (in T*, the same for every ray of a plan) a ray is followed
                to: a leak-off ray may arrest or slow down and never reach l_max; inf: none
    stop_at_arrest  end a run at its first arrest after a plug or caused by leak-off (true),
                or follow it to l_max / t_max (false, default: an arrest at the start of a ray
                can be transient, the fracture refills and propagates again)
    positions   number of sample points along each ray in the cube
    bisect_Phi  Phi values whose lam_c is bisected, at every C of the plan (empty: none)
    bisect_lo, bisect_hi, bisect_tol, bisect_lam_min, bisect_lam_max   the bisection controls
    bisect_points  lam values per bisection round (growth steps, or interior points of a
                k-section), default 2; with it the rays a bisection runs and its lam_c are the
                plan's alone, whatever the number of workers (sweeps.bisect)
    bisect_below  the ray kinds on the small-lam side of the bisected switch (sweeps.bisect),
                among entry, mid, tip, none, leakoff_arrest: ["entry"] (default) is the
                paper's lam_c (entry plug -> not entry); ["entry", "mid"] where the plugs on the
                mouth side stop; ["entry", "mid", "tip"] where plugging stops
"""
import json
import math
import tomllib
from dataclasses import asdict, dataclass, field, fields

import numpy as np

from solver.flow import DW_THIN
from solver.params import INLETS, InputError
from solver.simulate import (BLOCKING_AT, LIMITER_RANGES, PAPER, SCHEMES, STARTS,
                             TRANSPORT_STEPPING, TRANSPORTS, Options, n_tip_max)

from .bisect import KINDS as BISECT_KINDS

DEFAULT_START_LK = 1.04 / 32.0
# the [scheme] keys' defaults (a plan's own value wins); see the module docstring
SCHEME_DEFAULTS = {
    "converged": dict(l_max=2000.0, transport="godunov", blocking_at="face", plug_phib=0.99),
    "paper": dict(l_max=40.0, transport=PAPER["transport"], blocking_at=PAPER["blocking_at"],
                  plug_phib=PAPER["plug_phib"]),
}


@dataclass(frozen=True)
class Plan:
    name: str = "default"
    Phi: tuple = (0.2,)
    lam: tuple = ()
    lam_min: float = 0.3
    lam_max: float = 300.0
    lam_num: int = 13
    K: tuple = ()
    A: tuple = ()
    start_Lk: float = DEFAULT_START_LK
    l_max: float = None
    La_max: float = 300.0
    n: int = 24
    n_tip: int = 8
    tip_ratio: float = 1.5
    subcells: int = 1
    tip_cell: float = 0.1
    inlet: str = "blocked"
    scheme: str = "converged"
    dx: float = PAPER["dx"]
    transport: str = None
    blocking_at: str = None
    plug_phib: float = None
    transport_stepping: str = "implicit"
    coupling: str = "split"
    dphib_fall_max: float = 0.0
    dw_thin: float = DW_THIN
    plug_length: float = 0.0
    plug_entry_max: float = 1.0 / 3.0
    plug_tip_min: float = 2.0 / 3.0
    start: str = "closed"
    C: tuple = (0.0,)
    fluid_inlet: str = "pressure"
    Qr: float = 0.0
    Qn: float = math.inf
    t_max: float = math.inf
    stop_at_arrest: bool = False
    positions: int = 64
    bisect_Phi: tuple = ()
    bisect_lo: float = 1.0
    bisect_hi: float = 10.0
    bisect_tol: float = 0.02
    bisect_lam_min: float = 0.05
    bisect_lam_max: float = 2000.0
    bisect_below: tuple = ("entry",)
    bisect_points: int = 2

    def __post_init__(self):
        _check(self)

    @property
    def K0(self):
        """K at the start of every ray: l0/L_k = 1/K0^2 (eq. 3.15)."""
        return 1.0 / math.sqrt(self.start_Lk)

    def lams(self):
        """The ray slopes, sorted and unique (explicit list, log range, and the (K, A) grid)."""
        if self.lam:
            out = list(self.lam)
        else:
            out = list(np.geomspace(self.lam_min, self.lam_max, self.lam_num))
        out += [k * k / a for k, a in zip(self.K, self.A)]
        return tuple(sorted({float(f"{v:.12g}") for v in out}))

    def resolved(self):
        """Everything that decides the results, as plain JSON-able values."""
        d = asdict(self)
        d["rays_lam"] = list(self.lams())
        return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}

    @classmethod
    def from_resolved(cls, d):
        """The plan back from `resolved()` (e.g. a cube's `plan` attribute)."""
        d = json.loads(d) if isinstance(d, str) else dict(d)
        d.pop("rays_lam", None)
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})

    def to_json(self):
        return json.dumps(self.resolved(), sort_keys=True)


def _floats(name, v, lo, hi, lo_open=True, hi_open=True):
    try:
        vals = tuple(float(x) for x in (v if isinstance(v, (list, tuple)) else [v]))
    except (TypeError, ValueError):
        raise InputError(name, f"a list of numbers in {'(' if lo_open else '['}{lo}, {hi}"
                         f"{')' if hi_open else ']'}", v) from None
    for x in vals:
        if not (math.isfinite(x) and (x > lo if lo_open else x >= lo) and (x < hi if hi_open else x <= hi)):
            raise InputError(name, f"numbers in {'(' if lo_open else '['}{lo}, {hi}"
                             f"{')' if hi_open else ']'}", x)
    return vals


def _check(p):
    if not isinstance(p.name, str) or not p.name:
        raise InputError("name", "a non-empty string", p.name)
    if p.scheme not in SCHEMES:
        raise InputError("scheme", " or ".join(SCHEMES), p.scheme)
    for k, v in SCHEME_DEFAULTS[p.scheme].items():     # the scheme's defaults for keys not given
        if getattr(p, k) is None:
            object.__setattr__(p, k, v)
    object.__setattr__(p, "Phi", _floats("Phi", p.Phi, 0.0, 1.0))
    if not p.Phi:
        raise InputError("Phi", "a non-empty list of numbers in (0, 1) (a plan maps at least one "
                         "Phi)", list(p.Phi))
    object.__setattr__(p, "lam", _floats("lam", p.lam, 0.0, math.inf))
    object.__setattr__(p, "K", _floats("K", p.K, 0.0, math.inf))
    object.__setattr__(p, "A", _floats("A", p.A, 0.0, math.inf))
    object.__setattr__(p, "bisect_Phi", _floats("bisect_Phi", p.bisect_Phi, 0.0, 1.0))
    if len(p.K) != len(p.A):
        raise InputError("K", f"as many values as A ({len(p.A)})", len(p.K))
    for name in ("lam_min", "lam_max", "l_max", "La_max", "tip_cell", "bisect_lo", "bisect_hi",
                 "bisect_tol", "bisect_lam_min", "bisect_lam_max", "plug_phib"):
        _floats(name, getattr(p, name), 0.0, math.inf)
        object.__setattr__(p, name, float(getattr(p, name)))
    if p.lam_max < p.lam_min:
        raise InputError("lam_max", f">= lam_min ({p.lam_min})", p.lam_max)
    if not p.bisect_lam_min <= p.bisect_lo < p.bisect_hi <= p.bisect_lam_max:
        raise InputError("bisect_lo", "bisect_lam_min <= bisect_lo < bisect_hi <= bisect_lam_max",
                         (p.bisect_lo, p.bisect_hi))
    if not 0.0 < p.bisect_tol < 1.0:
        raise InputError("bisect_tol", "in (0, 1) (relative width of the bracket)", p.bisect_tol)
    if not 0.0 < p.plug_phib <= 1.0:
        raise InputError("plug_phib", "in (0, 1]", p.plug_phib)
    _floats("start_Lk", p.start_Lk, 1.0 / 32.0, math.inf)
    object.__setattr__(p, "start_Lk", float(p.start_Lk))
    if p.l_max <= 1.0:
        raise InputError("l_max", "> 1 (l/l0 at the end of a ray)", p.l_max)
    _floats("tip_ratio", p.tip_ratio, 1.0, 3.0, hi_open=False)
    object.__setattr__(p, "tip_ratio", float(p.tip_ratio))
    for name, lo, hi in (("lam_num", 1, 10_000), ("n", 4, 2000), ("positions", 2, 100_000),
                         ("bisect_points", 1, 16), ("subcells", 1, 256), ("n_tip", 0, None)):
        hi = n_tip_max(p.n, p.tip_ratio) if hi is None else hi   # n is checked by now
        v = getattr(p, name)
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            raise InputError(name, f"an integer in [{lo}, {hi}]", v)
    if p.inlet not in ("blocked", "printed"):
        raise InputError("inlet", "blocked or printed", p.inlet)
    if p.transport not in TRANSPORTS:
        raise InputError("transport", " or ".join(TRANSPORTS), p.transport)
    if p.blocking_at not in BLOCKING_AT:
        raise InputError("blocking_at", " or ".join(BLOCKING_AT), p.blocking_at)
    if p.transport_stepping not in TRANSPORT_STEPPING:
        raise InputError("transport_stepping", " or ".join(TRANSPORT_STEPPING),
                         p.transport_stepping)
    _floats("dx", p.dx, 0.0, 0.25, hi_open=False)
    object.__setattr__(p, "dx", float(p.dx))
    _floats("plug_length", p.plug_length, 0.0, 1.0, lo_open=False)
    object.__setattr__(p, "plug_length", float(p.plug_length))
    # the step limiters' keys: numbers here, their ranges Options' (below)
    for name, valid in LIMITER_RANGES.items():
        try:
            object.__setattr__(p, name, float(getattr(p, name)))
        except (TypeError, ValueError):
            raise InputError(name, valid, getattr(p, name)) from None
    # the scheme's own rules (transport and scheme together, blocking_at, dx a divisor of l0,
    # a deposit criterion only with plug_phib above the deposit's concentration)
    Options(scheme=p.scheme, transport=p.transport, blocking_at=p.blocking_at,
            mesh="fixed" if p.scheme == "paper" else "bounded", dx=p.dx, l_end=p.l_max,
            subcells=p.subcells, coupling=p.coupling, plug_length=p.plug_length,
            dphib_fall_max=p.dphib_fall_max, dw_thin=p.dw_thin,
            plug_phib=p.plug_phib)
    _check_leakoff(p)
    if p.scheme == "converged":          # the paper scheme's fixed elements have no grading
        _check_finest_ray(p)             # after the leak-off keys: its Options carry them


def _check_finest_ray(p):
    """The finest grading any ray of the plan gets (the longest ray: tip_cell adds tip cells as
    l grows) must be one Options accept, within the explicit transport sub-step budget
    (solver.simulate.check_substep_budget): refused here, before any worker runs it. Its
    Options are built as the run builds them (sweeps.rays.ray_options of its spec, with the
    plan's start, t_max, stop_at_arrest and plug thresholds; Phi and C do not enter them). The
    bisection's rays reach down to bisect_lam_min, so that bound counts when it bisects."""
    from sweeps.rays import ray_options, ray_spec
    lam = min(p.lams() + ((p.bisect_lam_min,) if p.bisect_Phi else ()))
    spec = ray_spec(p, lam, 0.0, p.C[-1], what="plug")
    k, l_end = spec["n_tip"], spec["l_end"]
    try:
        ray_options(spec)
    except InputError as e:
        if k == p.n_tip:
            raise
        raise InputError("n_tip", f"one whose finest ray Options accept: tip_cell = "
                         f"{p.tip_cell:g} grows it to {k} on the ray lam = {lam:g} (to l = "
                         f"{l_end:g} l0), and there {e}", p.n_tip) from None


def _check_leakoff(p):
    """The leak-off, inlet and end-rule keys (see the module docstring)."""
    C = _floats("C", p.C, 0.0, math.inf, lo_open=False)
    if not C:
        raise InputError("C", "a non-empty list of leak-off numbers >= 0", list(p.C))
    object.__setattr__(p, "C", tuple(sorted(set(C))))
    for name in ("plug_entry_max", "plug_tip_min"):
        _floats(name, getattr(p, name), 0.0, 1.0, lo_open=False, hi_open=False)
        object.__setattr__(p, name, float(getattr(p, name)))
    if p.plug_tip_min < p.plug_entry_max:
        raise InputError("plug_tip_min", f"in [plug_entry_max = {p.plug_entry_max:g}, 1]",
                         p.plug_tip_min)
    if p.start not in STARTS:
        raise InputError("start", " or ".join(STARTS), p.start)
    if p.fluid_inlet not in INLETS:
        raise InputError("fluid_inlet", " or ".join(INLETS), p.fluid_inlet)
    if p.fluid_inlet == "rate":
        _floats("Qr", p.Qr, 0.0, math.inf)
    elif not (isinstance(p.Qr, (int, float)) and p.Qr == 0):
        raise InputError("Qr", "0 (left out) with fluid_inlet = pressure (a rate number is "
                         "for the rate inlet)", p.Qr)
    object.__setattr__(p, "Qr", float(p.Qr))
    if isinstance(p.Qn, bool) or not isinstance(p.Qn, (int, float)) or not p.Qn > 0:
        raise InputError("Qn", "> 0 (the pump number Qmax/K0^4; inf: no pump limit)", p.Qn)
    if p.Qn != math.inf and p.fluid_inlet != "pressure":
        raise InputError("Qn", "inf (left out) with fluid_inlet = rate (a pump limit is for "
                         "the pressure inlet; the rate inlet already fixes the inflow)", p.Qn)
    object.__setattr__(p, "Qn", float(p.Qn))
    if isinstance(p.t_max, bool) or not isinstance(p.t_max, (int, float)) or not p.t_max > 0:
        raise InputError("t_max", "> 0 (in T*; inf: no time limit)", p.t_max)
    object.__setattr__(p, "t_max", float(p.t_max))
    if not isinstance(p.stop_at_arrest, bool):
        raise InputError("stop_at_arrest", "true or false", p.stop_at_arrest)
    below = p.bisect_below if isinstance(p.bisect_below, (list, tuple)) else (p.bisect_below,)
    if not below or any(k not in BISECT_KINDS for k in below) or set(below) == set(BISECT_KINDS):
        raise InputError("bisect_below", "a non-empty list of kinds among " +
                         ", ".join(BISECT_KINDS) + ", not all of them", list(below))
    object.__setattr__(p, "bisect_below", tuple(k for k in BISECT_KINDS if k in below))


FIELDS = {f.name: f for f in fields(Plan)}


def parse_override(text):
    """`key=value` with a TOML value -> (key, value)."""
    if "=" not in text:
        raise InputError("override", "key=value (a plan key and a TOML value)", text)
    key, raw = (s.strip() for s in text.split("=", 1))
    if key not in FIELDS:
        raise InputError("override", "one of the plan keys: " + ", ".join(FIELDS), key)
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw                      # a bare word: a string (e.g. inlet=printed)
    return key, value


def load(path=None, overrides=()):
    """The plan of a TOML file (None: the defaults) with `key=value` overrides applied."""
    data = {}
    if path is not None:
        try:
            with open(path, "rb") as f:
                data = tomllib.load(f)
        except (FileNotFoundError, IsADirectoryError, NotADirectoryError, PermissionError):
            raise InputError("plan", "an existing, readable TOML file (not a directory)",
                             str(path)) from None
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
            raise InputError("plan", f"valid TOML ({e})", str(path)) from None
        data = data.get("plan", data)
        unknown = sorted(set(data) - set(FIELDS))
        if unknown:
            raise InputError(unknown[0], "a plan key (" + ", ".join(FIELDS) + ")", data[unknown[0]])
    for text in overrides:
        k, v = parse_override(text)
        data[k] = v
    for k, v in list(data.items()):
        if isinstance(v, list):
            data[k] = tuple(v)
    try:
        return Plan(**data)
    except TypeError as e:
        raise InputError("plan", "keys of the right kind", str(e)) from None
