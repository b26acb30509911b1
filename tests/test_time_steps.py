"""The transport's time stepping (Options.explicit_upto, Options.dphib_sub_max,
Options.coupling, sweeps.rays.refine_step; README "Time steps of the transport"): the knobs
validate, the step ladder divides only the step, the two steppings of the plan's MUSCL
transport converge to one another as the step shrinks, and the midpoint coupling removes most
of the step's error at the plan's own step."""
import dataclasses

import pytest

from solver.params import InputError
import numpy as np

from solver.simulate import Options, phib_change, simulate
from sweeps.plan import load
from sweeps.rays import ray_options, ray_params, ray_spec, refine_options, refine_step
from phasemap.cli_maps import PLANS
from phasemap.plug_ladder import plan_lam
from phasemap.time_ladder import richardson


@pytest.mark.parametrize("key,bad", [("dphib_sub_max", -0.1), ("dphib_sub_max", float("nan")),
                                     ("dphib_sub_max", float("inf")), ("explicit_upto", -1),
                                     ("explicit_upto", 1.5), ("coupling", "implicit"),
                                     ("coupling", "midpoint"),    # the latter at subcells 1
                                     ("dphib_fall_max", -0.01),
                                     ("dphib_fall_max", float("nan")),
                                     ("dw_thin", -0.01), ("dw_thin", 1.0),
                                     ("dw_thin", float("nan"))])
def test_step_knobs_refuse_bad_values_naming_them(key, bad):
    with pytest.raises(InputError) as e:
        Options(**{key: bad})
    assert e.value.param == key


def test_refine_step_divides_the_step_limits_and_keeps_the_mesh():
    opt = Options(n=24, n_tip=8, subcells=4, dphib_sub_max=0.04, dphib_fall_max=0.05,
                  l_end=2.0)
    got = refine_step(opt, 4)
    assert (got.n, got.n_tip, got.tip_ratio, got.subcells) == (24, 8, opt.tip_ratio, 4)
    for k in ("growth", "dphib_max", "dw_max", "dphib_sub_max", "dphib_fall_max"):
        assert getattr(got, k) == getattr(opt, k) / 4
    assert got.max_steps == 4 * opt.max_steps
    assert refine_step(opt, 1) is opt
    # the space-and-time ladder divides the sub-cell limit with the others
    assert refine_options(opt, 2).dphib_sub_max == 0.02
    with pytest.raises(InputError) as e:
        refine_step(opt, 0)
    assert e.value.param == "refine_step"


def _ray(lam, C, **kw):
    """A leak-off plan ray (a static-crack plug: cheap) on a coarse mesh, 12 + 4 cells of 8
    particle sub-cells."""
    plan = load(PLANS / "leakoff.toml")
    spec = ray_spec(plan, plan_lam(plan, lam), 0.2, C, what="plug")
    return ray_params(spec), dataclasses.replace(ray_options(spec), n=12, n_tip=4, subcells=8,
                                                 **kw)


def _t_plug(prm, opt):
    res = simulate(prm, opt)
    assert res.success and res.plug == "tip"
    return res.event("plug")["t"], res.n_steps


def test_mixed_and_implicit_stepping_converge_to_one_another():
    """Both are first-order consistent time discretizations of the same semi-discrete balance
    (backward Euler; explicit MUSCL sub-steps inside a frozen-phibar fluid step), so their plug
    times must approach each other in proportion to the step: dividing the step by 4 shrinks
    the gap 4x in the asymptotic range (measured 5.7x on this ray, 0.0216 -> 0.0038 T*);
    at least 2x is asked, for a pre-asymptotic start. A kernel that solved another balance
    would keep a gap."""
    prm, opt = _ray(300.0, 0.1)
    gaps = []
    for f in (1, 4):
        mixed, _ = _t_plug(prm, refine_step(opt, f))
        implicit, _ = _t_plug(prm, refine_step(dataclasses.replace(opt, explicit_upto=0), f))
        gaps.append(abs(implicit - mixed))
    assert gaps[0] > 0.0 and gaps[1] < 0.5 * gaps[0], gaps


