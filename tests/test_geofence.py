"""The executive's geofence, as properties: whatever plan and trajectory a runner is given,
what its send_setpoint puts on the wire lies inside the arena (UAV positions clamped, UGV
forward speeds that would leave it refused), and every episode is logged."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from executive.events import Board
from executive.geofence import Box, clamp_setpoint, limit_forward
from executive.log import ExecLog
from executive.preflight import Fence
from executive.runner import Context
from executive.trajectory import Limits, State, plan_motion
from executive.uav import UavRunner
from executive.ugv import UgvRunner
from mavlink_iface import frames
from mavlink_iface.telemetry import Telemetry

MISSIONS = Path(__file__).resolve().parent.parent / "configs" / "missions"

@pytest.fixture(scope="module")
def mission1():
    from planner.mission import load_mission
    return load_mission(MISSIONS / "paper_mission1.yaml")


coord = st.floats(-60.0, 60.0, allow_nan=False)
small = st.floats(-5.0, 5.0, allow_nan=False)
vec = st.tuples(coord, coord, st.floats(-10.0, 40.0, allow_nan=False))
svec = st.tuples(small, small, small)


@st.composite
def boxes(draw):
    x0 = draw(st.floats(-30.0, 0.0))
    y0 = draw(st.floats(-30.0, 0.0))
    return Fence(x0, x0 + draw(st.floats(2.0, 50.0)), y0, y0 + draw(st.floats(2.0, 50.0)),
                 draw(st.floats(2.0, 25.0)))


def inside(box: Box, p, tol=1e-9) -> bool:
    return (box.x_min - tol <= p[0] <= box.x_max + tol and box.y_min - tol <= p[1] <= box.y_max + tol
            and box.z_min - tol <= p[2] <= box.z_max + tol)


@given(boxes(), vec, svec, svec)
def test_clamped_setpoints_lie_inside_and_do_not_push_out(fence, p, v, a):
    box = Box.of(fence)
    lim = clamp_setpoint(p, v, a, box)
    assert inside(box, lim.pos, 0.0)
    if box.contains(p):
        assert lim.pos == p and lim.vel == v and lim.acc == a and not lim.clamped
    else:
        assert lim.clamped
    for k, (lo, hi) in enumerate(((box.x_min, box.x_max), (box.y_min, box.y_max),
                                  (box.z_min, box.z_max))):
        if lim.pos[k] == lo and p[k] < lo:
            assert lim.vel[k] >= 0 and lim.acc[k] >= 0
        if lim.pos[k] == hi and p[k] > hi:
            assert lim.vel[k] <= 0 and lim.acc[k] <= 0
    assert clamp_setpoint(lim.pos, lim.vel, lim.acc, box).pos == lim.pos      # idempotent


class FakeLink:
    def __init__(self, home=(0.0, 0.0, 0.0)):
        self.tel = Telemetry()
        self.home = home
        self.sent = []

    def send_position_target(self, pos, vel, acc, yaw):
        self.sent.append((pos, vel, acc))

    def send_body_velocity(self, forward, yaw_rate):
        self.sent.append((forward, yaw_rate))


def uav_runner(mission1, fence, home=(0.0, 0.0, 0.0)):
    cfg = replace(mission1.agent("uav1"), home=home)
    log = ExecLog()
    ctx = Context(Board(), log, {cfg.id: cfg}, fence=fence)
    link = FakeLink(home)
    return UavRunner(cfg, link, [], ctx), link, log


@settings(max_examples=60, deadline=None)
@given(boxes(), st.lists(vec, min_size=2, max_size=5), st.integers(0, 2 ** 31))
def test_a_runner_never_sends_a_setpoint_outside_the_arena(mission1, fence, targets, seed):
    """Random plans (legs between random targets, in and out of the arena), flown as ruckig
    trajectories sampled at 20 Hz: every sent setpoint is inside."""
    import random

    home = (fence.x_min + 1.0, fence.y_min + 1.0, 0.0)
    runner, link, log = uav_runner(mission1, fence, home)
    box = Box.of(fence)
    limits = Limits(3.0, 1.5, 1.5, 3.0)
    rng = random.Random(seed)
    state = State(targets[0])
    for goal in targets[1:]:
        motion = plan_motion(state, goal, limits)
        for k in range(max(2, int(motion.duration * 20) + 1)):
            runner.sp = motion.at(min(motion.duration, k / 20 + rng.random() * 0.01))
            runner.send_setpoint()
        state = State(goal)
    assert link.sent
    for pos_ned, _, _ in link.sent:
        assert inside(box, frames.ned_to_enu(pos_ned, home), 1e-6)
    # a target out by less than a micrometre (hypothesis found -6e-246) is not flown outside
    out = [p for p in targets if not inside(box, p, 1e-6)]
    events = [r.event for r in log.records]
    if out:
        assert "geofence" in events
    if not out and box.contains(targets[0]):
        assert "geofence" not in events


def test_clamping_is_logged_once_per_episode(mission1):
    fence = Fence(-10, 10, -10, 10, 8.0)
    runner, link, log = uav_runner(mission1, fence)
    for z in (5.0, 9.0, 9.5, 12.0, 6.0, 7.0, 11.0):
        runner.sp = State((0.0, 0.0, z), (0.0, 0.0, 1.0))
        runner.send_setpoint()
    assert [r.event for r in log.records] == ["geofence", "geofence_clear", "geofence"]
    assert "clamped at ceiling" in log.records[0].detail
    assert [round(-p[2], 6) for p, _, _ in link.sent] == [5.0, 8.0, 8.0, 8.0, 6.0, 7.0, 8.0]
    assert all(v[2] == 0.0 for p, v, _ in link.sent if -p[2] == 8.0)   # no climb feed-forward


def test_no_fence_no_change(mission1):
    runner, link, log = uav_runner(mission1, None)
    runner.sp = State((100.0, 0.0, 50.0))
    runner.send_setpoint()
    assert frames.ned_to_enu(link.sent[0][0], (0.0, 0.0, 0.0)) == (100.0, 0.0, 50.0)


@given(boxes(), coord, coord, st.floats(-math.pi, math.pi), st.floats(-2.0, 2.0))
def test_ugv_commands_never_carry_it_further_out(fence, x, y, yaw, forward):
    box = Box.of(fence)
    out, why = limit_forward(x, y, yaw, forward, box)
    assert out in (0.0, forward)
    nx, ny = x + out * math.cos(yaw), y + out * math.sin(yaw)
    d_now, d_next = box.outside_xy(x, y), box.outside_xy(nx, ny)
    assert d_next == 0.0 or d_next < d_now + 1e-9 or out == 0.0
    if out == 0.0 and forward != 0.0:
        assert why


def test_ugv_runner_stops_at_the_fence(mission1):
    fence = Fence(-10, 10, -10, 10, 8.0)
    cfg = mission1.agent("ugv1")
    log = ExecLog()
    link = FakeLink(cfg.home)
    runner = UgvRunner(cfg, link, [], Context(Board(), log, {cfg.id: cfg}, fence=fence))
    from ugv_iface.follower import Command

    runner.cmd = Command(1.0, 0.0)
    for x in (5.0, 9.5, 9.9):           # heading east (ENU yaw 0) towards x = 10
        link.tel.position_ned = frames.enu_to_ned((x, 0.0, 0.0), cfg.home)
        link.tel.yaw_ned = frames.yaw_enu_to_ned(0.0)
        runner.send_setpoint()
    assert [f for f, _ in link.sent] == [1.0, 0.0, 0.0]
    assert [r.event for r in log.records] == ["geofence"]
    runner.cmd = Command(-1.0, 0.0)     # backing away, into the arena: allowed
    runner.send_setpoint()
    assert link.sent[-1][0] == -1.0
