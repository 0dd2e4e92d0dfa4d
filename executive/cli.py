"""`mortar run PLAN --agents DIR` (fly a plan file on real vehicles) and `mortar demo
[MISSION]` (plan, start the SITL mock in-process, fly at speed-up, check the wall)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from planner.fields import InputError, Problem


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="fly a plan file on the vehicles named by agent configs",
                       description="Connect to every vehicle of the plan (agent configs), run "
                                   "preflight checks, fly the plan; on Ctrl-C or a fatal fault "
                                   "every vehicle holds, then lands.")
    p.add_argument("plan", metavar="PLAN", help="plan file (.json or .yaml)")
    p.add_argument("--agents", default=None, metavar="DIR",
                   help="directory of agent configs (default: the shipped configs/agents/)")
    p.add_argument("--mission", default=None, metavar="FILE",
                   help="mission file, for the geofence and brick sizes (default: found by "
                        "the plan's mission name in configs/missions/)")
    p.add_argument("-o", "--output", default="mortar-run", metavar="DIR",
                   help="where the log, summary and charts go (default: mortar-run/)")
    p.add_argument("--vehicle-clock", action="store_true",
                   help="run the plan clock at the vehicles' rate (from their time_boot_ms), "
                        "e.g. against a SITL running sped up")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    add_view_flags(p)
    p.add_argument("--no-replan", action="store_true",
                   help="no recovery: the first failure ends in the safe state (default: the "
                        "mission's recovery policy and re-plans with the plan's solver, when "
                        "the mission file is known)")
    p.set_defaults(handler=cmd_run)

    d = sub.add_parser("demo", help="plan a mission, fly it in the SITL mock, check the wall",
                       description="Plan the mission (default paper_mission1) with the gpgp "
                                   "solver, start the SITL mock in-process, fly the plan at "
                                   "speed-up, check the wall with the mock's world report, "
                                   "print the summary and write charts and log. Exits non-zero "
                                   "if the wall is not right.")
    d.add_argument("mission", nargs="?", default=None, metavar="MISSION",
                   help="mission file (default: the built-in paper_mission1)")
    d.add_argument("-o", "--output", default="mortar-demo", metavar="DIR",
                   help="output directory (default: mortar-demo/)")
    d.add_argument("--speedup", type=float, default=5.0,
                   help="simulated seconds per wall second (default 5)")
    d.add_argument("--flavour", choices=("px4", "ardupilot"), default=None,
                   help="autopilot flavour of every simulated vehicle (default: each agent "
                        "config's)")
    d.add_argument("--solver", default="gpgp", help="planner engine (default gpgp)")
    d.add_argument("--quiet", action="store_true", help="no progress lines")
    add_view_flags(d)
    from sitl_mock.cli import add_realism_args
    add_realism_args(d)
    d.add_argument("--model", default=None, choices=("chain", "zones"),
                   help="planning model: zones (default for the mortar variant) or chain "
                        "(the paper's; see mortar plan --help)")
    d.add_argument("--faults", default=None, metavar="FILE",
                   help="fault settings for the mock (the same YAML as `mortar sitl --faults`)")
    d.add_argument("--no-replan", action="store_true",
                   help="no recovery: the first failure ends in the safe state (as before)")
    d.add_argument("--distributed", action="store_true",
                   help="one `mortar agent` process per robot (Zenoh on loopback), each "
                        "planning with its peers and flying its own schedule (docs/distributed.md)")
    d.set_defaults(handler=cmd_demo)


def add_view_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--view", default=None, metavar="[HOST:]PORT",
                   help="serve a live web view of the run (map, wall, Gantt, events) on "
                        "HOST:PORT (host default 127.0.0.1; port 0 picks a free one); after "
                        "the run it keeps serving until Ctrl-C")
    p.add_argument("--view-linger", type=float, default=None, metavar="SECONDS",
                   help="with --view: after the run, serve this many seconds more, then exit "
                        "(default: until Ctrl-C)")


def _say(text: str) -> None:
    print(text, flush=True)


def load_agents(directory: Path) -> dict:
    from planner.agent_config import load_agent_config

    from planner.fields import FILE_EXIT_CODE

    problems: list[Problem] = []
    configs = {}
    if not directory.is_dir():
        raise InputError([Problem("", "not a directory of agent configs", str(directory))],
                         FILE_EXIT_CODE)
    files = sorted(directory.glob("*.yaml")) + sorted(directory.glob("*.yml"))
    if not files:
        raise InputError([Problem("", "no agent configs (*.yaml) here", str(directory))],
                         FILE_EXIT_CODE)
    for f in files:
        cfg = load_agent_config(f, problems)
        if cfg is None:
            continue
        if cfg.id in configs:
            problems.append(Problem("id", f"duplicate agent id '{cfg.id}' (also in "
                                          f"{configs[cfg.id].path})", str(f)))
        configs[cfg.id] = cfg
    if problems:
        raise InputError(problems, FILE_EXIT_CODE)
    return configs


def fence_of(mission):
    from executive.preflight import Fence

    a = mission.arena
    return Fence(a.x_min, a.x_max, a.y_min, a.y_max, a.ceiling)


def heights_of(mission) -> dict[str, float]:
    return {c: b.height for c, b in mission.bricks.items()}


def _find_mission(plan, given: str | None):
    from mortar.paths import MISSIONS
    from planner.mission import load_mission

    if given:
        return load_mission(given)
    candidate = MISSIONS / f"{plan.mission_name}.yaml"
    if candidate.exists():
        m = load_mission(candidate)
        if m.sha256 == plan.mission_sha256:
            return m
    return None


def refuse_unsafe(plan, mission, configs, file: str) -> bool:
    """Before any link opens: a plan for another mission is an input error (exit 2); an
    unsafe plan (executive/plan_safety.py) is refused with every reason.  True if refused."""
    from executive.plan_safety import plan_safety_problems
    from planner.fields import FILE_EXIT_CODE
    from planner.plan import mission_problems

    problems = mission_problems(plan, mission, file)
    if problems:
        raise InputError(problems, FILE_EXIT_CODE)
    unsafe = plan_safety_problems(plan, mission.arena, configs, file)
    for p in unsafe:
        print(f"error: unsafe plan: {p}", file=sys.stderr)
    if unsafe:
        print(f"error: not started — the plan is unsafe ({len(unsafe)} problem"
              f"{'s' if len(unsafe) != 1 else ''}); nothing was connected or armed",
              file=sys.stderr)
    return bool(unsafe)


def cmd_run(args: argparse.Namespace) -> int:
    from executive.clock import VehicleClock, WallClock
    from executive.mission_run import SPEDUP_LOSS_FLOOR_WALL_S, fly_plan
    from mortar.paths import AGENTS
    from planner.plan import read_plan

    plan = read_plan(args.plan)                   # exit 2 listing every problem of the file
    configs = load_agents(Path(args.agents) if args.agents else AGENTS)
    mission = _find_mission(plan, args.mission)
    if mission is None:
        _say("note: mission file not found or changed since planning: geofence check off, "
             "brick heights 0.2 m")
    elif refuse_unsafe(plan, mission, configs, args.plan):
        return 2
    clock = VehicleClock() if args.vehicle_clock else WallClock()
    replanner = None
    if mission is not None and not args.no_replan:
        from executive.replan import Replanner, options_of
        replanner = Replanner(mission, plan.solver.get("name", "gpgp"), options_of(plan),
                              out_dir=Path(args.output))
    view = _open_view(args, plan, mission)
    try:
        result = fly_plan(plan, configs, clock, Path(args.output),
                          fence_of(mission) if mission else None,
                          heights_of(mission) if mission else None, _say, not args.quiet,
                          loss_floor_wall_s=SPEDUP_LOSS_FLOOR_WALL_S if args.vehicle_clock else 0.0,
                          view=view, replanner=replanner, mission=mission,
                          recovery=mission.recovery if replanner else None)
        code = _print_run(result)
        if view is not None:
            view.linger(args.view_linger, _say)
        return code
    finally:
        if view is not None:
            view.close()


def _open_view(args: argparse.Namespace, plan, mission):
    if args.view is None:
        return None
    from executive.view.live import open_view
    from executive.view.state import scene_of_mission, scene_of_plan

    return open_view(args.view, scene_of_mission(mission) if mission else scene_of_plan(plan),
                     _say)


def _print_run(result) -> int:
    from executive.mission_run import print_summary

    if result.refused:
        print(f"error: not started — {result.refused}", file=sys.stderr)
        return 2
    print_summary(result.summary, _say, result.outcome)
    for name, path in result.files.items():
        _say(f"{name}: {path}")
    return 0 if result.ok else 1


def cmd_demo(args: argparse.Namespace) -> int:
    from executive.demo import run_demo
    from sitl_mock.cli import realism_from_args

    try:
        realism = realism_from_args(args)
    except ValueError as exc:
        print(f"error: realism: {exc}", file=sys.stderr)
        return 2
    if args.distributed:
        from executive.distributed_demo import cmd_demo_distributed
        return cmd_demo_distributed(args, realism, _say)
    return run_demo(args.mission, Path(args.output), speedup=args.speedup,
                    flavour=args.flavour, solver=args.solver, progress=not args.quiet,
                    say=_say, view=args.view, view_linger=args.view_linger, realism=realism,
                    faults_file=args.faults, replan=not args.no_replan, model=args.model)
