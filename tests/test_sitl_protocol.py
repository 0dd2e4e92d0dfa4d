"""The vehicles' MAVLink behaviour as a pymavlink ground station sees it: heartbeat encodings of
both flavours, arming rules, COMMAND_ACK for everything, target filtering, parameters, message
requests and intervals, the PX4 offboard and ArduPilot guided rules."""

from __future__ import annotations

import math
import struct
import time

import pytest

from sitl_mock import Faults, Realism, Simulation
from sitl_mock.client import Client
from sitl_mock.link import unused_udp_port

PX4_HOLD = 4 << 16 | 3 << 24
PX4_OFFBOARD = 6 << 16
MASK_POS_YAW = 2552
MASK_VEL = 3527



def make_sim(mission, flavour=None, ready=0.5, ports=None, **faults):
    ports = ports or {a.id: 0 for a in mission.agents}
    return Simulation.from_mission(mission, realism=Realism.ideal(), speedup=10.0, flavour=flavour, ports=ports,
                                   faults=Faults(arm_ready_after_s=ready, **faults))


@pytest.fixture
def px4(mission1):
    with make_sim(mission1) as s:
        yield s


@pytest.fixture
def ardupilot(mission1):
    with make_sim(mission1, flavour="ardupilot") as s:
        yield s


def client(sim, agent) -> Client:
    v = sim.vehicle(agent)
    c = Client(v.port, v.system_id)
    assert c.wait("HEARTBEAT", timeout=3) is not None
    return c


def test_px4_heartbeats(px4):
    with client(px4, "uav1") as c, client(px4, "ugv1") as r:
        hb = c.wait("HEARTBEAT")
        assert (hb.type, hb.autopilot, hb.base_mode, hb.custom_mode) == (2, 12, 1, PX4_HOLD)
        assert r.wait("HEARTBEAT").type == 10
        px4.wait_until(0.5)
        assert c.result(400, 1, retries=2) == 0
        hb = c.wait("HEARTBEAT", lambda m: m.base_mode & 128)
        assert hb.base_mode == 129
        ess = c.wait("EXTENDED_SYS_STATE")
        assert ess.landed_state == 1


def test_ardupilot_heartbeats_and_modes(ardupilot):
    with client(ardupilot, "uav1") as c, client(ardupilot, "ugv1") as r:
        hb = c.wait("HEARTBEAT")
        assert (hb.type, hb.autopilot, hb.custom_mode) == (2, 3, 0)      # STABILIZE
        assert c.set_mode_number(4) == 0                                   # GUIDED
        assert c.wait("HEARTBEAT", lambda m: m.custom_mode == 4)
        hb = r.wait("HEARTBEAT")
        assert (hb.type, hb.autopilot) == (10, 3)
        assert r.set_mode_number(15) == 0                                  # rover GUIDED
        assert r.wait("HEARTBEAT", lambda m: m.custom_mode == 15)
        assert r.set_mode_number(9) == 2                                   # no LAND on a rover


def test_px4_mode_encoding_round_trip(px4):
    with client(px4, "uav1") as c:
        for main, sub in ((4, 3), (3, 0), (4, 4)):
            result = c.set_mode_px4(main, sub)
            if (main, sub) == (4, 4):
                assert result == 2                   # MISSION without a mission: denied
                continue
            assert result == 0
            assert c.wait("HEARTBEAT", lambda m: m.custom_mode == (main << 16 | sub << 24))


def test_arming_refused_until_ready(mission1):
    with make_sim(mission1, ready=30.0) as sim, client(sim, "uav1") as c:
        since = c.mark()
        ack = c.command(400, 1)
        if sim.clock.now() < 30.0:
            assert ack.result == 1                   # TEMPORARILY_REJECTED
            text = c.wait("STATUSTEXT", since=since, timeout=2)
            assert "not ready" in text.text
        sim.wait_until(30.0)
        assert c.result(400, 1) == 0
        assert sim.vehicle("uav1").armed
        assert c.result(400, 0) == 0                 # disarm on the ground
        assert not sim.vehicle("uav1").armed


def test_every_command_is_acknowledged(px4):
    with client(px4, "uav1") as c:
        assert c.result(31010, 1) == 3               # unknown: UNSUPPORTED
        assert c.result(42424) == 3
        assert c.result(176, 129, 9, 9) == 2         # unknown mode: DENIED
        assert c.result(22) == 2                     # takeoff while disarmed: DENIED
        assert c.result(211, 7, 1) == 4              # no gripper 7: FAILED
        assert c.result(211, 1, 0) == 0              # release
        assert c.result(511, 33, 200000) == 0        # SET_MESSAGE_INTERVAL
    with client(px4, "ugv1") as r:
        assert r.result(22, 0, 0, 0, 0, 0, 0, 5) == 3  # no takeoff for a rover
        assert r.result(21) == 3                     # nor landing


