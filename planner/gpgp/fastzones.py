"""The zone model's brick timing for GPGP's hot loops: the same arithmetic as
`planner.timing.Evaluator`, done with fewer lookups.

`ZoneEvaluator` is an `Evaluator` whose zone-model `advance` reads one precomputed record
per (brick, option) — carriers, durations, enables per action, pick and place holds — and
does the calendar look-ups and bookings inline on the zone lists.  Every comparison and
every floating-point operation is the Evaluator's, in the Evaluator's order, so a timeline
is bit-for-bit the Evaluator's (the solver still checks the final schedule with the plain
Evaluator).  The chain model is left to the Evaluator.
"""

from __future__ import annotations

from bisect import bisect_left, bisect_right

from planner.problem import Problem
from planner.timing import EPS, Calendars, Evaluator


def _earliest(starts: list[list[float]], ends_: list[list[float]], zones: tuple[int, ...],
              t: float, before: float, span: float) -> float:
    """`Calendars.earliest`, on the calendar's lists.  Its passes over the zones go on
    until one pass moves nothing; here the zones are visited in the same cyclic order and
    the visits stop on coming back to the zone that moved t last (every zone visited since
    found t free, and that zone left t free), so the visits left out would have moved
    nothing: the same t."""
    if len(zones) == 1:
        ends = ends_[zones[0]]
        if not ends or ends[-1] <= t - before + EPS:
            return t
        st = starts[zones[0]]
        i = bisect_right(ends, t - before + EPS)
        n = len(ends)
        while i < n and st[i] < t + span - EPS:
            t = ends[i] + before
            i += 1
        return t
    nz = len(zones)
    j = 0
    last = -1                     # the position in `zones` of the zone that moved t last
    while True:
        z = zones[j]
        ends = ends_[z]
        st = starts[z]
        i = bisect_right(ends, t - before + EPS)
        n = len(ends)
        while i < n and st[i] < t + span - EPS:
            t = ends[i] + before
            i += 1
            last = j
        j += 1
        if j == nz:
            j = 0
            if last < 0:          # a whole pass without a move
                return t
        if j == last:
            return t


def book(starts_: list[list[float]], ends_: list[list[float]], zones: tuple[int, ...],
          lo: float, hi: float) -> None:
    """`Calendars.book`, on the calendar's lists, with the two common cases first: after
    everything booked, or overlapping or touching the last booking only (back-to-back
    holds touch) — the cases in which `Calendars.book`'s search ends at the last index."""
    for z in zones:
        starts, ends = starts_[z], ends_[z]
        n = len(ends)
        if not n or ends[-1] < lo:
            starts.append(lo)
            ends.append(hi)
            continue
        if n == 1 or ends[-2] < lo:          # bisect_left(ends, lo) == n - 1
            if starts[-1] > hi:
                starts.insert(n - 1, lo)
                ends.insert(n - 1, hi)
            else:
                starts[-1] = min(lo, starts[-1])
                ends[-1] = max(hi, ends[-1])
            continue
        i = bisect_left(ends, lo)
        if i == n or starts[i] > hi:
            starts.insert(i, lo)
            ends.insert(i, hi)
            continue
        j = i
        while j < n and starts[j] <= hi:
            j += 1
        starts[i:j] = [min(lo, starts[i])]
        ends[i:j] = [max(hi, ends[j - 1])]


class ZoneEvaluator(Evaluator):
    """An Evaluator with a faster zone-model `advance` (identical results)."""

    def __init__(self, problem: Problem):
        super().__init__(problem)
        if not self.zoned:
            return
        # per brick, per option: (carriers, d0, d1, d2, d3, enables of GP, PU, GW, PD,
        #                         pick zones, before, span, place zones, before, span)
        self.records = [
            [(self.option_agents[k][o], *self.option_durations[k][o], *self.preds[k],
              *self.option_holds[k][o]) for o in range(len(self.option_agents[k]))]
            for k in range(len(self.option_agents))]

    def _advance_zoned(self, k, o, free, ends, cal: Calendars, commit: bool):
        (agents, d0, d1, d2, d3, p0, p1, p2, p3,
         pz, pb, ps, qz, qb, qs) = self.records[k][o]
        if len(agents) == 1:
            t = free[agents[0]]
        else:
            t = max([free[a] for a in agents])
        for i, ai, delay in p0:
            e = ends[i][ai] + delay
            if e > t:
                t = e
        t += d0
        for i, ai, delay in p1:
            e = ends[i][ai] + delay
            if e > t:
                t = e
        cs, ce = cal.starts, cal.ends
        if len(pz) == 1:              # the common case: one pick zone (inline earliest)
            ends_z = ce[pz[0]]
            if ends_z and ends_z[-1] > t - pb + EPS:
                starts_z = cs[pz[0]]
                i = bisect_right(ends_z, t - pb + EPS)
                n = len(ends_z)
                while i < n and starts_z[i] < t + ps - EPS:
                    t = ends_z[i] + pb
                    i += 1
        elif pz:
            t = _earliest(cs, ce, pz, t, pb, ps)
        pu = t
        t += d1
        pu_end = t
        for i, ai, delay in p2:
            e = ends[i][ai] + delay
            if e > t:
                t = e
        t += d2
        gw_end = t
        for i, ai, delay in p3:
            e = ends[i][ai] + delay
            if e > t:
                t = e
        if qz:
            lim = t - qb + EPS        # nothing booked after t in any zone: t as it is
            for z in qz:
                ends_z = ce[z]
                if ends_z and ends_z[-1] > lim:
                    t = _earliest(cs, ce, qz, t, qb, qs)
                    break
        pd = t
        t += d3
        if commit:
            if len(pz) == 1:          # inline book: most bookings go after everything booked
                lo = pu - pb
                ends_z = ce[pz[0]]
                if not ends_z or ends_z[-1] < lo:
                    cs[pz[0]].append(lo)
                    ends_z.append(pu + ps)
                else:
                    book(cs, ce, pz, lo, pu + ps)
            elif pz:
                book(cs, ce, pz, pu - pb, pu + ps)
            if qz:
                book(cs, ce, qz, pd - qb, pd + qs)
            for a in agents:
                free[a] = t
        return (pu, pu_end, gw_end, t)
