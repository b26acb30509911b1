"""The time loop: step control, propagation and arrest, stop rules, and the result record.

`simulate(params, options)` is the one entry point the CLI and the sweeps share. It works in the
units of solver/__init__; `Result.si(phys)` converts its series back to SI.
"""
import math
import time
from functools import lru_cache
from dataclasses import dataclass, field

import numpy as np

from . import flow
from .leakoff import FrontHistory, losses_from_prefixes, withheld
from .elasticity import (_gauss_legendre, blend_columns, griffith_cell_means, influence_matrix,
                         influence_matrix_power, power_cell_means, stress_intensity)
from .params import K_STATIC, Dimensionless, InputError, Physical, positive
from .rheology import Qp, blocking
from .subgrid import (cell_sums, flow_phib, refine_cells, share_losses, sub_coefficients,
                      sub_faces, sub_openings, sub_step, uniform_offsets)
from .transport import (DQP_MAX, FLUX_CODES, PHIB_STAR, element_coefficients, face_coefficients,
                        deposit_shares, pile_summary, transport_step)
from .transport_implicit import transport_implicit
from .tip import viscous_fraction
from . import tip_leakoff

SUCCESS = 0          # reached the requested end (t_end or l_end)
STATIC = 1           # O-regime: K0 >= 4 sqrt 2, Griffith solution returned without stepping
MAX_STEPS = 2        # step budget exhausted before the end was reached
FAILED = -1          # the implicit step could not be converged (dt collapsed)
N_MAX = 2000         # the most cells of the bounded mesh, or initial elements of the fixed one
DEPOSIT_PHIB = 0.9   # a cell starts to count in the deposit's packed length (Options.plug_length)

MESHES = ("bounded", "fixed")
STARTS = ("closed", "griffith")
TRANSPORTS = tuple(FLUX_CODES)          # "godunov", "donor", "paper"
BLOCKING_AT = ("face", "upwind", "element")
SCHEMES = ("converged", "paper")
# The paper scheme (§4), all at once: the paper's fixed elements of 0.01 m on its l0 = 0.1 m
# (dx = 0.1 l0; the only element sizes the paper states are fig. 6's 0.02 / 0.01 / 0.005 m,
# table 5 and figs. 11-14 state none), one element per implicit step with dt the unknown, the
# crack closed when the wellbore is pressurised, the printed flux rule (solver.transport.
# paper_flux) with each element's own B, explicit CFL sub-steps, a plug at phibar = 1.
PAPER = dict(scheme="paper", mesh="fixed", dx=0.1, start="closed", transport="paper",
             blocking_at="element", plug_phib=1.0)
TRANSPORT_STEPPING = ("implicit", "explicit")
# the sub-cells' particle flux coefficient kappa at the step's start ("split", first order) or
# at the mean of the start and a predictor's end ("midpoint"): Options.coupling
COUPLINGS = ("split", "midpoint")
# Options.subcells_empty: a fluid cell gets its full sub-cells once particles are this many
# fluid cells away (the front moves a few sub-cells per step: dphib_max bounds their change)
REFINE_MARGIN = 2
IMPLICIT_TRANSPORTS = ("godunov", "muscl")    # the fluxes with a backward-Euler update
IMPLICIT_MAX_NEWTON = 30     # Newton iterations of one backward-Euler transport piece before
IMPLICIT_MIN_FRACTION = 1.0 / 1024   # it is split; below this fraction of dt: explicit
IMPLICIT_EXPLICIT_UPTO = 4   # a step the explicit kernel does in <= 4 CFL sub-steps stays
                             # explicit (a Newton solve costs ~4-5 residual evaluations)


# the valid ranges of the step limiters' keys, as Options and a plan (sweeps.plan) state them
LIMITER_RANGES = {"dphib_fall_max": ">= 0 (0: dphib_max on falls too; inf: falls unlimited)",
                  "dw_thin": "in [0, 1) (a share of the widest cell's opening)"}


