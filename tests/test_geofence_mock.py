"""The mock's own geofence, as PX4 (GF_ACTION) and ArduPilot (FENCE_ACTION) enforce it: a
vehicle flown out of the arena triggers the configured action, says so, and the world
report records the breach; a run whose vehicle breaches fails with the vehicle named."""

from __future__ import annotations

import struct
from dataclasses import replace

import pytest

from executive.cli import fence_of, heights_of
from executive.mission_run import fly_plan
from sitl_mock import Faults, Simulation
from sitl_mock.client import Client

PX4_OFFBOARD = (129, 6, 0)
MASK_POS_YAW = 2552


def make_sim(mission, flavour="px4", speedup=10.0):
    return Simulation.from_mission(mission, speedup=speedup, flavour=flavour,
                                   ports={a.id: 0 for a in mission.agents},
                                   faults=Faults(arm_ready_after_s=0.3))


def set_int_param(c: Client, name: str, value: int, flavour: str) -> None:
    raw = struct.unpack("<f", struct.pack("<i", value))[0] if flavour == "px4" else float(value)
    since = c.mark()
    c.mav.param_set_send(c.target_system, 1, name.encode(), raw, 6)
    assert c.wait("PARAM_VALUE", lambda m: m.param_id == name, 2.0, since) is not None


def fly_up_through_the_ceiling(sim, c: Client, flavour: str) -> None:
    """Arm, take control and climb above the arena's ceiling (mission ENU z)."""
    v = sim.vehicle("uav1")
    ceiling = sim.mission.arena.ceiling
    goal_ned = (0.0, 0.0, -(ceiling + 3.0))
    if flavour == "px4":
        for _ in range(15):
            c.setpoint(1, MASK_POS_YAW, goal_ned)
            sim.wait_until(sim.sim_time() + 0.1)
        assert c.result(176, *PX4_OFFBOARD) == 0
        assert c.result(400, 1.0) == 0
    else:
        assert c.result(176, 1, 4) == 0                      # GUIDED
        assert c.result(400, 1.0) == 0
        assert c.result(22, 0, 0, 0, 0, 0, 0, 2.0) == 0
        sim.wait_until(sim.sim_time() + 3.0)
    end = sim.sim_time() + 60.0
    while not sim.world_report().fence_breaches and sim.sim_time() < end:
        c.setpoint(1, MASK_POS_YAW, goal_ned)
        sim.wait_until(sim.sim_time() + 0.1)
    assert v.position[2] > ceiling - 0.5


@pytest.mark.parametrize("flavour, param, value, mode", [
    ("px4", "GF_ACTION", 3, "RTL"),
    ("px4", "GF_ACTION", 5, "LAND"),
    ("ardupilot", "FENCE_ACTION", 1, "RTL"),
    ("ardupilot", "FENCE_ACTION", 2, "LAND"),
])
def test_a_breach_triggers_the_configured_action(mission1, flavour, param, value, mode):
    mission = replace(mission1, arena=replace(mission1.arena, ceiling=6.0))
    with make_sim(mission, flavour) as sim:
        v = sim.vehicle("uav1")
        sim.wait_until(0.4)
        with Client(v.port, v.system_id) as c:
            assert c.wait("HEARTBEAT", timeout=3)
            set_int_param(c, param, value, flavour)
            since = c.mark()
            fly_up_through_the_ceiling(sim, c, flavour)
            text = c.wait("STATUSTEXT", lambda m: "Geofence breached" in m.text, 3.0, since)
            assert text is not None and text.severity == 2
            assert sim.wait_until(sim.sim_time() + 0.5)
            assert v.mode_name == mode
            # the vehicle does not obey the stream any more: it comes down
            z_then = v.position[2]
            for _ in range(30):
                c.setpoint(1, MASK_POS_YAW, (0.0, 0.0, -20.0))
                sim.wait_until(sim.sim_time() + 0.2)
            assert v.position[2] < z_then
        breaches = sim.world_report().fence_breaches
    assert len(breaches) == 1, breaches
    b = breaches[0]
    assert b["vehicle"] == "uav1" and "above the ceiling 6 m" in b["outside"]
    assert b["position"][2] > 6.0 and b["t"] > 0 and mode in b["action"]


def test_report_only_records_without_acting(mission1):
    mission = replace(mission1, arena=replace(mission1.arena, ceiling=6.0))
    with make_sim(mission, "px4") as sim:
        v = sim.vehicle("uav1")
        sim.wait_until(0.4)
        with Client(v.port, v.system_id) as c:
            assert c.wait("HEARTBEAT", timeout=3)
            set_int_param(c, "GF_ACTION", 1, "px4")
            fly_up_through_the_ceiling(sim, c, "px4")
            sim.wait_until(sim.sim_time() + 1.0)
            assert v.mode_name == "OFFBOARD"
        assert sim.world_report().fence_breaches[0]["action"] == "warn"


def test_a_run_whose_vehicle_breaches_fails_naming_it(mission1):
    """The vehicles' fence is lower than the mission file says (a field where the autopilot's
    fence was set tighter): uav2 cruises at 5.7 m, the vehicles' ceiling is 5 m."""
    from planner.solvers import plan_mission

    plan = plan_mission(mission1, "gpgp")[0]
    vehicles = replace(mission1, arena=replace(mission1.arena, ceiling=5.0))
    lines = []
    with make_sim(vehicles, "px4", speedup=8.0) as sim:
        configs = {a.id: a for a in mission1.agents}
        for c in sim.connections():
            configs[c.agent] = replace(configs[c.agent], url=c.url)
        result = fly_plan(plan, configs, sim.clock, None, fence_of(mission1),
                          heights_of(mission1), lines.append, False,
                          lambda: sim.world_report().to_dict(), loss_floor_wall_s=0.5)
    assert not result.ok
    failure = result.outcome.failure
    assert failure.startswith("uav2"), failure
    assert "Geofence breached" in failure and "left OFFBOARD (now RTL)" in failure, failure
    wall = result.summary.wall
    assert [b["vehicle"] for b in wall["fence_breaches"]] == ["uav2"]
    assert any(line.startswith("GEOFENCE BREACH: uav2") for line in lines), lines