def test_messages_for_another_system_are_ignored(mission1):
    shared = unused_udp_port()
    ports = {a.id: 0 for a in mission1.agents}
    ports["uav1"] = ports["uav2"] = shared
    with make_sim(mission1, ports=ports) as sim:
        sim.wait_until(0.5)
        c = Client(shared, 2)
        try:
            assert c.wait("HEARTBEAT", timeout=3, system=1) and c.wait("HEARTBEAT", system=2)
            since = c.mark()
            assert c.result(400, 1, retries=2) == 0  # addressed to system 2
            time.sleep(0.2)
            assert sim.vehicle("uav2").armed and not sim.vehicle("uav1").armed
            assert not c.all("COMMAND_ACK", since, system=1)
            assert c.command(400, 1, target=99, timeout=0.5) is None
            assert not sim.vehicle("uav1").armed
            # broadcast (target 0) reaches both
            c.mav.command_long_send(0, 0, 400, 0, 1, 0, 0, 0, 0, 0, 0)
            assert c.wait("COMMAND_ACK", system=1, timeout=2).result == 0
            assert sim.vehicle("uav1").armed
        finally:
            c.close()


def test_parameters_px4_int32_packing(px4):
    with client(px4, "uav1") as c:
        since = c.mark()
        c.mav.param_request_list_send(1, 1)
        first = c.wait("PARAM_VALUE", since=since)
        n = first.param_count
        end = time.monotonic() + 3
        while len({m.param_index for m in c.all("PARAM_VALUE", since)}) < n and time.monotonic() < end:
            time.sleep(0.02)
        assert len({m.param_index for m in c.all("PARAM_VALUE", since)}) == n
        since = c.mark()
        c.mav.param_request_read_send(1, 1, b"MAV_SYS_ID", -1)
        pv = c.wait("PARAM_VALUE", lambda m: m.param_id == "MAV_SYS_ID", since=since)
        assert pv.param_type == 6
        assert struct.unpack("<i", struct.pack("<f", pv.param_value))[0] == 1   # bit for bit
        packed = struct.unpack("<f", struct.pack("<i", 123456))[0]
        since = c.mark()
        c.mav.param_set_send(1, 1, b"COM_OBL_RC_ACT", packed, 6)
        pv = c.wait("PARAM_VALUE", lambda m: m.param_id == "COM_OBL_RC_ACT", since=since)
        assert struct.unpack("<i", struct.pack("<f", pv.param_value))[0] == 123456
        assert px4.vehicle("uav1").params.get("COM_OBL_RC_ACT") == 123456
        since = c.mark()
        c.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", 3.5, 9)
        pv = c.wait("PARAM_VALUE", lambda m: m.param_id == "MIS_TAKEOFF_ALT", since=since)
        assert pv.param_value == pytest.approx(3.5) and pv.param_type == 9


def test_parameters_ardupilot_cast(ardupilot):
    with client(ardupilot, "uav1") as c:
        since = c.mark()
        c.mav.param_request_read_send(1, 1, b"SYSID_THISMAV", -1)
        pv = c.wait("PARAM_VALUE", lambda m: m.param_id == "SYSID_THISMAV", since=since)
        assert pv.param_value == 1.0


def test_request_message_and_intervals(px4):
    with client(px4, "uav1") as c:
        since = c.mark()
        assert c.result(512, 148) == 0
        av = c.wait("AUTOPILOT_VERSION", since=since)
        assert av.capabilities & 4                   # MAV_PROTOCOL_CAPABILITY_MISSION_INT
        assert av.capabilities & 16                  # PX4: bytewise parameters
        since = c.mark()
        assert c.result(512, 242) == 0
        home = c.wait("HOME_POSITION", since=since)
        gp = c.wait("GLOBAL_POSITION_INT")
        assert abs(home.latitude - gp.lat) < 10 and abs(home.longitude - gp.lon) < 10
        assert c.result(512, 9999) == 2
        assert c.result(511, 33, -1) == 0            # disable GLOBAL_POSITION_INT
        since = c.mark()
        assert c.result(510, 33) == 0
        assert c.wait("MESSAGE_INTERVAL", since=since).interval_us == -1
        time.sleep(0.1)
        since = c.mark()
        time.sleep(0.4)
        assert not c.all("GLOBAL_POSITION_INT", since)
        assert c.all("LOCAL_POSITION_NED", since)
        assert c.result(511, 33, 0) == 0             # default again
        assert c.wait("GLOBAL_POSITION_INT", timeout=2)


