"""The leak-off axis of the map engine: plan keys, ray records, the cube's C dimension,
bisection per (Phi, C), predictions in C, figures per C slice and the plug map.

Everything but the last two tests runs without the solver: SYNTHETIC ray records with known
kinds (entry, mid, tip, none, leak-off arrest) make a cube with a C axis, exactly as
sweeps.cube.build makes one from real records, so that the switches and the answers are known.
The last tests run real rays (two small leak-off numbers, the tiny resolution of the other
sweep tests) on the dask driver. The leak-off tip asymptote is not in the solver yet, so the
real runs here stay at small C, where the current solver runs.
"""
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import xarray.testing as xrt

from phasemap import figures
from phasemap.predict import OutOfRange, predict
from solver.params import InputError, Physical
from sweeps import cube as _cube
from sweeps import jobs
from sweeps.bisect import Bracket, search
from sweeps.plan import Plan, load
from solver.simulate import JAM_MECHANISMS
from sweeps.rays import (PLUG_CODES, SPEC_DEFAULTS, STATE_CODES, positions, ray_kind, ray_spec,
                         run_ray)

ROOT = Path(__file__).resolve().parents[1]
PLANS = ROOT / "sweeps" / "plans"
PHYS = dict(E=20e9, nu=0.2, KIc=1.1e6, mu=0.05, Pw=2e6, l0=0.1, a=1.183e-4, Phi=0.2)

# the synthetic leak-off cube: what each ray ends in, per (Phi, C), lam = 1, 10, 100
CS = (0.0, 0.1, 1.0)
LAMS = (1.0, 10.0, 100.0)
KINDS = {
    (0.2, 0.0): ("entry", "tip", "tip"),
    (0.2, 0.1): ("entry", "mid", "tip"),
    (0.2, 1.0): ("entry", "leakoff_arrest", "leakoff_arrest"),
    (0.6, 0.0): ("entry", "entry", "tip"),
    (0.6, 0.1): ("entry", "entry", "mid"),
    (0.6, 1.0): ("none", "none", "leakoff_arrest"),
}
LAMBDA_C = [dict(Phi=0.2, C=0.0, lambda_c=3.0, lo=2.9, hi=3.1, n_runs=9, outcome="found"),
            dict(Phi=0.2, C=0.1, lambda_c=4.0, lo=3.9, hi=4.1, n_runs=9, outcome="found"),
            dict(Phi=0.2, C=1.0, lambda_c=2.0, lo=1.9, hi=2.1, n_runs=9, outcome="found"),
            dict(Phi=0.6, C=0.0, lambda_c=70.0, lo=68.0, hi=72.0, n_runs=9, outcome="found"),
            dict(Phi=0.6, C=1.0, lambda_c=None, lo=None, hi=None, n_runs=5, outcome="no_switch")]
SYN_PLAN = Plan(name="syn", Phi=(0.2, 0.6), C=CS, lam=LAMS, l_max=20.0, n=8, n_tip=2,
                positions=8, start="griffith", Qn=1.0, t_max=50.0, bisect_Phi=(0.2, 0.6))


