"""The run store: every finished run, one JSON file named by a content hash of its inputs.

The key covers the run's spec (inputs and resolution) and the solver's version, taken as a
hash of the solver's source files and of the reduction in sweeps/rays.py, so that a changed
solver never reuses a stale result.
Files are written atomically (temporary file, fsync, rename): a sweep killed at any moment
leaves only whole records, and a resumed sweep recomputes exactly the runs that are missing.
Only the driver writes; workers return records to it.
"""
import hashlib
import json
from functools import lru_cache
from pathlib import Path

import solver

from .atomic import atomic_text


@lru_cache(maxsize=1)
def solver_version():
    """A hash of the sources that decide a record: the solver package (solver.source_hash) and
    sweeps/rays.py (which reduces a run to its record)."""
    h = hashlib.sha256(solver.source_hash().encode())
    h.update(Path(__file__).with_name("rays.py").read_bytes())
    return h.hexdigest()[:16]


def run_key(spec):
    """Content hash of a run spec together with the solver version."""
    text = json.dumps(dict(spec=spec, solver=solver_version()), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:24]


class RunStore:
    """A directory of finished runs, `<key>.json` each; failed runs go in `failed/`."""

    def __init__(self, root):
        self.root = Path(root)

    def _path(self, key, failed=False):
        return self.root / ("failed" if failed else "") / f"{key}.json"

    def get(self, spec):
        p = self._path(run_key(spec))
        if not p.exists():
            return None
        with open(p) as f:
            return json.load(f)

    def has(self, spec):
        return self._path(run_key(spec)).exists()

    def put(self, spec, record, failed=False):
        """Write a record atomically (a failure record does not count as finished)."""
        with atomic_text(self._path(run_key(spec), failed)) as f:
            json.dump(record, f, sort_keys=True)

    def failures(self):
        d = self.root / "failed"
        return sorted(d.glob("*.json")) if d.exists() else []

    def stale(self):
        """The records that no sweep will read again: keyed under another solver version (the
        key covers the solver's source, so after any solver edit every record goes stale) or
        unreadable. The store keeps them until `prune`."""
        out = []
        for p in sorted(self.root.rglob("*.json")) if self.root.exists() else []:
            try:
                current = run_key(json.loads(p.read_text())["spec"]) == p.stem
            except (OSError, ValueError, KeyError, TypeError):
                current = False
            if not current:
                out.append(p)
        return out

    def prune(self, paths=None):
        """Delete the stale records (finished and failed; `paths`: a `stale()` already read);
        returns how many went."""
        paths = self.stale() if paths is None else paths
        for p in paths:
            p.unlink(missing_ok=True)
        return len(paths)

    def __len__(self):
        return len(list(self.root.glob("*.json"))) if self.root.exists() else 0