def test_local_and_global_frames(px4, mission1):
    v = px4.vehicle("uav2")
    with client(px4, "uav2") as c:
        lp = c.wait("LOCAL_POSITION_NED")
        assert (lp.x, lp.y, lp.z) == pytest.approx((0.0, 0.0, 0.0), abs=1e-6)
        gp = c.wait("GLOBAL_POSITION_INT")
        lat, lon, alt = v.geo.to_geo(*v.home)
        assert gp.lat == round(lat * 1e7) and gp.lon == round(lon * 1e7)
        assert gp.alt == round(alt * 1000) and gp.relative_alt == 0
        assert v.geo.lat == mission1.origin.lat


def test_px4_offboard_rules(px4):
    v = px4.vehicle("uav1")
    with client(px4, "uav1") as c:
        px4.wait_until(0.5)
        assert c.result(400, 1, retries=2) == 0
        since = c.mark()
        assert c.set_mode_px4(6) == 1                # no setpoints yet: rejected
        assert "Offboard" in c.wait("STATUSTEXT", since=since).text
        target = v.local.ned((v.home[0], v.home[1], 2.0))
        end = time.monotonic() + 0.3
        while time.monotonic() < end:
            c.setpoint(1, MASK_POS_YAW, pos=target, yaw=math.pi / 2)
            time.sleep(0.02)
        assert c.set_mode_px4(6) == 0
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            c.setpoint(1, MASK_POS_YAW, pos=target, yaw=math.pi / 2)
            time.sleep(0.02)
        assert v.mode_name == "OFFBOARD" and v.position[2] > 0.5
        since = c.mark()
        # the stream stops: after COM_OF_LOSS_T the vehicle holds where it is
        assert c.wait("HEARTBEAT", lambda m: m.custom_mode == PX4_HOLD, timeout=3)
        assert c.wait("STATUSTEXT", lambda m: "Offboard lost" in m.text, since=since, timeout=1)
        z = v.position[2]
        px4.wait_until(px4.clock.now() + 3.0)
        assert v.position[2] == pytest.approx(z, abs=0.3) and v.position[2] > 0.5


def test_ardupilot_rover_stops_three_seconds_after_last_target(ardupilot):
    v = ardupilot.vehicle("ugv1")
    with client(ardupilot, "ugv1") as r:
        ardupilot.wait_until(0.5)
        assert r.result(400, 1, retries=2) == 0
        r.setpoint(8, 1479, vel=(0.8, 0, 0))          # ignored outside GUIDED
        time.sleep(0.1)
        assert v.setpoint is None
        assert r.set_mode_number(15) == 0
        r.setpoint(8, 1479, vel=(0.8, 0, 0), yaw_rate=0.0)   # one target, then silence
        end = time.monotonic() + 2.0
        while v.setpoint is None and time.monotonic() < end:
            time.sleep(0.005)
        assert v.setpoint is not None and v.setpoint.body_speed == pytest.approx(0.8)
        samples = []                                  # (wall s since the target, speed)
        end = time.monotonic() + 6.0
        while time.monotonic() < end and (not samples or samples[-1][0] < 3.5):
            age = v.setpoint_age()
            samples.append((age, math.hypot(*v.velocity[:2])))
            time.sleep(0.05)
        driving = [sp for age, sp in samples if 1.0 < age < 2.8]
        assert driving and min(driving) > 0.3         # still driving before the timeout
        ardupilot.wait_until(ardupilot.clock.now() + 3.0)
        assert math.hypot(*v.velocity[:2]) < 0.05     # stopped after it
        assert v.setpoint is None and v.mode_name == "GUIDED"


