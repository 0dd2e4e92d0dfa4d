"""Conformance with a client we did not write: MAVSDK 4 (libcmavsdk, no mavsdk_server) finds all
four vehicles of paper_mission2 (3 UAVs + UGV) through one Mavsdk instance and flies them at
once: telemetry, parameters, action, offboard, mission_raw with gripper items, gripper."""

from __future__ import annotations

import asyncio
import math
import time
from pathlib import Path

import pytest

mavsdk = pytest.importorskip("mavsdk.asyncio")

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.gripper import GripperAsync  # noqa: E402
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync  # noqa: E402
from mavsdk.asyncio.plugins.offboard import OffboardAsync  # noqa: E402
from mavsdk.asyncio.plugins.param import ParamAsync  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync  # noqa: E402
from mavsdk.plugins.mission_raw import MissionItem, MissionRawError  # noqa: E402
from mavsdk.plugins.offboard import PositionNedYaw, VelocityBodyYawspeed  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode, LandedState  # noqa: E402

from planner.mission import load_mission  # noqa: E402
from sitl_mock import Faults, Realism, Simulation  # noqa: E402


PORT_BASE = 15741
MISSIONS = Path(__file__).resolve().parent.parent / "configs" / "missions"


class Plugins:
    def __init__(self, system):
        self.system = system
        self.action = ActionAsync(system)
        self.tel = TelemetryAsync(system)
        self.param = ParamAsync(system)
        self.offboard = OffboardAsync(system)
        self.mission = MissionRawAsync(system)
        self.gripper = GripperAsync(system)


async def first(gen, cond=lambda x: True, timeout=10.0):
    """The first item of an async generator that satisfies cond."""
    async def take():
        async for item in gen:
            if cond(item):
                return item
    return await asyncio.wait_for(take(), timeout)


async def wait_for(probe, cond, timeout=15.0, every=0.05):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = await probe()
        if cond(value):
            return value
        await asyncio.sleep(every)
    raise AssertionError(f"condition not met within {timeout} s (last {value!r})")


def valid_position(p) -> bool:
    return p is not None and not math.isnan(p.latitude_deg)


async def telemetry_and_params(p: Plugins, v) -> None:
    pos = await first(p.tel.subscribe_position(), valid_position)
    lat, lon, alt = v.geo.to_geo(*v.home)
    assert pos.latitude_deg == pytest.approx(lat, abs=1e-6)
    assert pos.longitude_deg == pytest.approx(lon, abs=1e-6)
    assert pos.relative_altitude_m == pytest.approx(0.0, abs=0.05)
    home = await first(p.tel.subscribe_home(), lambda h: not math.isnan(h.latitude_deg))
    assert home.absolute_altitude_m == pytest.approx(alt, abs=0.05)
    assert await first(p.tel.subscribe_landed_state()) == LandedState.ON_GROUND
    assert await first(p.tel.subscribe_armed()) is False
    assert await first(p.tel.subscribe_flight_mode()) == FlightMode.HOLD
    if v.kind == "uav":
        assert await p.param.get_param_int("MAV_SYS_ID") == v.system_id
        await p.param.set_param_int("COM_OBL_RC_ACT", 4)
        assert await p.param.get_param_int("COM_OBL_RC_ACT") == 4
        assert v.params.get("COM_OBL_RC_ACT") == 4
        await p.param.set_param_float("MIS_TAKEOFF_ALT", 3.0)
        assert await p.param.get_param_float("MIS_TAKEOFF_ALT") == pytest.approx(3.0)


async def arm(p: Plugins) -> None:
    await wait_for(lambda: p.tel.health_all_ok(), bool, timeout=10)
    await p.action.arm()
    await first(p.tel.subscribe_armed(), bool)


