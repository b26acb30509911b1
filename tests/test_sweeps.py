"""The sweep engine (sweeps/): bisection logic, plans, the run store, the dask sweep and its CLI.

The bisection tests drive sweeps.bisect against a synthetic plug-kind function (no solver, no
dask). The sweep tests run real (tiny) plans on real dask clusters: an embedded LocalCluster of
worker processes, and a scheduler + workers started with the `dask` command line. Every sweep
here uses a plan of n=8 cells and l/l0 <= 20 (a run takes ~0.2 s), so the cost is dominated
by starting clusters (~5 s each).
"""
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import xarray.testing as xrt

from solver.params import InputError
from sweeps import cube as _cube
from sweeps import jobs
from sweeps.bisect import Bracket, search
from sweeps.plan import Plan, load
from sweeps.rays import PLUG_CODES, STATE_CODES, ray_spec
from sweeps.store import RunStore, run_key

ROOT = Path(__file__).resolve().parents[1]
PLANS = ROOT / "sweeps" / "plans"

# the plan of every sweep below: 2 Phi x 2 rays, ~0.2 s a run
TINY = dict(name="t", Phi=(0.2, 0.4), lam=(1.0, 10.0), l_max=20.0, n=8, n_tip=2, positions=8,
            bisect_Phi=())
TINY_TOML = """[plan]
name = "t"
Phi = [0.2, 0.4]
lam = [1.0, 10.0]
l_max = 20.0
n = 8
n_tip = 2
positions = 8
bisect_Phi = []
"""


def tiny_plan(**kw):
    return Plan(**{**TINY, **kw})


def env_for_subprocess(**extra):
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env.setdefault("NUMBA_NUM_THREADS", "1")
    env.update({k: str(v) for k, v in extra.items()})
    return env


def phasemap(*args, timeout=180, **env):
    return subprocess.run([sys.executable, "-m", "phasemap", *map(str, args)], capture_output=True,
                          text=True, timeout=timeout, env=env_for_subprocess(**env), cwd=ROOT)


def no_history(ds):
    ds = ds.copy()
    ds.attrs.pop("history", None)
    return ds


# ===================================================================================== bisection
class FakeCluster:
    """evaluate_many for sweeps.bisect.search: a FIFO of asks, one result popped per call.

    kinds[i](lam) is the plug kind of bracket i at lam. Besides the calls it keeps a simulated
    clock: every run takes one time unit and starts when asked (search never has more than
    `slots` pending), so `clock` at the end is the wall time of the search in run durations."""

    def __init__(self, kinds):
        self.kinds = kinds
        self.queue = []                  # (finish time, (i, lam)), in submission order
        self.clock = 0.0
        self.calls = 0
        self.asked = []                  # every ask, in order
        self.batches = []                # the asks of each call
        self.max_pending = 0

    def __call__(self, asks):
        self.calls += 1
        self.batches.append(list(asks))
        for a in asks:
            self.queue.append((self.clock + 1.0, a))
            self.asked.append(a)
        self.max_pending = max(self.max_pending, len(self.queue))
        assert self.queue, "search asked for a result with nothing pending"
        finish, (i, lam) = self.queue.pop(0)
        self.clock = max(self.clock, finish)
        return (i, lam), self.kinds[i](lam)


def switch_at(lam_true, above="tip"):
    return lambda lam: "entry" if lam < lam_true else above


def bracket(Phi=0.2, lo=1.0, hi=10.0, tol=0.02, lam_min=0.05, lam_max=2000.0, points=2):
    return Bracket(Phi, lo, hi, tol, lam_min, lam_max, points=points)


@pytest.mark.parametrize("slots", [1, 2, 3])
@pytest.mark.parametrize("lam_true", [0.07, 3.3, 47.0, 1500.0])
def test_bisect_finds_a_known_switch(lam_true, slots):
    """outcome found, lo < lam_true <= hi (lo is an entry plug, hi is not), hi/lo - 1 <= tol;
    the start bracket [1, 10] grows when it does not hold the switch; never more than `slots`
    runs at once; no lam evaluated twice."""
    tol = 0.02
    b = bracket(tol=tol)
    ev = FakeCluster([switch_at(lam_true)])
    search([b], ev, slots)
    assert b.outcome == "found", b.reason
    assert b.lo <= lam_true <= b.hi
    assert b.kinds[b.lo] == "entry" and b.kinds[b.hi] == "tip"
    assert b.hi / b.lo - 1.0 <= tol * (1 + 1e-12)
    assert b.lo < b.lambda_c < b.hi and b.lambda_c == pytest.approx(lam_true, rel=tol)
    assert ev.max_pending <= slots
    lams = [lam for _, lam in ev.asked]
    assert len(lams) == len(set(lams)), "a lam was evaluated twice"
    assert all(0.05 <= x <= 2000.0 for x in lams)
    if lam_true < 1.0:                   # grew downward, past the start bracket
        assert min(lams) < 1.0 and b.hi <= 1.0
    elif lam_true > 10.0:                # grew upward
        assert max(lams) > 10.0 and b.lo >= 10.0
    else:                                # no growth: nothing asked outside [1, 10]
        assert 1.0 <= min(lams) and max(lams) <= 10.0
    rep = b.report()
    assert rep["outcome"] == "found" and rep["monotone"] and rep["above"] == ["tip"]
    # runs still pending when the search ends are launched but never counted as runs
    assert len(ev.queue) <= slots - 1
    assert rep["n_runs"] == len(lams) - len(ev.queue) == ev.calls
    assert rep["lo"] == b.lo and rep["hi"] == b.hi