@dataclass(frozen=True)
class Options:
    """Numerical and stopping controls (dimensionless: lengths in l0, times in T*).

    mesh="bounded": n cells uniform on xi = x/l (plus n_tip cells shrinking geometrically by
    tip_ratio toward the front), elasticity computed once; "fixed": the paper's cells of size
    dx, one cell added per propagating step (dt is then the unknown).
    growth: target relative growth dl/l per step (bounded mesh); dw_max: target largest relative
    change of a cell opening per step; dphib_max: target largest change of a cell's phibar per
    step (phibar is frozen over the fluid step, eq. 4.1; a slurry that dehydrates in a crack
    at rest changes it fast while w hardly moves).
    start="closed": the crack of length l0 is closed (opening
    closed_eps times the Griffith one) when the wellbore is pressurised at t = 0 (the paper's
    start); "griffith": uniformly pressurised at t = 0.
    inlet_blocking: the injected particle flux is Phi q^s times B(w(0)/a) (held in the wellbore
    until the mouth is wider than 6a), else Phi q^s as eq. 2.12 is printed.
    stop_at_plug: end the run at the plug (a caller that needs only the plug kind).
    profile_times: times (in T*) at which the profiles x, w, p, phibar are kept (steps are cut
    to land on them); none are kept otherwise.
    blocking_at: "face" (default): the blocking function B is evaluated at each face's opening;
    "upwind": at the upwind cell's opening (the paper's rule 4.2 read literally; see
    solver.transport.face_coefficients).
    transport: "godunov" (default, bounded by construction), "donor" (the paper's upwind rule
    read literally, a diagnostic; see solver.transport.transport_step), "muscl" (the Godunov
    flux between minmod-reconstructed face states, second order on smooth data; on particle
    sub-cells the flux at which plug times converge, README "Particle sub-cells";
    solver.transport.muscl_states, solver.muscl_implicit) or "paper" (the paper's printed flux
    rule, solver.transport.paper_flux; only with scheme="paper").
    blocking_at="element" (paper flux only): each of the face's two elements with its own B.
    scheme: "converged" (default; our converged model) or "paper", a label carried by every
    output: the paper's scheme as §4 describes it, a diagnostic. `Options.paper(**overrides)`
    (or `scheme_options("paper", ...)`) expands the preset PAPER; scheme="paper" requires
    transport="paper" and transport="paper" requires scheme="paper".
    transport_stepping: "auto" (default): "implicit" for the Godunov flux, "explicit" for the
    others. "implicit": one backward-Euler transport update per fluid step, monotone at any
    Courant number for the Godunov flux (solver.transport_implicit), bounded for the MUSCL one
    (solver.muscl_implicit: backward Euler preserves the bounds of any spatial operator that
    keeps them under forward Euler), except in steps that
    the explicit kernel covers in <= IMPLICIT_EXPLICIT_UPTO sub-steps (with the fluid step
    limited by dphib_max; without that limit backward Euler moved table2-screenout's plug
    from 12.1 s, explicit, to 20.5 s; with it 16.7 / 12.3 s, on a stick-slip whose jamming
    cycle is ill-conditioned, README "Second-order transport on the sub-cells"); "explicit": CFL
    sub-steps (solver.transport.transport_step, work ~ 1/(smallest cell)); with MUSCL of only
    the cells the particles can reach in the step (solver.transport.reach_substeps; the
    Godunov kernel keeps the whole crack's count, which its implicit update shares). The
    donor and paper fluxes always step explicitly (Options sets "explicit" for them: they
    have no implicit update).
    cfl: Courant number of the explicit particle sub-steps. plug_phib: the concentration at
    which a cell counts as jammed (the paper's plug is phibar = 1, §2.2; reached only
    asymptotically, hence a value just below 1; see `Result.plug`).
    plug_entry_max, plug_tip_min: a plug at x_plug/l below plug_entry_max is an entry plug,
    above plug_tip_min a tip plug, in between a mid plug (`Result.plug`).
    plug_length: 0 (the default) keeps the jammed cell as the plug; > 0 replaces it by a
    criterion on the deposit's size, for comparison (README, "How fast a jammed cell can
    converge at all"): the plug forms when the packed length sum_i dx_i clip((phibar_i -
    DEPOSIT_PHIB) / (plug_phib - DEPOSIT_PHIB), 0, 1), a cell counting in full from plug_phib,
    reaches plug_length l (a fraction of the wing); x_plug is the deposit's centroid. It grows
    from zero with a non-zero rate, so it is crossed with a non-zero slope, where the largest
    phibar creeps up to plug_phib along the slow tail Q^p(phibar) -> 0.
    subcells: particle sub-cells per fluid cell (bounded mesh; solver.subgrid): the transport
    and the jammed cell on k equal parts of every cell, the fluid on the cells (default 1).
    chord: keep the last step's inverse Jacobian while it still contracts the residual
    (solver.flow.newton_solve, chord iterations): the same converged step to the Newton
    tolerance at a fraction of the dense solves. Used on the bounded mesh with particles only:
    the fixed mesh is a new one at every advance, and a clean fluid's Newton converges in about
    one iteration per step (table 4: 1.1), which a chord cannot beat. False: a fresh Jacobian
    per iteration.
    stop_at_arrest: end the run at the first arrest that follows a plug or that leak-off
    causes (a caller that needs the outcome, not the relaxation after it).
    dphib_sub_max: 0 (default): dphib_max limits the change of every transport cell's phibar
    (the sub-cells' with subcells > 1); > 0: dphib_max limits the change of the concentration
    the fluid sees (the cells' subgrid.flow_phib) and dphib_sub_max that of the sub-cells, for
    the study of what the sub-cell limit buys (README "Time steps of the transport"; with
    subcells = 1 the two are the same).
    dphib_fall_max: 0 (default): dphib_max limits a fall of a transport cell's phibar as it
    limits a rise; > 0 (inf allowed): the largest fall per step instead (the rises keep
    dphib_max). Why a fall may be looser: on the propagating leak-off rays 75-96 % of the steps
    were set by the rear edge of the tip pile (phibar 0.95 to 0.25 within one sub-cell)
    sweeping tipward over the sub-cells, each sub-cell's fall taking 70 steps of 0.01, while
    the plug is a rise to plug_phib (README "Time steps of the transport").
    dw_thin: with leak-off, the opening change the step limiter dw_max reads is relative to
    max(w, dw_thin x the widest w) (solver.flow.step_changes; default flow.DW_THIN = 1e-3):
    a cell that leak-off drains towards its floor holds little of the crack's fluid, and its
    relative change would otherwise set the step (README "Time steps of the transport").
    explicit_upto: with implicit transport stepping, a step that the explicit kernel covers in
    at most this many CFL sub-steps is left to it (IMPLICIT_EXPLICIT_UPTO, the default); 0:
    every step implicit.
    coupling: on the particle sub-cells (subcells > 1) the particle flux coefficient kappa =
    B q^s / (phi_m Qhat^s(phibar)) (subgrid.sub_coefficients) depends on the sub-cells'
    phibar. "split" (the default) takes phibar at the step's start, so the flux kappa Q^p(phibar)
    pairs the start's Qhat^s with the end's Q^p: first order in the step, and the plug times'
    step error (0.5-5 % at the plan's step) follows the phibar limit dphib_max. "midpoint" runs
    a predictor transport from the same start, takes kappa at the mean of the start's phibar and
    the predictor's end, and transports again: twice the transport work per step, the plug
    times' step error 0.03-0.6 % at the same step on 7 of 9 plan rays (README "Time steps of
    the transport").
    subcells_empty: 0 (default): every fluid cell has `subcells` sub-cells. > 0 (a divisor of
    subcells): a fluid cell that has not yet been within REFINE_MARGIN cells of one holding
    particles has only this many; it is cut into `subcells` (subgrid.refine_cells:
    conservative, phibar kept) at the end of the step that brings particles that near, and
    stays so. Sub-cells carry only the particles, so (the front moves a few sub-cells per
    step, never REFINE_MARGIN cells) the run is the uniform one, bit for bit with
    explicit_upto = 0 (tested), while the cells the particles never reach cost a fraction.
    The CFL sub-steps are counted over every sub-cell, empty ones too: with explicit_upto > 0
    a few cheap steps may therefore go to the other kernel, and explicit transport stepping
    (every step counted so) is refused.
    """
    mesh: str = "bounded"
    n: int = 48
    n_tip: int = 0
    tip_ratio: float = 1.5
    dx: float = 0.1
    growth: float = 0.002
    dw_max: float = 0.05
    dphib_max: float = 0.01
    start: str = "closed"
    closed_eps: float = 1e-3
    t_end: float = math.inf
    l_end: float = math.inf
    max_steps: int = 200_000
    newton_tol: float = 1e-11
    max_newton: int = 40
    chord: bool = True
    inlet_blocking: bool = True
    stop_at_plug: bool = False
    profile_times: tuple = ()
    blocking_at: str = "face"
    transport: str = "godunov"
    transport_stepping: str = "auto"
    cfl: float = 0.5
    plug_phib: float = 0.99
    plug_entry_max: float = 1.0 / 3.0
    plug_tip_min: float = 2.0 / 3.0
    plug_length: float = 0.0
    stop_at_arrest: bool = False
    scheme: str = "converged"
    subcells: int = 1
    dphib_sub_max: float = 0.0
    dphib_fall_max: float = 0.0
    dw_thin: float = flow.DW_THIN
    explicit_upto: int = IMPLICIT_EXPLICIT_UPTO
    coupling: str = "split"
    subcells_empty: int = 0

    @classmethod
    def paper(cls, **overrides):
        """The paper scheme's Options (the preset PAPER), with overrides (e.g. dx, l_end,
        inlet_blocking, blocking_at="face" for one B per face)."""
        return cls(**{**PAPER, **overrides})

    def __post_init__(self):
        if self.scheme not in SCHEMES:
            raise InputError("scheme", " or ".join(SCHEMES), self.scheme)
        if (self.scheme == "paper") != (self.transport == "paper"):
            raise InputError("scheme", "paper exactly when transport is paper (use "
                             "Options.paper() for the paper scheme)",
                             f"{self.scheme} with transport {self.transport}")
        if self.transport_stepping == "auto":   # the Godunov flux implicit, the others explicit
            object.__setattr__(self, "transport_stepping",
                               "implicit" if self.transport == "godunov" else "explicit")
        elif self.transport not in IMPLICIT_TRANSPORTS:   # no implicit update of their own
            object.__setattr__(self, "transport_stepping", "explicit")
        if self.blocking_at == "element" and self.transport != "paper":
            raise InputError("blocking_at", "face or upwind unless transport is paper",
                             self.blocking_at)
        if self.mesh not in MESHES:
            raise InputError("mesh", "one of " + ", ".join(MESHES), self.mesh)
        if self.start not in STARTS:
            raise InputError("start", "one of " + ", ".join(STARTS), self.start)
        if not (isinstance(self.n, (int, np.integer)) and 4 <= self.n <= N_MAX):
            raise InputError("n", f"an integer in [4, {N_MAX}] (the elasticity matrix is dense: "
                             f"n = {N_MAX} takes 32 MB)", self.n)
        if not (math.isfinite(self.tip_ratio) and 1.0 <= self.tip_ratio <= 3.0):
            raise InputError("tip_ratio", "in [1, 3]", self.tip_ratio)
        k_max = n_tip_max(self.n, self.tip_ratio)
        if not (isinstance(self.n_tip, (int, np.integer)) and 0 <= self.n_tip <= k_max):
            raise InputError("n_tip", f"an integer in [0, {k_max}] for n = {self.n} (the "
                             f"smallest tip cell must stay >= {SMALLEST_CELL:g} of l)", self.n_tip)
        if not 0.0 < self.cfl <= 1.0:           # before the sub-step budget, which uses it
            raise InputError("cfl", "in (0, 1]", self.cfl)
        if not (isinstance(self.subcells, (int, np.integer)) and 1 <= self.subcells <= 256):
            raise InputError("subcells", "an integer in [1, 256]", self.subcells)
        if self.subcells > 1 and (self.mesh != "bounded" or self.blocking_at != "face"):
            raise InputError("subcells", "1 unless mesh is bounded and blocking_at is face "
                             "(sub-cells refine the converged model's transport)", self.subcells)
        check_substep_budget(self)
        positive("dx", self.dx)
        if self.mesh == "fixed" and abs(round(1.0 / self.dx) * self.dx - 1.0) > 1e-9:
            raise InputError("dx", "a divisor of l0 (l0/dx an integer)", self.dx)
        if self.mesh == "fixed" and round(1.0 / self.dx) < 4:
            raise InputError("dx", "at most l0/4 (four elements on the initial crack)", self.dx)
        if self.mesh == "fixed" and round(1.0 / self.dx) > N_MAX:
            raise InputError("dx", f"at least l0/{N_MAX} (at most {N_MAX} elements on the "
                             "initial crack: the elasticity matrix is dense)", self.dx)
        positive("growth", self.growth)
        positive("dw_max", self.dw_max)
        positive("dphib_max", self.dphib_max)
        if not (math.isfinite(self.dphib_sub_max) and self.dphib_sub_max >= 0.0):
            raise InputError("dphib_sub_max", ">= 0 and finite (0: dphib_max on the sub-cells)",
                             self.dphib_sub_max)
        if not (self.dphib_fall_max >= 0.0):            # also refuses NaN; inf: falls unlimited
            raise InputError("dphib_fall_max", LIMITER_RANGES["dphib_fall_max"],
                             self.dphib_fall_max)
        if not (0.0 <= self.dw_thin < 1.0):             # also refuses NaN
            raise InputError("dw_thin", LIMITER_RANGES["dw_thin"], self.dw_thin)
        if not (isinstance(self.explicit_upto, (int, np.integer)) and self.explicit_upto >= 0):
            raise InputError("explicit_upto", "an integer >= 0", self.explicit_upto)
        if self.coupling not in COUPLINGS:
            raise InputError("coupling", " or ".join(COUPLINGS), self.coupling)
        if self.subcells_empty != 0 and not (
                isinstance(self.subcells_empty, (int, np.integer)) and self.subcells > 1
                and 1 <= self.subcells_empty < self.subcells
                and self.subcells % self.subcells_empty == 0
                and self.transport_stepping == "implicit"):
            raise InputError("subcells_empty", "0 (every cell at subcells), or a divisor of "
                             f"subcells = {self.subcells} below it, with subcells > 1 and "
                             "implicit transport stepping", self.subcells_empty)
        if self.coupling == "midpoint" and self.subcells == 1:
            raise InputError("coupling", "split unless subcells > 1 (with one sub-cell kappa "
                             "does not depend on phibar: nothing lags)", self.coupling)
        if any(not (math.isfinite(float(t)) and t >= 0) for t in self.profile_times):
            raise InputError("profile_times", "finite times >= 0", self.profile_times)
        if self.transport not in TRANSPORTS:
            raise InputError("transport", " or ".join(TRANSPORTS), self.transport)
        if self.transport_stepping not in TRANSPORT_STEPPING:
            raise InputError("transport_stepping", " or ".join(TRANSPORT_STEPPING),
                             self.transport_stepping)
        if self.blocking_at not in BLOCKING_AT:
            raise InputError("blocking_at", " or ".join(BLOCKING_AT), self.blocking_at)
        if not 0.0 < self.plug_phib <= 1.0:
            raise InputError("plug_phib", "in (0, 1]", self.plug_phib)
        if not 0.0 <= self.plug_length < 1.0:
            raise InputError("plug_length", "in [0, 1) (a fraction of the wing; 0: a jammed cell)",
                             self.plug_length)
        if self.plug_length > 0.0 and not self.plug_phib > DEPOSIT_PHIB:
            raise InputError("plug_phib", f"in ({DEPOSIT_PHIB:g}, 1] with plug_length > 0",
                             self.plug_phib)
        if not 0.0 <= self.plug_entry_max <= 1.0:
            raise InputError("plug_entry_max", "in [0, 1]", self.plug_entry_max)
        if not self.plug_entry_max <= self.plug_tip_min <= 1.0:
            raise InputError("plug_tip_min", f"in [plug_entry_max = {self.plug_entry_max:g}, 1]",
                             self.plug_tip_min)
        for name in ("t_end", "l_end"):
            v = getattr(self, name)
            if not (v > 0):
                raise InputError(name, "> 0", v)
        if math.isinf(self.t_end) and math.isinf(self.l_end):
            raise InputError("t_end", "finite, or l_end finite", self.t_end)


