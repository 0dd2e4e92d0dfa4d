"""One execution end to end, shared by `mortar run` and `mortar demo`: open a link per
agent, preflight, fly the plan, write the log, the summary and the Gantt charts."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from executive.executor import Executive, Outcome
from executive.log import ExecLog, Record
from executive.preflight import Check, Fence, preflight
from executive.summary import Summary, format_summary, summarise
from mavlink_iface.link import Clock, Link
from planner.agent_config import AgentConfig
from planner.plan import Plan

# a sped-up simulation: link loss after the heartbeat timeout of its clock, but never
# before this many wall seconds (a loaded 2-core machine stalls a sped-up run ~1 s)
SPEDUP_LOSS_FLOOR_WALL_S = 1.5
PROGRESS_EVENTS = ("start", "done", "failed", "wait", "armed", "airborne", "landed",
                   "grab", "release", "retry", "recovery", "replan", "retire", "aborted")


@dataclass
class RunResult:
    ok: bool
    checks: list[Check] = field(default_factory=list)
    refused: str = ""                   # preflight refusal, "" if it started
    outcome: Outcome | None = None
    summary: Summary | None = None
    files: dict[str, Path] = field(default_factory=dict)


def open_links(configs: dict[str, AgentConfig], clock: Clock, loss_floor_wall_s: float = 0.0
               ) -> dict[str, Link]:
    """One open link per agent; an agent config with a `signing` section gets a signed link
    (its key is read here: a missing or bad key raises SigningError before anything opens)."""
    from mavlink_iface.signing import SigningError, link_signing

    signing = {}
    for aid, cfg in configs.items():
        try:
            signing[aid] = link_signing(cfg.signing)
        except SigningError as exc:
            raise SigningError(f"{aid}: {exc}") from None
    links = {}
    for aid, cfg in configs.items():
        links[aid] = Link(aid, cfg.url, cfg.system_id, clock, flavour=cfg.autopilot,
                          vehicle=cfg.type, component_id=cfg.component_id,
                          heartbeat_timeout_s=cfg.timeouts.heartbeat_s,
                          loss_floor_wall_s=loss_floor_wall_s, signing=signing[aid]).open()
    return links


def progress_printer(say: Callable[[str], None], verbose: bool = False):
    def echo(r: Record) -> None:
        if verbose or r.event in PROGRESS_EVENTS:
            what = r.action or ""
            extra = f" {r.detail}" if r.detail else ""
            say(f"[{r.t:7.1f} s] {r.agent:<5} {r.event:<8} {what}{extra}")
    return echo


def fly_plan(plan: Plan, configs: dict[str, AgentConfig], clock: Clock, out_dir: Path | None,
             fence: Fence | None = None, brick_heights: dict[str, float] | None = None,
             say: Callable[[str], None] = print, progress: bool = True,
             world_report: Callable[[], dict] | None = None,
             loss_floor_wall_s: float = 0.0, view=None, replanner=None,
             recovery=None, mission=None) -> RunResult:
    """Connect, preflight, execute; `world_report` (a simulator's) is folded into the summary.

    mission: the plan's mission, if known — its zone model shapes the airspace leases and
    its min_separation_m is kept (docs/executive.md, "Separation").

    loss_floor_wall_s: a sped-up simulation's lower bound on link-loss detection, in wall
    seconds (see Link).  view: a live web view (executive.view.live.LiveView) to feed.
    replanner + recovery (executive.replan.Replanner, the mission's Recovery): failures are
    answered by the recovery policy and re-plans; without them the first failure ends in
    the safe state."""
    if view is not None:
        view.set_plan(plan)
    missing = [a for a in plan.agents if a not in configs]
    if missing:
        if view is not None:
            view.finish(None, refused=f"no agent config for {', '.join(missing)}")
        return RunResult(False, refused=f"no agent config for {', '.join(missing)}")
    configs = {a: configs[a] for a in plan.agents}
    from mavlink_iface.signing import SigningError
    try:
        links = open_links(configs, clock, loss_floor_wall_s)
    except SigningError as exc:
        return RunResult(False, refused=f"signing key of {exc}")
    if hasattr(clock, "attach") and links:
        clock.attach(next(iter(links.values())))       # the plan clock follows the vehicles
        if clock.settle():
            say(f"plan clock follows the vehicles: {clock.rate:.2f}x wall time")
    files: dict[str, Path] = {}
    try:
        say(f"preflight: {len(configs)} vehicle(s)")
        checks = preflight(configs, links, clock,
                           {a: e["actions"] for a, e in plan.agents.items()}, fence)
        for c in checks:
            say("  " + c.line())
        bad = [c for c in checks if not c.ok]
        if bad:
            reason = "; ".join(f"{c.agent}: {c.name} — {c.detail}" for c in bad)
            say(f"refusing to start: {reason}")
            if view is not None:
                view.finish(None, refused=reason)
            return RunResult(False, checks, refused=reason)
        log_path = out_dir / "execution.jsonl" if out_dir else None
        log = ExecLog(log_path, progress_printer(say) if progress else None)
        if log_path:
            files["log"] = log_path
        say("all preflight checks passed: executing the plan")
        zones = None
        if mission is not None:
            from planner.zones import build_zones
            zones = build_zones(mission)
        executive = Executive(plan, configs, links, clock, log, brick_heights, say,
                              replanner=replanner, recovery=recovery, zones=zones,
                              locate_s=mission.timing.locate_s if mission is not None else 0.0)
        executive.ctx.fence = fence                    # the runners' setpoint geofence
        if view is not None:
            log.listeners.append(view.on_record)
            view.attach(executive)
        outcome = executive.run()
        log.close()
        wall = world_report() if world_report else None
        summary = summarise(plan, log.records, outcome.failure, wall, outcome.versions, outcome)
        if out_dir:
            files.update(write_outputs(plan, summary, out_dir, outcome))
        breaches = (wall or {}).get("fence_breaches") or []
        for b in breaches:
            say(f"GEOFENCE BREACH: {b['vehicle']} at t = {b['t']:.1f} s at {tuple(b['position'])}"
                f", {b['outside']}; the vehicle's action: {b['action']}")
        ok = outcome.ok and summary.ok and (wall is None or bool(wall.get("ok"))) and not breaches
        if view is not None:
            view.finish(summary.to_dict(), extra={"safe_state": outcome.safe_state,
                                                  "tick_lateness": outcome.ticks.stats()})
        return RunResult(ok, checks, "", outcome, summary, files)
    finally:
        for link in links.values():
            link.close()


def write_outputs(plan: Plan, summary: Summary, out_dir: Path, outcome: Outcome
                  ) -> dict[str, Path]:
    from planner.gantt import draw_gantt

    out_dir.mkdir(parents=True, exist_ok=True)
    files = {}
    d = summary.to_dict()
    d["safe_state"] = outcome.safe_state
    d["executive"] = {"cpu_s": round(outcome.cpu_s, 3), "wall_s": round(outcome.wall_s, 3),
                      "vehicles": len(plan.agents)}
    if outcome.ticks is not None:
        d["executive"]["tick_lateness"] = outcome.ticks.stats()
    files["summary"] = out_dir / "summary.json"
    files["summary"].write_text(json.dumps(d, indent=1) + "\n", encoding="utf-8")
    files["gantt_plan"] = draw_gantt(plan, out_dir / "gantt-plan.png")
    m = summary
    title = (f"{plan.mission_name}: planned {m.planned_makespan_s:.1f} s, executed "
             + (f"{m.executed_makespan_s:.1f} s" if m.executed_makespan_s is not None
                else "incomplete")
             + f", {m.bricks_placed_count}/{m.bricks_planned} bricks placed")
    versions = [(t, v, (outcome.replans[k - 1].reason if 0 < k <= len(outcome.replans)
                        else "")) for k, (t, v) in enumerate(outcome.versions)]
    files["gantt_executed"] = draw_gantt(plan, out_dir / "gantt-executed.png",
                                         executed=summary.executed_entries(), title=title,
                                         versions=versions if len(versions) > 1 else None)
    return files


def print_summary(summary: Summary, say: Callable[[str], None] = print,
                  outcome: Outcome | None = None) -> None:
    for line in format_summary(summary).splitlines():
        say(line)
    if outcome is not None and outcome.wall_s > 0:
        say(f"executive CPU {outcome.cpu_s:.1f} s in {outcome.wall_s:.1f} s wall "
            f"({100 * outcome.cpu_s / outcome.wall_s:.0f} % of one core, tick loop + link "
            "threads)")
