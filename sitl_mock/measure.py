"""Measure the mock on this machine: the simulation thread's load and the real-time factor it
could reach with a mission's whole team connected, and MAVSDK's connect time.

    python -m sitl_mock.measure [MISSION] [--speedup 10 50] [--seconds 5] [--no-mavsdk]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import threading
import time

from planner.mission import load_mission
from sitl_mock.client import Client
from sitl_mock.faults import Faults
from sitl_mock.simulation import Simulation


def load_run(mission, speedup: float, seconds: float) -> dict:
    """Every vehicle with a pymavlink client; each UAV gets setpoints at 20 Hz (wall)."""
    sim = Simulation.from_mission(mission, speedup=speedup, ports={a.id: 0 for a in mission.agents},
                                  faults=Faults(arm_ready_after_s=0.0))
    with sim:
        clients = [Client(v.port, v.system_id) for v in sim.vehicles.values()]
        stop = threading.Event()

        def stream():
            while not stop.is_set():
                for c, v in zip(clients, sim.vehicles.values()):
                    if v.kind == "uav":
                        c.setpoint(1, 2552, pos=(0.0, 0.0, -3.0), yaw=math.pi / 2)
                    else:
                        c.setpoint(8, 1479, vel=(0.5, 0.0, 0.0), yaw_rate=0.1)
                time.sleep(0.05)
        th = threading.Thread(target=stream, daemon=True)
        th.start()
        for c in clients:
            c.command(400, 1, timeout=1.0, retries=3)
            c.result(176, 129, 6, 0, timeout=1.0, retries=3)
        busy0, wall0 = sim.busy_s, time.monotonic()
        time.sleep(seconds)
        busy = (sim.busy_s - busy0) / (time.monotonic() - wall0)
        stats = sim.stats()
        received = sum(len(c.messages) for c in clients)
        stop.set()
        th.join()
        for c in clients:
            c.close()
    stats.update(busy_fraction=round(busy, 4),
                 rtf_capacity=round(speedup / busy, 1) if busy > 0 else None,
                 client_messages_per_wall_s=round(received / max(stats["wall_s"], 1e-9)),
                 vehicles=len(sim.vehicles))
    return stats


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
    ap.add_argument("--speedup", type=float, nargs="+", default=[10.0, 50.0])
    ap.add_argument("--seconds", type=float, default=5.0, help="wall seconds per load run")
    ap.add_argument("--no-mavsdk", action="store_true")
    args = ap.parse_args(argv)
    mission = load_mission(args.mission)
    out = {"mission": mission.name, "load": [load_run(mission, s, args.seconds) for s in args.speedup]}
    if not args.no_mavsdk:
        out["mavsdk_connect"] = mavsdk_connect(mission, args.speedup[0])
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
