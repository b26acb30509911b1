"""lam_c(Phi, C): where the plug kind switches from entry (small lam) to not-entry (large lam).

`Bracket` is the search for one Phi as a pure state machine (no dask): it says which lam it
wants evaluated next and takes plug kinds back, so the same logic runs against a synthetic
plug-kind function in the tests and against the cluster in `search`. It grows the starting
bracket geometrically when it does not enclose the switch, then k-sections it (k interior
points at once, log-spaced, k = the workers free for it) until hi/lo - 1 <= tol. Above the
switch the paper sees tip plugs; a run that does not plug within its ray ("none") also counts
as not-entry, and the kinds seen above lam_c are reported so that a reader can tell the two.

With leak-off (C > 0, one bracket per (Phi, C)) a ray can end in two more ways, and both count
as not-entry: a mid plug (x_plug/l between the plan's plug_entry_max and plug_tip_min) is not
at the mouth, so the mouth stays open and the paper's switch is still entry -> not-entry; a
leak-off arrest ("leakoff_arrest": the front stops with no jammed cell) is no plug at all, so
it is no entry plug either. lam_c is therefore always "where entry plugs stop", and `above`
(the kinds seen at and above the bracket's upper end) says what replaces them: tip, mid,
leakoff_arrest or none. A search whose kinds are not one entry block followed by a not-entry
block reports monotone = False.

Other switches: `below` (plan key bisect_below) is the set of kinds on the small-lam side, by
default {entry}. {entry, mid} finds where plugs on the mouth side stop (mid -> tip, say);
{entry, mid, tip} where plugging stops (plug -> no plug or leak-off arrest). The search is the
same; the report names `below`.
"""
import math
import time

ENTRY = "entry"
KINDS = ("entry", "mid", "tip", "none", "leakoff_arrest")   # what a ray can end in (rays.ray_kind)


