"""The gpgp engine: one planning agent per team member, run over a transport to a plan.

`solve(problem, options)` cuts each agent's subjective view out of the flat problem,
starts the agents on the in-process transport, delivers messages until the team falls
silent, and assembles the agents' final schedules.  It then re-times the allocation with
the shared Evaluator and insists that the agents' schedules are exactly that earliest-
start schedule (a protocol bug would surface here, not in a plan).
"""

from __future__ import annotations

from types import SimpleNamespace

from planner.gpgp.agent import PlanningAgent, ProtocolError
from planner.gpgp.params import GpgpParams
from planner.gpgp.transport import InProcessTransport, TransportError
from planner.gpgp.view import subjective_view
from planner.plan import BrickSchedule
from planner.problem import ModelError, Problem
from planner.solvers import SolveOptions, SolveResult, SolverError
from planner.timing import Evaluator

VARIANTS = ("mortar", "paper")
SUPPORTS_ZONES = True              # the Evaluator and the local scheduler honour zone holds
TIME_TOL = 1e-6


def solve(problem: Problem, options: SolveOptions) -> SolveResult:
    if options.variant not in VARIANTS:
        raise SolverError(f"gpgp: unknown variant '{options.variant}' "
                          f"(expected {' or '.join(VARIANTS)})")
    try:
        params = GpgpParams.from_options(options.params)
    except (TypeError, ValueError) as exc:
        raise SolverError(f"gpgp: {exc}") from None
    try:
        evaluator = Evaluator(problem)
    except ModelError as exc:
        raise SolverError(f"gpgp: {exc}") from None
    transport = InProcessTransport(wire=params.wire, keep_log=options.trace,
                                   max_steps=params.max_steps)
    agents = [PlanningAgent(subjective_view(problem, a.id), transport, params,
                            options.variant, options.seed) for a in problem.agents]
    try:
        for agent in agents:
            agent.start()
        transport.run()
    except (ProtocolError, TransportError) as exc:
        raise SolverError(f"gpgp: {exc}") from None
    stuck = [a for a in agents if a.phase != "done"]
    if stuck:
        raise SolverError("gpgp: the agents fell silent before finishing: " + "; ".join(
            f"{a.id} in phase {a.phase} waits for {a.waiting_for()}" for a in stuck))
    schedule, choice = _assemble(problem, agents)
    order = _order(problem, agents)
    _verify(problem, evaluator, schedule, choice, order)
    lead = agents[0]
    info = {
        "protocol": "discovery, assessments, complex and simple redundancy"
                    + (", trade" if lead.trade else "") + ", commitments",
        "r2": lead.r2_mode,
        "delta": lead.delta,
        "messages": transport.sent,
        "deliveries": transport.deliveries,
        "messages_by_phase": dict(transport.by_phase),
        "commit_rounds": lead.stats["commit_rounds"],
        "trade_rounds": lead.stats["trade_rounds"],
        "trade_accepted": lead.stats["trade_accepted"],
        "trade_restarts": lead.stats["restarts"],
        "objective": round(evaluator.score(choice, order), 12),
    }
    if params.wire:
        info["bytes"] = transport.bytes          # JSON of every message, as a network carries it
    if order is not None:          # the zone model's priority order the agents agreed on
        info["priority_order"] = [problem.bricks[k].id for k in order]
    if params.as_dict() != GpgpParams().as_dict():
        info["params"] = {k: v for k, v in params.as_dict().items()
                          if v != getattr(GpgpParams(), k)}
    return SolveResult(schedule, info, transport.log if options.trace else None)


def schedule_from_finals(problem: Problem, finals: dict[str, tuple],
                         priority: list[str] | None = None):
    """The verified schedule (and option choice) from each agent's final schedule, e.g. the
    ones agents in separate processes wrote, under the brick priority order they agreed on
    (zone model; brick ids); SolverError if they do not form the plan."""
    evaluator = Evaluator(problem)
    agents = [SimpleNamespace(id=a, final=tasks) for a, tasks in sorted(finals.items())]
    schedule, choice = _assemble(problem, agents)
    order = None
    if priority is not None:
        index = {b.id: k for k, b in enumerate(problem.bricks)}
        if sorted(priority) != sorted(index):
            raise SolverError("gpgp: the agents' priority order does not list every brick once")
        order = [index[b] for b in priority]
    _verify(problem, evaluator, schedule, choice, order)
    return schedule, choice, round(evaluator.score(choice, order), 12)


def _assemble(problem: Problem, agents: list[PlanningAgent]):
    per_brick: dict[str, dict[str, tuple]] = {}
    for agent in agents:
        for task in agent.final or ():
            per_brick.setdefault(task.brick, {})[agent.id] = (tuple(task.agents),
                                                              tuple(task.starts))
    schedule = {}
    choice = []
    for b in problem.bricks:
        got = per_brick.get(b.id)
        if not got:
            raise SolverError(f"gpgp: no agent scheduled brick {b.id}")
        values = set(got.values())
        if len(values) != 1:
            raise SolverError(f"gpgp: the carriers of {b.id} disagree on its schedule: {got}")
        carriers, starts = values.pop()
        if set(got) != set(carriers):
            raise SolverError(f"gpgp: {b.id} is scheduled by {sorted(got)} but allocated to "
                              f"{'+'.join(carriers)}")
        option = next((k for k, o in enumerate(b.options) if tuple(o.agents) == carriers), None)
        if option is None:
            raise SolverError(f"gpgp: {b.id} allocated to {'+'.join(carriers)}, not an option")
        choice.append(option)
        schedule[b.id] = BrickSchedule(option, tuple(round(s, 3) for s in starts))
    return schedule, choice


def _order(problem: Problem, agents: list[PlanningAgent]) -> list[int] | None:
    """The agents' common priority order (zone model; they must agree on it)."""
    orders = {tuple(a.order) if a.order is not None else None for a in agents}
    if len(orders) != 1:
        raise SolverError("gpgp: internal error: the agents disagree on the brick order")
    order = orders.pop()
    return list(order) if order is not None else None


def _verify(problem: Problem, evaluator: Evaluator, schedule, choice, order=None) -> None:
    timeline = evaluator.timeline(choice, order)
    for k, b in enumerate(problem.bricks):
        for a, (x, y) in enumerate(zip(schedule[b.id].starts, timeline.starts[k])):
            if abs(x - y) > 1e-3 + TIME_TOL:
                raise SolverError(f"gpgp: internal error: agents start action {a} of {b.id} at "
                                  f"{x:.3f} s, the earliest-start schedule says {y:.3f} s")
