"""What holds a jammed cell's particles (solver.simulate.jam_mechanism), recorded on the plug
event: the jammed (sub-)cell's opening over the particle size and the blocking function there
(eq. 2.7: B = 0 below 6a, the ramp to 8a, 1 above)."""
import dataclasses

import numpy as np
import pytest

from solver.rheology import blocking
from solver.simulate import JAM_MECHANISMS, jam_mechanism, simulate, tip_graded_faces
from solver.subgrid import sub_faces, sub_openings, uniform_offsets
from sweeps.plan import load
from sweeps.rays import ray_options, ray_params, ray_spec, run_ray
from phasemap.cli_maps import PLANS
from phasemap.plug_ladder import plan_lam


@pytest.mark.parametrize("w_over_a,name", [(0.3, "stranded"), (6.0, "stranded"),
                                           (6.001, "bridging"), (7.0, "bridging"),
                                           (7.999, "bridging"), (8.0, "free"),
                                           (40.0, "free"), (float("nan"), "stranded")])
def test_mechanism_follows_the_blocking_function(w_over_a, name):
    assert jam_mechanism(w_over_a) == name and name in JAM_MECHANISMS


COARSE = dict(n=12, n_tip=4, subcells=8)


@pytest.fixture(scope="module")
def plugged_record():
    """The leak-off plan, and its ray lam = 300, C = 0.1 (a static-crack tip plug) on a coarse
    mesh, 12 + 4 cells of 8 sub-cells, as the sweeps run it."""
    plan = load(PLANS / "leakoff.toml")
    return plan, run_ray(dict(ray_spec(plan, plan_lam(plan, 300.0), 0.2, 0.1, what="plug"),
                              **COARSE))


def test_plug_event_records_the_jammed_subcell_opening(plugged_record):
    """On a static-crack tip plug (λ = 300, 𝒞 = 0.1 of the leak-off plan, 12 + 4 cells of 8
    sub-cells): the event's w/a is the reconstructed opening of the sub-cell at x_plug over A0
    (to round-off: the same reconstruction, subgrid.sub_openings), its mechanism the one B
    gives there, and the ray record carries both."""
    plan, rec = plugged_record
    spec = ray_spec(plan, plan_lam(plan, 300.0), 0.2, 0.1, what="plug")
    prm = ray_params(spec)
    opt = dataclasses.replace(ray_options(spec), **COARSE)
    res = simulate(prm, opt)
    e = res.event("plug")
    assert res.success and e is not None and e["by"] == "jam"
    xi_f = tip_graded_faces(opt.n, opt.n_tip, opt.tip_ratio)
    off = uniform_offsets(xi_f.size - 1, opt.subcells)
    xs = sub_faces(xi_f, off)
    i = int(np.argmin(np.abs(0.5 * (xs[1:] + xs[:-1]) - e["x"] / e["l"])))
    w_sub = sub_openings(res.w, xi_f, off)[0][i]
    assert e["w_over_a"] == pytest.approx(w_sub / prm.A0, rel=1e-12)
    B = blocking(e["w_over_a"])[0]
    assert e["mechanism"] == ("stranded" if B == 0 else "bridging" if B < 1 else "free")
    assert rec["plug_mechanism"] == e["mechanism"]
    assert rec["plug_w_over_a"] == pytest.approx(e["w_over_a"], rel=1e-12)


def test_cube_predict_and_plug_map_carry_the_mechanism(plugged_record):
    """The cube built from that record: jam_mechanism (CF flags) is the record's at its ray and
    not_run at every other, plug_w_over_a its w/a; predict reports both for the ray; the plug
    map letters that one cell."""
    from phasemap import figures
    from phasemap.predict import predict
    from sweeps.cube import build, decode
    plan, rec = plugged_record
    # a bisection that found no switch at (0.2, 0.1): predict then answers from the cube's ray
    none = dict(Phi=0.2, C=0.1, lambda_c=None, lo=None, hi=None, n_runs=0, outcome="no_switch",
                below=list(plan.bisect_below))
    ds = build(plan, [rec], lambda_c=[none])
    jam = decode(ds["jam_mechanism"])
    at = dict(Phi=0.2, C=0.1, lam=rec["spec"]["lam"])
    assert jam[int(ds["jam_mechanism"].sel(**at))] == rec["plug_mechanism"]
    others = ds["jam_mechanism"].values.ravel()
    assert sorted(jam[int(v)] for v in others).count("not_run") == others.size - 1
    assert float(ds["plug_w_over_a"].sel(**at)) == rec["plug_w_over_a"]
    ray = predict(ds, lam=rec["spec"]["lam"], Phi=0.2, C=0.1)["ray"]
    assert ray["plug_mechanism"] == rec["plug_mechanism"]
    assert ray["w_plug_over_a"] == rec["plug_w_over_a"]
    row = list(ds["C"].values).index(0.1)
    letter = figures.MECHANISM_LETTERS[rec["plug_mechanism"]]
    assert figures.mechanism_marks(ds, 0.2) == [(rec["spec"]["lam"], row, letter)]
