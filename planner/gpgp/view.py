"""What an agent knows: its subjective view, and the shared view it rebuilds from messages.

`subjective_view` cuts an agent's part out of the flat problem (the options it appears
in and the precedences touching those bricks) — the only thing handed to an agent.
`shared_problem` rebuilds a flat problem from the assessments the agents exchanged
(options sorted by carriers, so every agent rebuilds the same one); the market, the
trade phase and the local scheduler's timing all work on it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

from planner.mission import Criteria
from planner.problem import AgentInfo, FlatBrick, Option, Precedence, Problem, ZoneHold
from planner.gpgp.messages import Hold, OptionAssessment, Relation, TaskAssessment


@dataclass(frozen=True)
class AgentView:
    agent: str
    agent_type: str
    carry_capacity: int
    team: tuple[str, ...]                 # ids of the team members (the mission's roster)
    criteria: Criteria
    tasks: tuple[TaskAssessment, ...]     # bricks it can take part in, its options only
    ready_s: float = 0.0                  # re-planning from a state: its earliest start


def _assess(o: Option) -> OptionAssessment:
    return OptionAssessment(tuple(o.agents), tuple(o.durations), o.quality, o.cost,
                            tuple(tuple(d) for d in o.agent_durations), tuple(o.agent_costs),
                            tuple(Hold(h.action, tuple(h.zones), h.before, h.after)
                                  for h in o.holds))


def subjective_view(problem: Problem, agent: str) -> AgentView:
    types = {a.id: a.type for a in problem.agents}
    tasks = []
    for b in problem.bricks:
        mine = tuple(_assess(o) for o in b.options if agent in o.agents)
        if not mine:
            continue
        rel = tuple(Relation(p.frm[0], p.frm[1], p.to[0], p.to[1], p.delay, p.kind)
                    for p in problem.precedences if b.id in (p.frm[0], p.to[0]))
        tasks.append(TaskAssessment(b.id, b.order, b.colour, mine, rel))
    return AgentView(agent, types[agent], problem.carry_capacity.get(agent, 1),
                     tuple(a.id for a in problem.agents), problem.criteria, tuple(tasks),
                     float(problem.ready.get(agent, 0.0)))


def shared_problem(name: str, agents: Iterable[AgentInfo], capacity: dict[str, int],
                   criteria: Criteria, tasks: Iterable[TaskAssessment],
                   ready: dict[str, float] | None = None) -> Problem:
    """The flat problem as the union of everyone's assessments (deterministic order)."""
    options: dict[str, dict[tuple[str, ...], OptionAssessment]] = {}
    info: dict[str, TaskAssessment] = {}
    relations: set[Relation] = set()
    for t in tasks:
        info.setdefault(t.brick, t)
        for o in t.options:
            options.setdefault(t.brick, {}).setdefault(o.agents, o)
        relations.update(t.relations)
    bricks = []
    for bid in sorted(info, key=lambda b: (info[b].order, b)):
        t = info[bid]
        opts = tuple(Option(o.agents, tuple(o.durations), o.quality, o.cost,
                            tuple(o.agent_durations), tuple(o.agent_costs),
                            tuple(ZoneHold(h.action, tuple(h.zones), h.before, h.after)
                                  for h in o.holds))
                     for _k, o in sorted(options[bid].items()))
        bricks.append(FlatBrick(bid, t.colour, t.order, opts, None))
    order = {b.id: b.order for b in bricks}
    precedences = tuple(Precedence((r.frm_brick, r.frm_action), (r.to_brick, r.to_action),
                                   r.delay, r.kind)
                        for r in sorted(relations, key=lambda r: (order.get(r.to_brick, 0),
                                                                  r.to_brick, r.to_action,
                                                                  order.get(r.frm_brick, 0),
                                                                  r.frm_brick, r.frm_action,
                                                                  r.delay, r.kind))
                        if r.frm_brick in order and r.to_brick in order)
    zones = tuple(sorted({z for b in bricks for o in b.options for h in o.holds
                          for z in h.zones}))
    return Problem(name, "", tuple(sorted(agents, key=lambda a: a.id)), tuple(bricks),
                   precedences, dict(capacity), criteria, zones, dict(ready or {}))
