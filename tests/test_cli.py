"""The `phasemap run` command line: contract shape, bad input, cases, JSON, CSV.

Subprocess tests run `python -m phasemap` from the project root; the in-process ones call
phasemap.cli.main with a stand-in for solver.simulate.simulate where a real run cannot produce
the situation (a numerical failure, NaN in the series, an exhausted step budget).
"""
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from phasemap import cases, cli

ROOT = Path(__file__).resolve().parents[1]
SERIES_KEYS = ["t", "l", "w0", "p0", "q0", "lp"]
RUN_KEYS = ["status", "message", "regime", "K0", "A0", "lam", "Phi", "T_star", "L_k", "L_a",
            "t_end", "l_end", "n_steps", "n_newton", "fallbacks", "wall_s", "mass_error", "events",
            "series"]
HEADER = "t_s,l_m,w0_m,p0_Pa,q0_m2_s,lp_m"
BASE = ["--E", "20e9", "--nu", "0.2", "--KIc", "1e6", "--mu", "0.05", "--Pw", "2e6",
        "--l0", "0.1", "--t-end", "0.5"]
KGD = ["--E", "30e9", "--nu", "0.35", "--mu", "0.01", "--KIc", "1e6", "--Pw", "1e6",
       "--l0", "0.5", "--inlet", "rate", "--Q0", "5e-4"]


def phasemap(*args, timeout=120):
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run([sys.executable, "-m", "phasemap", *args], capture_output=True,
                          text=True, timeout=timeout, env=env, cwd=ROOT)


def _no_nan(text):
    def bad(c):
        raise AssertionError(f"non-JSON constant {c} in output")
    return json.loads(text, parse_constant=bad)


def run_json(*args):
    """`phasemap run ARGS --json` in this process (the solver's compile is paid once)."""
    import contextlib
    import io
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = cli.main(["run", *args, "--json"])
    assert code == 0, buf.getvalue()[-300:]
    return _no_nan(buf.getvalue())


def with_value(args, flag, value):
    args = list(args)
    if flag in args:
        args[args.index(flag) + 1] = value
    else:
        args += [flag, value]
    return args


def without(args, flag):
    args = list(args)
    i = args.index(flag)
    del args[i:i + 2]
    return args


# ------------------------------------------------------------------- contract shape
def test_contract_shape_rate_run(tmp_path):
    csv = tmp_path / "kgd.csv"
    p = phasemap("run", *KGD, "--t-end", "2", "--json", "--series", str(csv))
    assert p.returncode == 0, p.stderr
    r = _no_nan(p.stdout)                 # exactly one JSON object on stdout
    for k in RUN_KEYS:
        assert k in r, k
    assert r["status"] == "success" and r["regime"] == "H"
    assert r["L_a"] is None and r["A0"] is None          # clean fluid: infinities are null
    s = r["series"]
    assert set(SERIES_KEYS) <= set(s)
    n = len(s["t"])
    assert n > 2 and all(len(s[k]) == n for k in SERIES_KEYS)
    assert r["t_end"] == pytest.approx(2.0, rel=1e-9) and s["t"][-1] == r["t_end"]
    assert r["l_end"] == s["l"][-1] > 0.5
    assert s["l"][0] == pytest.approx(0.5)
    # q0 is the total rate into both wings, in m^2/s: it tends to the injected Q0
    assert s["q0"][-1] == pytest.approx(5e-4, rel=1e-3)
    assert r["T_star"] == pytest.approx(12 * 0.01 * (30e9 / (1 - 0.35 ** 2)) ** 2 / 1e18)
    assert all(e["t"] <= 2.0 + 1e-12 for e in r["events"])
    # the CSV is the same series
    lines = csv.read_text().splitlines()
    assert lines[0] == HEADER and len(lines) == n + 1
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert np.allclose(data[:, 0], s["t"]) and np.allclose(data[:, 4], s["q0"])


