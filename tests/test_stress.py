"""`phasemap stress`: the case set spans its ranges, the checks can fail, and the solver keeps
its invariants on drawn extreme cases (hypothesis, derandomized)."""
import argparse
import contextlib
import dataclasses
import io
import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, example, given, settings, strategies as st

from phasemap import stress
from solver.params import K_STATIC, InputError
from solver.simulate import FAILED, Options, simulate
from solver.params import Dimensionless

SUMMARY_KEYS = {"cases", "violations", "counts", "worst", "statuses", "wall_s", "backflow"}
FAST = dict(n=10, n_tip=1, l_end=1.5, t_end=2.0, growth=0.005, max_steps=20000)


@pytest.fixture(scope="module")
def real():
    """A real run with particles inside (the template the bad Results are made from)."""
    r = simulate(Dimensionless(K0=1.0, A0=0.01, Phi=0.3), Options(**FAST))
    assert r.particles_injected > 0 and len(r.t) > 10
    return r


# ---------------------------------------------------------------------------------- property
def _drawn_case(log_lam, Phi, K0, n, n_tip):
    lam = 10.0 ** log_lam
    # K0 = 0 has lam = 0 whatever A0: then log_lam only sets the particle size, A0 = 1/lam
    A0 = K0 * K0 / lam if K0 > 0 else 1.0 / lam
    assume(stress.A0_RANGE[0] <= A0 <= stress.A0_RANGE[1])
    return stress.make_case(K0, A0, Phi, dict(n=n, n_tip=n_tip, l_end=5.0, t_end=30.0,
                                              growth=0.003, max_steps=20000), "hypothesis")


DRAWS = dict(log_lam=st.floats(math.log10(stress.LAM_RANGE[0]), math.log10(stress.LAM_RANGE[1])),
             Phi=st.floats(*stress.PHI_RANGE),
             K0=st.one_of(st.just(0.0), st.floats(stress.K0_MIN, K_STATIC * (1 + 1e-3))),
             n=st.integers(8, 24), n_tip=st.integers(0, 4))