def scheme_options(scheme="converged", **overrides):
    """Options of a named scheme: "converged" (Options' defaults) or "paper" (the preset PAPER,
    `Options.paper`); overrides replace any field. InputError naming `scheme` otherwise."""
    if scheme not in SCHEMES:
        raise InputError("scheme", " or ".join(SCHEMES), scheme)
    return Options.paper(**overrides) if scheme == "paper" else Options(**overrides)


@dataclass
class Result:
    """What a run returns, in the solver's dimensionless units (see solver/__init__).

    status: SUCCESS, STATIC, MAX_STEPS or FAILED; message says why it stopped.
    Series (one value per recorded state): t (in T*), l (in l0), w0 (full opening at x = 0,
    in P_w l0/E'), p0 (net pressure at x = 0, in P_w), q0 (total inlet rate into both wings,
    in P_w^4 l0^2/(E'^3 mu')), K (tip stress intensity K_I/K_Ic * K0), propagating flag.
    Profiles at the end: x (cell centres), w (cell mean openings), p.
    """
    status: int
    message: str
    params: Dimensionless
    options: Options
    t: np.ndarray
    l: np.ndarray
    w0: np.ndarray
    p0: np.ndarray
    q0: np.ndarray
    K: np.ndarray
    propagating: np.ndarray
    x: np.ndarray
    w: np.ndarray
    p: np.ndarray
    volume: float
    injected: float
    n_steps: int
    n_newton: int
    wall_s: float
    events: list = field(default_factory=list)
    lp: np.ndarray = None
    phib_peak: np.ndarray = None    # series: the largest cell phibar at each recorded state
    phib_peak_xi: np.ndarray = None  # series: x/l of that cell's centre
    packed_length: np.ndarray = None  # series: the deposit's packed length / l (Options.plug_length)
    phib: np.ndarray = None
    phib_sub: np.ndarray = None     # final phibar of the transport's own cells: the particle
                                    # sub-cells (Options.subcells > 1; fewer where none came
                                    # with subcells_empty), else the cells' phib
    particles_in: float = 0.0
    particles_injected: float = 0.0
    phib_max: float = 0.0
    substeps: int = 0       # transport updates: explicit CFL sub-steps and backward-Euler
                            # pieces of the implicit transport (one per step unless split)
    transport_work: int = 0  # cells x flux (explicit) or residual (implicit) evaluations
    transport_fallbacks: int = 0  # explicit sub-steps finishing implicit transport pieces that
                                  # Newton could not converge (expected 0)
    profiles: list = field(default_factory=list)
    fallbacks: int = 0      # fixed mesh: steps in which the one-element advance failed and the
                            # front was held for one frozen step (counted, not an arrest)
    leaked: float = 0.0     # fluid lost to leak-off, both wings (solver.leakoff)
    volume0: float = 0.0    # the initial crack's fluid volume, both wings
    floor_source: float = 0.0   # fluid the floor rule added where a closing tip pushed the
                                # last fluid out of a dried cell (solver.flow; both wings)
    leak_withheld: float = 0.0  # Carter's volume the floor rule kept in cells at their floor
                                # (solver.leakoff.withheld; both wings): leaked - floor_source
                                # + leak_withheld is Carter's law over the front path

    def event(self, kind):
        """The first event of a kind ("entry", "plug", "arrest", "propagation"), or None."""
        return next((e for e in self.events if e["kind"] == kind), None)

    @property
    def plug(self):
        """'entry', 'mid', 'tip' or 'none'. The plug forms when, after particles entered, either
        a cell jams (phibar >= plug_phib; the paper's plug is phibar = 1, §2.2) or, without
        leak-off, the fracture arrests (K_I < K_Ic, which under a constant inlet pressure and no
        leak-off only a plug can cause, §6.2); its place x is the most concentrated cell: entry
        if x/l < plug_entry_max, tip if x/l > plug_tip_min, mid in between."""
        e = self.event("plug")
        return e["where"] if e else "none"

    def near_jam(self, band=0.01):
        """How the plug was approached: (t, releases), t the first recorded time the largest cell
        phibar came within `band` of plug_phib, releases how often it fell back below that before
        the plug (or the run's end); (None, 0) if it never came that close. A plug reached long
        after t, or after releases, is the crossing of a slowly creeping or stick-slipping pile:
        ill-conditioned (README, "Leak-off: plugs that are physical")."""
        if self.phib_peak is None or self.phib_peak.size == 0:
            return None, 0
        near = self.phib_peak >= self.options.plug_phib - band
        plug = self.event("plug")
        if plug is not None:
            near = near[self.t <= plug["t"]]
        if not near.any():
            return None, 0
        first = int(np.argmax(near))
        releases = int(np.sum(near[first:-1] & ~near[first + 1:]))
        return float(self.t[first]), releases

    @property
    def outcome(self):
        """'plug' (a plug formed), 'leakoff_arrest' (the run ends with its front stopped and no
        jammed cell because leak-off took the fluid: not a plug) or 'none'."""
        if self.event("plug"):
            return "plug"
        a = self.final_arrest
        return "leakoff_arrest" if a is not None and a.get("cause") == "leakoff" else "none"

    @property
    def final_arrest(self):
        """The arrest the run ends in (the last one with no propagation after it), or None: an
        early arrest can be transient (leak-off drains a crack near its threshold, which then
        refills and propagates again)."""
        last = None
        for e in self.events:
            if e["kind"] == "arrest":
                last = e
            elif e["kind"] == "propagation":
                last = None
        return last

    @property
    def efficiency(self):
        """Fluid in the fracture / all fluid that entered it (the initial crack's included, so
        that an open start that leak-off drains reads in [0, 1]); 1 without leak-off. Stored
        exceeds entered only by the volume balance's round-off (mass_error, ~1e-13), which is
        not reported as an efficiency above 1; a larger excess would be a balance error and is
        left visible."""
        total = self.injected + self.volume0
        e = (self.volume + self.volume0) / total if total > 0.0 else 1.0
        return 1.0 if 1.0 < e <= 1.0 + 1e-9 else e

    @property
    def particle_mass_error(self):
        """|particles in the fracture - particles injected| / injected (0 when none entered)."""
        if self.particles_injected <= 0.0:
            return abs(self.particles_in)
        return abs(self.particles_in - self.particles_injected) / self.particles_injected

    @property
    def success(self):
        return self.status in (SUCCESS, STATIC)

    @property
    def regime(self):
        """O (static), H (no particle entered), S (particles in from the start), H-S."""
        if self.status == STATIC:
            return "O"
        e = self.event("entry")
        if e is None:
            return "H"
        return "S" if e["t"] <= self.t[1] else "H-S"

    @property
    def mass_error(self):
        """|stored + leaked - injected - floor_source| relative to the largest of the terms (both
        wings; floor_source is reported apart, see Result.floor_source;
        stored counts from the start, so it is negative where leak-off drains the initial
        crack faster than the inlet feeds it)."""
        scale = max(abs(self.injected), abs(self.leaked), abs(self.volume), 1e-300)
        return abs(self.volume + self.leaked - self.injected - self.floor_source) / scale


