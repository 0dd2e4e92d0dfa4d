"""The mission protocol on the vehicle side (upload, download, clear, set current, re-requests)
and flying a mission with gripper items that places a brick."""

from __future__ import annotations

import math
import time

import pytest

from planner import wall as geometry
from sitl_mock import Faults, Realism, Simulation
from sitl_mock.client import Client

REL = 6          # MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
MISSION = 3      # MAV_FRAME_MISSION
TAKEOFF, WAYPOINT, LOITER_TIME, LAND, GRIPPER = 22, 16, 19, 21, 211


@pytest.fixture
def sim(mission1):
    s = Simulation.from_mission(mission1, realism=Realism.ideal(), speedup=10.0, ports={a.id: 0 for a in mission1.agents},
                                faults=Faults(arm_ready_after_s=0.5))
    with s:
        yield s


@pytest.fixture
def ardu(mission1):
    s = Simulation.from_mission(mission1, realism=Realism.ideal(), speedup=10.0, flavour="ardupilot",
                                ports={a.id: 0 for a in mission1.agents},
                                faults=Faults(arm_ready_after_s=0.5))
    with s:
        yield s


def connect(sim, agent):
    v = sim.vehicle(agent)
    c = Client(v.port, v.system_id)
    assert c.wait("HEARTBEAT", timeout=3)
    return v, c


def geo_item(v, command, enu, p1=0.0, p2=0.0):
    lat, lon, _ = v.geo.to_geo(*enu)
    return (REL, command, p1, p2, 0.0, math.nan, round(lat * 1e7), round(lon * 1e7),
            enu[2] - v.home[2])


def brick_mission(v, brick, slot):
    here = (v.home[0], v.home[1], 3.0)
    above_pile = (brick.centre[0], brick.centre[1], 3.0)
    grab = (brick.centre[0], brick.centre[1], brick.top + 0.3)
    above_slot = (slot.centre[0], slot.centre[1], 3.0)
    place = (slot.centre[0], slot.centre[1], slot.z_top + 0.3)
    return [
        (REL, TAKEOFF, 0, 0, 0, math.nan, 0, 0, 3.0),
        geo_item(v, WAYPOINT, above_pile),
        geo_item(v, LOITER_TIME, grab, p1=3.0),
        (MISSION, GRIPPER, 1, 1, 0, 0, 0, 0, 0),
        geo_item(v, WAYPOINT, above_slot),
        geo_item(v, LOITER_TIME, place, p1=3.0),
        (MISSION, GRIPPER, 1, 0, 0, 0, 0, 0, 0),
        geo_item(v, WAYPOINT, here),
        (REL, LAND, 0, 0, 0, math.nan, 0, 0, 0.0),
    ]


def simple(v, n=3):
    return [geo_item(v, WAYPOINT, (v.home[0] + k, v.home[1], 2.0)) for k in range(n)]


def test_upload_download_clear(sim):
    v, c = connect(sim, "uav1")
    with c:
        items = simple(v, 4)
        ack = c.upload_mission(items)
        assert ack is not None and ack.type == 0
        got = c.download_mission()
        assert [(m.seq, m.command, m.x, m.y) for m in got] == \
            [(k, it[1], it[6], it[7]) for k, it in enumerate(items)]
        assert c.wait("MISSION_CURRENT", lambda m: m.total == 4)
        since = c.mark()
        c.mav.mission_set_current_send(v.system_id, 1, 2)
        assert c.wait("MISSION_CURRENT", lambda m: m.seq == 2, since=since)
        assert c.result(224, 3) == 0                # MAV_CMD_DO_SET_MISSION_CURRENT
        assert c.wait("MISSION_CURRENT", lambda m: m.seq == 3)
        assert c.clear_mission().type == 0
        assert c.download_mission() == []
        # a second mission type (fence) is kept apart
        assert c.upload_mission(simple(v, 2), mission_type=1).type == 0
        assert c.download_mission() == [] and len(c.download_mission(1)) == 2


def test_upload_re_requests_a_lost_item(sim):
    v, c = connect(sim, "uav2")
    with c:
        since = c.mark()
        ack = c.upload_mission(simple(v, 2), skip_first_request=True)
        assert ack is not None and ack.type == 0
        requests = [m.seq for m in c.all("MISSION_REQUEST_INT", since)]
        assert requests[:2] == [0, 0]               # the vehicle asked again after its timeout


