"""The zone model's local schedule, re-timed incrementally over the commitment rounds.

`scheduler.schedule_zoned` is a pure function of what the agent has been told (the others'
committed PU/PD ends, the partners' ready times); every commitment round calls it again,
and between two rounds only some of those values change.  Everything before the first
brick (in the priority order) whose inputs changed comes out the same, so
`ZonedLocalScheduler` keeps the state of the serial schedule generation (agents free,
calendars, my free time) every `EVERY` positions and re-times from the kept state at or
before that brick.  The result is exactly `schedule_zoned`'s (the same steps on the same
state; tests/test_gpgp_speed.py compares the two round by round).
"""

from __future__ import annotations

from typing import Mapping, Sequence

from planner.gpgp.fastzones import book
from planner.gpgp.scheduler import Key, LocalSchedule
from planner.timing import Evaluator


class ZonedLocalScheduler:
    """`schedule_zoned(ev, choice, order, me, known, partner_ready)` for a fixed allocation
    and order, called once per commitment round with that round's `known` and
    `partner_ready`."""

    EVERY = 8

    def __init__(self, ev: Evaluator, choice: Sequence[int], order: Sequence[int] | None,
                 me: str):
        problem = ev.problem
        self.ev = ev
        self.me = me
        self.choice = list(choice)
        self.order = list(range(len(problem.bricks)) if order is None else order)
        self.position = [0] * len(self.order)
        for p, k in enumerate(self.order):
            self.position[k] = p
        self.index = {b.id: k for k, b in enumerate(problem.bricks)}
        self.mine_i = {a.id: n for n, a in enumerate(problem.agents)}[me]
        # per position what the loop needs: brick, id, option, carriers, durations, holds;
        # another agent's brick is booked only in the zones a brick of mine later in the
        # order holds (no one reads the others: my bricks' times are the same)
        self.steps = []
        later: set[int] = set()            # zones my bricks after this position hold
        self.last_mine = -1                # the position of my last brick
        for p in range(len(self.order) - 1, -1, -1):
            k = self.order[p]
            bid, o = problem.bricks[k].id, self.choice[k]
            agents = ev.option_agents[k][o]
            holds = ev.option_holds[k][o]
            mine = self.mine_i in agents
            if mine:
                later.update(holds[0], holds[3])
                self.last_mine = max(self.last_mine, p)
            else:
                pz, pb, ps, qz, qb, qs = holds
                holds = (tuple(z for z in pz if z in later), pb, ps,
                         tuple(z for z in qz if z in later), qb, qs)
            self.steps.append((k, bid, o, agents, ev.option_durations[k][o], mine, holds,
                               tuple((bid, a) for a in range(4))))
        self.steps.reverse()
        self.known: dict[Key, float] = {}
        self.partner_ready: dict[str, float] = {}
        self.snapshots: list = []
        self.ends: list = [None] * len(self.order)
        self.last: LocalSchedule | None = None

    def _first_changed(self, known: Mapping[Key, float],
                       partner_ready: Mapping[str, float]) -> int:
        """The first position whose brick's inputs differ from the last call's."""
        if self.last is None:
            return 0
        first = len(self.order)
        old_known, old_ready = self.known, self.partner_ready
        pos, index = self.position, self.index
        if len(known) != len(old_known) or len(partner_ready) != len(old_ready):
            changed = [b for b, _a in set(known) ^ set(old_known)]
            changed += list(set(partner_ready) ^ set(old_ready))
            first = min([pos[index[b]] for b in changed], default=first)
        for key, v in known.items():
            if old_known.get(key) != v:
                p = pos[index[key[0]]]
                if p < first:
                    first = p
        for b, v in partner_ready.items():
            if old_ready.get(b) != v:
                p = pos[index[b]]
                if p < first:
                    first = p
        return first

    def schedule(self, known: Mapping[Key, float], partner_ready: Mapping[str, float],
                 ) -> LocalSchedule:
        ev = self.ev
        first = self._first_changed(known, partner_ready)
        if self.last is not None and first > self.last_mine:
            self.known, self.partner_ready = dict(known), dict(partner_ready)
            return self.last
        snap = first // self.EVERY
        if snap == 0:
            cal = ev.new_calendars()
            free = ev.start_free()
            my_free = free[self.mine_i]          # my ready time (0 for a fresh mission)
            starts_out: dict[str, tuple[float, float, float, float]] = {}
            ends_out: dict[str, tuple[float, float, float, float]] = {}
            ready: dict[str, float] = {}
        else:
            free_t, cal0, my_free = self.snapshots[snap]
            free, cal = list(free_t), cal0.copy()
            # the same keys come back in the same order, so a full run's dicts are these
            # with the values from `snap` on replaced
            starts_out = dict(self.last.starts)
            ends_out = dict(self.last.ends)
            ready = dict(self.last.ready)
        del self.snapshots[snap:]
        ends = self.ends
        mine_i = self.mine_i
        advance = ev.advance
        get = known.get
        every = self.EVERY
        steps = self.steps
        for p in range(snap * every, self.last_mine + 1):   # none of mine after it
            if p % every == 0:
                self.snapshots.append((tuple(free), cal.copy(), my_free))
            k, bid, o, agents, d, mine, holds, keys = steps[p]
            if mine:
                for a in agents:
                    free[a] = my_free if a == mine_i else partner_ready.get(bid, 0.0)
                if len(agents) > 1:
                    ready[bid] = my_free
                e = advance(k, o, free, ends, cal)
                ends[k] = e
                my_free = e[3]
                ends_out[bid] = e
                starts_out[bid] = (e[0] - d[0], e[1] - d[1], e[2] - d[2], e[3] - d[3])
                continue
            pu_end, pd_end = get(keys[1]), get(keys[3])
            ends[k] = (get(keys[0], 0.0), 0.0 if pu_end is None else pu_end, get(keys[2], 0.0),
                       0.0 if pd_end is None else pd_end)
            pz, pb, ps, qz, qb, qs = holds
            if pz and pu_end is not None:
                s = pu_end - d[1]
                book(cal.starts, cal.ends, pz, s - pb, s + ps)
            if qz and pd_end is not None:
                s = pd_end - d[3]
                book(cal.starts, cal.ends, qz, s - qb, s + qs)
        self.known, self.partner_ready = dict(known), dict(partner_ready)
        self.last = LocalSchedule(starts_out, ends_out, ready)
        return self.last
