"""The plan plug ladder (phasemap.plug_ladder) and the refinement it runs
(sweeps.rays.refine_options, the spec key `refine`).

One real ray: the leak-off plan's lam = 300, C = 0.1 (a tip plug in the crack's first T*, a few
hundredths of a second per run), on the plan's resolution and twice it. No physics tolerance is
claimed here: the rows' shape and arithmetic are checked; the measured agreement is in the
README (notes/README-planplugs.md).
"""
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from phasemap.plug_ladder import agreement, diagnose, plan_lam, plan_plug_rows, summary
from solver.params import InputError
from solver.simulate import tip_graded_faces
from sweeps.plan import load
from sweeps.rays import REFINED_STEP, ray_options, ray_spec, refine_options, run_ray

PLANS = Path(__file__).resolve().parents[1] / "sweeps" / "plans"
LAM, C = 300.0, 0.1


@pytest.fixture(scope="module")
def plan():
    return load(PLANS / "leakoff.toml")


def test_refine_keeps_plans_and_halves_every_cell_and_step(plan):
    spec = ray_spec(plan, LAM, plan.Phi[0], C, what="plug")
    assert "refine" not in spec                       # no plan's spec (nor its store key) changes
    base = ray_options(spec)
    assert ray_options(dict(spec, refine=1)) == base
    fine = ray_options(dict(spec, refine=2))
    assert (fine.n, fine.n_tip) == (2 * base.n, 2 * base.n_tip)
    assert fine.tip_ratio == pytest.approx(math.sqrt(base.tip_ratio), rel=1e-15)
    for k in REFINED_STEP:
        assert getattr(fine, k) == getattr(base, k) / 2
    # nothing else moves
    same = {f.name for f in dataclasses.fields(base)} - set(REFINED_STEP) - {
        "n", "n_tip", "tip_ratio", "max_steps"}
    assert all(getattr(fine, k) == getattr(base, k) for k in same)
    # every cell about halves: not exactly, since the graded zone's span in xi (a geometric sum,
    # ratio r over n_tip cells against sqrt r over 2 n_tip) is not exactly kept: the ratio of the
    # uniform cells is 2.017 at n = 24, n_tip = 8, r = 1.5 (and so is the smallest cell's); 3 %
    h = np.diff(tip_graded_faces(base.n, base.n_tip, base.tip_ratio))
    hf = np.diff(tip_graded_faces(fine.n, fine.n_tip, fine.tip_ratio))
    assert h[0] / hf[0] == pytest.approx(2.0, rel=0.03)
    assert h[-1] / hf[-1] == pytest.approx(2.0, rel=0.03)


def test_refine_refuses_bad_factors(plan):
    opt = ray_options(ray_spec(plan, LAM, plan.Phi[0], C, what="plug"))
    for f in (0, -1, 1.5):
        with pytest.raises(InputError, match="refine"):
            refine_options(opt, f)
    paper = load(PLANS / "paper.toml")
    with pytest.raises(InputError, match="refine"):
        ray_options(dict(ray_spec(paper, LAM, 0.2, what="plug"), refine=2))


