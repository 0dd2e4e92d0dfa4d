"""Drawn list schedules for the zone model: the plans the agents propose in trade round 0.

A list schedule (as `market.list_schedule`, rule "finish") books, one brick at a time, the
enabled brick whose best option (by marginal F) finishes first.  It is greedy: a brick
that nothing waits for goes as early as a brick half the wall stands on, so the bricks
left at the end form long enables chains and the agents run out of parallel work.  Here
the key of a brick is its finish lowered by a weight times its **tail** (the longest chain
of bricks it enables, in their least durations), and the key and every option's bid get
a little noise.  The weight and the noise levels are drawn per schedule: each draw is one
plan.  An agent builds as many as its share of the work budget allows (every option timed
counts as one brick timing) and proposes the best by F.  All of it is a pure function of
the shared view and the seeded generator, so a run is the same every time.
"""

from __future__ import annotations

import random
from dataclasses import dataclass

from planner.timing import Evaluator


@dataclass(frozen=True)
class Draw:
    """One list schedule's rule: key = finish − tail_weight·tail + U(0, key_noise) s;
    option bid = marginal F + U(0, bid_noise)."""

    tail_weight: float
    key_noise: float
    bid_noise: float


@dataclass(frozen=True)
class Built:
    choice: list[int]
    order: list[int]
    F: float
    steps: int            # options weighed (timed or reused), the work measure


class ListScheduler:
    """The view's enables structure and tails, computed once; `build` makes one schedule."""

    def __init__(self, ev: Evaluator):
        self.ev = ev
        n = len(ev.option_agents)
        self.n = n
        self.waiting, succ = ev.enables()
        self.succ = succ
        least = [min(sum(d) for d in per) if per else 0.0 for per in ev.option_durations]
        self.tail = [0.0] * n
        for k in range(n - 1, -1, -1):     # enables point forwards in the brick order
            self.tail[k] = max((self.tail[j] + least[j] for j in succ[k]), default=0.0)
        # per brick and option: the carriers and zones as one bit mask (agents, then
        # zones); an option's timing only moves when a booking touches one of them
        na = ev.n_agents
        holds = getattr(ev, "option_holds", None)
        self.mask = []
        for k in range(n):
            per = []
            for o, agents in enumerate(ev.option_agents[k]):
                m = 0
                for a in agents:
                    m |= 1 << a
                if holds is not None:
                    for z in holds[k][o][0] + holds[k][o][3]:
                        m |= 1 << (na + z)
                per.append(m)
            self.mask.append(per)
        self.base = [[ev.wq * qo - ev.wc * co for qo, co in zip(ev.option_quality[k],
                                                               ev.option_cost[k])]
                     for k in range(n)]
        self.mean_duration = sum(least) / n if n else 0.0
        self.mean_quality = sum(max(q) if q else 0.0 for q in ev.option_quality) / n if n else 0.0

    def draw(self, rng: random.Random, tail_weight: float, key_noise: float,
             bid_noise: float) -> Draw:
        """A rule with each level drawn from [0, max]; the noises are shares of the mean
        least brick duration and of the mean best brick quality (in F)."""
        return Draw(rng.uniform(0.0, tail_weight),
                    rng.uniform(0.0, key_noise) * self.mean_duration,
                    rng.uniform(0.0, bid_noise) * self.ev.wq * self.mean_quality)

    def build(self, draw: Draw, rng: random.Random) -> Built:
        """One list schedule under `draw` (serial schedule generation, as the Evaluator
        times it in the returned order).  An enabled brick's option is timed again only
        after a booking that touched its carriers or zones (its enabling bricks are all
        booked already), so the rest is reused: the same times, fewer timings."""
        ev = self.ev
        n = self.n
        waiting = list(self.waiting)
        ready = [k for k in range(n) if waiting[k] == 0]
        free = ev.start_free()
        ends: list = [None] * n
        cal = ev.new_calendars()
        choice = [0] * n
        order: list[int] = []
        mk = q = c = 0.0
        visits = 0
        advance = ev._advance_zoned
        wq, wc, wd = ev.wq, ev.wc, ev.wd
        quality, cost = ev.option_quality, ev.option_cost
        tail = self.tail
        tw, kn, bn = draw.tail_weight, draw.key_noise, draw.bid_noise
        rand = rng.random
        masks = self.mask
        base = self.base
        timed: dict[int, list] = {}         # enabled brick -> each option's end times
        touched = 0
        while ready:
            bkey = bk = bo = None
            for k in ready:
                got = timed.get(k)
                if got is None:
                    got = timed[k] = [None] * len(masks[k])
                visits += len(got)
                mo = mbid = me3 = None      # best option: highest bid, then earliest end
                for o, m in enumerate(masks[k]):
                    e = got[o]
                    if e is None or m & touched:
                        e = got[o] = advance(k, o, free, ends, cal, False)
                    e3 = e[3]
                    bid = base[k][o] - wd * (e3 - mk if e3 > mk else 0.0)
                    if bn:
                        bid += bn * rand()
                    if mo is None or bid > mbid or (bid == mbid and e3 < me3):
                        mo, mbid, me3 = o, bid, e3
                key = me3 - tw * tail[k]
                if kn:
                    key += kn * rand()
                if bk is None or key < bkey:        # ready is sorted: ties to the first
                    bkey, bk, bo = key, k, mo
            k, o = bk, bo
            ends[k] = advance(k, o, free, ends, cal, True)
            touched = masks[k][o]
            del timed[k]
            mk = max(mk, ends[k][3])
            q += quality[k][o]
            c += cost[k][o]
            choice[k] = o
            order.append(k)
            ready.remove(k)
            for j in self.succ[k]:
                waiting[j] -= 1
                if waiting[j] == 0:
                    ready.append(j)
            ready.sort()
        return Built(choice, order, ev.constant + wq * q - wd * mk - wc * c, visits)


def best_drawn(ev: Evaluator, rng: random.Random, work: int, samples: int,
               tail_weight: float, key_noise: float, bid_noise: float) -> Built | None:
    """The best (by F; ties: the first) of drawn list schedules, built until `samples`
    schedules or `work` options timed; None when there is no brick."""
    ls = ListScheduler(ev)
    if not ls.n:
        return None
    best: Built | None = None
    steps = count = 0
    while count < samples and steps < work:
        built = ls.build(ls.draw(rng, tail_weight, key_noise, bid_noise), rng)
        steps += built.steps
        count += 1
        if best is None or built.F > best.F:
            best = built
    return Built(best.choice, best.order, best.F, steps) if best else None
