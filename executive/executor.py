"""Runs a plan: one runner per agent, all ticked from this loop at their setpoint rates.

A failure goes to the recovery policy (executive/recovery.py) when the execution has a
re-planner: a missed grasp or a lost brick, a lost vehicle, a timeout... are answered by a
re-plan from the live state among the vehicles still in (executive/replan.py) while the
others hover; what the policy cannot recover (or any failure without a re-planner, or
Ctrl-C) stops every runner and brings every vehicle to a safe state — hold, then land —
and says so."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

from executive.airspace import airspace_of
from executive.events import Board
from executive.log import ExecLog
from executive.runner import ActionFailed, Context, Runner
from executive.ticks import TickLateness
from executive.uav import UavRunner
from executive.ugv import UgvRunner
from mavlink_iface.link import Clock, Link
from mavlink_iface.telemetry import ON_GROUND
from planner.agent_config import AgentConfig
from planner.plan import Plan

LAND_WAIT_S = 60.0
STALL_PERIODS = 5          # a tick this many periods late is logged as a stall


@dataclass
class Outcome:
    ok: bool
    failure: str = ""                       # first failure, "" when the plan completed
    failed_agent: str = ""
    safe_state: list[str] = field(default_factory=list)   # one line per vehicle
    duration_s: float = 0.0                 # plan clock at the end
    cpu_s: float = 0.0                      # CPU of the tick loop and the link threads
    wall_s: float = 0.0                     # wall seconds the execution took
    ticks: TickLateness | None = None       # setpoint-tick lateness, one sample per tick
    replans: list = field(default_factory=list)          # executive.replan.Replan, in order
    versions: list = field(default_factory=list)         # (plan clock, Plan) per version
    out: dict[str, str] = field(default_factory=dict)    # vehicles out of the team: why
    out_of_reach: dict[str, str] = field(default_factory=dict)  # bricks given up: why
    recovered: list[str] = field(default_factory=list)   # failures recovered from
    lost: dict[str, str] = field(default_factory=dict)   # bricks (slots) whose brick was lost


def build_runners(plan: Plan, configs: dict[str, AgentConfig], links: dict[str, Link],
                  ctx: Context) -> list[Runner]:
    runners: list[Runner] = []
    for agent, entry in plan.agents.items():
        cfg = configs[agent]
        cls = UavRunner if cfg.type == "uav" else UgvRunner
        runners.append(cls(cfg, links[agent], entry["actions"], ctx))
    return runners


class Executive:
    def __init__(self, plan: Plan, configs: dict[str, AgentConfig], links: dict[str, Link],
                 clock: Clock, log: ExecLog, brick_heights: dict[str, float] | None = None,
                 say: Callable[[str], None] = lambda s: None, runner_factory=None,
                 replanner=None, recovery=None, zones=None, locate_s: float = 0.0):
        self.plan = plan
        self.clock = clock
        self.links = links
        self.log = log
        self.say = say
        board = Board(airspace=airspace_of(zones, configs, plan)) if zones else Board()
        self.ctx = Context(board, log, configs, dict(brick_heights or {}), zones=zones,
                           locate_s=locate_s)
        self.runners = (runner_factory or build_runners)(plan, configs, links, self.ctx)
        self.stop_requested = ""
        self.ticks = TickLateness(float(getattr(clock, "speedup", 1.0)))
        self.ctx.recovery = recovery
        self.recover = None
        self.on_loop: Callable | None = None   # called every loop (a replicated Board's poll)
        if replanner is not None and recovery is not None:
            from executive.replan import Recoverer
            self.recover = Recoverer(self, replanner, recovery)

    def run(self) -> Outcome:
        cpu0, wall0 = time.thread_time(), time.monotonic()
        rx0 = sum(getattr(link, "rx_cpu_s", 0.0) for link in self.links.values())
        out = self._run()
        rx1 = sum(getattr(link, "rx_cpu_s", 0.0) for link in self.links.values())
        out.cpu_s = time.thread_time() - cpu0 + rx1 - rx0
        out.wall_s = time.monotonic() - wall0
        out.ticks = self.ticks
        return out

    def _run(self) -> Outcome:
        clock = self.clock
        self.ctx.t0 = t0 = clock.now()
        for r in self.runners:
            r.next_tick = t0
            r.now = t0
        failure: ActionFailed | None = None
        try:
            while True:
                if self.on_loop is not None:
                    self.on_loop(self)
                now = clock.now()
                for r in self.runners:
                    if r.done or r.next_tick > now:
                        continue
                    try:
                        r.tick(now)
                    except ActionFailed as exc:
                        failure = exc
                    except Exception as exc:  # noqa: BLE001 - any fault must end in a safe state
                        failure = ActionFailed(r.id, r.current.id if r.current else "",
                                               f"internal error: {exc!r}", "internal")
                    if failure is not None and self.recover is not None:
                        failure = self.recover.on_failure(r, failure, now - t0)
                    if failure is not None:
                        break
                    late = now - r.next_tick
                    self.ticks.add(r.next_tick - t0, late)
                    r.next_tick += r.period
                    if r.next_tick < now - 2 * r.period:     # we fell behind: do not burst
                        r.next_tick = now + r.period
                        if late > STALL_PERIODS * r.period:
                            self.log.add(now - t0, r.id, "", "stall",
                                         None, f"setpoint tick {late:.2f} s late")
                if failure is None and self.recover is not None:
                    failure = self.recover.step(clock.now() - t0)
                if failure or self.stop_requested or (
                        all(r.done for r in self.runners)
                        and (self.recover is None or self.recover.idle)):
                    break
                pending = [r.next_tick for r in self.runners if not r.done]
                # (none pending: every runner is done while a re-plan is still under way)
                wait = (min(pending) if pending else clock.now() + 0.02) - clock.now()
                if wait > 0:
                    clock.sleep(wait)
        except KeyboardInterrupt:
            self.stop_requested = "interrupted (Ctrl-C)"
        end_t = clock.now() - t0
        if failure is None and not self.stop_requested:
            return self._outcome(Outcome(True, duration_s=end_t))
        reason = str(failure) if failure else self.stop_requested
        agent = failure.agent if failure else ""
        if failure:
            self.ctx.board.fail(failure.action, failure.reason)
            self.log.add(end_t, failure.agent, failure.action, "failed", None, failure.reason)
        self.say(f"FAILURE: {reason}")
        self.say("bringing every vehicle to a safe state: hold, then land")
        lines = safe_state(self.runners, clock, self.log, t0)
        for line in lines:
            self.say("  " + line)
        return self._outcome(Outcome(False, reason, agent, lines, end_t))

    def _outcome(self, out: Outcome) -> Outcome:
        if self.recover is not None:
            self.recover.fill(out)
        else:
            out.versions = [(0.0, self.plan)]
        return out


def safe_state(runners: list[Runner], clock: Clock, log: ExecLog, t0: float) -> list[str]:
    """Hold every vehicle, then land every UAV; returns what each vehicle did."""
    for r in runners:
        r.streaming = False
        r.done = True
    report: dict[str, list[str]] = {r.id: [] for r in runners}

    def run_all(make) -> dict[str, bool]:
        trackers = {}
        for r in runners:
            tr = make(r)
            if tr is not None:
                trackers[r.id] = tr
        results = {}
        while len(results) < len(trackers):
            for rid, tr in trackers.items():
                if rid not in results:
                    res = tr.poll()
                    if res is not None:
                        results[rid] = res
            clock.sleep(0.02)
        out = {}
        for rid, res in results.items():
            out[rid] = res.ok
            report[rid].append(f"{res.describe()}")
        return out

    def hold(r: Runner):
        t = r.cfg.timeouts
        return r.link.mode_tracker("HOLD", t.command_s, t.command_retries)

    held = run_all(hold)
    for r in runners:
        log.add(clock.now() - t0, r.id, "", "safe_state",
                None if r.position() is None else r.position(),
                "hold " + ("accepted" if held.get(r.id) else "FAILED"))

    def land(r: Runner):
        if r.cfg.type != "uav":
            return None
        tel = r.link.tel
        if tel.landed_state == ON_GROUND and not tel.armed:
            report[r.id].append("already on the ground")
            return None
        t = r.cfg.timeouts
        return r.link.mode_tracker("LAND", t.command_s, t.command_retries)

    landing = run_all(land)
    end = clock.now() + LAND_WAIT_S
    waiting = {rid for rid, ok in landing.items() if ok}
    by_id = {r.id: r for r in runners}
    while waiting and clock.now() < end:
        for rid in list(waiting):
            tel = by_id[rid].link.tel
            if tel.landed_state == ON_GROUND or not tel.armed:
                waiting.discard(rid)
                report[rid].append("landed")
                log.add(clock.now() - t0, rid, "", "landed", by_id[rid].position())
        clock.sleep(0.05)
    for rid in waiting:
        report[rid].append(f"still not landed after {LAND_WAIT_S:g} s")
    lines = []
    for r in runners:
        alive = r.link.alive()
        status = "" if alive else " — link lost: the vehicle's own failsafe must act"
        lines.append(f"{r.id}: " + "; ".join(report[r.id]) + status)
    return lines
