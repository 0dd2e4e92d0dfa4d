"""Per-agent schedule files, and the plan file assembled from them.

Each `mortar agent --plan-only` process writes `<agent>.json`: its final schedule (the
tasks it takes part in, with their start times), the mission's hash, the solver settings,
what the protocol and the transport counted and how long it took.  `assemble_plan` reads
one directory of them, checks that they belong together (one mission, one seed, variant
and parameters, every team member exactly once) and builds the same plan file the
in-process engine writes, verified against the earliest-start schedule.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from planner.fields import InputError, Problem as FieldProblem, Reader
from planner.gpgp.messages import ScheduledTask
from planner.mission import Mission
from planner.plan import Plan, build_plan, write_atomic
from planner.problem import Problem, derive_problem
from planner.solvers import SolverError

FORMAT = "mortar-agent-schedule/1"


@dataclass(frozen=True)
class AgentSchedule:
    agent: str
    mission_name: str
    mission_sha256: str
    solver: dict[str, Any]          # name, variant, seed, params
    tasks: tuple[ScheduledTask, ...]
    info: dict[str, Any]            # protocol counters of this agent
    transport: dict[str, Any]       # message counters of this agent
    timing: dict[str, float]        # started_unix, finished_unix, planning_s, join_s, cpu_s


def schedule_to_dict(s: AgentSchedule) -> dict[str, Any]:
    return {"format": FORMAT, "agent": s.agent,
            "mission": {"name": s.mission_name, "sha256": s.mission_sha256},
            "solver": s.solver,
            "tasks": [{"brick": t.brick, "agents": list(t.agents), "starts": list(t.starts)}
                      for t in s.tasks],
            "info": s.info, "transport": s.transport, "timing": s.timing}


def write_schedule(s: AgentSchedule, directory: str | Path) -> Path:
    path = Path(directory) / f"{s.agent}.json"
    write_atomic(path, json.dumps(schedule_to_dict(s), indent=1) + "\n")
    return path


def read_schedule(path: Path, problems: list[FieldProblem]) -> AgentSchedule | None:
    file = str(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        problems.append(FieldProblem("", f"cannot read file: {exc.strerror}", file))
        return None
    except json.JSONDecodeError as exc:
        problems.append(FieldProblem("", f"not JSON: line {exc.lineno}: {exc.msg}", file))
        return None
    before = len(problems)
    r = Reader(data, "", problems, file)
    if r.string("format", required=True) != FORMAT and len(problems) == before:
        r.error("format", f"expected '{FORMAT}'")
    agent = r.string("agent", required=True)
    m = r.mapping("mission", required=True)
    name, sha = m.string("name", required=True), m.string("sha256", required=True)
    m.finish()
    solver = r.raw("solver", required=True)
    if not isinstance(solver, dict):
        r.error("solver", "expected a mapping")
        solver = {}
    tasks = []
    for k, t in enumerate(r.items("tasks", required=True)):
        tr = Reader(t, f"tasks[{k}]", problems, file)
        brick = tr.string("brick", required=True)
        agents = tr.items("agents", required=True)
        starts = tr.items("starts", required=True)
        tr.finish()
        if not all(isinstance(a, str) for a in agents):
            tr.error("agents", "expected a list of agent ids")
        if len(starts) != 4 or not all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                       for x in starts):
            tr.error("starts", "expected four start times (GP, PU, GW, PD)")
            continue
        tasks.append(ScheduledTask(brick, tuple(map(str, agents)), tuple(float(x) for x in starts)))
    extra = {key: r.raw(key, {}) for key in ("info", "transport", "timing")}
    r.finish()
    if len(problems) != before:
        return None
    return AgentSchedule(agent, name, sha, dict(solver), tuple(tasks),
                         *(dict(v) if isinstance(v, dict) else {} for v in extra.values()))


def read_schedules(directory: str | Path) -> list[AgentSchedule]:
    directory = Path(directory)
    if not directory.is_dir():
        raise InputError([FieldProblem("", "not a directory of agent schedules", str(directory))])
    problems: list[FieldProblem] = []
    out = [s for p in sorted(directory.glob("*.json")) if (s := read_schedule(p, problems))]
    if problems:
        raise InputError(problems)
    if not out:
        raise InputError([FieldProblem("", "no agent schedule (*.json) in the directory",
                                       str(directory))])
    return out


def _settings(s: AgentSchedule) -> dict[str, Any]:
    return {k: s.solver.get(k) for k in ("name", "variant", "seed", "params")}


def assemble_plan(mission: Mission, schedules: list[AgentSchedule],
                  problem: Problem | None = None) -> Plan:
    """The plan file the agents' schedules form; InputError naming every mismatch."""
    from planner.gpgp.solver import schedule_from_finals

    from planner.solvers import model_of

    lead_variant = next((s.solver.get("variant") for s in schedules), "mortar") or "mortar"
    # the model the agents planned under (schedules of before it was recorded: the chain,
    # which the agents planned under then as now)
    lead_model = next((s.solver.get("model") for s in schedules), None) or "chain"
    problem = problem or derive_problem(mission, model=model_of(lead_variant, lead_model))
    team = sorted(a.id for a in problem.agents)
    problems: list[FieldProblem] = []
    by_agent: dict[str, AgentSchedule] = {}
    for s in schedules:
        where = f"{s.agent}.json"
        if s.mission_sha256 != mission.sha256:
            problems.append(FieldProblem("mission.sha256", f"written for another mission file "
                                         f"({s.mission_name}), not {mission.path}", where))
        if s.agent in by_agent:
            problems.append(FieldProblem("agent", f"{s.agent} has two schedules", where))
        by_agent[s.agent] = s
    missing = [a for a in team if a not in by_agent]
    strangers = sorted(set(by_agent) - set(team))
    if missing:
        problems.append(FieldProblem("", f"no schedule from {', '.join(missing)}"))
    if strangers:
        problems.append(FieldProblem("", f"schedules from agents outside the team: "
                                         f"{', '.join(strangers)}"))
    lead = by_agent.get(team[0]) or schedules[0]
    for s in schedules:
        if _settings(s) != _settings(lead):
            problems.append(FieldProblem("solver", f"planned with {_settings(s)}, but "
                                         f"{lead.agent} with {_settings(lead)}", f"{s.agent}.json"))
    orders = {tuple(s.info.get("priority_order") or ()) for s in schedules}
    if len(orders) > 1:
        problems.append(FieldProblem("info.priority_order", "the agents' schedules were made "
                                     "under different brick priority orders"))
    if problems:
        raise InputError(problems)
    priority = list(orders.pop()) or None
    try:
        schedule, _choice, objective = schedule_from_finals(
            problem, {a: s.tasks for a, s in by_agent.items()}, priority)
    except SolverError as exc:
        raise InputError([FieldProblem("", f"the agents' schedules do not form a plan: {exc}")]) \
            from None
    started = min(s.timing.get("started_unix", 0.0) for s in schedules)
    finished = max(s.timing.get("finished_unix", 0.0) for s in schedules)
    sent = sum(int(s.transport.get("sent", 0)) for s in schedules)
    solver = {**{k: v for k, v in _settings(lead).items() if v not in (None, {})},
              "model": problem.model, **lead.info, "transport": "zenoh", "processes": len(schedules),
              "messages": sent,
              "bytes": sum(int(s.transport.get("bytes_sent", 0)) for s in schedules),
              "retries": sum(int(s.transport.get("retries", 0)) for s in schedules),
              "objective": objective}
    return build_plan(mission, problem, schedule, solver, max(0.0, finished - started))
