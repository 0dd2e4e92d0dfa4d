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
import tempfile
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from planner.domain import ACTIONS
from planner.fields import InputError, Problem as FieldProblem
from planner.mission import Mission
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
        for k, action in enumerate(ACTIONS):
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
                    after=tuple(sorted(after)), grip=g))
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
    return d


def plan_from_dict(d: dict[str, Any], source: str = "plan") -> Plan:
    """Read a plan document; raises InputError naming the first broken field."""
    try:
        if d.get("format") != FORMAT:
            raise ValueError(f"format: expected '{FORMAT}', got {d.get('format')!r}")
        agents = {}
        for aid, a in d["agents"].items():
            acts = []
            for i, x in enumerate(a["actions"]):
                acts.append(Action(id=str(x["id"]), agent=str(x.get("agent", aid)),
                                   action=str(x["action"]), brick=str(x["brick"]),
                                   colour=str(x.get("colour", "")), start_s=float(x["start_s"]),
                                   end_s=float(x["end_s"]),
                                   target=tuple(float(v) for v in x["target"]),
                                   yaw_deg=float(x.get("yaw_deg", 0.0)),
                                   partners=tuple(x.get("partners", ())),
                                   after=tuple(x.get("after", ())), grip=int(x.get("grip", 0))))
            agents[aid] = {"type": a.get("type", ""), "actions": acts}
        m = d["metrics"]
        metrics = Metrics(**{k: float(m[k]) for k in Metrics.__dataclass_fields__})
        return Plan(d["mission"]["name"], d["mission"]["sha256"], dict(d.get("solver", {})),
                    dict(d["criteria"]), metrics, agents, dict(d.get("bricks", {})), d["format"])
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        what = exc.args[0] if isinstance(exc, KeyError) else exc
        raise InputError([FieldProblem("", f"not a valid plan: {what}", source)]) from None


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


def read_plan(path: str | Path) -> Plan:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError([FieldProblem("", f"cannot read plan: {exc.strerror}", str(path))]) from None
    try:
        if path.suffix in (".yaml", ".yml"):
            import yaml
            data = yaml.safe_load(text)
        else:
            data = json.loads(text)
    except Exception as exc:  # noqa: BLE001 - any parse error becomes one clear message
        raise InputError([FieldProblem("", f"cannot parse plan: {exc}", str(path))]) from None
    if not isinstance(data, dict):
        raise InputError([FieldProblem("", "not a valid plan: expected a mapping", str(path))])
    return plan_from_dict(data, str(path))
