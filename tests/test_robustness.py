"""The engine under bad input and under SIGKILL (issue: error against run time, stability).

Bad input anywhere (CLI flags, plan files, cube paths, predictions) must give one line on
stderr naming the parameter, exit status 2, and write nothing. A sweep killed with SIGKILL at
chosen points of its progress and resumed, several times over, must end with the cube of an
uninterrupted sweep (the run store only ever holds whole records)."""
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
TINY = ["n=8", "n_tip=2", "l_max=20", "positions=8", "Phi=[0.2]", "lam=[1.0,10.0]", "bisect_Phi=[]"]
EXPLICIT = 'transport_stepping="explicit"'
RUN = ["run", "--E", "20e9", "--nu", "0.2", "--KIc", "1e6", "--mu", "0.05", "--Pw", "2e6", "--l0", "0.1"]


def phasemap(*args, cwd, env=None, timeout=300):
    e = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""),
             PHASEMAP_STORE=str(Path(cwd) / "store"), **(env or {}))
    return subprocess.run([sys.executable, "-m", "phasemap", *args], cwd=cwd, capture_output=True,
                          text=True, timeout=timeout, env=e)


@pytest.fixture(scope="module")
def cube(tmp_path_factory):
    """A tiny real cube for the queries that need one."""
    d = tmp_path_factory.mktemp("cube")
    p = phasemap("sweep", str(ROOT / "sweeps/plans/tiny.toml"), *TINY, "--out", "c.nc", cwd=d)
    assert p.returncode == 0, p.stderr
    return d / "c.nc"


def _files(d):
    return sorted(str(p.relative_to(d)) for p in Path(d).rglob("*") if p.is_file())


BAD_PLAN_TEXT = {
    "syntax": "[plan\nname = 1",
    "unknown_key": "[plan]\nwobble = 3\n",
    "bad_Phi": "[plan]\nPhi = [1.5]\n",
    "bad_n": "[plan]\nn = 2\n",
    "bad_type": "[plan]\nn = \"many\"\n",
    "bad_inlet": "[plan]\ninlet = \"sideways\"\n",
}

