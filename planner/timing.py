"""Earliest-start timing of an allocation: given one option per brick, when does each action run.

Each agent takes its bricks in the problem's brick order (for the wall domain this order
is forced: PU(prev) enables GP(next) chains every pickup, and the carry slot keeps an
agent's bricks apart), every action starts as soon as its predecessors have finished, so
the makespan is the least any schedule of that allocation can reach.

Under the zone model (a problem with `zones`) the chain is gone and the order is free:
bricks are scheduled one at a time in a priority order (default: the problem's brick
order; it must list every brick after the sources of its enables), each at its earliest
start given its carriers' carry slots, its enables and the zone calendars — serial
schedule generation.  A brick's pick hold [PU start − before, PU end + after] must fit
into a free gap of every pick zone's calendar (an earlier gap is fine), likewise its
place hold around PD; GP is shifted to end when PU starts (the vehicle waits at cruise
altitude, outside every zone, not at the pile) and the brick waits, carried, at cruise
altitude when the wall zone is still busy.  Only bricks earlier in the order are seen.
"""

from __future__ import annotations

from bisect import bisect_left, bisect_right
from dataclasses import dataclass
from typing import Sequence

from planner.domain import ACTIONS
from planner.problem import ModelError, Problem

ACTION_INDEX = {a: i for i, a in enumerate(ACTIONS)}
EPS = 1e-9


class Calendars:
    """Per zone the time booked so far as disjoint sorted intervals (starts and ends): a
    booking that overlaps or touches booked time is merged with it (a brick's own pick
    and place holds may overlap when both lie in one zone)."""

    __slots__ = ("starts", "ends")

    def __init__(self, n: int):
        self.starts: list[list[float]] = [[] for _ in range(n)]
        self.ends: list[list[float]] = [[] for _ in range(n)]

    def copy(self) -> "Calendars":
        c = Calendars.__new__(Calendars)
        c.starts = [list(x) for x in self.starts]
        c.ends = [list(x) for x in self.ends]
        return c

    def earliest(self, zones: Sequence[int], t: float, before: float, span: float) -> float:
        """The least s ≥ t with [s − before, s + span] free in every zone."""
        if len(zones) == 1:           # the common case: one zone, often nothing after t
            ends = self.ends[zones[0]]
            if not ends or ends[-1] <= t - before + EPS:
                return t
        moved = True
        while moved:
            moved = False
            for z in zones:
                ends = self.ends[z]
                starts = self.starts[z]
                i = bisect_right(ends, t - before + EPS)
                while i < len(ends) and starts[i] < t + span - EPS:
                    t = ends[i] + before
                    i += 1
                    moved = True
            if len(zones) == 1:
                break
        return t

    def book(self, zones: Sequence[int], lo: float, hi: float) -> None:
        for z in zones:
            starts, ends = self.starts[z], self.ends[z]
            if not ends or ends[-1] < lo:       # the common case: after everything booked
                starts.append(lo)
                ends.append(hi)
                continue
            i = bisect_left(ends, lo)
            if i == len(ends) or starts[i] > hi:
                starts.insert(i, lo)
                ends.insert(i, hi)
                continue
            j = i
            while j < len(ends) and starts[j] <= hi:
                j += 1
            new = (min(lo, starts[i]), max(hi, ends[j - 1]))
            starts[i:j] = [new[0]]
            ends[i:j] = [new[1]]


@dataclass(frozen=True)
class Timeline:
    """Start and end of the four actions of every brick, in problem brick order."""

    choice: tuple[int, ...]
    starts: tuple[tuple[float, float, float, float], ...]
    ends: tuple[tuple[float, float, float, float], ...]

    @property
    def makespan(self) -> float:
        return max((e[3] for e in self.ends), default=0.0)


