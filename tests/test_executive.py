"""The executive without a simulator: jerk-limited trajectories within limits, starts gated
by `after` events across agents (also when a partner is late), timeouts with clear
failures, the safe state, the execution log and the summary, the UGV path follower."""

from __future__ import annotations

import json
import math
import random
from dataclasses import replace

import pytest

from executive.events import Board
from executive.executor import Executive
from executive.log import ExecLog, read_log
from executive.runner import Runner
from executive.summary import format_summary, summarise
from executive.trajectory import Limits, State, plan_motion
from mavlink_iface.link import CommandResult
from mavlink_iface.telemetry import Telemetry
from planner.agent_config import AgentConfig, Timeouts
from planner.plan import Action, Metrics, Plan
from ugv_iface.follower import DriveLimits, PathFollower, Pose, arm_pose

LIM = Limits(v_xy=3.0, v_z=1.5, a=1.5, j=3.0)


# --- trajectories ------------------------------------------------------------------------

def _sample(motion, dt=0.01):
    n = int(motion.duration / dt) + 2
    return [motion.at(k * dt) for k in range(n)]


@pytest.mark.parametrize("seed", range(6))
def test_trajectory_respects_limits_and_reaches_the_goal(seed):
    rng = random.Random(seed)
    start = State((rng.uniform(-10, 10), rng.uniform(-10, 10), rng.uniform(0, 6)))
    goal = (rng.uniform(-10, 10), rng.uniform(-10, 10), rng.uniform(0, 6))
    m = plan_motion(start, goal, LIM)
    states = _sample(m)
    dt = 0.01
    for a, b in zip(states, states[1:]):
        assert math.hypot(a.vel[0], a.vel[1]) <= LIM.v_xy + 1e-6
        assert abs(a.vel[2]) <= LIM.v_z + 1e-6
        assert math.hypot(a.acc[0], a.acc[1]) <= LIM.a + 1e-6
        assert abs(a.acc[2]) <= LIM.a + 1e-6
        jerk = [(q - p) / dt for p, q in zip(a.acc, b.acc)]
        assert math.hypot(jerk[0], jerk[1]) <= LIM.j * 1.01 + 1e-6
    end = m.at(m.duration)
    assert math.dist(end.pos, goal) < 1e-6 and end.vel == (0.0, 0.0, 0.0)
    assert math.dist(m.at(0).pos, start.pos) < 1e-9


def test_trajectory_from_rest_is_a_straight_line():
    start, goal = State((0.0, 0.0, 4.0)), (6.0, 3.0, 4.0)
    m = plan_motion(start, goal, LIM)
    for s in _sample(m, 0.05):
        # cross-track distance from the segment
        assert abs(s.pos[0] * 3.0 - s.pos[1] * 6.0) / math.hypot(6, 3) < 1e-3


def test_minimum_duration_synchronises_partners():
    a = plan_motion(State((0.0, 0.0, 1.0)), (1.0, 0.0, 1.0), LIM)
    b = plan_motion(State((0.0, 0.0, 1.0)), (8.0, 0.0, 1.0), LIM)
    a2 = plan_motion(State((0.0, 0.0, 1.0)), (1.0, 0.0, 1.0), LIM, minimum_duration=b.duration)
    assert a.duration < b.duration
    assert a2.duration == pytest.approx(b.duration, abs=1e-6)


def test_same_displacement_same_duration_keeps_the_span():
    # joint partners: same motion shifted by the grip span stays exactly that span apart
    m1 = plan_motion(State((8.4, -12.0, 0.6)), (1.3, 0.0, 5.5), LIM, minimum_duration=9.0)
    m2 = plan_motion(State((9.6, -12.0, 0.6)), (2.5, 0.0, 5.5), LIM, minimum_duration=9.0)
    for k in range(91):
        p, q = m1.at(k * 0.1).pos, m2.at(k * 0.1).pos
        assert math.dist(p, q) == pytest.approx(1.2, abs=1e-6)


# --- a fake world: a manual clock, fake links, runners whose actions take set times --------

class StepClock:
    def __init__(self):
        self.t = 0.0

    def now(self) -> float:
        return self.t

    def sleep(self, dt: float) -> None:
        self.t += max(dt, 1e-4)


class Done:
    def __init__(self, command=176):
        self.command = command

    def poll(self):
        return CommandResult(self.command, "accepted", 0, 1)


