"""Planning-side subcommands: validate, show, taems (and plan, check once solvers exist)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from planner.fields import InputError, Problem
from planner.mission import Mission, load_mission


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("validate", help="check mission files and the agent configs they name",
                       description="Validate mission files; every problem is listed with its "
                                   "path in the file. Exit 1 if any file has a problem.")
    p.add_argument("missions", nargs="+", metavar="MISSION")
    p.set_defaults(handler=cmd_validate)

    p = sub.add_parser("show", help="print a mission's bricks, options, relations and resources",
                       description="Print a readable table of a mission: bricks with their "
                                   "slots, every option with quality/duration/cost, the "
                                   "relations and the resources of its TÆMS structure.")
    p.add_argument("mission", nargs="?", metavar="MISSION",
                   help="mission file (default: the built-in paper_mission1)")
    p.set_defaults(handler=cmd_show)

    p = sub.add_parser("taems", help="write a mission's TÆMS task structure",
                       description="Write the TÆMS structure of a mission as classic TÆMS "
                                   "text (.taems) or YAML (.yaml).")
    p.add_argument("mission", metavar="MISSION")
    p.add_argument("-o", "--output", required=True, metavar="FILE",
                   help="output file: .taems (classic text) or .yaml")
    p.add_argument("--model", default="zones", choices=("zones", "chain"),
                   help="zones (mortar: conflict zones as resources, default) or chain (the paper's)")
    p.set_defaults(handler=cmd_taems)

    p = sub.add_parser("plan", help="plan a mission into per-agent schedules (a plan file)",
                       description="Plan a mission with one solver and write the plan file "
                                   "(JSON, or YAML by suffix). The plan is checked by the "
                                   "independent plan checker before it is written.")
    p.add_argument("mission", nargs="?", metavar="MISSION",
                   help="mission file (default: the built-in paper_mission1)")
    p.add_argument("-o", "--output", metavar="PLAN", help="plan file to write (.json or .yaml)")
    p.add_argument("--solver", default="gpgp", choices=("gpgp", "exact", "auction"))
    p.add_argument("--variant", default="mortar", choices=("mortar", "paper"),
                   help="mortar: our improvements (default); paper: as published")
    p.add_argument("--model", default=None, choices=("chain", "zones"),
                   help="zones: piles and wall sections one robot at a time, the rest in "
                        "parallel (docs/mission-format.md, conflict zones; the default of the "
                        "mortar variant); chain: every pickup waits for the previous one (the "
                        "paper's model, the default of --variant paper)")
    p.add_argument("--criteria", metavar="A,B,G", help="alpha,beta,gamma (sum 1)")
    p.add_argument("--delta", type=float, help="delta in [0.5, 1)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--time-limit", type=float, metavar="S",
                   help="exact: CP-SAT time limit; heuristics: improvement budget")
    p.add_argument("--param", action="append", default=[], metavar="KEY=VALUE",
                   help="solver tuning parameter (repeatable)")
    p.add_argument("--json", action="store_true", help="print the metrics as JSON on stdout")
    p.add_argument("--trace", action="store_true",
                   help="gpgp: print the agents' message log, one line per message (on stderr "
                        "with --json)")
    p.add_argument("--trace-file", metavar="FILE",
                   help="gpgp: write the full message log (.jsonl: JSON lines, else one JSON list)")
    p.add_argument("--gantt", metavar="FILE", help="write a Gantt chart (.png or .svg)")
    p.add_argument("--from-state", metavar="STATE", dest="from_state",
                   help="plan the rest of the mission from a live state file (the executive's "
                        "state-N.json; docs/state-format.md): placed bricks stay, agents out are "
                        "left out, unreachable slots are listed")
    p.set_defaults(handler=cmd_plan)

    p = sub.add_parser("check", help="check a plan file against its mission",
                       description="Independently check a plan against the mission's model: "
                                   "options, durations, order, carry slot, enables, joint "
                                   "actions, after lists, targets and metrics. Exit 1 listing "
                                   "each violation; exit 2 if the plan file itself is broken "
                                   "or made for another mission.")
    p.add_argument("mission", metavar="MISSION")
    p.add_argument("plan", metavar="PLAN")
    p.set_defaults(handler=cmd_check)

    p = sub.add_parser("gantt", help="draw the Gantt chart of a plan file",
                       description="Draw a plan as a Gantt chart: one row per agent, GP blue, "
                                   "PU red, GW yellow, PD green, dashed arrows for the enables "
                                   "relations that shaped the schedule.")
    p.add_argument("plan", metavar="PLAN")
    p.add_argument("-o", "--output", required=True, metavar="FILE", help=".png or .svg")
    p.set_defaults(handler=cmd_gantt)


def default_mission_path(path: str | None) -> Path:
    from mortar.paths import DEFAULT_MISSION
    return Path(path) if path else DEFAULT_MISSION


def cmd_validate(args: argparse.Namespace) -> int:
    problems: list[Problem] = []
    for path in args.missions:
        try:
            m = load_mission(path)
            print(f"ok: {path} ({m.name}: {sum(len(l) for l in m.wall.layers)} bricks, "
                  f"{len(m.agents)} agents)")
        except InputError as exc:
            problems.extend(exc.problems)
    if problems:
        raise InputError(problems)
    return 0


def _fmt(x: float) -> str:
    return f"{x:.2f}"


def describe(mission: Mission) -> str:
    """A readable text table of a mission's model."""
    from planner.domain import build_structure
    from planner.problem import derive_problem

    structure = build_structure(mission)
    problem = derive_problem(mission, structure)
    c = mission.criteria
    lines = [f"mission {mission.name}: {len(problem.bricks)} bricks, "
             f"{len(mission.agents)} agents ({', '.join(f'{a.id}:{a.type}' for a in mission.agents)})",
             f"criteria alpha={c.alpha:g} beta={c.beta:g} gamma={c.gamma:g} delta={c.delta:g}; "
             f"Q_max={problem.q_max:.2f} D_ref={problem.d_ref:.1f}s C_ref={problem.c_ref:.2f}",
             "",
             f"{'brick':<7}{'colour':<8}{'slot x,y,z (m)':<22}{'rests on':<16}"
             f"{'option':<14}{'Q':>6}{'D (s)':>9}{'C':>9}   GP/PU/GW/PD (s)"]
    for b in problem.bricks:
        g = b.geometry
        slot = f"{g.centre[0]:.2f},{g.centre[1]:.2f},{g.centre[2]:.2f}"
        rests = ",".join(g.supports) or "ground"
        for i, o in enumerate(b.options):
            head = (f"{b.id:<7}{b.colour:<8}{slot:<22}{rests:<16}" if i == 0 else " " * 53)
            lines.append(f"{head}{'+'.join(o.agents):<14}{o.quality:>6.2f}{o.duration:>9.1f}"
                         f"{o.cost:>9.2f}   " + "/".join(f"{d:.1f}" for d in o.durations))
    lines.append("")
    lines.append(f"relations ({len(structure.relations)} enables in the TÆMS structure, "
                 f"{len(problem.precedences)} between brick actions):")
    for p in problem.precedences:
        lines.append(f"  {p.kind:<8} {p.frm[1]}({p.frm[0]}) -> {p.to[1]}({p.to[0]})")
    lines.append("")
    lines.append("resources:")
    for r in structure.resources.values():
        users = sum(1 for link in structure.resource_links
                    if link.to == r.label and link.kind == "consumes")
        lines.append(f"  {r.label:<12} {r.kind}, state {r.state:g}, limits {r.depleted_at:g}.."
                     f"{r.overloaded_at:g}; consumed by {users} GP methods, restored by PD")
    return "\n".join(lines)