def load_kernels():
    """Compile or load from numba's cache every kernel a particle-laden run uses (a tiny run),
    so that timings and workers start warm."""
    simulate(Dimensionless(K0=5.0, A0=10.0, Phi=0.2), Options(n=8, l_end=1.05))


def _griffith_means(xi_f, l):
    """Cell means of the uniformly pressurised opening w = 4 sqrt(l^2 - x^2) (eq. 6.1, p = 1)."""
    return 4.0 * l * griffith_cell_means(xi_f)


def _static_result(prm, opt, t0):
    xi_f = np.linspace(0.0, 1.0, opt.n + 1)
    w = _griffith_means(xi_f, 1.0)
    x = 0.5 * (xi_f[1:] + xi_f[:-1])
    one = np.ones(1)
    return Result(STATIC, f"O-regime: K0 = {prm.K0:.4g} >= 4 sqrt 2, the crack cannot propagate; "
                  "Griffith solution (eqs. 6.1-6.2)", prm, opt, t=np.zeros(1), l=one.copy(),
                  w0=4.0 * one, p0=one.copy(), q0=np.zeros(1), K=np.array([K_STATIC]),
                  propagating=np.zeros(1, bool), x=x, w=w, p=np.ones(opt.n),
                  volume=2.0 * np.pi, injected=2.0 * np.pi, n_steps=0, n_newton=0,
                  wall_s=time.perf_counter() - t0,
                  events=[dict(kind="static", t=0.0, l=1.0)])


SMALLEST_CELL = 1e-9      # of l: below it the influence matrix degenerates (cond ~1e10, then 1/0)


def n_tip_max(n, ratio=1.5):
    """The most tip-graded cells whose smallest stays >= SMALLEST_CELL of l (about 40 at the
    default ratio 1.5)."""
    if ratio <= 1.0:
        return 200
    # smallest = ratio^-k / (n + sum_j ratio^-j) >= SMALLEST_CELL
    k = 0
    while k < 200:
        q = ratio ** -(k + 1.0)
        if q / (n + (1.0 - q) / (ratio - 1.0)) < SMALLEST_CELL:
            break
        k += 1
    return k


# The explicit particle transport takes CFL sub-steps inside every implicit step, as many as
# the smallest cell needs: a fine tip grading costs sub-steps, not implicit steps. Measured on
# table 5's entry ray (lam = 2.5, Phi = 0.2, Griffith start) to l = 2000 l0 (200 m, the length
# of the cube's rays), cfl = 0.5, 3813 implicit steps at every resolution (`phasemap bench
# --substeps` prints this table again with the estimate beside it; 2 cores shared with other jobs):
#   n + n_tip      12+4  24+4  24+8  48+8  96+8 12+12 24+12  24+16  48+16   24+20   12+22    24+26
#   l / smallest     69   130   664  1279  2510  1814  3371  17076  32840   86455  104744   984800
#   sub-steps      3197  5853 22858 34326 61668 41705 64416 256409 489318 1276122 1542945 14212332
#   wall s         0.22  0.42  0.38  1.00  4.33  0.50  1.08   1.60   2.48    6.16    5.64     97.6
# Fine gradings: one CFL time of the smallest cell per sub-step, so the count grows like
# l / smallest (exponent 0.99 from 24+20 to 24+26); coarse ones: the uniform cells' own limit,
# growing with n. sub-steps = 15.6 l/smallest + 230 n fits all twelve within 31 %, and those
# with l/smallest >= 17000 (where the budget bites) within 9 %.
SUBSTEPS_PER_TIP, SUBSTEPS_PER_CELL = 15.6, 230.0
# At most 3e7 sub-steps: ~3.5 min at the ~7 us each measured for 24+26 (50 cells), more with
# more cells. A grading beyond it runs for tens of minutes to hours (96 + 32 at ratio 1.5:
# ~7e8, which did not finish in 11 minutes). The finest ray of the default plan needs ~4e5.
SUBSTEP_BUDGET = 3e7


def transport_substeps(n, n_tip=0, ratio=1.5, cfl=0.5):
    """Estimated explicit transport sub-steps of a run of table 5's ray length (2000 l0) on
    the bounded mesh of n uniform and n_tip graded cells: the calibration above, times 0.5/cfl
    (each sub-step is cfl of a CFL time)."""
    h = _cell_widths(n, n_tip, ratio)
    return (SUBSTEPS_PER_TIP * h.sum() / h[-1] + SUBSTEPS_PER_CELL * n) * (0.5 / cfl)


def check_substep_budget(opt):
    """Refuse (InputError naming n_tip) a bounded-mesh grading whose smallest cell would need
    more explicit transport sub-steps than SUBSTEP_BUDGET. The one place the budget is applied
    (Options, and through them sweeps.plan.Plan and the CLI), to runs whose transport steps
    explicitly: the implicit (default) godunov transport has no CFL sub-steps."""
    if opt.mesh != "bounded" or opt.transport_stepping != "explicit":
        return
    # sub-cells divide the smallest cell, and so multiply its CFL sub-steps, by subcells
    est = transport_substeps(opt.n, opt.n_tip, opt.tip_ratio, opt.cfl) * opt.subcells
    if est <= SUBSTEP_BUDGET:
        return
    if opt.subcells > 1 and est / opt.subcells <= SUBSTEP_BUDGET:
        raise InputError("subcells", f"at most {int(SUBSTEP_BUDGET // (est / opt.subcells))} "
                         f"with explicit transport stepping at n = {opt.n} + {opt.n_tip} (about "
                         f"{est:.2g} sub-steps, over the budget of {SUBSTEP_BUDGET:.0e}; the "
                         "implicit stepping has none)", opt.subcells)
    if transport_substeps(opt.n, 0, opt.tip_ratio, opt.cfl) > SUBSTEP_BUDGET:
        raise InputError("n", f"fewer cells: even ungraded, the explicit transport would need "
                         f"about {est:.2g} sub-steps, over the budget of {SUBSTEP_BUDGET:.0e}",
                         opt.n)
    k = 0
    while transport_substeps(opt.n, k + 1, opt.tip_ratio, opt.cfl) <= SUBSTEP_BUDGET:
        k += 1
    raise InputError("n_tip", f"an integer in [0, {k}] for n = {opt.n} at tip_ratio "
                     f"{opt.tip_ratio:g}, cfl {opt.cfl:g}: its smallest cell would need about "
                     f"{est:.2g} explicit transport sub-steps on a 2000 l0 ray, over the budget "
                     f"of {SUBSTEP_BUDGET:.0e} (more than a few minutes)", opt.n_tip)