class FakeLink:
    def __init__(self, clock, silent_after: float | None = None):
        self.clock = clock
        self.tel = Telemetry(position_ned=(0.0, 0.0, 0.0), heartbeat_t=0.0)
        self.silent_after = silent_after
        self.modes: list[str] = []

    def alive(self, now=None) -> bool:
        now = self.clock.now() if now is None else now
        return self.silent_after is None or now < self.silent_after + 3.0

    def silence_s(self, now=None) -> float:
        now = self.clock.now() if now is None else now
        return 0.0 if self.alive(now) else now - self.silent_after

    def mode_tracker(self, name, *a, **k):
        self.modes.append(name)
        return Done()

    def send_position_target(self, *a, **k):
        pass


class TimedRunner(Runner):
    """Each action takes durations[action id] seconds (the planned time by default)."""

    durations: dict[str, float] = {}

    def send_setpoint(self) -> None:
        pass

    def perform(self, action):
        yield from self.wait(self.durations.get(action.id, action.end_s - action.start_s))


def cfg(agent: str, **kw) -> AgentConfig:
    return AgentConfig(id=agent, type="uav", url="udpout://127.0.0.1:1", system_id=1,
                       setpoint_rate_hz=20.0, **kw)


def act(agent, kind, brick, start, end, after=(), partners=()):
    return Action(f"{agent}/{kind}/{brick}", agent, kind, brick, "red", start, end,
                  (0.0, 0.0, 0.1), 0.0, tuple(partners), tuple(after))


def make_plan(actions: list[Action]) -> Plan:
    agents: dict = {}
    for a in actions:
        agents.setdefault(a.agent, {"type": "uav", "actions": []})["actions"].append(a)
    makespan = max(a.end_s for a in actions)
    return Plan("test", "0" * 64, {"name": "test"}, {}, Metrics(0, makespan, 0, 0, 0, 0, 0, 0),
                agents, {a.brick: {"colour": "red"} for a in actions})


def run(plan, durations=None, silent=None, timeouts=None, log_path=None):
    clock = StepClock()
    configs = {a: cfg(a, timeouts=timeouts or Timeouts()) for a in plan.agents}
    links = {a: FakeLink(clock, (silent or {}).get(a)) for a in plan.agents}
    log = ExecLog(log_path)
    TimedRunner.durations = durations or {}

    def factory(plan, configs, links, ctx):
        return [TimedRunner(configs[a], links[a], e["actions"], ctx)
                for a, e in plan.agents.items()]

    ex = Executive(plan, configs, links, clock, log, runner_factory=factory)
    outcome = ex.run()
    log.close()
    return outcome, log, links


def events(log, event):
    return {r.action: r.t for r in log.records if r.event == event}


def test_after_dependencies_gate_starts_across_agents():
    a1 = act("uav1", "GP", "B1", 0, 10)
    a2 = act("uav2", "GP", "B2", 0, 5, after=(a1.id,))
    outcome, log, _ = run(make_plan([a1, a2]))
    assert outcome.ok
    start, done = events(log, "start"), events(log, "done")
    assert start[a2.id] >= done[a1.id]


def test_a_late_partner_delays_the_start_beyond_the_planned_time():
    # planned: uav2 starts at 10 s; uav1's action really takes 25 s, so uav2 must wait
    a1 = act("uav1", "PD", "B1", 0, 10)
    a2 = act("uav2", "PD", "B2", 10, 20, after=(a1.id,))
    outcome, log, _ = run(make_plan([a1, a2]), durations={a1.id: 25.0})
    assert outcome.ok
    start, done = events(log, "start"), events(log, "done")
    assert done[a1.id] == pytest.approx(25.0, abs=0.2)
    assert start[a2.id] >= done[a1.id] > 10.0
    waits = [r for r in log.records if r.event == "wait"]
    assert waits and a1.id in waits[0].detail


def test_an_early_finish_starts_the_dependent_before_its_planned_time():
    a1 = act("uav1", "GW", "B1", 0, 10)
    a2 = act("uav2", "GW", "B2", 10, 20, after=(a1.id,))
    outcome, log, _ = run(make_plan([a1, a2]), durations={a1.id: 4.0})
    assert events(log, "start")[a2.id] == pytest.approx(4.0, abs=0.2)


def test_joint_partners_start_together():
    pre = act("uav2", "GP", "B0", 0, 5)
    j1 = act("uav1", "GP", "B3", 0, 8, partners=("uav2",))
    j2 = act("uav2", "GP", "B3", 5, 13, after=(pre.id,), partners=("uav1",))
    outcome, log, _ = run(make_plan([j1, pre, j2]), durations={pre.id: 9.0})
    start = events(log, "start")
    assert start[j1.id] == pytest.approx(start[j2.id], abs=0.06)
    assert start[j1.id] >= 9.0