# (argv, the parameter the message must name); {cube} and {plan:...} are filled in below
MALFORMED = [
    (RUN[:-2], "l0"),                                       # a required flag missing
    (RUN + ["--E", "x"], "E"),
    (RUN[:2] + ["-5"] + RUN[3:], "E"),
    (RUN + ["--Phi", "1.2", "--a", "1e-4"], "Phi"),
    (RUN + ["--a", "-1e-4", "--Phi", "0.2"], "a"),
    (RUN + ["--t-end", "0"], "t-end"),
    (RUN + ["--n", "2", "--t-end", "10"], "n"),
    (RUN + ["--inlet", "rate", "--t-end", "10"], "Q0"),
    (RUN + ["--dx", "0.03", "--mesh", "fixed", "--t-end", "10"], "dx"),
    (RUN + ["--case", "no-such-case"], "case"),
    (["sweep", "{plan:syntax}", "--out", "o.nc"], "plan"),
    (["sweep", "{plan:unknown_key}", "--out", "o.nc"], "wobble"),
    (["sweep", "{plan:bad_Phi}", "--out", "o.nc"], "Phi"),
    (["sweep", "{plan:bad_n}", "--out", "o.nc"], "n"),
    (["sweep", "{plan:bad_type}", "--out", "o.nc"], "n"),
    (["sweep", "{plan:bad_inlet}", "--out", "o.nc"], "inlet"),
    (["sweep", "missing.toml", "--out", "o.nc"], "plan"),
    (["sweep", "default", "n=3", "--out", "o.nc"], "n"),
    # the explicit transport's sub-step budget (the implicit default has none)
    (["sweep", "default", "n=96", "n_tip=32", EXPLICIT, "--out", "o.nc"], "n_tip"),
    (["sweep", "default", "tip_cell=1e-6", EXPLICIT, "--out", "o.nc"], "n_tip"),  # grown past it
    (["bisect", "--Phi", "0.2", "n_tip=28", EXPLICIT], "n_tip"),
    (["sweep", "default", "lam_max=0.1", "--out", "o.nc"], "lam_max"),
    (["sweep", "default", "noequals", "--out", "o.nc"], "override"),
    (["sweep", "default", "--out", "o.txt"], "out"),
    (["sweep", "default", "--out", "o.nc", "--workers", "0"], "workers"),
    (["sweep", "default", "--out", "o.nc", "--workers", "two"], "workers"),
    (["bisect", "--Phi", "1.5"], "Phi"),
    (["bisect", "--Phi", "abc"], "Phi"),
    (["bisect", "--Phi", "0.2", "--tol", "2"], "tol"),
    (["bisect", "--Phi", "0.2", "--cube", "nowhere.nc"], "cube"),
    (["bisect", "--Phi", "0.2", "bisect_lo=50"], "bisect_lo"),
    (["status", "nowhere.nc"], "cube"),
    (["status", "{notcube}"], "cube"),
    (["figures", "12", "--cube", "{cube}"], "FIG"),
    (["figures", "--cube", "nowhere.nc"], "cube"),
    (["predict", "--lam", "-3", "--Phi", "0.2", "--cube", "{cube}"], "lam"),
    (["predict", "--lam", "3", "--Phi", "1.0", "--cube", "{cube}"], "Phi"),
    (["predict", "--lam", "3", "--cube", "{cube}"], "Phi"),
    (["predict", "--K", "3", "--Phi", "0.2", "--cube", "{cube}"], "A"),
    (["predict", "--lam", "1e6", "--Phi", "0.2", "--cube", "{cube}"], "lam"),
    (["predict", "--lam", "3", "--Phi", "0.2", "--cube", "{notcube}"], "cube"),
    (["predict", "--E", "20e9", "--Phi", "0.2", "--cube", "{cube}"], "nu"),
    (["predict", "--lam", "nan", "--Phi", "0.2", "--cube", "{cube}"], "lam"),
    (["stress", "--n", "0"], "n"),
    (["convergence", "--out", "{notcube}"], "out"),
    (["convergence", "--only", "nosuch", "--out", "cv"], "only"),
    (["convergence", "--only", "griffith", "--out", "cv"], "out"),    # no CSV there to merge into
    # each value in range, the scales they make not (2026-12-24 review: these were tracebacks)
    (RUN + ["--E", "1e300", "--t-end", "1"], "T*"),
    (RUN + ["--Pw", "1e-300", "--t-end", "1"], "T*"),
    (RUN + ["--KIc", "1e300", "--t-end", "1"], "KIc"),
    (RUN + ["--CL", "1e300", "--t-end", "1"], "CL"),
    (RUN + ["--n", "100000", "--t-end", "1"], "n"),                 # a dense 80 GB matrix
    (RUN + ["--dx", "1e-7", "--t-end", "1"], "dx"),
    (RUN + ["--Phi", "0.2", "--t-end", "1"], "Phi"),                # particles without a size
    (["run", "--case", "table5-entry", "--scheme", "paper", "--transport-stepping", "implicit"],
     "transport-stepping"),                                          # was dropped silently
    (["run", "--case", "table5-entry", "--scheme", "paper", "--transport", "muscl"], "transport"),
    (["sweep", ".", "--out", "o.nc"], "plan"),                       # a directory
    (["sweep", "default", "--out", "o.nc", "--scheduler", "bogus"], "scheduler"),
    (["sweep", "default", "Phi=[]", "--out", "o.nc"], "Phi"),
    (["predict", "--E", "20e9", "--nu", "nan", "--KIc", "1e6", "--mu", "0.05", "--Pw", "2e6", "--l0", "0.1", "--a", "1e-4", "--Phi", "0.2", "--cube", "{cube}"], "nu"),
    (["predict", "--E", "20e9", "--nu", "0.2", "--KIc", "0", "--mu", "0.05", "--Pw", "2e6", "--l0", "0.1", "--a", "1e-4", "--Phi", "0.2", "--cube", "{cube}"], "KIc"),
    (["predict", "--lam", "3", "--Phi", "0.2", "--C", "nan", "--cube", "{cube}"], "C"),
    (["reproduce", "--leakoff-plan", "{plan:syntax}", "--only", "leakoff", "--out", "rp"],
     "leakoff-plan"),
    (["bench", "--quick", "--paper"], "paper"),
    (["stress", "--n", "1", "--workers", "1000"], "workers"),
]