def test_plan_plug_rows_shape_and_errors(plan):
    rows = plan_plug_rows(plan, ladder=(1, 2), rays=[(LAM, C)])
    assert len(rows) == 4                              # (t_plug, l_plug) x 2 rungs
    for r in rows:
        assert len(r) == 7
        q, mesh, res, v, ref, err, wall = r
        assert isinstance(q, str) and q.startswith(f"leak-off plan ray lam={LAM:g} C={C:g} ")
        assert mesh == "bounded" and wall > 0
        assert err == pytest.approx(abs(v / ref - 1.0), rel=1e-12, abs=1e-15)
    t_rows = [r for r in rows if " t_plug [T*] -> " in r[0]]
    l_rows = [r for r in rows if " l_plug [l0] -> " in r[0]]
    assert len(t_rows) == len(l_rows) == 2
    for coarse, fine in (t_rows, l_rows):
        assert coarse[4] == fine[3] == fine[4]          # the reference is the finest rung
        assert fine[5] == 0.0
        assert coarse[2].startswith("n=24+8 r=1.5 ") and fine[2].startswith("n=48+16 r=1.225 ")
    kinds = {r[2].split(": ")[-1] for r in rows}
    assert kinds <= {"entry", "mid", "tip", "none", "leakoff_arrest", "failed"}
    verdict = agreement(rows)
    assert list(verdict) == [f"leak-off plan ray lam={LAM:g} C={C:g}"]
    assert verdict[list(verdict)[0]] == (len(kinds) == 1 and all(r[5] <= 0.02 for r in rows))
    # on two rungs, "default vs twice it" is "every rung vs the finest"
    assert agreement(rows, pair=(0, 1)) == verdict
    lines = summary(rows)                              # header, separator, one ray
    assert len(lines) == 3 and lines[2].count("|") == 9
    assert lines[2].split(" | ")[1] == " / ".join(r[2].split(": ")[-1] for r in t_rows)


def test_plan_plug_rows_refuses_a_bad_ladder(plan):
    with pytest.raises(ValueError, match="ladder"):
        plan_plug_rows(plan, ladder=(2, 1), rays=[(LAM, C)])


def test_diagnose_traces_the_same_run(plan):
    """The step trace (the Result's per-step peak series) is of the run run_ray makes: its plug
    is run_ray's, and the trace first sees phibar >= plug_phib at the plug's own time."""
    spec = ray_spec(plan, LAM, plan.Phi[0], C, what="plug")
    rec = run_ray(spec)
    d = diagnose(spec)
    assert d["kind"] == rec["plug"] and d["t_plug"] == rec["t_plug"]
    assert d["l_plug"] == rec["l_plug"]
    assert d["first_jam"]["t"] == pytest.approx(rec["t_plug"], rel=1e-12)
    assert d["phib_max"] >= plan.plug_phib > max(d["phib_max_at"].values())  # at 95 % of t: below


def test_plan_lam_snaps_printed_slopes_to_the_plan(plan):
    lam = plan.lams()[6]                                  # 53.34838...
    assert lam != 53.3484 and plan_lam(plan, float(f"{lam:g}")) == lam
    assert plan_lam(plan, 50.0) == 50.0


def test_case_lines_judge_neighbouring_rungs():
    """`--cases`' table: t_plug / l_plug rows of each named case, then per case its kinds and,
    for each pair of neighbouring rungs, the relative changes and whether both are within 2 %
    with the same kind (the rows of phasemap.convergence.leakoff_rows)."""
    from phasemap.plug_ladder import case_lines

    def row(q, kind, v, f):
        return (f"leak-off caseA [muscl implicit K=32] {q}", "bounded",
                f"muscl n={24 * f}+{8 * f} r=1.5 growth=0.002 dphib=0.01: {kind} (x/l=0.7)",
                v, v, 0.0, 1.0)
    rows = [row("t_plug [s]", "mid", 10.0, 1), row("l_plug [m]", "mid", 2.0, 1),
            row("t_arrest [s] (first after entry)", "mid", 5.0, 1),
            row("t_plug [s]", "tip", 11.6, 2), row("l_plug [m]", "tip", 2.05, 2),
            row("t_plug [s]", "tip", 11.8, 4), row("l_plug [m]", "tip", 2.06, 4)]
    lines = case_lines(rows)
    assert sum(line.startswith("| leak-off caseA") for line in lines) == 6   # t_arrest left out
    verdict = lines[-1]
    assert verdict.startswith("- leak-off caseA: mid / tip / tip;")
    assert "rungs 1/2: t 13.79%, l 2.44%, kind changes: NOT within 2%" in verdict
    assert "rungs 2/3: t 1.69%, l 0.49%, same kind: within 2%" in verdict