def test_ardupilot_copter_guided_needs_takeoff(ardupilot):
    v = ardupilot.vehicle("uav1")
    with client(ardupilot, "uav1") as c:
        ardupilot.wait_until(0.5)
        assert c.result(22, 0, 0, 0, 0, 0, 0, 3) in (2, 4)      # disarmed
        assert c.set_mode_number(4) == 0
        assert c.result(400, 1, retries=2) == 0
        c.setpoint(1, MASK_POS_YAW, pos=(0, 0, -3), yaw=0)
        time.sleep(0.1)
        assert v.position[2] == pytest.approx(0.0, abs=0.01)      # ignored on the ground
        assert c.result(22, 0, 0, 0, 0, 0, 0, 3) == 0             # NAV_TAKEOFF to 3 m
        assert c.wait("EXTENDED_SYS_STATE", lambda m: m.landed_state == 2, timeout=5)
        ardupilot.wait_until(ardupilot.clock.now() + 8.0)
        assert v.position[2] == pytest.approx(3.0, abs=0.1)
        target = v.local.ned((v.home[0] + 2.0, v.home[1], 3.0))
        c.setpoint(1, MASK_POS_YAW, pos=target, yaw=0)
        ardupilot.wait_until(ardupilot.clock.now() + 10.0)
        assert v.position[0] == pytest.approx(v.home[0] + 2.0, abs=0.1)
        assert c.result(176, 1, 9) == 0                          # LAND
        assert c.wait("HEARTBEAT", lambda m: not m.base_mode & 128, timeout=5)  # disarms on landing


def test_px4_takeoff_land_and_auto_disarm(px4):
    v = px4.vehicle("uav2")
    with client(px4, "uav2") as c:
        px4.wait_until(0.5)
        assert c.result(400, 1, retries=2) == 0
        amsl = v.geo.alt + 4.0
        assert c.result(22, 0, 0, 0, math.nan, math.nan, math.nan, amsl) == 0
        assert c.wait("HEARTBEAT", lambda m: m.custom_mode == (4 << 16 | 2 << 24), timeout=2) \
            or v.mode_name == "HOLD"
        assert c.wait("HEARTBEAT", lambda m: m.custom_mode == PX4_HOLD, timeout=5)
        assert v.position[2] == pytest.approx(4.0, abs=0.15)
        assert c.result(400, 0) == 2                 # no disarming in the air
        assert c.result(21) == 0                     # NAV_LAND
        assert c.wait("EXTENDED_SYS_STATE", lambda m: m.landed_state == 4, timeout=3)
        assert c.wait("HEARTBEAT", lambda m: not m.base_mode & 128, timeout=8)
        assert v.landed and not v.armed


def test_command_int_and_global_setpoints(px4):
    v = px4.vehicle("uav1")
    with client(px4, "uav1") as c:
        since = c.mark()
        c.mav.command_int_send(1, 1, 6, 31011, 0, 0, 0, 0, 0, 0, 0, 0, 0)
        assert c.wait("COMMAND_ACK", lambda m: m.command == 31011, since=since).result == 3
        gps = c.wait("GPS_RAW_INT", lambda m: m.fix_type == 3, timeout=3)
        assert gps.satellites_visible > 0
        px4.wait_until(0.5)
        assert c.result(400, 1, retries=2) == 0
        assert c.result(22, 0, 0, 0, math.nan, math.nan, math.nan, v.geo.alt + 3.0) == 0
        assert c.wait("HEARTBEAT", lambda m: m.custom_mode == PX4_HOLD, timeout=5)
        # DO_REPOSITION as COMMAND_INT (lat/lon as degE7): hold 2 m further east
        lat, lon, alt = v.geo.to_geo(v.home[0] + 2.0, v.home[1], 3.0)
        since = c.mark()
        c.mav.command_int_send(1, 1, 0, 192, 0, 0, -1, 0, 0, math.nan, round(lat * 1e7),
                               round(lon * 1e7), alt)
        assert c.wait("COMMAND_ACK", lambda m: m.command == 192, since=since).result == 0
        px4.wait_until(px4.clock.now() + 8.0)
        assert v.position[0] == pytest.approx(v.home[0] + 2.0, abs=0.05)
        # SET_POSITION_TARGET_GLOBAL_INT in OFFBOARD, relative altitude; NaNs are ignored
        lat, lon, _ = v.geo.to_geo(v.home[0], v.home[1] + 2.0, 0.0)
        end = time.monotonic() + 1.5
        while time.monotonic() < end:
            c.mav.set_position_target_global_int_send(0, 1, 1, 6, MASK_POS_YAW, round(lat * 1e7),
                                                      round(lon * 1e7), 4.0, 0, 0, 0, 0, 0, 0,
                                                      math.pi / 2, 0)
            c.setpoint(1, 3576, pos=(math.nan, 0.0, 0.0))
            if v.mode_name != "OFFBOARD":
                c.mav.command_long_send(1, 1, 176, 0, 129, 6, 0, 0, 0, 0, 0)
            time.sleep(0.02)
        assert v.mode_name == "OFFBOARD"
        assert math.dist(v.position, (v.home[0], v.home[1] + 2.0, 4.0)) < 0.1
