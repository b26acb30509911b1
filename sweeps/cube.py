"""The cube: every ray of a sweep and lam_c(Phi) in one xarray Dataset, written as netCDF4 (CF).

Dimensions: Phi (injected concentration), C (leak-off number C0/K0^2, 0: the paper's model),
lam (ray slope), logl (position along a ray, log10 l/l0) and Phi_c (the concentrations whose
lam_c was bisected); ray variables are (Phi, C, lam[, logl]), lam_c is (Phi_c, C). Categorical
fields are integer codes with flag_values / flag_meanings and an explicit not_run code 0; every
code name is one CF flag_meanings word (letters, digits, underscores), spelled the same in the
records, the bisection reports, the JSON and the cube. Along a ray,
l/L_k = (l/l0)/K0^2 and l/L_a = lam (l/l0)/K0^2 (eq. 3.15), stored as coordinates.
Written atomically: a temporary file in the same directory, then a rename.
"""
import json
import platform
import re
import subprocess
from pathlib import Path

import numpy as np

from .atomic import atomic_path
from .rays import JAM_CODES, PLUG_CODES, STATE_CODES, ray_kind
from .store import solver_version

OUTCOME_CODES = {"not_run": 0, "found": 1, "no_switch": 2, "failed": 3}
_CF_WORD = re.compile(r"^[A-Za-z0-9_]+$")     # CF 1.8 s3.5: flag_meanings are blank-separated words


def _flags(codes):
    bad = [k for k in codes if not _CF_WORD.match(k)]
    if bad:                              # a name the cube could not store as itself
        raise ValueError(f"code names {bad} are not CF flag_meanings words")
    return dict(flag_values=np.array(list(codes.values()), dtype=np.int8),
                flag_meanings=" ".join(codes))


def decode(var):
    """{code: meaning} of a categorical cube variable."""
    vals = np.atleast_1d(var.attrs["flag_values"]).tolist()
    return dict(zip(vals, var.attrs["flag_meanings"].split()))


def _git_revision():
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, timeout=5, cwd=Path(__file__).parent).stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _versions():
    import importlib.metadata as md
    out = {"python": platform.python_version()}
    for name in ("numpy", "scipy", "numba", "dask", "distributed", "xarray", "netCDF4", "phasemap"):
        try:
            out[name] = md.version(name)
        except md.PackageNotFoundError:
            out[name] = "absent"
    return out


C_ATTRS = dict(units="1", long_name="leak-off number C = C0/K0^2",
               comment="Carter leak-off number of the ray, C = C' E' T*^(1/2)/(P_w L_k) with "
                       "C' = 2 C_L (C_L the Carter coefficient of each wall, m/s^0.5), "
                       "T* = mu' E'^2/P_w^3, L_k = K'^2/P_w^2; constant along a ray "
                       "(solver.params.Dimensionless.from_ray). 0: no leak-off (the paper)")
# per-ray scalars of a record: name -> (units, long_name)
RAY_VARS = {
    "t_plug": ("T*", "time of the plug"),
    "l_plug": ("l0", "half-length at the plug"),
    "x_plug": ("l0", "place of the plug"),
    "plug_w_over_a": ("1", "opening over the particle size, w/a, at the jammed (sub-)cell"),
    "t_entry": ("T*", "time of particle entry"),
    "l_entry": ("l0", "half-length at particle entry"),
    "t_arrest": ("T*", "time of the arrest the ray ends in (a plug or leak-off)"),
    "l_arrest": ("l0", "half-length at the arrest the ray ends in"),
    "n_arrests": ("1", "arrests in the run (an early one can be transient)"),
    "efficiency": ("1", "fluid in the fracture / all fluid that entered it, the initial "
                        "crack's included, at the end of the ray"),
    "leaked": ("P_w l0^2/E'", "fluid lost to leak-off, both wings, at the end of the ray"),
    "pump_switches": ("1", "switches of the inlet to the pump limit and back"),
    "t_pump": ("T*", "time the inflow first reached the pump limit"),
    "l_end_reached": ("l0", "half-length at the end of the run"),
    "t_end_reached": ("T*", "time at the end of the run"),
    "phib_max": ("1", "largest phibar in the run"),
    "wall_s": ("s", "wall time of the run"),
    "mass_error": ("1", "fluid mass balance error |stored + leaked - injected - floor_source| "
                        "relative to the largest term"),
    "particle_mass_error": ("1", "particle mass balance error"),
}
LAMBDA_C_VARS = ("lambda_c", "lambda_c_lo", "lambda_c_hi", "lambda_c_err", "bisect_runs",
                 "lam_searched_min", "lam_searched_max")