def test_action_timeout_is_a_clear_failure_and_every_vehicle_is_made_safe():
    a1 = act("uav1", "PU", "B1", 0, 10)
    b1 = act("uav2", "PU", "B2", 0, 10)
    t = Timeouts(action_factor=1.5, action_margin_s=5.0)
    outcome, log, links = run(make_plan([a1, b1]), durations={a1.id: 1000.0}, timeouts=t)
    assert not outcome.ok
    assert outcome.failed_agent == "uav1"
    assert "uav1/PU/B1: timed out after 20.0 s (planned 10.0 s, limit 20.0 s)" in outcome.failure
    for link in links.values():
        assert link.modes[:1] == ["HOLD"]
    assert any(r.event == "failed" and r.action == a1.id for r in log.records)


def test_link_lost_mid_action_fails_naming_the_vehicle():
    a1 = act("uav1", "GW", "B1", 0, 30)
    outcome, log, links = run(make_plan([a1]), silent={"uav1": 5.0})
    assert not outcome.ok
    assert "uav1/GW/B1: link lost (nothing heard for" in outcome.failure
    assert any("link lost" in line for line in outcome.safe_state)


class Unanswered:
    def poll(self):
        return CommandResult(21, "unknown", None, 4)


def _await(silence_s: float):
    from types import SimpleNamespace

    from executive.runner import ActionFailed
    link = SimpleNamespace(heartbeat_timeout_s=3.0, silence_s=lambda now: silence_s)
    me = SimpleNamespace(link=link, now=100.0, id="uav2", current=None)
    me.fail = lambda reason, kind: ActionFailed("uav2", "", reason, kind)
    with pytest.raises(ActionFailed) as exc:
        for _ in Runner.await_command(me, Unanswered(), "landing"):
            pass
    return exc.value


def test_a_command_unanswered_on_a_silent_link_is_a_lost_link():
    # a dead vehicle's landing command ran out of attempts before the tick's link check
    # (whose floor is longer in a sped-up run): the failure says what really failed
    lost = _await(10.5)
    assert lost.kind == "link_lost"
    assert lost.reason.startswith("link lost (nothing heard for 10.5 s; landing got ")
    refused = _await(0.2)              # the link is up: the vehicle did not answer this one
    assert refused.kind == "command_rejected" and refused.reason.startswith("landing failed")


def test_log_lines_and_summary(tmp_path):
    a1 = act("uav1", "GP", "B1", 0, 10)
    a2 = act("uav1", "PD", "B1", 10, 20, after=(a1.id,))
    b1 = act("uav2", "PD", "B2", 0, 12, after=(a1.id,))
    path = tmp_path / "run.jsonl"
    plan = make_plan([a1, a2, b1])
    outcome, log, _ = run(plan, durations={a1.id: 8.0, a2.id: 12.0, b1.id: 3.0}, log_path=path)
    lines = [json.loads(x) for x in path.read_text().splitlines()]
    assert {"t", "agent", "action", "event", "pos"} <= set(lines[0])
    assert [r.event for r in read_log(path)] == [r.event for r in log.records]
    s = summarise(plan, log.records)
    assert s.ok and s.executed_makespan_s == pytest.approx(20.0, abs=0.2)
    assert s.planned_makespan_s == 20.0
    assert s.bricks_placed == ["B1", "B2"]
    by_id = {a.id: a for a in s.actions}
    assert by_id[a1.id].delay_s == pytest.approx(-2.0, abs=0.2)
    assert by_id[b1.id].delay_s == pytest.approx(-1.0, abs=0.2)   # ends 11, planned 12
    text = format_summary(s)
    assert "executed makespan 20.1 s against 20.0 s planned (ratio 1.00" in text
    assert "bricks placed: 2/2" in text
    entries = s.executed_entries()
    assert {e["id"] for e in entries} == {a1.id, a2.id, b1.id}


def test_summary_of_an_incomplete_run_says_so():
    a1 = act("uav1", "PD", "B1", 0, 10)
    plan = make_plan([a1])
    s = summarise(plan, [], failure="uav1/PD/B1: boom")
    assert not s.ok and s.executed_makespan_s is None
    assert "FAILED: uav1/PD/B1: boom" in format_summary(s)


# --- the board ---------------------------------------------------------------------------

