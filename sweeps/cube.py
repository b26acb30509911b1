"""The cube: every ray of a sweep and lam_c(Phi) in one xarray Dataset, written as netCDF4 (CF).

Dimensions: Phi (injected concentration), lam (ray slope), logl (position along a ray,
log10 l/l0) and Phi_c (the concentrations whose lam_c was bisected). Categorical fields are
integer codes with flag_values / flag_meanings and an explicit not_run code 0; every code name
is one CF flag_meanings word (letters, digits, underscores), spelled the same in the records,
the bisection reports, the JSON and the cube. Along a ray,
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
from .rays import PLUG_CODES, STATE_CODES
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


def build(plan, records, lambda_c=()):
    """Dataset from a plan, the records of its rays (any order) and bisection reports."""
    import xarray as xr
    Phis = np.array(sorted(set(plan.Phi)))
    lams = np.array(plan.lams())
    P = plan.positions
    logl = np.linspace(0.0, np.log10(plan.l_max), P)
    shape3 = (Phis.size, lams.size, P)
    state = np.zeros(shape3, np.int8)
    lp, tt, qq = (np.full(shape3, np.nan) for _ in range(3))
    plug = np.zeros(shape3[:2], np.int8)
    scal = {k: np.full(shape3[:2], np.nan) for k in
            ("t_plug", "l_plug", "x_plug", "t_entry", "l_entry", "wall_s", "phib_max",
             "mass_error", "particle_mass_error")}
    by = {(round(r["spec"]["Phi"], 12), round(r["spec"]["lam"], 9)): r for r in records}
    for i, Phi in enumerate(Phis):
        for j, lam in enumerate(lams):
            r = by.get((round(float(Phi), 12), round(float(lam), 9)))
            if r is None:
                continue
            plug[i, j] = PLUG_CODES.get(r["plug"], PLUG_CODES["failed"])
            for k in scal:
                v = r.get(k)
                scal[k][i, j] = np.nan if v is None else v
            s = r.get("series")
            if s:
                state[i, j] = s["state"]
                for arr, key in ((lp, "lp_over_l"), (tt, "t"), (qq, "q0")):
                    arr[i, j] = [np.nan if v is None else v for v in s[key]]
    K0 = plan.K0
    l = 10.0 ** logl
    dims3, dims2 = ("Phi", "lam", "logl"), ("Phi", "lam")
    ds = xr.Dataset(
        coords=dict(
            Phi=("Phi", Phis, dict(units="1", long_name="injected normalised particle concentration phibar_0")),
            lam=("lam", lams, dict(units="1", long_name="ray slope lambda = K^2/A = L_k/L_a (eq. 3.15)")),
            logl=("logl", logl, dict(units="1", long_name="position along the ray, log10(l/l0)")),
            l_over_Lk=("logl", l / K0 ** 2, dict(units="1", long_name="l/L_k along every ray")),
            l_over_La=(("lam", "logl"), lams[:, None] * l[None, :] / K0 ** 2,
                       dict(units="1", long_name="l/L_a along the ray")),
        ),
        data_vars=dict(
            state=(dims3, state, dict(long_name="state of the fracture at this position",
                                      **_flags(STATE_CODES))),
            lp_over_l=(dims3, lp, dict(units="1", long_name="particle migration ratio l_p/l")),
            t=(dims3, tt, dict(units="T*", long_name="time t/T*, T* = mu' E'^2/P_w^3 (eq. 3.12)")),
            q_in=(dims3, qq, dict(units="P_w^4 l0^2/(E'^3 mu')",
                                  long_name="inlet flux into both wings")),
            plug=(dims2, plug, dict(long_name="plug kind of the ray", **_flags(PLUG_CODES))),
            t_plug=(dims2, scal["t_plug"], dict(units="T*", long_name="time of the plug")),
            l_plug=(dims2, scal["l_plug"], dict(units="l0", long_name="half-length at the plug")),
            x_plug=(dims2, scal["x_plug"], dict(units="l0", long_name="place of the plug")),
            t_entry=(dims2, scal["t_entry"], dict(units="T*", long_name="time of particle entry")),
            l_entry=(dims2, scal["l_entry"], dict(units="l0", long_name="half-length at particle entry")),
            phib_max=(dims2, scal["phib_max"], dict(units="1", long_name="largest phibar in the run")),
            wall_s=(dims2, scal["wall_s"], dict(units="s", long_name="wall time of the run")),
            mass_error=(dims2, scal["mass_error"], dict(units="1", long_name="fluid mass balance error")),
            particle_mass_error=(dims2, scal["particle_mass_error"],
                                 dict(units="1", long_name="particle mass balance error")),
        ),
        attrs=dict(Conventions="CF-1.8", title="phasemap cube: plug kind and state along rays (K0, lam, Phi)"
                   + (" - paper scheme (diagnostic)" if plan.scheme == "paper" else ""),
                   scheme=plan.scheme, institution="phasemap", source=f"phasemap solver {solver_version()}",
                   K0=K0, start_Lk=plan.start_Lk, plan=plan.to_json(),
                   git_revision=_git_revision(), software=json.dumps(_versions(), sort_keys=True),
                   solver_version=solver_version()),
    )
    return with_lambda_c(ds, lambda_c)


def with_lambda_c(ds, reports):
    """The cube with lam_c(Phi) from bisection reports merged in (new Phi replace old ones)."""
    import xarray as xr
    old = {}
    if "Phi_c" in ds.coords:
        for i, P in enumerate(ds["Phi_c"].values):
            old[float(P)] = {k: ds[k].values[i].item() for k in
                             ("lambda_c", "lambda_c_lo", "lambda_c_hi", "lambda_c_err", "bisect_runs",
                              "lam_searched_min", "lam_searched_max")}
            old[float(P)]["outcome"] = decode(ds["bisect_outcome"])[int(ds["bisect_outcome"].values[i])]
        ds = ds.drop_dims("Phi_c")
    for r in reports:
        old[float(r["Phi"])] = dict(lambda_c=r["lambda_c"], lambda_c_lo=r["lo"], lambda_c_hi=r["hi"],
                                    lambda_c_err=r.get("err"), bisect_runs=r["n_runs"],
                                    lam_searched_min=min(map(float, r["runs"])) if r.get("runs") else None,
                                    lam_searched_max=max(map(float, r["runs"])) if r.get("runs") else None,
                                    outcome=r["outcome"])
    if not old:
        return ds
    P = np.array(sorted(old))

    def col(k):
        return np.array([np.nan if old[p][k] is None else float(old[p][k]) for p in P])

    ds = ds.assign_coords(Phi_c=("Phi_c", P, dict(units="1", long_name="phibar_0 of the lam_c bisection")))
    ds["lambda_c"] = ("Phi_c", col("lambda_c"), dict(units="1", long_name="critical slope lambda_c (entry below, tip above)"))
    ds["lambda_c_lo"] = ("Phi_c", col("lambda_c_lo"), dict(units="1", long_name="lower end of the final bracket (entry plug)"))
    ds["lambda_c_hi"] = ("Phi_c", col("lambda_c_hi"), dict(units="1", long_name="upper end of the final bracket (not entry)"))
    ds["lambda_c_err"] = ("Phi_c", col("lambda_c_err"), dict(units="1", long_name="resolution error: |lambda_c - lambda_c at the next coarser mesh|"))
    ds["lam_searched_min"] = ("Phi_c", col("lam_searched_min"), dict(units="1", long_name="smallest lambda the bisection ran"))
    ds["lam_searched_max"] = ("Phi_c", col("lam_searched_max"), dict(units="1", long_name="largest lambda the bisection ran"))
    ds["bisect_runs"] = ("Phi_c", col("bisect_runs"), dict(units="1", long_name="runs the bisection made, finished and failed (its report's n_runs)"))
    ds["bisect_outcome"] = ("Phi_c", np.array([OUTCOME_CODES[old[p]["outcome"]] for p in P], np.int8),
                            dict(long_name="outcome of the bisection", **_flags(OUTCOME_CODES)))
    return ds


def write(ds, path):
    """Write atomically as netCDF4 (sweeps.atomic)."""
    enc = {k: {"zlib": True, "complevel": 4} for k in ds.data_vars if ds[k].dtype.kind == "f"}
    with atomic_path(path, suffix=".nc") as tmp:
        ds.to_netcdf(tmp, engine="netcdf4", format="NETCDF4", encoding=enc)


def read(path):
    """The cube at path (loaded into memory, the file closed)."""
    import xarray as xr
    with xr.open_dataset(path, engine="netcdf4") as ds:
        return ds.load()