def _cell_widths(n, n_tip, ratio):
    """Relative widths: n uniform cells of 1, then n_tip shrinking by `ratio` toward the front."""
    return np.concatenate([np.ones(n), ratio ** -np.arange(1.0, n_tip + 1.0)])


def tip_graded_faces(n, n_tip=0, ratio=1.5):
    """Faces on xi: n uniform cells, then n_tip cells shrinking by `ratio` toward the front, so
    that the zone behind the tip where w < 6a (a fixed physical size while l grows) stays
    resolved; n_tip = 0 is the uniform mesh."""
    h = _cell_widths(n, n_tip, ratio)
    faces = np.concatenate([[0.0], np.cumsum(h) / h.sum()])
    faces[-1] = 1.0                      # exactly: the Griffith weight sqrt(1 - xi^2) needs xi <= 1
    return faces


@lru_cache(maxsize=64)
def _viscous_matrix(key):
    """Influence matrix with the viscous-tip weight (1 - xi^2)^{2/3} in every cell (numerical
    quadrature, computed once per mesh and kept)."""
    xi_f = np.array(key)
    gx, gw = _gauss_legendre(32)
    return influence_matrix_power(xi_f, 2.0 / 3.0, 32), power_cell_means(xi_f, 2.0 / 3.0, gx, gw)


class _Mesh:
    """Cells uniform on xi in [0, 1] and everything about them that does not change with l.

    blend_tip=True (bounded mesh): each cell's opening shape is blended between the Griffith
    weight (1 - xi^2)^{1/2} and the viscous one (1 - xi^2)^{2/3} by the local exponent of the
    universal tip asymptote at the cell's distance from the front (refreshed every step from
    the last front speed), so that near-tip cells in the viscous layer carry the (l - x)^{2/3}
    shape the solution has there. Pure LEFM (V = 0) keeps the exact Griffith weight.
    """

    def __init__(self, xi_f, blend_tip=False):
        self.blend_tip = blend_tip
        self.set(np.asarray(xi_f, dtype=float))

    def set(self, xi_f):
        n = xi_f.size - 1
        self.n = n
        self.xi_f = xi_f
        self.xi_c = 0.5 * (self.xi_f[1:] + self.xi_f[:-1])
        self.dxi = np.diff(self.xi_f)
        self.C_k = influence_matrix(self.xi_f)
        self.m_k = griffith_cell_means(self.xi_f)
        if self.blend_tip:
            self.C_m, self.m_m = _viscous_matrix(tuple(xi_f))
        self.theta = np.zeros(n)
        self._apply(self.theta)
        self.Jinv = np.zeros((0, 0))    # the last solve's inverse Jacobian (chord iterations)

    def _apply(self, theta):
        self.theta = theta
        self.C = blend_columns(self.C_k, self.C_m, theta) if theta.any() else self.C_k
        # p(0) extrapolated linearly from the first two cell centres (the inlet kink is one-sided)
        x0, x1 = self.xi_c[0], self.xi_c[1]
        self.row0 = self.C[0] - (self.C[1] - self.C[0]) * x0 / (x1 - x0)
        th, th0, h = float(theta[-1]), float(theta[0]), 2.0 * float(self.dxi[-1])
        scale_k = (2.0 / 3.0) * math.sqrt(h) / self.m_k[-1]
        scale_m = (3.0 / 5.0) * h ** (2.0 / 3.0) / self.m_m[-1] if th > 0 else 0.0
        self.tip_scale = float((1.0 - th) * scale_k + th * scale_m)
        self.m0 = float((1.0 - th0) * self.m_k[0] + (th0 * self.m_m[0] if th0 > 0 else 0.0))

    def blend(self, l, V, K, Cp=0.0, T=None):
        """Refresh the cell shapes from the front speed V of the last step (with leak-off, from
        the local exponent of the leak-off asymptote: 5/8 in its leak-off layer)."""
        if not self.blend_tip:
            return
        s = l * (1.0 - self.xi_c)
        self._apply(viscous_fraction(s, V, K) if Cp == 0.0 else
                    tip_leakoff.viscous_fraction_leak(s, V, K, Cp, T))

    def stepper(self, w, l, dt, prm, opt, inlet, inlet_value, mode, phib, A, leak, packed,
                prefixes, guess=None):
        """Newton solve of one step from (w, l) on this mesh; faces scale with l. prefixes: the
        step's leak-off history increments at this dt (FrontHistory.prefixes; empty without
        leak-off), which the floor's account and the sub-cells' losses read again. guess: the
        starting iterate (w, l) (default: the old state). Returns (the solve's result, x_old,
        V_old)."""
        x_old = l * self.xi_f
        V_old = w * l * self.dxi
        w0, l0 = guess if guess is not None else (w.copy(), l)
        *out, self.Jinv = flow.newton_solve(
            w0, l0, dt, mode, self.C, self.xi_f, x_old, V_old, l, prm.K0, inlet, inlet_value,
            self.tip_scale, self.row0, phib, A, opt.newton_tol, opt.max_newton, leak, packed,
            self.Jinv, opt.chord and opt.mesh == "bounded" and A > 0.0, prefixes)
        return out, x_old, V_old


def _inflow(mesh, w, l, dt, x_old, V_old, inlet, inlet_value, phib, A, loss0):
    """Inflow per wing over a converged step (given, or what cell 0's balance leaves to it)."""
    if inlet == flow.INLET_RATE:
        return inlet_value
    return flow.inlet_flux(w, l, dt, mesh.C, mesh.xi_f, x_old, V_old, phib, A, loss0)


JAM_MECHANISMS = ("stranded", "bridging", "free")


def jam_mechanism(w_over_a):
    """What holds the particles of a jammed cell, from its opening over the particle size and the
    blocking function B (eq. 2.7): "stranded" where B = 0 (w <= 6a: the walls hold them, as in a
    crack that leak-off drains shut around the slurry it holds), "bridging" in the blocking ramp
    0 < B < 1 (6a < w < 8a: particles slowed by the walls pile up), "free" where B = 1 (w >= 8a:
    nothing holds them; the slurry jammed by concentrating, with leak-off because it lost its
    fluid)."""
    B = blocking(w_over_a)[0]
    return JAM_MECHANISMS[0] if B == 0.0 else JAM_MECHANISMS[1] if B < 1.0 else JAM_MECHANISMS[2]


