"""The local scheduler: one agent orders and times the methods of the bricks it was given.

An agent's bricks run in wall order (the offset relation PU(prev) enables GP(next)
orders every pickup, so no other order is feasible).  Within a brick the four actions
follow the sequence QAF; the carry slot lets the next GP start only once the previous
brick is placed; an action starts once every enabling action has ended — its own, or
another agent's as that agent committed; a joint brick starts when every carrier is
ready (the common start is the latest carrier's ready time) and then runs in lockstep.
All of it is a pure function of the agent's tasks and what it has been told.
Under the zone model there is no chain: `schedule_zoned` times the bricks in the team's
priority order against zone calendars (see `planner.timing`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

from planner.domain import ACTIONS
from planner.problem import Problem
from planner.timing import ACTION_INDEX, Evaluator

Key = tuple[str, int]      # (brick id, action index)


@dataclass(frozen=True)
class LocalTask:
    brick: str
    agents: tuple[str, ...]                               # carriers (joint: all of them)
    durations: tuple[float, float, float, float]
    preds: tuple[tuple[tuple[str, int, float], ...], ...]  # per action: (brick, action, delay)

    @property
    def joint(self) -> bool:
        return len(self.agents) > 1


@dataclass(frozen=True)
class LocalSchedule:
    starts: dict[str, tuple[float, float, float, float]]
    ends: dict[str, tuple[float, float, float, float]]
    ready: dict[str, float]          # joint bricks: when this agent alone could start GP

    def end(self, key: Key) -> float:
        return self.ends[key[0]][key[1]]


def local_tasks(shared: Problem, choice: Sequence[int], me: str) -> list[LocalTask]:
    """The tasks an agent holds under an allocation, in wall order."""
    out = []
    for k, b in enumerate(shared.bricks):
        o = b.options[choice[k]]
        if me not in o.agents:
            continue
        preds: list[list[tuple[str, int, float]]] = [[] for _ in ACTIONS]
        for p in shared.incoming(b.id):
            preds[ACTION_INDEX[p.to[1]]].append((p.frm[0], ACTION_INDEX[p.frm[1]], p.delay))
        out.append(LocalTask(b.id, tuple(o.agents), tuple(o.durations),
                             tuple(tuple(x) for x in preds)))
    return out


def schedule(tasks: Sequence[LocalTask], known: Mapping[Key, float],
             partner_ready: Mapping[str, float], start: float = 0.0) -> LocalSchedule:
    """Earliest start of every action given other agents' commitments (`known`: end of
    (brick, action)) and the partners' ready times of joint bricks (unknown: 0); the agent
    is free from `start` (its ready time when re-planning from a state)."""
    starts: dict[str, tuple[float, float, float, float]] = {}
    ends: dict[str, tuple[float, float, float, float]] = {}
    ready: dict[str, float] = {}
    free = start
    for task in tasks:
        t = free
        if task.joint:
            ready[task.brick] = t
            t = max(t, partner_ready.get(task.brick, 0.0))
        s = [0.0, 0.0, 0.0, 0.0]
        e = [0.0, 0.0, 0.0, 0.0]
        for a in range(4):
            for brick, action, delay in task.preds[a]:
                mine = ends.get(brick)
                end = mine[action] if mine is not None else known.get((brick, action), 0.0)
                if end + delay > t:
                    t = end + delay
            s[a] = t
            t += task.durations[a]
            e[a] = t
        starts[task.brick] = (s[0], s[1], s[2], s[3])
        ends[task.brick] = (e[0], e[1], e[2], e[3])
        free = t
    return LocalSchedule(starts, ends, ready)


def needed_by_others(shared: Problem, choice: Sequence[int], me: str) -> list[Key]:
    """The ends of my actions that enable an action of a brick another agent carries."""
    carriers = {b.id: set(b.options[choice[k]].agents) for k, b in enumerate(shared.bricks)}
    out = set()
    for p in shared.precedences:
        src = carriers[p.frm[0]]
        if me in src and carriers[p.to[0]] - {me}:
            out.add((p.frm[0], ACTION_INDEX[p.frm[1]]))
    order = {b.id: b.order for b in shared.bricks}
    return sorted(out, key=lambda k: (order[k[0]], k[0], k[1]))


def schedule_zoned(ev: Evaluator, choice: Sequence[int], order: Sequence[int] | None, me: str,
                   known: Mapping[Key, float], partner_ready: Mapping[str, float]
                   ) -> LocalSchedule:
    """The zone model's local schedule: my bricks in the team's priority order, each at its
    earliest start given my carry slot, the partners' ready times, the enables and the
    zone calendars — booked with every brick earlier in the order, mine as I time them,
    the others' from their committed PU and PD ends (a brick not yet committed is not
    booked).  The same serial schedule generation as the Evaluator, so once the
    commitments are settled every agent has exactly the Evaluator's schedule."""
    problem = ev.problem
    agent_index = {a.id: n for n, a in enumerate(problem.agents)}
    mine_i = agent_index[me]
    cal = ev.new_calendars()
    free = ev.start_free()
    my_free = free[mine_i]                 # my ready time (0 for a fresh mission)
    ends: list = [None] * len(problem.bricks)
    starts_out: dict[str, tuple[float, float, float, float]] = {}
    ends_out: dict[str, tuple[float, float, float, float]] = {}
    ready: dict[str, float] = {}
    for k in (range(len(problem.bricks)) if order is None else order):
        b = problem.bricks[k]
        o = choice[k]
        agents = ev.option_agents[k][o]
        d = ev.option_durations[k][o]
        if mine_i in agents:
            for i, _ai, _delay in (x for lst in ev.preds[k] for x in lst):
                if ends[i] is None:
                    bid = problem.bricks[i].id
                    ends[i] = tuple(known.get((bid, a), 0.0) for a in range(4))
            for a in agents:
                free[a] = my_free if a == mine_i else partner_ready.get(b.id, 0.0)
            if len(agents) > 1:
                ready[b.id] = my_free
            e = ev.advance(k, o, free, ends, cal)
            ends[k] = e
            my_free = e[3]
            ends_out[b.id] = e
            starts_out[b.id] = tuple(e[a] - d[a] for a in range(4))
            continue
        pu_end, pd_end = known.get((b.id, 1)), known.get((b.id, 3))
        ends[k] = tuple(known.get((b.id, a), 0.0) for a in range(4))
        pz, pb, ps, qz, qb, qs = ev.option_holds[k][o]
        if pz and pu_end is not None:
            s = pu_end - d[1]
            cal.book(pz, s - pb, s + ps)
        if qz and pd_end is not None:
            s = pd_end - d[3]
            cal.book(qz, s - qb, s + qs)
    return LocalSchedule(starts_out, ends_out, ready)


def zone_commitments(shared: Problem, choice: Sequence[int], me: str) -> list[Key]:
    """Zone model: the PU and PD ends of every brick I carry (others book its holds)."""
    out = []
    for k, b in enumerate(shared.bricks):
        if me in b.options[choice[k]].agents:
            out += [(b.id, 1), (b.id, 3)]
    return out
