"""The base of every agent's runner: its plan actions in order, each started only when its
`after` actions have really finished (on any agent), each with a timeout, all stepped by
one tick at the agent's setpoint rate.

A runner's program is a generator: `yield` waits one tick.  After each step the runner
sends one setpoint if it is streaming — the only place setpoints come from, so a stalled
executive stops the stream and the vehicle's own failsafe sees it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterator

from executive.events import Board
from executive.log import ExecLog
from mavlink_iface import frames, modes
from mavlink_iface.link import CommandResult, CommandTracker, Link
from mavlink_iface.telemetry import ON_GROUND
from planner.agent_config import AgentConfig
from planner.mission import Recovery
from planner.plan import Action

STREAM_BEFORE_OFFBOARD_S = 1.2   # s of setpoints streamed before switching to offboard
RETIRE_GRACE_S = 20.0            # s an out vehicle's link may come back to take its command
RETIRE_LAND_S = 90.0             # s we watch an out UAV land
ARM_RETRY_S = 1.0                # s between arming attempts while the vehicle is not ready


class ActionFailed(Exception):
    """An agent cannot go on; the message says which agent, which action and why, and its
    `kind` (planner.mission.FAILURE_KINDS) is what the recovery policy decides on."""

    def __init__(self, agent: str, action: str, reason: str, kind: str = "internal"):
        self.agent, self.action, self.reason, self.kind = agent, action, reason, kind
        where = f"{action}" if action else agent
        super().__init__(f"{where}: {reason}")


@dataclass
class Context:
    """What all runners of one execution share."""

    board: Board
    log: ExecLog
    configs: dict[str, AgentConfig]
    brick_heights: dict[str, float] = field(default_factory=dict)   # colour -> m
    t0: float = 0.0                                                  # clock time of plan t=0
    fence: object | None = None      # executive.preflight.Fence: setpoints stay inside it
    recovery: Recovery | None = None          # the mission's recovery settings (None: none)
    zones: object | None = None          # planner.zones.ZoneModel of the mission, if known
    locate_s: float = 0.0                # the plan's time to locate a brick at the pile

    def height(self, colour: str) -> float:
        return self.brick_heights.get(colour, 0.2)


def action_timeout(action: Action, cfg: AgentConfig) -> float:
    """Planned duration × factor + margin (agent config timeouts)."""
    planned = max(0.0, action.end_s - action.start_s)
    return planned * cfg.timeouts.action_factor + cfg.timeouts.action_margin_s


class Runner:
    """One agent: steps its program each tick; subclasses define the actions."""

    def __init__(self, cfg: AgentConfig, link: Link, actions: list[Action], ctx: Context):
        self.cfg = cfg
        self.id = cfg.id
        self.link = link
        self.actions = list(actions)
        self.ctx = ctx
        self.period = 1.0 / cfg.setpoint_rate_hz
        self.next_tick = 0.0
        self.now = 0.0
        self.streaming = False
        self.current: Action | None = None
        self.pending: Action | None = None        # the action being waited for
        self.deadline: float | None = None
        self.done = False
        self.error: ActionFailed | None = None
        self.ticks = 0
        self._program: Iterator | None = None
        self.expect_mode: str | None = None      # the mode we fly in (OFFBOARD / GUIDED)
        self._mode_seen = False
        self._armed_seen = False
        self.waiting_supports = False            # in a GW, waiting for its supports' PDs
        # re-planning (executive/replan.py): out of the team, hovering until a new plan,
        # hover once the current action is done; prepare() runs once per execution
        self.out = False
        self.out_reason = ""
        self.hovering = False
        self.hold_after = False
        self._prepared = False
        self.regaining = False        # taking control back from a failsafe hold

    # -- clock and log --------------------------------------------------------------------
    @property
    def t(self) -> float:
        """Plan clock: seconds since the execution started."""
        return self.now - self.ctx.t0

    def position(self) -> tuple[float, float, float] | None:
        """Measured position, mission ENU."""
        p = self.link.tel.position_ned
        return None if p is None else frames.ned_to_enu(p, self.cfg.home)

    def yaw(self) -> float:
        return frames.yaw_ned_to_enu(self.link.tel.yaw_ned)

    def log(self, event: str, detail: str = "", action: str | None = None) -> None:
        aid = self.current.id if action is None and self.current else (action or "")
        self.ctx.log.add(self.t, self.id, aid, event, self.position(), detail)

    def fail(self, reason: str, kind: str = "internal") -> ActionFailed:
        return ActionFailed(self.id, self.current.id if self.current else "", reason, kind)

    # -- stepping -------------------------------------------------------------------------
    def tick(self, now: float) -> None:
        """One step of the program, then one setpoint (if streaming)."""
        self.now = now
        self.ticks += 1
        if self.done:
            return
        if not self.link.alive(now):
            silence = self.link.silence_s(now)
            what = "never answered" if silence == float("inf") else \
                f"nothing heard for {silence:.1f} s"
            raise self.fail(f"link lost ({what})", "link_lost")
        if self.deadline is not None and now > self.deadline and self.current:
            planned = self.current.end_s - self.current.start_s
            elapsed = self.t - self.ctx.board.started[self.current.id]
            raise self.fail(f"timed out after {elapsed:.1f} s (planned {planned:.1f} s, limit "
                            f"{action_timeout(self.current, self.cfg):.1f} s)", "timeout")
        if not self.out:                # a retiring vehicle is only told to land and watched
            self.check_battery()
            self.check_mode()
            self.check_armed()
            self.check_payload()
        pos = self.position()
        if pos is not None and not self.out:        # an out vehicle claims no space
            self.ctx.board.positions[self.id] = pos
        if self._program is None:
            self._program = self.program()
        try:
            next(self._program)
        except StopIteration:
            self.done = True
        if self.streaming:
            self.send_setpoint()

    def send_setpoint(self) -> None:
        raise NotImplementedError

    def take_control(self, mode: str | None) -> None:
        """From now on the vehicle must stay in `mode` (None: no longer watched)."""
        self.expect_mode = mode
        self._mode_seen = False
        self._armed_seen = False

    def check_mode(self) -> None:
        """Fail if the vehicle left the mode we fly in (its failsafe or a pilot took over)."""
        if self.expect_mode is None:
            return
        mode = self.link.tel.mode
        if mode == self.expect_mode:
            self._mode_seen = True
        elif self._mode_seen:
            raise self.fail(f"the vehicle left {self.expect_mode} (now {mode}): its failsafe "
                            "or a pilot took over — not fighting it" + self.vehicle_says(),
                            "mode_lost")

    def check_armed(self) -> None:
        """Fail (vehicle_lost) if the vehicle we fly disarms: its land detector found it on
        the ground where the plan has it in the air, or it fell."""
        if self.expect_mode is None:
            return
        armed = self.link.tel.armed
        if armed:
            self._armed_seen = True
        elif armed is False and self._armed_seen:
            raise self.fail("the vehicle disarmed while flying the plan" + self.vehicle_says(),
                            "vehicle_lost")

    def vehicle_says(self, within_s: float = 5.0) -> str:
        """The vehicle's latest STATUSTEXT of the last seconds (why it changed mode)."""
        texts = [txt for t, txt in list(self.link.tel.status_texts) if t >= self.now - within_s]
        return f"; the vehicle says: '{texts[-1]}'" if texts else ""

    def check_payload(self) -> None:
        """Fail (brick_lost) if a carried brick is gone; runners that carry override it."""

    def check_battery(self) -> None:
        """Fail (battery_low) when the battery falls below battery_min_pct while working."""
        pct = self.link.tel.battery_pct
        if (pct is not None and pct < self.cfg.battery_min_pct and self.streaming
                and self.expect_mode is not None):
            raise self.fail(f"battery at {pct:.0f} % (below battery_min_pct "
                            f"{self.cfg.battery_min_pct:g} %)", "battery_low")

    def program(self) -> Iterator:
        if not self._prepared:
            yield from self.prepare()
            self._prepared = True
        for action in self.actions:
            if action.id in self.ctx.board.finished:     # done under an earlier plan version
                continue
            if self.hold_after:
                yield from self.hover()
            yield from self.wait_for(action)
            yield from self.begin(action)
            yield from self.perform(action)
            self.end(action)
        if self.hold_after:
            yield from self.hover()
        yield from self.finish()

    # -- re-planning ----------------------------------------------------------------------
    def hold_now(self) -> None:
        """Drop whatever the runner was doing and hover (hold) where it is."""
        if self.regaining:
            return                            # it hovers once it has control back
        if self.current is not None:
            self.log("aborted", "for a re-plan")
        self.current = self.pending = None
        self.deadline = None
        self.waiting_supports = False
        self._program = self.hover()

    def hover(self) -> Iterator:
        """Hold position (still streaming, still making way for others) until the executor
        hands over a new plan; never returns on its own."""
        self.hold_after = False
        self.current = self.pending = None
        self.deadline = None
        self.hovering = True
        self.stop_motion()
        self.log("hover", "waiting for a new plan")
        while True:
            yield from self.idle()

    def regain(self) -> Iterator:
        """Take control back from a failsafe that left the vehicle hovering (PX4's HOLD
        after an offboard loss: a stalled stream or a link outage), then hover for the
        re-plan.  If the vehicle refuses, that is a mode_lost again (and it goes out)."""
        self.regaining = True
        if self.current is not None:
            self.log("aborted", "for a re-plan")
        self.current = self.pending = None
        self.deadline = None
        self.take_control(None)
        getattr(self, "hover_here", self.stop_motion)()     # from where it holds, no jump
        self.streaming = True
        control = modes.control_mode(self.cfg.autopilot)
        tout = self.cfg.timeouts
        result = yield from self.poll_command(self.link.mode_tracker(control, tout.command_s,
                                                                     tout.command_retries))
        self.regaining = False
        if not result.ok:
            raise self.fail(f"could not take control back ({result.describe()})", "mode_lost")
        self.take_control(control)
        self.log("regained", f"{control} again after the vehicle's failsafe hold")
        yield from self.hover()

    def stop_motion(self) -> None:
        """Come to rest where the vehicle is (runners override)."""

    def new_plan(self, actions: list[Action]) -> None:
        """Continue with a new action list; actions already finished are skipped."""
        self.actions = list(actions)
        self._program = None
        self.hovering = self.hold_after = False
        self.current = self.pending = None
        self.deadline = None
        self.done = False

    def retire(self, command: str, reason: str) -> None:
        """Out of the team: tell the vehicle `command` (LAND / HOLD / "" for nothing)."""
        self.out, self.out_reason = True, reason
        self.retired_t = self.t
        if command == "LAND" and self.cfg.type != "uav":
            command = "HOLD"                  # a rover has no LAND: it stops where it is
        self.current = self.pending = None
        self.deadline = None
        self._program = self._retire(command)

    def _retire(self, command: str) -> Iterator:
        """Tell the vehicle `command` (retrying while the link comes back, within
        RETIRE_GRACE_S), then wait (as long) for a UAV to be on the ground."""
        self.take_control(None)
        self.hovering = False
        tout = self.cfg.timeouts
        ok = False
        while command and not ok and self.t - self.retired_t < RETIRE_GRACE_S:
            result = yield from self.poll_command(self.link.mode_tracker(
                command, tout.command_s, tout.command_retries))
            ok = result.ok
            self.log("retire", f"{command} {'accepted' if ok else 'not confirmed: ' + result.describe()}")
            if not ok and result.status == "rejected":
                break                         # refused for good: its own failsafe must act
        if not command:
            self.log("retire", "not commanded (its own failsafe acts)")
        self.streaming = False
        tel = self.link.tel
        while self.cfg.type == "uav" and command == "LAND" and tel.armed \
                and tel.landed_state != ON_GROUND and self.t - self.retired_t < RETIRE_LAND_S:
            yield
        if self.cfg.type == "uav" and (tel.landed_state == ON_GROUND or not tel.armed):
            self.log("landed")

    def prepare(self) -> Iterator:
        return iter(())

    def finish(self) -> Iterator:
        return iter(())

    def perform(self, action: Action) -> Iterator:
        raise NotImplementedError

    # -- actions --------------------------------------------------------------------------
    def wait_for(self, action: Action) -> Iterator:
        """Hover (keep streaming) until every `after` action has really finished."""
        board = self.ctx.board
        self.pending = action
        if not board.ready(action.after):
            self.log("wait", "for " + ", ".join(board.waiting_for(action.after)), action.id)
            while not board.ready(action.after):
                yield from self.idle()

    def wait_for_supports(self, a: Action) -> Iterator:
        """Before a GW claims the space at the wall: wait (out of others' way) until the
        bricks its brick rests on are placed — holding the space while a support is still
        on its way would keep that support's carrier out (a deadlock seen in the fault
        campaign: a UAV holding B3.2 at the wall, the UGV with B2.1 waiting for space)."""
        pd = next((x for x in self.actions if x.brick == a.brick and x.action == "PD"), None)
        if pd is None:
            return
        board = self.ctx.board
        supports = [d for d in pd.after if d.count("/") == 2 and d.split("/")[2] != a.brick]
        if board.ready(supports):
            return
        self.log("wait", "for the supports " + ", ".join(board.waiting_for(supports)))
        since, deadline = self.now, self.deadline
        self.deadline = None                   # a dependency, not this action overrunning
        self.waiting_supports = True           # a re-plan's drain holds it at once
        while not board.ready(supports):       # (a support that fails is re-planned)
            yield from self.idle()
        self.waiting_supports = False
        if deadline is not None:
            self.deadline = deadline + self.now - since

    @property
    def brick(self) -> str | None:
        """The brick of the current (or awaited) action."""
        a = self.current or self.pending
        return a.brick if a else None

    def idle(self) -> Iterator:
        """One tick of waiting (runners may move out of others' way here)."""
        yield

    def begin(self, action: Action) -> Iterator:
        """Start the action; joint partners start together."""
        if action.partners:
            key = f"{action.brick}/{action.action}/start"
            r = self.ctx.board.meet(key, self.id, action.partners, self.now)
            while not r.complete:
                yield from self.idle()
        self.current = action
        self.pending = None
        self.ctx.board.start(action.id, self.t)
        self.deadline = self.now + action_timeout(action, self.cfg)
        self.log("start", action=action.id)
        return
        yield

    def end(self, action: Action) -> None:
        self.ctx.board.finish(action.id, self.t)
        self.log("done", action=action.id)
        self.current = None
        self.deadline = None

    def meet(self, step: str, duration: float = 0.0) -> Iterator:
        """Joint partners of the current action wait for each other at `step`."""
        a = self.current
        if a is None or not a.partners:
            return None
        r = self.ctx.board.meet(f"{a.brick}/{a.action}/{step}", self.id, a.partners, self.now,
                                duration)
        while not r.complete:
            yield
        return r

    def control_and_arm(self) -> Iterator:
        """Switch to the flavour's control mode (OFFBOARD / GUIDED), watch that it stays,
        and arm, retrying while the vehicle says it is not ready (up to timeouts.arm_s)."""
        tout = self.cfg.timeouts
        control = modes.control_mode(self.cfg.autopilot)
        yield from self.await_command(self.link.mode_tracker(control, tout.command_s,
                                                             tout.command_retries),
                                      f"switching to {control}")
        self.take_control(control)
        end = self.now + tout.arm_s
        while True:
            tracker = self.link.arm_tracker(True, tout.command_s, tout.command_retries)
            result = yield from self.poll_command(tracker)
            if result.ok:
                break
            if result.status == "unknown" or self.now + ARM_RETRY_S > end:
                raise self.fail(f"arming refused — {result.describe()}", "command_rejected")
            yield from self.wait(ARM_RETRY_S)
        self.log("armed")

    def await_command(self, tracker: CommandTracker, what: str) -> Iterator:
        """Poll a command (streaming goes on) until it is accepted/confirmed, or fail."""
        while True:
            result = tracker.poll()
            if result is not None:
                break
            yield
        if not result.ok:
            silence = self.link.silence_s(self.now)
            if result.result is None and silence > self.link.heartbeat_timeout_s:
                # no answer because nothing comes back at all: the link is what failed (the
                # tick's own check may not have fired yet: a sped-up run's loss floor)
                raise self.fail(f"link lost (nothing heard for {silence:.1f} s; {what} got "
                                f"{result.describe()})", "link_lost")
            raise self.fail(f"{what} failed — {result.describe()}", "command_rejected")
        return result

    def poll_command(self, tracker: CommandTracker) -> Iterator:
        while True:
            result = tracker.poll()
            if result is not None:
                return result
            yield

    def wait(self, seconds: float) -> Iterator:
        end = self.now + seconds
        while self.now < end:
            yield


def command_ok(result: CommandResult | None) -> bool:
    return result is not None and result.ok
