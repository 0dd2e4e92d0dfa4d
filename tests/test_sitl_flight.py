"""End to end over MAVLink: a PX4 multicopter flies offboard setpoints to a pile, grabs a brick,
places it in its wall slot; the world report sees it.  The rover drives on body velocity."""

from __future__ import annotations

import math
import threading
import time

import pytest

from planner import wall as geometry
from sitl_mock import Faults, Realism, Simulation
from sitl_mock.client import Client

MASK_POS_YAW = 2552
BODY_VEL_YAW_RATE = 1479   # vx, vy, vz + yaw rate


class Streamer:
    """Sends the current position setpoint (LOCAL_NED) every 20 ms of wall time."""

    def __init__(self, client: Client):
        self.client = client
        self.ned = None
        self.yaw = math.pi / 2
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        while not self._stop.is_set():
            if self.ned is not None:
                self.client.setpoint(1, MASK_POS_YAW, pos=self.ned, yaw=self.yaw)
            time.sleep(0.02)

    def stop(self):
        self._stop.set()
        self._thread.join()


@pytest.fixture
def sim(mission1):
    s = Simulation.from_mission(mission1, realism=Realism.ideal(), speedup=10.0, ports={a.id: 0 for a in mission1.agents},
                                faults=Faults(arm_ready_after_s=1.0))
    with s:
        yield s


def port(sim, agent):
    return sim.vehicle(agent).port


def wait_close(sim, agent, enu, tol=0.02, timeout=20.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if math.dist(sim.vehicle(agent).position, enu) <= tol:
            return True
        time.sleep(0.01)
    return False


def ned_of(v, enu):
    return v.local.ned(enu)


def test_uav_places_a_brick_over_mavlink(sim, mission1):
    v = sim.vehicle("uav1")
    slot = next(b for b in geometry.wall_bricks(mission1) if b.colour == "red")
    brick = sim.world.bricks["red#0"]
    with Client(v.port, v.system_id) as c:
        assert c.wait("HEARTBEAT", timeout=3) is not None
        sim.wait_until(1.0)
        assert c.result(400, 1, retries=2) == 0
        st = Streamer(c)
        try:
            hover = (brick.centre[0], brick.centre[1], 3.0)
            st.ned = ned_of(v, (v.position[0], v.position[1], 3.0))
            time.sleep(0.3)                       # > 1 s of simulated streaming
            assert c.set_mode_px4(6) == 0         # OFFBOARD
            assert c.wait("HEARTBEAT", lambda m: m.custom_mode == 6 << 16, timeout=3)
            st.ned = ned_of(v, hover)
            assert wait_close(sim, "uav1", hover, 0.05)
            grab_at = (brick.centre[0], brick.centre[1], brick.top + 0.3)
            st.ned = ned_of(v, grab_at)
            assert wait_close(sim, "uav1", grab_at)
            since = c.mark()
            assert c.result(211, 1, 1) == 0       # DO_GRIPPER grab
            g = c.wait("NAMED_VALUE_INT", lambda m: m.name == "gripper" and m.value != 0,
                       since=since, timeout=3)
            assert g.value == 2
            assert brick.state == "carried"
            above_slot = (slot.centre[0], slot.centre[1], 3.0)
            st.ned = ned_of(v, above_slot)
            assert wait_close(sim, "uav1", above_slot, 0.05)
            place_at = (slot.centre[0], slot.centre[1], slot.z_top + 0.3)
            st.ned = ned_of(v, place_at)
            assert wait_close(sim, "uav1", place_at)
            assert c.result(211, 1, 0) == 0       # release
            assert c.wait("NAMED_VALUE_INT", lambda m: m.name == "gripper" and m.value == 0,
                          timeout=3)
        finally:
            st.stop()
    report = sim.world_report()
    s = next(r for r in report.slots if r.id == slot.id)
    assert s.placed and s.brick == "red#0"
    assert s.error_m < 0.05
    assert s.support_order_ok
    assert slot.id not in report.missing
    assert not report.ok                        # the rest of the wall is missing
    assert report.to_dict()["slots"][slot.order]["id"] == slot.id


def test_rover_drives_on_body_velocity(sim):
    v = sim.vehicle("ugv1")
    x0, y0, _ = v.position
    with Client(v.port, v.system_id) as c:
        assert c.wait("HEARTBEAT", lambda m: m.type == 10, timeout=3)
        sim.wait_until(1.0)
        assert c.result(400, 1, retries=2) == 0
        stop = threading.Event()

        def stream():
            while not stop.is_set():
                c.setpoint(8, BODY_VEL_YAW_RATE, vel=(0.8, 0.0, 0.0), yaw_rate=-0.2)
                time.sleep(0.02)
        th = threading.Thread(target=stream, daemon=True)
        th.start()
        try:
            time.sleep(0.3)
            assert c.set_mode_px4(6) == 0
            t0 = sim.clock.now()
            sim.wait_until(t0 + 5.0)
            vel = v.velocity
            assert math.hypot(*vel[:2]) == pytest.approx(0.8, abs=0.1)
            # NED yaw rate -0.2 = turning left (counter-clockwise in ENU)
            yaw0 = v.yaw
            sim.wait_until(sim.clock.now() + 2.0)
            assert math.remainder(v.yaw - yaw0, math.tau) > 0.2
            lp = c.wait("LOCAL_POSITION_NED", timeout=2)
            assert lp is not None and math.hypot(lp.vx, lp.vy) > 0.5
        finally:
            stop.set()
            th.join()
        # the stream stopped: PX4 leaves OFFBOARD and holds, the rover stops
        assert c.wait("HEARTBEAT", lambda m: m.custom_mode == (4 << 16 | 3 << 24), timeout=5)
        sim.wait_until(sim.clock.now() + 5.0)
        assert math.hypot(*v.velocity[:2]) < 0.05
    assert math.dist(v.position[:2], (x0, y0)) > 2.0