def _key(Phi, C, lam):
    return round(float(Phi), 12), round(float(C), 12), round(float(lam), 9)


def build(plan, records, lambda_c=()):
    """Dataset from a plan, the records of its rays (any order) and bisection reports."""
    import xarray as xr
    Phis = np.array(sorted(set(plan.Phi)))
    Cs = np.array(plan.C, dtype=float)
    lams = np.array(plan.lams())
    P = plan.positions
    logl = np.linspace(0.0, np.log10(plan.l_max), P)
    shape4 = (Phis.size, Cs.size, lams.size, P)
    state = np.zeros(shape4, np.int8)
    lp, tt, qq, pp = (np.full(shape4, np.nan) for _ in range(4))
    plug = np.zeros(shape4[:3], np.int8)
    jam = np.zeros(shape4[:3], np.int8)
    scal = {k: np.full(shape4[:3], np.nan) for k in RAY_VARS}
    by = {_key(r["spec"]["Phi"], r["spec"].get("C", 0.0), r["spec"]["lam"]): r for r in records}
    for i, Phi in enumerate(Phis):
        for c, C in enumerate(Cs):
            for j, lam in enumerate(lams):
                r = by.get(_key(Phi, C, lam))
                if r is None:
                    continue
                plug[i, c, j] = PLUG_CODES.get(ray_kind(r), PLUG_CODES["failed"])
                jam[i, c, j] = (JAM_CODES["no_jam"] if r.get("t_plug") is None else
                                JAM_CODES.get(r.get("plug_mechanism"), JAM_CODES["not_recorded"]))
                for k in scal:
                    v = r.get(k)
                    scal[k][i, c, j] = np.nan if v is None else v
                s = r.get("series")
                if s:
                    state[i, c, j] = s["state"]
                    for arr, key in ((lp, "lp_over_l"), (tt, "t"), (qq, "q0"), (pp, "p0")):
                        if key in s:
                            arr[i, c, j] = [np.nan if v is None else v for v in s[key]]
    K0 = plan.K0
    l = 10.0 ** logl
    dims4, dims3 = ("Phi", "C", "lam", "logl"), ("Phi", "C", "lam")
    ds = xr.Dataset(
        coords=dict(
            Phi=("Phi", Phis, dict(units="1", long_name="injected normalised particle concentration phibar_0")),
            C=("C", Cs, C_ATTRS),
            lam=("lam", lams, dict(units="1", long_name="ray slope lambda = K^2/A = L_k/L_a (eq. 3.15)")),
            logl=("logl", logl, dict(units="1", long_name="position along the ray, log10(l/l0)")),
            l_over_Lk=("logl", l / K0 ** 2, dict(units="1", long_name="l/L_k along every ray")),
            l_over_La=(("lam", "logl"), lams[:, None] * l[None, :] / K0 ** 2,
                       dict(units="1", long_name="l/L_a along the ray")),
        ),
        data_vars=dict(
            state=(dims4, state, dict(long_name="state of the fracture at this position",
                                      **_flags(STATE_CODES))),
            lp_over_l=(dims4, lp, dict(units="1", long_name="particle migration ratio l_p/l")),
            t=(dims4, tt, dict(units="T*", long_name="time t/T*, T* = mu' E'^2/P_w^3 (eq. 3.12)")),
            q_in=(dims4, qq, dict(units="P_w^4 l0^2/(E'^3 mu')",
                                  long_name="inlet flux into both wings")),
            p_in=(dims4, pp, dict(units="P_w", long_name="net pressure at the inlet (below 1 "
                                  "while the pump limit holds the inflow)")),
            plug=(dims3, plug, dict(long_name="what the ray ends in: plug kind, or a leak-off "
                                    "arrest (no jammed cell: not a plug)", **_flags(PLUG_CODES))),
            jam_mechanism=(dims3, jam, dict(long_name="what holds the jammed cell's particles: "
                                            "stranded (w <= 6a), bridging (6a < w < 8a), free "
                                            "(w >= 8a; solver.simulate.jam_mechanism)",
                                            **_flags(JAM_CODES))),
            **{k: (dims3, scal[k], dict(units=u, long_name=n)) for k, (u, n) in RAY_VARS.items()},
        ),
        attrs=dict(Conventions="CF-1.8", title="phasemap cube: plug kind and state along rays (K0, lam, Phi, C)"
                   + (" - paper scheme (diagnostic)" if plan.scheme == "paper" else ""),
                   scheme=plan.scheme, institution="phasemap", source=f"phasemap solver {solver_version()}",
                   K0=K0, start_Lk=plan.start_Lk, fluid_inlet=plan.fluid_inlet,
                   rate_number_Qr=plan.Qr, pump_number_Qn=plan.Qn,
                   start=plan.start, t_max=plan.t_max,
                   plug_entry_max=plan.plug_entry_max, plug_tip_min=plan.plug_tip_min,
                   plan=plan.to_json(),
                   git_revision=_git_revision(), software=json.dumps(_versions(), sort_keys=True),
                   solver_version=solver_version()),
    )
    return with_lambda_c(ds, lambda_c)