def phasemap(*args, timeout=180):
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run([sys.executable, "-m", "phasemap", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, env=env, cwd=ROOT)


def fake_record(plan, lam, Phi, C, kind):
    """A ray record as run_ray writes it, ending in `kind` after the middle of the ray."""
    spec = ray_spec(plan, lam, Phi, C)
    n = len(positions(spec))
    plugged = kind in ("entry", "mid", "tip")
    end = (STATE_CODES[kind + "_plugged"] if plugged else
           STATE_CODES["leakoff_arrested"] if kind == "leakoff_arrest" else STATE_CODES["transport"])
    state = [STATE_CODES["H"]] * (n // 2) + [end] * (n - n // 2)
    return dict(spec=spec, status="success", message="", plug=kind if plugged else "none",
                outcome="plug" if plugged else kind, t_plug=2.0 if plugged else None,
                l_plug=10.0 if plugged else None, x_plug=1.0 if plugged else None,
                t_entry=1.0, l_entry=5.0, t_arrest=3.0 if kind == "leakoff_arrest" else None,
                efficiency=1.0 - 0.5 * C, leaked=C, n_arrests=1, pump_switches=1, t_pump=0.5,
                phib_max=0.5, mass_error=1e-14, particle_mass_error=1e-16, wall_s=0.1,
                series=dict(state=state, lp_over_l=[0.5] * n, t=[0.1 * k for k in range(n)],
                            q0=[1.0] * n, p0=[0.9] * n, logl_reached=1.0))


@pytest.fixture(scope="module")
def syn(tmp_path_factory):
    """(dataset read back from netCDF, path) of the synthetic leak-off cube."""
    recs = [fake_record(SYN_PLAN, lam, P, C, k)
            for (P, C), kinds in KINDS.items() for lam, k in zip(LAMS, kinds)]
    ds = _cube.build(SYN_PLAN, recs, LAMBDA_C)
    path = tmp_path_factory.mktemp("syn") / "cube.nc"
    _cube.write(ds, path)
    return _cube.read(path), path, ds


def kind_at(ds, Phi, C, lam):
    return _cube.decode(ds["plug"])[int(ds["plug"].sel(Phi=Phi, C=C, lam=lam))]


# ===================================================================================== plans
def test_plan_leakoff_keys_default_to_the_paper():
    p = Plan()
    assert p.C == (0.0,) and p.fluid_inlet == "pressure" and p.Qn == math.inf and p.Qr == 0.0
    assert p.start == "closed" and p.t_max == math.inf and p.stop_at_arrest is False
    assert (p.plug_entry_max, p.plug_tip_min) == (1.0 / 3.0, 2.0 / 3.0)
    # every older plan file still loads and means C = 0
    for f in ("default", "fig9", "fig13", "fig14", "tiny"):
        assert load(PLANS / f"{f}.toml").C == (0.0,)


def test_plan_leakoff_keys_valid():
    p = load(None, ["C=[0.1, 0.0, 0.01, 0.1]", "Qn=2.5", "start=griffith", "t_max=40",
                    "stop_at_arrest=true", "plug_entry_max=0.2", "plug_tip_min=0.9"])
    assert p.C == (0.0, 0.01, 0.1)                      # sorted, unique
    assert (p.Qn, p.start, p.t_max, p.stop_at_arrest) == (2.5, "griffith", 40.0, True)
    assert (p.plug_entry_max, p.plug_tip_min) == (0.2, 0.9)
    assert Plan.from_resolved(p.to_json()) == p
    r = load(None, ["fluid_inlet=rate", "Qr=0.5"])
    assert (r.fluid_inlet, r.Qr, r.Qn) == ("rate", 0.5, math.inf)
    assert load(None, ["C=0.3"]).C == (0.3,)
    assert load(PLANS / "leakoff.toml").C == (0.0, 0.03, 0.1, 0.2, 0.3)   # the shipped plan
    assert load(None, ['bisect_below=["tip","entry","mid"]']).bisect_below == ("entry", "mid", "tip")
    assert Plan().bisect_below == ("entry",)


@pytest.mark.parametrize("case, param", [
    (["C=[-0.1]"], "C"), (["C=[nan]"], "C"), (["C=[inf]"], "C"), (["C=[]"], "C"),
    (['C=["x"]'], "C"),
    (["Qn=0"], "Qn"), (["Qn=-1"], "Qn"), (["Qn=nan"], "Qn"),
    (["fluid_inlet=rate", "Qr=1.0", "Qn=2.0"], "Qn"),        # a pump limit with a rate inlet
    (["fluid_inlet=rate"], "Qr"), (["fluid_inlet=rate", "Qr=-1"], "Qr"),
    (["Qr=1.0"], "Qr"),                                     # a rate number with the pressure inlet
    (["fluid_inlet=pump"], "fluid_inlet"),
    (["start=open"], "start"),
    (["t_max=0"], "t_max"), (["t_max=-5"], "t_max"), (["t_max=nan"], "t_max"),
    (["stop_at_arrest=1"], "stop_at_arrest"),
    (["plug_entry_max=1.5"], "plug_entry_max"), (["plug_tip_min=-0.1"], "plug_tip_min"),
    (["plug_entry_max=0.8", "plug_tip_min=0.5"], "plug_tip_min"),
    (["bisect_below=[]"], "bisect_below"), (['bisect_below=["plug"]'], "bisect_below"),
    (['bisect_below=["entry","mid","tip","none","leakoff_arrest"]'], "bisect_below"),
])
def test_plan_leakoff_keys_invalid(case, param):
    with pytest.raises(InputError) as e:
        load(None, case)
    assert e.value.param == param and param in str(e.value)


# ===================================================================================== rays
def test_ray_spec_carries_the_leakoff_keys():
    plan = Plan(C=(0.0, 0.05), Qn=1.0, start="griffith", t_max=30.0, stop_at_arrest=True)
    s = ray_spec(plan, 2.5, 0.2, 0.05)
    assert (s["C"], s["Qn"], s["fluid_inlet"], s["Qr"]) == (0.05, 1.0, "pressure", 0.0)
    assert (s["start"], s["t_max"], s["stop_at_arrest"]) == ("griffith", 30.0, True)
    # a converged spec names no scheme, subcells only when it is not 1, coupling only when it
    # is not split, plug_length and dphib_fall_max only when they are not 0 (so that the specs,
    # and their run-store hashes, of plans without them are as before them)
    assert set(SPEC_DEFAULTS) - {"scheme", "subcells", "coupling", "plug_length",
                                 "dphib_fall_max", "dw_thin"} <= set(s)
    assert [x["C"] for x in jobs.sweep_specs(plan)] == [0.0] * len(plan.lams()) + [0.05] * len(plan.lams())


def test_ray_kind():
    """What a record ends in: its plug kind, else the leak-off arrest, else none; a record
    from before leak-off (no outcome) is its plug kind."""
    assert ray_kind(dict(plug="mid", outcome="plug")) == "mid"
    assert ray_kind(dict(plug="none", outcome="leakoff_arrest")) == "leakoff_arrest"
    assert ray_kind(dict(plug="none", outcome="none")) == "none"
    assert ray_kind(dict(plug="failed", outcome="failed")) == "failed"
    assert ray_kind(dict(plug="tip")) == "tip" and ray_kind(dict(plug="none")) == "none"


def test_old_spec_means_no_leakoff():
    """A spec written before the leak-off keys existed runs as C = 0 with the paper's inlet
    and its entry/tip split at x = l/2 (the solver's rule then)."""
    plan = Plan(name="t", Phi=(0.2,), lam=(10.0,), l_max=20.0, n=8, n_tip=2, positions=8,
                plug_entry_max=0.5, plug_tip_min=0.5)
    new = ray_spec(plan, 10.0, 0.2)
    old = {k: v for k, v in new.items() if k not in SPEC_DEFAULTS}
    a, b = run_ray(new), run_ray(old)
    assert a["status"] == b["status"] == "success", (a["message"], b["message"])
    for k in ("plug", "outcome", "t_entry", "l_entry", "n_steps", "phib_max", "efficiency"):
        assert a[k] == b[k], k
    assert a["series"] == b["series"]
    assert a["efficiency"] == pytest.approx(1.0, abs=1e-12)    # no leak-off: all fluid stored
    assert a["leaked"] == 0.0 and a["pump_switches"] == 0 and a["outcome"] == "none"


# ===================================================================================== cube
def test_cube_with_a_C_axis_round_trips(syn):
    """netCDF4 round trip; CF attributes on C; flag meanings with the new codes, each one
    blank-separated word; ray variables (Phi, C, lam[, logl]) and lam_c (Phi_c, C)."""
    back, path, ds = syn
    xrt.assert_identical(ds, back)
    import netCDF4
    with netCDF4.Dataset(path) as nc:
        assert nc.variables["state"].dimensions == ("Phi", "C", "lam", "logl")
        assert nc.variables["plug"].dimensions == ("Phi", "C", "lam")
        assert nc.variables["lambda_c"].dimensions == ("Phi_c", "C")
        assert nc.variables["C"].units == "1" and "leak-off" in nc.variables["C"].long_name
        assert "C_L" in nc.variables["C"].comment
        assert nc.Conventions.startswith("CF") and nc.fluid_inlet == "pressure"
        assert nc.pump_number_Qn == 1.0
        for v in ("state", "plug", "bisect_outcome"):
            meanings = nc.variables[v].flag_meanings.split(" ")
            assert len(meanings) == len(nc.variables[v].flag_values)
            assert all(m and "-" not in m for m in meanings), meanings
    assert set(_cube.decode(back["state"]).values()) >= {"mid_plugged", "leakoff_arrested"}
    assert set(_cube.decode(back["plug"]).values()) >= {"mid", "leakoff_arrest"}
    assert back["C"].values.tolist() == list(CS)
    for (P, C), kinds in KINDS.items():
        assert [kind_at(back, P, C, lam) for lam in LAMS] == list(kinds)
    assert back["efficiency"].sel(Phi=0.2, C=1.0).values.tolist() == [0.5] * 3
    # lam_c per (Phi, C); (0.6, 0.1) not bisected: not_run, NaN
    oc = _cube.decode(back["bisect_outcome"])
    got = {(float(P), float(C)): oc[int(back["bisect_outcome"].sel(Phi_c=P, C=C))]
           for P in back["Phi_c"].values for C in back["C"].values}
    assert got == {(0.2, 0.0): "found", (0.2, 0.1): "found", (0.2, 1.0): "found",
                   (0.6, 0.0): "found", (0.6, 0.1): "not_run", (0.6, 1.0): "no_switch"}
    assert float(back["lambda_c"].sel(Phi_c=0.2, C=0.1)) == 4.0
    assert math.isnan(float(back["lambda_c"].sel(Phi_c=0.6, C=0.1)))
    st = {(r["Phi"], r["C"]): r for r in jobs.status(path)["lambda_c"]}
    assert set(st) == set(got) - {(0.6, 0.1)} and st[(0.2, 1.0)]["lambda_c"] == 2.0


def test_cube_state_past_a_leakoff_arrest(syn):
    back = syn[0]
    s = back["state"].sel(Phi=0.2, C=1.0, lam=10.0).values
    assert s[-1] == STATE_CODES["leakoff_arrested"]
    s = back["state"].sel(Phi=0.2, C=0.1, lam=10.0).values
    assert s[-1] == STATE_CODES["mid_plugged"]


def test_old_cube_without_C_reads_as_C0(syn, tmp_path):
    """A cube in the layout before the C axis (ray variables (Phi, lam, ...), lam_c (Phi_c,))
    reads as the same cube with a length-1 C = 0 axis."""
    ds = syn[2]
    new = ds.isel(C=[0])
    old = ds.isel(C=0, drop=True)
    assert "C" not in old.dims and old["lambda_c"].dims == ("Phi_c",)
    path = tmp_path / "old.nc"
    _cube.write(old, path)
    back = _cube.read(path)
    assert back["state"].dims == ("Phi", "C", "lam", "logl")
    assert back["lambda_c"].dims == ("Phi_c", "C")
    xrt.assert_identical(back, new)
    assert predict(back, lam=10.0, Phi=0.2)["plug"] == "tip"
    paths = figures.draw(back, tmp_path / "f")
    assert sorted(p.name for p in paths) == sorted(f"fig{n}.{e}" for n in figures.PER_C
                                                   for e in ("png", "pdf"))


def test_committed_cube_reads(tmp_path):
    """The cube in outputs/ (whichever layout it has) reads with a C axis and predicts what its
    own rays say: where the two rays of the cube's lam grid around lam = 3 (Phi = 0.2, C = 0)
    end alike, the prediction is that outcome."""
    path = ROOT / "outputs" / "cube.nc"
    if not path.exists():
        pytest.skip("no committed cube")
    ds = _cube.read(path)
    assert ds["plug"].dims == ("Phi", "C", "lam") and 0.0 in ds["C"].values
    out = predict(ds, lam=3.0, Phi=0.2)
    names = dict(zip(ds["plug"].attrs["flag_values"], ds["plug"].attrs["flag_meanings"].split()))
    lams = ds["lam"].values
    k = int(np.searchsorted(lams, 3.0))
    codes = ds["plug"].sel(Phi=0.2, C=0.0).values[[k - 1, k]]
    if codes[0] == codes[1]:
        assert out["plug"] == names[int(codes[0])], (out["plug"], names[int(codes[0])])
    else:
        assert out["plug"] in ("entry", "mid", "tip", "none", "leakoff_arrest", "uncertain")


def test_cube_refuses_lambda_c_off_its_C_axis(syn):
    with pytest.raises(InputError) as e:
        _cube.with_lambda_c(syn[2], [dict(Phi=0.2, C=0.5, lambda_c=None, lo=None, hi=None,
                                          n_runs=3, outcome="no_switch")])
    assert e.value.param == "C"


# ===================================================================================== bisection
class FakeCluster:
    """evaluate_many for sweeps.bisect.search: one result per call, FIFO (as in test_sweeps)."""

    def __init__(self, kinds):
        self.kinds, self.queue, self.asked = kinds, [], []

    def __call__(self, asks):
        self.queue += asks
        self.asked += asks
        i, lam = self.queue.pop(0)
        return (i, lam), self.kinds[i](lam)


def step_map(*edges):
    """A plug-kind map: edges = (kind, up to lam), ..., (last kind, None)."""
    def kind(lam):
        for k, top in edges:
            if top is None or lam < top:
                return k
    return kind


@pytest.mark.parametrize("slots", [1, 3])
def test_bisect_per_Phi_and_C(slots):
    """One bracket per (Phi, C), all concurrent, on maps with known switches: entry -> tip;
    entry -> mid -> tip (a mid plug is not entry: lam_c is the end of the entry plugs);
    entry -> leak-off arrest (not a plug, so not entry); leak-off arrests and no plugs only
    (no switch, with the reason naming what was seen)."""
    maps = {(0.2, 0.0): (step_map(("entry", 3.3), ("tip", None)), 3.3, ["tip"]),
            (0.2, 0.1): (step_map(("entry", 1.7), ("mid", 20.0), ("tip", None)), 1.7, ["mid", "tip"]),
            (0.2, 1.0): (step_map(("entry", 0.4), ("leakoff_arrest", None)), 0.4, ["leakoff_arrest"]),
            (0.6, 1.0): (step_map(("leakoff_arrest", 5.0), ("none", None)), None, None)}
    keys = list(maps)
    brs = [Bracket(P, 1.0, 10.0, 0.02, 0.05, 2000.0, C=C) for P, C in keys]
    ev = FakeCluster([maps[k][0] for k in keys])
    search(brs, ev, slots)
    for b, k in zip(brs, keys):
        fn, truth, above = maps[k]
        rep = b.report()
        assert (rep["Phi"], rep["C"]) == k
        if truth is None:
            assert rep["outcome"] == "no_switch" and rep["lambda_c"] is None
            assert "leakoff_arrest" in rep["reason"] and "none" in rep["reason"]
        else:
            assert rep["outcome"] == "found", rep["reason"]
            assert rep["lo"] <= truth <= rep["hi"] and rep["hi"] / rep["lo"] - 1 <= 0.02 * (1 + 1e-12)
            assert b.kinds[rep["lo"]] == "entry" and b.kinds[rep["hi"]] != "entry"
            assert set(rep["above"]) <= set(above) and rep["above"], rep["above"]
            assert rep["monotone"]
    # each bracket saw only its own map (results: every run of it that came back; kinds, what
    # it decided on, may leave out the rest of its last round)
    for i, b in enumerate(brs):
        assert set(b.kinds) <= set(b.results)
        assert set(b.results) == {lam for j, lam in ev.asked if j == i} - {
            lam for j, lam in ev.queue if j == i}


def test_bisect_mid_below_tip_does_not_move_lambda_c():
    """A mid plug between the entry plugs and the tip plugs leaves lam_c where the entry
    plugs end; without the mid band the same entry edge gives the same lam_c."""
    with_mid = Bracket(0.2, 1.0, 10.0, 0.01, 0.05, 2000.0)
    search([with_mid], FakeCluster([step_map(("entry", 2.0), ("mid", 6.0), ("tip", None))]), 2)
    without = Bracket(0.2, 1.0, 10.0, 0.01, 0.05, 2000.0)
    search([without], FakeCluster([step_map(("entry", 2.0), ("tip", None))]), 2)
    assert with_mid.outcome == without.outcome == "found"
    assert with_mid.lambda_c == pytest.approx(2.0, rel=0.01)
    assert without.lambda_c == pytest.approx(2.0, rel=0.01)


@pytest.mark.parametrize("below, edges, truth, above", [
    (("entry", "mid"), (("entry", 1.7), ("mid", 20.0), ("tip", None)), 20.0, ["tip"]),
    (("entry", "mid", "tip"), (("entry", 0.5), ("tip", 7.0), ("leakoff_arrest", 90.0),
                               ("none", None)), 7.0, ["leakoff_arrest", "none"]),
    (("entry",), (("entry", 1.7), ("mid", 20.0), ("tip", None)), 1.7, ["mid", "tip"]),
])
def test_bisect_other_switches(below, edges, truth, above):
    """bisect_below chooses the switch: the kinds below it are `below`, everything else is
    above; the same search finds the edge the map has there."""
    b = Bracket(0.2, 1.0, 10.0, 0.02, 0.05, 2000.0, C=0.1, below=below)
    search([b], FakeCluster([step_map(*edges)]), 2)
    rep = b.report()
    assert rep["outcome"] == "found", rep["reason"]
    assert rep["lo"] <= truth <= rep["hi"] and rep["below"] == sorted(below)
    assert b.kinds[rep["lo"]] in below and b.kinds[rep["hi"]] not in below
    assert set(rep["above"]) <= set(above)


def test_bisect_other_switch_no_switch_reason():
    b = Bracket(0.2, 1.0, 10.0, 0.02, 0.05, 2000.0, below=("entry", "mid", "tip"))
    search([b], FakeCluster([lambda lam: "none"]), 1)
    assert b.outcome == "no_switch" and "entry/mid/tip" in b.reason


def test_cube_keeps_its_switch(syn):
    """lam_c's attribute below_kinds names the switch; merging a bisection of another switch
    into the cube is refused."""
    ds = syn[2]
    assert _cube.below_kinds(ds) == ("entry",) and ds["lambda_c"].attrs["below_kinds"] == "entry"
    with pytest.raises(InputError) as e:
        _cube.with_lambda_c(ds, [dict(Phi=0.2, C=0.1, below=["entry", "mid"], lambda_c=9.0,
                                      lo=8.9, hi=9.1, n_runs=3, outcome="found")])
    assert e.value.param == "bisect_below"
    fresh = _cube.with_lambda_c(ds.drop_dims("Phi_c"), [dict(
        Phi=0.2, C=0.1, below=["entry", "mid"], lambda_c=30.0, lo=29.0, hi=31.0, n_runs=3,
        outcome="found")])
    assert _cube.below_kinds(fresh) == ("entry", "mid")
    # predict with that switch: below lam_c entry or mid, the cube's ray decides
    assert predict(fresh, lam=10.0, Phi=0.2, C=0.1)["plug"] == "mid"
    assert predict(fresh, lam=1.0, Phi=0.2, C=0.1)["plug"] == "entry"
    assert predict(fresh, lam=2.0, Phi=0.2, C=0.1)["plug"] == "uncertain"   # entry and mid below
    assert predict(fresh, lam=100.0, Phi=0.2, C=0.1)["plug"] == "tip"


# ===================================================================================== predict
def test_predict_on_a_C_slice(syn):
    ds = syn[0]
    out = predict(ds, lam=10.0, Phi=0.2, C=0.1)
    assert out["C"] == 0.1 and out["C_slices"] == [0.1]
    assert out["lambda_c"] == pytest.approx(4.0) and out["plug"] == "mid"   # the cube's ray
    assert out["ray"]["plug"] == "mid" and out["ray"]["t_plug_Tstar"] == pytest.approx(2.0)
    assert predict(ds, lam=1.0, Phi=0.2, C=1.0)["plug"] == "entry"
    assert predict(ds, lam=30.0, Phi=0.2, C=1.0)["plug"] == "leakoff_arrest"  # rays above: one kind
    assert predict(ds, lam=30.0, Phi=0.2, C=0.1)["plug"] == "uncertain"       # mid and tip above
    assert predict(ds, lam=30.0, Phi=0.2, C=0.0)["plug"] == "tip"
    assert predict(ds, lam=30.0, Phi=0.2)["C"] == 0.0                         # default C = 0
    assert out["cube_fluid_inlet"] == "pressure" and out["cube_Qn"] == 1.0
    # the answer names the resolution the cube's rays ran on (its plan's mesh, sub-cells,
    # particle transport)
    assert out["cube_resolution"] == dict(n=8, n_tip=2, tip_cell=SYN_PLAN.tip_cell,
                                          tip_ratio=SYN_PLAN.tip_ratio, subcells=1,
                                          transport="godunov", transport_stepping="implicit",
                                          coupling="split", dphib_fall_max=0.0, dw_thin=1e-3)


def test_predict_names_the_cubes_subcells(syn):
    """A cube built by a plan with particle sub-cells and the MUSCL transport says so in every
    answer; a cube without
    a recorded plan answers None there rather than guessing."""
    from dataclasses import replace
    ds = _cube.build(replace(SYN_PLAN, subcells=32, transport="muscl"),
                     [fake_record(SYN_PLAN, lam, P, C, k) for (P, C), kinds in KINDS.items()
                      for lam, k in zip(LAMS, kinds)], LAMBDA_C)
    res = predict(ds, lam=10.0, Phi=0.2, C=0.1)["cube_resolution"]
    assert res["subcells"] == 32 and res["transport"] == "muscl"
    ds = _cube.build(replace(SYN_PLAN, subcells=32, transport="muscl", dphib_fall_max=0.05),
                     [fake_record(SYN_PLAN, lam, P, C, k) for (P, C), kinds in KINDS.items()
                      for lam, k in zip(LAMS, kinds)], LAMBDA_C)
    assert predict(ds, lam=10.0, Phi=0.2, C=0.1)["cube_resolution"]["dphib_fall_max"] == 0.05
    bare = ds.copy()
    del bare.attrs["plan"]
    assert predict(bare, lam=10.0, Phi=0.2, C=0.1)["cube_resolution"] is None


def test_plugmap_legend_names_the_bisected_switch(syn):
    """The plug map's lam_c marker names the switch the cube's bisection looked for: the
    paper's entry -> not entry, or the leak-off plan's not entry -> entry (bisect_below)."""
    ds = syn[0]
    assert figures.switch_label(ds) == r"entry $\to$ not entry"
    rev = ds.copy()
    rev["lambda_c"] = rev["lambda_c"].assign_attrs(below_kinds="mid tip none leakoff_arrest")
    assert figures.switch_label(rev) == r"not entry $\to$ entry"
    rev["lambda_c"] = rev["lambda_c"].assign_attrs(below_kinds="entry mid")
    assert figures.switch_label(rev) == r"entry/mid $\to$ tip/none/leakoff arrest"


def _striped_cube(kinds, lambda_c):
    """A one-slice synthetic cube (Phi = 0.2, C = 0.1) whose rays at lam = 1, 10, 100, 1000
    end in `kinds`: a map that is not one block of each kind."""
    from dataclasses import replace
    plan = replace(SYN_PLAN, Phi=(0.2,), C=(0.1,), lam=(1.0, 10.0, 100.0, 1000.0),
                   bisect_Phi=(0.2,))
    recs = [fake_record(plan, lam, 0.2, 0.1, k) for lam, k in zip(plan.lam, kinds)]
    return _cube.build(plan, recs, [dict(Phi=0.2, C=0.1, n_runs=9, **lambda_c)])


def test_predict_reads_the_cube_rays_where_the_map_is_not_one_block():
    """Off a cube ray, without a switch, two neighbouring rays of one kind give that kind and
    of two kinds "uncertain" (never a "none" the cube does not show); with a switch, a cube ray
    of a kind the switch does not put on its side wins, and neighbours of such a kind make the
    answer uncertain."""
    none = dict(lambda_c=None, lo=None, hi=None, outcome="no_switch")
    ds = _striped_cube(("none", "tip", "tip", "entry"), none)
    assert predict(ds, lam=30.0, Phi=0.2, C=0.1)["plug"] == "tip"            # tip | tip
    out = predict(ds, lam=300.0, Phi=0.2, C=0.1)                              # tip | entry
    assert out["plug"] == "uncertain" and "phasemap run" in out["note"]
    assert predict(ds, lam=1000.0, Phi=0.2, C=0.1)["plug"] == "entry"        # the ray itself
    found = dict(lambda_c=4.0, lo=3.9, hi=4.1, outcome="found")              # entry -> not entry
    ds = _striped_cube(("entry", "tip", "entry", "tip"), found)
    assert predict(ds, lam=1.0, Phi=0.2, C=0.1)["plug"] == "entry"
    out = predict(ds, lam=100.0, Phi=0.2, C=0.1)                              # an entry ray above
    assert out["plug"] == "entry" and "not one block" in out["note"]
    out = predict(ds, lam=300.0, Phi=0.2, C=0.1)                              # entry | tip above
    assert out["plug"] == "uncertain" and "entry" in out["note"]
    assert predict(ds, lam=12.0, Phi=0.2, C=0.1)["plug"] == "uncertain"      # tip | entry above


def test_predict_between_C_slices(syn):
    """Between two slices: their common kind, lam_c linear in C; different kinds: uncertain."""
    ds = syn[0]
    out = predict(ds, lam=1.0, Phi=0.2, C=0.05)             # entry at C = 0 and at C = 0.1
    assert out["plug"] == "entry" and out["C_slices"] == [0.0, 0.1]
    assert out["lambda_c"] == pytest.approx(3.5) and out["lambda_c_lo"] == pytest.approx(3.4)
    assert "ray" not in out
    out = predict(ds, lam=10.0, Phi=0.2, C=0.05)            # tip at 0, mid at 0.1
    assert out["plug"] == "uncertain" and out["plug_at_C_slices"] == ["tip", "mid"]
    assert "phasemap bisect --Phi 0.2 --C 0.05" in out["note"]
    out = predict(ds, lam=10.0, Phi=0.2, C=0.55)            # lam_c 4 and 2: linear in C
    assert out["lambda_c"] == pytest.approx(3.0)


@pytest.mark.parametrize("C", [1.5, 10.0])
def test_predict_outside_the_C_range(syn, C):
    with pytest.raises(OutOfRange) as e:
        predict(syn[0], lam=10.0, Phi=0.2, C=C)
    assert e.value.param == "C"
    assert f"phasemap bisect --Phi 0.2 --C {C:g}" in e.value.command


def test_predict_at_a_C_not_bisected_at_this_Phi(syn):
    with pytest.raises(OutOfRange) as e:
        predict(syn[0], lam=10.0, Phi=0.6, C=0.1)
    assert e.value.param == "Phi" and "--C 0.1" in e.value.command


@pytest.mark.parametrize("C", [-0.1, float("nan"), float("inf")])
def test_predict_bad_C(syn, C):
    with pytest.raises(InputError) as e:
        predict(syn[0], lam=10.0, Phi=0.2, C=C)
    assert e.value.param == "C" and not isinstance(e.value, OutOfRange)


def test_predict_physical_with_CL(syn):
    CL = 5e-6                   # Cn = 0.19: between the synthetic cube's slices 0.1 and 1
    p = Physical(**PHYS, CL=CL)
    Cn = p.groups()["Cn"]
    assert 0.1 < Cn < 1.0
    out = predict(syn[0], physical=p)
    assert out["C"] == pytest.approx(Cn) and out["C_slices"] == [0.1, 1.0]
    with pytest.raises(InputError) as e:
        predict(syn[0], physical=p, C=0.5)
    assert e.value.param == "C"


def _phys_args(**kw):
    return [a for k, v in {**PHYS, **kw}.items() for a in (f"--{k}", str(v))]


def test_cli_predict_C_and_CL(syn):
    path = syn[1]
    r = phasemap("predict", "--lam", "1", "--Phi", "0.2", "--C", "0.05", "--cube", path, "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["plug"] == "entry" and out["C"] == 0.05
    assert out == predict(syn[0], lam=1.0, Phi=0.2, C=0.05)
    r = phasemap("predict", *_phys_args(), "--CL", "2.6e-6", "--cube", path, "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["C"] == pytest.approx(Physical(**PHYS, CL=2.6e-6).groups()["Cn"])
    r = phasemap("predict", "--lam", "1", "--Phi", "0.2", "--C", "0.05", "--cube", path)
    assert r.returncode == 0 and "C = 0.05" in r.stdout
    assert "the cube's resolution: n = 8 + 2 tip cells" in r.stdout      # SYN_PLAN's mesh
    assert "1 particle sub-cell per cell" in r.stdout


@pytest.mark.parametrize("args, name, bisect", [
    (["--lam", "10", "--Phi", "0.2", "--C", "5"], "C", True),            # above the cube's C
    (["--CL", "1e-3"], "C", True),                                       # Cn = 39 > 1
    (["--lam", "10", "--Phi", "0.2", "--C", "-1"], "C", False),
    (["--lam", "10", "--Phi", "0.2", "--CL", "1e-6"], "CL", False),      # --CL needs the physical set
    (["--CL", "-1e-6"], "CL", False),
    (["--CL", "1e-6", "--C", "0.1"], "CL", False),
])
def test_cli_predict_C_errors(syn, args, name, bisect):
    if "--lam" not in args:
        args = _phys_args() + args
    r = phasemap("predict", *args, "--cube", syn[1])
    assert r.returncode == 2, r.stderr
    assert f"invalid {name}=" in r.stderr and r.stdout == ""
    assert ("phasemap bisect" in r.stderr) == bisect
    assert len(r.stderr.strip().splitlines()) == 1


# ===================================================================================== figures
def test_figures_per_C_slice_and_the_plug_map(syn, tmp_path):
    ds = syn[0]
    paths = figures.draw(ds, tmp_path)
    want = ([f"fig{n}{s}.{e}" for s in ("", "_C0.1", "_C1") for n in figures.PER_C
             for e in ("png", "pdf")] +
            [f"fig_plugmap_Phi{P}.{e}" for P in ("0.2", "0.6") for e in ("png", "pdf")])
    assert sorted(p.name for p in paths) == sorted(want)
    for p in paths:
        assert p.stat().st_size > 1000, p
    again = figures.draw(ds, tmp_path / "again", which=("10", "plugmap"))
    assert len(again) == 2 * (3 + 2)
    for p in again:                                         # deterministic
        assert p.read_bytes() == (tmp_path / p.name).read_bytes(), p.name
    assert figures.slice_suffix(ds, 0) == "" and figures.slice_suffix(ds, 2) == "_C1"
    # a cube whose only slice has leak-off keeps the unsuffixed names
    only = ds.isel(C=[1])
    assert figures.slice_suffix(only, 0) == ""
    assert "0.1" in figures._ctag(only.isel(C=0))


def test_plug_map_legend_lists_every_state():
    names = [k for k, _, _ in figures.plug_legend()]
    assert set(names) == {n.replace("-", "_") for n in PLUG_CODES}
    assert {"entry", "mid", "tip", "none", "leakoff_arrest"} <= set(names)
    colours = [c for _, _, c in figures.plug_legend()]
    assert len(set(colours)) == len(colours)                # distinct colours
    labels = [lab for _, lab, _ in figures.plug_legend()]
    assert len(set(labels)) == len(labels)


def test_state_legend_has_the_leakoff_states_only_with_leakoff(syn):
    ds = syn[0]
    with_leak = [k for k, _, _ in figures.state_legend(ds.isel(C=1).assign_attrs(has_leakoff=1))]
    assert {"mid_plugged", "leakoff_arrested"} <= set(with_leak)
    assert {"mid_plugged", "leakoff_arrested"} <= set(k for k, _, _ in figures.state_legend(ds))
    clean = ds.isel(C=[0]).copy(deep=True)
    clean["state"].values[:] = np.minimum(clean["state"].values, STATE_CODES["tip_plugged"])
    assert [k for k, _, _ in figures.state_legend(clean)] == list(figures.BASE_STATES)
    codes = set(STATE_CODES) - {"not_run"}
    assert codes == set(figures.STATE_COLOURS) == set(figures.STATE_LABELS)


def test_cli_figures_plugmap(syn, tmp_path):
    r = phasemap("figures", "plugmap", "--cube", syn[1], "--out", tmp_path)
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        f"fig_plugmap_Phi{P}.{e}" for P in ("0.2", "0.6") for e in ("png", "pdf"))


# ===================================================================================== real runs
TINY_LK = Plan(name="tlk", Phi=(0.2,), lam=(1.0, 10.0), C=(0.005, 0.01), l_max=20.0, n=8,
               n_tip=2, positions=8, start="griffith", Qn=1.0, t_max=50.0,
               bisect_Phi=(0.2,), bisect_tol=0.1)


@pytest.fixture(scope="module")
def real_lk(tmp_path_factory):
    out = tmp_path_factory.mktemp("lk") / "cube.nc"
    ds, summary = jobs.sweep(TINY_LK, out, workers=2, quiet=True)
    return out, ds, summary


def test_tiny_leakoff_sweep_on_dask(real_lk):
    """Two small leak-off numbers through the dask driver: the cube has them on its C axis,
    every ray ran, lost fluid to leak-off (0 < efficiency < 1; fluid balance closed with
    the leaked volume to 1e-10), lam_c was bisected at both C, and a ray of the cube is the
    ray run directly."""
    out, ds, summary = real_lk
    assert summary["failed"] == 0 and summary["runs"] == 4
    assert ds["C"].values.tolist() == [0.005, 0.01]
    assert ds["plug"].dims == ("Phi", "C", "lam")
    eff = ds["efficiency"].values
    assert np.all((eff > 0.0) & (eff < 1.0)), eff
    assert np.all(ds["leaked"].values > 0.0)
    # more leak-off, less fluid stored (same rays, twice the leak-off number)
    assert np.all(eff[:, 1] < eff[:, 0])
    assert np.all(ds["mass_error"].values < 1e-10)      # stored + leaked = injected
    assert np.all(ds["pump_switches"].values >= 1)      # Qn = 1: the pump limit engages
    st = jobs.status(out)
    assert {(r["Phi"], r["C"]) for r in st["lambda_c"]} == {(0.2, 0.005), (0.2, 0.01)}
    assert all(r["outcome"] in ("found", "no_switch") for r in st["lambda_c"])
    rec = run_ray(ray_spec(TINY_LK, 10.0, 0.2, 0.01))
    assert kind_at(ds, 0.2, 0.01, 10.0) == ray_kind(rec)
    assert float(ds["efficiency"].sel(Phi=0.2, C=0.01, lam=10.0)) == rec["efficiency"]
    assert ds["state"].sel(Phi=0.2, C=0.01, lam=10.0).values.tolist() == rec["series"]["state"]
    # what holds each jam (sweeps.rays.JAM_CODES): recorded for every plugged ray, no_jam else
    jam = _cube.decode(ds["jam_mechanism"])
    for v, kind in zip(ds["jam_mechanism"].values.ravel(), ds["plug"].values.ravel()):
        plugged = _cube.decode(ds["plug"])[int(kind)] in ("entry", "mid", "tip")
        assert (jam[int(v)] in JAM_MECHANISMS) if plugged else jam[int(v)] == "no_jam"
    got = jam[int(ds["jam_mechanism"].sel(Phi=0.2, C=0.01, lam=10.0))]
    assert got == (rec["plug_mechanism"] or "no_jam")


def test_cli_bisect_with_C_into_the_cube(real_lk, tmp_path):
    """`phasemap bisect --Phi P --C C --cube`: merged at (P, C); a C off the cube's axis is
    refused (exit 2, nothing run)."""
    import shutil
    src = real_lk[0]
    cube = tmp_path / "cube.nc"
    shutil.copy(src, cube)
    shutil.copytree(src.with_suffix(".runs"), cube.with_suffix(".runs"))
    r = phasemap("bisect", "--Phi", "0.4", "--C", "0.01", "--tol", "0.1", "--no-error-bar",
                 "--cube", cube, "--json", timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    rep = json.loads(r.stdout)
    assert rep["Phi"] == 0.4 and rep["C"] == 0.01 and rep["cube"] == str(cube)
    st = {(x["Phi"], x["C"]) for x in jobs.status(cube)["lambda_c"]}
    assert st == {(0.2, 0.005), (0.2, 0.01), (0.4, 0.01)}
    r = phasemap("bisect", "--Phi", "0.4", "--C", "0.3", "--cube", cube)
    assert r.returncode == 2 and "invalid C=" in r.stderr


def test_cli_bisect_with_C_defaults_to_the_leakoff_plan(tmp_path):
    """Without --plan, `bisect --C C > 0` runs the leak-off plan (open start, pump limit),
    since the paper's closed start cannot run with leak-off; the runs are at that C."""
    store = tmp_path / "store"
    env_args = ("--Phi", "0.2", "--C", "0.01", "--tol", "0.1", "--no-error-bar", "--json",
                "n=8", "n_tip=2", "l_max=20", "t_max=50")
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""),
               PHASEMAP_STORE=str(store))
    r = subprocess.run([sys.executable, "-m", "phasemap", "bisect", *env_args], capture_output=True,
                       text=True, timeout=300, env=env, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-2000:]
    rep = json.loads(r.stdout)
    assert rep["C"] == 0.01 and rep["outcome"] in ("found", "no_switch")
    specs = [json.loads(p.read_text())["spec"] for p in store.glob("*.json")]
    assert len(specs) == rep["n_runs"] > 0
    leak = load(PLANS / "leakoff.toml")
    for s in specs:
        assert (s["C"], s["start"], s["Qn"], s["t_max"]) == (0.01, leak.start, leak.Qn, 50.0)


# ===================================================================================== reproduce
def test_cli_reproduce_only_bad_part(tmp_path):
    r = phasemap("reproduce", "--only", "nonsense", "--out", tmp_path / "o")
    assert r.returncode == 2 and "only" in r.stderr
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_reproduce_only_leakoff(tmp_path):
    """`phasemap reproduce --only leakoff`: the leak-off cube with its C axis and its figures
    (per C slice and the plug map) in OUT/leakoff/, nothing of the paper's part."""
    plan = tmp_path / "lk.toml"
    plan.write_text('[plan]\nname = "lk"\nPhi = [0.2]\nC = [0.0, 0.01]\nQn = 1.0\n'
                    'start = "griffith"\nt_max = 50.0\nlam = [1.0, 10.0]\nl_max = 20.0\nn = 8\n'
                    'n_tip = 2\npositions = 8\nbisect_Phi = [0.2]\nbisect_tol = 0.1\n')
    out = tmp_path / "out"
    r = phasemap("reproduce", "--only", "leakoff", "--leakoff-plan", plan, "--out", out,
                 timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    assert sorted(p.name for p in out.iterdir()) == ["leakoff"]
    ds = _cube.read(out / "leakoff" / "cube.nc")
    assert ds["C"].values.tolist() == [0.0, 0.01]
    names = {p.name for p in (out / "leakoff").iterdir()}
    for n in figures.PER_C:
        assert {f"fig{n}.png", f"fig{n}_C0.01.png"} <= names
    assert "fig_plugmap_Phi0.2.png" in names
    assert "[leakoff]" in r.stdout and "4 computed now" in r.stdout


@pytest.mark.parametrize("case", [["n_tip=28"], ["tip_cell=1e-6"]])
def test_leakoff_plan_refuses_a_grading_over_the_substep_budget(case):
    """The leak-off plan's rays (open start, t_max, pump limit, per C) are built by the same
    sweeps.rays.ray_options the run uses, so the explicit transport sub-step budget
    (solver.simulate.check_substep_budget) refuses their grading too, naming n_tip, when the
    transport steps explicitly."""
    from solver.simulate import SUBSTEP_BUDGET
    with pytest.raises(InputError) as e:
        load(PLANS / "leakoff.toml", case + ['transport_stepping="explicit"'])
    assert e.value.param == "n_tip" and f"{SUBSTEP_BUDGET:.0e}" in str(e.value)


def test_ray_options_are_the_runs_options():
    """The Options the plan checks are those of the run: the leak-off keys reach them, and a
    spec from before leak-off gets the old meaning (closed start, entry/tip split at l/2)."""
    from sweeps.rays import SPEC_DEFAULTS, ray_options
    p = load(PLANS / "leakoff.toml")
    spec = ray_spec(p, 3.0, 0.2, 0.1, what="plug")
    opt = ray_options(spec)
    assert (opt.start, opt.t_end, opt.stop_at_arrest, opt.plug_entry_max, opt.plug_tip_min,
            opt.n_tip) == (p.start, p.t_max, p.stop_at_arrest, p.plug_entry_max,
                           p.plug_tip_min, spec["n_tip"])
    old = {k: v for k, v in spec.items() if k not in SPEC_DEFAULTS}
    o2 = ray_options(old)
    assert (o2.start, o2.plug_entry_max, o2.plug_tip_min) == ("closed", 0.5, 0.5)


def test_leakoff_ladder_rows_shape_and_errors():
    """`phasemap convergence`'s leak-off ladder (plumbing): every quantity on every rung, the
    error column |value / reference - 1| against the last rung, NaN where an event is missing
    (a horizon before the plug) or the reference is 0 and the value not, the pile's peak at the probe time finite and in [0, 1]."""
    import math
    from phasemap.convergence import leakoff_rows
    rows = leakoff_rows(cases={"table2-midplug": (3.0, 2.5)}, ladder=((1, "godunov"), (1, "muscl")),
                        sensitivity=False, base=dict(n=8, n_tip=2, growth=0.004, dphib_max=0.02))
    names = {r[0] for r in rows}
    assert len(rows) == 2 * len(names) and len(names) == 7
    for q, mesh, res, v, ref, err, wall in rows:
        assert res.startswith(("godunov n=8+2", "muscl n=8+2")) and wall > 0
        if "peak phibar at" in q:
            assert 0.0 <= v <= 1.0
        if math.isfinite(v) and math.isfinite(ref) and ref != 0.0:
            assert err == abs(v / ref - 1.0)
        elif ref == 0.0:                     # no particles yet on the reference rung
            assert err == 0.0 if v == 0.0 else math.isnan(err)
        else:
            assert math.isnan(err)
    assert any("t_plug" in r[0] and math.isnan(r[3]) for r in rows)   # no plug by 3 s


def test_near_jam_counts_the_approach_and_its_releases():
    """Result.near_jam on a made-up peak series: the first time within 0.01 of plug_phib, and
    each fall back below that before the plug; a plug at t cuts the series there."""
    import dataclasses
    from solver.simulate import Options, simulate
    from solver.params import Dimensionless
    r = simulate(Dimensionless(K0=5.0, A0=10.0, Phi=0.2), Options(n=8, l_end=1.05))
    t = np.arange(8.0)
    peak = np.array([0.5, 0.985, 0.975, 0.982, 0.97, 0.981, 0.992, 0.999])
    fake = dataclasses.replace(r, t=t, phib_peak=peak, events=[])
    assert fake.near_jam() == (1.0, 2)
    plug = dict(kind="plug", t=6.0, l=1.0, x=0.5, where="mid", phib=0.992, by="jam")
    assert dataclasses.replace(fake, events=[plug]).near_jam() == (1.0, 2)
    assert dataclasses.replace(fake, phib_peak=0.5 * peak).near_jam() == (None, 0)
    cut = dict(plug, t=2.0)                     # nothing after the plug counts
    assert dataclasses.replace(fake, events=[cut]).near_jam() == (1.0, 1)


def test_deposit_plug_is_the_first_state_with_the_packed_length():
    """Options.plug_length (the deposit-size criterion kept for comparison): the plug of a run
    with it is the first recorded state at which the packed length series of the same run
    without it reaches plug_length (the same steps up to there), by "deposit", located at the
    deposit's centroid, and earlier than the jammed cell here; bad values name the parameter."""
    from phasemap import cases
    from solver.params import InputError
    from solver.simulate import Options, simulate
    ph = cases.physical("table2-midplug")
    base = dict(n=12, n_tip=4, t_end=12.0 / ph.T_star)
    free = simulate(ph, Options(**base))
    got = simulate(ph, Options(**base, plug_length=0.01, stop_at_plug=True))
    k = int(np.nonzero(free.packed_length >= 0.01)[0][0])
    p = got.event("plug")
    assert p["by"] == "deposit" and p["t"] == free.t[k]
    assert np.all((free.packed_length >= 0.0) & (free.packed_length <= 1.0))
    assert free.event("plug") is not None and p["t"] < free.event("plug")["t"]
    assert 0.0 < p["x"] < p["l"]
    for kw, name in ((dict(plug_length=1.0), "plug_length"), (dict(plug_length=-0.1), "plug_length"),
                     (dict(plug_length=0.01, plug_phib=0.85), "plug_phib")):
        with pytest.raises(InputError, match=name):
            Options(**kw)


def test_convergence_only_replaces_its_part_and_keeps_the_others(tmp_path):
    """`phasemap convergence --only PART` (plumbing): the part's rows are recomputed in place,
    every other part's rows stay as they were, in the registry's order; a CSV without the
    part column is refused naming `only`, before anything is written."""
    import csv
    from phasemap.convergence import COLUMNS, InputError, run
    kept = ["kgd", "kgd l", "bounded", "n=12", "1.5", "1.25", "0.2", "0.01"]
    old = ["griffith", "griffith K_I", "bounded", "n=5", "9", "9", "0", "1"]
    with open(tmp_path / "convergence.csv", "w", newline="") as f:
        csv.writer(f).writerows([COLUMNS, kept, old])
    run(out=tmp_path, only=["griffith"])
    rows = list(csv.reader(open(tmp_path / "convergence.csv", newline="")))
    assert tuple(rows[0]) == COLUMNS
    parts = [r[0] for r in rows[1:]]
    assert parts == ["griffith"] * 15 + ["kgd"]             # 5 meshes x 3 quantities, then kgd
    assert rows[-1][:4] == kept[:4] and [float(x) for x in rows[-1][4:]] == [1.5, 1.25, 0.2, 0.01]
    assert old not in rows
    (tmp_path / "old").mkdir()
    (tmp_path / "old" / "convergence.csv").write_text("quantity,mesh\nkgd l,bounded\n")
    with pytest.raises(InputError) as e:
        run(out=tmp_path / "old", only=["griffith"])
    assert e.value.param == "out"                # the directory whose CSV does not fit
    assert (tmp_path / "old" / "convergence.csv").read_text() == "quantity,mesh\nkgd l,bounded\n"


def test_convergence_help_lists_every_part():
    """The CLI's --only help names the parts by hand (the CLI does not import the solver to
    build its parser): it must list exactly convergence.PART_NAMES, in order."""
    import re
    from phasemap import cli_maps
    from phasemap.convergence import PART_NAMES
    src = Path(cli_maps.__file__).read_text()
    text = re.search(r'Parts: (.*?)"\)', src, re.S).group(1)
    names = [n.strip() for n in re.sub(r'"\s*"', "", text).split(",")]
    assert tuple(names) == PART_NAMES


def test_plugmap_letters_every_jam_by_its_mechanism(real_lk):
    """The plug map letters each jammed ray (S / B / F, figures.mechanism_marks) and no other;
    a cube from before the mechanism was recorded has no letters."""
    ds = real_lk[1]
    marks = figures.mechanism_marks(ds, 0.2)
    plugs = _cube.decode(ds["plug"])
    jammed = [(float(lam), c) for c in range(ds["C"].size)
              for j, lam in enumerate(ds["lam"].values)
              if plugs[int(ds["plug"].values[0, c, j])] in ("entry", "mid", "tip")]
    assert [(lam, c) for lam, c, _ in marks] == jammed
    assert {m for _, _, m in marks} <= set(figures.MECHANISM_LETTERS.values())
    assert figures.mechanism_marks(ds.drop_vars("jam_mechanism"), 0.2) == []


def test_leakoff_cube_accepts_its_own_plans_bisection():
    """The shipped leak-off cube takes a bisection of its own plan (README: `phasemap bisect
    --Phi 0.2 --C 0.1 --cube outputs/leakoff/cube.nc`): the plan lists bisect_below in its own
    order, the cube sorted, and the two are the same switch; a C off its axis and another
    switch are refused, naming C and bisect_below."""
    from phasemap.cli_maps import check_mergeable
    ds = _cube.read(ROOT / "outputs" / "leakoff" / "cube.nc")
    plan = load(ROOT / "sweeps" / "plans" / "leakoff.toml")
    assert list(plan.bisect_below) != sorted(plan.bisect_below)      # the case that failed
    check_mergeable(plan, ds, 0.1)
    with pytest.raises(InputError) as e:
        check_mergeable(plan, ds, 0.05)
    assert e.value.param == "C"
    with pytest.raises(InputError) as e:
        check_mergeable(load(None, ['bisect_below=["entry"]']), ds, 0.1)
    assert e.value.param == "bisect_below"


def test_predict_C_near_a_slice_is_answered_on_it():
    """A C within C_SLICE_RTOL (1 %) of a cube slice is answered on that slice, saying so: the
    README's physical query with C_L = 2.6e-6 m/s^1/2 is C = 0.100299, the leak-off cube's 0.1
    slice; 2 % off it is between two slices."""
    from phasemap.predict import C_SLICE_RTOL
    ds = _cube.read(ROOT / "outputs" / "leakoff" / "cube.nc")
    p = Physical(E=20e9, nu=0.2, KIc=1.1e6, mu=0.05, Pw=2e6, l0=0.1, a=1.183e-4, Phi=0.2,
                 CL=2.6e-6)
    out = predict(ds, physical=p)
    assert out["C_slices"] == [0.1] and 0.0 < out["C"] / 0.1 - 1.0 < C_SLICE_RTOL
    assert "answered on the cube's slice C = 0.1" in out["note"]
    exact = predict(ds, lam=out["lam"], Phi=0.2, C=0.1)
    assert out["plug"] == exact["plug"] and out["lambda_c_outcome"] == exact["lambda_c_outcome"]
    assert predict(ds, lam=10.0, Phi=0.2, C=0.102)["C_slices"] == [0.1, 0.2]
    assert predict(ds, lam=10.0, Phi=0.2, C=0.0)["C_slices"] == [0.0]


def test_predict_check_command_runs_the_cube_ray():
    """A physical prediction carries the `phasemap run` argv of that fracture at the cube's
    numerics, inlet and end (`--plan leakoff`, its pump number as --Qmax, l/L_k = l_max
    start_Lk, t_max T*): parsed by the run command it gives the plan's Options and this
    fracture's groups, with Qn = the cube's pump number."""
    from phasemap import cli
    from sweeps.rays import plan_numerics
    ds = _cube.read(ROOT / "outputs" / "leakoff" / "cube.nc")
    plan = load(ROOT / "sweeps" / "plans" / "leakoff.toml")
    p = Physical(E=20e9, nu=0.2, KIc=1.1e6, mu=0.05, Pw=2e6, l0=0.1, a=1.183e-4, Phi=0.2,
                 CL=2.6e-6)
    argv = predict(ds, physical=p)["check_command"]
    assert argv[:2] == ["phasemap", "run"] and argv[-3:] == ["--plan", "leakoff", "--stop-at-plug"]
    values, _ = cli.resolve_inputs(cli.build_parser().parse_args(argv[1:]))
    phys = cli.make_physical(values)
    opt = cli.make_options(values, phys)
    g, want = phys.groups(), p.groups()
    assert g["Qn"] == pytest.approx(plan.Qn, rel=1e-9)
    assert all(g[k] == pytest.approx(want[k], rel=1e-9) for k in ("K0", "A0", "Cn"))
    assert opt.l_end == pytest.approx(plan.l_max * plan.start_Lk / p.l0 * p.L_k, rel=1e-9)
    assert opt.t_end == pytest.approx(plan.t_max, rel=1e-9)
    assert {k: getattr(opt, k) for k in plan_numerics(plan, opt.l_end)} == \
        plan_numerics(plan, opt.l_end)
    assert predict(ds, lam=10.0, Phi=0.2, C=0.1)["check_command"] is None   # no physical set
    # table 5's l0 = 0.1 m is the cube rays' start (l0/L_k = start_Lk); from l0 = 1 m the run
    # follows the same ray (groups lam, C, Qn) from further on, to the same SI end, and says so
    q = Physical(**{**{k: getattr(p, k) for k in ("E", "nu", "KIc", "mu", "Pw", "a", "Phi",
                                                      "CL")}, "l0": 1.0})
    out = predict(ds, physical=q)
    values, _ = cli.resolve_inputs(cli.build_parser().parse_args(out["check_command"][1:]))
    phys = cli.make_physical(values)
    opt = cli.make_options(values, phys)
    assert p.l0 / p.L_k == pytest.approx(plan.start_Lk, rel=0.01) and out["check_note"]
    assert phys.l0 == 1.0 and phys.groups()["Qn"] == pytest.approx(plan.Qn, rel=1e-9)
    assert phys.groups()["lam"] == pytest.approx(q.groups()["lam"], rel=1e-9)
    assert opt.l_end * phys.l0 == pytest.approx(plan.l_max * plan.start_Lk * p.L_k, rel=1e-9)
