"""One robot's process flies its own schedule: the team plan from every agent's final
schedule, this robot's MAVLink link and preflight, a start barrier, the robot's runner in a
local Executive around a replicated Board (executive/distributed_board.py), and a safe stop
when a peer fails or vanishes.

Clock: rendezvous start times are absolute, so every process runs the *mission clock*:
Unix time × rate (rate 1 in the field, where the robots' clocks are synchronised, e.g. by
chrony/GPS; the SITL mock's speed-up in the demo).  The start barrier: every agent passes
preflight and says `ready` with its Unix time; when all did, each starts at the latest of
them + START_MARGIN_S, the same instant everywhere.

Output in DIR/<agent>/: execution.jsonl (this robot's log, plan clock from the common
start) and result.json (outcome, CPU, what was seen of the peers).
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Callable

from executive.distributed_airspace import claim_table, net_airspace
from executive.distributed_board import NetBoard
from executive.executor import Executive
from executive.log import ExecLog
from executive.mission_run import SPEDUP_LOSS_FLOOR_WALL_S, open_links, progress_printer
from executive.preflight import preflight
from executive.uav import UavRunner
from executive.ugv import UgvRunner
from planner.plan import Plan
from planner.zones import build_zones

START_MARGIN_S = 0.5        # wall s between the last `ready` and the common start
MEET_LEAD_WALL_S = 0.2      # wall s from a rendezvous' last arrival to its common start
LINGER_S = 5.0              # wall s at most to get my last events to every peer


class MissionClock:
    """Mission seconds: Unix time × rate, shared by every process.

    The Unix time is read once, when the clock is made, and carried on by the monotonic
    clock: a step of the system clock afterwards (an NTP or VM time sync) moves neither
    the link-loss watch nor the action deadlines.  Processes that made their clocks
    before such a step agree to the accuracy their system clocks had then."""

    def __init__(self, rate: float = 1.0):
        if not rate > 0:
            raise ValueError(f"clock rate must be positive, got {rate:g}")
        self.rate = float(rate)
        self._unix0 = time.time()
        self._mono0 = time.monotonic()

    @property
    def speedup(self) -> float:
        return self.rate

    def unix(self) -> float:
        """Unix seconds by this clock (the system clock as it was when the clock was made)."""
        return self._unix0 + (time.monotonic() - self._mono0)

    def now(self) -> float:
        return self.unix() * self.rate

    def sleep(self, seconds: float) -> None:
        time.sleep(max(0.0, seconds) / self.rate)


def team_plan(mission, problem, outcome, solver: dict, state=None) -> Plan:
    """The whole team's plan from every agent's final schedule (the same in every process);
    `state`: the MissionState a re-plan continues from."""
    from planner.gpgp.solver import schedule_from_finals
    from planner.plan import build_plan

    priority = outcome.info.get("priority_order")
    schedule, _choice, objective = schedule_from_finals(problem, outcome.finals, priority)
    return build_plan(mission, problem, schedule,
                      {**solver, "model": problem.model, "transport": "zenoh",
                       "objective": objective},
                      outcome.planning_s, state)


def only(agent: str):
    """An Executive runner factory that builds this process's runner alone."""
    def make(plan, configs, links, ctx):
        cfg = configs[agent]
        cls = UavRunner if cfg.type == "uav" else UgvRunner
        return [cls(cfg, links[agent], plan.agents[agent]["actions"], ctx)]
    return make


def _cpu() -> float:
    t = os.times()
    return t.user + t.system