def test_human_summary_and_negative_value_joined():
    p = phasemap("run", "--case", "table1-griffith")
    assert p.returncode == 0, p.stderr
    out = p.stdout
    assert "K0" in out and "static" in out and "wall" in out and "l = 5 m" in out
    assert "particles:" not in out                    # clean fluid: no particle line
    rep = dict(json.loads(phasemap("run", "--case", "table5-entry", "--t-end", "2",
                                   "--json").stdout))
    assert "particles: plug none; peak phibar" in cli.human_summary(rep)
    rep.update(plug="tip", t_plug=60.0, l_plug=19.2, x_plug=18.9)
    assert "particles: plug tip at t = 60 s, l = 19.2 m, x = 18.9 m" in cli.human_summary(rep)
    assert "note:" not in cli.human_summary(rep)      # no leak-off: no resolution note
    # a leak-off run below the leak-off cube's sub-cells or with another transport says so;
    # at the cube's resolution and transport it does not
    leak = dict(rep, CL=1e-5, C=0.2, efficiency=0.8, outcome="plug", arrest_cause=None, Qmax=None,
                pump_switches=0)
    assert ("the leak-off cube runs at 32 sub-cells with the muscl transport (implicit)"
            in cli.human_summary(leak) and "--plan leakoff" in cli.human_summary(leak))
    leak["options"] = dict(rep["options"], subcells=32)
    assert "note:" in cli.human_summary(leak)         # the Godunov flux, not the cube's
    leak["options"].update(transport="muscl", transport_stepping="implicit")
    assert "note:" not in cli.human_summary(leak)
    # `--E -1e9` must reach the range check (argparse alone says "expected one argument")
    p = phasemap("run", *with_value(BASE, "--E", "-1e9"))
    assert p.returncode == 2 and "E" in p.stderr and "> 0" in p.stderr


def test_no_command_and_help():
    assert phasemap().returncode == 2
    p = phasemap("run", "--help")
    assert p.returncode == 0 and "--KIc" in p.stdout and "--case" in p.stdout


# ------------------------------------------------------------------- bad input
BAD = [
    ("E", with_value(BASE, "--E", "-1")),
    ("E", with_value(BASE, "--E", "0")),
    ("E", with_value(BASE, "--E", "-1e9")),
    ("E", with_value(BASE, "--E", "abc")),
    ("E", with_value(BASE, "--E", "inf")),
    ("mu", with_value(BASE, "--mu", "0")),
    ("mu", with_value(BASE, "--mu", "-0.05")),
    ("Pw", with_value(BASE, "--Pw", "nan")),
    ("Pw", with_value(BASE, "--Pw", "-2e6")),
    ("l0", with_value(BASE, "--l0", "0")),
    ("a", BASE + ["--a", "0"]),
    ("a", BASE + ["--a", "-1e-4"]),
    ("a", BASE + ["--a", "x"]),
    ("nu", with_value(BASE, "--nu", "0.5")),
    ("nu", with_value(BASE, "--nu", "-0.1")),
    ("nu", with_value(BASE, "--nu", "NaN")),
    ("Phi", BASE + ["--a", "1e-4", "--Phi", "1"]),
    ("Phi", BASE + ["--a", "1e-4", "--Phi", "-0.1"]),
    ("Phi", BASE + ["--Phi", "nan"]),
    ("KIc", with_value(BASE, "--KIc", "-1")),
    ("E", without(BASE, "--E")),                      # missing required
    ("l0", without(BASE, "--l0")),
    ("nu", BASE + ["--nu"]),                          # flag without its value
    ("Q0", BASE + ["--inlet", "rate"]),               # rate without Q0
    ("Q0", BASE + ["--inlet", "rate", "--Q0", "0"]),
    ("Q0", BASE + ["--inlet", "rate", "--Q0", "fast"]),
    ("inlet", BASE + ["--inlet", "sideways"]),
    ("case", ["--case", "table9-nope"]),
    ("t-end", with_value(BASE, "--t-end", "0")),
    ("t-end", with_value(BASE, "--t-end", "soon")),
    ("l-end", BASE + ["--l-end", "0.05"]),            # not beyond l0
    ("n", BASE + ["--n", "3"]),
    ("n", BASE + ["--n", "4.5"]),
    ("dx", BASE + ["--dx", "0.03"]),                  # l0/dx not an integer
    ("dx", BASE + ["--dx", "-0.01"]),
    ("dx", BASE + ["--mesh", "bounded", "--dx", "0.01"]),
    ("n-tip", BASE + ["--n-tip", "-1"]),
    ("n-tip", BASE + ["--n-tip", "many"]),
    ("n-tip", BASE + ["--n-tip", "80"]),                   # beyond the ~40 the mesh allows
    ("n-tip", BASE + ["--dx", "0.01", "--n-tip", "4"]),     # the fixed mesh has no tip grading
    ("n-tip", BASE + ["--n", "96", "--n-tip", "32", "--transport-stepping", "explicit"]),
    ("n-tip", BASE + ["--n-tip", "28", "--transport-stepping", "explicit"]),   # n = 24
    ("mesh", BASE + ["--mesh", "adaptive"]),
    ("start", BASE + ["--start", "open"]),
    ("transport-stepping", BASE + ["--transport-stepping", "sometimes"]),
    ("scheme", BASE + ["--scheme", "paper", "--transport", "muscl"]),
    ("subcells", BASE + ["--subcells", "0"]),
    ("subcells", BASE + ["--subcells", "2.5"]),
    ("subcells", BASE + ["--subcells", "300"]),
    ("subcells", BASE + ["--dx", "0.01", "--subcells", "4"]),      # fixed mesh: no sub-cells
    ("coupling", BASE + ["--coupling", "midpoint"]),               # needs --subcells > 1
    ("coupling", BASE + ["--coupling", "later"]),
]


