"""Plug predictions answered from a cube (never by running the solver, never extrapolated).

Inputs: (lam, Phi), (K, A, Phi) or a physical set (solver.params.Physical, its a and Phi).
The answer: the paper's region at that state (for K, A), lam against lam_c(Phi) with its
bracket, the plug kind expected, and, where the cube has a ray there, when and at what
length the plug forms. lam_c between bisected Phi values is interpolated linearly in Phi
(brackets too); outside the cube's range the answer is an OutOfRange error that carries the
`phasemap bisect` / `phasemap run` command which would answer it.
"""
import math

import numpy as np

from solver.params import InputError, Physical

from . import regimes


class OutOfRange(InputError):
    """The cube does not cover the query; `command` would answer it."""

    def __init__(self, param, valid, value, command):
        super().__init__(param, valid, value)
        self.command = command

    def __str__(self):
        return f"{super().__str__()}; the cube cannot answer it, this would: {self.command}"


def _cube_lambda_c(ds, Phi):
    """(lam_c, lo, hi, outcome) at Phi from the bisected Phi_c (linear between them)."""
    if "Phi_c" not in ds.coords or ds["Phi_c"].size == 0:
        raise OutOfRange("Phi", "a Phi whose lambda_c the cube holds (it holds none)", Phi,
                         f"phasemap bisect --Phi {Phi:g}")
    from sweeps.cube import decode
    P = ds["Phi_c"].values
    oc = decode(ds["bisect_outcome"])
    outcome = [oc[int(c)] for c in ds["bisect_outcome"].values]
    if not (P.min() - 1e-12 <= Phi <= P.max() + 1e-12):
        raise OutOfRange("Phi", f"in the cube's bisected range [{P.min():g}, {P.max():g}]", Phi,
                         f"phasemap bisect --Phi {Phi:g}")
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


def predict(ds, *, lam=None, Phi=None, K=None, A=None, physical=None):
    """A prediction (dict) from the cube ds; raises InputError / OutOfRange for bad queries."""
    if physical is not None:
        if not isinstance(physical, Physical) or physical.a is None:
            raise InputError("a", "a particle radius > 0 [m] for a physical query", None)
        d = physical.dimensionless()
        K, A, Phi = d.K0, d.A0, physical.Phi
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
                         f"phasemap bisect --Phi {Phi:g}  (and phasemap run for the plug time)")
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
            out["plug"] = "entry" if lam < lc else "tip"
    else:
        out["plug"] = ray_plug if ray_plug in ("entry", "tip", "none") else "none"
        out["note"] = ("the cube's bisection found no entry/tip switch at this Phi; the plug kind "
                       "is that of the cube's ray" + ("" if ray is not None else
                                                     " (no ray here: 'none' seen at every bisected lam)"))
    if ray is not None:
        K0 = float(ds.attrs["K0"])
        out["ray"] = dict(lam=float(ray["lam"]), plug=ray_plug,
                          t_plug_Tstar=_num(ray["t_plug"]),
                          l_plug_over_Lk=_num(ray["l_plug"] / K0 ** 2),
                          l_plug_over_l0=_num(ray["l_plug"]),
                          t_entry_Tstar=_num(ray["t_entry"]))
        if physical is not None and out["ray"]["t_plug_Tstar"] is not None:
            out["t_plug_s"] = out["ray"]["t_plug_Tstar"] * physical.T_star
            out["l_plug_m"] = out["ray"]["l_plug_over_Lk"] * physical.L_k
    return out


def _num(v):
    v = float(v)
    return None if math.isnan(v) else v
