"""Earliest-start timing of an allocation: given one option per brick, when does each action run.

Each agent takes its bricks in the problem's brick order (for the wall domain this order
is forced: PU(prev) enables GP(next) chains every pickup, and the carry slot keeps an
agent's bricks apart), every action starts as soon as its predecessors have finished, so
the makespan is the least any schedule of that allocation can reach.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

from planner.domain import ACTIONS
from planner.problem import ModelError, Problem

ACTION_INDEX = {a: i for i, a in enumerate(ACTIONS)}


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

    def ends(self, choice: Sequence[int]) -> list[tuple[float, float, float, float]]:
        """End times of every brick's actions (the hot loop of every heuristic)."""
        free = self.start_free()
        ends: list[tuple[float, float, float, float]] = []
        for k, o in enumerate(choice):
            ends.append(self.advance(k, o, free, ends))
        return ends

    def start_free(self) -> list[float]:
        """When each agent is first free: its ready time (0 for a fresh mission)."""
        return list(self.ready)

    def advance(self, k: int, o: int, free: list[float],
                ends: Sequence[tuple[float, float, float, float]]
                ) -> tuple[float, float, float, float]:
        """End times of brick k's four actions with option o, given the end times of the
        bricks before it and when each agent is free (`free` is updated in place)."""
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

    def timeline(self, choice: Sequence[int]) -> Timeline:
        ends = self.ends(choice)
        starts = tuple(tuple(e[a] - self.option_durations[k][choice[k]][a] for a in range(4))
                       for k, e in enumerate(ends))
        return Timeline(tuple(choice), starts, tuple(ends))

    def totals(self, choice: Sequence[int]) -> tuple[float, float, float]:
        """(quality, makespan, cost) of an allocation."""
        ends = self.ends(choice)
        q = sum(self.option_quality[k][o] for k, o in enumerate(choice))
        c = sum(self.option_cost[k][o] for k, o in enumerate(choice))
        return q, max((e[3] for e in ends), default=0.0), c

    def score(self, choice: Sequence[int]) -> float:
        q, d, c = self.totals(choice)
        return self.constant + self.wq * q - self.wd * d - self.wc * c
