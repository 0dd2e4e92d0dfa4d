"""Flying real autopilots: the settle rule on noisy and drifting vehicles, the UGV follower
on a rover with a dead band and a cross-track error, telemetry requested (and re-requested
after a reboot) from the mock's ArduPilot flavour that streams nothing by itself,
preflight naming a message that never arrives, the ground height learned at rest, the
tolerances section of the agent config, and the realistic mock itself."""

from __future__ import annotations

import math
import random
import time

import pytest

from executive.preflight import check_telemetry, learn_ground
from executive.settle import SettleRule, SettleWindow
from mavlink_iface.link import Link
from mavlink_iface.streams import RESULT_UNSUPPORTED, StreamRequester, required
from planner.agent_config import Tolerances, parse_agent_config
from sitl_mock import Realism, Simulation
from sitl_mock.client import Client
from sitl_mock.multicopter import Limits, Multicopter, Target
from sitl_mock.realism import Disturbances
from sitl_mock.rover import Rover
from ugv_iface.follower import DriveLimits, PathFollower, Pose

RULE = SettleRule.from_tolerances(Tolerances())


# --- the settle rule -----------------------------------------------------------------------

def feed(rule, samples):
    w = SettleWindow(rule)
    verdicts = []
    for t, err, vel in samples:
        w.add(t, err, vel)
        verdicts.append(w.verdict())
    return verdicts


def test_the_settle_tolerance_is_half_the_wall_slot_tolerance_in_every_axis():
    assert RULE.tol_xy == pytest.approx(0.025) and RULE.tol_z == RULE.tol_xy


def test_a_noisy_hovering_vehicle_settles():
    rng = random.Random(1)
    # 1.5 cm off target, 1 cm of noise per axis per sample, 1 cm/s velocity noise, 5 Hz
    samples = [(k * 0.2, (0.015 + rng.gauss(0, 0.01), rng.gauss(0, 0.01), rng.gauss(0, 0.01)),
                (rng.gauss(0, 0.01), rng.gauss(0, 0.01), rng.gauss(0, 0.01)))
               for k in range(15)]
    verdicts = feed(RULE, samples)
    assert not verdicts[0].settled            # one sample is not enough
    assert any(v.settled for v in verdicts)
    # single samples exceed the tolerance, the window's median does not
    assert max(math.hypot(e[0], e[1]) for _, e, _ in samples) > RULE.tol_xy


def test_a_drifting_vehicle_does_not_settle():
    # drifting at 4 cm/s straight through the target, speed reported truthfully
    samples = [(k * 0.2, (-0.1 + 0.04 * k * 0.2, 0.0, 0.0), (0.04, 0.0, 0.0)) for k in range(25)]
    verdicts = feed(RULE, samples)
    assert not any(v.settled for v in verdicts)
    # while passing the target the median error is within tolerance: the drift rules it out
    assert any(v.error_xy <= RULE.tol_xy for v in verdicts[8:])


def test_a_vehicle_held_off_target_is_steady_but_not_settled():
    rng = random.Random(2)
    samples = [(k * 0.2, (0.035 + rng.gauss(0, 0.005), rng.gauss(0, 0.005), 0.0),
                (rng.gauss(0, 0.005), 0.0, 0.0)) for k in range(10)]
    v = feed(RULE, samples)[-1]
    assert v.steady and not v.settled
    assert v.error[0] == pytest.approx(0.035, abs=0.005)


def test_the_vertical_rule_is_as_tight_as_the_horizontal():
    samples = [(k * 0.2, (0.0, 0.0, 0.04), (0.0, 0.0, 0.0)) for k in range(10)]
    assert not feed(RULE, samples)[-1].settled


def test_a_vehicle_still_closing_in_is_not_steady():
    # 4 cm off, converging at 3 cm/s: correcting now would overshoot
    samples = [(k * 0.2, (0.04, 0.0, 0.0), (-0.03, 0.0, 0.0)) for k in range(10)]
    assert not feed(RULE, samples)[-1].steady