class _Particles:
    """Particle state (content N per cell, solver.transport) and its per-step update."""

    def __init__(self, prm, opt, n):
        self.on = prm.has_particles
        self.A = prm.A0 if self.on else 0.0
        self.Phi = prm.Phi
        self.opt = opt
        self.N = np.zeros(n)
        self.phib = np.zeros(n)
        self.injected = 0.0
        self.substeps = 0
        self.work = 0
        self.fallbacks = 0
        self.implicit = opt.transport_stepping == "implicit"   # Options: Godunov or MUSCL
        self.phib_max = 0.0
        self.event_entry = None
        self.event_plug = None
        self.k = opt.subcells                   # particle sub-cells per fluid cell (subgrid)
        # cell i's sub-cells: off[i] ... off[i + 1] - 1 (Options.subcells_empty: fewer in the
        # cells the particles have not come near; the inlet's REFINE_MARGIN + 1 at subcells)
        self.off = uniform_offsets(n, self.k)
        if self.k > 1 and opt.subcells_empty:
            ks = np.full(n, opt.subcells_empty)
            ks[: REFINE_MARGIN + 1] = self.k
            self.off = np.concatenate((np.zeros(1, np.int64), np.cumsum(ks)))
        self.Nf = np.zeros(self.off[-1]) if self.k > 1 else self.N
        self.phf = np.zeros(self.off[-1]) if self.k > 1 else self.phib
        self.phib_flow = self.phib      # what the fluid's mobility sees (subgrid.flow_phib)
        self._geometry = (None, None, None)

    def finest(self, mesh):
        """(phibar, xi of the centres, widths in xi) of the transport's own cells: the fluid
        cells, or their sub-cells (Options.subcells); the geometry kept per mesh (the bounded
        mesh's faces never move in xi; the fixed mesh is a new one after each growth)."""
        if self._geometry[0] is not mesh:
            xi = mesh.xi_f if self.k == 1 else sub_faces(mesh.xi_f, self.off)
            self._geometry = (mesh, 0.5 * (xi[:-1] + xi[1:]), np.diff(xi))
        return self.phf, self._geometry[1], self._geometry[2]

    def plug_event(self, t, l, mesh, arrested, w):
        """The plug (Result.plug): a jammed cell, or the deposit's packed length reaching
        plug_length l when that is set (Options), or (arrested) an arrest once particles are
        inside, which the caller passes only where no leak-off could have caused it. It records
        the most concentrated (sub-)cell's opening over the particle size and what holds its
        particles there (`jam_mechanism`); w: the cells' mean openings."""
        if self.event_entry is None or self.event_plug is not None:
            return None
        phib, xi_c, _ = self.finest(mesh)
        i = int(np.argmax(phib))
        x = l * xi_c[i]
        if self.opt.plug_length > 0.0:
            share = self.packed_share(mesh)
            if share.sum() < self.opt.plug_length and not arrested:
                return None
            if share.sum() > 0.0:
                x = l * float(np.dot(share, xi_c[: share.size]) / share.sum())
            by = "deposit"
        else:
            if phib[i] < self.opt.plug_phib and not arrested:
                return None
            by = "jam"
        where = ("entry" if x < self.opt.plug_entry_max * l else
                 "tip" if x > self.opt.plug_tip_min * l else "mid")
        w_i = w[i] if self.k == 1 else sub_openings(w, mesh.xi_f, self.off)[0][i]
        self.event_plug = dict(kind="plug", t=t, l=l, x=x, where=where,
                               phib=float(phib[i]), by="arrest" if arrested else by,
                               w_over_a=float(w_i / self.A),
                               mechanism=jam_mechanism(w_i / self.A))
        return self.event_plug

    def packed_share(self, mesh):
        """Each cell's part of the deposit's packed length, as a fraction of the wing:
        dxi clip((phibar - DEPOSIT_PHIB) / (plug_phib - DEPOSIT_PHIB), 0, 1) (with a
        plug_phib <= DEPOSIT_PHIB, allowed without plug_length, a cell above DEPOSIT_PHIB
        counts in full)."""
        phib, _, dxi = self.finest(mesh)
        return deposit_shares(phib, dxi[: phib.size], DEPOSIT_PHIB,
                              max(self.opt.plug_phib - DEPOSIT_PHIB, 1e-12))

    def grow(self, n):
        """The fixed mesh added a cell at the tip: it starts empty."""
        self.N = np.append(self.N, 0.0)
        self.phib = np.append(self.phib, 0.0)
        self.Nf, self.phf = self.N, self.phib       # Options: no sub-cells on the fixed mesh
        self.phib_flow = self.phib

    def inlet_coefficient(self, q_in, w0):
        """kappa_in with kappa_in Q^p(Phi) = Phi q^s(0) (eq. 2.12), times B(w(0)/a) when the
        inlet blocks; in phibar units per wing."""
        B = blocking(w0 / self.A)[0] if self.opt.inlet_blocking else 1.0
        return B * self.Phi * q_in / Qp(self.Phi)

    def advance(self, mesh, w, l, dt, x_old, V_old, q_in, w0, loss, leak, l_old, prefixes):
        """Transport over the converged fluid step (l_old -> l, dt). prefixes: the step's
        leak-off history increments at this dt (solver.leakoff.step_prefixes), read by the
        sub-cells' losses (with leak-off)."""
        if not self.on:
            return 0.0
        kappa_in = self.inlet_coefficient(q_in, w0)
        if kappa_in == 0.0 and self.injected == 0.0:
            return 0.0                           # no particle work while every particle waits
        p = flow.pressures(mesh.C, w, l)
        if self.k > 1:
            if leak[0] > 0.0:           # the cells' losses shared by the sub-cells' exposure
                C0, t_old, X, T0, m_hist, _ = leak
                carter = losses_from_prefixes(l * sub_faces(mesh.xi_f, self.off), X, T0, m_hist,
                                              prefixes, l_old, t_old, l, dt, C0)
                loss = share_losses(carter, loss, self.off)
            else:
                loss = np.zeros(self.off[-1])
            qs, wf, swept, V_old, V_new = sub_step(w, p, l, dt, mesh.xi_f, x_old, V_old, q_in,
                                                   loss, self.phib_flow, self.A, self.off)
            kappa = sub_coefficients(qs, wf, self.phf, self.A)
            if self.opt.coupling == "midpoint":
                # kappa = B q^s / (phi_m Qhat^s(phibar)) carries the sub-cells' phibar: a
                # predictor transport from the same start gives phibar at the step's end, and
                # kappa at the mean of the two is the step's (second order in the coupling)
                pred = self._transport(self.Nf.copy(), V_old, V_new, kappa, swept, kappa_in,
                                       dt, kappa)
                self._count(pred)
                kappa = sub_coefficients(qs, wf, 0.5 * (self.phf + pred[1]), self.A)
            kappa_r = kappa
        else:
            kappa, swept = face_coefficients(w, p, l, mesh.xi_f, x_old, self.A,
                                             self.opt.blocking_at == "upwind")
            kappa_r = kappa
            if self.opt.blocking_at == "element":       # the paper flux, each element's own B
                kappa, kappa_r = element_coefficients(w, p, l, mesh.xi_f, self.A)
            V_new = w * l * mesh.dxi
        out = self._transport(self.Nf, V_old, V_new, kappa, swept, kappa_in, dt, kappa_r)
        self.Nf, self.phf, _, phmax, injected, _, _ = out
        self._count(out)
        if self.k > 1:              # the fluid cells hold their sub-cells' sums
            self.N = cell_sums(self.Nf, self.off)
            Vc = cell_sums(V_new, self.off)
            self.phib = np.where(Vc > 0.0, self.N / np.where(Vc > 0.0, Vc, 1.0), 0.0)
            self.phib_flow = flow_phib(self.phf, w, self.A, self.off)
        else:
            self.N, self.phib = self.Nf, self.phf
            self.phib_flow = self.phib
        self.injected += injected
        self.phib_max = max(self.phib_max, phmax)
        return injected

    def refine_near_particles(self, mesh, w):
        """Options.subcells_empty: cut the fluid cells within REFINE_MARGIN cells of one that
        holds particles into `subcells` sub-cells (subgrid.refine_cells: conservative, phibar
        kept), between steps; w: the cells' mean openings."""
        if (not (self.opt.subcells_empty and self.on) or self.injected == 0.0
                or self.off[-1] == self.k * self.N.size):     # none left to cut
            return
        held = self.N > 0.0
        near = held.copy()
        for d in range(1, REFINE_MARGIN + 1):
            near[d:] |= held[:-d]
            near[:-d] |= held[d:]
        cut = near & (np.diff(self.off) < self.k)
        if not cut.any():
            return
        self.Nf, self.phf, self.off = refine_cells(self.Nf, self.phf, self.off, cut, self.k, w,
                                                   mesh.xi_f)
        self._geometry = (None, None, None)
        self.phib_flow = flow_phib(self.phf, w, self.A, self.off)

    def _transport(self, N, V_old, V_new, kappa, swept, kappa_in, dt, kappa_r):
        """One transport of the contents N (overwritten) over the step: (N, phibar, updates,
        max phibar, injected, work, fallback sub-steps), implicit or explicit (Options)."""
        if self.implicit:
            return transport_implicit(N, V_old, V_new, kappa, swept, kappa_in, self.Phi, dt,
                                      PHIB_STAR, IMPLICIT_MAX_NEWTON, IMPLICIT_MIN_FRACTION,
                                      self.opt.cfl, DQP_MAX, self.opt.explicit_upto,
                                      self.opt.transport == "muscl")
        N, ph, m, phmax, injected = transport_step(
            N, V_old, V_new, kappa, swept, kappa_in, self.Phi, dt, self.opt.cfl, PHIB_STAR,
            DQP_MAX, FLUX_CODES[self.opt.transport], kappa_r)
        return N, ph, m, phmax, injected, m * N.size, 0

    def _count(self, out):
        """A transport's cost in the run's counters (a predictor's as well as the step's)."""
        self.substeps += out[2]
        self.work += out[5]
        self.fallbacks += out[6]

    def summary(self, l, mesh):
        """(l_p, the farthest (sub-)cell centre holding particles (phibar > 1e-3 Phi), 0 when
        none; the largest phibar and x/l of its centre; the packed length, the sum of
        packed_share; solver.transport.pile_summary and deposit_shares)."""
        if not self.on:
            return 0.0, 0.0, float(mesh.xi_c[0]), 0.0
        phib, xi_c, _ = self.finest(mesh)
        front, peak, peak_xi = pile_summary(phib, xi_c, 1e-3 * self.Phi)
        return l * max(front, 0.0), peak, peak_xi, float(self.packed_share(mesh).sum())


