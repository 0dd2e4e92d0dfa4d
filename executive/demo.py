"""`mortar demo`: plan a mission, start the SITL mock in-process, fly the plan at speed-up
against the mock's clock, check the wall with the mock's world report, write everything."""

from __future__ import annotations

import json
import time
from dataclasses import replace
from pathlib import Path
from typing import Callable

from executive.cli import fence_of, heights_of
from executive.mission_run import SPEDUP_LOSS_FLOOR_WALL_S, RunResult, fly_plan, print_summary
from executive.view.live import open_view
from executive.view.server import parse_address
from executive.view.state import scene_of_mission

LOSS_FLOOR_WALL_S = SPEDUP_LOSS_FLOOR_WALL_S


def plan_for(mission, solver: str, say: Callable[[str], None], model: str | None = None):
    from planner.check import check_plan
    from planner.solvers import SolveOptions, plan_mission

    plan, _ = plan_mission(mission, solver, SolveOptions(model=model))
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
                unreachable: tuple[str, ...] = (), view=None, realism=None,
                replan: str | None = None, timings=None) -> RunResult:
    """Fly `plan` in a fresh in-process Simulation of `mission`; returns the run result.

    The simulated vehicles take free UDP ports (so runs never collide with anything else on
    the machine) and the executive's configs are pointed at them.  configs: the executive's
    agent configs (default: the mission's); unreachable: agents whose link is pointed at a
    port nobody answers on (a vehicle that is off); realism: the mock's
    sitl_mock.realism.Realism (None: its realistic defaults; Realism.ideal(): exact);
    replan: a solver name to answer failures with the mission's recovery policy and
    re-plans (None: the first failure ends in the safe state); timings: the mock's arm
    cycles and locate phase (sitl_mock.timings.Timings; default the mission's timing)."""
    from sitl_mock import Simulation
    from sitl_mock.link import unused_udp_port

    configs = dict(configs or {a.id: a for a in mission.agents})
    if flavour:
        configs = {k: replace(c, autopilot=flavour) for k, c in configs.items()}
    sim = Simulation.from_mission(mission, speedup=speedup, flavour=flavour, faults=faults,
                                  ports={a.id: 0 for a in mission.agents}, realism=realism,
                                  timings=timings)
    with sim:
        for c in sim.connections():
            if c.agent in configs:
                port = unused_udp_port() if c.agent in unreachable else c.port
                configs[c.agent] = replace(configs[c.agent], url=f"udpout://{c.host}:{port}")

        def report() -> dict:
            return sim.world_report().to_dict()
        replanner = None
        if replan:
            from executive.replan import Replanner, options_of
            replanner = Replanner(mission, replan, options_of(plan), out_dir=out_dir)
        return fly_plan(plan, configs, sim.clock, out_dir, fence_of(mission), heights_of(mission),
                        say, progress, report, loss_floor_wall_s=LOSS_FLOOR_WALL_S, view=view,
                        replanner=replanner, recovery=mission.recovery if replan else None,
                        mission=mission)


def wall_verdict(summary) -> tuple[bool, bool]:
    """(complete and right, right as far as built) from the world report: every slot built
    within tolerance and in support order, no brick resting outside a slot, no geofence
    breach, no collision.  A brick lying dropped on the ground does not make a wall wrong (it is
    reported)."""
    wall = summary.wall or {}
    slots = wall.get("slots", [])
    tol = wall.get("tolerance_m", 0.05)
    built = [x for x in slots if x.get("placed")]
    right = (not wall.get("extra") and not wall.get("fence_breaches")
             and not wall.get("collisions")) and all(
        x["error_m"] is not None and x["error_m"] <= tol and x["support_order_ok"]
        and (x.get("yaw_error_deg") or 0.0) <= 10.0 for x in built)
    return right and len(built) == len(slots) and bool(slots), right


def run_demo(mission_path: str | None, out_dir: Path, speedup: float = 5.0,
             flavour: str | None = None, solver: str = "gpgp", progress: bool = True,
             say: Callable[[str], None] = print, view: str | None = None,
             view_linger: float | None = None, realism=None, faults_file: str | None = None,
             replan: bool = True, model: str | None = None) -> int:
    """Plan, fly in the mock, check the wall.  Exit code: 0 the wall is complete and right;
    3 it is the best the faults still allowed (what is missing is out of reach, with the
    reason); 1 the run failed; 2 bad input or not started.

    view: `[HOST:]PORT` to serve the live web view on (None: none); it keeps serving after
    the run for view_linger seconds (None: until Ctrl-C); realism: the mock's
    sitl_mock.realism.Realism (None: its realistic defaults); faults_file: the mock's fault
    settings (the YAML of `mortar sitl --faults`); replan: answer failures with the
    mission's recovery policy and re-plans; model: the planning model (chain | zones)."""
    from mortar.paths import DEFAULT_MISSION
    from planner.mission import load_mission
    from planner.plan import write_plan

    started = time.monotonic()
    if view is not None:
        parse_address(view)                 # a bad address is refused before anything runs
    mission = load_mission(mission_path or DEFAULT_MISSION)
    faults = None
    if faults_file:
        from planner.fields import InputError
        from sitl_mock.faults import Faults
        try:
            faults = Faults.from_yaml(faults_file)
        except InputError as exc:             # every problem, each with its path
            say("demo failed: bad faults file: " + "; ".join(str(p) for p in exc.problems))
            return 2
        except (OSError, ValueError, TypeError) as exc:
            say(f"demo failed: faults file {faults_file}: {exc}")
            return 2
        except Exception as exc:  # noqa: BLE001 - a YAML error: one clear line, no traceback
            say(f"demo failed: faults file {faults_file}: {str(exc).splitlines()[0]}")
            return 2
    plan = plan_for(mission, solver, say, model)
    out_dir.mkdir(parents=True, exist_ok=True)
    write_plan(plan, out_dir / "plan.json")
    from sitl_mock.realism import Realism
    realism = realism if realism is not None else Realism()
    live = open_view(view, scene_of_mission(mission), say) if view is not None else None
    try:
        say(f"starting the SITL mock ({flavour or 'per-config'} flavour) at {speedup:g}x "
            f"speed-up, realism {realism.describe()}")
        result = fly_in_mock(mission, plan, out_dir, speedup, flavour, faults=faults,
                             progress=progress, say=say, view=live, realism=realism,
                             replan=solver if replan else None)
        code = _report(result, out_dir, started, say)
        if live is not None:
            live.linger(view_linger, say)
        return code
    finally:
        if live is not None:
            live.close()


def _report(result: RunResult, out_dir: Path, started: float, say: Callable[[str], None]) -> int:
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
    complete, right = wall_verdict(summary)
    if complete and not summary.failure:
        say("demo OK: the wall is right")
        return 0
    if right and summary.best_allowed and summary.wall:
        missing = sorted(set(summary.slots) - set(summary.bricks_placed))
        say(f"demo: the best the faults allowed — {len(missing)} slot(s) missing: " + "; ".join(
            f"{b} ({summary.out_of_reach.get(b, '?')})" for b in missing))
        return 3
    say("demo FAILED: the wall is not right" if summary.wall and not right else "demo FAILED")
    return 1