def test_bisect_growth_is_geometric_from_the_start_bracket():
    """Bracket [1, 10], grow 4: a switch at 47 is found after evaluating 1, 10, 40, 160 (in this
    order, with one slot); one at 0.07 after 1, 10, 0.25, 0.0625."""
    for lam_true, first in ((47.0, [1.0, 10.0, 40.0, 160.0]), (0.07, [1.0, 10.0, 0.25, 0.0625])):
        b = bracket()
        ev = FakeCluster([switch_at(lam_true)])
        search([b], ev, 1)
        assert b.outcome == "found"
        assert [lam for _, lam in ev.asked[:4]] == pytest.approx(first, rel=1e-12)


@pytest.mark.parametrize("kind", ["tip", "none", "entry"])
@pytest.mark.parametrize("slots", [1, 3])
def test_bisect_reports_no_switch(kind, slots):
    """All tip / all none: grows down to lam_min and stops "no_switch"; all entry: grows up to
    lam_max. The bracket never leaves [lam_min, lam_max] and lambda_c is None."""
    b = bracket(lam_min=0.05, lam_max=2000.0)
    ev = FakeCluster([lambda lam: kind])
    search([b], ev, slots)
    assert b.outcome == "no_switch", (b.outcome, b.reason)
    assert b.lambda_c is None and b.report()["lo"] is None and b.report()["hi"] is None
    lams = [lam for _, lam in ev.asked]
    assert all(0.05 <= x <= 2000.0 for x in lams)
    if kind == "entry":
        assert max(lams) == 2000.0
    else:
        assert min(lams) == 0.05
    assert ev.calls <= 12                # 1, 10 and the growth steps only


def test_bisect_failed_run_stops_the_bracket():
    b = bracket()
    ev = FakeCluster([lambda lam: "failed" if lam > 5 else "entry"])
    search([b], ev, 1)
    assert b.outcome == "failed" and "10" in b.reason
    rep = b.report()
    assert rep["n_runs"] == 2 and rep["n_failed"] == 1 and rep["runs"]["10"] == "failed"


def test_bisect_n_runs_counts_every_run_finished_and_failed():
    """n_runs counts every run of a Phi whose result came back: the failed one, and the ones
    that came back after its outcome was decided (here: bracket 0's first k-section of [1, 10]
    has a run that fails, below 2.5, while its other interior runs are still out; bracket 1
    searches on, so those return too). Exactly the runs the cluster answered, none twice, none
    from another bracket."""
    brs = [bracket(Phi=0.2), bracket(Phi=0.4)]
    ev = FakeCluster([lambda lam: "failed" if 1.0 < lam < 2.5 else switch_at(5.0)(lam),
                      switch_at(7.0)])
    search(brs, ev, 8)
    assert brs[0].outcome == "failed" and brs[1].outcome == "found"
    answered = [a for a in ev.asked if a not in [q for _, q in ev.queue]]
    for i, b in enumerate(brs):
        rep = b.report()
        mine = [lam for j, lam in answered if j == i]
        assert rep["n_runs"] == len(mine) == len(set(mine)), (i, rep["n_runs"], mine)
        assert rep["n_failed"] == sum(ev.kinds[i](x) == "failed" for x in mine)
        assert set(rep["runs"]) == {f"{x:.12g}" for x in mine}
    late = set(brs[0].results) - set(brs[0].kinds)
    assert late, "the test needs a run of bracket 0 that came back after its outcome"
    assert brs[0].report()["n_failed"] == 1
    assert sum(b.report()["n_runs"] for b in brs) == ev.calls     # every answer counted once


def test_outcome_spelling_is_one_cf_word_everywhere():
    """The bisection's outcomes are the cube's code names as spelled (no_switch), and every
    categorical code name is one CF flag_meanings word; a hyphenated name is refused."""
    outcomes = set()
    for kinds in ([lambda lam: "tip"], [switch_at(3.0)], [lambda lam: "failed"]):
        b = bracket()
        search([b], FakeCluster(kinds), 2)
        outcomes.add(b.report()["outcome"])
    assert outcomes == {"no_switch", "found", "failed"} <= set(_cube.OUTCOME_CODES)
    for codes in (_cube.OUTCOME_CODES, PLUG_CODES, STATE_CODES):
        assert _cube._flags(codes)["flag_meanings"].split() == list(codes)
    with pytest.raises(ValueError, match="no-switch"):
        _cube._flags({"no-switch": 1})


def test_bisect_brackets_advance_concurrently():
    """Three Phi with switches at 0.3, 5 and 300, three slots: all three are found, each
    within its own tolerance, the first call already asks for all three brackets, and the
    search takes less (simulated) wall time than the three searches one after another."""
    truths = [0.3, 5.0, 300.0]
    brs = [bracket(Phi=P) for P in (0.1, 0.2, 0.4)]
    ev = FakeCluster([switch_at(t) for t in truths])
    search(brs, ev, 3)
    for b, t in zip(brs, truths):
        assert b.outcome == "found" and b.lo <= t <= b.hi and b.hi / b.lo - 1 <= 0.02 * (1 + 1e-12)
    assert {i for i, _ in ev.batches[0]} == {0, 1, 2}
    assert ev.max_pending <= 3
    sequential = 0.0
    for t in truths:
        one = FakeCluster([switch_at(t)])
        search([bracket()], one, 1)
        sequential += one.clock
    assert ev.clock < 0.6 * sequential, (ev.clock, sequential)
    # results of one bracket never leak into another (results: every run of the bracket that
    # came back; kinds, what it decided on, may leave out the rest of its last round)
    for i, b in enumerate(brs):
        assert set(b.kinds) <= set(b.results)
        assert set(b.results) == {lam for j, lam in ev.asked if j == i} - {
            lam for _, (j, lam) in ev.queue if j == i}


