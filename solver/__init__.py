"""phasemap.solver: the numerics of a plane-strain slurry-driven fracture (numpy, scipy, numba).

Dimensionless convention used inside every kernel (paper §3, but with the *initial*
half-length l0 as the fixed length scale instead of the moving L* = l of eq. 3.12):

    length  x, l  in units of l0
    opening w     in units of W = P_w l0 / E'
    pressure p    in units of P_w               (net pressure; no confining stress, as in the paper)
    time    t     in units of T* = mu' E'^2 / P_w^3          (eq. 3.12)
    flux    q     per wing, in units of P_w^4 l0^2 / (E'^3 mu')

so that E' = 1, mu' = 1 and the only remaining numbers are
    K0 = K' / (P_w l0^{1/2}),  A0 = E' a / (P_w l0),  Phi = phibar_0      (eq. 3.13 at l = l0)
with K' = 4 sqrt(2/pi) K_Ic, E' = E/(1-nu^2), mu' = 12 mu (eq. 3.2).  In these units
    lubrication   q = -w^3 dp/dx                                  (eq. 2.5 with Q^s = 1)
    elasticity    p(x) = 1/(4 pi) PV int_{-l}^{l} w'(s) / (x - s) ds   (eq. 2.2 / 3.3)
    LEFM tip      w ~ K0 (l - x)^{1/2}                             (eq. 2.10 / 3.8)
and along the run K = K0 l^{-1/2}, A = A0 / l, lam = K^2 / A = K0^2 / A0 (eq. 3.15).
"""
import hashlib
import os
from pathlib import Path

KEEP_CACHES = 8          # numba caches of this many solver versions are kept (12 MB each)


def source_hash():
    """A hash of the solver package's sources (every solver/*.py): its version, for numba's
    cache below and for the sweeps' run store (sweeps.store)."""
    h = hashlib.sha256()
    for p in sorted(Path(__file__).parent.glob("*.py")):
        h.update(p.name.encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:16]


def _numba_cache_dir():
    """numba's cache (cache=True) for this version of the solver's sources.

    numba invalidates a cached kernel when its own file changes, not when a kernel it calls in
    another module does (its documented cache-invalidation limit), so an edit of, say,
    solver/leakoff.py left solver.flow running the old losses until solver/__pycache__ was
    removed: a developer could write stale numbers into outputs/. Keying the cache directory on
    the hash of all solver sources makes any edit a fresh cache. The older versions' caches
    beyond KEEP_CACHES are removed (best effort). NUMBA_CACHE_DIR, when set, wins."""
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "phasemap-numba"
    here = base / source_hash()
    try:
        here.mkdir(parents=True, exist_ok=True)
        os.utime(here)
        old = sorted((p for p in base.iterdir() if p.is_dir() and p != here),
                     key=lambda p: p.stat().st_mtime, reverse=True)[KEEP_CACHES - 1:]
        import shutil
        for p in old:
            shutil.rmtree(p, ignore_errors=True)
    except OSError:
        return None                 # not writable: numba's own locations apply
    return here


if not os.environ.get("NUMBA_CACHE_DIR"):
    _dir = _numba_cache_dir()
    if _dir is not None:
        import numba
        numba.config.CACHE_DIR = str(_dir)
