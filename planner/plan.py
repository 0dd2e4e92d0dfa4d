"""Plan files: the per-agent schedules every solver writes and the executive, checker and charts read.

A plan is data.  Solvers produce a `Schedule` (one option and four start times per brick);
`build_plan` turns it into a `Plan` with action ids, targets, partners and `after` lists;
`write_plan` / `read_plan` store it as JSON (standard library readable) or YAML.
The format is documented in docs/plan-format.md.
"""

from __future__ import annotations

import json
import math
import os
import re
import tempfile
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from planner.agent_config import AGENT_TYPES, ID_PATTERN
from planner.domain import ACTIONS
from planner.fields import (FILE_EXIT_CODE, MAX_PLAN_BYTES, InputError, Problem as FieldProblem,
                            Reader, check_values, join, read_document)
from planner.mission import COLOURS, Criteria, Mission, check_criteria
from planner.problem import Problem
from planner.wall import grip_offsets, pile_positions, pile_size

FORMAT = "mortar-plan/1"


@dataclass(frozen=True)
class BrickSchedule:
    option: int                                # index into the brick's options
    starts: tuple[float, float, float, float]  # GP, PU, GW, PD start times (s)


Schedule = dict[str, BrickSchedule]


@dataclass(frozen=True)
class Action:
    id: str
    agent: str
    action: str
    brick: str
    colour: str
    start_s: float
    end_s: float
    target: tuple[float, float, float]   # where this agent's gripping point goes (ENU m)
    yaw_deg: float
    partners: tuple[str, ...] = ()
    after: tuple[str, ...] = ()
    grip: int = 0                         # which grip point of the brick (joint bricks)
    zones: tuple[str, ...] = ()           # zone ids (planner/zones.py) the action occupies


@dataclass(frozen=True)
class Metrics:
    quality: float
    makespan_s: float
    cost: float
    objective: float
    planning_time_s: float
    q_max: float
    d_ref: float
    c_ref: float


@dataclass(frozen=True)
class Plan:
    mission_name: str
    mission_sha256: str
    solver: dict[str, Any]
    criteria: dict[str, float]
    metrics: Metrics
    agents: dict[str, dict[str, Any]]           # id -> {"type": ..., "actions": [Action, ...]}
    bricks: dict[str, dict[str, Any]] = field(default_factory=dict)
    format: str = FORMAT

    def actions(self) -> list[Action]:
        return [a for agent in self.agents.values() for a in agent["actions"]]

    def action_index(self) -> dict[str, Action]:
        return {a.id: a for a in self.actions()}


def action_id(agent: str, action: str, brick: str) -> str:
    return f"{agent}/{action}/{brick}"


def _r(x: float) -> float:
    return round(float(x), 3)


def pick_order(problem: Problem, schedule: Schedule, taken: dict | None = None,
               carried: frozenset = frozenset()) -> dict[str, int]:
    """Which pile position each brick is taken from: bricks of a colour in order of pickup,
    skipping positions already emptied (`taken`: colour -> indices, from a live state) and
    bricks already carried (they need no pick; given -1)."""
    out = {}
    by_colour: dict[str, list] = {}
    for b in problem.bricks:
        if b.id in carried:
            out[b.id] = -1
            continue
        s = schedule[b.id]
        by_colour.setdefault(b.colour, []).append((s.starts[1], b.order, b.id))
    for colour, items in by_colour.items():
        skip = set((taken or {}).get(colour, ()))
        free = (k for k in range(len(items) + len(skip)) if k not in skip)
        for (_t, _o, bid), k in zip(sorted(items), free):
            out[bid] = k
    return out


def _offset(point: tuple[float, float, float], heading_deg: float, along: float,
            ) -> tuple[float, float, float]:
    h = math.radians(heading_deg)
    return (point[0] + along * math.cos(h), point[1] + along * math.sin(h), point[2])


