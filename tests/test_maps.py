"""Figures 9, 10, 13, 14 from the cube, plug predictions, and the one-command main job.

A small cube is built once by a real sweep (two Phi, three rays, lam_c bisected at both Phi).
Our solver finds no plug on these rays (plug kind "none" everywhere, bisection "no_switch"):
that is a physics result, so nothing here assumes a plug in the real cube. A SYNTHETIC cube
(the real one with plug / state codes and lam_c set by hand) gives predictions on both sides
of lam_c. Subprocess tests run `python -m phasemap` from the project root.
"""
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from phasemap import figures, regimes
from phasemap.predict import OutOfRange, predict
from solver.params import InputError, Physical
from sweeps import cube as _cube
from sweeps.jobs import sweep
from sweeps.plan import Plan
from sweeps.rays import PLUG_CODES, STATE_CODES, ray_spec, run_ray

ROOT = Path(__file__).resolve().parents[1]
PLAN = Plan(name="t", Phi=(0.2, 0.6), lam=(1.0, 10.0, 100.0), l_max=20.0, n=8, n_tip=2,
            positions=8, bisect_Phi=(0.2, 0.6))
LAMBDA_C = [dict(Phi=0.2, lambda_c=3.0, lo=2.9, hi=3.1, err=0.1, n_runs=9, outcome="found"),
            dict(Phi=0.6, lambda_c=70.0, lo=68.0, hi=72.0, err=2.0, n_runs=9, outcome="found")]
PHYS = dict(E=20e9, nu=0.2, KIc=1.1e6, mu=0.05, Pw=2e6, l0=0.1, a=1.183e-4, Phi=0.2)
FIG_FILES = [f"fig{n}.{ext}" for n in figures.PER_C for ext in ("png", "pdf")]
PREDICT_KEYS = {"plug", "regime", "lam", "Phi", "lambda_c", "lambda_c_lo", "lambda_c_hi"}


