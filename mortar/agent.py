"""`mortar agent` (one robot's process) and `mortar plan-assemble` (its peers' schedules).

`mortar agent MISSION --agent configs/agents/uav1.yaml --plan-only -o DIR` opens a Zenoh
session, declares the agent's liveliness token, plans with its peers (the GPGP agent of
planner/gpgp/network.py) and writes DIR/<agent>.json.  Without --plan-only it then flies
its own schedule from the same process (executive/distributed_run.py): its own MAVLink
link, preflight, a start barrier with its peers, its runner around a Board replicated over
Zenoh, and a safe stop when a peer fails or vanishes.
`mortar plan-assemble MISSION DIR -o PLAN` joins the per-agent schedules into the plan
file `mortar check` judges.  See docs/distributed.md.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from planner.fields import InputError, Problem


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("agent", help="one robot's process: plan with its peers over Zenoh",
                       description="Run one team member's planning agent in its own process; "
                                   "peers meet over Zenoh under mortar/<mission-id>/. With "
                                   "--plan-only it plans with its peers and writes its own "
                                   "schedule to DIR/<agent>.json.")
    p.add_argument("mission", metavar="MISSION")
    p.add_argument("--agent", required=True, metavar="CONFIG",
                   help="this robot's agent config (e.g. configs/agents/uav1.yaml)")
    p.add_argument("--zenoh", metavar="CONFIG",
                   help="Zenoh JSON5 config file (TLS, user/password, endpoints), taken as "
                        "is; default: peer mode, no multicast scouting, lease 1 s, and without "
                        "--listen/--connect the loopback team: the k-th agent (sorted ids) "
                        "listens on tcp/127.0.0.1:7448+k and connects to those before it")
    p.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                   help="Zenoh endpoint to listen on, e.g. tcp/127.0.0.1:7448 (repeatable)")
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="Zenoh endpoint of a peer (repeatable)")
    p.add_argument("--scouting", action="store_true",
                   help="find peers by multicast scouting (default config only)")
    p.add_argument("--lease-ms", type=int, default=None, metavar="MS",
                   help="Zenoh transport lease (default config only; default 1000): a peer "
                        "silent this long is gone; a loaded machine that stalls a process "
                        "longer than this sees peers vanish")
    p.add_argument("--mission-id", metavar="ID",
                   help="keeps two teams on one network apart (default: the mission name)")
    p.add_argument("--plan-only", action="store_true",
                   help="plan and write this agent's schedule, then exit")
    p.add_argument("-o", "--output", metavar="DIR",
                   help="directory for <agent>.json (and, when flying, <agent>/execution.jsonl "
                        "and <agent>/result.json; default when flying: mortar-agent/)")
    p.add_argument("--url", metavar="URL",
                   help="this robot's MAVLink connection, instead of the agent config's")
    p.add_argument("--flavour", choices=("px4", "ardupilot"), default=None,
                   help="autopilot flavour, instead of the agent config's")
    p.add_argument("--clock-rate", type=float, default=1.0, metavar="R",
                   help="mission clock = Unix time x R; 1 in the field (robots' clocks "
                        "synchronised), a SITL's speed-up against a sped-up simulator")
    p.add_argument("--quiet", action="store_true", help="no progress lines while flying")
    p.add_argument("--no-replan", action="store_true",
                   help="a lost peer stops every robot (hold, then land) instead of the "
                        "survivors re-planning the rest among themselves")
    p.add_argument("--variant", default="mortar", choices=("mortar", "paper"))
    p.add_argument("--criteria", metavar="A,B,G", help="alpha,beta,gamma (sum 1)")
    p.add_argument("--delta", type=float, help="delta in [0.5, 1)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--param", action="append", default=[], metavar="KEY=VALUE",
                   help="gpgp tuning parameter (repeatable), as for mortar plan")
    p.add_argument("--join-s", type=float, default=30.0, metavar="S",
                   help="wait this long for the whole team (default 30)")
    p.add_argument("--retry-s", type=float, default=1.0, metavar="S",
                   help="re-send the current message after this long without news (default 1)")
    p.add_argument("--timeout-s", type=float, default=15.0, metavar="S",
                   help="give up after this long without news, naming the silent agent "
                        "(default 15)")
    p.set_defaults(handler=cmd_agent)

    p = sub.add_parser("plan-assemble", help="join per-agent schedules into one plan file",
                       description="Read the <agent>.json schedules `mortar agent --plan-only` "
                                   "wrote, check that they belong together, and write the "
                                   "plan file (checked by the plan checker first).")
    p.add_argument("mission", metavar="MISSION")
    p.add_argument("directory", metavar="DIR")
    p.add_argument("-o", "--output", required=True, metavar="PLAN")
    p.set_defaults(handler=cmd_assemble)


def _positive(args: argparse.Namespace) -> list[Problem]:
    return [Problem(flag, f"must be positive, got {value:g}")
            for flag, value in (("--join-s", args.join_s), ("--retry-s", args.retry_s),
                                ("--timeout-s", args.timeout_s)) if not value > 0]


def cmd_agent(args: argparse.Namespace) -> int:
    from planner.agent_config import load_agent_config
    from planner.cli import parse_criteria, parse_params
    from planner.mission import load_mission

    problems = _positive(args)
    if not args.output and args.plan_only:
        problems.append(Problem("-o", "--plan-only needs an output directory"))
    if args.lease_ms is not None and args.lease_ms <= 0:
        problems.append(Problem("--lease-ms", f"must be positive, got {args.lease_ms}"))
    if not args.clock_rate > 0:
        problems.append(Problem("--clock-rate", f"must be positive, got {args.clock_rate:g}"))
    args.output = args.output or "mortar-agent"
    if args.zenoh and not Path(args.zenoh).is_file():
        problems.append(Problem("", "Zenoh config file not found", args.zenoh))
    mission = load_mission(args.mission)
    config = load_agent_config(Path(args.agent), problems)
    team = [a.id for a in mission.agents]
    if config is not None and config.id not in team:
        problems.append(Problem("id", f"agent {config.id} is not in the team of "
                                      f"{mission.name} ({', '.join(team)})", args.agent))
    if config is not None and (args.url or args.flavour):
        from dataclasses import replace
        config = replace(config, url=args.url or config.url,
                         autopilot=args.flavour or config.autopilot)
    args.config = config
    mission_id = args.mission_id or mission.name
    from transport.zenoh_transport import check_name
    try:
        check_name("mission id", mission_id)
    except ValueError as exc:
        problems.append(Problem("--mission-id", str(exc)))
    crit = parse_criteria(args.criteria)
    params_in = parse_params(args.param)
    if problems:
        raise InputError(problems)
    if crit or args.delta is not None:
        mission = mission.with_criteria(*(crit or (None, None, None)), args.delta)
    return _run_agent(args, mission, config.id, mission_id, params_in)


def _run_agent(args, mission, agent_id: str, mission_id: str, params_in: dict) -> int:
    from planner.gpgp.network import NetParams, NetworkPlanningError, plan_agent, slot
    from planner.gpgp.params import GpgpParams
    from planner.problem import derive_problem
    from planner.solvers import model_of
    from transport.base import TransportError
    from transport.liveness import Liveness
    from transport.zenoh_transport import (ZenohSettings, ZenohTransport, lease_ms,
                                           loopback_endpoints, new_session_id, open_session,
                                           zenoh_config)

    try:
        params = GpgpParams.from_options(params_in)
    except (TypeError, ValueError) as exc:
        raise InputError([Problem("--param", str(exc))]) from None
    model = model_of(args.variant)        # zones for mortar, the paper's chain for paper
    problem = derive_problem(mission, model=model)
    team = tuple(a.id for a in problem.agents)
    listen, connect = tuple(args.listen), tuple(args.connect)
    if not (args.zenoh or listen or connect or args.scouting):
        listen, connect = loopback_endpoints(team, agent_id)
    settings = ZenohSettings(args.zenoh, listen, connect, args.scouting,
                             **({"lease_ms": args.lease_ms} if args.lease_ms else {}))
    try:
        lease = lease_ms(zenoh_config(settings))
        session = open_session(settings)
    except TransportError as exc:
        print(f"error: {agent_id}: {exc}", file=sys.stderr)
        return 1
    if lease > 3000:
        print(f"note: transport lease {lease} ms: a silent peer is noticed only after "
              f"{lease / 1000:g} s", file=sys.stderr)
    session_id = new_session_id()
    transport = liveness = None
    try:
        transport = ZenohTransport(session, mission_id, agent_id, team, "plan", session_id,
                                   slot=slot)
        liveness = Liveness(session, mission_id, agent_id, session_id)
        net = NetParams(join_s=args.join_s, retry_s=args.retry_s, timeout_s=args.timeout_s)
        out = plan_agent(problem, agent_id, transport, liveness, params, args.variant,
                         args.seed, net)
        transport.close()
        transport = None
        code = _report_plan(args, mission, agent_id, mission_id, params, lease, team, out)
        if code or args.plan_only:
            return code
        return _fly(args, mission, problem, agent_id, mission_id, session, liveness, out,
                    params)
    except (NetworkPlanningError, TransportError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    finally:
        for part in (liveness, transport):
            if part is not None:
                part.close()
        session.close()


def _fly(args, mission, problem, agent_id, mission_id, session, liveness, out, params) -> int:
    from executive.distributed_run import fly_agent, team_plan
    from planner.check import check_plan
    from planner.gpgp.params import GpgpParams

    params_set = {k: v for k, v in params.as_dict().items() if v != getattr(GpgpParams(), k)}
    plan = team_plan(mission, problem, out, {"name": "gpgp", "variant": args.variant,
                                             "seed": args.seed, "params": params_set})
    violations = check_plan(mission, plan)
    if violations:
        print(f"error: {agent_id}: the team plan violates the model: {violations[0]}",
              file=sys.stderr)
        return 1
    configs = {a.id: a for a in mission.agents}
    configs[agent_id] = args.config

    def say(text: str) -> None:
        print(text, flush=True)
    return fly_agent(mission, plan, agent_id, configs, session, liveness, mission_id,
                     out.session, out.sessions, args.clock_rate, Path(args.output), say,
                     args.join_s, not args.quiet,
                     None if args.no_replan else (problem, params, args.variant, args.seed))


def _report_plan(args, mission, agent_id, mission_id, params, lease, team, out) -> int:
    from planner.gpgp.assemble import AgentSchedule, write_schedule
    from planner.gpgp.params import GpgpParams
    from planner.solvers import model_of

    for why in out.refused:
        print(f"warning: {agent_id}: refused {why}", file=sys.stderr)
    params_set = {k: v for k, v in params.as_dict().items() if v != getattr(GpgpParams(), k)}
    record = AgentSchedule(
        agent_id, mission.name, mission.sha256,
        {"name": "gpgp", "variant": args.variant, "seed": args.seed, "params": params_set,
         "model": model_of(args.variant)},
        out.final, out.info, {"kind": "zenoh", "mission_id": mission_id, "session": out.session,
                              "lease_ms": lease, **out.transport},
        {"started_unix": out.started_unix, "finished_unix": out.finished_unix,
         "planning_s": round(out.planning_s, 6), "join_s": round(out.join_s, 6),
         "cpu_s": round(out.cpu_s, 6)})
    path = write_schedule(record, args.output)
    t = out.transport
    print(f"{agent_id}: planned {len(out.final)} tasks with {len(team) - 1} peers in "
          f"{out.planning_s:.2f} s ({t['sent']} messages, {t['bytes_sent']} bytes sent, "
          f"{t['retries']} retries) -> {path}")
    return 0


def cmd_assemble(args: argparse.Namespace) -> int:
    from planner.check import check_plan
    from planner.gpgp.assemble import assemble_plan, read_schedules
    from planner.mission import load_mission
    from planner.plan import write_plan

    mission = load_mission(args.mission)
    plan = assemble_plan(mission, read_schedules(args.directory))
    violations = check_plan(mission, plan)
    if violations:
        for v in violations:
            print(f"error: plan check: {v}", file=sys.stderr)
        print(f"the assembled plan violates the model ({len(violations)} problems); nothing "
              "written", file=sys.stderr)
        return 1
    write_plan(plan, args.output)
    m = plan.metrics
    print(f"{mission.name}: assembled {plan.solver.get('processes')} agent schedules: quality "
          f"{m.quality:g}/{m.q_max:g}, makespan {m.makespan_s:.1f} s, cost {m.cost:.1f}, "
          f"F = {m.objective:.4f} -> {args.output}")
    return 0