def main_io(capsys, *argv):
    """cli.main in this process: (exit status, stdout, stderr); argparse's exits included."""
    try:
        code = cli.main(list(argv))
    except SystemExit as e:
        code = e.code
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("param,args", BAD, ids=[f"{p}-{i}" for i, (p, _) in enumerate(BAD)])
def test_bad_input(param, args, tmp_path, capsys):
    out = tmp_path / "series.csv"
    code, stdout, stderr = main_io(capsys, "run", *args, "--json", "--series", str(out))
    assert code == 2, (code, stderr)
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr                    # ONE line
    assert param in lines[0], lines[0]
    assert stdout == ""
    assert list(tmp_path.iterdir()) == []             # no file written, no temp file left


@pytest.mark.parametrize("flag,value", [("--E", "-1"), ("--nu", "0.5"), ("--Pw", "nan"),
                                        ("--mu", "abc")])
def test_bad_input_subprocess(flag, value, tmp_path):
    out = tmp_path / "series.csv"
    p = phasemap("run", *with_value(BASE, flag, value), "--series", str(out))
    assert p.returncode == 2 and p.stdout == ""
    assert len(p.stderr.strip().splitlines()) == 1 and flag[2:] in p.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("extra", [[], ["--a", "1.183e-4", "--Phi", "0.2"]])
def test_n_tip_over_the_substep_budget_is_refused_at_once(extra, tmp_path):
    """The 96 + 32 grading that once ran for more than 11 minutes with the explicit transport:
    exit 2 at once, one line naming n-tip, the budget and the largest n-tip allowed at that n
    (24); nothing written. (The implicit default has no sub-step budget.)"""
    from solver.simulate import SUBSTEP_BUDGET
    out = tmp_path / "series.csv"
    p = phasemap("run", *BASE, *extra, "--l-end", "200", "--n", "96", "--n-tip", "32",
                 "--transport-stepping", "explicit", "--series", str(out))
    assert p.returncode == 2 and p.stdout == "", p.stderr
    line, = p.stderr.strip().splitlines()
    assert "n-tip" in line and "sub-steps" in line and f"{SUBSTEP_BUDGET:.0e}" in line, line
    assert "[0, 24]" in line, line
    assert list(tmp_path.iterdir()) == []


def test_bad_input_message_gives_range(capsys):
    _, _, err = main_io(capsys, "run", *with_value(BASE, "--nu", "0.5"))
    assert "nu" in err and "0.5)" in err
    _, _, err = main_io(capsys, "run", *with_value(BASE, "--Pw", "nan"))
    assert "Pw" in err and "> 0" in err
    _, _, err = main_io(capsys, "run", *BASE, "--Phi", "1.5")
    assert "Phi" in err and "[0" in err and "1" in err


def test_series_dir_missing(tmp_path, capsys):
    code, _, err = main_io(capsys, "run", *BASE, "--series", str(tmp_path / "no" / "s.csv"))
    assert code == 2 and "series" in err
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------- cases
def test_case_table_is_data():
    assert {"table1-griffith", "table2-kgd", "table4-h", "table5-h"} <= set(cases.CASES)
    for name, c in cases.CASES.items():
        assert isinstance(c["description"], str) and "\n" not in c["description"]
        assert c["table"]
        for k in ("E", "nu", "KIc", "mu", "Pw", "l0"):
            assert k in c["params"], (name, k)
    g = cases.get("table1-griffith")
    K0 = 4 * math.sqrt(2 / math.pi) * g["KIc"] / (g["Pw"] * math.sqrt(g["l0"]))
    assert K0 >= 4 * math.sqrt(2)                  # the O-regime: a static Griffith crack


def test_case_griffith_static():
    r = run_json("--case", "table1-griffith")
    assert r["status"] == "static" and r["regime"] == "O"
    assert r["K0"] >= 4 * math.sqrt(2)
    Ep = 20e9 / (1 - 0.2 ** 2)
    assert r["series"]["w0"][-1] == pytest.approx(4 * 1e6 * 5.0 / Ep)   # eq. 6.1 at x = 0
    assert r["series"]["p0"][-1] == pytest.approx(1e6)
    assert r["l_end"] == pytest.approx(5.0) and r["t_end"] == 0.0


def test_case_table4h_short():
    r = run_json("--case", "table4-h", "--l-end", "0.3")
    assert r["status"] == "success" and r["regime"] == "H"
    assert r["l_end"] >= 0.3 and r["l_end"] < 0.31
    assert r["inputs"]["Pw"] == 16e6 and r["inputs"]["E"] == 50e9
    assert r["l_end_requested"] == pytest.approx(0.3) and r["t_end_requested"] is None
    assert r["mass_error"] < 1e-10            # the Newton tolerance (measured ~1e-14)