def phasemap(*args, timeout=120):
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run([sys.executable, "-m", "phasemap", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, env=env, cwd=ROOT)


# ------------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def real(tmp_path_factory):
    """(dataset, path) of a cube built by a real sweep."""
    path = tmp_path_factory.mktemp("real") / "cube.nc"
    ds, summary = sweep(PLAN, path, workers=2, quiet=True)
    assert summary["failed"] == 0 and summary["runs"] == 6
    assert path.is_file()
    return ds, path


def _synthetic(ds):
    """Plugs by hand: at Phi = 0.2 lam_c = 3 (lam 1 entry, 10 and 100 tip); at Phi = 0.6
    lam_c = 70 (lam 1 and 10 entry, 100 tip). The last three positions of a ray are plugged."""
    syn = ds.copy(deep=True)
    plug = syn["plug"].values[:, 0]         # the one C slice (C = 0): views into the cube
    state = syn["state"].values[:, 0]
    lams = syn["lam"].values
    for i, P in enumerate(syn["Phi"].values):
        lc = 3.0 if math.isclose(P, 0.2) else 70.0
        for j, lam in enumerate(lams):
            kind = "entry" if lam < lc else "tip"
            plug[i, j] = PLUG_CODES[kind]
            state[i, j, -3:] = STATE_CODES[kind + "_plugged"]
            syn["t_plug"].values[i, 0, j] = 2.0 + j
            syn["l_plug"].values[i, 0, j] = 10.0 + j
    return _cube.with_lambda_c(syn, LAMBDA_C)


@pytest.fixture(scope="module")
def synth(real, tmp_path_factory):
    """(dataset, path) of the synthetic cube, written as netCDF like a real one."""
    syn = _synthetic(real[0])
    path = tmp_path_factory.mktemp("synth") / "cube.nc"
    _cube.write(syn, path)
    return _cube.read(path), path


@pytest.fixture(params=["real", "synth"])
def any_cube(request):
    return request.getfixturevalue(request.param)


# ------------------------------------------------------------------------------- the cubes
def test_real_cube_is_what_the_sweep_found(real):
    ds, _ = real
    codes = _cube.decode(ds["plug"])
    assert set(codes[int(c)] for c in ds["plug"].values.ravel()) <= {"none", "entry", "tip"}
    assert ds["Phi_c"].values.tolist() == [0.2, 0.6]
    assert ds["lam"].values.tolist() == [1.0, 10.0, 100.0]


def test_synthetic_cube_holds_the_hand_set_values(synth):
    ds, _ = synth
    codes = _cube.decode(ds["plug"])
    assert [[codes[int(c)] for c in row] for row in ds["plug"].values[:, 0]] == [
        ["entry", "tip", "tip"], ["entry", "entry", "tip"]]
    assert ds["lambda_c"].values.tolist() == [[3.0], [70.0]]
    oc = _cube.decode(ds["bisect_outcome"])
    assert [oc[int(c)] for c in ds["bisect_outcome"].values[:, 0]] == ["found", "found"]


# ------------------------------------------------------------------------------- figures
def test_figures_build_and_are_deterministic(any_cube, tmp_path):
    ds, _ = any_cube
    a = figures.draw(ds, tmp_path / "a")
    b = figures.draw(ds, tmp_path / "b")
    assert sorted(p.name for p in a) == sorted(FIG_FILES)
    for pa in a:
        pb = tmp_path / "b" / pa.name
        assert pa.stat().st_size > 1000, pa
        assert pa.read_bytes() == pb.read_bytes(), f"{pa.name} differs between two draws"
    assert all(p.read_bytes().startswith(b"\x89PNG") for p in a if p.suffix == ".png")
    assert all(p.read_bytes().startswith(b"%PDF") for p in a if p.suffix == ".pdf")
    assert len(b) == len(a)


def test_draw_a_subset(synth, tmp_path):
    paths = figures.draw(synth[0], tmp_path, which=("14",))
    assert sorted(p.name for p in paths) == ["fig14.pdf", "fig14.png"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fig14.pdf", "fig14.png"]


def test_cli_figures_subset(real, tmp_path):
    out = tmp_path / "figs"
    r = phasemap("figures", "9", "14", "--cube", real[1], "--out", out)
    assert r.returncode == 0, r.stderr
    names = sorted(p.name for p in out.iterdir())
    assert names == ["fig14.pdf", "fig14.png", "fig9.pdf", "fig9.png"]
    assert all((out / n).stat().st_size > 0 for n in names)
    printed = [Path(line) for line in r.stdout.split()]
    assert sorted(p.name for p in printed) == names
    # the same bytes as drawn in this process (determinism across processes)
    here = figures.draw(_cube.read(real[1]), tmp_path / "here", which=("9", "14"))
    for p in here:
        assert p.read_bytes() == (out / p.name).read_bytes(), p.name


def test_cli_figures_out_is_a_file(real, tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    r = phasemap("figures", "--cube", real[1], "--out", f)
    assert r.returncode == 2
    assert "out" in r.stderr


def test_cli_figures_unknown_figure(real, tmp_path):
    r = phasemap("figures", "11", "--cube", real[1], "--out", tmp_path / "o")
    assert r.returncode == 2
    assert "FIG" in r.stderr and "11" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_cli_figures_missing_cube(tmp_path):
    r = phasemap("figures", "--cube", tmp_path / "nope.nc", "--out", tmp_path / "o")
    assert r.returncode == 2
    assert "cube" in r.stderr
    assert not (tmp_path / "o").exists()


def test_cli_figures_not_a_netcdf(tmp_path):
    bad = tmp_path / "bad.nc"
    bad.write_text("this is not a netCDF file\n")
    r = phasemap("figures", "--cube", bad, "--out", tmp_path / "o")
    assert r.returncode == 2
    assert "cube" in r.stderr
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "o").exists()


# ------------------------------------------------------------------------------- predict
@pytest.mark.parametrize("lam, plug", [(1.0, "entry"), (1.5, "entry"), (2.9, "uncertain"),
                                       (3.0, "uncertain"), (3.1, "uncertain"), (3.2, "tip"),
                                       (10.0, "tip"), (100.0, "tip")])
def test_predict_both_sides_of_lambda_c(synth, lam, plug):
    out = predict(synth[0], lam=lam, Phi=0.2)
    assert out["plug"] == plug
    assert out["lambda_c"] == pytest.approx(3.0)
    assert (out["lambda_c_lo"], out["lambda_c_hi"]) == pytest.approx((2.9, 3.1))
    assert out["lambda_c_outcome"] == "found"
    assert out["lam"] == lam and out["Phi"] == 0.2
    assert out["regime"] == ("S" if lam >= 60 else "H-S")
    if plug == "uncertain":
        assert "bracket" in out["note"]


def test_predict_at_the_other_bisected_Phi(synth):
    ds = synth[0]
    assert predict(ds, lam=10.0, Phi=0.6)["plug"] == "entry"
    assert predict(ds, lam=69.0, Phi=0.6)["plug"] == "uncertain"
    assert predict(ds, lam=100.0, Phi=0.6)["plug"] == "tip"


def test_predict_carries_the_cube_ray(synth):
    ds = synth[0]
    out = predict(ds, lam=10.0, Phi=0.2)
    ray = out["ray"]
    assert ray["lam"] == 10.0 and ray["plug"] == "tip"
    assert ray["t_plug_Tstar"] == pytest.approx(3.0)
    assert ray["l_plug_over_l0"] == pytest.approx(11.0)
    assert ray["l_plug_over_Lk"] == pytest.approx(11.0 / float(ds.attrs["K0"]) ** 2)
    assert "ray" not in predict(ds, lam=5.0, Phi=0.2)       # no cube ray within 5 % of lam


def test_predict_lambda_c_interpolated_linearly_in_Phi(synth):
    out = predict(synth[0], lam=10.0, Phi=0.4)
    assert out["lambda_c"] == pytest.approx(3.0 + (70.0 - 3.0) * 0.5)       # 36.5
    assert out["lambda_c_lo"] == pytest.approx(2.9 + (68.0 - 2.9) * 0.5)
    assert out["lambda_c_hi"] == pytest.approx(3.1 + (72.0 - 3.1) * 0.5)
    assert out["plug"] == "entry"
    assert predict(synth[0], lam=50.0, Phi=0.4)["plug"] == "tip"
    q = predict(synth[0], lam=10.0, Phi=0.3)["lambda_c"]
    assert q == pytest.approx(3.0 + (70.0 - 3.0) * 0.25)
    assert "ray" not in out                                  # 0.4 is not a cube Phi


@pytest.mark.parametrize("K, A", [(5.547001962252291, 3.077), (2.0, 0.4), (0.5, 0.004),
                                  (4.0, 1.6)])
def test_predict_from_K_and_A(synth, K, A):
    out = predict(synth[0], K=K, A=A, Phi=0.2)
    assert out["lam"] == pytest.approx(K * K / A)
    assert out["regime"] == regimes.region(1.0 / K ** 2, 1.0 / A)
    assert out["l_over_Lk"] == pytest.approx(1.0 / K ** 2)
    assert out["l_over_La"] == pytest.approx(1.0 / A)
    assert out["plug"] == ("entry" if K * K / A < 2.9 else "tip")


def test_predict_K_A_regimes(synth):
    ds = synth[0]
    assert predict(ds, K=5.547001962252291, A=3.077, Phi=0.2)["regime"] == "H"
    assert predict(ds, K=2.0, A=0.4, Phi=0.2)["regime"] == "H-S"
    assert predict(ds, K=0.5, A=0.004, Phi=0.2)["regime"] == "S"


def test_predict_K_A_consistent_lam(synth):
    assert predict(synth[0], K=2.0, A=0.4, lam=10.0, Phi=0.2)["lam"] == pytest.approx(10.0)
    with pytest.raises(InputError) as e:
        predict(synth[0], K=2.0, A=0.4, lam=20.0, Phi=0.2)
    assert e.value.param == "lam"


def test_predict_physical(synth):
    p = Physical(**PHYS)
    d = p.dimensionless()
    out = predict(synth[0], physical=p)
    assert out["lam"] == pytest.approx(d.lam, rel=1e-9)
    assert out["Phi"] == 0.2
    assert out["regime"] == regimes.region(1.0 / d.K0 ** 2, 1.0 / d.A0)
    assert out["plug"] == ("entry" if d.lam < 2.9 else "tip" if d.lam > 3.1 else "uncertain")


def test_predict_physical_without_radius(synth):
    p = Physical(**dict(PHYS, a=None))
    with pytest.raises(InputError) as e:
        predict(synth[0], physical=p)
    assert e.value.param == "a"


@pytest.mark.parametrize("kw, param", [(dict(lam=1e4, Phi=0.2), "lam"),
                                       (dict(lam=0.5, Phi=0.2), "lam"),
                                       (dict(lam=10.0, Phi=0.9), "Phi"),
                                       (dict(lam=10.0, Phi=0.1), "Phi")])
def test_predict_out_of_range(synth, kw, param):
    with pytest.raises(OutOfRange) as e:
        predict(synth[0], **kw)
    assert e.value.param == param
    assert "phasemap bisect" in str(e.value)
    assert "phasemap bisect" in e.value.command
    assert isinstance(e.value, InputError)


@pytest.mark.parametrize("kw, param", [(dict(lam=-3.0, Phi=0.2), "lam"),
                                       (dict(lam=0.0, Phi=0.2), "lam"),
                                       (dict(lam=float("nan"), Phi=0.2), "lam"),
                                       (dict(lam=10.0, Phi=1.5), "Phi"),
                                       (dict(lam=10.0, Phi=0.0), "Phi"),
                                       (dict(lam=10.0), "Phi"),
                                       (dict(Phi=0.2), "lam"),
                                       (dict(K=2.0, Phi=0.2), "A"),
                                       (dict(A=0.4, Phi=0.2), "K"),
                                       (dict(K=-2.0, A=0.4, Phi=0.2), "K")])
def test_predict_malformed(synth, kw, param):
    with pytest.raises(InputError) as e:
        predict(synth[0], **kw)
    assert not isinstance(e.value, OutOfRange)
    assert e.value.param == param
    assert param in str(e.value)


def test_predict_on_real_cube_without_switch(real):
    out = predict(real[0], lam=3.0, Phi=0.2)
    assert out["lambda_c"] is None and out["lambda_c_lo"] is None and out["lambda_c_hi"] is None
    assert out["lambda_c_outcome"] == "no_switch"
    assert out["plug"] in ("none", "entry", "tip")
    assert "no entry/tip switch" in out["note"]


@pytest.mark.parametrize("lam", [1.0, 100.0])
def test_predict_agrees_with_a_direct_run(real, lam):
    """On the real cube (no switch found) the prediction at a cube ray is the plug kind of
    the same ray run directly with the solver."""
    ds, _ = real
    rec = run_ray(ray_spec(PLAN, lam, 0.2))
    assert rec["status"] != "failed", rec["message"]
    out = predict(ds, lam=lam, Phi=0.2)
    assert out["plug"] == rec["plug"]
    assert out["ray"]["plug"] == rec["plug"]
    codes = _cube.decode(ds["plug"])
    assert codes[int(ds["plug"].sel(Phi=0.2, C=0.0, lam=lam))] == rec["plug"]


# ------------------------------------------------------------------------------- CLI predict
def test_cli_predict_json(real):
    r = phasemap("predict", "--lam", "3", "--Phi", "0.2", "--cube", real[1], "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert PREDICT_KEYS <= set(out)
    assert out["lam"] == 3.0 and out["Phi"] == 0.2
    assert out["lambda_c"] is None
    assert out == predict(real[0], lam=3.0, Phi=0.2)
    assert out["C"] == 0.0 and out["C_slices"] == [0.0]


def test_cli_predict_json_synthetic(synth):
    r = phasemap("predict", "--lam", "3", "--Phi", "0.2", "--cube", synth[1], "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert PREDICT_KEYS <= set(out)
    assert out["plug"] == "uncertain"
    assert (out["lambda_c"], out["lambda_c_lo"], out["lambda_c_hi"]) == pytest.approx(
        (3.0, 2.9, 3.1))


def test_cli_predict_text(synth):
    r = phasemap("predict", "--lam", "10", "--Phi", "0.2", "--cube", synth[1])
    assert r.returncode == 0, r.stderr
    assert "plug expected: tip" in r.stdout


def test_cli_predict_negative_lam(synth):
    r = phasemap("predict", "--lam", "-3", "--Phi", "0.2", "--cube", synth[1])
    assert r.returncode == 2
    assert "lam" in r.stderr
    assert r.stdout == ""


def test_cli_predict_out_of_range(synth):
    r = phasemap("predict", "--lam", "1e5", "--Phi", "0.2", "--cube", synth[1])
    assert r.returncode == 2
    assert "phasemap bisect" in r.stderr
    assert r.stdout == ""


def test_cli_predict_physical(synth):
    args = [a for k, v in PHYS.items() for a in (f"--{k}", str(v))]
    r = phasemap("predict", *args, "--cube", synth[1], "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["lam"] == pytest.approx(Physical(**PHYS).dimensionless().lam, rel=1e-9)


@pytest.mark.parametrize("missing", ["mu", "a"])
def test_cli_predict_physical_flag_missing(synth, missing):
    args = [a for k, v in PHYS.items() if k != missing for a in (f"--{k}", str(v))]
    r = phasemap("predict", *args, "--cube", synth[1])
    assert r.returncode == 2
    assert missing in r.stderr.split(":", 2)[-1]
    assert f"invalid {missing}=" in r.stderr
    assert r.stdout == ""


def test_cli_predict_missing_cube(tmp_path):
    r = phasemap("predict", "--lam", "3", "--Phi", "0.2", "--cube", tmp_path / "none.nc")
    assert r.returncode == 2
    assert "cube" in r.stderr


def test_cli_predict_phi0(synth):
    r = phasemap("predict", "--lam", "10", "--phi0", str(0.585 * 0.6), "--cube", synth[1], "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["Phi"] == pytest.approx(0.6) and out["plug"] == "entry"
    r = phasemap("predict", "--lam", "10", "--phi0", "0.1", "--Phi", "0.2", "--cube", synth[1])
    assert r.returncode == 2 and "phi0" in r.stderr


# ------------------------------------------------------------------------------- status
def test_status_of_the_cubes(real, synth):
    from sweeps.jobs import status
    st = status(real[1])
    assert (st["rays"], st["done"], st["failed"], st["missing"]) == (6, 6, 0, 0)
    assert sum(st["plug_kinds"].values()) == 6
    assert [r["outcome"] for r in st["lambda_c"]] == ["no_switch", "no_switch"]
    assert all(r["lambda_c"] is None for r in st["lambda_c"])
    st = status(synth[1])
    assert st["plug_kinds"] == {"none": 0, "entry": 3, "tip": 3, "mid": 0, "leakoff_arrest": 0}
    assert [(r["Phi"], r["lambda_c"], r["lo"], r["hi"], r["err"], r["outcome"])
            for r in st["lambda_c"]] == [(0.2, 3.0, 2.9, 3.1, 0.1, "found"),
                                         (0.6, 70.0, 68.0, 72.0, 2.0, "found")]


def test_cli_status(synth, tmp_path):
    r = phasemap("status", synth[1], "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["plug_kinds"] == {"none": 0, "entry": 3, "tip": 3, "mid": 0,
                                                  "leakoff_arrest": 0}
    r = phasemap("status", synth[1])
    assert r.returncode == 0 and "lambda_c 3 in [2.9, 3.1]" in r.stdout
    r = phasemap("status", tmp_path / "none.nc")
    assert r.returncode == 2 and "cube" in r.stderr


def test_cli_status_reports_and_prunes_the_run_store(synth, tmp_path):
    import shutil
    from sweeps.jobs import store_for
    cube = tmp_path / "c.nc"
    shutil.copy(synth[1], cube)
    st = store_for(cube)
    (st.root / "failed").mkdir(parents=True)
    (st.root / "failed" / "abc.json").write_text(json.dumps(dict(spec=dict(lam=1.0))))
    r = phasemap("status", cube, "--json")
    assert r.returncode == 0 and json.loads(r.stdout)["store"] == dict(
        path=str(st.root), records=1, stale=1, pruned=0)
    r = phasemap("status", cube, "--prune")
    assert r.returncode == 0 and "1 pruned" in r.stdout and st.stale() == []


# ------------------------------------------------------------------------------- reproduce
@pytest.mark.slow
def test_reproduce_main_job_and_resume(tmp_path):
    out = tmp_path / "out"
    args = ("reproduce", "n=8", "n_tip=2", "l_max=20", "positions=8", "Phi=[0.2]",
            "lam=[1.0,10.0]", "bisect_Phi=[0.2]", "--only", "converged", "--out", out)
    r = phasemap(*args, timeout=240)
    assert r.returncode == 0, r.stderr[-2000:]
    assert (out / "cube.nc").is_file()
    assert (out / "cube.plan.json").is_file()
    for name in FIG_FILES:
        assert (out / name).stat().st_size > 0, name
        assert str(out / name) in r.stdout
    assert str(out / "cube.nc") in r.stdout
    assert str(out / "cube.plan.json") in r.stdout
    plan = json.loads((out / "cube.plan.json").read_text())
    assert plan["Phi"] == [0.2] and plan["rays_lam"] == [1.0, 10.0] and plan["n"] == 8
    ds = _cube.read(out / "cube.nc")
    assert ds["lam"].values.tolist() == [1.0, 10.0]
    assert ds["Phi_c"].values.tolist() == [0.2]
    assert "2 computed now" in r.stdout

    again = phasemap(*args, timeout=240)
    assert again.returncode == 0, again.stderr[-2000:]
    assert "0 computed now" in again.stdout
    for name in FIG_FILES:
        assert (out / name).stat().st_size > 0, name


@pytest.mark.slow
def test_reproduce_only_paper_writes_a_labelled_cube(tmp_path):
    """`reproduce --only paper`: the paper scheme's cube and figures in DIR/paper, the cube
    labelled (attribute scheme = "paper"), nothing of the converged part written."""
    out = tmp_path / "out"
    r = phasemap("reproduce", "--only", "paper", "l_max=12", "positions=8", "Phi=[0.2]",
                 "lam=[10.0,100.0]", "bisect_Phi=[]", "--out", out, timeout=240)
    assert r.returncode == 0, r.stderr[-2000:]
    assert not (out / "cube.nc").exists()
    ds = _cube.read(out / "paper" / "cube.nc")
    assert ds.attrs["scheme"] == "paper" and "paper scheme (diagnostic)" in ds.attrs["title"]
    assert json.loads(ds.attrs["plan"])["scheme"] == "paper"
    for name in FIG_FILES:
        assert (out / "paper" / name).stat().st_size > 0, name
    assert "paper scheme (diagnostic)" in r.stdout
    st = phasemap("status", out / "paper" / "cube.nc", "--json")
    assert st.returncode == 0 and json.loads(st.stdout)["scheme"] == "paper"
    bad = phasemap("reproduce", "--only", "nonsense", "--out", out)
    assert bad.returncode == 2 and "only" in bad.stderr