class Watch:
    """Called every loop of the Executive: polls the Board and stops the run when a peer
    failed or its liveliness token went away (without saying bye first) — or, when the
    survivors re-plan, lists it as lost for them (`lost`, with `failed` for a failure)."""

    def __init__(self, board: NetBoard, liveness, sessions: dict[str, str], me: str, t0_unix,
                 stop_on_loss: bool = True):
        self.board, self.liveness, self.sessions, self.me = board, liveness, sessions, me
        self.stop_on_loss = stop_on_loss         # False: the survivors re-plan instead
        self.seen = len(liveness.events())
        self.nfail = 0
        self.lost: dict[str, dict] = {}
        self.t0_unix = t0_unix

    def check(self) -> str:
        """Poll; the reason to stop ('' if none)."""
        self.board.poll()
        why = ""
        events = self.liveness.events(self.seen)
        self.seen += len(events)
        for e in events:
            if e.kind == "leave" and e.agent != self.me and e.agent not in self.lost \
                    and self.sessions.get(e.agent) == e.session \
                    and e.agent not in self.board.byes:
                self.lost[e.agent] = {"agent": e.agent, "session": e.session,
                                      "seen_unix": e.wall_time}
                if not self.stop_on_loss:
                    continue
                why = why or (f"{e.agent} lost: its liveliness token went away at "
                              f"{e.wall_time - self.t0_unix():.1f} wall s after the start "
                              "(its process died or its network is gone)")
        fails = self.board.failures[self.nfail:]
        self.nfail += len(fails)
        for agent, action, reason in fails:
            if not self.stop_on_loss and agent not in self.lost:
                # it comes to its own safe state (hold, land): the survivors take it out
                # of the team and re-plan without it, as for a lost one
                self.lost[agent] = {"agent": agent, "session": self.sessions.get(agent, ""),
                                    "seen_unix": time.time(),
                                    "failed": f"{action or agent}: {reason}"}
                continue
            why = why or f"{agent} failed ({action or agent}: {reason})"
        return why

    def __call__(self, executive) -> None:
        why = self.check()
        if why and not executive.stop_requested:
            executive.stop_requested = why


def fly_agent(mission, plan: Plan, me: str, configs: dict, session, liveness, mission_id: str,
              session_id: str, sessions: dict[str, str], rate: float, out_dir: Path,
              say: Callable[[str], None] = print, join_s: float = 30.0,
              progress: bool = True, replan=None) -> int:
    """Fly `me`'s part of `plan`; 0 done, 1 failed or stopped, 2 not started.

    replan: (problem, GpgpParams, variant, seed) to re-plan among the survivors when a
    peer is lost (executive/distributed_replan.py); None: a lost peer stops everyone."""
    from executive.cli import fence_of, heights_of
    from mavlink_iface.signing import SigningError
    from transport.zenoh_transport import ZenohTransport

    team = tuple(sorted(plan.agents))
    clock = MissionClock(rate)
    out = Path(out_dir) / me
    out.mkdir(parents=True, exist_ok=True)
    cpu0, wall0 = _cpu(), time.time()
    result: dict = {"agent": me, "session": session_id, "rate": rate, "ok": False}
    transport = ZenohTransport(session, mission_id, me, team, "board", session_id)
    for peer, sid in sessions.items():
        if peer != me:
            transport.admit(peer, sid)
    zones = build_zones(mission)
    board = NetBoard(me, team, transport, claim_table(plan, configs),
                     lead_s=MEET_LEAD_WALL_S * rate, airspace=net_airspace(zones, configs))
    start_unix = [0.0]
    watch = Watch(board, liveness, sessions, me, lambda: start_unix[0] or wall0,
                  stop_on_loss=replan is None)
    links = {}
    try:
        try:
            links = open_links({me: configs[me]}, clock,
                               SPEDUP_LOSS_FLOOR_WALL_S if rate != 1.0 else 0.0)
        except SigningError as exc:
            return _refused(board, watch, result, out, f"signing key of {exc}", say)
        fence = fence_of(mission)
        say(f"{me}: preflight")
        checks = preflight({me: configs[me]}, links, clock, {me: plan.agents[me]["actions"]},
                           fence)
        for c in checks:
            say("  " + c.line())
        bad = [c for c in checks if not c.ok]
        if bad:
            return _refused(board, watch, result, out, "; ".join(
                f"{c.agent}: {c.name} — {c.detail}" for c in bad), say)
        board.announce_ready(clock.unix())
        why = _barrier(board, watch, team, join_s)
        if why:
            return _refused(board, watch, result, out, why, say)
        start_unix[0] = max(board.ready_at.values()) + START_MARGIN_S
        from planner.plan import write_atomic
        write_atomic(out / "start.json", json.dumps({
            "start_unix": start_unix[0], "rate": rate,
            "makespan_s": plan.metrics.makespan_s}) + "\n")
        while clock.unix() < start_unix[0]:
            watch.check()
            time.sleep(0.01)
        log = ExecLog(out / "execution.jsonl", progress_printer(say) if progress else None)
        executive = Executive(plan, configs, links, clock, log, heights_of(mission), say,
                              runner_factory=only(me), zones=zones,
                              locate_s=mission.timing.locate_s)
        executive.ctx.board = board
        runner = executive.runners[0]
        board.holding_joint = lambda: bool(getattr(runner, "carrying", None)) and len(
            executive.plan.bricks.get(runner.carrying, {}).get("agents", ())) > 1
        executive.ctx.fence = fence
        executive.on_loop = watch
        recoverer = None
        if replan is not None:
            from executive.distributed_replan import NetRecoverer, ReplanContext
            recoverer = NetRecoverer(executive, board, watch, ReplanContext(
                mission, replan[0], session, liveness, mission_id, session_id, replan[1],
                replan[2], replan[3], configs, out, say))
            executive.recover = recoverer
        outcome = executive.run()
        log.close()
        if recoverer is not None:
            from dataclasses import asdict
            result.update(replans=[asdict(r) for r in recoverer.replans],
                          replan_timings=recoverer.timings,
                          versions_t=[t for t, _ in recoverer.versions],
                          out=recoverer.out)
        result.update(ok=outcome.ok, failure=outcome.failure, failed_agent=outcome.failed_agent,
                      safe_state=outcome.safe_state, duration_s=outcome.duration_s,
                      start_unix=start_unix[0], t0_clock=executive.ctx.t0,
                      start_clock=start_unix[0] * rate, exec_cpu_s=outcome.cpu_s,
                      exec_wall_s=outcome.wall_s, ticks=outcome.ticks.stats())
        board.bye("done" if outcome.ok else f"stopped: {outcome.failure}")
        _linger(board, watch, team)
        return 0 if outcome.ok else 1
    except KeyboardInterrupt:
        result["failure"] = "interrupted (Ctrl-C)"
        return 1
    finally:
        for link in links.values():
            link.close()
        transport.close()
        result.update(cpu_s=round(_cpu() - cpu0, 3), wall_s=round(time.time() - wall0, 3),
                      lost=list(watch.lost.values()), board=dict(board.stats),
                      transport=dict(transport.stats), refused_messages=transport.refused[:20])
        (out / "result.json").write_text(json.dumps(result, indent=1) + "\n", encoding="utf-8")