def test_case_table2_kgd_and_table5h_short():
    r = run_json("--case", "table2-kgd", "--t-end", "0.5")
    assert r["inputs"]["inlet"] == "rate" and r["inputs"]["Q0"] == 5e-4
    assert r["t_end"] == pytest.approx(0.5)
    r = run_json("--case", "table5-h", "--t-end", "0.5", "--n", "16")
    assert r["inputs"]["KIc"] == 1.1e6 and r["options"]["n"] == 16
    assert r["t_end"] == pytest.approx(0.5)


def _args(*argv):
    return cli.build_parser().parse_args(["run", *argv])


def test_case_resolution_in_process():
    v, case = cli.resolve_inputs(_args("--case", "table4-h", "--Pw", "17e6"))
    assert case == "table4-h" and v["Pw"] == 17e6 and v["E"] == 50e9 and v["l_end"] == 10.0
    # an explicit end replaces the case's end condition
    v, _ = cli.resolve_inputs(_args("--case", "table5-h", "--l-end", "0.2"))
    assert v["l_end"] == 0.2 and "t_end" not in v
    # an explicit inlet pressure drops the case's Q0
    v, _ = cli.resolve_inputs(_args("--case", "table2-kgd", "--inlet", "pressure"))
    assert v["inlet"] == "pressure" and "Q0" not in v
    # --Q0 alone implies the rate inlet
    v, _ = cli.resolve_inputs(_args(*BASE, "--Q0", "1e-4"))
    assert v["inlet"] == "rate"


def test_options_conversion():
    v, _ = cli.resolve_inputs(_args(*BASE))
    phys = cli.make_physical(v)
    o = cli.make_options(v, phys)
    assert o.t_end == pytest.approx(0.5 / phys.T_star) and math.isinf(o.l_end)
    v, _ = cli.resolve_inputs(_args(*without(BASE, "--t-end")))
    o = cli.make_options(v, phys)
    assert o.l_end == pytest.approx(100.0) and math.isinf(o.t_end)   # default: l = 100 l0
    v, _ = cli.resolve_inputs(_args(*BASE, "--dx", "0.01"))
    o = cli.make_options(v, phys)
    assert o.mesh == "fixed" and o.dx == pytest.approx(0.1)
    v, _ = cli.resolve_inputs(_args(*BASE, "--n", "20"))
    o = cli.make_options(v, phys)
    assert o.mesh == "bounded" and o.n == 20


# ------------------------------------------------------------------- in-process stand-ins
def _fake_result(status, message="x", nan=False, n=5, particles=None):
    from solver.simulate import Result
    prm = particles
    t = np.linspace(0, 1e-3, n)
    l = np.linspace(1, 1.5, n)
    w0 = np.full(n, 1e-3)
    if nan:
        w0[-1] = np.nan
    return Result(status, message, prm, None, t=t, l=l, w0=w0, p0=np.ones(n), q0=np.ones(n),
                  K=np.ones(n), propagating=np.ones(n, bool), x=np.ones(3), w=np.ones(3),
                  p=np.ones(3), volume=1.0, injected=1.0, n_steps=n - 1, n_newton=3 * n,
                  wall_s=0.01, events=[dict(kind="propagation", t=1e-4, l=1.1)])


@pytest.fixture
def fake_simulate(monkeypatch):
    import solver.simulate as sim
    seen = {}

    def install(result):
        def fake(params, options=None):
            seen["params"], seen["options"] = params, options
            return result
        monkeypatch.setattr(sim, "simulate", fake)
        return seen
    return install


def test_failed_run_is_json_with_nulls(fake_simulate, capsys, tmp_path):
    fake_simulate(_fake_result(-1, "implicit step did not converge", nan=True))
    code = cli.main(["run", *BASE, "--json", "--series", str(tmp_path / "s.csv")])
    out = capsys.readouterr().out
    assert code == 1
    r = _no_nan(out)
    assert r["status"] == "failed" and r["series"]["w0"][-1] is None
    assert "null" in r["message"]
    lines = (tmp_path / "s.csv").read_text().splitlines()
    assert lines[0] == HEADER
    assert "nan" not in "".join(lines).lower()          # a missing value is an empty field
    assert lines[-1].split(",")[HEADER.split(",").index("w0_m")] == ""


def test_nan_in_a_successful_run_becomes_failed(fake_simulate, capsys):
    fake_simulate(_fake_result(0, "reached t_end", nan=True))
    assert cli.main(["run", *BASE, "--json"]) == 1
    r = _no_nan(capsys.readouterr().out)
    assert r["status"] == "failed" and "non-finite" in r["message"]