PROPERTY = settings(derandomize=True, max_examples=25, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


@PROPERTY
@example(log_lam=1.0, Phi=0.9375, K0=0.0, n=8, n_tip=0)     # once overfilled its inlet cell
@given(**DRAWS)
def test_invariants_hold_on_drawn_cases(log_lam, Phi, K0, n, n_tip):
    rec = stress.run_case(_drawn_case(log_lam, Phi, K0, n, n_tip))
    assert rec["violated"] == [], (rec["violated"], rec["error"], rec["obs"])


def _pinned(reason, K0, A0, Phi, **options):
    return pytest.param(dict(K0=K0, A0=A0, Phi=Phi, options=dict(options, max_steps=20000)),
                        id=reason.split(":")[0])


# solver bugs found by `phasemap stress --n 500 --seed 0` (its cases #40, #396, #301), fixed
# by a time-step collapse check (status FAILED) and the compaction flux in solver.transport
PINNED = [
    _pinned("raised ZeroDivisionError: cell 8 of 11 pinches shut during the arrest at t = 5.6012, "
            "dt underflows to 3e-321 (no FAILED) and transport_step divides by its zero volume",
            0.042804705879225455, 0.07094411427940317, 0.8807200891732702, n=9, n_tip=2,
            l_end=1.727819, t_end=10.769846, growth=0.002959, dw_max=0.111296, start="closed",
            inlet_blocking=True, blocking_at="face"),
    _pinned("phibar: final phib[0] = 1.047 (inlet cell overfilled, printed inlet, griffith start)",
            1.4412788132953718, 0.5126305662784119, 0.9887993100016172, n=19, n_tip=4,
            l_end=1.944826, t_end=0.420191, growth=0.003666, dw_max=0.097577, start="griffith",
            inlet_blocking=False, blocking_at="face"),
    _pinned("phibar: final phib[0] = 1.024 (the packed inlet cell is squeezed, K0 = 0)",
            0.0, 0.05133932300901461, 0.9762546851926064, n=24, n_tip=1, l_end=3.433475,
            t_end=1.759183, growth=0.016087, dw_max=0.150141, start="closed",
            inlet_blocking=True, blocking_at="face"),
]


@pytest.mark.parametrize("case", PINNED)
def test_pinned_stress_cases(case):
    rec = stress.run_case(stress.make_case(case["K0"], case["A0"], case["Phi"], case["options"]))
    assert rec["violated"] == [], (rec["violated"], rec["error"], rec["obs"])


# ---------------------------------------------------------------------------------- cases
def test_cases_span_the_stated_ranges():
    cs = stress.cases(500)
    assert len(cs) == 500 and [c["index"] for c in cs] == list(range(500))
    assert cs == stress.cases(500, seed=0)                          # deterministic
    assert cs != stress.cases(500, seed=1)
    laden = [c for c in cs if math.isfinite(c["A0"])]
    lam = [c["lam"] for c in laden if c["kind"] == "lam"]
    assert min(lam) == pytest.approx(1e-2) and max(lam) == pytest.approx(1e3)
    assert all(1e-2 * (1 - 1e-9) <= x <= 1e3 * (1 + 1e-9) for x in lam)
    Phi = [c["Phi"] for c in laden]
    assert min(Phi) == pytest.approx(0.01) and max(Phi) == pytest.approx(0.99)
    assert all(0.01 - 1e-12 <= x <= 0.99 + 1e-12 for x in Phi)
    A0 = [c["A0"] for c in laden]
    assert min(A0) == pytest.approx(1e-4) and max(A0) == pytest.approx(1e4)
    K0 = [c["K0"] for c in cs]
    assert 0.0 in K0                                                 # viscous tip
    assert min(k for k in K0 if k > 0) == pytest.approx(0.01)        # far past the threshold
    below = [k for k in K0 if K_STATIC * (1 - 1e-3) < k < K_STATIC]
    above = [k for k in K0 if K_STATIC < k < K_STATIC * (1 + 1e-3)]
    assert below and above
    assert min(K_STATIC - k for k in below) <= 1e-5 and min(k - K_STATIC for k in above) <= 1e-5
    assert any(math.isinf(c["A0"]) for c in cs)                       # clean fluid
    for c in cs:                                                      # short, valid runs
        o = stress.options_of(c)
        assert (o.dx in stress.FIXED_DX if o.mesh == "fixed" else
                8 <= o.n <= 24 and 0 <= o.n_tip <= 4)
        assert o.l_end <= 5 and o.max_steps <= 20000
        stress.params_of(c)
    assert {c["kind"] for c in cs} == set(stress.KINDS)


def test_a_share_of_the_cases_runs_particle_sub_cells(monkeypatch):
    """About a quarter of the face-blocking cases carry 2 ... 32 particle sub-cells (valid
    Options), drawn apart: without them every case is what the sample was before sub-cells
    (with the fixed elements, drawn only where there are no sub-cells, left out of both)."""
    monkeypatch.setattr(stress, "FIXED_SHARE", 0.0)
    cs = stress.cases(500)
    ks = [c["options"].get("subcells", 1) for c in cs]
    face = sum(c["options"]["blocking_at"] == "face" for c in cs)
    assert 0.15 * face < sum(k > 1 for k in ks) < 0.35 * face
    assert set(ks) == {1, *stress.SUBCELL_CHOICES}
    assert all(c["options"]["blocking_at"] == "face" for c, k in zip(cs, ks) if k > 1)
    for c in cs:
        stress.options_of(c)                      # Options accept every drawn mesh
    bare = [dict(c, options={k: v for k, v in c["options"].items() if k != "subcells"})
            for c in cs]
    monkeypatch.setattr(stress, "SUBCELL_SHARE", 0.0)
    assert stress.cases(500) == bare


def test_a_share_of_the_cases_runs_the_implicit_muscl_transport(monkeypatch):
    """About a quarter of all cases run the implicit MUSCL transport (valid Options), drawn
    apart: without them every case is what the sample was before."""
    cs = stress.cases(500)
    mu = [c["options"].get("transport") == "muscl" for c in cs]
    assert 0.15 * len(cs) < sum(mu) < 0.35 * len(cs)
    for c, m in zip(cs, mu):
        o = stress.options_of(c)
        assert (o.transport, o.transport_stepping) == (("muscl", "implicit") if m else
                                                       ("godunov", "implicit"))
    bare = [dict(c, options={k: v for k, v in c["options"].items()
                             if k not in ("transport", "transport_stepping")}) for c in cs]
    monkeypatch.setattr(stress, "MUSCL_SHARE", 0.0)
    assert stress.cases(500) == bare


def test_a_share_of_the_cases_runs_the_fixed_elements(monkeypatch):
    """About a tenth of the cases without sub-cells run on the fixed elements (dx from
    FIXED_DX, valid Options), drawn apart: without them every case is what it was before."""
    cs = stress.cases(500)
    fixed = [c for c in cs if c["options"].get("mesh") == "fixed"]
    plain = sum(c["options"].get("subcells", 1) == 1 for c in cs)
    assert 0.05 * plain < len(fixed) < 0.15 * plain
    assert {c["options"]["dx"] for c in fixed} == set(stress.FIXED_DX)
    assert all("n" not in c["options"] and c["options"].get("subcells", 1) == 1 for c in fixed)
    monkeypatch.setattr(stress, "FIXED_SHARE", 0.0)
    bare = stress.cases(500)
    for c, b in zip(cs, bare):
        if c["options"].get("mesh") == "fixed":
            c = dict(c, options={k: v for k, v in c["options"].items() if k not in ("mesh", "dx")})
            b = dict(b, options={k: v for k, v in b["options"].items() if k not in ("n", "n_tip")})
        assert c == b


@pytest.mark.parametrize("bad", [0, -1, "x", "1.5", True])
def test_bad_n_is_an_input_error(bad):
    with pytest.raises(InputError) as e:
        stress.cases(bad)
    assert e.value.param == "n" and "an integer >= 1" in str(e.value)


# ---------------------------------------------------------------------------------- checks
def test_a_real_result_passes(real):
    assert not any(stress.check(real).values())
    assert set(stress.check(real)) == set(stress.INVARIANTS)
    assert not stress.backflow(real)


def _bad(real, **changes):
    return dataclasses.replace(real, **{k: (v(real) if callable(v) else v)
                                        for k, v in changes.items()})


def _with(arr, i, value):
    a = np.array(arr, dtype=float)
    a[i] = value
    return a


@pytest.mark.parametrize("changes, invariant", [
    (dict(w0=lambda r: _with(r.w0, 3, np.nan)), "finite"),
    (dict(K=lambda r: _with(r.K, -1, np.inf)), "finite"),
    (dict(p=lambda r: _with(r.p, 0, np.nan)), "finite"),
    (dict(phib=lambda r: _with(r.phib, 0, 1.01)), "phibar"),
    (dict(phib=lambda r: _with(r.phib, 0, -1e-6)), "phibar"),
    (dict(phib_max=1.0 + 1e-9), "phibar"),
    (dict(phib_sub=lambda r: _with(np.r_[r.phib, r.phib], 1, -1e-6)), "phibar"),   # a sub-cell
    (dict(phib_sub=lambda r: _with(np.r_[r.phib, r.phib], -1, 1.01)), "phibar"),
    (dict(w=lambda r: _with(r.w, -1, -1e-12)), "w_nonneg"),
    (dict(p=lambda r: _with(r.p, 2, 1.0 + 1e-6)), "pressure"),
    (dict(p0=lambda r: _with(r.p0, 5, 1.0 + 1e-6)), "pressure"),
    (dict(volume=lambda r: r.volume * (1 + 1e-6)), "fluid_mass"),
    (dict(particles_in=lambda r: r.particles_in * (1 - 1e-6)), "particle_mass"),
    (dict(l=lambda r: _with(r.l, -2, r.l[-1] + 1e-3)), "l_monotone"),
    (dict(status=7), "status"),
    (dict(status=FAILED, message=""), "status"),
    (dict(status=FAILED, q0=lambda r: _with(r.q0, 4, np.nan)), "status"),
])
def test_check_flags_a_bad_result(real, changes, invariant):
    v = stress.check(_bad(real, **changes))
    assert v[invariant], v
    assert not any(val for k, val in v.items() if k not in (invariant, "finite", "status")), v


def test_carter_flags_a_leak_off_that_is_not_carters_law():
    """A real leak-off run passes "carter" (its leak-off is Carter's law over its path to
    round-off); the same with 1e-6 more leaked (and injected, so the volume balance still
    holds) violates it; without leak-off it does not apply (None)."""
    r = simulate(Dimensionless(K0=1.5, C0=0.05), Options(**FAST, start="griffith"))
    assert r.leaked > 0.0 and r.floor_source == 0.0
    v = stress.check(r)
    assert not any(v.values()), v
    assert stress.observe(r)["carter_error"] < 1e-12
    d = 1e-6 * r.leaked
    v = stress.check(dataclasses.replace(r, leaked=r.leaked + d, injected=r.injected + d))
    assert v["carter"] and not v["fluid_mass"], v
    assert stress.observe(simulate(Dimensionless(K0=1.5), Options(**FAST)))["carter_error"] is None


def test_backflow_is_reported_apart(real):
    bf = _bad(real, p=lambda r: _with(r.p, 1, 1.2), q0=lambda r: _with(r.q0, -1, -1e-3))
    assert not stress.check(bf)["pressure"] and stress.backflow(bf)
    fw = _bad(real, p=lambda r: _with(r.p, 1, 1.2))          # q0 > 0: a real violation
    assert stress.check(fw)["pressure"] and not stress.backflow(fw)


def test_an_exception_is_a_violation(monkeypatch):
    import solver.simulate

    def boom(*a, **k):
        raise ZeroDivisionError("division by zero")
    monkeypatch.setattr(solver.simulate, "simulate", boom)
    rec = stress.run_case(stress.cases(1)[0])
    assert rec["violated"] == ["raised"] and "ZeroDivisionError" in rec["error"]


# ---------------------------------------------------------------------------------- running
def test_run_stress_returns_the_summary():
    s = stress.run_stress(n=20, seed=3, workers=1)
    assert SUMMARY_KEYS <= set(s)
    assert s["cases"] == 20 and set(s["counts"]) == set(stress.INVARIANTS)
    assert s["violations"] == sum(s["counts"].values())
    assert sum(s["statuses"].values()) == 20 and s["statuses"]["static"] >= 1
    assert len(s["worst"]) == min(5, s["cases_violating"])
    json.dumps(stress._jsonable(s), allow_nan=False)


def _parse(argv):
    p = argparse.ArgumentParser(prog="phasemap")
    stress.add_parser(p.add_subparsers(dest="command"))
    return p.parse_args(argv)


def test_cli_json_in_worker_processes():
    args = _parse(["stress", "--n", "3", "--workers", "2", "--json"])
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = stress.cmd_stress(args)
    out = json.loads(buf.getvalue())
    assert {"cases", "violations", "counts"} <= set(out) and out["cases"] == 3
    assert code == (0 if out["violations"] == 0 else 1)


def test_cli_defaults_and_text():
    args = _parse(["stress"])
    assert (args.n, args.seed, args.workers, args.json) == ("500", "0", "2", False)
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = stress.cmd_stress(_parse(["stress", "--n", "2", "--workers", "1"]))
    assert code in (0, 1) and "per invariant" in buf.getvalue()


@pytest.mark.parametrize("bad", ["0", "-1", "x", "2.5", ""])
def test_cli_bad_n(bad):
    with pytest.raises(InputError) as e:
        stress.cmd_stress(_parse(["stress", f"--n={bad}"]))
    assert e.value.param == "n" and "an integer >= 1" in str(e.value)


@pytest.mark.parametrize("flag, bad", [("--workers", "0"), ("--seed", "-1"), ("--seed", "y")])
def test_cli_bad_seed_and_workers(flag, bad):
    with pytest.raises(InputError) as e:
        stress.cmd_stress(_parse(["stress", "--n", "1", f"{flag}={bad}"]))
    assert e.value.param == flag[2:]


def test_cli_case_reruns_one_case_of_the_sample_with_its_events():
    """`--case I` is case I of any sample (prefix-stable draws) and judges it as the sample
    does; a case with particles reports its entry event."""
    sample = stress.run_stress(n=4, seed=0, workers=1, records=True)["records"]
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = stress.cmd_stress(_parse(["stress", "--case", "3", "--json"]))
    one = json.loads(buf.getvalue())
    assert one["case"] == stress._jsonable(sample[3]["case"])
    assert (one["status"], one["violated"]) == (sample[3]["status"], sample[3]["violated"])
    assert code == (0 if not one["violated"] else 1)
    assert [e["kind"] for e in one["events"]] == [e["kind"] for e in sample[3]["events"]]
    assert "entry" in [e["kind"] for e in one["events"]]           # case 3: Phi = 0.99
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        stress.cmd_stress(_parse(["stress", "--case", "3"]))
    assert "event kind=entry" in buf.getvalue() and "violated: " in buf.getvalue()


@pytest.mark.parametrize("bad", ["-1", "x", "1.5"])
def test_cli_bad_case(bad):
    with pytest.raises(InputError) as e:
        stress.cmd_stress(_parse(["stress", f"--case={bad}"]))
    assert e.value.param == "case" and "an integer >= 0" in str(e.value)