@pytest.mark.parametrize("lam_true", [3.3, 47.0])
def test_bisect_ksection_takes_fewer_rounds(lam_true):
    """k-section (3 points per round) on 3 slots needs fewer rounds (simulated wall time, one
    unit per run) than bisection (1 point) on 1 slot. (Each call of evaluate_many returns
    exactly one result, so the number of calls is the number of runs, which k-section
    *increases*; the rounds are what it saves.) Also fewer calls that submit work (batches)."""
    out = {}
    for slots in (1, 3):
        b = bracket(points=slots)
        ev = FakeCluster([switch_at(lam_true)])
        search([b], ev, slots)
        assert b.outcome == "found"
        out[slots] = ev
    assert out[1].clock == out[1].calls            # one at a time: one round per run
    assert out[3].clock < out[1].clock, (out[3].clock, out[1].clock)
    assert out[3].clock <= 0.75 * out[1].clock
    submits = {s: sum(1 for a in ev.batches if a) for s, ev in out.items()}
    assert submits[3] < submits[1]


# ========================================================================================= plans
@pytest.mark.parametrize("path", sorted(PLANS.glob("*.toml")), ids=lambda p: p.name)
def test_every_plan_file_loads(path):
    p = load(path)
    assert isinstance(p, Plan) and p.name and p.lams() and p.Phi
    assert all(0 < x < 1 for x in p.Phi + p.bisect_Phi)
    assert Plan.from_resolved(p.to_json()) == p


def test_plan_files_exist():
    names = {p.name for p in PLANS.glob("*.toml")}
    assert {"default.toml", "tiny.toml"} <= names


def test_plan_overrides():
    p = load(PLANS / "tiny.toml", ["n=16", "Phi=[0.1,0.3]", "inlet=printed"])
    base = load(PLANS / "tiny.toml")
    assert p.n == 16 and p.Phi == (0.1, 0.3) and p.inlet == "printed"
    assert p.lam == base.lam == (1.0, 10.0, 100.0) and p.l_max == base.l_max == 30.0
    assert load(None, ["lam_num=3", "lam_min=1", "lam_max=100"]).lams() == pytest.approx((1.0, 10.0, 100.0))
    assert load(None, ['name="x"']).name == "x"


def test_plan_lams_merge_the_KA_grid():
    p = Plan(lam=(1.0, 4.0), K=(2.0, 3.0), A=(1.0, 9.0))     # K^2/A = 4 (dup) and 1 (dup)
    assert p.lams() == (1.0, 4.0)
    p = Plan(lam=(1.0,), K=(4.0,), A=(2.0,))
    assert p.lams() == (1.0, 8.0)


@pytest.mark.parametrize("case, param", [
    (["Phi=[1.5]"], "Phi"),
    (["Phi=[0.0]"], "Phi"),
    (["n=3"], "n"),
    (["n=8.5"], "n"),
    (["lam_min=10", "lam_max=1"], "lam_max"),
    (["bisect_lo=20"], "bisect_lo"),
    (["bisect_tol=1.5"], "bisect_tol"),
    (["inlet=sideways"], "inlet"),
    (["transport_stepping=leapfrog"], "transport_stepping"),
    (["tip_ratio=1.0"], "tip_ratio"),
    (["tip_ratio=4"], "tip_ratio"),
    (["l_max=1"], "l_max"),
    (["start_Lk=0.01"], "start_Lk"),
    (["K=[1.0]"], "K"),
    (["nosuchkey=1"], "override"),
    (["n 16"], "override"),
])
def test_plan_bad_overrides_raise_input_error(case, param):
    with pytest.raises(InputError) as e:
        load(PLANS / "tiny.toml", case)
    assert e.value.param == param
    assert param in str(e.value)
    if param == "override":
        assert case[0].split("=")[0] in str(e.value)      # the offending text is named


@pytest.mark.parametrize("case", [["n=96", "n_tip=32"], ["n_tip=28"], ["tip_cell=1e-6"]])
def test_plan_refuses_a_grading_over_the_substep_budget(case):
    """n_tip (given, or grown by tip_cell on the plan's longest ray) whose smallest cell needs
    more explicit transport sub-steps than the budget: refused naming n_tip, before any run
    (the budget is the explicit kernel's: the implicit default has none)."""
    from solver.simulate import SUBSTEP_BUDGET
    load(PLANS / "default.toml", case + ["transport_stepping=\"implicit\""])
    with pytest.raises(InputError) as e:
        load(PLANS / "default.toml", case + ["transport_stepping=\"explicit\""])
    assert e.value.param == "n_tip" and "sub-steps" in str(e.value)
    assert f"{SUBSTEP_BUDGET:.0e}" in str(e.value)


def test_plan_tip_ratio_reaches_the_rays_options():
    """The plan's tip_ratio grades every ray (and the tip_cell rule counts its cells at that
    ratio); a spec written before the key existed is read as graded by 1.5."""
    from sweeps.rays import ray_options, ray_spec, tip_cells
    p = load(PLANS / "default.toml", ["tip_ratio=1.2"])
    spec = ray_spec(p, 2.5, 0.2, what="plug")
    opt = ray_options(spec)
    assert opt.tip_ratio == 1.2 and spec["tip_ratio"] == 1.2
    assert opt.n_tip == tip_cells(p.n, p.n_tip, spec["l_end"], p.tip_cell, 1.2) > p.n_tip
    old = {k: v for k, v in spec.items() if k != "tip_ratio"}
    assert ray_options(old).tip_ratio == 1.5