@pytest.mark.parametrize("argv,param", MALFORMED, ids=[" ".join(a)[:60] for a, _ in MALFORMED])
def test_malformed_input_exits_2_naming_it_and_writes_nothing(argv, param, cube, tmp_path):
    (tmp_path / "notcube.nc").write_text("not a netCDF file\n")
    args = []
    for a in argv:
        if a.startswith("{plan:"):
            key = a[6:-1]
            (tmp_path / f"{key}.toml").write_text(BAD_PLAN_TEXT[key])
            a = f"{key}.toml"
        args.append(a.replace("{cube}", str(cube)).replace("{notcube}", "notcube.nc"))
    before = _files(tmp_path)
    p = phasemap(*args, cwd=tmp_path)
    assert p.returncode == 2, (args, p.returncode, p.stderr[-400:])
    err = p.stderr.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in p.stderr, p.stderr
    assert re.search(rf"(?<![A-Za-z_]){re.escape(param)}(?![A-Za-z_])", err[0]), (param, err[0])
    assert _files(tmp_path) == before, "a bad input wrote files"


def test_at_least_thirty_malformed_inputs():
    assert len(MALFORMED) >= 30


def _records(runs):
    """The run store's records, each checked to be whole JSON (a partial one fails here)."""
    recs = sorted(runs.glob("*.json")) + sorted(runs.glob("failed/*.json")) if runs.exists() else []
    for f in recs:
        json.loads(f.read_text())
    return recs


@pytest.mark.slow
def test_sigkill_on_progress_then_resume_gives_the_uninterrupted_cube(tmp_path):
    """Kill `phasemap sweep` (its whole process group: driver, scheduler, workers) with SIGKILL
    when its run store has reached chosen record counts (the first record, about half, about
    three quarters of the rays), then let it finish: the cube equals the one of an
    uninterrupted sweep, no partial record is ever left in the store, and the records that
    were already there are not recomputed. The kills follow the store's progress, not the
    clock, so they happen on a fast machine and on a slow one alike."""
    import xarray as xr
    # 24 rays of ~0.15 s each on 2 workers: records arrive ~0.1 s apart, and the store is polled
    # every 2 ms, so a kill lands between records however fast the machine is
    plan = ["n=8", "n_tip=2", "l_max=40", "positions=8", "Phi=[0.2,0.4]",
            "lam=[0.5,0.7,1.0,1.5,2.0,3.0,5.0,7.0,10.0,20.0,30.0,100.0]", "bisect_Phi=[]"]
    total = 24
    ref_dir, kill_dir = tmp_path / "ref", tmp_path / "kill"
    ref_dir.mkdir()
    kill_dir.mkdir()
    p = phasemap("sweep", "default", *plan, "--out", "c.nc", cwd=ref_dir)
    assert p.returncode == 0, p.stderr
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""),
               PHASEMAP_STORE=str(kill_dir / "store"))
    runs = kill_dir / "c.runs"
    kills = []                           # record counts in the store when each kill landed
    for target in (1, total // 2, 3 * total // 4):
        target = max(target, len(_records(runs)) + 1)    # each kill after new progress
        proc = subprocess.Popen([sys.executable, "-m", "phasemap", "sweep", "default", *plan,
                                 "--out", "c.nc"], cwd=kill_dir, env=env, start_new_session=True,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            t0 = time.monotonic()
            while proc.poll() is None and len(list(runs.glob("*.json"))) < target:
                assert time.monotonic() - t0 < 600, f"no progress to {target} records in 600 s"
                time.sleep(0.002)        # a poll interval, not a wait for a state
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                kills.append(len(_records(runs)))
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=60)
        _records(runs)                   # every record left is whole JSON
    print(f"kills at store counts {kills} of {total}")
    assert len(kills) >= 2, kills
    assert kills[0] > 0 and kills == sorted(set(kills)), kills      # each after new records
    before = {f.name: f.stat().st_mtime_ns for f in runs.glob("*.json")}
    p = phasemap("sweep", "default", *plan, "--out", "c.nc", cwd=kill_dir)
    assert p.returncode == 0, p.stderr
    after = {f.name: f.stat().st_mtime_ns for f in runs.glob("*.json")}
    assert len(after) == total and all(after[k] == v for k, v in before.items())   # none redone
    a = xr.open_dataset(ref_dir / "c.nc").load().drop_vars("wall_s")
    b = xr.open_dataset(kill_dir / "c.nc").load().drop_vars("wall_s")
    xr.testing.assert_identical(a, b)