def test_relaxing_the_subcell_limit_takes_fewer_steps():
    """dphib_sub_max > 0 moves dphib_max to the concentration the fluid sees and limits the
    sub-cells by dphib_sub_max: relaxed, the run takes fewer steps than the default (where
    dphib_max limits every sub-cell); at dphib_sub_max = dphib_max both limits act, so it takes
    at least as many."""
    prm, opt = _ray(300.0, 0.1)
    _, default = _t_plug(prm, opt)
    _, relaxed = _t_plug(prm, dataclasses.replace(opt, dphib_sub_max=0.2))
    _, both = _t_plug(prm, dataclasses.replace(opt, dphib_sub_max=opt.dphib_max))
    assert relaxed < default <= both


def test_richardson_limit_of_a_first_order_sequence():
    """t(h) = 1 + h, h = 1, 1/2, 1/4: order 1, limit 1 exactly, the coarsest 100 % off; a
    settled sequence takes its finest; a non-monotone one has none."""
    p, lim, err = richardson(2.0, 1.5, 1.25)
    assert p == pytest.approx(1.0) and lim == pytest.approx(1.0) and err == pytest.approx(1.0)
    assert richardson(1.0, 1.0001, 1.0002)[1:] == (1.0002, pytest.approx(2e-4, rel=1e-3))
    assert richardson(1.0, 1.1, 1.0)[1] is None
    assert richardson(None, 1.0, 1.0) == (None, None, None)


def test_time_ladder_table_from_records():
    """time_ladder.jobs covers every stepping, step factor and relaxed sub-cell limit of each
    ray; rows/print_table turn their records into one table line per ray with the orders and
    limits of `richardson` (records made up: t = 1 + 0.1 / f for the mixed stepping, settled for
    the implicit one)."""
    from phasemap import time_ladder as T
    plan = load(PLANS / "leakoff.toml")
    todo = T.jobs(plan, ((300.0, 0.3),))
    keys = [k for k, _ in todo]
    assert len(keys) == len(T.STEPPINGS) * len(T.STEPS) + len(T.SUB_LIMITS)
    specs = dict(todo)
    lam = keys[0][0]
    assert specs[(lam, 0.3, "implicit", 4)]["explicit_upto"] == 0
    assert specs[(lam, 0.3, "mixed", 2)]["refine_step"] == 2
    assert specs[(lam, 0.3, "sub", 0.2)]["dphib_sub_max"] == 0.2
    recs = {}
    for k in keys:
        t = (1.0 + 0.1 / k[3] if k[2] == "mixed" else 2.0) if k[2] != "sub" else 1.3
        recs[k] = dict(t_plug=t, n_steps=100, plug="entry")
    (row,) = T.rows(recs)
    p, lim, err = row["mixed"]["order_limit_error"]
    assert p == pytest.approx(1.0) and lim == pytest.approx(1.0) and err == pytest.approx(0.1)
    assert row["implicit"]["order_limit_error"][1:] == (2.0, 0.0)
    lines = []
    T.print_table([row], plan, out=lines.append)
    assert len(lines) == 4 and lines[-1].startswith("| 300 | 0.3 | entry |")
    assert "10.00%" in lines[-1] and "1.3 (100)" in lines[-1]