def test_plan_subcells_reach_the_rays_options_and_only_then_the_spec():
    """subcells = k runs every ray on k particle sub-cells; the default 1 writes nothing into
    the spec, so every spec (and its run-store hash) of a plan without it is as before."""
    from sweeps.rays import ray_options, ray_spec
    plain = ray_spec(load(PLANS / "default.toml"), 2.5, 0.2, what="plug")
    assert "subcells" not in plain and ray_options(plain).subcells == 1
    spec = ray_spec(load(PLANS / "default.toml", ["subcells=16"]), 2.5, 0.2, what="plug")
    assert spec["subcells"] == 16 and ray_options(spec).subcells == 16
    assert {k: v for k, v in spec.items() if k != "subcells"} == plain
    for bad in ("subcells=0", "subcells=2.5", "subcells=300"):
        with pytest.raises(InputError) as e:
            load(PLANS / "default.toml", [bad])
        assert e.value.param == "subcells"
    with pytest.raises(InputError) as e:
        load(PLANS / "paper.toml", ["subcells=4"])
    assert e.value.param == "subcells"


def test_plan_coupling_reaches_the_rays_options_and_only_then_the_spec():
    """coupling = "midpoint" runs every ray with the midpoint coupling (it needs sub-cells);
    the default "split" writes nothing into the spec, so every spec (and its run-store hash) of
    a plan without it is as before."""
    from sweeps.rays import ray_options, ray_spec
    plain = ray_spec(load(PLANS / "leakoff.toml"), 22.5, 0.2, 0.1, what="plug")
    assert "coupling" not in plain and ray_options(plain).coupling == "split"
    spec = ray_spec(load(PLANS / "leakoff.toml", ["coupling='midpoint'"]), 22.5, 0.2, 0.1,
                    what="plug")
    assert spec["coupling"] == "midpoint" and ray_options(spec).coupling == "midpoint"
    assert {k: v for k, v in spec.items() if k != "coupling"} == plain
    for plan, bad in (("leakoff.toml", "coupling='later'"), ("default.toml", "coupling='midpoint'")):
        with pytest.raises(InputError) as e:          # the latter: no sub-cells to couple
            load(PLANS / plan, [bad])
        assert e.value.param == "coupling"


def test_plan_fall_limit_reaches_the_rays_options_and_only_then_the_spec():
    """dphib_fall_max > 0 reaches every ray's Options (and `phasemap run --plan`'s numerics);
    0, the Options default, writes nothing into the spec, so the specs (and run-store hashes)
    of a plan without it are as before; bad values name the key."""
    from sweeps.rays import plan_numerics, ray_options, ray_spec
    plain = ray_spec(load(PLANS / "leakoff.toml", ["dphib_fall_max=0"]), 22.5, 0.2, 0.1,
                     what="plug")
    assert "dphib_fall_max" not in plain and ray_options(plain).dphib_fall_max == 0.0
    plan = load(PLANS / "leakoff.toml", ["dphib_fall_max=inf"])
    spec = ray_spec(plan, 22.5, 0.2, 0.1, what="plug")
    assert spec["dphib_fall_max"] == float("inf") and ray_options(spec).dphib_fall_max == float("inf")
    assert {k: v for k, v in spec.items() if k != "dphib_fall_max"} == plain
    assert plan_numerics(plan, 200.0)["dphib_fall_max"] == float("inf")
    for bad in ("dphib_fall_max=-0.01", "dphib_fall_max=nan", "dphib_fall_max='x'"):
        with pytest.raises(InputError) as e:
            load(PLANS / "leakoff.toml", [bad])
        assert e.value.param == "dphib_fall_max"


def test_plan_thin_share_reaches_the_rays_options_and_only_then_the_spec():
    """dw_thin other than the Options' 1e-3 (the leak-off plan's 0.01) reaches every ray's
    Options and `phasemap run --plan`'s numerics; the default writes nothing into the spec
    (the run-store hashes of plans without it are as before); bad values name the key."""
    from sweeps.rays import plan_numerics, ray_options, ray_spec
    plain = ray_spec(load(PLANS / "leakoff.toml", ["dw_thin=0.001"]), 53.35, 0.2, 0.3,
                     what="plug")
    assert "dw_thin" not in plain and ray_options(plain).dw_thin == 1e-3
    plan = load(PLANS / "leakoff.toml")
    spec = ray_spec(plan, 53.35, 0.2, 0.3, what="plug")
    assert spec["dw_thin"] == 0.01 == ray_options(spec).dw_thin == plan_numerics(plan, 200.0)["dw_thin"]
    assert {k: v for k, v in spec.items() if k != "dw_thin"} == plain
    for bad in ("dw_thin=-0.01", "dw_thin=1.0", "dw_thin=nan", "dw_thin='x'"):
        with pytest.raises(InputError) as e:
            load(PLANS / "leakoff.toml", [bad])
        assert e.value.param == "dw_thin"


def test_plan_plug_length_reaches_the_rays_options_and_only_then_the_spec():
    """plug_length > 0 marks each ray's plug by the deposit's packed length instead of the
    jammed cell (Options.plug_length); 0, the default, writes nothing into the spec. Bad values
    name the key, and plug_length needs plug_phib above the deposit's 0.9, as Options does."""
    from sweeps.rays import ray_options, ray_spec
    plain = ray_spec(load(PLANS / "leakoff.toml"), 22.5, 0.2, 0.1, what="plug")
    assert "plug_length" not in plain and ray_options(plain).plug_length == 0.0
    spec = ray_spec(load(PLANS / "leakoff.toml", ["plug_length=0.01"]), 22.5, 0.2, 0.1,
                    what="plug")
    assert spec["plug_length"] == 0.01 and ray_options(spec).plug_length == 0.01
    assert {k: v for k, v in spec.items() if k != "plug_length"} == plain
    for bad, param in (("plug_length=-0.01", "plug_length"), ("plug_length=1.0", "plug_length"),
                       ("plug_length='x'", "plug_length"), ("plug_length=nan", "plug_length")):
        with pytest.raises(InputError) as e:
            load(PLANS / "leakoff.toml", [bad])
        assert e.value.param == param
    with pytest.raises(InputError) as e:
        load(PLANS / "leakoff.toml", ["plug_length=0.01", "plug_phib=0.9"])
    assert e.value.param == "plug_phib"