# --- the UGV follower on a rover with a dead band ------------------------------------------

def drive(follower, x, y, yaw, dead_band=0.08, bias=0.02, yaw_dead_band=0.02, side_slip=0.0,
          t_max=120.0, trace=None):
    lim = follower.lim
    v = 0.0
    dt, t = 0.02, 0.0
    while t < t_max:
        c = follower.command(t, Pose(x, y, yaw))
        if c.done or c.failed:
            return c, Pose(x, y, yaw)
        speed = 0.0 if abs(c.forward) < dead_band else c.forward - math.copysign(bias, c.forward)
        v += max(-lim.a * dt, min(lim.a * dt, speed - v))
        w = 0.0 if abs(c.yaw_rate) < yaw_dead_band else c.yaw_rate
        x += v * math.cos(yaw) * dt - side_slip * math.sin(yaw) * dt * (abs(v) > 0.05)
        y += v * math.sin(yaw) * dt + side_slip * math.cos(yaw) * dt * (abs(v) > 0.05)
        yaw += w * dt
        t += dt
        if trace is not None:
            trace.append(Pose(x, y, yaw))
    return None, Pose(x, y, yaw)


LIM = DriveLimits(v=1.2, a=0.5, j=1.0, yaw_rate=0.8)
GOAL = Pose(3.0, -1.0, 0.0)


def test_without_a_speed_floor_a_rover_with_a_dead_band_never_gets_there():
    f = PathFollower(GOAL, LIM, tol_m=0.02, tol_yaw=0.01)
    c, _ = drive(f, -2.0, -2.0, 0.0, t_max=300.0)
    assert c is not None and not c.done     # the rover stalls short of the goal ...
    assert c.failed.startswith("did not reach the goal pose after 3 approach(es)")  # ... named


def test_the_follower_converges_on_a_rover_with_a_dead_band():
    f = PathFollower(GOAL, LIM, tol_m=0.02, tol_yaw=0.01, min_speed=0.12, min_yaw_rate=0.06)
    c, pose = drive(f, -2.0, -2.0, 0.0)
    assert c is not None and c.done
    along, cross, head = f.errors(pose)
    assert abs(along) <= 0.02 and abs(cross) <= 0.02 and abs(head) <= 0.01


def test_a_cross_track_error_at_the_end_is_driven_out():
    # the rover slips sideways while it moves: the line ends 4-5 cm beside the goal
    f = PathFollower(GOAL, LIM, tol_m=0.02, tol_yaw=0.01, min_speed=0.12, min_yaw_rate=0.06)
    c, pose = drive(f, -2.0, -1.0, 0.0, side_slip=0.01)
    assert c is not None and c.done, c
    assert f.approaches >= 2                  # finished only after a second approach
    along, cross, _ = f.errors(pose)
    assert abs(along) <= 0.02 and abs(cross) <= 0.02


def test_a_drive_that_cannot_reach_its_goal_fails_with_the_errors():
    f = PathFollower(GOAL, LIM, tol_m=0.02, tol_yaw=0.01, min_speed=0.12, min_yaw_rate=0.06,
                     attempts=2)
    c, _ = drive(f, -2.0, -1.0, 0.0, side_slip=0.2)
    assert c is not None and not c.done
    assert "did not reach the goal pose after 2 approach(es)" in c.failed
    assert "cross-track" in c.failed


# --- telemetry requests ---------------------------------------------------------------------

class SimClockView:
    def __init__(self, sim):
        self.sim = sim
        self.speedup = sim.clock.speedup

    def now(self):
        return self.sim.clock.now()

    def sleep(self, dt):
        time.sleep(max(0.0, dt) / self.speedup)


@pytest.fixture
def ardupilot(mission1):
    sim = Simulation.from_mission(mission1, speedup=5.0, flavour="ardupilot",
                                  ports={a.id: 0 for a in mission1.agents}, realism=Realism())
    with sim:
        yield sim