def build_plan(mission: Mission, problem: Problem, schedule: Schedule, solver: dict[str, Any],
               planning_time_s: float, state=None) -> Plan:
    """Turn a schedule into a plan with targets, partners and `after` dependencies.

    state: a planner.state.MissionState the plan continues from (pile positions already
    emptied are skipped; carried bricks need no pick)."""
    carried = frozenset(a.carrying for a in state.agents if a.carrying) if state else frozenset()
    picks = pick_order(problem, schedule, state.pile_taken if state else None, carried)
    piles = {c: pile_positions(mission, c, pile_size(mission, c))
             for c in {b.colour for b in problem.bricks}}

    per_agent: dict[str, list[tuple[float, int, int, str, str]]] = {a.id: [] for a in problem.agents}
    for b in problem.bricks:
        s = schedule[b.id]
        option = b.options[s.option]
        for k, action in enumerate(ACTIONS):
            for agent in option.agents:
                per_agent[agent].append((s.starts[k], b.order, k, b.id, agent))
    previous: dict[tuple[str, str, str], str | None] = {}
    for agent, items in per_agent.items():
        items.sort()
        last = None
        for _t, _o, k, bid, _a in items:
            previous[(agent, ACTIONS[k], bid)] = last
            last = action_id(agent, ACTIONS[k], bid)

    quality = cost = makespan = 0.0
    actions: dict[str, list[Action]] = {a.id: [] for a in problem.agents}
    bricks_out: dict[str, dict[str, Any]] = {}
    for b in problem.bricks:
        s = schedule[b.id]
        option = b.options[s.option]
        quality += option.quality
        cost += option.cost
        makespan = max(makespan, s.starts[3] + option.durations[3])
        pile = mission.piles[b.colour]
        pick = piles[b.colour][max(0, picks[b.id])]
        geometry = b.geometry
        offsets = grip_offsets(geometry.length, len(option.agents))
        bricks_out[b.id] = {"colour": b.colour, "agents": list(option.agents),
                            "pile_index": picks[b.id], "pick": [_r(v) for v in pick],
                            "slot": [_r(v) for v in geometry.centre], "yaw_deg": geometry.yaw_deg}
        held = {h.action: tuple(h.zones) for h in option.holds}
        for k, action in enumerate(ACTIONS):
            zones = held.get("PU" if action in ("GP", "PU") else "PD", ())
            after: set[str] = set()
            for agent in option.agents:
                prev = previous[(agent, action, b.id)]
                if prev:
                    after.add(prev)
            for p in problem.incoming(b.id):
                if p.to[1] != action:
                    continue
                src = problem.brick(p.frm[0])
                for agent in src.options[schedule[src.id].option].agents:
                    after.add(action_id(agent, p.frm[1], src.id))
            for g, agent in enumerate(option.agents):
                if action in ("GP", "PU"):
                    target, yaw = _offset(pick, pile.heading_deg, offsets[g]), pile.heading_deg
                else:
                    target, yaw = (_offset(geometry.centre, geometry.yaw_deg, offsets[g]),
                                   geometry.yaw_deg)
                actions[agent].append(Action(
                    id=action_id(agent, action, b.id), agent=agent, action=action, brick=b.id,
                    colour=b.colour, start_s=_r(s.starts[k]),
                    end_s=_r(s.starts[k] + option.durations[k]),
                    target=tuple(_r(v) for v in target), yaw_deg=_r(yaw),
                    partners=tuple(x for x in option.agents if x != agent),
                    after=tuple(sorted(after)), grip=g, zones=zones))
    for agent in actions:
        actions[agent].sort(key=lambda a: (a.start_s, a.end_s, problem.brick(a.brick).order,
                                           ACTIONS.index(a.action)))
    c = problem.criteria
    metrics = Metrics(quality=_r(quality), makespan_s=_r(makespan), cost=round(cost, 6),
                      objective=round(problem.score(quality, makespan, cost), 9),
                      planning_time_s=round(planning_time_s, 6), q_max=_r(problem.q_max),
                      d_ref=_r(problem.d_ref), c_ref=round(problem.c_ref, 6))
    types = {a.id: a.type for a in problem.agents}
    return Plan(problem.name, problem.mission_sha256, solver,
                {"alpha": c.alpha, "beta": c.beta, "gamma": c.gamma, "delta": c.delta},
                metrics, {a: {"type": types[a], "actions": actions[a]} for a in actions},
                bricks_out)