def phib_change(phib, phib_before, opt):
    """The step's change of the transport cells' phibar as the limiter dphib_max reads it: the
    largest |change|, or (Options.dphib_fall_max > 0) the largest rise and the largest fall
    weighed by dphib_max / dphib_fall_max, whichever is the larger."""
    d = phib - phib_before
    if opt.dphib_fall_max == 0.0:
        return float(np.max(np.abs(d)))
    return max(float(np.max(d)), -float(np.min(d)) * (opt.dphib_max / opt.dphib_fall_max), 0.0)


def simulate(params, options=None):
    """Simulate one fracture (§2, §4) from its start to t_end / l_end (or its plug, with
    stop_at_plug); returns a Result.

    params: Dimensionless or Physical (converted with .dimensionless()).
    Never raises for physics: a step that cannot be converged ends the run with status FAILED.
    """
    t0 = time.perf_counter()
    prm = params.dimensionless() if isinstance(params, Physical) else params
    opt = options or Options()
    if prm.inlet == "pressure" and prm.K0 >= K_STATIC:
        return _static_result(prm, opt, t0)
    inlet = flow.INLET_PRESSURE if prm.inlet == "pressure" else flow.INLET_RATE
    inlet_value = 1.0 if inlet == flow.INLET_PRESSURE else prm.Q
    pump = _PumpLimit(prm.Qmax) if inlet == flow.INLET_PRESSURE else None
    fixed = opt.mesh == "fixed"
    if fixed:
        mesh = _Mesh(np.linspace(0.0, 1.0, int(round(1.0 / opt.dx)) + 1))
    else:
        mesh = _Mesh(tip_graded_faces(opt.n, opt.n_tip, opt.tip_ratio), blend_tip=True)
    part = _Particles(prm, opt, mesh.n)
    l = 1.0
    w = _griffith_means(mesh.xi_f, l)
    if opt.start == "closed":
        w *= opt.closed_eps
    volume0 = 2.0 * np.sum(w * mesh.dxi * l)
    t = 0.0
    dt = 1e-6 if opt.start == "closed" else 1e-3 * opt.growth
    injected = 0.0
    rec = dict(t=[], l=[], w0=[], p0=[], q0=[], K=[], prop=[], lp=[], peak=[], peak_xi=[],
               packed=[])
    events = []
    n_newton = 0
    status, message = MAX_STEPS, "step budget exhausted"
    propagating = False
    steps = 0
    fallbacks = 0
    V_front = 0.0
    history = FrontHistory()
    leaked = floor_source = leak_withheld = 0.0
    # the leak-off tip asymptote's tables are built (once per process) only when they are used
    tables = tip_leakoff.tables() if prm.C0 > 0.0 else tip_leakoff.NO_TABLES
    predictor = _Predictor()
    thin_share = opt.dw_thin if prm.C0 > 0.0 else 0.0    # the step measure's thin cells (flow)

    def record(q_in, propagating):
        rec["t"].append(t)
        rec["l"].append(l)
        rec["w0"].append(w[0] / mesh.m0)                 # w(0) = g_0 l of the Griffith-weighted cell
        rec["p0"].append(np.dot(mesh.row0, w) / l)
        rec["q0"].append(2.0 * q_in)
        rec["K"].append(stress_intensity(w[-1], mesh.xi_f, l, mesh.m_k[-1]))
        rec["prop"].append(propagating)
        lp, peak, peak_xi, packed = part.summary(l, mesh)
        rec["lp"].append(lp)
        rec["peak"].append(peak)
        rec["peak_xi"].append(peak_xi)
        rec["packed"].append(packed)

    pending = sorted(float(x) for x in opt.profile_times)
    profiles = []

    def keep_profiles():
        while pending and t >= pending[0] * (1 - 1e-12):
            pending.pop(0)
            profiles.append(dict(t=t, l=l, x=l * mesh.xi_c, w=w.copy(),
                                 p=flow.pressures(mesh.C, w, l), phib=part.phib.copy()))

    record(0.0 if opt.start == "closed" else np.nan, False)
    keep_profiles()
    predictor.push(t, w, l)
    while steps < opt.max_steps:
        if t >= opt.t_end * (1 - 1e-12) or l >= opt.l_end:
            status = SUCCESS
            message = "reached t_end" if t >= opt.t_end * (1 - 1e-12) else "reached l_end"
            break
        if dt < 1e-13 * max(t, 1.0):
            status, message = FAILED, (f"time step collapsed to {dt:.3g} at t = {t:.6g} (a cell "
                                       "is pinching shut; the solution cannot be continued)")
            break
        dt = min(dt, opt.t_end - t)
        if pending and not fixed:
            dt = min(dt, max(pending[0] - t, 1e-12 * max(t, 1.0)))
        mesh.blend(l, V_front, prm.K0, prm.C0, tables)
        V_tip = (tip_leakoff.front_speed_leak(l * mesh.dxi[-1], mesh.tip_scale * w[-1], prm.K0,
                                              prm.C0, tables)[0] if fixed else 0.0)
        advance = V_tip > 0.0
        front_free = advance            # K_I > K_Ic at the fixed mesh's tip: not an arrest
        leak = (prm.C0, t) + history.arrays() + (tables,)
        switched = 0
        guess = not fixed               # start Newton from the predictor (bounded mesh)
        for _ in range(30):
            inlet, inlet_value = pump.inlet() if pump is not None else (inlet, inlet_value)
            if advance:
                w_new, l_new, dt_new, iters, code, loss, x_old, V_old, new_mesh = _fixed_advance(
                    mesh, w, l, V_tip, prm, opt, inlet, inlet_value, part, leak)
                prefixes = None             # dt was the unknown: formed once it is known
            else:
                mode = flow.FROZEN if fixed else flow.PROPAGATE_L
                prefixes = history.prefixes(t, dt) if prm.C0 > 0.0 else np.zeros(0)
                (w_new, l_new, dt_new, iters, code, loss), x_old, V_old = mesh.stepper(
                    w, l, dt, prm, opt, inlet, inlet_value, mode, part.phib_flow, part.A, leak,
                    part.N, prefixes, predictor(dt) if guess else None)
                new_mesh = mesh
            n_newton += iters
            if code == flow.CONVERGED:
                q_in = _inflow(new_mesh, w_new, l_new, dt_new, x_old, V_old, inlet, inlet_value,
                               np.append(part.phib_flow, 0.0) if new_mesh is not mesh else
                               part.phib_flow,
                               part.A, loss[0])
                # the pump limit switches the inlet (either way) and the step is solved again
                # under the inlet it switched to; after two switches only back to the pressure,
                # so that where the two limits contradict each other within one step (the free
                # inflow exceeds Qmax, the capped one needs p(0) > P_w) the step ends on the
                # pressure inlet: p(0) never exceeds P_w
                if pump is not None and switched < 3 and pump.switch(
                        q_in, np.dot(new_mesh.row0, w_new) / l_new, final=switched == 2):
                    switched += 1
                    events.append(dict(kind="pump_limit", t=t, l=l, on=pump.on))
                    continue
                break
            if guess and len(predictor.states) >= 2:
                guess = False           # retry from the old state before cutting the step, so
                continue                # that the predictor never changes the step sequence
            if advance:                 # could not advance one element: step in time instead,
                advance = False         # at the step's own dt (halving it here too, every step
                continue                # of a crack that cannot advance yet, as from the closed
            dt *= 0.5                   # start at K0 = 0, kept dt ~1e-7: never got going)
        else:
            status, message = FAILED, f"implicit step did not converge at t = {t:.6g} (dt = {dt:.3g})"
            break
        if new_mesh is not mesh:
            part.grow(new_mesh.n)
        if l - 1e-12 * l < l_new < l:    # a front at rest, converged to round-off below l
            l_new = l
        dw, leaked_step, supplied = flow.step_changes(w_new, w, loss, thin_share)
        leaked += 2.0 * leaked_step
        floor_source += 2.0 * supplied
        if prm.C0 > 0.0:
            # the converged step's history increments (the fluid solve's at its dt; formed here
            # where dt was the unknown), read by the floor's account and the sub-cells' losses
            _, _, X_h, T0_h, m_h, _ = leak
            if prefixes is None or dt_new != dt:
                prefixes = history.prefixes(t, dt_new)
            leak_withheld += 2.0 * withheld(loss, l_new * new_mesh.xi_f, X_h, T0_h, m_h,
                                            prefixes, l, t, l_new, dt_new, prm.C0)
        growth = (l_new - l) / l
        V_front = (l_new - l) / dt_new
        mesh = new_mesh
        phib_before = part.phf.copy() if part.on else None
        split_limit = part.on and opt.dphib_sub_max > 0.0
        flow_before = part.phib_flow[: w.size].copy() if split_limit else None
        f_in = part.advance(mesh, w_new, l_new, dt_new, x_old, V_old, q_in, w_new[0] / mesh.m0,
                            loss, leak, l, prefixes)
        dphib = phib_change(part.phf, phib_before, opt) if part.on else 0.0
        if split_limit:     # dphib_max on the fluid's phibar, dphib_sub_max on the sub-cells'
            dphib = max(dphib * opt.dphib_max / opt.dphib_sub_max,
                        float(np.max(np.abs(part.phib_flow[: w.size] - flow_before))))
        part.refine_near_particles(mesh, w_new)
        history.advance(l, t, l_new, t + dt_new)
        history.keep(t + dt_new, dt_new)
        w, l, t = w_new, l_new, t + dt_new
        if not fixed:                   # (the fixed mesh's Newton starts from its own guess)
            predictor.push(t, w, l)
        injected += dt_new * 2.0 * q_in
        steps += 1
        # a frozen fallback after a failed one-element advance is not an arrest
        fallbacks += front_free and growth == 0.0
        was, propagating = propagating, growth > 0.0 or front_free
        if f_in > 0.0 and part.event_entry is None:
            part.event_entry = dict(kind="entry", t=t, l=l)
            events.append(part.event_entry)
        arrested = was and not propagating
        # without leak-off only a plug can arrest a fracture under a constant inlet (§6.2);
        # with it, an arrest without a jammed cell is leak-off's, not a plug
        plug = part.plug_event(t, l, mesh, arrested=arrested and prm.C0 == 0.0, w=w)
        cause = None
        if arrested:
            cause = ("plug" if part.event_plug is not None else
                     "leakoff" if prm.C0 > 0.0 else None)
        if propagating != was:
            events.append(dict(kind="propagation" if propagating else "arrest", t=t, l=l,
                               cause=cause))
        if plug is not None:
            events.append(plug)
        record(q_in, propagating)
        keep_profiles()
        if opt.stop_at_plug and part.event_plug is not None:
            status, message = SUCCESS, "stopped at the plug"
            break
        if opt.stop_at_arrest and cause is not None:
            status, message = SUCCESS, f"stopped at the arrest ({cause})"
            break
        factor = min(2.0, opt.dw_max / dw) if dw > 0 else 2.0
        if dphib > 0.0:                 # phibar is frozen over the fluid step (eq. 4.1)
            factor = min(factor, opt.dphib_max / dphib)
        if growth > 0 and not fixed:
            factor = min(factor, opt.growth / growth)
        dt = dt_new * max(0.3, factor)
    if (prm.C0 > 0.0 and status == SUCCESS and part.event_plug is None and not propagating
            and not any(e["kind"] in ("propagation", "arrest") for e in events)):
        # the front never moved: leak-off took the fluid from the start (K0 < 4 sqrt 2, so
        # without it the crack would have propagated), a leak-off arrest from t = 0
        events.append(dict(kind="arrest", t=0.0, l=1.0, cause="leakoff", never_propagated=True))
    rec["q0"][0] = rec["q0"][1] if len(rec["q0"]) > 1 and opt.start != "closed" else rec["q0"][0]
    arr = {k: np.asarray(v, dtype=float) for k, v in rec.items()}
    return Result(status, message, prm, opt, t=arr["t"], l=arr["l"], w0=arr["w0"], p0=arr["p0"],
                  q0=arr["q0"], K=arr["K"], propagating=arr["prop"].astype(bool),
                  x=0.5 * (mesh.xi_f[1:] + mesh.xi_f[:-1]) * l, w=w,
                  p=flow.pressures(mesh.C, w, l), volume=2.0 * np.sum(w * mesh.dxi * l) - volume0,
                  injected=injected, n_steps=steps, n_newton=n_newton,
                  wall_s=time.perf_counter() - t0, events=events, lp=arr["lp"],
                  phib_peak=arr["peak"], phib_peak_xi=arr["peak_xi"],
                  packed_length=arr["packed"],
                  phib=part.phib.copy(), phib_sub=part.phf.copy(),
                  particles_in=2.0 * float(np.sum(part.N)),
                  particles_injected=2.0 * part.injected, phib_max=part.phib_max,
                  substeps=part.substeps, transport_work=part.work,
                  transport_fallbacks=part.fallbacks, profiles=profiles, fallbacks=int(fallbacks),
                  leaked=leaked, floor_source=floor_source, leak_withheld=leak_withheld,
                  volume0=volume0)