class Bracket:
    def __init__(self, Phi, lo, hi, tol, lam_min, lam_max, grow=4.0, C=0.0, below=(ENTRY,)):
        self.Phi, self.C = Phi, float(C)
        self.below = frozenset(below)    # the kinds on the small-lam side of the switch
        self.lo, self.hi, self.tol = float(lo), float(hi), float(tol)
        self.lam_min, self.lam_max, self.grow = float(lam_min), float(lam_max), float(grow)
        self.kinds = {}                  # what the search decided on: lam -> plug kind
        self.results = {}                # every run of this bracket that came back, also late ones
        self.outcome = None              # None while searching; then "found" | "no_switch" | "failed"
        self.reason = ""

    # -- what to run next ------------------------------------------------------------------
    def wants(self, k, pending=()):
        """Up to k lam values to evaluate now: the two ends of the bracket first; then, while
        the bracket does not yet enclose the switch, the next k growth steps (idle workers
        speculate further out); then k interior points (k-section). Nothing while the search
        waits for its pending runs, or is done."""
        if self.outcome is not None:
            return []
        k = max(1, k)
        need = [x for x in (self.lo, self.hi) if x not in self.kinds and x not in pending]
        if need:
            return need[:k]
        if self.lo not in self.kinds or self.hi not in self.kinds:
            return []                    # an end of the bracket is still running
        if self.kinds[self.lo] not in self.below:     # grow downward from lo
            steps = [max(self.lam_min, self.lo / self.grow ** i) for i in range(1, k + 1)]
        elif self.kinds[self.hi] in self.below:       # grow upward from hi
            steps = [min(self.lam_max, self.hi * self.grow ** i) for i in range(1, k + 1)]
        else:
            if any(self.lo < x < self.hi for x in pending):
                return []                # a k-section of this bracket is still running
            r = math.log(self.hi / self.lo)
            return [self.lo * math.exp(r * i / (k + 1)) for i in range(1, k + 1)]
        out = []
        for x in steps:
            if x not in out and x not in self.kinds and x not in pending:
                out.append(x)
        return out

    # -- what came back --------------------------------------------------------------------
    def took(self, lam, kind):
        """A run of this bracket came back (finished or failed): count it, and search on with it
        unless the outcome is already decided (a speculative run that ends after the answer)."""
        self.results[lam] = kind
        if self.outcome is None:
            self.update(lam, kind)

    def update(self, lam, kind):
        """Take a plug kind and re-derive the bracket from everything known so far."""
        self.kinds[lam] = kind
        if kind == "failed":
            self.outcome, self.reason = "failed", f"the run at lam = {lam:.6g} failed"
            return
        if self.lo not in self.kinds or self.hi not in self.kinds:
            return
        entry = sorted(x for x, v in self.kinds.items() if v in self.below)
        other = sorted(x for x, v in self.kinds.items() if v not in self.below)
        if not entry:                            # the switch lies below everything run
            low = other[0]
            if low <= self.lam_min * (1 + 1e-12):
                self.outcome = "no_switch"
                seen = ", ".join(sorted(set(self.kinds.values())))
                self.reason = (f"no {self._below_name()} down to lam = {low:.4g} "
                               f"({self.kinds[low]} there; kinds seen: {seen})")
                return
            self.hi, self.lo = low, max(self.lam_min, low / self.grow)
            if self.lo in self.kinds:            # already known (not entry): keep growing
                self.update(self.lo, self.kinds[self.lo])
            return
        hi_candidates = [x for x in other if x > entry[0]]
        if not hi_candidates:                    # the switch lies above everything run
            high = entry[-1]
            if high >= self.lam_max * (1 - 1e-12):
                self.outcome = "no_switch"
                self.reason = f"{self._below_name()} up to lam = {high:.4g}"
                return
            self.lo, self.hi = high, min(self.lam_max, high * self.grow)
            if self.hi in self.kinds:
                self.update(self.hi, self.kinds[self.hi])
            return
        self.hi = min(x for x in other if x > entry[0])
        self.lo = max(x for x in entry if x < self.hi)
        if self.hi / self.lo - 1.0 <= self.tol:
            self.outcome = "found"

    def _below_name(self):
        return "entry plug" if self.below == {ENTRY} else "/".join(sorted(self.below))

    # -- the answer ------------------------------------------------------------------------
    @property
    def lambda_c(self):
        """The geometric middle of the final bracket (None unless found)."""
        return math.sqrt(self.lo * self.hi) if self.outcome == "found" else None

    def above(self):
        """Kinds seen above the switch (tip, mid, leakoff_arrest, none)."""
        return sorted({k for x, k in self.kinds.items() if x >= self.hi and k not in self.below})

    def monotone(self):
        """True when every entry plug lies below every not-entry run (one switch)."""
        xs = sorted(self.kinds)
        seen_not = False
        for x in xs:
            if self.kinds[x] not in self.below and self.kinds[x] != "failed":
                seen_not = True
            elif self.kinds[x] in self.below and seen_not:
                return False
        return True

    def report(self):
        """The answer as plain values. n_runs counts every run the search made for this
        (Phi, C) whose result came back, finished or failed (n_failed of them failed), also one
        that came back after the answer was known, and whether computed now or found in the run
        store; a run still pending when the whole search ends is not counted. runs: each of
        them, lam -> ray kind ("failed" for a failed one)."""
        return dict(Phi=self.Phi, C=self.C, below=sorted(self.below), outcome=self.outcome,
                    reason=self.reason,
                    lambda_c=self.lambda_c,
                    lo=self.lo if self.outcome == "found" else None,
                    hi=self.hi if self.outcome == "found" else None,
                    n_runs=len(self.results),
                    n_failed=sum(k == "failed" for k in self.results.values()),
                    above=self.above(), monotone=self.monotone(),
                    runs={f"{x:.12g}": k for x, k in sorted(self.results.items())})


def search(brackets, evaluate_many, slots):
    """Advance all brackets concurrently.

    evaluate_many(list of (bracket index, lam)) takes the new asks and returns one finished
    ((index, lam), kind), waiting for it if need be; slots: how many evaluations may run at
    once (the workers). Each round hands the free slots out among the brackets still
    searching, then waits for one result."""
    pending = {}
    t0 = time.perf_counter()
    while any(b.outcome is None for b in brackets):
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
        brackets[i].took(lam, kind)
    for b in brackets:
        if b.outcome is None:
            b.outcome, b.reason = "failed", "the search did not finish"
    return time.perf_counter() - t0
