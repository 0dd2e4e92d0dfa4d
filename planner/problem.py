"""The flat scheduling problem derived from the TÆMS structure: what every solver solves.

Per brick a list of options (one agent, or a set of carriers for a joint brick) with the
four action durations, quality and cost read from the structure's methods; precedences
between brick actions collapsed from its enables relations; each agent's carry-slot
capacity from its resource.  Geometry (slots, piles) comes from the mission.
Under the zone model each option also carries its zone holds, read from the `uses` links
of its PU and PD methods: which zones, and for how long before the method starts and
after it ends (a joint option: the longest of its carriers').
"""

from __future__ import annotations

from dataclasses import dataclass, field
from itertools import combinations

from planner import domain
from planner.domain import ACTIONS
from planner.mission import Criteria, Mission
from planner.objective import Normalisers, objective
from planner.taems.model import Structure
from planner.wall import Brick, wall_bricks


class ModelError(Exception):
    """The task structure cannot be turned into a flat problem."""


@dataclass(frozen=True)
class ZoneHold:
    """The brick holds `zones` from `before` s before `action` starts to `after` s after
    it ends (action: PU for the pick zones, PD for the place zones)."""

    action: str
    zones: tuple[str, ...]
    before: float
    after: float


@dataclass(frozen=True)
class Option:
    agents: tuple[str, ...]                       # who carries the brick (joint: all carriers)
    durations: tuple[float, float, float, float]  # GP, PU, GW, PD; joint: longest per action
    quality: float
    cost: float
    agent_durations: tuple[tuple[float, float, float, float], ...] = ()  # each carrier's own
    agent_costs: tuple[float, ...] = ()                                 # each carrier's own
    holds: tuple[ZoneHold, ...] = ()                                    # zone model only

    @property
    def duration(self) -> float:
        return sum(self.durations)

    @property
    def joint(self) -> bool:
        return len(self.agents) > 1


@dataclass(frozen=True)
class FlatBrick:
    id: str
    colour: str
    order: int
    options: tuple[Option, ...]
    geometry: Brick


@dataclass(frozen=True)
class Precedence:
    """`to` may start only when `frm` has finished (+ delay): ((brick, action), (brick, action))."""

    frm: tuple[str, str]
    to: tuple[str, str]
    delay: float = 0.0
    kind: str = ""


@dataclass(frozen=True)
class AgentInfo:
    id: str
    type: str


@dataclass(frozen=True)
class Problem:
    name: str
    mission_sha256: str
    agents: tuple[AgentInfo, ...]
    bricks: tuple[FlatBrick, ...]
    precedences: tuple[Precedence, ...]
    carry_capacity: dict[str, int]
    criteria: Criteria
    zones: tuple[str, ...] = ()           # conflict zone ids (empty: the chain model)

    @property
    def model(self) -> str:
        return "zones" if self.zones else "chain"
    ready: dict[str, float] = field(default_factory=dict)   # agent -> earliest start (state)

    @property
    def q_max(self) -> float:
        return sum(max(o.quality for o in b.options) for b in self.bricks)

    @property
    def d_ref(self) -> float:
        return sum(min(o.duration for o in b.options) for b in self.bricks)

    @property
    def c_ref(self) -> float:
        return sum(max(o.cost for o in b.options) for b in self.bricks)

    @property
    def normalisers(self) -> Normalisers:
        return Normalisers(self.q_max, self.d_ref, self.c_ref)

    def score(self, quality: float, makespan: float, cost: float) -> float:
        """Objective F of a plan with these totals under this problem's criteria."""
        return objective(self.criteria, self.normalisers, quality, makespan, cost)

    def brick(self, brick_id: str) -> FlatBrick:
        return self._index()[brick_id]

    def _index(self) -> dict[str, FlatBrick]:
        cache = self.__dict__.get("_by_id")
        if cache is None:
            cache = {b.id: b for b in self.bricks}
            object.__setattr__(self, "_by_id", cache)
        return cache

    def incoming(self, brick_id: str) -> list[Precedence]:
        cache = self.__dict__.get("_incoming")
        if cache is None:
            cache = {}
            for p in self.precedences:
                cache.setdefault(p.to[0], []).append(p)
            object.__setattr__(self, "_incoming", cache)
        return cache.get(brick_id, [])


def _walk_alternative(structure: Structure, label: str) -> tuple[str, tuple[float, ...], float, float]:
    """(agent, durations, quality, cost) of one q_seq_sum_all alternative of four methods."""
    task = structure.tasks[label]
    if task.qaf != "q_seq_sum_all" or len(task.subtasks) != len(ACTIONS):
        raise ModelError(f"{label}: expected q_seq_sum_all over {len(ACTIONS)} methods")
    methods = [structure.methods[m] for m in task.subtasks]
    agents = {m.agent for m in methods}
    if len(agents) != 1:
        raise ModelError(f"{label}: methods of one alternative belong to several agents")
    return (agents.pop(), tuple(m.outcome.d for m in methods),
            sum(m.outcome.q for m in methods), sum(m.outcome.c for m in methods))


