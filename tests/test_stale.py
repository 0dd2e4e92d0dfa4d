"""Stale setpoints: a descent's setpoints, frozen at any instant (a link outage), must not
bring the copter below its goal by more than the allowed overshoot; and a vehicle that
disarms under the executive is reported lost at once."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from executive import stale
from executive.runner import ActionFailed, Runner
from executive.trajectory import Limits, State, plan_motion
from mavlink_iface.telemetry import Telemetry
from planner.agent_config import Gripper
from sitl_mock.multicopter import Limits as MockLimits
from sitl_mock.multicopter import Multicopter, Target

TOP, GOAL, DT = 5.7, 0.5, 0.02


LIMITS = Limits(3.0, 1.5, 2.5, 5.0)
FLOOR = GOAL - Gripper().compliance


def descent(how: str):
    motion = plan_motion(State((0.0, 0.0, TOP)), (0.0, 0.0, GOAL), LIMITS)
    return stale.slowed(motion, FLOOR) if how == "slowed" else motion


def fly(how: str, kp: float, freeze_at: float = float("inf"), after: float = 20.0):
    """Fly the descent TOP -> GOAL in the mock's copter model, streaming setpoints until
    `freeze_at` (the executive's way: "slowed" also caps each setpoint), then keep the last
    one: (lowest height reached, time the copter first held within 2.5 cm of the goal)."""
    motion = descent(how)
    copter = Multicopter((0.0, 0.0, TOP), 0.0, MockLimits(3.0, 1.5, 2.5, 1.0), kp=kp,
                         accel_lag_s=0.1)
    t, low, sp, near = 0.0, TOP, None, None
    end = min(freeze_at, motion.duration) + after
    while t < end:
        if t <= freeze_at:
            sp = motion.at(t)
            if how != "raw":
                sp = stale.cap_descent(sp, FLOOR)
        copter.step(DT, Target(pos=sp.pos, vel=sp.vel, acc=sp.acc), True)
        low = min(low, copter.z)
        if abs(copter.z - GOAL) > 0.025:
            near = None
        elif near is None:
            near = t
        t += DT
    return low, near


FREEZES = [0.25 * k for k in range(1, 28)]          # all through the descent


@pytest.mark.parametrize("how", ["slowed", "capped"])
@pytest.mark.parametrize("kp", [1.0, 1.2, 2.0])
def test_a_descent_frozen_at_any_instant_stays_above_its_floor(how, kp):
    lows = [fly(how, kp, f)[0] for f in FREEZES]
    # the rest point is >= the floor; the model's own lag may add a centimetre or two
    assert min(lows) >= FLOOR - 0.03, min(lows)


def test_without_the_rule_a_frozen_descent_sits_down_below_its_goal():
    # the hazard the rule removes (the outage test's uav2 reached the ground this way)
    lows = [fly("raw", 1.0, f)[0] for f in FREEZES]
    assert min(lows) < GOAL - 0.4, min(lows)


def test_the_slowed_descent_costs_about_a_second_and_is_tracked():
    raw, slow = descent("raw"), descent("slowed")
    assert 0.3 < slow.duration - raw.duration < 1.8, (raw.duration, slow.duration)
    for a, b in zip(FREEZES, FREEZES[1:]):        # the same path, downwards all the way
        assert slow.at(b).pos[2] <= slow.at(a).pos[2] + 1e-9
    assert slow.at(slow.duration).pos == raw.at(raw.duration).pos
    # the copter is near its goal when the slowed setpoints arrive, as with raw ones
    for how, motion in (("raw", raw), ("slowed", slow)):
        near = fly(how, 1.2)[1]
        assert near is not None and near - motion.duration < 1.0, (how, near, motion.duration)
    stretched = stale.slowed(plan_motion(State((0.0, 0.0, TOP)), (0.0, 0.0, GOAL), LIMITS),
                             FLOOR, duration=slow.duration + 2.0)
    assert stretched.duration == pytest.approx(slow.duration + 2.0, abs=0.02)
    assert all(stale.rest_z(stretched.at(0.1 * k)) >= FLOOR - 1e-6 for k in range(100))


def test_the_cap_keeps_upward_and_slow_setpoints_as_they_are():
    up = State((0.0, 0.0, 1.0), (0.5, 0.0, 1.2), (0.0, 0.0, -1.0))
    assert stale.cap_descent(up, 0.9) == up
    slow = State((0.0, 0.0, 2.0), (0.0, 0.0, -1.0), (0.0, 0.0, -0.5))
    assert stale.cap_descent(slow, 0.5) == slow                 # rest 1.0 >= 0.5
    fast = stale.cap_descent(State((1.0, 2.0, 1.0), (0.3, 0.0, -1.5), (0.1, 0.0, -0.4)), 0.4)
    assert fast.pos == (1.0, 2.0, 1.0) and fast.vel == (0.3, 0.0, pytest.approx(-0.6))
    assert fast.acc == (0.1, 0.0, 0.0)                  # no downward push where capped
    assert stale.rest_z(fast) == pytest.approx(0.4)
    below = stale.cap_descent(State((0.0, 0.0, 0.2), (0.0, 0.0, -0.3)), 0.4)
    assert below.vel[2] == 0.0


def runner_with(armed_seq, expect="OFFBOARD"):
    tel = Telemetry()
    fake = SimpleNamespace(id="uav2", current=None, now=10.0, expect_mode=expect,
                           _armed_seen=False, link=SimpleNamespace(tel=tel))
    fake.fail = lambda reason, kind="internal": Runner.fail(fake, reason, kind)
    fake.vehicle_says = lambda: Runner.vehicle_says(fake)
    for armed in armed_seq:
        tel.armed = armed
        Runner.check_armed(fake)
    return fake


def test_a_vehicle_that_disarms_under_the_executive_is_lost():
    runner_with([False, False, True, True])            # armed late: nothing wrong
    runner_with([True, False], expect=None)            # not flown by us (landing, out)
    with pytest.raises(ActionFailed) as err:
        runner_with([True, True, False])
    assert err.value.kind == "vehicle_lost" and "disarmed" in err.value.reason
