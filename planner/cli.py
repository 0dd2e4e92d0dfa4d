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
    p.set_defaults(handler=cmd_taems)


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
    structure = build_structure(mission)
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
