"""Inputs: physical (SI) or dimensionless, their validation, and the groups of eqs. 3.12-3.15."""
import math
from dataclasses import dataclass, field

PHI_M = 0.585                                # maximum packing fraction (Boyer et al. 2011), §2.2
K_STATIC = 4.0 * math.sqrt(2.0)              # K0 >= 4 sqrt 2: the crack cannot propagate (eq. 6.2)


class InputError(ValueError):
    """A parameter outside its valid range; `param` names it, the message gives the range."""

    def __init__(self, param, valid, value):
        self.param = param
        super().__init__(f"invalid {param}={value!r}: {param} must be {valid}")


def _finite(name, value):
    if value is None:
        raise InputError(name, "given (a finite number)", value)
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(name, "a finite number", value) from None
    if not math.isfinite(v):
        raise InputError(name, "a finite number", value)
    return v


def positive(name, value):
    v = _finite(name, value)
    if v <= 0.0:
        raise InputError(name, "> 0", value)
    return v


def in_range(name, value, lo, hi, hi_open=True, lo_open=False):
    v = _finite(name, value)
    if (v < lo or (lo_open and v == lo)) or (v > hi or (hi_open and v == hi)):
        lb = "(" if lo_open else "["
        rb = ")" if hi_open else "]"
        raise InputError(name, f"in {lb}{lo}, {hi}{rb}", value)
    return v


INLETS = ("pressure", "rate")


def _check_injection(Phi, inlet, Q0, CL=0.0, Qmax=math.inf, names=("Q0", "CL", "Qmax")):
    """Phi in [0, 1), a known inlet, a positive rate when the inlet is a rate, a Carter
    coefficient >= 0, and a pump limit > 0 (inf: none) that only a pressure inlet takes."""
    in_range("Phi", Phi, 0.0, 1.0)
    if inlet not in INLETS:
        raise InputError("inlet", "one of " + ", ".join(INLETS), inlet)
    if inlet == "rate":
        positive(names[0], Q0)
    c = _finite(names[1], CL)
    if c < 0.0:
        raise InputError(names[1], ">= 0", CL)
    if Qmax is None or (isinstance(Qmax, float) and math.isnan(Qmax)):
        raise InputError(names[2], "> 0 (inf: no pump limit)", Qmax)
    if Qmax != math.inf:
        positive(names[2], Qmax)
        if inlet != "pressure":
            raise InputError(names[2], "given only with the pressure inlet (a rate inlet "
                             "already fixes the inflow)", Qmax)


