"""lam_c(Phi, C): where the plug kind switches from entry (small lam) to not-entry (large lam).

`Bracket` is the search for one Phi as a pure state machine (no dask): it says which lam it
wants evaluated next and takes plug kinds back, so the same logic runs against a synthetic
plug-kind function in the tests and against the cluster in `search`. It grows the starting
bracket geometrically when it does not enclose the switch, then k-sections it (k interior
points at once, log-spaced, k = `points`, the plan's bisect_points) until hi/lo - 1 <= tol.
It works in rounds: it asks for a round of lam values, waits for all of them, and takes them
in increasing lam, so the lam values it runs and its answer are a function of the plan alone,
not of the number of workers or of the order in which runs finish (where the plug kinds are not
one block of each, as on the paper scheme, a timing-dependent search gave a different lam_c on
every run). Above the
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
    def __init__(self, Phi, lo, hi, tol, lam_min, lam_max, grow=4.0, C=0.0, below=(ENTRY,),
                 points=2):
        self.Phi, self.C = Phi, float(C)
        self.points = int(points)        # lam values per round (growth steps or interior points)
        self.waiting = set()             # the current round's lam values not yet back
        self.round = {}                  # and those back: lam -> kind
        self.below = frozenset(below)    # the kinds on the small-lam side of the switch
        self.lo, self.hi, self.tol = float(lo), float(hi), float(tol)
        self.lam_min, self.lam_max, self.grow = float(lam_min), float(lam_max), float(grow)
        self.kinds = {}                  # what the search decided on: lam -> plug kind
        self.results = {}                # every run of this bracket that came back, also late ones
        self.outcome = None              # None while searching; then "found" | "no_switch" | "failed"
        self.reason = ""

    # -- what to run next ------------------------------------------------------------------
    def wants(self, k=None):
        """The next round of lam values (k of them, default `points`): the two ends of the
        bracket first; then, while the bracket does not yet enclose the switch, the next k
        growth steps; then k interior points (k-section). Nothing while a round is out, or
        when the search is done."""
        if self.outcome is not None or self.waiting:
            return []
        k = max(1, self.points if k is None else int(k))
        need = [x for x in (self.lo, self.hi) if x not in self.kinds]
        if need:
            out = need
        elif self.kinds[self.lo] not in self.below:     # grow downward from lo
            out = [max(self.lam_min, self.lo / self.grow ** i) for i in range(1, k + 1)]
        elif self.kinds[self.hi] in self.below:         # grow upward from hi
            out = [min(self.lam_max, self.hi * self.grow ** i) for i in range(1, k + 1)]
        else:
            r = math.log(self.hi / self.lo)
            out = [self.lo * math.exp(r * i / (k + 1)) for i in range(1, k + 1)]
        out = [x for i, x in enumerate(out) if x not in out[:i] and x not in self.kinds]
        self.waiting = set(out)
        return out

    # -- what came back --------------------------------------------------------------------
    def took(self, lam, kind):
        """A run of this bracket came back (finished or failed): count it; once its whole round
        is back, search on with the round in increasing lam (unless the outcome is decided)."""
        self.results[lam] = kind
        if lam not in self.waiting:
            return
        self.waiting.discard(lam)
        self.round[lam] = kind
        if self.waiting:
            return
        got, self.round = self.round, {}
        for x in sorted(got):
            if self.outcome is None:
                self.update(x, got[x])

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
                seen = ", ".join(sorted(set(self.kinds.values())))
                self.reason = (f"{self._below_name()} up to lam = {high:.4g} "
                               f"({self.kinds[high]} there; kinds seen: {seen})")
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
    once (the workers). Every bracket whose round is back asks for its next round; the free
    slots are handed out among the brackets' unsubmitted asks in turn. The slots decide only
    how long a search takes: which lam values a bracket runs, and its answer, do not depend
    on them or on the order in which runs finish (Bracket)."""
    queued = [[] for _ in brackets]      # asks of each bracket's round not yet submitted
    pending = set()
    t0 = time.perf_counter()
    while any(b.outcome is None for b in brackets):
        for i, b in enumerate(brackets):
            if b.outcome is not None:
                queued[i] = []
            elif not queued[i]:
                queued[i] = b.wants()
        asks = []
        free = slots - len(pending)
        while len(asks) < free and any(queued):
            for q in ((i, queued[i]) for i in range(len(brackets))):
                i, mine = q
                if mine and len(asks) < free:
                    asks.append((i, mine.pop(0)))
        pending.update(asks)
        if not pending:
            break
        (i, lam), kind = evaluate_many(asks)
        pending.discard((i, lam))
        brackets[i].took(lam, kind)
    for b in brackets:
        if b.outcome is None:
            b.outcome, b.reason = "failed", "the search did not finish"
    return time.perf_counter() - t0