def plan_to_dict(plan: Plan) -> dict[str, Any]:
    return {
        "format": plan.format,
        "mission": {"name": plan.mission_name, "sha256": plan.mission_sha256},
        "solver": plan.solver,
        "criteria": plan.criteria,
        "metrics": asdict(plan.metrics),
        "agents": {aid: {"type": a["type"],
                         "actions": [_action_dict(x) for x in a["actions"]]}
                   for aid, a in plan.agents.items()},
        "bricks": plan.bricks,
    }


def _action_dict(a: Action) -> dict[str, Any]:
    d = asdict(a)
    d["target"] = list(a.target)
    d["partners"] = list(a.partners)
    d["after"] = list(a.after)
    d["zones"] = list(a.zones)
    if not a.zones:
        del d["zones"]
    return d


MAX_TIME_S = 1e6          # plan times beyond ~11 days are refused as nonsense
MAX_YAW_DEG = 720.0       # headings in degrees; more is a units mistake
HEX64 = re.compile(r"^[0-9a-f]{64}$")


def _read_action(x: Any, path: str, agent_id: str, problems: list[FieldProblem],
                 file: str) -> Action | None:
    r = Reader(x, path, problems, file)
    if not isinstance(x, dict):
        return None
    before = len(problems)
    aid = r.string("id", required=True)
    if r.has("id") and isinstance(r.data["id"], str) and not aid.strip():
        r.error("id", "must not be empty")
    agent = r.string("agent", agent_id)
    if agent != agent_id:
        r.error("agent", f"'{agent}', but the action is listed under agents.{agent_id}")
    kind = r.raw("action", required=True)
    if kind is not None and kind not in ACTIONS:
        r.error("action", f"unknown action {kind!r} (expected one of: {', '.join(ACTIONS)})")
    brick = r.string("brick", required=True)
    if r.has("brick") and isinstance(r.data["brick"], str) and not brick.strip():
        r.error("brick", "must not be empty")
    colour = r.string("colour", "")
    if colour and colour not in COLOURS:
        r.error("colour", f"unknown colour '{colour}' (expected one of: {', '.join(COLOURS)})")
    start = r.number("start_s", required=True, minimum=0.0, maximum=MAX_TIME_S)
    end = r.number("end_s", required=True, minimum=0.0, maximum=MAX_TIME_S)
    if start == start and end == end and end < start:
        r.error("end_s", f"ends at {end:g} s, before it starts at {start:g} s")
    target = r.vector("target", 3, required=True)
    yaw = r.number("yaw_deg", 0.0, minimum=-MAX_YAW_DEG, maximum=MAX_YAW_DEG)
    partners = r.strings("partners")
    if agent_id in partners:
        r.error("partners", f"an agent is not its own partner ({agent_id})")
    after = r.strings("after")
    grip = r.integer("grip", 0, minimum=0, maximum=3)
    zones = r.strings("zones")
    r.finish()
    if len(problems) > before:
        return None
    return Action(id=aid, agent=agent, action=str(kind), brick=brick, colour=colour,
                  start_s=start, end_s=end, target=target, yaw_deg=yaw,  # type: ignore[arg-type]
                  partners=partners, after=after, grip=grip, zones=zones)


def _read_bricks(r: Reader) -> dict[str, dict[str, Any]]:
    out = {}
    for bid, value, path in r.entries():
        b = Reader(value, path, r.problems, r.file)
        colour = b.string("colour", required=True)
        if colour and colour not in COLOURS:
            b.error("colour", f"unknown colour '{colour}' (expected one of: "
                              f"{', '.join(COLOURS)})")
        entry = {"colour": colour, "agents": list(b.strings("agents", required=True)),
                 # -1: carried when this plan version began (a re-plan): no pick left
                 "pile_index": b.integer("pile_index", 0, minimum=-1),
                 "pick": list(b.vector("pick", 3, required=True)),
                 "slot": list(b.vector("slot", 3, required=True)),
                 "yaw_deg": b.number("yaw_deg", 0.0, minimum=-MAX_YAW_DEG,
                                            maximum=MAX_YAW_DEG)}
        b.finish()
        out[bid] = entry
    return out