def with_lambda_c(ds, reports):
    """The cube with lam_c(Phi, C) from bisection reports merged in (a new (Phi, C) replaces
    the old one). A report without "C" is at C = 0; its C must be on the cube's C axis."""
    from solver.params import InputError
    Cs = [float(c) for c in ds["C"].values]
    old = {}
    below = below_kinds(ds)
    for r in reports:
        mine = tuple(r.get("below", ("entry",)))
        if "Phi_c" in ds.coords and set(mine) != set(below):
            raise InputError("bisect_below", "the cube's switch (kinds below lambda_c: " +
                             " ".join(below) + ")", list(mine))
        below = mine
    if "Phi_c" in ds.coords:
        oc = decode(ds["bisect_outcome"])
        for i, P in enumerate(ds["Phi_c"].values):
            for c, C in enumerate(Cs):
                code = int(ds["bisect_outcome"].values[i, c])
                if oc[code] == "not_run":
                    continue
                old[(float(P), C)] = {k: ds[k].values[i, c].item() for k in LAMBDA_C_VARS}
                old[(float(P), C)]["outcome"] = oc[code]
        ds = ds.drop_dims("Phi_c")
    for r in reports:
        C = float(r.get("C", 0.0))
        match = [x for x in Cs if abs(x - C) <= 1e-12 * max(1.0, abs(C))]
        if not match:
            raise InputError("C", "one of the cube's leak-off numbers " +
                             ", ".join(f"{x:g}" for x in Cs), C)
        old[(float(r["Phi"]), match[0])] = dict(
            lambda_c=r["lambda_c"], lambda_c_lo=r["lo"], lambda_c_hi=r["hi"],
            lambda_c_err=r.get("err"), bisect_runs=r["n_runs"],
            lam_searched_min=min(map(float, r["runs"])) if r.get("runs") else None,
            lam_searched_max=max(map(float, r["runs"])) if r.get("runs") else None,
            outcome=r["outcome"])
    if not old:
        return ds
    P = np.array(sorted({p for p, _ in old}))

    def col(k):
        return np.array([[np.nan if (p, C) not in old or old[(p, C)][k] is None
                          else float(old[(p, C)][k]) for C in Cs] for p in P])

    dims = ("Phi_c", "C")
    ds = ds.assign_coords(Phi_c=("Phi_c", P, dict(units="1", long_name="phibar_0 of the lam_c bisection")))
    name = " or ".join(below)
    ds["lambda_c"] = (dims, col("lambda_c"), dict(
        units="1", below_kinds=" ".join(below),
        long_name=f"critical slope lambda_c: rays end in {name} below it, in another kind above"))
    ds["lambda_c_lo"] = (dims, col("lambda_c_lo"), dict(units="1", long_name=f"lower end of the final bracket ({name})"))
    ds["lambda_c_hi"] = (dims, col("lambda_c_hi"), dict(units="1", long_name=f"upper end of the final bracket (not {name})"))
    ds["lambda_c_err"] = (dims, col("lambda_c_err"), dict(units="1", long_name="resolution error: |lambda_c - lambda_c at the next coarser mesh|"))
    ds["lam_searched_min"] = (dims, col("lam_searched_min"), dict(units="1", long_name="smallest lambda the bisection ran"))
    ds["lam_searched_max"] = (dims, col("lam_searched_max"), dict(units="1", long_name="largest lambda the bisection ran"))
    ds["bisect_runs"] = (dims, col("bisect_runs"), dict(units="1", long_name="runs the bisection made, finished and failed (its report's n_runs)"))
    ds["bisect_outcome"] = (dims, np.array([[OUTCOME_CODES[old[(p, C)]["outcome"]] if (p, C) in old
                                             else OUTCOME_CODES["not_run"] for C in Cs] for p in P],
                                           np.int8),
                            dict(long_name="outcome of the bisection", **_flags(OUTCOME_CODES)))
    return ds