def test_solver_exception_is_failed(monkeypatch, capsys):
    import solver.simulate as sim

    def boom(params, options=None):
        raise FloatingPointError("overflow")
    monkeypatch.setattr(sim, "simulate", boom)
    assert cli.main(["run", *BASE, "--json"]) == 1
    r = _no_nan(capsys.readouterr().out)
    assert r["status"] == "failed" and "overflow" in r["message"]
    assert all(r["series"][k] == [] for k in SERIES_KEYS)


def test_max_steps_and_events_si(fake_simulate, capsys):
    fake_simulate(_fake_result(2, "step budget exhausted"))
    assert cli.main(["run", *BASE, "--json"]) == cli.EXIT_MAX_STEPS
    r = _no_nan(capsys.readouterr().out)
    assert r["status"] == "max_steps"
    assert r["events"][0]["l"] == pytest.approx(0.11)              # 1.1 l0, l0 = 0.1 m
    assert r["events"][0]["t"] == pytest.approx(1e-4 * r["T_star"])
    assert len({len(r["series"][k]) for k in SERIES_KEYS}) == 1


def test_particle_flags_reach_physical(fake_simulate, capsys):
    seen = fake_simulate(_fake_result(0, "reached t_end"))
    assert cli.main(["run", *BASE, "--a", "1.183e-4", "--Phi", "0.2", "--json"]) == 0
    phys = seen["params"]
    assert phys.a == 1.183e-4 and phys.Phi == 0.2
    r = _no_nan(capsys.readouterr().out)
    assert r["Phi"] == 0.2 and r["A0"] is not None and r["L_a"] == pytest.approx(phys.L_a)
    assert r["lam"] == pytest.approx(r["K0"] ** 2 / r["A0"])


# ------------------------------------------------------------------- CSV atomic writing
def test_csv_replaces_atomically(tmp_path):
    path = tmp_path / "s.csv"
    path.write_text("old contents\n")
    series = {k: [1.0, 2.0, None] for k in SERIES_KEYS}
    cli.write_series_csv(str(path), series)
    lines = path.read_text().splitlines()
    assert lines == [HEADER, "1.0,1.0,1.0,1.0,1.0,1.0", "2.0,2.0,2.0,2.0,2.0,2.0",
                     ",,,,,"]                            # missing values: empty fields
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.csv"]


def test_csv_never_half_written(tmp_path, monkeypatch):
    path = tmp_path / "s.csv"
    path.write_text("old contents\n")
    series = {k: [1.0, 2.0, object()] for k in SERIES_KEYS}     # fails mid-write
    with pytest.raises(TypeError):
        cli.write_series_csv(str(path), series)
    assert path.read_text() == "old contents\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.csv"]
    # a failing os.replace leaves no temp file and the old file intact
    monkeypatch.setattr(cli.os, "replace", lambda a, b: (_ for _ in ()).throw(OSError("full")))
    with pytest.raises(OSError):
        cli.write_series_csv(str(path), {k: [1.0] for k in SERIES_KEYS})
    assert path.read_text() == "old contents\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.csv"]


def test_csv_from_a_real_run(tmp_path):
    path = tmp_path / "out.csv"
    p = phasemap("run", "--case", "table4-h", "--l-end", "0.12", "--n", "16",
                 "--series", str(path))
    assert p.returncode == 0, p.stderr
    assert "status: success" in p.stdout
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    assert path.read_text().splitlines()[0] == HEADER
    assert data.shape[1] == 6 and np.all(np.isfinite(data))
    assert np.all(np.diff(data[:, 0]) > 0) and data[-1, 1] >= 0.12
    assert sorted(x.name for x in tmp_path.iterdir()) == ["out.csv"]


def test_bench_quick_measures_both_cases():
    """`phasemap bench --quick` prints measured figures (never asserted as timings): the table 4
    ladder with finite l(t) errors below 5 % on the bounded mesh (measured 0.2-1.5 %), and
    table 5's entry case with its entry time and plug kind at two resolutions, with the
    implicit and the explicit transport."""
    from phasemap.bench import run_bench
    lines = []
    rows = run_bench(quick=True, out=lines.append)
    t4 = [r for r in rows if "err_l" in r]
    t5 = [r for r in rows if r["resolution"].startswith("table5")]
    assert len(t4) == 6 and all(0.0 <= r["err_l"] < 0.05 for r in t4)
    assert len(t5) == 4 and all(r["plug"] in ("none", "entry", "tip") for r in t5)
    assert sorted(r["transport"] for r in t5) == ["explicit", "explicit", "implicit", "implicit"]
    assert all(np.isfinite(r["t_entry"]) and r["wall_s"] > 0.0 for r in t5)
    assert any(line.startswith("# table 5 entry case") for line in lines)


