"""The wall domain: a mission becomes a TÆMS task structure (the one truth every solver uses).

    wall (q_sum_all)
    └─ TB-<brick> (q_max: one alternative is done)
       ├─ TB-<brick>@<agent> (q_seq_sum_all): GP, PU, GW, PD methods of that agent
       └─ TB-<brick>@x<n> (q_sum_all, local q_max: a joint brick needing n carriers)
          └─ TB-<brick>/e<k> (q_max), one per gripped end
             └─ TB-<brick>/e<k>@<agent> (q_seq_sum_all): that agent's GP, PU, GW, PD

Durations (s): GP = horizontal distance(slot, pile) / speed + locate; PU = grab;
GW = the same distance / speed; PD = release; rounded to milliseconds so that every
solver, exact ones included, sees the same numbers.  Cost = duration × cost_per_s ×
cost_factor.  Quality = the points of the agent's type, spread over the methods.
Relations: a brick resting on others is placed after them (PD → PD); consecutive bricks
in wall order: PU(prev) enables GP(next); a joint brick is isolated from its neighbours in
wall order (PD(prev) → GP(joint), PD(joint) → GP(next)).  Each agent has a carry slot
(state 1, limits 0 and 1.1): GP consumes it, PD produces it, and it limits every GP.
"""

from __future__ import annotations

from planner.mission import Mission
from planner.taems.model import (Method, Outcome, Relation, Resource, ResourceLink, Structure,
                                 Task, point)
from planner.wall import Brick, horizontal_distance, wall_bricks

ACTIONS = ("GP", "PU", "GW", "PD")
ROOT = "wall"


def brick_task(brick_id: str) -> str:
    return f"TB-{brick_id}"


def alternative_label(brick_id: str, agent: str, end: int | None = None) -> str:
    base = brick_task(brick_id) if end is None else f"{brick_task(brick_id)}/e{end}"
    return f"{base}@{agent}"


def method_label(action: str, brick_id: str, agent: str, end: int | None = None) -> str:
    suffix = "" if end is None else f"/e{end}"
    return f"{action}-{brick_id}{suffix}@{agent}"


def slot_resource(agent: str) -> str:
    return f"slot@{agent}"


def action_durations(mission: Mission, brick: Brick, agent_id: str) -> tuple[float, ...]:
    a = mission.agent(agent_id)
    t = mission.timing
    travel = horizontal_distance(brick.centre, mission.piles[brick.colour].position) / a.speed
    return tuple(round(d, 3) for d in (travel + t.locate_s, t.grab_s, travel, t.release_s))


def able_agents(mission: Mission, brick: Brick) -> list[str]:
    """Agents that may carry this brick (for joint bricks: each of the possible carriers)."""
    bt = mission.bricks[brick.colour]
    out = []
    for a in mission.agents:
        if a.type not in bt.points:
            continue
        if a.type == "ugv" and (a.arm is None or brick.z_top > a.arm.reach_height + 1e-9):
            continue
        out.append(a.id)
    return out


def _alternative(mission: Mission, brick: Brick, agent_id: str, parent: str, end: int | None,
                 share: int, tasks: dict, methods: dict) -> str:
    a = mission.agent(agent_id)
    bt = mission.bricks[brick.colour]
    label = alternative_label(brick.id, agent_id, end)
    quality = bt.points[a.type] / (len(ACTIONS) * share)
    labels = []
    for action, d in zip(ACTIONS, action_durations(mission, brick, agent_id)):
        m = method_label(action, brick.id, agent_id, end)
        methods[m] = Method(m, agent_id, label,
                            Outcome(point(quality), point(d), point(d * a.cost_per_s * bt.cost_factor)))
        labels.append(m)
    tasks[label] = Task(label, "q_seq_sum_all", tuple(labels), (agent_id,), parent)
    return label


def build_structure(mission: Mission) -> Structure:
    """The TÆMS structure of a mission (deterministic: same mission, same structure)."""
    bricks = wall_bricks(mission)
    tasks: dict[str, Task] = {}
    methods: dict[str, Method] = {}
    by_action: dict[tuple[str, str], list[str]] = {}
    for b in bricks:
        bt = mission.bricks[b.colour]
        agents = able_agents(mission, b)
        top = brick_task(b.id)
        alternatives = []
        if bt.carriers == 1:
            for agent_id in agents:
                alternatives.append(_alternative(mission, b, agent_id, top, None, 1, tasks, methods))
        elif len(agents) >= bt.carriers:
            joint = f"{top}@x{bt.carriers}"
            ends = []
            for k in range(1, bt.carriers + 1):
                end = f"{top}/e{k}"
                subs = tuple(_alternative(mission, b, agent_id, end, k, bt.carriers, tasks, methods)
                             for agent_id in agents)
                tasks[end] = Task(end, "q_max", subs, tuple(agents), joint)
                ends.append(end)
            tasks[joint] = Task(joint, "q_sum_all", tuple(ends), tuple(agents), top, qaf_local="q_max")
            alternatives.append(joint)
        tasks[top] = Task(top, "q_max", tuple(alternatives), tuple(agents), ROOT)
        for action_index, action in enumerate(ACTIONS):
            by_action[(b.id, action)] = [tasks[alt].subtasks[action_index]
                                         for alt in _single_alternatives(tasks, top)]
    tasks[ROOT] = Task(ROOT, "q_sum_all", tuple(brick_task(b.id) for b in bricks),
                       tuple(a.id for a in mission.agents))

    relations: list[Relation] = []

    def enable(kind: str, frm: tuple[str, str], to: tuple[str, str]) -> None:
        for src in by_action[frm]:
            for dst in by_action[to]:
                relations.append(Relation("enables", f"{kind}:{src}>{dst}", src, dst))

    joint = {b.id for b in bricks if mission.bricks[b.colour].carriers > 1}
    for b in bricks:
        for s in b.supports:
            enable("support", (s, "PD"), (b.id, "PD"))
    for prev, nxt in zip(bricks, bricks[1:]):
        enable("offset", (prev.id, "PU"), (nxt.id, "GP"))
        if nxt.id in joint or prev.id in joint:
            enable("isolate", (prev.id, "PD"), (nxt.id, "GP"))

    resources: dict[str, Resource] = {}
    links: list[ResourceLink] = []
    for a in mission.agents:
        r = slot_resource(a.id)
        resources[r] = Resource(r, "consumable", 1.0, 0.0, 1.1, (a.id,))
        for m in methods.values():
            if m.agent != a.id:
                continue
            if m.label.startswith("GP-"):
                links.append(ResourceLink("consumes", f"take:{m.label}", m.label, r, 1.0, (a.id,)))
                links.append(ResourceLink("limits", f"full:{m.label}", r, m.label, 1.0, (a.id,)))
            elif m.label.startswith("PD-"):
                links.append(ResourceLink("produces", f"free:{m.label}", m.label, r, 1.0, (a.id,)))
    return Structure(ROOT, tasks, methods, tuple(relations), resources, tuple(links))


def _single_alternatives(tasks: dict[str, Task], label: str) -> list[str]:
    """The q_seq_sum_all alternatives (one agent's four methods) below a brick task."""
    task = tasks[label]
    if task.qaf == "q_seq_sum_all":
        return [label]
    out = []
    for sub in task.subtasks:
        out.extend(_single_alternatives(tasks, sub))
    return out