def parse_plan(d: Any, problems: list[FieldProblem], file: str = "") -> Plan | None:
    """Read a plan document field by field; every problem is appended with its path.

    Checks what the file alone can tell: types and ranges of every field, unknown keys,
    unknown actions, duplicate action ids, `after` entries and partners that name nothing in
    the plan.  What needs the mission (its sha256, team and bricks) is `mission_problems`."""
    before = len(problems)
    r = Reader(d, "", problems, file)
    fmt = r.raw("format", required=True)
    if r.has("format") and fmt != FORMAT:
        r.error("format", f"expected '{FORMAT}', got {fmt!r}")
    m = r.mapping("mission", required=True)
    name = m.string("name", required=True)
    sha = m.string("sha256", required=True)
    if sha and not HEX64.match(sha):
        m.error("sha256", "expected 64 hexadecimal digits (the mission file's sha256)")
    m.finish()

    s = r.mapping("solver", required=True)
    s.string("name", required=True)
    s.string("variant", "mortar")
    s.integer("seed", 0)
    solver = dict(s.data)                    # the engines' own settings and status: free-form

    c = r.mapping("criteria", required=True)
    criteria = {k: c.number(k, required=True, minimum=0.0, maximum=1.0)
                for k in ("alpha", "beta", "gamma", "delta")}
    c.finish()
    if all(v == v for v in criteria.values()):
        problems.extend(FieldProblem(p.path, p.message, file) for p in check_criteria(
            Criteria(**criteria), "criteria"))

    mr = r.mapping("metrics", required=True)
    metrics = Metrics(**{k: mr.number(k, required=True, minimum=None if k == "objective"
                                      else 0.0) for k in Metrics.__dataclass_fields__})
    mr.finish()

    agents: dict[str, dict[str, Any]] = {}
    where: dict[str, str] = {}                       # action id -> its path
    broken: set[str] = set()                         # ids of actions with problems
    located: list[tuple[Action, str]] = []
    ar = r.mapping("agents", required=True)
    if r.has("agents") and isinstance(r.data["agents"], dict) and not ar.data:
        r.error("agents", "the plan has no agents")
    for agent_id, value, path in ar.entries():
        if not ID_PATTERN.match(agent_id):
            ar.error(agent_id, f"'{agent_id}' is not a valid agent id (lower-case letters, "
                               "digits, '_'; starting with a letter)")
        e = Reader(value, path, problems, file)
        kind = e.string("type", required=True, choices=AGENT_TYPES)
        acts = []
        for i, x in enumerate(e.items("actions", required=True)):
            a = _read_action(x, join(join(path, "actions"), i), agent_id, problems, file)
            if a is None:
                if isinstance(x, dict) and isinstance(x.get("id"), str):
                    broken.add(x["id"])              # no cascade of "names no action"
                continue
            if a.id in where:
                problems.append(FieldProblem(join(join(join(path, "actions"), i), "id"),
                                             f"duplicate action id '{a.id}' (also "
                                             f"{where[a.id]})", file))
            else:
                where[a.id] = join(join(path, "actions"), i)
            located.append((a, join(join(path, "actions"), i)))
            acts.append(a)
        e.finish()
        agents[agent_id] = {"type": kind, "actions": acts}

    br = r.mapping("bricks")
    bricks = _read_bricks(br)
    r.finish()

    for a, path in located:
        for k, dep in enumerate(a.after):
            if dep not in where and dep not in broken:
                problems.append(FieldProblem(join(join(path, "after"), k),
                                             f"names no action of the plan ('{dep}')", file))
        for k, partner in enumerate(a.partners):
            if partner not in agents:
                problems.append(FieldProblem(join(join(path, "partners"), k),
                                             f"'{partner}' is no agent of the plan", file))
        if bricks and a.brick not in bricks:
            problems.append(FieldProblem(join(path, "brick"), f"brick '{a.brick}' is not "
                                         "listed in the plan's bricks", file))
    if len(problems) > before:
        return None
    return Plan(name, sha, solver, criteria, metrics, agents, bricks, FORMAT)


def action_paths(plan: Plan) -> dict[str, str]:
    """Action id -> its path in the plan file (agents.<id>.actions[i])."""
    return {a.id: f"agents.{aid}.actions[{i}]"
            for aid, entry in plan.agents.items() for i, a in enumerate(entry["actions"])}