def test_leakoff_note_names_the_plans_subcells():
    """The run summary's note quotes the leak-off plan's own sub-cell count and transport."""
    from sweeps.plan import load
    plan = load(ROOT / "sweeps" / "plans" / "leakoff.toml")
    assert cli.LEAKOFF_SUBCELLS == plan.subcells
    assert cli.LEAKOFF_TRANSPORT == (plan.transport, plan.transport_stepping)


def test_bench_plan_ray_case_is_the_plans_ray():
    """The bench's plan-ray plug case (`leakoff-tip`) runs the leak-off plan's own ray: its
    parameters are ray_params of the plan's spec, its options the spec's Options but the mesh
    (which each rung sets) and what the entry pins (the flux it was measured with), and its
    bounded rungs the ray's own mesh refined 1, 2, 4 times."""
    import dataclasses
    from phasemap.bench import MESH_FIELDS, PLUG_CASES, _plug_case
    from phasemap.plug_ladder import plan_lam
    from sweeps.plan import load
    from sweeps.rays import ray_options, ray_params, ray_spec
    spec = PLUG_CASES["leakoff-tip"]
    prm, kw, bounded = _plug_case(spec)
    plan = load(ROOT / "sweeps" / "plans" / "leakoff.toml")
    ray = ray_spec(plan, plan_lam(plan, spec["lam"]), spec["Phi"], spec["C"], what="plug")
    assert prm == ray_params(ray)
    opt = ray_options(ray)
    assert bounded == tuple((opt.n, opt.n_tip, opt.tip_ratio, f) for f in (1, 2, 4))
    assert kw == {**{f.name: getattr(opt, f.name) for f in dataclasses.fields(opt)
                     if f.name not in MESH_FIELDS}, **spec.get("options", {})}
    assert prm.C0 > 0.0 and kw["stop_at_arrest"] == plan.stop_at_arrest   # a leak-off ray


def test_particle_runs_default_to_the_sweeps_resolution():
    """`phasemap run` with particles uses the cube's resolution (n = 24 and tip cells graded so
    that the smallest is <= 0.1 l0 at --l-end), so a single run and the sweep agree; clean fluid
    keeps n = 48 without grading; --n and --n-tip override."""
    from sweeps.plan import Plan
    from sweeps.rays import tip_cells
    plan = Plan()
    args = cli.build_parser().parse_args(["run", "--case", "table5-entry", "--l-end", "20"])
    values, _ = cli.resolve_inputs(args)
    phys = cli.make_physical(values)
    opt = cli.make_options(values, phys)
    assert opt.n == plan.n and opt.n_tip == tip_cells(plan.n, plan.n_tip, 20.0 / phys.l0,
                                                      plan.tip_cell)
    assert opt.n_tip > plan.n_tip          # 200 l0 needs more than the minimum of 8
    for extra, n, n_tip in ((["--n-tip", "0"], plan.n, 0), (["--n", "32", "--n-tip", "5"], 32, 5)):
        args = cli.build_parser().parse_args(["run", "--case", "table5-entry", "--l-end", "20",
                                              *extra])
        values, _ = cli.resolve_inputs(args)
        opt = cli.make_options(values, cli.make_physical(values))
        assert (opt.n, opt.n_tip) == (n, n_tip)
    args = cli.build_parser().parse_args(["run", *BASE])
    values, _ = cli.resolve_inputs(args)
    opt = cli.make_options(values, cli.make_physical(values))
    assert (opt.n, opt.n_tip) == (48, 0)


def test_muscl_transport_reaches_the_options_and_the_json(capsys):
    """--transport muscl runs the second-order flux with explicit sub-steps by default and with
    the backward-Euler update when asked, as the JSON says."""
    code, out, err = main_io(capsys, "run", "--case", "table2-midplug", "--transport", "muscl",
                             "--t-end", "2", "--json")
    assert code == 0, err
    d = json.loads(out)
    assert d["options"]["transport"] == "muscl"
    assert d["options"]["transport_stepping"] == "explicit"
    code, out, err = main_io(capsys, "run", "--case", "table2-midplug", "--transport", "muscl",
                             "--transport-stepping", "implicit", "--t-end", "2", "--json")
    assert code == 0, err
    assert json.loads(out)["options"]["transport_stepping"] == "implicit"