async def offboard_flight(p: Plugins, v, sim) -> None:
    """uav1: takeoff, offboard position setpoints to a red brick, gripper grab, land."""
    await telemetry_and_params(p, v)
    await arm(p)
    await p.action.takeoff()
    await first(p.tel.subscribe_in_air(), bool)
    await first(p.tel.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD and v.position[2] > 2.8,
                timeout=20)
    brick = sim.world.bricks["red#0"]
    cruise = v.config.cruise_altitude
    n, e, d = v.local.ned((brick.centre[0], brick.centre[1], cruise))
    await p.offboard.set_position_ned(PositionNedYaw(n, e, d, 0.0))
    await p.offboard.start()
    await first(p.tel.subscribe_flight_mode(), lambda m: m == FlightMode.OFFBOARD)
    await wait_for(lambda: asyncio.sleep(0, v.position),
                   lambda pos: math.dist(pos, (brick.centre[0], brick.centre[1], cruise)) < 0.05)
    n, e, d = v.local.ned((brick.centre[0], brick.centre[1], brick.top + 0.3))
    await p.offboard.set_position_ned(PositionNedYaw(n, e, d, 0.0))
    await wait_for(lambda: asyncio.sleep(0, v.position),
                   lambda pos: abs(pos[2] - (brick.top + 0.3)) < 0.02)
    await p.gripper.grab(1)
    await wait_for(lambda: asyncio.sleep(0, v.gripper_state), lambda s: s == 2, timeout=5)
    assert brick.state == "carried"
    await p.offboard.set_position_ned(PositionNedYaw(n, e, d - 2.0, 0.0))
    await wait_for(lambda: asyncio.sleep(0, v.position), lambda pos: pos[2] > 2.0)
    await p.offboard.stop()
    await p.action.land()
    await first(p.tel.subscribe_landed_state(), lambda s: s == LandedState.ON_GROUND, timeout=30)
    await first(p.tel.subscribe_armed(), lambda a: not a, timeout=15)


def mission_items(v, brick) -> list[MissionItem]:
    def geo(enu):
        lat, lon, _ = v.geo.to_geo(*enu)
        return round(lat * 1e7), round(lon * 1e7)

    hx, hy = geo((v.home[0], v.home[1], 0.0))
    bx, by = geo(brick.centre)
    cruise = v.config.cruise_altitude
    items = [
        (6, 22, 0, 0, 0, math.nan, hx, hy, cruise),              # NAV_TAKEOFF
        (6, 16, 0, 0, 0, math.nan, bx, by, cruise),              # NAV_WAYPOINT above the pile
        (6, 19, 3.0, 0, 0, math.nan, bx, by, brick.top + 0.3),   # NAV_LOITER_TIME at grab height
        (2, 211, 1, 1, 0, 0, 0, 0, 0.0),                          # DO_GRIPPER grab
        (6, 16, 0, 0, 0, math.nan, bx, by, cruise),
        (6, 16, 0, 0, 0, math.nan, hx, hy, cruise),
        (6, 21, 0, 0, 0, math.nan, hx, hy, 0.0),                 # NAV_LAND
    ]
    return [MissionItem(k, f, c, int(k == 0), 1, p1, p2, p3, p4, x, y, z, 0)
            for k, (f, c, p1, p2, p3, p4, x, y, z) in enumerate(items)]


async def mission_flight(p: Plugins, v, sim) -> None:
    """uav2: mission_raw upload, download, start; a gripper item grabs a blue brick."""
    await telemetry_and_params(p, v)
    brick = sim.world.bricks["blue#0"]
    items = mission_items(v, brick)
    await p.mission.upload_mission(items)
    got = await p.mission.download_mission()
    assert [(i.command, i.x, i.y) for i in got] == [(i.command, i.x, i.y) for i in items]
    await arm(p)
    await p.mission.start_mission()
    await first(p.tel.subscribe_flight_mode(), lambda m: m == FlightMode.MISSION)
    progress = await first(p.mission.subscribe_mission_progress(),
                           lambda m: m.current >= 4, timeout=40)
    assert progress.total == len(items)
    assert v.gripper_state == 2 and brick.state == "carried"
    await first(p.tel.subscribe_armed(), lambda a: not a, timeout=40)
    assert await p.mission.is_mission_finished()


