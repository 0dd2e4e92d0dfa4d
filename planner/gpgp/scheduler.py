"""The local scheduler: one agent orders and times the methods of the bricks it was given.

An agent's bricks run in wall order (the offset relation PU(prev) enables GP(next)
orders every pickup, so no other order is feasible).  Within a brick the four actions
follow the sequence QAF; the carry slot lets the next GP start only once the previous
brick is placed; an action starts once every enabling action has ended — its own, or
another agent's as that agent committed; a joint brick starts when every carrier is
ready (the common start is the latest carrier's ready time) and then runs in lockstep.
All of it is a pure function of the agent's tasks and what it has been told.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

from planner.domain import ACTIONS
from planner.problem import Problem
from planner.timing import ACTION_INDEX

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