def mission_problems(plan: Plan, mission: Mission, file: str = "") -> list[FieldProblem]:
    """What is wrong with a (well-formed) plan for this mission: made for another mission
    file (sha256), agents not in the mission's team or of another type, bricks not in its
    wall or of another colour.  Used by `mortar check`, `mortar run` and replanning."""
    from planner.wall import wall_bricks

    out: list[FieldProblem] = []
    if plan.mission_name != mission.name:
        out.append(FieldProblem("mission.name", f"the plan is for mission '{plan.mission_name}'"
                                f", {mission.path or 'the mission'} is '{mission.name}'", file))
    if plan.mission_sha256 != mission.sha256:
        out.append(FieldProblem("mission.sha256", f"the plan was made for a mission file with "
                                f"sha256 {plan.mission_sha256[:12]}…, "
                                f"{mission.path or 'this mission'} has {mission.sha256[:12]}…: "
                                "the mission was edited or is another one; plan it again", file))
    team = {a.id: a for a in mission.agents}
    colours = {b.id: b.colour for b in wall_bricks(mission)}
    for aid, entry in plan.agents.items():
        if aid not in team:
            out.append(FieldProblem(f"agents.{aid}", f"agent '{aid}' is not in the team of "
                                    f"mission {mission.name} ({', '.join(team)})", file))
        elif entry["type"] != team[aid].type:
            out.append(FieldProblem(f"agents.{aid}.type", f"'{entry['type']}', but {aid} is a "
                                    f"{team[aid].type} in mission {mission.name}", file))
        for i, a in enumerate(entry["actions"]):
            path = f"agents.{aid}.actions[{i}]"
            if a.brick not in colours:
                out.append(FieldProblem(join(path, "brick"), f"brick '{a.brick}' is not in the "
                                        f"wall of mission {mission.name} (bricks "
                                        f"{_span(colours)})", file))
            elif a.colour and a.colour != colours[a.brick]:
                out.append(FieldProblem(join(path, "colour"), f"'{a.colour}', but brick "
                                        f"{a.brick} of mission {mission.name} is "
                                        f"{colours[a.brick]}", file))
    for bid, b in plan.bricks.items():
        if bid not in colours:
            out.append(FieldProblem(f"bricks.{bid}", f"brick '{bid}' is not in the wall of "
                                    f"mission {mission.name} (bricks {_span(colours)})", file))
        elif b.get("colour") != colours[bid]:
            out.append(FieldProblem(f"bricks.{bid}.colour", f"'{b.get('colour')}', but brick "
                                    f"{bid} of mission {mission.name} is {colours[bid]}", file))
    return out


def _span(ids: dict[str, str]) -> str:
    names = list(ids)
    return f"{names[0]} … {names[-1]}" if len(names) > 2 else ", ".join(names) or "none"


def plan_from_dict(d: Any, source: str = "plan") -> Plan:
    """Read a plan document; raises InputError (exit code 2) listing every problem."""
    problems: list[FieldProblem] = []
    check_values(d, problems, source)
    plan = parse_plan(d, problems, source)
    if problems or plan is None:
        raise InputError(problems, FILE_EXIT_CODE)
    return plan


def write_plan(plan: Plan, path: str | Path) -> None:
    """Write JSON or YAML (by suffix) atomically: a failed write leaves no half file."""
    path = Path(path)
    data = plan_to_dict(plan)
    if path.suffix in (".yaml", ".yml"):
        import yaml
        text = yaml.safe_dump(data, sort_keys=False)
    else:
        text = json.dumps(data, indent=1) + "\n"
    write_atomic(path, text)


def write_atomic(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def read_plan(path: str | Path, mission: Mission | None = None) -> Plan:
    """Read and validate a plan file (JSON, or YAML by suffix) with every safeguard of
    planner.fields.load_document; with `mission`, also `mission_problems`.  Raises
    InputError (exit code 2) listing every problem."""
    path = Path(path)
    syntax = "yaml" if path.suffix.lower() in (".yaml", ".yml") else "json"
    plan = read_document(path, parse_plan, kind="plan", syntax=syntax,
                         max_bytes=MAX_PLAN_BYTES)
    if mission is not None:
        problems = mission_problems(plan, mission, str(path))
        if problems:
            raise InputError(problems, FILE_EXIT_CODE)
    return plan