def test_subcells_reach_the_options_and_the_json(capsys):
    """--subcells K runs the transport on K sub-cells per cell, as the JSON says."""
    code, out, err = main_io(capsys, "run", "--case", "table2-midplug", "--subcells", "4",
                             "--t-end", "2", "--json")
    assert code == 0, err
    d = json.loads(out)
    assert d["options"]["subcells"] == 4 and d["status"] == "success"
    assert d["options"]["coupling"] == "split" and d["options"]["dphib_fall_max"] == 0.0
    code, out, err = main_io(capsys, "run", "--case", "table2-midplug", "--subcells", "4",
                             "--coupling", "midpoint", "--t-end", "2", "--json")
    assert code == 0, err
    d = json.loads(out)
    assert d["options"]["coupling"] == "midpoint" and d["particle_mass_error"] < 1e-12


def test_particle_flags_without_particles_are_named_on_stderr(capsys):
    """A particle-only flag on a clean fluid changes nothing: the run goes ahead (exit 0) and
    stderr names the flags; with particles, or without such flags, no note."""
    code, out, err = main_io(capsys, "run", "--case", "table5-h", "--subcells", "4",
                             "--stop-at-plug", "--t-end", "0.01", "--json")
    assert code == 0, err
    assert "--subcells, --stop-at-plug act on particles; this run has none" in err
    assert json.loads(out)["status"] == "success"
    code, out, err = main_io(capsys, "run", "--case", "table5-h", "--t-end", "0.01", "--json")
    assert code == 0 and "note" not in err
    code, out, err = main_io(capsys, "run", "--case", "table2-midplug", "--subcells", "4",
                             "--t-end", "0.5", "--json")
    assert code == 0 and "act on particles" not in err and "acts on particles" not in err


def test_efficiency_at_most_one_up_to_the_balance_round_off():
    """Stored fluid exceeds what entered only by the volume balance's round-off (measured
    2.5e-13 on table5-tip): the efficiency then reads 1, not 1.0000000000002; a real excess
    (a broken balance) stays visible."""
    r = _fake_result(0)
    r.volume, r.injected = 1.0 + 2.5e-13, 1.0
    assert r.efficiency == 1.0
    r.volume = 1.1
    assert r.efficiency == pytest.approx(1.1)
    r.volume = 0.8
    assert r.efficiency == pytest.approx(0.8)


# ------------------------------------------------------------------- --plan: a cube's numerics
def _ray_physical(plan, lam, Phi, C):
    """Table 5's rock and fluid with l0, a, C_L, Q_max, ends chosen so that the run is the
    plan's ray (K0, lam, Phi, C, Qn): the `phasemap run` flags of that ray, and its spec."""
    from sweeps.rays import ray_end, ray_spec
    E, nu, KIc, mu, Pw = 20e9, 0.2, 1.1e6, 0.05, 2e6
    Ep, Kp, mup = E / (1 - nu ** 2), 4.0 * math.sqrt(2.0 / math.pi) * KIc, 12.0 * mu
    K0 = plan.K0
    l0 = (Kp / (Pw * K0)) ** 2                       # K0 = K'/(P_w l0^1/2), eq. 3.13
    a = K0 ** 2 / lam * Pw * l0 / Ep                 # A0 = E' a/(P_w l0) = K0^2/lam
    T = mup * Ep ** 2 / Pw ** 3
    CL = C * K0 ** 2 * Pw * l0 / (2.0 * Ep * math.sqrt(T))        # C0 = C K0^2 = 2 C_L E' T^1/2/(P_w l0)
    Qmax = 2.0 * plan.Qn * K0 ** 4 * Pw ** 4 * l0 ** 2 / (Ep ** 3 * mup)   # both wings
    spec = ray_spec(plan, lam, Phi, C, what="plug")
    argv = ["--E", repr(E), "--nu", repr(nu), "--KIc", repr(KIc), "--mu", repr(mu),
            "--Pw", repr(Pw), "--l0", repr(l0), "--a", repr(a), "--Phi", repr(Phi),
            "--CL", repr(CL), "--Qmax", repr(Qmax),
            "--l-end", repr(ray_end(plan, lam) * l0), "--t-end", repr(plan.t_max * T)]
    return argv, spec, T, l0


ENDS = ("t_end", "l_end", "stop_at_plug")


@pytest.mark.parametrize("name", cli.plan_names())
def test_run_plan_takes_the_rays_numerics(name):
    """`phasemap run --plan NAME` runs with the Options of that plan's rays (sweeps.rays.
    ray_options of a ray's spec), field for field but the ends and stopping rules, at two
    lengths (the tip-cell rule depends on the end)."""
    import dataclasses
    from sweeps.rays import ray_end, ray_options, ray_spec
    plan = cli.load_run_plan(name)
    for lam in (plan.lams()[0], plan.lams()[-1]):
        spec = ray_spec(plan, lam, 0.2)
        ref = ray_options(spec)
        argv = [*BASE[:-2], "--a", "1e-5", "--Phi", "0.2", "--plan", name,
                "--l-end", repr(ray_end(plan, lam) * 0.1)]
        values, _ = cli.resolve_inputs(_args(*argv))
        opt = cli.make_options(values, cli.make_physical(values))
        diff = {f.name: (getattr(opt, f.name), getattr(ref, f.name))
                for f in dataclasses.fields(opt)
                if f.name not in ENDS and getattr(opt, f.name) != getattr(ref, f.name)}
        assert diff == {}, (name, lam)