def test_leases_keep_non_partners_apart_and_let_partners_share():
    from executive.airspace import Lease, disc
    b = Board()
    air = b.airspace

    def at(holder, x, group=None):
        return (Lease(holder, disc((x, 0.0), 0.2), (3.9, 4.1), f"at {x}", group),)
    assert air.request("uav1", at("uav1", 0.3), 1.0)
    assert not air.request("uav2", at("uav2", 1.5), 2.0)          # 1.2 m apart: too close
    assert air.blockers("uav2") == [("uav1", "at 0.3")]
    air.keep_only("uav1", [])
    assert air.request("uav2", at("uav2", 1.5), 2.0)
    air.keep_only("uav2", [])
    # joint partners of one brick: granted together, never in conflict with each other
    assert not air.request("uav1", at("uav1", 1.3, "B1.3"), 3.0, group="B1.3", members=("uav2",))
    assert air.request("uav2", at("uav2", 2.5, "B1.3"), 3.0, group="B1.3", members=("uav1",))
    assert air.granted("uav1", at("uav1", 1.3, "B1.3"))


def test_rendezvous_completes_when_all_members_arrive():
    b = Board()
    r = b.meet("B1.3/GP/start", "uav1", ("uav2",), 1.0, 4.0)
    assert not r.complete
    r = b.meet("B1.3/GP/start", "uav2", ("uav1",), 2.5, 6.0)
    assert r.complete and r.start_t == 2.5 and r.duration == 6.0


# --- the UGV path follower ---------------------------------------------------------------

def test_path_follower_drives_a_unicycle_to_the_arm_pose():
    lim = DriveLimits(v=1.2, a=0.5, j=1.0, yaw_rate=0.8)
    goal = arm_pose((3.0, 0.0), 0.0, (0.0, 1.0))
    assert (goal.x, goal.y) == pytest.approx((3.0, -1.0))
    f = PathFollower(goal, lim)
    x, y, yaw, v, w = -2.0, -2.0, 0.0, 0.0, 0.0
    dt, t = 0.02, 0.0
    speeds = []
    while t < 120:
        c = f.command(t, Pose(x, y, yaw))
        if c.done:
            break
        v += max(-lim.a * dt, min(lim.a * dt, c.forward - v))   # the vehicle's own ramp
        w = c.yaw_rate
        x += v * math.cos(yaw) * dt
        y += v * math.sin(yaw) * dt
        yaw += w * dt
        speeds.append(c.forward)
        t += dt
    assert f.phase == "done"
    assert math.hypot(x - goal.x, y - goal.y) < 0.05
    assert abs(math.remainder(yaw - goal.yaw, 2 * math.pi)) < 0.02
    assert max(speeds) <= lim.v + 1e-9
    # smooth: commanded speed changes by at most a_max·dt per step (+ feedback slack)
    assert max(abs(b - a) for a, b in zip(speeds, speeds[1:])) < 0.1


def test_agent_config_timeouts_make_the_action_limit():
    from executive.runner import action_timeout

    a = act("uav1", "GP", "B1", 10, 30)
    c = replace(cfg("uav1"), timeouts=Timeouts(action_factor=2.0, action_margin_s=20.0))
    assert action_timeout(a, c) == 60.0


class InterruptedRunner(TimedRunner):
    def perform(self, action):
        yield from self.wait(3.0)
        raise KeyboardInterrupt


def test_ctrl_c_holds_then_lands_every_vehicle_and_says_so():
    a1 = act("uav1", "GW", "B1", 0, 10)
    b1 = act("uav2", "GW", "B2", 0, 10)
    plan = make_plan([a1, b1])
    clock = StepClock()
    configs = {a: cfg(a) for a in plan.agents}
    links = {a: FakeLink(clock) for a in plan.agents}
    for link in links.values():
        link.tel.armed = True
        link.tel.landed_state = 2                  # in the air
    said = []

    def factory(plan, configs, links, ctx):
        return [InterruptedRunner(configs[a], links[a], e["actions"], ctx)
                for a, e in plan.agents.items()]

    ex = Executive(plan, configs, links, clock, ExecLog(), say=said.append,
                   runner_factory=factory)
    for link in links.values():                    # the vehicles land when told to
        orig = link.mode_tracker

        def land_when_told(name, *a, _link=link, _orig=orig, **k):
            if name == "LAND":
                _link.tel.landed_state = 1
            return _orig(name, *a, **k)
        link.mode_tracker = land_when_told
    outcome = ex.run()
    assert not outcome.ok and outcome.failure == "interrupted (Ctrl-C)"
    assert all(link.modes == ["HOLD", "LAND"] for link in links.values())
    assert "bringing every vehicle to a safe state: hold, then land" in said
    assert all("landed" in line for line in outcome.safe_state)


