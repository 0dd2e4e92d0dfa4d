"""The live state of a mission, and the problem that remains from it.

`MissionState` is one frozen value: the bricks placed, the actions in progress (which run
on), each agent's position, availability, ready time and carried brick, the pile
positions already emptied, the time now, the plan version and the mission it belongs to.
The executive writes it (state-N.json), the planner reads it (`read_state`, the same
validating Reader as missions), `restrict` turns a problem and a state into the problem
that remains, and the checker judges a plan against it.  A fresh mission is the empty
state.  The file format is documented in docs/state-format.md.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path

from planner.fields import InputError, Problem as FieldProblem, Reader, join
from planner.mission import Mission
from planner.problem import FlatBrick, Precedence, Problem
from planner.wall import pile_size

FORMAT = "mortar-state/1"


@dataclass(frozen=True)
class AgentState:
    id: str
    available: bool = True
    position: tuple[float, float, float] | None = None
    ready_s: float = 0.0                   # plan clock time from which it can start new work
    carrying: str | None = None            # brick id held (its GP and PU are done)
    reason: str = ""                       # why it is not available


@dataclass(frozen=True)
class MissionState:
    mission_sha256: str
    t_s: float = 0.0                                   # plan clock, s since the run started
    plan_version: int = 0                              # the version the state was taken under
    placed: tuple[str, ...] = ()                       # bricks on the wall
    in_progress: tuple[str, ...] = ()                  # action ids that run on
    agents: tuple[AgentState, ...] = ()
    pile_taken: dict[str, tuple[int, ...]] = field(default_factory=dict)  # colour -> indices
    lost: dict[str, str] = field(default_factory=dict)  # brick -> how its brick was lost
    blocked: dict[str, str] = field(default_factory=dict)  # slot -> what lies on it (debris)

    def agent(self, agent_id: str) -> AgentState | None:
        return next((a for a in self.agents if a.id == agent_id), None)

    def spares_left(self, mission: Mission, remaining: dict[str, int]) -> dict[str, int]:
        """Per colour: bricks left in the pile beyond what `remaining` (colour -> picks
        still needed) uses."""
        out = {}
        for colour in mission.piles:
            left = pile_size(mission, colour) - len(set(self.pile_taken.get(colour, ())))
            out[colour] = left - remaining.get(colour, 0)
        return out


def empty_state(mission: Mission) -> MissionState:
    return MissionState(mission.sha256, agents=tuple(AgentState(a.id) for a in mission.agents))


@dataclass(frozen=True)
class Restricted:
    """The remaining problem, and every brick of the original that is not in it, why."""

    problem: Problem
    placed: tuple[str, ...]
    dropped: dict[str, str]               # brick -> reason it is out of reach


def _placed_set(state: MissionState) -> set[str]:
    placed = set(state.placed)
    for aid in state.in_progress:             # a placement in progress runs on: counted placed
        parts = aid.split("/")
        if len(parts) == 3 and parts[1] == "PD":
            placed.add(parts[2])
    return placed


def restrict(problem: Problem, state: MissionState, mission: Mission) -> Restricted:
    """The problem that remains from `state`.

    Placed bricks go (their enables are satisfied); agents out are removed with every
    option they take part in; a brick with no option left is dropped (an orange brick with
    fewer than two UAVs); a brick whose support is neither placed nor still planned is
    dropped; a slot a fallen brick lies on (`blocked`) is dropped; when a pile has fewer bricks left than the wall still needs, the highest of
    those bricks go; a carried brick keeps only its carrier's option with GP and PU done
    (duration 0) and comes first in its carrier's order; each agent starts no earlier than
    its ready time."""
    placed = _placed_set(state)
    blocked = {b: why for b, why in state.blocked.items() if b not in placed}
    out_agents = {a.id: a.reason or "not available" for a in state.agents if not a.available}
    carriers: dict[str, set[str]] = {}
    for a in state.agents:
        if a.carrying and a.available:
            carriers.setdefault(a.carrying, set()).add(a.id)
    carried = {b: "+".join(sorted(c)) for b, c in carriers.items()}
    dropped: dict[str, str] = {}
    keep: list[FlatBrick] = []
    need: dict[str, int] = {}
    for b in problem.bricks:
        if b.id in placed:
            continue
        if b.id in blocked:
            dropped[b.id] = f"its slot is blocked: {blocked[b.id]}"
            continue
        if b.id in carried:
            agent = carried[b.id]
            opts = [o for o in b.options if set(o.agents) == carriers[b.id]]
            if not opts:
                dropped[b.id] = f"carried by {agent}, which is no option for it"
                continue
            o = opts[0]
            zero = (0.0, 0.0, o.durations[2], o.durations[3])
            own = tuple((0.0, 0.0, d[2], d[3]) for d in o.agent_durations) or (zero,)
            holds = tuple(h for h in o.holds if h.action != "PU")   # it left the pile
            keep.append(replace(b, options=(replace(o, durations=zero, agent_durations=own,
                                                    holds=holds),)))
            continue
        opts = tuple(o for o in b.options if not set(o.agents) & set(out_agents))
        if not opts:
            who = ", ".join(f"{a} ({r})" for a, r in sorted(out_agents.items()))
            need_n = min(len(o.agents) for o in b.options)
            types = {a.id: a.type for a in problem.agents}
            kind = types.get(b.options[0].agents[0], "agent").upper()
            dropped[b.id] = (f"needs {need_n} {kind}s at once; out: {who}" if need_n > 1
                             else f"every agent that can place it is out: {who}")
            continue
        keep.append(replace(b, options=opts))
        need[b.colour] = need.get(b.colour, 0) + 1
    # pile stock: drop the highest bricks of a colour the pile cannot supply any more
    left = {c: pile_size(mission, c) - len(set(state.pile_taken.get(c, ()))) for c in need}
    for colour, n in need.items():
        excess = n - max(0, left.get(colour, 0))
        if excess <= 0:
            continue
        mine = sorted((b for b in keep if b.colour == colour and b.id not in carried),
                      key=lambda b: -b.order)
        for b in mine[:excess]:
            why = state.lost.get(b.id)
            dropped[b.id] = (f"its brick was lost ({why}) and the {colour} pile has no spare left"
                             if why else f"the {colour} pile has no brick left for it")
    keep = [b for b in keep if b.id not in dropped]
    # physics: every support placed or still planned (in order, so drops cascade upwards)
    planned = {b.id for b in keep}
    final: list[FlatBrick] = []
    for b in sorted(keep, key=lambda x: x.geometry.layer if x.geometry else 0):
        supports = b.geometry.supports if b.geometry else ()
        missing = [s for s in supports if s not in placed and s not in planned]
        if missing:
            dropped[b.id] = f"rests on {', '.join(missing)}, which will not be there"
            planned.discard(b.id)
            continue
        final.append(b)
    # a carried brick goes first in its carrier's order when it can be placed now; if its
    # support is not on the wall yet, its carrier can do nothing before it (others build
    # the support)
    for b in list(final):
        if b.id not in carried:
            continue
        agent = carried[b.id]
        holders = carriers[b.id]
        if all(s in placed for s in (b.geometry.supports if b.geometry else ())):
            final = [replace(x, order=x.order - 10 ** 6) if x.id == b.id else x for x in final]
            continue
        kept = []
        for x in final:
            if x.order < b.order and x.id != b.id:
                x = replace(x, options=tuple(o for o in x.options
                                             if not holders & set(o.agents)))
                if not x.options:
                    dropped[x.id] = f"only {agent} could place it, and {agent} holds {b.id}"
                    continue
            kept.append(x)
        final = kept
    # a brick dropped just above (its only carrier's hands are full) takes what rests on it
    changed = True
    while changed:
        changed = False
        planned = {b.id for b in final}
        for b in list(final):
            missing = [s for s in (b.geometry.supports if b.geometry else ())
                       if s not in placed and s not in planned]
            if missing:
                dropped[b.id] = f"rests on {', '.join(missing)}, which will not be there"
                final.remove(b)
                changed = True
                break
    final.sort(key=lambda x: (x.order, x.id))
    ids = {b.id for b in final}
    order = {b.id: b.order for b in final}
    precedences = tuple(p for p in problem.precedences
                        if p.frm[0] in ids and p.to[0] in ids
                        and not (p.to[0] in carried and p.to[1] in ("GP", "PU"))
                        and order[p.frm[0]] < order[p.to[0]])
    # a carrier places the brick it holds before it takes any other: every brick it could
    # take waits for that placement (a precedence every solver and the checker honour;
    # it may also hold back another agent's brick by that much — the price of one rule)
    firsts = []
    for b in final:
        if b.id not in carried or b.order > -10 ** 5:     # not placeable now: handled above
            continue
        for x in final:
            if x.id != b.id and any(carriers[b.id] & set(o.agents) for o in x.options):
                firsts.append(Precedence((b.id, "PD"), (x.id, "GP"), 0.0, "carried"))
    precedences = precedences + tuple(firsts)
    agents = tuple(a for a in problem.agents if a.id not in out_agents)
    ready = {a.id: max(state.t_s, st.ready_s) for a in agents
             if (st := state.agent(a.id)) is not None}
    capacity = {k: v for k, v in problem.carry_capacity.items() if k not in out_agents}
    rest = replace(problem, agents=agents, bricks=tuple(final), precedences=precedences,
                   carry_capacity=capacity, ready=ready)
    return Restricted(rest, tuple(b for b in (x.id for x in problem.bricks) if b in placed),
                      dropped)


# ---------------------------------------------------------------- file format
def state_to_dict(s: MissionState) -> dict:
    return {
        "format": FORMAT,
        "mission_sha256": s.mission_sha256,
        "t_s": round(s.t_s, 3),
        "plan_version": s.plan_version,
        "placed": list(s.placed),
        "in_progress": list(s.in_progress),
        "agents": {a.id: {"available": a.available,
                          "position": None if a.position is None else
                          [round(v, 3) for v in a.position],
                          "ready_s": round(a.ready_s, 3), "carrying": a.carrying,
                          **({"reason": a.reason} if a.reason else {})}
                   for a in s.agents},
        "pile_taken": {c: sorted(set(v)) for c, v in sorted(s.pile_taken.items())},
        "lost": dict(s.lost),
        **({"blocked": dict(s.blocked)} if s.blocked else {}),
    }


def write_state(s: MissionState, path: str | Path) -> None:
    from planner.plan import write_atomic

    write_atomic(Path(path), json.dumps(state_to_dict(s), indent=1) + "\n")


def _strings(r: Reader, key: str) -> tuple[str, ...]:
    out = []
    for i, v in enumerate(r.items(key)):
        if isinstance(v, str):
            out.append(v)
        else:
            r.problems.append(FieldProblem(join(join(r.path, key), i), "expected a string",
                                           r.file))
    return tuple(out)


def state_from_dict(data, file: str = "") -> MissionState:
    """Read a state document; raises InputError with every problem and its path."""
    problems: list[FieldProblem] = []
    r = Reader(data, "", problems, file)
    fmt = r.string("format", required=True)
    if fmt and fmt != FORMAT:
        r.error("format", f"expected '{FORMAT}', got '{fmt}'")
    sha = r.string("mission_sha256", required=True)
    t_s = r.number("t_s", 0.0, minimum=0.0)
    version = r.integer("plan_version", 0, minimum=0)
    placed = _strings(r, "placed")
    in_progress = _strings(r, "in_progress")
    agents = []
    ar = r.mapping("agents", required=True)
    for aid in list(ar.data):
        ar.used.add(aid)
        a = Reader(ar.data[aid], join("agents", str(aid)), problems, file)
        pos = a.raw("position")
        position = None if pos is None else a.vector("position", 3)
        carrying = a.raw("carrying")
        if carrying is not None and not isinstance(carrying, str):
            a.error("carrying", "expected a brick id or null")
            carrying = None
        available = a.raw("available", True)
        if not isinstance(available, bool):
            a.error("available", "expected true or false")
            available = True
        agents.append(AgentState(str(aid), available, position,
                                 a.number("ready_s", 0.0, minimum=0.0), carrying,
                                 a.string("reason", "")))
        a.finish()
    pr = r.mapping("pile_taken")
    taken = {}
    for colour in list(pr.data):
        items = pr.items(colour)
        good = []
        for i, v in enumerate(items):
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                problems.append(FieldProblem(join(join("pile_taken", str(colour)), i),
                                             "expected a pile index (whole number >= 0)", file))
            else:
                good.append(v)
        taken[str(colour)] = tuple(good)
    pr.finish()
    lr = r.mapping("lost")
    lost = {str(k): lr.string(k) for k in list(lr.data)}
    lr.finish()
    br = r.mapping("blocked")
    blocked = {str(k): br.string(k) for k in list(br.data)}
    br.finish()
    r.finish()
    if problems:
        raise InputError(problems)
    return MissionState(sha, t_s, version, placed, in_progress, tuple(agents), taken, lost,
                        blocked)


def read_state(path: str | Path) -> MissionState:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError([FieldProblem("", f"cannot read state: {exc.strerror}",
                                       str(path))]) from None
    try:
        data = json.loads(text)
    except ValueError as exc:
        raise InputError([FieldProblem("", f"cannot parse state (JSON): {exc}",
                                       str(path))]) from None
    return state_from_dict(data, str(path))


def check_state(mission: Mission, state: MissionState, file: str = "") -> list[FieldProblem]:
    """Problems of a state against its mission (unknown bricks, agents, colours)."""
    from planner.wall import wall_bricks

    out = []
    if state.mission_sha256 != mission.sha256:
        out.append(FieldProblem("mission_sha256", f"state is for mission "
                                f"{state.mission_sha256[:12]}…, this mission file is "
                                f"{mission.sha256[:12]}…", file))
    bricks = {b.id for b in wall_bricks(mission)}
    team = {a.id for a in mission.agents}
    for i, b in enumerate(state.placed):
        if b not in bricks:
            out.append(FieldProblem(f"placed[{i}]", f"no brick {b} in the wall", file))
    for b in state.blocked:
        if b not in bricks:
            out.append(FieldProblem(f"blocked.{b}", f"no brick {b} in the wall", file))
    for a in state.agents:
        if a.id not in team:
            out.append(FieldProblem(f"agents.{a.id}", "not in the mission's team", file))
        if a.carrying and a.carrying not in bricks:
            out.append(FieldProblem(f"agents.{a.id}.carrying", f"no brick {a.carrying}", file))
        if a.carrying and a.carrying in state.placed:
            out.append(FieldProblem(f"agents.{a.id}.carrying",
                                    f"{a.carrying} is also listed as placed", file))
    for colour, idx in state.pile_taken.items():
        if colour not in mission.piles:
            out.append(FieldProblem(f"pile_taken.{colour}", "no such pile", file))
            continue
        n = pile_size(mission, colour)
        for i in idx:
            if i >= n:
                out.append(FieldProblem(f"pile_taken.{colour}", f"index {i} beyond the pile's "
                                        f"{n} bricks", file))
    return out