def test_plan_accepts_the_finest_grading_within_the_budget():
    from solver.simulate import SUBSTEP_BUDGET, transport_substeps
    p = load(PLANS / "default.toml", ["n_tip=27", "tip_cell=1e9"])     # tip_cell adds none
    assert transport_substeps(p.n, p.n_tip) <= SUBSTEP_BUDGET < transport_substeps(p.n, 28)


def test_plan_bad_files_raise_input_error(tmp_path):
    bad = tmp_path / "unknown.toml"
    bad.write_text('[plan]\nname = "x"\nwobble = 3\n')
    with pytest.raises(InputError) as e:
        load(bad)
    assert e.value.param == "wobble" and "wobble" in str(e.value)

    mal = tmp_path / "malformed.toml"
    mal.write_text('[plan]\nname = "x\nPhi = [0.2\n')
    with pytest.raises(InputError) as e:
        load(mal)
    assert e.value.param == "plan" and str(mal) in str(e.value)

    missing = tmp_path / "missing.toml"
    with pytest.raises(InputError) as e:
        load(missing)
    assert e.value.param == "plan" and str(missing) in str(e.value)

    wrong = tmp_path / "wrong.toml"
    wrong.write_text('[plan]\nPhi = [1.5]\n')
    with pytest.raises(InputError) as e:
        load(wrong)
    assert e.value.param == "Phi"


# ===================================================================================== run store
def _spec(**kw):
    return {**ray_spec(tiny_plan(), 10.0, 0.2), **kw}


def test_store_round_trip(tmp_path):
    st = RunStore(tmp_path / "runs")
    spec = _spec()
    assert st.get(spec) is None and not st.has(spec) and len(st) == 0
    rec = dict(spec=spec, status="success", plug="tip", t_plug=1.25, l_plug=None,
               series=dict(state=[1, 2, 5], t=[0.1, None, 0.3]))
    st.put(spec, rec)
    assert st.has(spec) and len(st) == 1
    assert st.get(spec) == rec
    assert st.get(dict(reversed(list(spec.items())))) == rec      # key order does not matter
    assert RunStore(tmp_path / "runs").get(spec) == rec            # a new store object sees it
    rec2 = dict(rec, plug="entry")
    st.put(spec, rec2)                                             # overwrite in place
    assert st.get(spec) == rec2 and len(st) == 1


def test_run_key_covers_every_spec_field():
    spec = _spec()
    k0 = run_key(spec)
    assert run_key(dict(spec)) == k0
    assert run_key(_spec()) == k0                                   # deterministic
    for name, v in spec.items():
        if isinstance(v, int):
            new = v + 1
        elif isinstance(v, float) and math.isinf(v):
            new = 1e300
        elif isinstance(v, float):
            new = v * (1 + 1e-9) if v else 1e-9         # a change in the 10th digit is seen
        else:
            new = v + "x"
        assert run_key({**spec, name: new}) != k0, name
    assert run_key({**spec, "extra": 1}) != k0
    assert run_key(ray_spec(tiny_plan(), 10.0, 0.2, what="plug")) != k0
    assert run_key(ray_spec(tiny_plan(n=16), 10.0, 0.2)) != k0
    assert run_key(ray_spec(tiny_plan(inlet="printed"), 10.0, 0.2)) != k0
    # the leak-off keys: the leak-off number, the pump limit, the inlet, the end rules
    for kw in (dict(), dict(Qn=1.0), dict(t_max=50.0), dict(start="griffith"),
               dict(stop_at_arrest=True), dict(plug_entry_max=0.25), dict(fluid_inlet="rate", Qr=1.0)):
        assert run_key(ray_spec(tiny_plan(**kw), 10.0, 0.2, 0.0 if kw else 0.01)) != k0, kw
    assert ray_spec(tiny_plan(), 10.0, 0.2, 0.0) == spec          # C = 0 is the default


def test_store_writes_are_atomic(tmp_path):
    st = RunStore(tmp_path / "runs")
    for lam in (1.0, 2.0, 3.0):
        st.put(_spec(lam=lam), dict(plug="none", status="success"))
    st.put(_spec(lam=4.0), dict(plug="failed", status="failed"), failed=True)
    # a write that dies half-way (the record cannot be serialised) leaves nothing behind
    with pytest.raises(TypeError):
        st.put(_spec(lam=5.0), dict(plug="none", bad=object()))
    assert not st.has(_spec(lam=5.0))
    with pytest.raises(TypeError):
        st.put(_spec(lam=1.0), dict(plug="none", bad=object()))
    assert st.get(_spec(lam=1.0)) == dict(plug="none", status="success")   # old record intact
    leftovers = [p for p in (tmp_path / "runs").rglob("*") if p.name.startswith(".tmp-")]
    assert leftovers == []
    for p in (tmp_path / "runs").rglob("*.json"):
        json.loads(p.read_text())                                  # every file is whole JSON
    assert len(st) == 3


def test_store_failed_runs_do_not_count(tmp_path):
    st = RunStore(tmp_path / "runs")
    spec = _spec(lam=7.0)
    st.put(spec, dict(spec=spec, status="failed", plug="failed", message="boom"), failed=True)
    assert st.get(spec) is None and not st.has(spec) and len(st) == 0
    assert [p.name for p in st.failures()] == [f"{run_key(spec)}.json"]
    assert (tmp_path / "runs" / "failed" / f"{run_key(spec)}.json").exists()
    st.put(spec, dict(spec=spec, status="success", plug="none"))       # a later success counts
    assert st.has(spec) and len(st) == 1 and st.get(spec)["plug"] == "none"