@dataclass(frozen=True)
class Dimensionless:
    """The solver's inputs in the units of solver/__init__ (l0 = 1, E' = mu' = P_w = 1).

    K0 = K'/(P_w l0^{1/2}) and A0 = E' a/(P_w l0) at the initial length (eq. 3.13), Phi the
    injected normalised concentration phibar_0; A0 = inf means no particles (clean fluid).
    With inlet="rate", Q is the injection rate per wing in units of P_w^4 l0^2 / (E'^3 mu').
    C0 = C' E' T*^{1/2} / (P_w l0), C' = 2 C_L: Carter leak-off through both walls, so that a
    point exposed since t0 loses opening at the rate C0 / (t - t0)^{1/2} (solver.leakoff).
    Qmax: the pump limit on the inflow per wing (pressure inlet only; inf: none), in Q's units.
    Along a ray K = K0 l^{-1/2}, A = A0/l, C = C0/l and Qmax/l^2 all change with the length,
    so the invariants that label a ray are lam = K0^2/A0 (eq. 3.15), the leak-off number
    Cn = C0/K0^2 = C' E' T*^{1/2}/(P_w L_k) and the pump number Qn = Qmax/K0^4 (L_k = K'^2/P_w^2,
    eq. 3.14), so that (K0, lam, Phi, Cn, Qn) is one dimensionless run (`from_ray`).
    """
    K0: float
    A0: float = math.inf
    Phi: float = 0.0
    inlet: str = "pressure"
    Q: float = 0.0
    C0: float = 0.0
    Qmax: float = math.inf

    def __post_init__(self):
        k = _finite("K", self.K0)
        if k < 0:
            raise InputError("K", ">= 0", self.K0)
        if not (self.A0 == math.inf or positive("A", self.A0) > 0):
            raise InputError("A", "> 0", self.A0)
        _check_injection(self.Phi, self.inlet, self.Q, self.C0, self.Qmax,
                         names=("Q", "C", "Qmax"))

    @classmethod
    def from_ray(cls, K0, lam=math.inf, Phi=0.0, Cn=0.0, Qn=math.inf, inlet="pressure", Q=0.0):
        """The run that starts at K0 on the ray (lam, Phi, Cn, Qn): A0 = K0^2/lam,
        C0 = Cn K0^2, Qmax = Qn K0^4 (lam = inf: clean fluid)."""
        A0 = math.inf if lam == math.inf else K0 ** 2 / lam
        Qmax = math.inf if Qn == math.inf else Qn * K0 ** 4
        return cls(K0=K0, A0=A0, Phi=Phi, inlet=inlet, Q=Q, C0=Cn * K0 ** 2, Qmax=Qmax)

    @property
    def Cn(self):
        """The leak-off number C0/K0^2 = C' E' T*^{1/2}/(P_w L_k), constant along a ray."""
        if self.C0 == 0.0:
            return 0.0
        k2 = self.K0 ** 2
        return math.inf if k2 == 0.0 else self.C0 / k2      # K0 = 0 or K0^2 below the range

    @property
    def Qn(self):
        """The pump-limit number Qmax/K0^4 = Qmax mu' E'^3/(P_w^4 L_k^2), constant along a ray."""
        if self.Qmax == math.inf:
            return math.inf
        k4 = self.K0 ** 4
        return math.inf if k4 == 0.0 else self.Qmax / k4    # K0 = 0 or K0^4 below the range

    @property
    def lam(self):
        """lambda = K^2 / A = L_k / L_a, constant along a run (eq. 3.15)."""
        return 0.0 if self.A0 == math.inf else self.K0 ** 2 / self.A0

    @property
    def has_particles(self):
        return self.A0 != math.inf and self.Phi > 0.0


