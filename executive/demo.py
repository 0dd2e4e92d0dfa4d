"""`mortar demo`: plan a mission, start the SITL mock in-process, fly the plan at speed-up
against the mock's clock, check the wall with the mock's world report, write everything."""

from __future__ import annotations

import json
import time
from dataclasses import replace
from pathlib import Path
from typing import Callable

from executive.cli import fence_of, heights_of
from executive.mission_run import RunResult, fly_plan, print_summary

LOSS_FLOOR_WALL_S = 0.5    # link loss: 3 s of sim time, but at least this much wall time


def plan_for(mission, solver: str, say: Callable[[str], None]):
    from planner.check import check_plan
    from planner.solvers import SolveOptions, plan_mission

    plan, _ = plan_mission(mission, solver, SolveOptions())
    problems = check_plan(mission, plan)
    if problems:
        raise RuntimeError(f"the {solver} plan violates the model: {problems[0]}")
    m = plan.metrics
    say(f"planned {mission.name} with {solver}: makespan {m.makespan_s:.1f} s, quality "
        f"{m.quality:g}/{m.q_max:g}, {len(plan.bricks)} bricks, in "
        f"{m.planning_time_s * 1000:.0f} ms")
    return plan


def fly_in_mock(mission, plan, out_dir: Path | None, speedup: float = 5.0,
                flavour: str | None = None, faults=None, progress: bool = True,
                say: Callable[[str], None] = print, configs: dict | None = None,
                unreachable: tuple[str, ...] = (), timings=None) -> RunResult:
    """Fly `plan` in a fresh in-process Simulation of `mission`; returns the run result.

    The simulated vehicles take free UDP ports (so runs never collide with anything else on
    the machine) and the executive's configs are pointed at them.  configs: the executive's
    agent configs (default: the mission's); unreachable: agents whose link is pointed at a
    port nobody answers on (a vehicle that is off); timings: the mock's arm cycles and
    locate phase (sitl_mock.timings.Timings; default the mission's timing)."""
    from sitl_mock import Simulation
    from sitl_mock.link import unused_udp_port

    configs = dict(configs or {a.id: a for a in mission.agents})
    if flavour:
        configs = {k: replace(c, autopilot=flavour) for k, c in configs.items()}
    sim = Simulation.from_mission(mission, speedup=speedup, flavour=flavour, faults=faults,
                                  ports={a.id: 0 for a in mission.agents}, timings=timings)
    with sim:
        for c in sim.connections():
            if c.agent in configs:
                port = unused_udp_port() if c.agent in unreachable else c.port
                configs[c.agent] = replace(configs[c.agent], url=f"udpout://{c.host}:{port}")

        def report() -> dict:
            return sim.world_report().to_dict()
        return fly_plan(plan, configs, sim.clock, out_dir, fence_of(mission), heights_of(mission),
                        say, progress, report, loss_floor_wall_s=LOSS_FLOOR_WALL_S,
                        mission=mission)


def run_demo(mission_path: str | None, out_dir: Path, speedup: float = 5.0,
             flavour: str | None = None, solver: str = "gpgp", progress: bool = True,
             say: Callable[[str], None] = print) -> int:
    from mortar.paths import DEFAULT_MISSION
    from planner.mission import load_mission
    from planner.plan import write_plan

    started = time.monotonic()
    mission = load_mission(mission_path or DEFAULT_MISSION)
    plan = plan_for(mission, solver, say)
    out_dir.mkdir(parents=True, exist_ok=True)
    write_plan(plan, out_dir / "plan.json")
    say(f"starting the SITL mock ({flavour or 'per-config'} flavour) at {speedup:g}x speed-up")
    result = fly_in_mock(mission, plan, out_dir, speedup, flavour, progress=progress, say=say)
    wall_s = time.monotonic() - started
    if result.refused:
        say(f"demo failed: not started — {result.refused}")
        return 2
    summary = result.summary
    if summary.wall:
        (out_dir / "world.json").write_text(json.dumps(summary.wall, indent=1) + "\n",
                                            encoding="utf-8")
    say("")
    print_summary(summary, say, result.outcome)
    say(f"wall-clock time {wall_s:.1f} s")
    for name, path in sorted(result.files.items()):
        say(f"{name}: {path}")
    say(f"plan: {out_dir / 'plan.json'}")
    if result.ok:
        say("demo OK: the wall is right")
        return 0
    say("demo FAILED: the wall is not right" if summary.wall and not summary.wall.get("ok")
        else "demo FAILED")
    return 1