def link_to(sim, agent, flavour="ardupilot"):
    v = sim.vehicle(agent)
    return Link(agent, f"udpout://127.0.0.1:{v.port}", v.system_id, SimClockView(sim),
                flavour=flavour, vehicle=v.kind).open()


def test_the_ardupilot_flavour_streams_nothing_until_asked(ardupilot):
    v = ardupilot.vehicle("uav1")
    with Client(v.port, v.system_id) as c:
        assert c.wait("HEARTBEAT", timeout=3) is not None
        assert c.wait("LOCAL_POSITION_NED", timeout=1.0) is None
        assert c.wait("EXTENDED_SYS_STATE", timeout=0.2) is None
        # the old way works too: REQUEST_DATA_STREAM for the POSITION group
        c.mav.request_data_stream_send(v.system_id, 1, 6, 10, 1)
        assert c.wait("LOCAL_POSITION_NED", timeout=2.0) is not None


def test_the_link_asks_for_its_telemetry_and_asks_again_after_a_reboot(ardupilot):
    v = ardupilot.vehicle("uav1")
    link = link_to(ardupilot, "uav1")
    try:
        link.connect(5.0)
        clock = link.clock
        end = clock.now() + 10.0
        need = required("uav", True)
        while clock.now() < end and any(w.name not in link.tel.received for w in need):
            clock.sleep(0.1)
        assert all(w.name in link.tel.received for w in need)
        asked = v.requests["message_interval"]
        assert asked >= len(need)
        assert link.streams.acks.get("accepted", 0) >= len(need)
        # reboot: the vehicle goes silent, comes back with time_boot_ms from 0 and rate 0
        assert link.command(246, (1.0,)).ok
        t_reboot = clock.now()
        ardupilot.wait_until(t_reboot + 6.0, timeout_wall=10)
        assert v.rebooting_until is None and v.boot_t0 >= t_reboot
        end = clock.now() + 10.0
        while clock.now() < end and not all(
                link.tel.received.get(w.name, 0.0) > v.boot_t0 + 0.5 for w in need):
            clock.sleep(0.1)
        assert v.requests["message_interval"] > asked       # asked again ...
        assert all(link.tel.received[w.name] > v.boot_t0 + 0.5 for w in need)   # ... and sent
        assert link.streams.reason.startswith(("heartbeat back after", "streams stopped"))
    finally:
        link.close()


def test_an_unsupported_interval_request_falls_back_to_data_streams():
    sent = {"interval": [], "stream": []}
    r = StreamRequester("uav", "ardupilot", lambda m, us: sent["interval"].append(m),
                        lambda s, hz: sent["stream"].append(s))
    r.restart(0.0, "connected")
    assert 32 in sent["interval"] and not sent["stream"]
    r.on_ack(RESULT_UNSUPPORTED, 0.1)
    assert sorted(set(sent["stream"])) == [2, 6, 10, 12]
    # PX4 does not know REQUEST_DATA_STREAM's groups: it never falls back
    p = StreamRequester("uav", "px4", lambda m, us: None, lambda s, hz: sent["stream"].append(s))
    n = len(sent["stream"])
    p.restart(0.0, "connected")
    p.on_ack(RESULT_UNSUPPORTED, 0.1)
    assert len(sent["stream"]) == n


def test_preflight_names_the_message_that_never_arrives(ardupilot, mission1):
    v = ardupilot.vehicle("uav1")
    with ardupilot.lock:
        v.streams.streams.pop(245)          # this vehicle cannot send EXTENDED_SYS_STATE
    cfg = next(a for a in mission1.agents if a.id == "uav1")
    from dataclasses import replace
    cfg = replace(cfg, autopilot="ardupilot", timeouts=replace(cfg.timeouts, connect_s=4.0))
    link = link_to(ardupilot, "uav1")
    try:
        link.connect(5.0)
        check = check_telemetry(cfg, link, link.clock)
        assert not check.ok
        assert check.detail.startswith("never received EXTENDED_SYS_STATE (landed state")
        assert "LOCAL_POSITION_NED" not in check.detail
        assert "SET_MESSAGE_INTERVAL" in check.detail and "refused" in check.detail
    finally:
        link.close()