def _barrier(board: NetBoard, watch: Watch, team, timeout_s: float) -> str:
    """Wait until every team member is ready; the reason not to start ('' to go)."""
    end = time.monotonic() + timeout_s
    while True:
        why = watch.check() or "; ".join(f"{a} lost (its liveliness token went away)"
                                         for a in sorted(watch.lost))
        if why:
            return f"before the start: {why}"
        if board.refusals:
            return "; ".join(f"{a} refused to start: {r}" for a, r in sorted(
                board.refusals.items()) if a != board.me) or next(iter(board.refusals.values()))
        if all(a in board.ready_at for a in team):
            return ""
        if time.monotonic() > end:
            missing = [a for a in team if a not in board.ready_at]
            return f"the team was not ready within {timeout_s:g} s: no word from " \
                   f"{', '.join(missing)}"
        time.sleep(0.01)


def _refused(board, watch, result, out, reason: str, say) -> int:
    say(f"{board.me}: refusing to start: {reason}")
    result["refused"] = reason
    if board.me not in board.refusals:
        board.refuse(reason)
    _linger(board, watch, tuple(sorted(board.team)))
    return 2


def _linger(board: NetBoard, watch: Watch, team) -> None:
    """Keep beating until every peer still up holds all my events (at most LINGER_S)."""
    end = time.monotonic() + LINGER_S
    while time.monotonic() < end:
        watch.check()
        alive = watch.liveness.alive()
        up = [a for a in team if a != board.me and watch.sessions.get(a) in alive.get(a, ())]
        if not board.unacked(up):
            return
        time.sleep(0.02)