def test_space_ladder_budget_from_records():
    """space_ladder.jobs runs each ray on the plan's own resolution, the fluid axis (cells / f
    at k0 / f sub-cells), the sub-cell axis (k0 f) and the diagonal; `budget` recovers the
    converged value of made-up records t = 1 + 0.04 h_fluid + 0.02 h_sub (h = 1/f: first order
    and additive along both axes, so Richardson is exact): the estimate 1, the base rung's
    distances 0.04 / 1.02 and 0.02 / 1.04 from the two axes' limits, the additivity check 0, the plan's value (1.07) +7 % from the estimate."""
    from phasemap import space_ladder as S
    plan = load(PLANS / "leakoff.toml")
    todo = S.jobs(plan, ((300.0, 0.2),))
    specs = dict(todo)
    lam = todo[0][0][0]
    k0 = plan.subcells
    assert len(todo) == 1 + len(S.rungs(k0))
    base = specs[(lam, 0.2, "plan", 1)]
    fine = specs[(lam, 0.2, "fluid", 4)]
    assert (fine["n"], fine["n_tip"], fine["subcells"]) == (4 * base["n"], 4 * base["n_tip"],
                                                              k0 // 4)
    assert fine["tip_ratio"] == pytest.approx(base["tip_ratio"] ** 0.25)
    assert specs[(lam, 0.2, "sub", 8)]["subcells"] == 8 * k0
    assert specs[(lam, 0.2, "sub", 8)]["n"] == base["n"]
    assert (specs[(lam, 0.2, "diagonal", 2)]["n"], specs[(lam, 0.2, "diagonal", 2)]["subcells"]
            ) == (2 * base["n"], k0)
    assert all(s["coupling"] == "midpoint" and s["refine_step"] == S.STEP
               and s["subcells_empty"] == 1 for k, s in todo if k[2] != "plan")
    assert not {"coupling", "refine_step", "subcells_empty"} & set(base)
    recs = {}
    for (l, C, axis, f), s in todo:
        hf = base["n"] / s["n"]
        hs = (base["n"] * k0) / (s["n"] * s["subcells"])
        t = 1.07 if axis == "plan" else 1.0 + 0.04 * hf + 0.02 * hs
        recs[(l, C, axis, f)] = dict(t_plug=t, plug="mid")
    ((_, _, b),) = S.rows(recs)
    assert b["limit"] == pytest.approx(1.0)
    assert b["fluid"]["order_limit_error"][0] == pytest.approx(1.0)
    assert b["fluid"]["order_limit_error"][2] == pytest.approx(0.04 / 1.02)   # its axis' limit
    assert b["sub"]["order_limit_error"][2] == pytest.approx(0.02 / 1.04)   # from k0 2/4/8
    assert b["additive"] == pytest.approx(0.0, abs=1e-12)
    assert b["plan_error"] == pytest.approx(0.07) and b["mid_error"] == pytest.approx(0.06)
    lines = []
    S.print_table(S.rows(recs), plan, out=lines.append)
    assert len(lines) == 4 and lines[-1].startswith("| 300 | 0.2 | mid |")
    assert "+7.00%" in lines[-1] and "+6.00%" in lines[-1]

def _plan_ray(lam, C, **kw):
    """A leak-off plan ray at the plan's own resolution (24 + 8 cells of 32 sub-cells)."""
    plan = load(PLANS / "leakoff.toml")
    spec = ray_spec(plan, plan_lam(plan, lam), 0.2, C, what="plug")
    return ray_params(spec), dataclasses.replace(ray_options(spec), **kw)


def test_midpoint_coupling_has_a_fraction_of_the_split_step_error():
    """On the plan's static-crack entry plug lam = 126.5, C = 0.2 (its step error is the
    coupling's: README "Time steps of the transport") the reference is the split coupling at the
    step / 8 (0.08927 T*, its ladder 0.08574 / 0.08768 / 0.08876 / 0.08927 at / 1, 2, 4, 8:
    first order, its own limit ~0.0898). At the plan's step the split coupling is 4.0 % from
    it; the midpoint coupling (kappa at the mean of the step's start and a predictor's end) must
    be within a quarter of that distance (measured 0.15 %: 26x closer) and keep the kind; the
    particle mass holds to round-off with the predictor (its transport discarded)."""
    prm, opt = _plan_ray(126.5, 0.2)
    ref = simulate(prm, refine_step(opt, 8))
    split = simulate(prm, opt)
    mid = simulate(prm, dataclasses.replace(opt, coupling="midpoint"))
    t_ref = ref.event("plug")["t"]
    e_split = abs(split.event("plug")["t"] / t_ref - 1.0)
    e_mid = abs(mid.event("plug")["t"] / t_ref - 1.0)
    assert ref.plug == split.plug == mid.plug == "entry"
    assert e_mid < 0.25 * e_split, (e_mid, e_split)
    assert mid.particle_mass_error < 1e-12
    # the predictor's transport is counted in the work, not in the state
    assert mid.transport_work > 1.5 * split.transport_work * mid.n_steps / split.n_steps


def test_phib_change_reads_a_fall_by_its_own_limit():
    """The limiter's reading of a step's phibar change (Options.dphib_fall_max): by default the
    largest |change| (the arithmetic of before, exactly); with a fall limit the largest rise and
    the largest fall scaled by dphib_max / dphib_fall_max; with inf the rises alone."""
    before = np.array([0.0, 0.5, 0.95, 0.3])
    after = np.array([0.004, 0.49, 0.25, 0.3])          # rise 0.004, falls 0.01 and 0.7
    opt = Options(l_end=2.0)
    assert phib_change(after, before, opt) == float(np.max(np.abs(after - before)))
    got = phib_change(after, before, dataclasses.replace(opt, dphib_fall_max=0.05))
    assert got == pytest.approx(0.7 * 0.01 / 0.05, rel=1e-12)
    assert phib_change(after, before, dataclasses.replace(opt, dphib_fall_max=float("inf"))) \
        == pytest.approx(0.004, rel=1e-12)
    assert phib_change(before, before, dataclasses.replace(opt, dphib_fall_max=0.05)) == 0.0


@pytest.mark.slow
def test_a_looser_fall_limit_costs_fewer_steps_at_no_larger_step_error():
    """The plan's fall limit (dphib_fall_max = 0.05, five times the rise limit) on lam = 53.35,
    C = 0.03, a tip plug after the crack has grown to 7 l0, where most of the default's steps are
    set by the tip pile's rear edge falling across the sub-cells (README "Time steps of the
    transport"). The reference is the default limiter at half the plan's step; the fall limit's
    plug time at the plan's step must be no farther from it than the default's own at that step
    (measured 0.3 % against 0.9 %), the kind kept, in at most 3/4 of the default's steps
    (measured 0.6: a count, not a time)."""
    prm, opt = _plan_ray(53.35, 0.03, dphib_fall_max=0.0)
    ref = simulate(prm, refine_step(opt, 2))
    default = simulate(prm, opt)
    fall = simulate(prm, dataclasses.replace(opt, dphib_fall_max=0.05))
    assert ref.plug == default.plug == fall.plug == "tip"
    t_ref = ref.event("plug")["t"]
    e_default = abs(default.event("plug")["t"] / t_ref - 1.0)
    e_fall = abs(fall.event("plug")["t"] / t_ref - 1.0)
    assert e_fall <= e_default, (e_fall, e_default)
    assert fall.n_steps <= 0.75 * default.n_steps, (fall.n_steps, default.n_steps)
    assert fall.particle_mass_error < 1e-12


def test_a_larger_thin_share_costs_fewer_steps_at_the_same_step_error():
    """Options.dw_thin (the leak-off plan's 0.01, the Options' 1e-3 before): on a static-crack
    entry plug at C = 0.3 (lam = 53.35, the plan's mesh and fall limit) most steps
    were set by cells that leak-off drains towards their floor, relative to their own small
    opening. With the larger share the plug time must stay within the default's own step error
    (its distance from the default at step / 2: measured 0.07 % against 0.13 %; the two agree
    within 0.07 % at every step of the ladder / 1, 2, 4, README "Time steps of the transport"),
    the kind kept, in fewer steps (measured 0.57x: a count, not a time)."""
    prm, opt = _plan_ray(53.35, 0.3, dw_thin=1e-3)
    default = simulate(prm, opt)
    half = simulate(prm, refine_step(opt, 2))
    thin = simulate(prm, dataclasses.replace(opt, dw_thin=0.01))
    assert default.plug == half.plug == thin.plug == "entry"
    t_def, t_half, t_thin = (r.event("plug")["t"] for r in (default, half, thin))
    assert abs(t_thin - t_def) <= abs(t_half - t_def), (t_thin, t_def, t_half)
    assert thin.n_steps < 0.8 * default.n_steps, (thin.n_steps, default.n_steps)
    assert thin.particle_mass_error < 1e-12 and abs(thin.mass_error) < 1e-10