def below_kinds(ds):
    """The kinds below the cube's lam_c switch (attribute below_kinds; "entry" before it existed)."""
    if "lambda_c" not in ds:
        return ("entry",)
    return tuple(ds["lambda_c"].attrs.get("below_kinds", "entry").split())


def switch_sides(ds):
    """The cube's lam_c switch in words, (small-lam side, large-lam side): "entry" / "not
    entry" for a single kind or its complement, else the kinds joined by "/"."""
    from .bisect import KINDS
    below, every = set(below_kinds(ds)), set(KINDS)

    def name(kinds):
        return ("entry" if kinds == {"entry"} else "not entry" if kinds == every - {"entry"}
                else "/".join(k for k in KINDS if k in kinds).replace("_", " "))
    return name(below), name(every - below)


def write(ds, path):
    """Write atomically as netCDF4 (sweeps.atomic)."""
    enc = {k: {"zlib": True, "complevel": 4} for k in ds.data_vars if ds[k].dtype.kind == "f"}
    with atomic_path(path, suffix=".nc") as tmp:
        ds.to_netcdf(tmp, engine="netcdf4", format="NETCDF4", encoding=enc)


def read(path):
    """The cube at path (loaded into memory, the file closed). A cube written before the
    leak-off axis existed gets a length-1 C = 0 axis (after Phi, and after Phi_c for lam_c),
    so that every cube reads alike."""
    import xarray as xr
    with xr.open_dataset(path, engine="netcdf4") as ds:
        ds = ds.load()
    if "C" not in ds.dims:
        ds = with_C_axis(ds)
    return ds


def with_C_axis(ds):
    """An old (Phi, lam, ...) cube as a (Phi, C, lam, ...) cube at C = 0."""
    import xarray as xr
    out = ds.copy()
    for name, v in ds.data_vars.items():
        if v.dims and v.dims[0] in ("Phi", "Phi_c"):
            out[name] = v.expand_dims(C=[0.0], axis=1)
    out = out.assign_coords(C=("C", np.array([0.0]), C_ATTRS))
    for name, v in ds.data_vars.items():
        out[name].attrs = dict(v.attrs)
    return out
