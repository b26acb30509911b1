"""The dask driver: runs ray specs on a distributed cluster, keeps the run store, shows progress.

Default: an embedded `distributed.LocalCluster` of N worker processes x 1 thread (2 on this
machine); `scheduler=ADDRESS` (or a scheduler file) uses an existing cluster instead. Each
worker pins numba and BLAS to one thread and loads the cached kernels once. A run that raises
(a dead worker, a bug) is retried, then recorded as failed with its error: one bad run never
stops a sweep. Records are written by this process only, as they arrive; the order of
completion never matters because records are keyed by content.
"""
import contextlib
import logging
import os
import re
import sys
import time

from solver.params import InputError

from .rays import ray_kind, run_ray
from .store import run_key

THREAD_VARS = ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
SCHEDULER_ADDRESS = re.compile(r"^(tcp|tls|inproc|ucx|ws|wss)://[^\s/:]+(:\d+)?$")


def _worker_setup():
    """On each worker: one numba thread, and the kernels loaded (from numba's cache) once."""
    import numba
    numba.set_num_threads(1)
    from solver.simulate import load_kernels
    load_kernels()
    return os.getpid()


@contextlib.contextmanager
def cluster(workers=2, scheduler=None, quiet=False):
    """A connected distributed.Client: an embedded LocalCluster, or the scheduler at ADDRESS
    (a `tcp://host:port` address or a scheduler JSON file)."""
    for v in THREAD_VARS:                  # inherited by the LocalCluster's worker processes
        os.environ.setdefault(v, "1")
    from distributed import Client, LocalCluster
    if scheduler:
        kw = dict(scheduler_file=scheduler) if os.path.isfile(scheduler) else dict(address=scheduler)
        if "address" in kw and not SCHEDULER_ADDRESS.match(scheduler):
            raise InputError("scheduler", "a dask scheduler address PROTOCOL://HOST:PORT (e.g. "
                             "tcp://10.0.0.5:8786) or an existing scheduler JSON file", scheduler)
        try:
            client = Client(timeout="30s", **kw)
        except (OSError, TimeoutError, ValueError, KeyError) as e:
            raise InputError("scheduler", "a dask scheduler that answers within 30 s (" +
                             " ".join(f"{type(e).__name__}: {e}".split())[:200] + ")",
                             scheduler) from None
        local = None
    else:
        local = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                             dashboard_address=":0", silence_logs=logging.ERROR)
        client = Client(local)
    try:
        if not quiet:
            print(f"[phasemap] dask dashboard: {client.dashboard_link}", file=sys.stderr)
        client.run(_worker_setup)
        yield client
    finally:
        client.close()
        if local is not None:
            local.close()


class Progress:
    """One status line on stderr: done / running / failed, runs per minute."""

    def __init__(self, total, label="sweep", quiet=False):
        self.total, self.label, self.quiet = total, label, quiet
        self.done = self.failed = self.running = 0
        self.t0 = time.perf_counter()

    def show(self, end=False):
        if self.quiet:
            return
        tty = sys.stderr.isatty()
        step = max(1, self.total // 20)
        if not tty and not end and self.done % step and self.done != self.total:
            return                       # a log file gets a line every 5 %, a terminal every run
        rate = 60.0 * self.done / max(time.perf_counter() - self.t0, 1e-9)
        print(f"{chr(13) if tty else ''}[{self.label}] {self.done}/{self.total} done, "
              f"{self.running} running, {self.failed} failed, {rate:.1f} runs/min",
              end="\n" if end or not tty else "",
              file=sys.stderr, flush=True)


def failure_record(spec, error):
    return dict(spec=spec, status="failed", plug="failed", message=f"{type(error).__name__}: {error}")


def run_specs(client, specs, store, retries=2, quiet=False, label="sweep"):
    """Records for all specs: from the store where finished, else computed (and stored).

    Returns (records in the order of specs, number computed now)."""
    from distributed import as_completed
    records = {}
    todo = []
    for spec in specs:
        key = run_key(spec)
        if key in records:
            continue
        rec = store.get(spec)
        if rec is not None:
            records[key] = rec
        else:
            todo.append(spec)
    prog = Progress(len(todo), label, quiet)
    futures = {client.submit(run_ray, s, key=f"ray-{run_key(s)}", retries=retries, pure=False): s
               for s in todo}
    prog.running = min(len(futures), _n_workers(client))
    prog.show()
    for fut in as_completed(futures):
        spec = futures[fut]
        try:
            rec = fut.result()
            store.put(spec, rec, failed=rec["status"] == "failed")
            if rec["status"] == "failed":
                prog.failed += 1
        except Exception as e:           # the run itself raised, after its retries
            rec = failure_record(spec, e)
            store.put(spec, rec, failed=True)
            prog.failed += 1
        records[run_key(spec)] = rec
        prog.done += 1
        prog.running = min(len(futures) - prog.done, _n_workers(client))
        prog.show()
    prog.show(end=True)
    return [records[run_key(s)] for s in specs], len(todo)


def _n_workers(client):
    try:
        return max(1, len(client.scheduler_info()["workers"]))
    except Exception:
        return 1


class DaskEvaluator:
    """Ray kinds (sweeps.rays.ray_kind: a plug kind, leakoff_arrest, none or failed) for
    (bracket, lam) asks, from the store or the cluster, one result per call (the
    `evaluate_many` of sweeps.bisect.search)."""

    def __init__(self, client, store, make_spec, retries=2):
        from distributed import as_completed
        self.client, self.store, self.make_spec, self.retries = client, store, make_spec, retries
        self.ready = []
        self.ac = as_completed()
        self.meta = {}
        self.n_computed = 0

    def __call__(self, asks):
        for i, lam in asks:
            spec = self.make_spec(i, lam)
            rec = self.store.get(spec)
            if rec is not None:
                self.ready.append(((i, lam), ray_kind(rec)))
                continue
            fut = self.client.submit(run_ray, spec, key=f"ray-{run_key(spec)}-{i}",
                                     retries=self.retries, pure=False)
            self.meta[fut.key] = (i, lam, spec)
            self.ac.add(fut)
        if self.ready:
            return self.ready.pop(0)
        fut = next(self.ac)
        i, lam, spec = self.meta.pop(fut.key)
        try:
            rec = fut.result()
        except Exception as e:
            rec = failure_record(spec, e)
        self.store.put(spec, rec, failed=rec["status"] == "failed")
        self.n_computed += 1
        return (i, lam), ray_kind(rec)