def test_store_prunes_only_the_records_of_another_solver_version(tmp_path, monkeypatch):
    """A record is stale when its file is not the key of its own spec under the current solver
    version (a solver edit changes every key); prune deletes those, finished or failed, and
    unreadable ones, and keeps every record a sweep would read."""
    import sweeps.store as store_mod
    st = RunStore(tmp_path / "runs")
    old, new = _spec(lam=1.0), _spec(lam=2.0)
    monkeypatch.setattr(store_mod, "solver_version", lambda: "an older solver")
    st.put(old, dict(spec=old, status="success", plug="none"))
    st.put(old, dict(spec=old, status="failed", plug="failed"), failed=True)
    monkeypatch.undo()
    st.put(new, dict(spec=new, status="success", plug="tip"))
    (tmp_path / "runs" / "0123.json").write_text("{not json")
    assert not st.has(old) and st.has(new)
    assert len(st.stale()) == 3
    assert st.prune() == 3 and st.stale() == [] and st.prune() == 0
    assert st.get(new)["plug"] == "tip" and len(st) == 1 and st.failures() == []


# ===================================================================================== sweeps
@pytest.fixture(scope="module")
def base_sweep(tmp_path_factory):
    """The tiny plan swept once on a LocalCluster of 2 worker processes."""
    out = tmp_path_factory.mktemp("base") / "c.nc"
    t0 = time.perf_counter()
    ds, summary = jobs.sweep(tiny_plan(), out, workers=2, quiet=True)
    summary["test_wall"] = time.perf_counter() - t0
    return out, ds, summary


def test_sweep_cube_layout(base_sweep):
    out, ds, summary = base_sweep
    plan = tiny_plan()
    assert summary["runs"] == 4 and summary["computed"] == 4 and summary["failed"] == 0
    assert summary["workers"] == 2
    assert ds["state"].dims == ("Phi", "C", "lam", "logl")
    assert ds["plug"].dims == ("Phi", "C", "lam")
    assert ds.sizes == {"Phi": 2, "C": 1, "lam": 2, "logl": 8}
    assert ds["C"].values.tolist() == [0.0]             # the default plan: no leak-off
    np.testing.assert_array_equal(ds["Phi"].values, [0.2, 0.4])
    np.testing.assert_array_equal(ds["lam"].values, [1.0, 10.0])
    np.testing.assert_allclose(ds["logl"].values, np.linspace(0, math.log10(20.0), 8), rtol=1e-12)
    for name, codes in (("state", STATE_CODES), ("plug", PLUG_CODES)):
        v = ds[name]
        assert v.dtype == np.int8
        assert "flag_values" in v.attrs and "flag_meanings" in v.attrs
        meanings = _cube.decode(v)
        assert meanings[0] == "not_run"
        assert meanings == {c: k for k, c in codes.items()}      # the code names, as spelled
        assert set(np.unique(v.values)) <= set(meanings)
    assert (ds["plug"].values != PLUG_CODES["not_run"]).all()
    assert (ds["plug"].values != PLUG_CODES["failed"]).all()
    assert (ds["state"].values[..., 0] != 0).all()          # every ray has its start
    for c in ds.coords:
        assert ds[c].attrs.get("units") and ds[c].attrs.get("long_name"), c
    for v in ds.data_vars:
        assert ds[v].attrs.get("long_name"), v
    assert Plan.from_resolved(ds.attrs["plan"]) == plan
    assert ds.attrs["Conventions"].startswith("CF")
    np.testing.assert_allclose(ds["l_over_Lk"].values, 10 ** ds["logl"].values / plan.K0 ** 2, rtol=1e-12)
    # the run store beside the cube holds every run, and the plan is written next to it
    assert len(jobs.store_for(out)) == 4
    assert json.loads(out.with_suffix(".plan.json").read_text()) == plan.resolved()


def test_sweep_cube_round_trips_netcdf(base_sweep):
    out, ds, _ = base_sweep
    back = _cube.read(out)
    xrt.assert_identical(no_history(ds), no_history(back))
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".tmp-")]


def test_sweep_status(base_sweep):
    out, ds, _ = base_sweep
    st = jobs.status(out)
    assert st["rays"] == 4 and st["done"] == 4 and st["failed"] == 0 and st["missing"] == 0
    assert sum(st["plug_kinds"].values()) == 4
    assert st["Phi"] == [0.2, 0.4] and st["lam_range"] == [1.0, 10.0] and st["C"] == [0.0]


def test_sweep_resumes_from_the_store(base_sweep, tmp_path):
    """Cube deleted, store kept: nothing is recomputed and the cube comes back identical
    (wall_s too, it comes from the stored records). One record removed: exactly one run."""
    src, ds0, _ = base_sweep
    out = tmp_path / "c.nc"
    shutil.copytree(src.with_suffix(".runs"), out.with_suffix(".runs"))
    ds1, s1 = jobs.sweep(tiny_plan(), out, workers=2, quiet=True)
    assert s1["computed"] == 0 and s1["runs"] == 4 and s1["failed"] == 0
    xrt.assert_identical(no_history(ds1), no_history(ds0))
    xrt.assert_identical(no_history(_cube.read(out)), no_history(ds0))

    store = jobs.store_for(out)
    spec = ray_spec(tiny_plan(), 10.0, 0.4)
    victim = store.root / f"{run_key(spec)}.json"
    assert victim.exists()
    victim.unlink()
    out.unlink()
    ds2, s2 = jobs.sweep(tiny_plan(), out, workers=2, quiet=True)
    assert s2["computed"] == 1 and len(store) == 4 and victim.exists()
    xrt.assert_identical(no_history(ds2.drop_vars("wall_s")), no_history(ds0.drop_vars("wall_s")))


