"""Fault injection as a client sees it: lost ACKs are recovered by retries, a lossy or late link
still works, outages and dead vehicles go silent, low batteries and failing grippers."""

from __future__ import annotations

import math
import time

import pytest

from sitl_mock import Faults, Realism, Simulation
from sitl_mock.client import Client


def sim_with(mission, **faults):
    faults.setdefault("arm_ready_after_s", 0.2)
    return Simulation.from_mission(mission, realism=Realism.ideal(), speedup=10.0, ports={a.id: 0 for a in mission.agents},
                                   faults=Faults(**faults))


def connect(sim, agent):
    v = sim.vehicle(agent)
    c = Client(v.port, v.system_id)
    assert c.wait("HEARTBEAT", timeout=3)
    return v, c


def test_dropped_command_ack_is_recovered_by_a_retry(mission1):
    with sim_with(mission1, drop_command_ack=1) as sim:
        v, c = connect(sim, "uav1")
        with c:
            sim.wait_until(0.2)
            assert c.command(400, 1, timeout=0.3) is None      # executed, ACK lost
            assert v.armed
            ack = c.command(400, 1, timeout=1.0)               # the retry is acknowledged
            assert ack.result == 0


def test_dropped_acks_per_command(mission1):
    with sim_with(mission1, drop_command_ack={400: 2}) as sim:
        v, c = connect(sim, "uav1")
        with c:
            assert c.result(511, 33, 100000) == 0              # other commands unaffected
            sim.wait_until(0.2)
            ack = c.command(400, 1, timeout=0.3, retries=3)
            assert ack is not None and ack.result == 0
            assert sum(1 for m in c.all("COMMAND_ACK") if m.command == 400) == 1


def test_dropped_mission_ack_is_repeated_on_the_last_item(mission1):
    with sim_with(mission1, drop_mission_ack=1) as sim:
        v, c = connect(sim, "uav1")
        with c:
            items = [(6, 16, 0, 0, 0, 0, 0, 0, 2.0)] * 2
            assert c.upload_mission(items, timeout=0.5) is None   # the ACK was lost
            assert len(v.mission.items(0)) == 2                   # but the mission is stored
            since = c.mark()
            c.mav.mission_item_int_send(v.system_id, 1, 1, 6, 16, 0, 1, 0, 0, 0, 0, 0, 0, 2.0, 0)
            ack = c.wait("MISSION_ACK", since=since, timeout=2)
            assert ack is not None and ack.type == 0


def test_lossy_link_still_works_with_retries(mission1):
    with sim_with(mission1, packet_loss=0.3, seed=3) as sim:
        v = sim.vehicle("uav1")
        with Client(v.port, v.system_id) as c:
            end = time.monotonic() + 5
            while c.wait("HEARTBEAT", timeout=0.3) is None and time.monotonic() < end:
                c.heartbeat()
            sim.wait_until(0.2)
            ack = c.command(400, 1, timeout=0.3, retries=20)
            assert ack is not None and ack.result == 0
            assert v.endpoint.lost > 0


def test_latency_delays_but_delivers(mission1):
    with sim_with(mission1, latency_s=0.2) as sim:
        v, c = connect(sim, "uav1")
        with c:
            start = time.monotonic()
            ack = c.command(511, 30, 100000, timeout=3.0)
            assert ack is not None and ack.result == 0
            assert time.monotonic() - start >= 0.35      # 0.2 s each way


def test_outage_window_is_silent(mission1):
    with sim_with(mission1, outages=[(2.0, 4.0)]) as sim:
        v, c = connect(sim, "uav1")
        with c:
            sim.wait_until(5.5)
            c.heartbeat()
            time.sleep(0.2)
            stamps = [m.time_boot_ms for m in c.all("GLOBAL_POSITION_INT")]
            assert any(t < 2000 for t in stamps) and any(t > 4000 for t in stamps)
            assert not [t for t in stamps if 2050 <= t <= 3950]


def test_vehicle_dies(mission1):
    with sim_with(mission1, die={"uav1": 6.0}) as sim:
        v, c = connect(sim, "uav1")
        with c:
            sim.wait_until(0.2)
            assert c.result(400, 1, retries=2) == 0
            assert c.result(22, 0, 0, 0, math.nan, math.nan, math.nan, v.geo.alt + 3.0) == 0
            sim.wait_until(6.5)
            assert not v.alive
            time.sleep(0.1)
            since = c.mark()
            time.sleep(0.4)
            assert not c.all("HEARTBEAT", since)
            assert c.command(400, 0, timeout=0.3) is None
            sim.wait_until(sim.clock.now() + 3.0)
            assert v.position[2] == pytest.approx(v.home[2])  # it fell
        _, c2 = connect(sim, "uav2")                             # the others live on
        c2.close()


def test_low_battery(mission1):
    with sim_with(mission1, low_battery={"uav1": 5.0, "uav2": 25.0}) as sim:
        v, c = connect(sim, "uav1")
        with c:
            st = c.wait("SYS_STATUS")
            assert st.battery_remaining <= 5
            sim.wait_until(0.2)
            since = c.mark()
            assert c.result(400, 1) in (1, 4)
            assert "battery" in c.wait("STATUSTEXT", since=since).text.lower()
        v2, c2 = connect(sim, "uav2")
        with c2:
            bs = c2.wait("BATTERY_STATUS", timeout=3)
            assert 20 <= bs.battery_remaining <= 25
            assert c2.result(400, 1) == 0


def test_gripper_failure(mission1):
    with sim_with(mission1, gripper_failure_p=1.0) as sim:
        v, c = connect(sim, "ugv1")
        with c:
            since = c.mark()
            assert c.result(211, 1, 1) == 0
            g = c.wait("NAMED_VALUE_INT", lambda m: m.name == "gripper" and m.value != 0,
                       since=since)
            assert g.value == 1                          # closed on nothing


def test_faults_from_yaml(tmp_path):
    p = tmp_path / "faults.yaml"
    p.write_text("faults:\n  packet_loss: 0.1\n  outages: [[1, 2]]\n  die: {uav1: 30}\n"
                 "  drop_command_ack: {400: 1}\n")
    f = Faults.from_yaml(p)
    assert f.packet_loss == 0.1 and f.outages == [(1.0, 2.0)] and f.die == {"uav1": 30.0}
    assert f.drop_command_ack == {400: 1}
    with pytest.raises(ValueError, match="unknown fault"):
        Faults.from_dict({"packet_los": 0.1})
    with pytest.raises(ValueError):
        Faults(packet_loss=2.0)


def test_battery_failsafe_returns_home_at_critical_and_lands_at_emergency(mission1):
    # the vehicle object alone (no link): in the air, then the battery crosses 7 % and 5 %
    sim = sim_with(mission1, battery_drain_x=1.0)
    v = sim.vehicle("uav1")
    v.armed = True
    v.dyn.z = v.home[2] + 5.0
    v.battery_pct = 6.5
    v._failsafes(100.0)
    assert v.mode.behaviour == "rtl"
    v.battery_pct = 4.5
    v._failsafes(101.0)
    assert v.mode.behaviour == "land"


def test_battery_drain_multiplier(mission1):
    sim = sim_with(mission1, battery_drain_x=10.0)
    v = sim.vehicle("uav1")
    v.armed = True
    v.dyn.z = v.home[2] + 5.0
    before = v.battery_pct
    v.step(1.0, 1.0)
    # 20 min of hover endurance, 10x faster: 100 % / 120 s
    assert before - v.battery_pct == pytest.approx(100.0 / 120.0, rel=0.05)