def cmd_show(args: argparse.Namespace) -> int:
    print(describe(load_mission(default_mission_path(args.mission))))
    return 0


def cmd_taems(args: argparse.Namespace) -> int:
    from planner.domain import build_structure
    from planner.plan import write_atomic
    from planner.taems import text as taems_text, yaml_io

    mission = load_mission(args.mission)
    structure = build_structure(mission, getattr(args, "model", "zones"))
    out = Path(args.output)
    if out.suffix in (".yaml", ".yml"):
        body = yaml_io.dumps(structure)
    elif out.suffix == ".taems":
        body = taems_text.dumps(structure)
    else:
        raise InputError([Problem("", f"unknown output type '{out.suffix}' (use .taems or .yaml)",
                                  str(out))])
    write_atomic(out, body)
    print(f"wrote {out} ({len(structure.tasks)} tasks, {len(structure.methods)} methods, "
          f"{len(structure.relations)} relations)", file=sys.stderr)
    return 0


def parse_criteria(text: str | None) -> tuple[float, float, float] | None:
    if text is None:
        return None
    try:
        values = tuple(float(x) for x in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 3:
        raise InputError([Problem("--criteria", f"expected three numbers alpha,beta,gamma, "
                                                f"got '{text}'")])
    return values  # type: ignore[return-value]


def parse_params(items: list[str]) -> dict:
    import yaml

    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise InputError([Problem("--param", f"expected KEY=VALUE, got '{item}'")])
        out[key.strip()] = yaml.safe_load(value)
    return out


def cmd_plan(args: argparse.Namespace) -> int:
    import json

    from planner.check import check_plan
    from planner.plan import plan_to_dict, write_plan
    from planner.solvers import SolveOptions, SolverError, plan_mission

    mission = load_mission(default_mission_path(args.mission))
    crit = parse_criteria(args.criteria)
    if crit or args.delta is not None:
        mission = mission.with_criteria(*(crit or (None, None, None)), args.delta)
    options = SolveOptions(variant=args.variant, seed=args.seed, time_limit_s=args.time_limit,
                           params=parse_params(args.param), trace=bool(args.trace or args.trace_file),
                           model=args.model)
    state = None
    if args.from_state:
        from planner.state import check_state, read_state

        try:
            state = read_state(args.from_state)
            problems = check_state(mission, state, args.from_state)
        except InputError as exc:
            problems = exc.problems
        if problems:                 # a broken state file is a usage error: exit 2
            for problem in problems:
                print(f"error: {problem}", file=sys.stderr)
            print(f"{len(problems)} problem(s) in the state file; nothing planned",
                  file=sys.stderr)
            return 2
    try:
        plan, result = plan_mission(mission, args.solver, options, state=state)
    except SolverError as exc:
        print(f"error: {args.solver}: {exc}", file=sys.stderr)
        return 1
    if (args.trace or args.trace_file) and result.trace is not None:
        from planner.gpgp.trace import format_line, write_log
        if args.trace:
            out = sys.stderr if args.json else sys.stdout
            for msg in result.trace:
                print(format_line(msg), file=out)
        if args.trace_file:
            write_log(result.trace, args.trace_file)
            print(f"wrote {len(result.trace)} messages to {args.trace_file}", file=sys.stderr)
    elif args.trace or args.trace_file:
        print(f"note: the {args.solver} solver keeps no message log", file=sys.stderr)
    violations = check_plan(mission, plan, state)
    if violations:
        for v in violations:
            print(f"error: plan check: {v}", file=sys.stderr)
        print(f"the {args.solver} plan violates the model ({len(violations)} problems); "
              "nothing written", file=sys.stderr)
        return 1
    if args.output:
        write_plan(plan, args.output)
    if args.gantt:
        from planner.gantt import draw_gantt
        draw_gantt(plan, args.gantt, mission=mission)
    m = plan.metrics
    if args.json:
        print(json.dumps({"solver": plan.solver, **plan_to_dict(plan)["metrics"]}))
    else:
        print(f"{mission.name}: {args.solver} ({args.variant}) quality {m.quality:g}/{m.q_max:g}, "
              f"makespan {m.makespan_s:.1f} s, cost {m.cost:.1f}, F = {m.objective:.4f}, "
              f"planned in {m.planning_time_s * 1000:.1f} ms"
              + (f" -> {args.output}" if args.output else ""))
        if state is not None:
            info = plan.solver["from_state"]
            print(f"from state at t = {state.t_s:.1f} s (plan version {info['plan_version']}): "
                  f"{len(info['placed'])} placed, {len(plan.bricks)} to build, "
                  f"{len(info['dropped'])} out of reach")
            for brick, why in sorted(info["dropped"].items()):
                print(f"  out of reach: {brick}: {why}")
        status = plan.solver.get("status")
        if status and not plan.solver.get("proven_optimal", True):
            print(f"note: {args.solver} stopped at its time limit ({status}); the plan is the best "
                  "found, not proven optimal", file=sys.stderr)
    return 0


def cmd_check(args: argparse.Namespace) -> int:
    from planner.check import check_plan
    from planner.plan import read_plan

    mission = load_mission(args.mission)
    plan = read_plan(args.plan, mission)          # exit 2 listing every problem of the file
    violations = check_plan(mission, plan)
    for v in violations:
        print(f"violation: {v}")
    if violations:
        print(f"{len(violations)} violation{'s' if len(violations) != 1 else ''} in {args.plan}",
              file=sys.stderr)
        return 1
    n = sum(len(a["actions"]) for a in plan.agents.values())
    print(f"ok: {args.plan} is a valid plan for {mission.name} ({n} actions, "
          f"F = {plan.metrics.objective:.4f})")
    return 0


def cmd_gantt(args: argparse.Namespace) -> int:
    from planner.gantt import draw_gantt
    from planner.plan import read_plan

    draw_gantt(read_plan(args.plan), args.output)
    print(f"wrote {args.output}", file=sys.stderr)
    return 0
