"""Measure the mock on this machine: the process CPU time the simulation takes (idle, and
with a mission's whole team connected and streaming), and MAVSDK's connect time.

CPU is the simulating process's own CPU time (time.process_time), over wall time; the
pymavlink clients of a streaming run live in a separate process, so their work is not counted.

    python -m sitl_mock.measure [MISSION] [--speedup 10 50] [--seconds 5] [--idle 1] [--no-mavsdk]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import multiprocessing
import time

from planner.mission import load_mission
from sitl_mock.faults import Faults
from sitl_mock.simulation import Simulation


def _cpu_window(sim: Simulation, seconds: float) -> dict:
    """Process CPU over `seconds` of wall time, with the simulation's counters."""
    steps0, wake0 = sim.steps, sim.wakeups
    cpu0, wall0 = time.process_time(), time.monotonic()
    time.sleep(seconds)
    cpu, wall = time.process_time() - cpu0, time.monotonic() - wall0
    return {"wall_s": round(wall, 3), "cpu_s": round(cpu, 3),
            "cpu_fraction": round(cpu / wall, 4),
            "steps_per_wall_s": round((sim.steps - steps0) / wall, 1),
            "wakeups_per_wall_s": round((sim.wakeups - wake0) / wall, 1)}


def idle_run(mission, speedup: float, seconds: float) -> dict:
    """The mock with no client at all (as `mortar sitl` waiting for one)."""
    sim = Simulation.from_mission(mission, speedup=speedup, ports={a.id: 0 for a in mission.agents})
    with sim:
        time.sleep(min(1.0, seconds / 4))      # past start-up
        out = _cpu_window(sim, seconds)
        out.update(sim_s=round(sim.sim_time(), 3))
    return {"run": "idle", "speedup": speedup, "vehicles": len(sim.vehicles), **out}


def _clients(targets: list[tuple[int, int, str]], ready, stop) -> None:
    """In a child process: one pymavlink client per vehicle; arm each, OFFBOARD, and stream
    setpoints at 20 Hz (wall) until told to stop."""
    from sitl_mock.client import Client

    clients = [(Client(port, sysid), kind) for port, sysid, kind in targets]
    for c, _ in clients:
        c.command(400, 1, timeout=1.0, retries=3)
    ready.set()
    started = False
    while not stop.is_set():
        for c, kind in clients:
            if kind == "uav":
                c.setpoint(1, 2552, pos=(0.0, 0.0, -3.0), yaw=math.pi / 2)
            else:
                c.setpoint(8, 1479, vel=(0.5, 0.0, 0.0), yaw_rate=0.1)
        if not started:
            for c, _ in clients:
                c.result(176, 129, 6, 0, timeout=1.0, retries=3)
            started = True
        time.sleep(0.05)
    for c, _ in clients:
        c.close()


def load_run(mission, speedup: float, seconds: float) -> dict:
    """Every vehicle with a pymavlink client (in another process); each UAV gets position
    setpoints at 20 Hz wall, the UGV body-velocity commands: all armed and moving."""
    sim = Simulation.from_mission(mission, speedup=speedup, ports={a.id: 0 for a in mission.agents},
                                  faults=Faults(arm_ready_after_s=0.0))
    ctx = multiprocessing.get_context("spawn")
    ready, stop = ctx.Event(), ctx.Event()
    with sim:
        targets = [(v.port, v.system_id, v.kind) for v in sim.vehicles.values()]
        proc = ctx.Process(target=_clients, args=(targets, ready, stop), daemon=True)
        proc.start()
        try:
            if not ready.wait(60.0):
                raise RuntimeError("the client process did not connect within 60 s")
            time.sleep(1.0)                     # OFFBOARD switched, streams flowing
            sent0 = sum(ep.sent for ep in sim.endpoints.values())
            recv0 = sum(ep.received for ep in sim.endpoints.values())
            out = _cpu_window(sim, seconds)
            sent = sum(ep.sent for ep in sim.endpoints.values()) - sent0
            recv = sum(ep.received for ep in sim.endpoints.values()) - recv0
            armed = sum(v.armed for v in sim.vehicles.values())
            offboard = sum(v.mode.behaviour == "setpoint" for v in sim.vehicles.values())
        finally:
            stop.set()
            proc.join(10.0)
    out.update(sim_s=round(sim.sim_time(), 3), dt=sim.dt,
               datagrams_out_per_wall_s=round(sent / out["wall_s"]),
               datagrams_in_per_wall_s=round(recv / out["wall_s"]),
               armed=armed, in_setpoint_mode=offboard)
    return {"run": "streaming", "speedup": speedup, "vehicles": len(sim.vehicles), **out}


def mavsdk_connect(mission, speedup: float) -> dict:
    """Seconds from add_any_connection to each vehicle being discovered as an autopilot."""
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk

    sim = Simulation.from_mission(mission, speedup=speedup, ports={a.id: 0 for a in mission.agents})

    async def main() -> dict:
        config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        async with Mavsdk(config) as sdk:
            t0 = time.monotonic()
            first_t = None
            for v in sim.vehicles.values():
                await sdk.add_any_connection(f"udpout://127.0.0.1:{v.port}")
            seen: set[int] = set()
            while len(seen) < len(sim.vehicles) and time.monotonic() - t0 < 20:
                for s in await sdk.get_systems():
                    if await s.has_autopilot():
                        seen.add(await s.get_system_id())
                if seen and first_t is None:
                    first_t = time.monotonic() - t0
                await asyncio.sleep(0.005)
            return {"first_s": round(first_t or math.nan, 3),
                    "all_s": round(time.monotonic() - t0, 3), "found": len(seen)}

    with sim:
        return asyncio.run(main())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sitl_mock.measure", description=__doc__.split("\n")[0])
    ap.add_argument("mission", nargs="?", default="configs/missions/paper_mission2.yaml")
    ap.add_argument("--speedup", type=float, nargs="+", default=[10.0, 50.0],
                    help="speed-ups of the streaming runs")
    ap.add_argument("--idle", type=float, nargs="*", default=[1.0], metavar="SPEEDUP",
                    help="speed-ups of the idle runs (no client; default 1)")
    ap.add_argument("--seconds", type=float, default=5.0, help="wall seconds per run")
    ap.add_argument("--no-mavsdk", action="store_true")
    args = ap.parse_args(argv)
    mission = load_mission(args.mission)
    out = {"mission": mission.name,
           "idle": [idle_run(mission, s, args.seconds) for s in args.idle],
           "load": [load_run(mission, s, args.seconds) for s in args.speedup]}
    if not args.no_mavsdk:
        out["mavsdk_connect"] = mavsdk_connect(mission, args.speedup[0])
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