def test_preflight_learns_the_ground_from_the_resting_vehicle(ardupilot, mission1):
    cfg = next(a for a in mission1.agents if a.id == "uav1")
    link = link_to(ardupilot, "uav1")
    try:
        link.connect(5.0)
        check_telemetry(cfg, link, link.clock)
        check = learn_ground(cfg, link, link.clock)
        assert check.ok
        # the mock's origin sits 9 cm above the resting copter (± its estimate error)
        assert link.rest_down_m == pytest.approx(0.09, abs=0.02)
    finally:
        link.close()


# --- the realistic mock -----------------------------------------------------------------------

def test_the_hover_offset_stays_in_the_range_real_sitl_shows():
    d = Disturbances(Realism(seed=3), 1)
    mags = [math.hypot(*d.hover_offset(t)[:2]) for t in range(0, 4000, 10)]
    assert 0.019 <= min(mags) and max(mags) <= 0.041
    assert max(mags) - min(mags) > 0.01          # it varies
    assert Disturbances(Realism.ideal(), 1).hover_offset(10.0) == (0.0, 0.0, 0.0)


def test_the_copter_tracks_with_lag_and_overshoot_and_the_ideal_one_does_not():
    from executive.trajectory import Limits as MotionLimits, State, plan_motion

    motion = plan_motion(State((0.0, 0.0, 4.0)), (0.0, 0.0, 0.5), MotionLimits(2.0, 1.0, 1.0, 2.0))

    def errors(r: Realism) -> tuple[float, float]:
        m = Multicopter((0.0, 0.0, 4.0), 0.0, Limits(2.5, 1.25, 1.5, 2.0), kp=r.kp, kv=r.kv,
                        accel_lag_s=r.accel_lag_s)
        lag = overshoot = 0.0
        t = 0.0
        while t < motion.duration + 4.0:
            sp = motion.at(min(t, motion.duration))
            done = t >= motion.duration
            m.step(0.02, Target(pos=sp.pos, vel=(0, 0, 0) if done else sp.vel,
                                acc=(0, 0, 0) if done else sp.acc), True)
            t += 0.02
            if done:
                overshoot = max(overshoot, abs(m.z - 0.5))
            else:
                lag = max(lag, abs(m.z - sp.pos[2]))
        return lag, overshoot
    lag, overshoot = errors(Realism())
    assert lag > 0.01 and 0.005 < overshoot < 0.05       # cm-level, as real SITL
    ideal_lag, ideal_overshoot = errors(Realism.ideal())
    assert ideal_lag < lag and ideal_overshoot < overshoot / 3


def test_a_rover_with_a_dead_band_ignores_small_speed_commands():
    r = Rover((0.0, 0.0, 0.0), 0.0, Limits(1.0, 0.0, 1.0, 1.0), dead_band=0.08, speed_bias=0.02)
    for _ in range(100):
        r.step(0.02, Target(body_speed=0.05, yaw_rate=0.0), True)
    assert r.x == 0.0
    for _ in range(200):
        r.step(0.02, Target(body_speed=0.3, yaw_rate=0.0), True)
    assert r.speed == pytest.approx(0.28, abs=1e-6)


# --- the tolerances section -----------------------------------------------------------------

BASE = {"id": "uav9", "type": "uav", "mavlink": {"url": "udpout://127.0.0.1:14549",
                                                 "system_id": 9},
        "motion": {"speed": 1, "v_max": 2, "a_max": 1, "j_max": 2}, "cruise_altitude": 4,
        "cost_per_s": 1, "home": [0, 0, 0], "gripper": {"offset": [0, 0, -0.3]}}


def test_tolerances_are_read_per_agent_with_defaults():
    problems = []
    cfg = parse_agent_config({**BASE, "tolerances": {"settle_share": 0.4, "reapproaches": 2}},
                             problems)
    assert not problems
    assert cfg.tolerances.settle_share == 0.4 and cfg.tolerances.reapproaches == 2
    assert cfg.tolerances.drive_min_speed == Tolerances().drive_min_speed
    assert SettleRule.from_tolerances(cfg.tolerances).tol_z == pytest.approx(0.02)