def test_ardupilot_item_zero_is_home(ardu):
    v, c = connect(ardu, "uav1")
    with c:
        items = simple(v, 3)
        items[0] = geo_item(v, WAYPOINT, (10.0, 10.0, 5.0))
        assert c.upload_mission(items).type == 0
        got = c.download_mission()
        lat, lon, _ = v.geo.to_geo(*v.home)
        assert len(got) == 3
        assert (got[0].x, got[0].y) == (round(lat * 1e7), round(lon * 1e7))


def test_fly_a_gripper_mission(sim, mission1):
    v, c = connect(sim, "uav1")
    slot = next(b for b in geometry.wall_bricks(mission1) if b.colour == "green")
    brick = sim.world.bricks["green#0"]
    items = brick_mission(v, brick, slot)
    with c:
        assert c.upload_mission(items).type == 0
        since = c.mark()
        sim.wait_until(0.5)
        assert c.result(400, 1, retries=2) == 0
        assert c.set_mode_px4(4, 4) == 0              # MISSION
        armed = c.wait("HEARTBEAT", lambda m: m.base_mode & 128, since=since, timeout=3)
        assert c.wait("HEARTBEAT", lambda m: not m.base_mode & 128, since=c._index_after(armed),
                      timeout=30)
        reached = [m.seq for m in c.all("MISSION_ITEM_REACHED", since)]
        assert reached == list(range(len(items)))
        grips = [m.value for m in c.all("NAMED_VALUE_INT", since) if m.name == "gripper"]
        assert 2 in grips and grips[-1] == 0
        assert c.all("MISSION_CURRENT", since)[-1].mission_state == 5     # complete
    report = sim.world_report()
    s = next(r for r in report.slots if r.id == slot.id)
    assert s.placed and s.error_m < 0.05 and s.support_order_ok
    assert v.landed and not v.armed


def test_pymavlink_standard_waypoint_path(sim, tmp_path):
    """MAVWPLoader file → waypoint_count_send / wp(seq) (legacy MISSION_ITEM) → and back with
    waypoint_request_list_send / waypoint_request_send, as MAVProxy-style tools do."""
    from pymavlink import mavutil, mavwp

    v = sim.vehicle("uav2")
    lat, lon, _ = v.geo.to_geo(*v.home)
    lines = ["QGC WPL 110",
             f"0\t1\t0\t16\t0\t0\t0\t0\t{lat:.7f}\t{lon:.7f}\t0\t1",
             f"1\t0\t3\t22\t0\t0\t0\t0\t0\t0\t3.0\t1",
             f"2\t0\t3\t16\t0\t0\t0\t0\t{lat + 1e-5:.7f}\t{lon:.7f}\t3.0\t1",
             f"3\t0\t3\t21\t0\t0\t0\t0\t0\t0\t0\t1"]
    path = tmp_path / "m.waypoints"
    path.write_text("\n".join(lines) + "\n")
    loader = mavwp.MAVWPLoader(target_system=v.system_id, target_component=1)
    assert loader.load(str(path)) == 4
    conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{v.port}", source_system=255)
    try:
        conn.mav.heartbeat_send(6, 8, 0, 0, 4)
        assert conn.recv_match(type="HEARTBEAT", blocking=True, timeout=3)
        conn.target_system, conn.target_component = v.system_id, 1
        conn.waypoint_count_send(loader.count())
        ack = None
        end = time.monotonic() + 10
        while ack is None and time.monotonic() < end:
            m = conn.recv_match(type=["MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"],
                                blocking=True, timeout=2)
            if m is None or m.get_srcSystem() != v.system_id:
                continue
            if m.get_type() == "MISSION_ACK":
                ack = m
            else:
                conn.mav.send(loader.wp(m.seq))
        assert ack is not None and ack.type == 0
        stored = v.mission.items(0)
        assert [it.command for it in stored] == [16, 22, 16, 21]
        assert stored[2].x == pytest.approx(lat + 1e-5, abs=1e-6)   # float32 in MISSION_ITEM
        conn.waypoint_request_list_send()
        count = conn.recv_match(type="MISSION_COUNT", blocking=True, timeout=3)
        assert count.count == 4
        got = []
        for seq in range(count.count):
            conn.waypoint_request_send(seq)
            got.append(conn.recv_match(type="MISSION_ITEM", blocking=True, timeout=3))
        assert [m.command for m in got] == [16, 22, 16, 21]
        assert got[2].x == pytest.approx(lat + 1e-5, abs=1e-6)
    finally:
        conn.close()
