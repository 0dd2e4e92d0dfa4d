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
from planner.zones import ZoneModel, build_zones

ACTIONS = ("GP", "PU", "GW", "PD")
ROOT = "wall"
MODELS = ("chain", "zones")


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


def zone_resource(zone_id: str) -> str:
    return f"zone:{zone_id}"


def hold_offsets(mission: Mission, brick: Brick, agent_id: str) -> tuple[float, float, float, float]:
    """(pick before, pick after, place before, place after) in s: how long before PU / PD
    starts and after it ends the agent is inside the zones it holds.

    vertical = cruise_altitude / vz_max (a UAV's descent from, or climb to, its cruise
    altitude; 0 for the UGV), approach = min_separation_m / speed (the last or first
    stretch of horizontal travel, while within the separation of the zone).  Pick: before
    = locate_s + vertical + approach (the end of GP), after = vertical + approach (the
    climb out at the start of GW); place: before = vertical + approach (the end of GW),
    after = vertical + approach (the climb out after PD).  The parts inside the brick's
    own GP/GW are capped at that action's duration (a short hop cannot spend longer in
    the zone than it lasts).  Rounded to ms, like the durations."""
    a = mission.agent(agent_id)
    d = action_durations(mission, brick, agent_id)
    vertical = a.cruise_altitude / a.vz_max if a.type == "uav" else 0.0
    approach = mission.min_separation_m / a.speed
    edge = vertical + approach
    return tuple(round(x, 3) for x in (min(mission.timing.locate_s + edge, d[0]),
                                       min(edge, d[2]), min(edge, d[2]), edge))


TAKEOFF_EXTRA_S = 2.0     # arming, and the take-off's acceleration and levelling off
# Zone model: a joint pair's PU and PD take this much longer than one carrier's: the
# partners meet before the descent, the grab or release and the climb, each waiting for the
# slower.  In the mock's flights of paper_mission1 (2026-12-16) a joint PU or PD took 13.5-14
# s against the plan's 10 s (a solo one 8.5-11 s)
JOINT_SYNC_S = 3.5


def takeoff_s(mission: Mission, agent_id: str) -> float:
    """Zone model: when a UAV can start its first GP — armed, and climbed from the ground
    to its cruise altitude (cruise_altitude / vz_max + TAKEOFF_EXTRA_S); 0 for the UGV.
    The paper's chain has every agent ready at 0."""
    a = mission.agent(agent_id)
    if a.type != "uav":
        return 0.0
    return round(a.cruise_altitude / a.vz_max + TAKEOFF_EXTRA_S, 3)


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
                 share: int, tasks: dict, methods: dict, zones: ZoneModel | None = None,
                 links: list | None = None) -> str:
    a = mission.agent(agent_id)
    bt = mission.bricks[brick.colour]
    label = alternative_label(brick.id, agent_id, end)
    quality = bt.points[a.type] / (len(ACTIONS) * share)
    labels = []
    for action, d in zip(ACTIONS, action_durations(mission, brick, agent_id)):
        if zones is not None and end is not None and action in ("PU", "PD"):
            d = round(d + JOINT_SYNC_S, 3)
        m = method_label(action, brick.id, agent_id, end)
        methods[m] = Method(m, agent_id, label,
                            Outcome(point(quality), point(d), point(d * a.cost_per_s * bt.cost_factor)))
        labels.append(m)
        if zones is not None and action in ("PU", "PD"):
            hold = hold_offsets(mission, brick, agent_id)
            before, after = hold[:2] if action == "PU" else hold[2:]
            for z in zones.held(brick.id, action):
                links.append(ResourceLink("uses", f"hold:{m}>{z}", m, zone_resource(z), 1.0,
                                          (agent_id,), before, after))
    tasks[label] = Task(label, "q_seq_sum_all", tuple(labels), (agent_id,), parent)
    return label


def build_structure(mission: Mission, model: str = "chain") -> Structure:
    """The TÆMS structure of a mission under a model, "chain" (the paper's) or "zones"
    (deterministic: same mission, same structure)."""
    if model not in MODELS:
        raise ValueError(f"unknown model '{model}' (expected one of: {', '.join(MODELS)})")
    zones = build_zones(mission) if model == "zones" else None
    zone_links: list[ResourceLink] = []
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
                alternatives.append(_alternative(mission, b, agent_id, top, None, 1, tasks, methods,
                                                 zones, zone_links))
        elif len(agents) >= bt.carriers:
            joint = f"{top}@x{bt.carriers}"
            ends = []
            for k in range(1, bt.carriers + 1):
                end = f"{top}/e{k}"
                subs = tuple(_alternative(mission, b, agent_id, end, k, bt.carriers, tasks, methods,
                                          zones, zone_links)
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
        for s in b.shadows:                  # laid first, it would close the slot below
            enable("shadow", (s, "PD"), (b.id, "PD"))
    for prev, nxt in zip(bricks, bricks[1:]):
        if zones is None:
            enable("offset", (prev.id, "PU"), (nxt.id, "GP"))
        if (nxt.id in joint or prev.id in joint) and not (
                zones is not None and isolation_covered(zones, prev.id, nxt.id, joint)):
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
    if zones is not None:
        team = tuple(a.id for a in mission.agents)
        for z in zones.zones:
            r = zone_resource(z.id)
            resources[r] = Resource(r, "non_consumable", 1.0, 0.0, 1.0, team)
        links.extend(zone_links)
    return Structure(ROOT, tasks, methods, tuple(relations), resources, tuple(links))


def isolation_covered(zones: ZoneModel, prev: str, nxt: str, joint: set[str]) -> bool:
    """Do the zones already keep this pair of neighbours apart?  Yes when the joint
    brick's place zones include the other brick's (both joint: either way round): the two
    placements then share a zone and can never overlap in time."""
    pairs = [(j, o) for j, o in ((prev, nxt), (nxt, prev)) if j in joint]
    return any(set(zones.place[o]) <= set(zones.place[j]) for j, o in pairs)


def _single_alternatives(tasks: dict[str, Task], label: str) -> list[str]:
    """The q_seq_sum_all alternatives (one agent's four methods) below a brick task."""
    task = tasks[label]
    if task.qaf == "q_seq_sum_all":
        return [label]
    out = []
    for sub in task.subtasks:
        out.extend(_single_alternatives(tasks, sub))
    return out