def test_run_plan_flags_override_it():
    """Explicit flags replace the plan's numerics one by one; --n re-applies the plan's tip
    rule at the new n; a --case's start gives way to the plan's; a bad name exits 2."""
    from sweeps.rays import tip_cells
    plan = cli.load_run_plan("leakoff")
    argv = [*BASE[:-2], "--a", "1e-5", "--Phi", "0.2", "--plan", "leakoff", "--l-end", "5"]
    values, _ = cli.resolve_inputs(_args(*argv, "--subcells", "16", "--coupling", "midpoint"))
    opt = cli.make_options(values, cli.make_physical(values))
    assert (opt.subcells, opt.coupling, opt.transport, opt.start) == (16, "midpoint", "muscl",
                                                                       plan.start)
    values, _ = cli.resolve_inputs(_args(*argv, "--n", "48"))
    opt = cli.make_options(values, cli.make_physical(values))
    assert (opt.n, opt.n_tip) == (48, tip_cells(48, plan.n_tip, 50.0, plan.tip_cell,
                                                plan.tip_ratio))
    values, _ = cli.resolve_inputs(_args(*argv, "--start", "closed"))
    assert cli.make_options(values, cli.make_physical(values)).start == "closed"
    values, _ = cli.resolve_inputs(_args("--case", "table5-entry", "--plan", "leakoff"))
    assert cli.make_options(values, cli.make_physical(values)).start == plan.start == "griffith"
    r = phasemap("run", *argv, "--plan", "nosuch")
    assert r.returncode == 2 and "plan" in r.stderr and "leakoff" in r.stderr and not r.stdout
    # --scheme beside a plan: the plan's scheme replaced (no duplicate keyword), and a scheme
    # that contradicts the plan's transport is a clean exit 2 that names the plan
    values, _ = cli.resolve_inputs(_args(*argv, "--scheme", "converged"))
    assert cli.make_options(values, cli.make_physical(values)).subcells == plan.subcells
    r = phasemap("run", *argv, "--plan", "leakoff", "--scheme", "paper")
    assert r.returncode == 2 and "Traceback" not in r.stderr and "--plan leakoff" in r.stderr
    # --mesh bounded beside the paper plan's fixed elements: the plan's tip rule on the cells
    values, _ = cli.resolve_inputs(_args(*argv[:-2], "--plan", "paper", "--mesh", "bounded"))
    opt = cli.make_options(values, cli.make_physical(values))
    assert opt.mesh == "bounded" and opt.n_tip > 0


def test_run_plan_reproduces_a_cube_ray():
    """A physical run at --plan leakoff on table 5's rock, with l0, a, C_L, Q_max chosen to be
    the plan's ray lam = 53.35, C = 0.1 (an entry plug), plugs as sweeps.rays.run_ray does: same
    kind, t_plug within 1e-9 (the only difference is the unit conversions' round-off, ~1e-16 in
    K0, A0, C0, Qmax; a static-crack plug, not on a jamming cycle that such noise could tip)."""
    from phasemap.plug_ladder import plan_lam
    from sweeps.rays import run_ray
    plan = cli.load_run_plan("leakoff")
    argv, spec, T, _ = _ray_physical(plan, plan_lam(plan, 53.35), 0.2, 0.1)
    ref = run_ray(spec)
    r = run_json(*argv, "--plan", "leakoff", "--stop-at-plug")
    assert ref["plug"] == r["plug"] == "entry"
    assert r["t_plug"] / T == pytest.approx(ref["t_plug"], rel=1e-9)


def test_run_json_arrests_first_and_final():
    """`t_arrest`, `l_arrest` are the arrest the run ends in (Result.final_arrest, as the
    cube's), `t_first_arrest` the first: table 4's closed start arrests for a moment at the
    start and then propagates to its end, so the first is set and the final is null; a
    solver-unit error behind a flag keeps the solver's value apart from the flag's."""
    r = run_json("--case", "table4-h", "--l-end", "0.3")
    assert r["t_first_arrest"] is not None and r["t_first_arrest"] < 1e-3
    assert r["t_arrest"] is None and r["l_arrest"] is None and r["arrest_cause"] is None
    p = phasemap("run", *with_value(BASE, "--KIc", "1e200"))
    assert p.returncode == 2 and "invalid KIc: invalid K0=" in p.stderr