def test_bad_tolerances_are_named():
    problems = []
    parse_agent_config({**BASE, "tolerances": {"settle_share": 1.5, "settle_speed": -1,
                                               "wobble": 1}}, problems)
    text = " ".join(str(p) for p in problems)
    assert "tolerances.settle_share" in text and "tolerances.settle_speed" in text
    assert "wobble" in text


# --- the command-line flags ---------------------------------------------------------------

def realism_of(argv):
    import argparse

    from sitl_mock.cli import add_realism_args, realism_from_args
    p = argparse.ArgumentParser()
    add_realism_args(p)
    return realism_from_args(p.parse_args(argv))


def test_realism_flags():
    assert realism_of([]) == Realism()
    assert realism_of(["--ideal"]).is_ideal
    r = realism_of(["--hover-offset", "0.05", "--rover-dead-band", "0.1", "--gusts", "0.5",
                    "--realism-seed", "7"])
    assert (r.hover_offset_m, r.rover_dead_band_mps, r.gust_accel, r.seed) == (0.05, 0.1, 0.5, 7)
    with pytest.raises(ValueError, match="hover-offset must not be negative"):
        realism_of(["--hover-offset", "-0.01"])


def test_gusts_push_a_hovering_copter_only_when_switched_on():
    def worst(r: Realism) -> float:
        d = Disturbances(r, 1)
        m = Multicopter((0.0, 0.0, 2.0), 0.0, Limits(2.5, 1.25, 1.5, 2.0), kp=r.kp, kv=r.kv,
                        accel_lag_s=r.accel_lag_s, gust=d.gust)
        w = 0.0
        for _ in range(3000):
            m.step(0.02, Target(pos=(0.0, 0.0, 2.0)), True)
            w = max(w, math.hypot(m.x, m.y))
        return w
    assert worst(Realism()) < 1e-9
    assert 0.01 < worst(Realism(gust_accel=0.5)) < 0.5


def test_a_goal_just_behind_is_nudged_in_reverse_without_turning():
    # 2.5 cm past the goal, heading right (the overshoot a rover with a dead band and a
    # speed bias leaves): reverse onto it instead of a half turn each way
    f = PathFollower(GOAL, LIM, tol_m=0.02, tol_yaw=0.01, min_speed=0.12, min_yaw_rate=0.06)
    trace = []
    c, pose = drive(f, GOAL.x + 0.025, GOAL.y + 0.005, 0.004, trace=trace)
    assert c is not None and c.done, c
    assert f.approaches == 1                                   # one nudge ...
    assert max(abs(p.yaw) for p in trace) < 0.05               # ... and no turn
    assert min(p.x for p in trace) < GOAL.x + 0.02             # it did move back
    along, cross, head = f.errors(pose)
    assert abs(along) <= 0.02 and abs(cross) <= 0.02 and abs(head) <= 0.01


def test_a_goal_just_beside_the_track_is_reached_by_backing_off():
    # 2.1 cm to the side of the goal, heading right (realism run paper_mission2 ardupilot
    # seed 6 failed here after 3 quarter turns each way): reverse, then a short line on
    f = PathFollower(GOAL, LIM, tol_m=0.02, tol_yaw=0.01, min_speed=0.12, min_yaw_rate=0.06)
    trace = []
    c, pose = drive(f, GOAL.x + 0.001, GOAL.y - 0.021, -0.009, trace=trace)
    assert c is not None and c.done, c
    assert f.approaches == 1
    assert max(abs(p.yaw) for p in trace) < 0.15               # no quarter turns
    assert min(p.x for p in trace) < GOAL.x - 0.4              # it backed off
    along, cross, head = f.errors(pose)
    assert abs(along) <= 0.02 and abs(cross) <= 0.02 and abs(head) <= 0.01