@dataclass(frozen=True)
class Physical:
    """SI inputs (paper §2): E [Pa], nu [-], KIc [Pa m^0.5], mu [Pa s], Pw [Pa], l0 [m],
    a [m] particle radius (None: clean fluid), Phi = phibar_0 [-], Q0 [m^2/s] total rate into
    both wings (inlet="rate"), CL [m/s^0.5] Carter leak-off coefficient of each wall (0: none),
    Qmax [m^2/s] pump limit on the total inflow into both wings (pressure inlet; inf: none)."""
    E: float
    nu: float
    KIc: float
    mu: float
    Pw: float
    l0: float
    a: float = None
    Phi: float = 0.0
    inlet: str = "pressure"
    Q0: float = None
    CL: float = 0.0
    Qmax: float = math.inf
    derived: dict = field(default=None, compare=False, repr=False)

    def __post_init__(self):
        positive("E", self.E)
        in_range("nu", self.nu, 0.0, 0.5)
        k = _finite("KIc", self.KIc)
        if k < 0:
            raise InputError("KIc", ">= 0", self.KIc)
        positive("mu", self.mu)
        positive("Pw", self.Pw)
        positive("l0", self.l0)
        if self.a is not None:
            positive("a", self.a)
        _check_injection(self.Phi, self.inlet, self.Q0, self.CL, self.Qmax)
        self._check_scales()

    def _check_scales(self):
        """Each input is in range, but together they must leave the scales of eqs. 3.12-3.14
        and the solver's groups inside the floating-point range (E = 1e300 or Pw = 1e-300 do
        not): an InputError naming the scale and the inputs it is made of, never an overflow."""
        checks = [("T*", "12 mu E'^2/Pw^3, from mu, E, nu, Pw", lambda: self.T_star, True),
                  ("opening scale", "Pw l0/E', from Pw, l0, E, nu", lambda: self.W_scale, True),
                  ("flux scale", "Pw^4 l0^2/(E'^3 mu'), from Pw, l0, E, nu, mu",
                   lambda: self.Q_scale, True),
                  ("K0", "K'/(Pw l0^1/2), from KIc, Pw, l0; its 4th power too",
                   lambda: self._solver_units()["K0"] ** 4, False),
                  ("L_k", "K'^2/Pw^2, from KIc, Pw", lambda: self.L_k, False),
                  ("C0", "2 CL E' T*^1/2/(Pw l0), from CL, E, nu, mu, Pw, l0",
                   lambda: self.C0, False)]
        if self.a is not None:
            checks.append(("A0", "E' a/(Pw l0), from a, E, nu, Pw, l0",
                           lambda: self._solver_units()["A0"], True))
        if self.inlet == "rate":
            checks.append(("Q", "Q0/(2 flux scale), from Q0, Pw, l0, E, nu, mu",
                           lambda: self._solver_units()["Q"], True))
        if self.Qmax != math.inf:
            checks.append(("Qmax (solver units)", "Qmax/(2 flux scale), from Qmax, Pw, l0, E, "
                           "nu, mu", lambda: self._solver_units()["Qmax"], True))
        for scale, made_of, value, strict in checks:
            try:
                v = value()
            except (OverflowError, ZeroDivisionError):
                v = math.inf
            if not (math.isfinite(v) and (v > 0.0 if strict else v >= 0.0)):
                raise InputError(scale, f"finite and {'> 0' if strict else '>= 0'} ({scale} = "
                                 f"{made_of}: these values leave the floating-point range)", v)

    # material groups, eq. 3.2
    @property
    def Ep(self):
        return self.E / (1.0 - self.nu ** 2)

    @property
    def mup(self):
        return 12.0 * self.mu

    @property
    def Kp(self):
        return 4.0 * math.sqrt(2.0 / math.pi) * self.KIc

    # scales, eqs. 3.12 and 3.14
    @property
    def T_star(self):
        return self.mup * self.Ep ** 2 / self.Pw ** 3

    @property
    def L_k(self):
        return self.Kp ** 2 / self.Pw ** 2

    @property
    def L_a(self):
        return math.inf if self.a is None else self.Ep * self.a / self.Pw

    @property
    def W_scale(self):
        return self.Pw * self.l0 / self.Ep

    @property
    def Q_scale(self):
        """Flux per wing: P_w^4 l0^2 / (E'^3 mu')."""
        return self.Pw ** 4 * self.l0 ** 2 / (self.Ep ** 3 * self.mup)

    def _solver_units(self):
        """K0, A0 (eq. 3.13), Q and Qmax per wing in the solver's units, unchecked (what
        `dimensionless` wraps and `_check_scales` checks)."""
        return dict(K0=self.Kp / (self.Pw * math.sqrt(self.l0)),
                    A0=math.inf if self.a is None else self.Ep * self.a / (self.Pw * self.l0),
                    Q=0.0 if self.inlet == "pressure" else 0.5 * self.Q0 / self.Q_scale,
                    Qmax=math.inf if self.Qmax == math.inf else 0.5 * self.Qmax / self.Q_scale)

    def dimensionless(self):
        u = self._solver_units()
        return Dimensionless(K0=u["K0"], A0=u["A0"], Phi=self.Phi, inlet=self.inlet, Q=u["Q"],
                             C0=self.C0, Qmax=u["Qmax"])

    @property
    def Cp(self):
        """C' = 2 C_L, the leak-off coefficient of both walls together."""
        return 2.0 * self.CL

    @property
    def C0(self):
        """C' E' T*^{1/2} / (P_w l0): the leak-off coefficient in the solver's units."""
        return self.Cp * self.Ep * math.sqrt(self.T_star) / (self.Pw * self.l0)

    def groups(self):
        d = self.dimensionless()
        return dict(K0=d.K0, A0=d.A0, lam=d.lam, Phi=self.Phi, L_k=self.L_k, L_a=self.L_a,
                    T_star=self.T_star, Ep=self.Ep, mup=self.mup, Kp=self.Kp, C0=d.C0,
                    Cn=d.Cn, Qn=d.Qn)


def kgd_toughness(p: Physical):
    """K_m = K' (E'^3 mu' Q0)^{-1/4}, Q0 the total rate (constant-rate validation, table 2)."""
    return p.Kp / (p.Ep ** 3 * p.mup * p.Q0) ** 0.25