class ModeWatchingRunner(TimedRunner):
    def perform(self, action):
        self.link.tel.mode = "OFFBOARD"
        self.take_control("OFFBOARD")
        yield from self.wait(2.0)
        self.link.tel.mode = "HOLD"          # e.g. PX4's offboard-loss failsafe
        yield from self.wait(5.0)


def test_leaving_the_control_mode_is_a_clear_failure():
    a1 = act("uav1", "GW", "B1", 0, 10)
    plan = make_plan([a1])
    clock = StepClock()
    configs = {"uav1": cfg("uav1")}
    links = {"uav1": FakeLink(clock)}

    def factory(plan, configs, links, ctx):
        return [ModeWatchingRunner(configs["uav1"], links["uav1"], plan.agents["uav1"]["actions"],
                                   ctx)]

    outcome = Executive(plan, configs, links, clock, ExecLog(), runner_factory=factory).run()
    assert not outcome.ok
    assert "uav1/GW/B1: the vehicle left OFFBOARD (now HOLD)" in outcome.failure


def test_vehicle_clock_runs_at_the_vehicles_rate_and_stays_continuous(monkeypatch):
    import executive.clock as clk

    wall = [100.0]
    monkeypatch.setattr(clk.time, "monotonic", lambda: wall[0])

    class Vehicle:
        boot_time = None

    v = Vehicle()
    c = clk.VehicleClock()
    c.attach(v)
    readings = []
    for k in range(60):                       # the vehicle's clock runs 5x the wall
        wall[0] = 100.0 + 0.1 * k
        v.boot_time = (int(5000 * 0.1 * k), wall[0])
        readings.append(c.now())
    assert c.rate == pytest.approx(5.0, rel=1e-3)
    assert all(b >= a for a, b in zip(readings, readings[1:]))
    assert readings[-1] - readings[-11] == pytest.approx(5.0, rel=1e-3)   # 1 wall s = 5 s


class BuggyRunner(TimedRunner):
    def perform(self, action):
        yield from self.wait(1.0)
        raise ZeroDivisionError("division by zero")


def test_an_unexpected_error_still_ends_in_the_safe_state():
    a1 = act("uav1", "GW", "B1", 0, 10)
    plan = make_plan([a1])
    clock = StepClock()
    configs = {"uav1": cfg("uav1")}
    links = {"uav1": FakeLink(clock)}

    def factory(plan, configs, links, ctx):
        return [BuggyRunner(configs["uav1"], links["uav1"], plan.agents["uav1"]["actions"], ctx)]

    outcome = Executive(plan, configs, links, clock, ExecLog(), runner_factory=factory).run()
    assert not outcome.ok and "internal error: ZeroDivisionError" in outcome.failure
    assert links["uav1"].modes[:1] == ["HOLD"]


def test_a_gw_does_not_take_the_wall_before_its_supports_are_placed(monkeypatch):
    # B2 rests on B1 (its PD waits for B1's PD). The GW of B2 may fly only once B1 is on
    # the wall: holding the space there earlier kept B1's carrier out (a deadlock of the
    # fault campaign). The UGV's B1 is slow (PD ends at 40 s instead of 20 s).
    def perform(self, action):
        if action.action == "GW":
            yield from self.wait_for_supports(action)
        yield from self.wait(self.durations.get(action.id, action.end_s - action.start_s))

    monkeypatch.setattr(TimedRunner, "perform", perform)
    b1 = [act("ugv1", k, "B1", 5 * i, 5 * i + 5) for i, k in enumerate(("GP", "PU", "GW", "PD"))]
    for i in range(1, 4):
        b1[i] = replace(b1[i], after=(b1[i - 1].id,))
    gp2 = act("uav1", "GP", "B2", 0, 5)
    pu2 = act("uav1", "PU", "B2", 5, 10, after=(gp2.id,))
    gw2 = act("uav1", "GW", "B2", 10, 15, after=(pu2.id,))
    pd2 = act("uav1", "PD", "B2", 20, 25, after=(gw2.id, b1[3].id))
    outcome, log, _ = run(make_plan(b1 + [gp2, pu2, gw2, pd2]),
                          durations={b1[3].id: 25.0})
    assert outcome.ok, outcome.failure
    waits = [r for r in log.records if r.event == "wait" and r.action == gw2.id]
    assert waits and "for the supports ugv1/PD/B1" in waits[0].detail
    done = {r.action: r.t for r in log.records if r.event == "done"}
    start = {r.action: r.t for r in log.records if r.event == "start"}
    assert done[gw2.id] >= done[b1[3].id] + 5.0 - 0.1     # flew only after B1 was placed
    assert start[pd2.id] >= done[gw2.id]