def test_sweep_independent_of_worker_count(base_sweep, tmp_path):
    _, ds2, _ = base_sweep
    ds1, s1 = jobs.sweep(tiny_plan(), tmp_path / "one.nc", workers=1, quiet=True)
    assert s1["workers"] == 1 and s1["computed"] == 4
    xrt.assert_identical(no_history(ds1.drop_vars("wall_s")), no_history(ds2.drop_vars("wall_s")))


def test_cube_lambda_c_merge(base_sweep, tmp_path):
    """Bisection reports merged into a cube (Phi_c): written, read back identical, reported by
    status; a later report for the same Phi replaces the old one, other Phi are kept."""
    _, ds, _ = base_sweep
    reps = [dict(Phi=0.2, outcome="found", lambda_c=3.0, lo=2.95, hi=3.05, err=0.2, n_runs=9),
            dict(Phi=0.6, outcome="no_switch", lambda_c=None, lo=None, hi=None, n_runs=5)]
    ds1 = _cube.with_lambda_c(ds, reps)
    out = tmp_path / "l.nc"
    _cube.write(ds1, out)
    back = _cube.read(out)
    xrt.assert_identical(no_history(ds1), no_history(back))
    np.testing.assert_array_equal(back["Phi_c"].values, [0.2, 0.6])
    lc = {r["Phi"]: r for r in jobs.status(out)["lambda_c"]}
    assert lc[0.2]["lambda_c"] == 3.0 and lc[0.2]["lo"] == 2.95 and lc[0.2]["err"] == 0.2
    assert lc[0.2]["outcome"] == "found"
    assert lc[0.6]["lambda_c"] is None and lc[0.6]["outcome"] == "no_switch"
    ds2 = _cube.with_lambda_c(back, [dict(Phi=0.2, outcome="found", lambda_c=4.0, lo=3.9, hi=4.1,
                                          n_runs=7)])
    assert ds2["lambda_c"].dims == ("Phi_c", "C")
    assert ds2["lambda_c"].values[0, 0] == 4.0 and math.isnan(ds2["lambda_c_err"].values[0, 0])
    assert math.isnan(ds2["lambda_c"].values[1, 0])
    assert _cube.decode(ds2["bisect_outcome"])[int(ds2["bisect_outcome"].values[1, 0])] == "no_switch"
    xrt.assert_identical(ds2.drop_dims("Phi_c"), ds)


def test_driver_records_failures_and_retries_them(tmp_path):
    """A run that raises on its worker (here: a spec without K0) is recorded in failed/ with its
    error, the other runs finish; the cube marks it failed; a second pass recomputes only it."""
    from distributed import Client, LocalCluster
    from sweeps.driver import run_specs
    plan = tiny_plan()
    specs = jobs.sweep_specs(plan)
    bad = dict(ray_spec(plan, 10.0, 0.4))
    del bad["K0"]
    specs = [bad if (s["lam"], s["Phi"]) == (10.0, 0.4) else s for s in specs]
    store = RunStore(tmp_path / "c.runs")
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0") as lc, \
            Client(lc) as client:
        recs, computed = run_specs(client, specs, store, retries=1, quiet=True)
        assert computed == 4
        assert [r["plug"] == "failed" for r in recs] == [s is bad for s in specs]
        failed = next(r for r in recs if r["plug"] == "failed")
        assert failed["status"] == "failed" and "KeyError" in failed["message"]
        assert len(store) == 3 and len(store.failures()) == 1 and not store.has(bad)
        recs2, computed2 = run_specs(client, specs, store, retries=0, quiet=True)
        assert computed2 == 1
    ds = _cube.build(plan, recs)
    assert int((ds["plug"].values == PLUG_CODES["failed"]).sum()) == 1
    assert ds["plug"].sel(Phi=0.4, lam=10.0).item() == PLUG_CODES["failed"]
    _cube.write(ds, tmp_path / "c.nc")
    st = jobs.status(tmp_path / "c.nc")
    assert st["done"] == 3 and st["failed"] == 1 and st["missing"] == 0


