"""Mission upload with the protocol's retries and verification by download, against the SITL
mock (PX4 and ArduPilot), including lost MISSION_ACKs; and the link never resends a
setpoint by itself (a stalled executive must be visible to the vehicle)."""

from __future__ import annotations

import time

import pytest

from mavlink_iface.link import Link, LinkError, mav
from mavlink_iface.mission import MissionItem, download, upload, upload_verified
from sitl_mock import Faults, Realism, Simulation
from sitl_mock.link import unused_udp_port


def _items(n: int = 4) -> list[MissionItem]:
    out = [MissionItem(mav.MAV_CMD_NAV_TAKEOFF, 6, (0, 0, 0, float("nan")), 24.4196, 54.4370,
                       4.0)]
    for k in range(1, n - 1):
        out.append(MissionItem(mav.MAV_CMD_NAV_WAYPOINT, 6, (0, 0, 0, 0),
                               24.4196 + k * 1e-5, 54.4370, 4.0))
    out.append(MissionItem(mav.MAV_CMD_DO_GRIPPER, 2, (1, 1, 0, 0), 0, 0, 0))
    return out


@pytest.fixture
def sim_link(mission1):
    made = []

    def make(flavour="px4", faults=None):
        sim = Simulation.from_mission(mission1, realism=Realism.ideal(), speedup=5.0, flavour=flavour, faults=faults,
                                      ports={a.id: 0 for a in mission1.agents}).start()
        conn = next(c for c in sim.connections() if c.agent == "uav1")
        link = Link("uav1", conn.url, conn.system_id, sim.clock, flavour=flavour).open()
        link.connect(10.0)
        made.append((sim, link))
        return sim, link

    yield make
    for sim, link in made:
        link.close()
        sim.stop()


@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_upload_is_verified_by_download(sim_link, flavour):
    _sim, link = sim_link(flavour)
    items = _items(5)
    upload_verified(link, items, item_timeout_s=1.5)
    back = download(link)
    assert len(back) == len(items)
    assert back[-1].command == mav.MAV_CMD_DO_GRIPPER and back[-1].params[:2] == (1, 1)


def test_lost_mission_acks_are_recovered_by_resending(sim_link):
    _sim, link = sim_link("px4", Faults(drop_mission_ack=2))
    upload(link, _items(3), item_timeout_s=1.0, retries=5)
    assert len(download(link)) == 3


def test_upload_to_a_silent_vehicle_fails_with_its_name(mission1):
    port = unused_udp_port()

    class Fast:
        t0 = time.monotonic()

        def now(self):
            return (time.monotonic() - self.t0) * 20

        def sleep(self, dt):
            time.sleep(dt / 20)

    link = Link("uav7", f"udpout://127.0.0.1:{port}", 7, Fast()).open()
    try:
        with pytest.raises(LinkError, match="uav7: mission upload timed out"):
            upload(link, _items(2), item_timeout_s=1.0, retries=2)
    finally:
        link.close()


def test_the_link_never_repeats_a_setpoint_by_itself(sim_link):
    sim, link = sim_link("px4")
    before = link.sent
    for _ in range(5):
        link.send_position_target((0.0, 0.0, -1.0))
    sent = link.sent
    assert sent - before == 5
    time.sleep(0.5)                     # 2.5 s of sim time: heartbeats only (1 Hz)
    assert link.sent - sent <= 4