async def action_only(p: Plugins, v, sim) -> None:
    """uav3: telemetry, parameters, arm, takeoff, hold, land."""
    await telemetry_and_params(p, v)
    await arm(p)
    await p.action.takeoff()
    await first(p.tel.subscribe_landed_state(), lambda s: s == LandedState.IN_AIR, timeout=20)
    pos = await first(p.tel.subscribe_position(), lambda q: q.relative_altitude_m > 2.8, timeout=20)
    assert pos.relative_altitude_m == pytest.approx(3.0, abs=0.2)
    await p.action.land()
    await first(p.tel.subscribe_armed(), lambda a: not a, timeout=30)


async def rover_drive(p: Plugins, v, sim) -> None:
    """ugv1: arm, offboard body velocity + yaw rate, gripper plugin, stop."""
    await telemetry_and_params(p, v)
    await arm(p)
    start = v.position
    await p.offboard.set_velocity_body(VelocityBodyYawspeed(0.8, 0.0, 0.0, 10.0))
    await p.offboard.start()
    await first(p.tel.subscribe_flight_mode(), lambda m: m == FlightMode.OFFBOARD)
    await wait_for(lambda: asyncio.sleep(0, v.position), lambda q: math.dist(q, start) > 3.0,
                   timeout=20)
    assert v.yaw != pytest.approx(math.radians(v.config.home_yaw_deg), abs=0.1)   # it turned
    await p.offboard.set_velocity_body(VelocityBodyYawspeed(0.0, 0.0, 0.0, 0.0))
    await p.offboard.stop()
    await p.gripper.grab(1)                       # nothing within reach: closed on nothing
    await wait_for(lambda: asyncio.sleep(0, v.gripper_state), lambda s: s == 1, timeout=5)
    await p.gripper.release(1)
    await wait_for(lambda: asyncio.sleep(0, v.gripper_state), lambda s: s == 0, timeout=5)
    await p.action.disarm()
    await first(p.tel.subscribe_armed(), lambda a: not a)


@pytest.fixture
def mission2():
    return load_mission(MISSIONS / "paper_mission2.yaml")


def test_mavsdk_flies_four_vehicles_at_once(mission2):
    ports = {a.id: PORT_BASE + k for k, a in enumerate(mission2.agents)}
    sim = Simulation.from_mission(mission2, realism=Realism.ideal(), speedup=10.0, ports=ports,
                                  faults=Faults(arm_ready_after_s=2.0))
    roles = {"uav1": offboard_flight, "uav2": mission_flight, "uav3": action_only,
             "ugv1": rover_drive}

    async def main():
        config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        async with Mavsdk(config) as sdk:
            t0 = time.monotonic()
            for port in ports.values():
                await sdk.add_any_connection(f"udpout://127.0.0.1:{port}")
            systems = {}
            while len(systems) < 4 and time.monotonic() - t0 < 10:
                for s in await sdk.get_systems():
                    if await s.has_autopilot():
                        systems[await s.get_system_id()] = s
                await asyncio.sleep(0.05)
            assert sorted(systems) == sorted(v.system_id for v in sim.vehicles.values())
            plugins = {a: Plugins(systems[sim.vehicle(a).system_id]) for a in roles}
            await asyncio.gather(*(role(plugins[a], sim.vehicle(a), sim)
                                   for a, role in roles.items()))

    with sim:
        asyncio.run(main())
        report = sim.world_report()
    assert report.min_separation_m is not None and report.min_separation_m > 1.0, \
        report.pair_min_separation
    assert not report.dropped