def _wait_for(pred, timeout, what, procs=()):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if pred():
            return
        for p in procs:
            if p.poll() is not None:
                raise AssertionError(f"{p.args} exited with {p.returncode} while waiting for {what}")
        time.sleep(0.2)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def _stop(procs):
    """End the processes this test started (each in its own session: the worker's nanny and
    its worker process go together)."""
    for p in reversed(procs):            # workers first, then the scheduler
        if p.poll() is None:
            try:
                os.killpg(p.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
    for p in procs:
        try:
            p.wait(timeout=15)
        except subprocess.TimeoutExpired:
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            p.wait(timeout=5)


def test_sweep_on_an_external_cluster(base_sweep, tmp_path):
    """`dask scheduler` + two `dask worker` processes, `phasemap sweep --scheduler FILE`: the
    same cube as the LocalCluster sweep (all but wall_s)."""
    from distributed import Client
    _, ds_local, _ = base_sweep
    sched_file = tmp_path / "scheduler.json"
    env = env_for_subprocess(NUMBA_NUM_THREADS=1)
    logs = tmp_path / "logs"
    logs.mkdir()
    procs = []

    def start(name, *args):
        log = open(logs / f"{name}.log", "w")
        p = subprocess.Popen([sys.executable, "-m", "dask", *args], env=env, cwd=tmp_path,
                             stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
        log.close()
        procs.append(p)
        return p

    try:
        start("scheduler", "scheduler", "--scheduler-file", str(sched_file), "--port", "0",
              "--dashboard-address", ":0")
        _wait_for(sched_file.exists, 60, "the scheduler file", procs)
        for k in range(2):
            start(f"worker{k}", "worker", "--scheduler-file", str(sched_file), "--nworkers", "1",
                  "--nthreads", "1")
        with Client(scheduler_file=str(sched_file), timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)
            assert len(client.scheduler_info()["workers"]) == 2

        plan_file = tmp_path / "tiny.toml"
        plan_file.write_text(TINY_TOML)
        out = tmp_path / "c.nc"
        r = phasemap("sweep", plan_file, "--out", out, "--scheduler", sched_file, "--json")
        assert r.returncode == 0, r.stderr
        summary = json.loads(r.stdout)
        assert summary["workers"] == 2 and summary["computed"] == 4 and summary["failed"] == 0
        ds = _cube.read(out)
        xrt.assert_identical(no_history(ds.drop_vars("wall_s")), no_history(ds_local.drop_vars("wall_s")))
    except BaseException:
        for f in sorted(logs.iterdir()):
            print(f"--- {f.name}\n{f.read_text()[-3000:]}", file=sys.stderr)
        raise
    finally:
        _stop(procs)


# ======================================================================================= the CLI
def test_cli_bisect_json(tmp_path):
    store = tmp_path / "store"
    r = phasemap("bisect", "--Phi", "0.3", "--tol", "0.05", "--json", "n=8", "n_tip=2", "l_max=20",
                 PHASEMAP_STORE=store)
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    for k in ("lambda_c", "lo", "hi", "n_runs", "wall_s"):
        assert k in rep, k
    assert rep["Phi"] == 0.3 and rep["tol"] == 0.05 and rep["workers"] == 2
    assert rep["outcome"] in ("found", "no_switch")
    assert rep["n_runs"] >= 2 and rep["wall_s"] > 0
    if rep["outcome"] == "found":
        assert rep["lo"] <= rep["lambda_c"] <= rep["hi"] and rep["hi"] / rep["lo"] - 1 <= 0.05
    else:
        assert rep["lambda_c"] is None and rep["lo"] is None and rep["hi"] is None
    # the runs went to PHASEMAP_STORE (fine and coarse mesh): computed == stored
    assert len(RunStore(store)) == rep["computed"] == rep["n_runs"] + rep["n_runs_coarse"]


def test_cli_errors(tmp_path):
    """Bad input: exit 2, one line on stderr naming the parameter, nothing written."""
    plan_file = tmp_path / "tiny.toml"
    plan_file.write_text(TINY_TOML)
    out = tmp_path / "c.nc"
    cmds = {
        "status": ["status", tmp_path / "missing.nc"],
        "sweep-key": ["sweep", plan_file, "wobble=3", "--out", out],
        "sweep-range": ["sweep", plan_file, "n=3", "--out", out],
        "bisect-Phi": ["bisect", "--Phi", "1.5"],
    }
    env = env_for_subprocess(PHASEMAP_STORE=tmp_path / "store")
    procs = {k: subprocess.Popen([sys.executable, "-m", "phasemap", *map(str, a)], env=env, cwd=ROOT,
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for k, a in cmds.items()}
    res = {k: (p.communicate(timeout=120), p.returncode) for k, p in procs.items()}
    names = {"status": "cube", "sweep-key": "wobble", "sweep-range": "n=3", "bisect-Phi": "Phi"}
    for k, ((stdout, stderr), rc) in res.items():
        assert rc == 2, (k, rc, stderr)
        assert names[k] in stderr, (k, stderr)
        assert len(stderr.strip().splitlines()) == 1, (k, stderr)
        assert "Traceback" not in stderr
        assert stdout == ""
    assert "Phi=1.5" in res["bisect-Phi"][0][1]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tiny.toml"]     # no cube, store, plan


def test_plan_budget_covers_the_bisection_rays():
    """The bisection reaches down to bisect_lam_min, whose ray is longer than any swept one, so
    tip_cell grows its grading further: with short swept rays (lam = 100 to l/L_a = 10, 3.1 l0:
    12 tip cells) but bisection rays to 2000 l0 (28 tip cells at tip_cell = 1e-3, over the
    27 the budget allows at n = 24, explicit transport) the plan is refused naming n_tip;
    without bisection it is not."""
    base = ["lam=[100.0]", "La_max=10.0", "tip_cell=1e-3", 'transport_stepping="explicit"']
    assert load(PLANS / "default.toml", base + ["bisect_Phi=[]"]).bisect_Phi == ()
    with pytest.raises(InputError) as e:
        load(PLANS / "default.toml", base)
    assert e.value.param == "n_tip" and "sub-steps" in str(e.value) and "lam = 0.05" in str(e.value)


class LastFirstCluster(FakeCluster):
    """FakeCluster whose runs finish in the reverse order of submission (the latest first)."""

    def __call__(self, asks):
        self.queue[len(self.queue):] = [(self.clock + 1.0, a) for a in asks]
        self.asked += asks
        self.calls += 1
        finish, (i, lam) = self.queue.pop()
        return (i, lam), self.kinds[i](lam)


@pytest.mark.parametrize("points", [1, 2, 3])
def test_bisect_answer_does_not_depend_on_workers_or_finishing_order(points):
    """On a plug-kind map that is not one entry block and one not-entry block (entry, then a
    mid plug, entry again, then tip: the paper scheme's kind), a bracket's runs and its answer
    are the same on 1, 2 or 4 slots and whether runs finish first-in-first-out or last-first:
    the rounds depend on the plan (points) only. Before, the k-section took k from the free
    workers, and the paper cube's lam_c(0.6) moved between 113 and 148 from run to run."""
    def kinds(lam):
        return "entry" if lam < 2.0 else "mid" if lam < 2.6 else "entry" if lam < 30.0 else "tip"

    got = set()
    for slots in (1, 2, 4):
        for cluster in (FakeCluster, LastFirstCluster):
            b = bracket(points=points)
            search([b], cluster([kinds]), slots)
            got.add((b.outcome, b.lambda_c, tuple(sorted(b.kinds.items()))))
    assert len(got) == 1, got
    outcome, lam_c, _ = got.pop()
    assert outcome == "found" and lam_c is not None