class _Predictor:
    """Newton's starting iterate on the bounded mesh: w and l extrapolated in time through the
    last three states (quadratic; linear while there are two; w kept >= half the old opening);
    None (start from the old state) before there are two. Against the linear predictor before
    it, it saved about one iteration per step when introduced (table 5 at 48 + 16: chords
    4.3 -> 3.2 a step, Newton 2.0 -> 1.6); the converged step does not depend on it."""

    def __init__(self):
        self.states = []

    def push(self, t, w, l):
        self.states = self.states[-2:] + [(t, w, l)]

    def __call__(self, dt):
        if len(self.states) < 2:
            return None
        t = self.states[-1][0] + dt
        ts = [s[0] for s in self.states]
        weights = [math.prod((t - tj) / (ti - tj) for tj in ts if tj != ti) for ti in ts]
        w = sum(c * s[1] for c, s in zip(weights, self.states))
        l = sum(c * s[2] for c, s in zip(weights, self.states))
        return np.maximum(w, 0.5 * self.states[-1][1]), l


class _PumpLimit:
    """The pressure inlet with a pump limit Qmax (per wing): p(0) = P_w while the inflow that
    draws stays at or below Qmax; above it the inflow is Qmax and p(0) falls below P_w; back to
    the pressure once p(0) would exceed P_w at Qmax. Qmax = inf: the paper's inlet (2.12)."""

    def __init__(self, Qmax):
        self.Qmax = Qmax
        self.on = False

    def inlet(self):
        return (flow.INLET_RATE, self.Qmax) if self.on else (flow.INLET_PRESSURE, 1.0)

    def switch(self, q_in, p0, final=False):
        """Whether the converged step asks for the other inlet (and switch to it); final: only
        from the pump limit back to the pressure."""
        if self.Qmax == math.inf:
            return False
        if (not self.on and q_in > self.Qmax and not final) or (self.on and p0 > 1.0):
            self.on = not self.on
            return True
        return False


def _fixed_advance(mesh, w, l, V_tip, prm, opt, inlet, inlet_value, part, leak):
    """The paper's scheme: the front advances by one element of size dx, dt is the unknown
    (started from dx / V_tip, the speed the tip cell gives now, V_tip > 0)."""
    n_old = w.size
    new = _Mesh(np.linspace(0.0, 1.0, n_old + 2))
    l_new = l + opt.dx
    x_old = l_new * new.xi_f                   # old faces do not move; the new cell was empty
    V_old = np.zeros(n_old + 1)
    V_old[:n_old] = w * opt.dx
    # Newton starts from the old profile stretched onto the longer crack (w / w_Griffith kept
    # at the same x/l): appending an empty tip cell to the old widths leaves the former tip
    # cell far too narrow for an interior cell, and the damped Newton stalls on that guess
    ratio = np.interp(new.xi_c, mesh.xi_c, w / _griffith_means(mesh.xi_f, 1.0))
    w_guess = ratio * _griffith_means(new.xi_f, 1.0) * (l_new / l)
    phib = np.append(part.phib, 0.0)
    w_new, l_out, dt_new, it, code, loss, _ = flow.newton_solve(
        w_guess, l_new, opt.dx / V_tip, flow.PROPAGATE_DT, new.C, new.xi_f, x_old, V_old, l,
        prm.K0, inlet, inlet_value, new.tip_scale, new.row0, phib, part.A, opt.newton_tol,
        opt.max_newton, leak, np.append(part.N, 0.0), new.Jinv, False,
        np.zeros(0))                # dt the unknown: the losses form their prefixes at each dt
    return w_new, l_new, dt_new, it, code, loss, x_old, V_old, new