def test_mavsdk_ardupilot_flavour(mission1):
    """MAVSDK changes its whole behaviour for ArduPilot (GUIDED + NAV_TAKEOFF, C-cast params):
    a copter takes off and flies offboard, the rover drives on body velocity in GUIDED."""
    ports = {a.id: PORT_BASE + 10 + k for k, a in enumerate(mission1.agents)}
    sim = Simulation.from_mission(mission1, realism=Realism.ideal(), speedup=10.0, flavour="ardupilot", ports=ports,
                                  faults=Faults(arm_ready_after_s=1.0))

    async def copter(p: Plugins, v) -> None:
        assert await first(p.tel.subscribe_flight_mode()) == FlightMode.STABILIZED
        assert await p.param.get_param_int("SYSID_THISMAV") == v.system_id
        await arm(p)
        await p.action.set_takeoff_altitude(3.0)
        await p.action.takeoff()
        await first(p.tel.subscribe_position(), lambda q: q.relative_altitude_m > 2.8, timeout=20)
        assert v.mode_name == "GUIDED"
        await p.offboard.set_position_ned(PositionNedYaw(2.0, 1.0, -3.0, 0.0))
        await p.offboard.start()
        await wait_for(lambda: asyncio.sleep(0, v.local.ned(v.position)),
                       lambda ned: math.dist(ned, (2.0, 1.0, -3.0)) < 0.05)
        await p.offboard.stop()
        await p.action.land()
        await first(p.tel.subscribe_armed(), lambda a: not a, timeout=30)
        assert v.landed

    async def rover(p: Plugins, v) -> None:
        await arm(p)
        start = v.position
        await p.offboard.set_velocity_body(VelocityBodyYawspeed(0.8, 0.0, 0.0, 0.0))
        await p.offboard.start()
        await wait_for(lambda: asyncio.sleep(0, v.position), lambda q: math.dist(q, start) > 2.0,
                       timeout=20)
        assert v.mode_name == "GUIDED"
        await p.offboard.stop()
        await p.action.disarm()

    async def main():
        config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        async with Mavsdk(config) as sdk:
            for port in ports.values():
                await sdk.add_any_connection(f"udpout://127.0.0.1:{port}")
            systems = {}
            t0 = time.monotonic()
            while len(systems) < len(ports) and time.monotonic() - t0 < 10:
                for s in await sdk.get_systems():
                    if await s.has_autopilot():
                        systems[await s.get_system_id()] = s
                await asyncio.sleep(0.05)
            u, g = sim.vehicle("uav1"), sim.vehicle("ugv1")
            await asyncio.gather(copter(Plugins(systems[u.system_id]), u),
                                 rover(Plugins(systems[g.system_id]), g))

    with sim:
        asyncio.run(main())


def test_mavsdk_recovers_from_dropped_acks(mission1):
    """What a real client sees of injected faults: MAVSDK's command retry gets the second
    COMMAND_ACK.  MAVSDK does not resend anything when the final MISSION_ACK is lost: its
    upload reports TIMEOUT although the vehicle stored the mission, and a second upload
    succeeds."""
    ports = {a.id: PORT_BASE + 20 + k for k, a in enumerate(mission1.agents)}
    faults = Faults(arm_ready_after_s=1.0, drop_command_ack={400: 1}, drop_mission_ack=1)
    sim = Simulation.from_mission(mission1, realism=Realism.ideal(), speedup=10.0, ports=ports, faults=faults)
    v = sim.vehicle("uav1")

    async def main():
        config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        async with Mavsdk(config) as sdk:
            await sdk.add_any_connection(f"udpout://127.0.0.1:{v.port}")
            drone = await sdk.first_autopilot(timeout_s=10)
            p = Plugins(drone)
            await arm(p)                                  # first ACK lost, MAVSDK resends
            assert v.armed and v.ack_drops == {400: 1}
            items = mission_items(v, sim.world.bricks["red#0"])
            outcome = "uploaded"
            try:
                await p.mission.upload_mission(items)
            except MissionRawError as exc:
                outcome = str(exc)
            assert "TIMEOUT" in outcome
            assert len(v.mission.items(0)) == len(items)  # stored all the same
            assert v.mission_ack_drops == 1
            await p.mission.upload_mission(items)         # the client's retry
            got = await p.mission.download_mission()
            assert [i.command for i in got] == [i.command for i in items]

    with sim:
        asyncio.run(main())