def _holds(uses: dict[str, list], methods: list[list[str]]) -> tuple[ZoneHold, ...]:
    """Zone holds of one option from the `uses` links of its carriers' methods (one list of
    four method labels per carrier)."""
    out = []
    for k, action in ((1, "PU"), (3, "PD")):
        links = [link for labels in methods for link in uses.get(labels[k], ())]
        if links:
            out.append(ZoneHold(action, tuple(sorted({x.to.removeprefix("zone:") for x in links})),
                                max(x.before for x in links), max(x.after for x in links)))
    return tuple(out)


def _options(structure: Structure, top: str,
             action_of: dict[str, tuple[str, str]], brick_id: str,
             uses: dict[str, list] | None = None) -> list[Option]:
    uses = uses or {}
    options: list[Option] = []
    for alt in structure.tasks[top].subtasks:
        task = structure.tasks[alt]
        if task.qaf_local is None:
            agent, durations, q, c = _walk_alternative(structure, alt)
            for action, m in zip(ACTIONS, task.subtasks):
                action_of[m] = (brick_id, action)
            options.append(Option((agent,), durations, q, c, (durations,), (c,),
                                  _holds(uses, [list(task.subtasks)])))
            continue
        # complex redundancy: one carrier per end, every combination of distinct agents
        per_end: list[dict[str, tuple]] = []
        for end in task.subtasks:
            found = {}
            for sub in structure.tasks[end].subtasks:
                agent, durations, q, c = _walk_alternative(structure, sub)
                found[agent] = (durations, q, c, list(structure.tasks[sub].subtasks))
                for action, m in zip(ACTIONS, structure.tasks[sub].subtasks):
                    action_of[m] = (brick_id, action)
            per_end.append(found)
        candidates = sorted(set.intersection(*(set(e) for e in per_end)))
        for group in combinations(candidates, len(per_end)):
            rows = [per_end[k][agent] for k, agent in enumerate(group)]
            durations = tuple(max(r[0][i] for r in rows) for i in range(len(ACTIONS)))
            options.append(Option(group, durations, sum(r[1] for r in rows),
                                  sum(r[2] for r in rows), tuple(r[0] for r in rows),
                                  tuple(r[2] for r in rows), _holds(uses, [r[3] for r in rows])))
    return options


def derive_problem(mission: Mission, structure: Structure | None = None,
                   model: str = "chain") -> Problem:
    """The flat problem of a mission, read from its TÆMS structure (built under `model`,
    "chain" or "zones", when not given)."""
    structure = structure or domain.build_structure(mission, model)
    uses: dict[str, list] = {}
    zones: set[str] = set()
    for link in structure.resource_links:
        if link.kind != "uses":
            continue
        res = structure.resources.get(link.to)
        if res is None or res.kind != "non_consumable" or not link.to.startswith("zone:"):
            raise ModelError(f"resource link {link.label}: a method may only use a "
                             "non-consumable zone resource 'zone:<id>'")
        uses.setdefault(link.frm, []).append(link)
        zones.add(link.to.removeprefix("zone:"))
    geometry = {b.id: b for b in wall_bricks(mission)}
    action_of: dict[str, tuple[str, str]] = {}
    bricks = []
    for order, top in enumerate(structure.tasks[structure.root].subtasks):
        brick_id = top.removeprefix("TB-")
        if brick_id not in geometry:
            raise ModelError(f"{top}: no brick {brick_id} in mission {mission.name}")
        options = _options(structure, top, action_of, brick_id, uses)
        if not options:
            raise ModelError(f"brick {brick_id} has no option: no agent of the team can place it")
        bricks.append(FlatBrick(brick_id, geometry[brick_id].colour, order, tuple(options),
                                geometry[brick_id]))
    seen = set()
    precedences = []
    for r in structure.relations:
        if r.kind in ("facilitates", "hinders"):
            continue
        if r.kind != "enables":
            raise ModelError(f"relation {r.label}: {r.kind} between actions is not supported by "
                             "the flat problem")
        if r.frm not in action_of or r.to not in action_of:
            raise ModelError(f"relation {r.label}: enables must join two methods")
        key = (action_of[r.frm], action_of[r.to], r.delay)
        if key[0][0] == key[1][0] or key in seen:
            continue
        seen.add(key)
        precedences.append(Precedence(key[0], key[1], r.delay, r.label.split(":")[0]))
    capacity = {}
    for a in mission.agents:
        res = structure.resources.get(domain.slot_resource(a.id))
        capacity[a.id] = int(round(res.state - res.depleted_at)) if res else len(bricks)
    # under zones (mortar's model) a UAV's first GP waits for its take-off
    ready = {a.id: t for a in mission.agents if zones and (t := domain.takeoff_s(mission, a.id))}
    return Problem(mission.name, mission.sha256,
                   tuple(AgentInfo(a.id, a.type) for a in mission.agents), tuple(bricks),
                   tuple(precedences), capacity, mission.criteria, tuple(sorted(zones)),
                   ready)
