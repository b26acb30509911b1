"""lam_c(Phi): where the plug kind switches from entry (small lam) to not-entry (large lam).

`Bracket` is the search for one Phi as a pure state machine (no dask): it says which lam it
wants evaluated next and takes plug kinds back, so the same logic runs against a synthetic
plug-kind function in the tests and against the cluster in `search`. It grows the starting
bracket geometrically when it does not enclose the switch, then k-sections it (k interior
points at once, log-spaced, k = the workers free for it) until hi/lo - 1 <= tol. Above the
switch the paper sees tip plugs; a run that does not plug within its ray ("none") also counts
as not-entry, and the kinds seen above lam_c are reported so that a reader can tell the two.
"""
import math
import time

ENTRY = "entry"


class Bracket:
    def __init__(self, Phi, lo, hi, tol, lam_min, lam_max, grow=4.0):
        self.Phi, self.lo, self.hi, self.tol = Phi, float(lo), float(hi), float(tol)
        self.lam_min, self.lam_max, self.grow = float(lam_min), float(lam_max), float(grow)
        self.kinds = {}
        self.outcome = None              # None while searching; then "found" | "no-switch" | "failed"
        self.reason = ""

    # -- what to run next ------------------------------------------------------------------
    def wants(self, k, pending=()):
        """Up to k lam values to evaluate now (none while the search waits or is done)."""
        if self.outcome is not None:
            return []
        need = [x for x in (self.lo, self.hi) if x not in self.kinds and x not in pending]
        if need or any(x not in self.kinds for x in (self.lo, self.hi)):
            return need[:max(k, 1)] if need else []
        if any(self.lo < x < self.hi for x in pending):
            return []                    # a k-section of this bracket is still running
        k = max(1, k)
        r = math.log(self.hi / self.lo)
        return [self.lo * math.exp(r * i / (k + 1)) for i in range(1, k + 1)]

    # -- what came back --------------------------------------------------------------------
    def update(self, lam, kind):
        self.kinds[lam] = kind
        if kind == "failed":
            self.outcome, self.reason = "failed", f"the run at lam = {lam:.6g} failed"
            return
        if self.lo not in self.kinds or self.hi not in self.kinds:
            return
        if self.kinds[self.lo] != ENTRY:         # the switch lies below lo: grow downward
            if self.lo <= self.lam_min:
                self.outcome = "no-switch"
                self.reason = f"no entry plug down to lam = {self.lo:.4g} ({self.kinds[self.lo]})"
                return
            self.hi, self.lo = self.lo, max(self.lam_min, self.lo / self.grow)
            return
        if self.kinds[self.hi] == ENTRY:         # the switch lies above hi: grow upward
            if self.hi >= self.lam_max:
                self.outcome = "no-switch"
                self.reason = f"entry plugs up to lam = {self.hi:.4g}"
                return
            self.lo, self.hi = self.hi, min(self.lam_max, self.hi * self.grow)
            return
        inside = sorted(x for x in self.kinds if self.lo <= x <= self.hi)
        entry = [x for x in inside if self.kinds[x] == ENTRY]
        self.lo = max(entry)
        self.hi = min(x for x in inside if x > self.lo and self.kinds[x] != ENTRY)
        if self.hi / self.lo - 1.0 <= self.tol:
            self.outcome = "found"

    # -- the answer ------------------------------------------------------------------------
    @property
    def lambda_c(self):
        """The geometric middle of the final bracket (None unless found)."""
        return math.sqrt(self.lo * self.hi) if self.outcome == "found" else None

    def above(self):
        """Plug kinds seen above the switch (tip, none)."""
        return sorted({k for x, k in self.kinds.items() if x >= self.hi and k != ENTRY})

    def monotone(self):
        """True when every entry plug lies below every not-entry run (one switch)."""
        xs = sorted(self.kinds)
        seen_not = False
        for x in xs:
            if self.kinds[x] != ENTRY and self.kinds[x] != "failed":
                seen_not = True
            elif self.kinds[x] == ENTRY and seen_not:
                return False
        return True

    def report(self):
        return dict(Phi=self.Phi, outcome=self.outcome, reason=self.reason,
                    lambda_c=self.lambda_c,
                    lo=self.lo if self.outcome == "found" else None,
                    hi=self.hi if self.outcome == "found" else None,
                    n_runs=len(self.kinds), above=self.above(), monotone=self.monotone(),
                    runs={f"{x:.12g}": k for x, k in sorted(self.kinds.items())})


def search(brackets, evaluate_many, slots, max_rounds=200):
    """Advance all brackets concurrently.

    evaluate_many(list of (bracket index, lam)) -> iterator yielding ((index, lam), kind) as
    each finishes; slots: how many evaluations may run at once (the workers). Each round
    hands the free slots out among the brackets still searching, then waits for one result."""
    pending = {}
    gen_state = {"it": None}
    t0 = time.perf_counter()
    rounds = 0
    while any(b.outcome is None for b in brackets) and rounds < 100_000:
        active = [i for i, b in enumerate(brackets) if b.outcome is None]
        free = slots - len(pending)
        asks = []
        if free > 0:
            share = max(1, free // max(1, len(active)))
            for i in active:
                mine = [lam for (j, lam) in pending if j == i]
                for lam in brackets[i].wants(share, mine)[:free - len(asks)]:
                    asks.append((i, lam))
        for a in asks:
            pending[a] = True
        if not pending:
            break
        (i, lam), kind = evaluate_many(asks)
        pending.pop((i, lam), None)
        if brackets[i].outcome is None:
            brackets[i].update(lam, kind)
        rounds += 1
    for b in brackets:
        if b.outcome is None:
            b.outcome, b.reason = "failed", "the search did not finish"
    return time.perf_counter() - t0
