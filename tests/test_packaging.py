"""What the project imports is what pyproject.toml declares.

.ci/run installs the project with its test extras into a fresh virtual environment, so an
undeclared import fails there; this test says which one, and fails even on a machine where the
package happens to be installed already (which is how an undeclared mpmath once passed CI)."""
import ast
import importlib.metadata as md
import re
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
OWN = {"solver", "sweeps", "phasemap", "tests"}


def _canonical(name):
    return re.sub(r"[-_.]+", "-", name).lower()


def _declared():
    """Distributions named by [project] dependencies and every optional extra; a requirement
    with extras (dask[distributed]) also declares those extras' packages by their names."""
    with open(ROOT / "pyproject.toml", "rb") as f:
        proj = tomllib.load(f)["project"]
    reqs = list(proj["dependencies"])
    for extra in proj.get("optional-dependencies", {}).values():
        reqs += extra
    out = set()
    for r in reqs:
        m = re.match(r"\s*([A-Za-z0-9_.-]+)\s*(?:\[([^\]]*)\])?", r)
        out.add(_canonical(m.group(1)))
        out |= {_canonical(e) for e in (m.group(2) or "").split(",") if e.strip()}
    return out


def _imports():
    """Top-level module names imported anywhere in the project's and the tests' sources."""
    mods = {}
    for path in sorted(ROOT.glob("*/*.py")):
        if path.parent.name not in OWN:
            continue
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for n in names:
                mods.setdefault(n.split(".")[0], path.relative_to(ROOT))
    return mods


def test_every_third_party_import_is_declared():
    declared = _declared()
    dists = md.packages_distributions()
    third = {m: where for m, where in _imports().items()
             if m not in sys.stdlib_module_names and m not in OWN}
    assert {"numpy", "mpmath", "hypothesis", "pytest"} <= set(third)   # the scan sees them
    missing = {m: str(where) for m, where in third.items()
               if not {_canonical(d) for d in dists.get(m, [m])} & declared}
    assert not missing, f"imported but not declared in pyproject.toml: {missing}"



def test_numba_cache_is_keyed_on_the_solver_sources():
    """numba does not see a change in a kernel's callee in another module; the solver therefore
    puts its cache in a directory named by the hash of all its sources (solver/__init__), so
    any edit compiles afresh. (Unless NUMBA_CACHE_DIR is set, which then wins.)"""
    import os

    import numba

    import solver
    if os.environ.get("NUMBA_CACHE_DIR"):
        assert numba.config.CACHE_DIR == os.environ["NUMBA_CACHE_DIR"]
    elif numba.config.CACHE_DIR:
        assert numba.config.CACHE_DIR.endswith(solver.source_hash())
    h = solver.source_hash()
    assert len(h) == 16 and h == solver.source_hash()