class Evaluator:
    """Precomputed tables for fast repeated timing of allocations of one problem."""

    def __init__(self, problem: Problem):
        if any(c != 1 for c in problem.carry_capacity.values()):
            raise ModelError("only a carry capacity of 1 brick per agent is supported")
        self.problem = problem
        index = {b.id: i for i, b in enumerate(problem.bricks)}
        self.preds: list[list[list[tuple[int, int, float]]]] = [
            [[] for _ in ACTIONS] for _ in problem.bricks]
        for p in problem.precedences:
            i, j = index[p.frm[0]], index[p.to[0]]
            if i >= j:
                raise ModelError(f"precedence {p.frm} -> {p.to} points against the brick order")
            self.preds[j][ACTION_INDEX[p.to[1]]].append((i, ACTION_INDEX[p.frm[1]], p.delay))
        agent_index = {a.id: k for k, a in enumerate(problem.agents)}
        self.option_agents = [[tuple(agent_index[a] for a in o.agents) for o in b.options]
                              for b in problem.bricks]
        self.option_durations = [[o.durations for o in b.options] for b in problem.bricks]
        self.option_quality = [[o.quality for o in b.options] for b in problem.bricks]
        self.option_cost = [[o.cost for o in b.options] for b in problem.bricks]
        self.n_agents = len(problem.agents)
        self.ready = [float(problem.ready.get(a.id, 0.0)) for a in problem.agents]
        norm = problem.normalisers
        c = problem.criteria
        self.wq = c.alpha / norm.q_max if norm.q_max > 0 else 0.0
        self.wd = c.beta / norm.d_ref if norm.d_ref > 0 else 0.0
        self.wc = c.gamma / norm.c_ref if norm.c_ref > 0 else 0.0
        self.constant = c.beta + c.gamma + (0.0 if norm.q_max > 0 else c.alpha)
        self.zoned = bool(problem.zones)
        self.n_zones = len(problem.zones)
        if self.zoned:
            zi = {z: n for n, z in enumerate(problem.zones)}
            # per brick, per option: (pick zones, before, span after PU start,
            #                         place zones, before, span after PD start)
            self.option_holds = []
            for b in problem.bricks:
                per = []
                for o in b.options:
                    h = {x.action: x for x in o.holds}
                    pu, pd = h.get("PU"), h.get("PD")
                    per.append((tuple(zi[z] for z in pu.zones) if pu else (),
                                pu.before if pu else 0.0,
                                o.durations[1] + (pu.after if pu else 0.0),
                                tuple(zi[z] for z in pd.zones) if pd else (),
                                pd.before if pd else 0.0,
                                o.durations[3] + (pd.after if pd else 0.0)))
                self.option_holds.append(per)

    def new_calendars(self) -> Calendars | None:
        return Calendars(self.n_zones) if self.zoned else None

    def enables(self) -> tuple[list[int], list[list[int]]]:
        """The bricks' enables structure for a list schedule: per brick, how many bricks
        enable it, and the bricks it enables (ascending)."""
        n = len(self.preds)
        sources = [{i for lst in self.preds[k] for i, _a, _d in lst} for k in range(n)]
        succ: list[list[int]] = [[] for _ in range(n)]
        for k in range(n):
            for i in sources[k]:
                succ[i].append(k)          # k ascends, so every list is sorted
        return [len(x) for x in sources], succ

    def check_order(self, order: Sequence[int]) -> None:
        """ModelError unless `order` lists every brick once, after its enables' sources."""
        n = len(self.preds)
        if sorted(order) != list(range(n)):
            raise ModelError("a priority order must list every brick exactly once")
        pos = [0] * n
        for p, k in enumerate(order):
            pos[k] = p
        for k, per_action in enumerate(self.preds):
            for lst in per_action:
                for i, _a, _d in lst:
                    if pos[i] > pos[k]:
                        raise ModelError(f"priority order puts {self.problem.bricks[k].id} before "
                                         f"{self.problem.bricks[i].id}, which enables it")

    def ends(self, choice: Sequence[int], order: Sequence[int] | None = None,
             ) -> list[tuple[float, float, float, float]]:
        """End times of every brick's actions (the hot loop of every heuristic), in problem
        brick order; `order`: the priority order of the zone model (default: brick order)."""
        return self.run(choice, order)[0]

    def run(self, choice: Sequence[int], order: Sequence[int] | None = None):
        """(ends per brick, when each agent is free at the end)."""
        free = self.start_free()
        if not self.zoned:
            ends: list[tuple[float, float, float, float]] = []
            for k, o in enumerate(choice):
                ends.append(self.advance(k, o, free, ends))
            return ends, free
        cal = Calendars(self.n_zones)
        out: list = [None] * len(choice)
        for k in (range(len(choice)) if order is None else order):
            out[k] = self.advance(k, choice[k], free, out, cal)
        return out, free

    def start_free(self) -> list[float]:
        """When each agent is first free: its ready time (0 for a fresh mission)."""
        return list(self.ready)

    def advance(self, k: int, o: int, free: list[float],
                ends: Sequence[tuple[float, float, float, float]],
                cal: Calendars | None = None, commit: bool = True,
                ) -> tuple[float, float, float, float]:
        """End times of brick k's four actions with option o, given the end times of the
        bricks before it and when each agent is free (`free` is updated in place).  Zone
        model: `cal` holds the zone calendars, booked too unless `commit` is False (then
        `free` is left alone as well)."""
        if cal is not None:
            return self._advance_zoned(k, o, free, ends, cal, commit)
        agents = self.option_agents[k][o]
        d = self.option_durations[k][o]
        pk = self.preds[k]
        t = max(free[a] for a in agents)
        out = [0.0, 0.0, 0.0, 0.0]
        for action in range(4):
            for i, ai, delay in pk[action]:
                e = ends[i][ai] + delay
                if e > t:
                    t = e
            t += d[action]
            out[action] = t
        for a in agents:
            free[a] = t
        return (out[0], out[1], out[2], out[3])

    def _advance_zoned(self, k, o, free, ends, cal: Calendars, commit: bool):
        agents = self.option_agents[k][o]
        d = self.option_durations[k][o]
        pk = self.preds[k]
        pz, pb, ps, qz, qb, qs = self.option_holds[k][o]
        t = max(free[a] for a in agents)
        for i, ai, delay in pk[0]:
            e = ends[i][ai] + delay
            if e > t:
                t = e
        t += d[0]
        for i, ai, delay in pk[1]:
            e = ends[i][ai] + delay
            if e > t:
                t = e
        if pz:
            t = cal.earliest(pz, t, pb, ps)
        pu = t
        t += d[1]
        pu_end = t
        for i, ai, delay in pk[2]:
            e = ends[i][ai] + delay
            if e > t:
                t = e
        t += d[2]
        gw_end = t
        for i, ai, delay in pk[3]:
            e = ends[i][ai] + delay
            if e > t:
                t = e
        if qz:
            t = cal.earliest(qz, t, qb, qs)
        pd = t
        t += d[3]
        if commit:
            if pz:
                cal.book(pz, pu - pb, pu + ps)
            if qz:
                cal.book(qz, pd - qb, pd + qs)
            for a in agents:
                free[a] = t
        return (pu, pu_end, gw_end, t)

    def timeline(self, choice: Sequence[int], order: Sequence[int] | None = None) -> Timeline:
        ends = self.ends(choice, order)
        starts = tuple(tuple(e[a] - self.option_durations[k][choice[k]][a] for a in range(4))
                       for k, e in enumerate(ends))
        return Timeline(tuple(choice), starts, tuple(ends))

    def totals(self, choice: Sequence[int], order: Sequence[int] | None = None,
               ) -> tuple[float, float, float]:
        """(quality, makespan, cost) of an allocation."""
        ends = self.ends(choice, order)
        q = sum(self.option_quality[k][o] for k, o in enumerate(choice))
        c = sum(self.option_cost[k][o] for k, o in enumerate(choice))
        return q, max((e[3] for e in ends), default=0.0), c

    def score(self, choice: Sequence[int], order: Sequence[int] | None = None) -> float:
        q, d, c = self.totals(choice, order)
        return self.constant + self.wq * q - self.wd * d - self.wc * c
