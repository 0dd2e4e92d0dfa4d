"""MAVLink SITL mock: simulated PX4/ArduPilot multicopters and rovers on loopback UDP, the brick
world they build in, and fault injection.  `Simulation.from_mission(mission).start()`."""

import os

os.environ["MAVLINK20"] = "1"   # before anything imports pymavlink

from sitl_mock.faults import Faults  # noqa: E402
from sitl_mock.realism import Realism  # noqa: E402

__all__ = ["Simulation", "Faults", "Realism", "Connection", "WorldReport"]


def __getattr__(name: str):
    """Import the simulation (pymavlink and all) only when it is used, so that merely
    registering `mortar sitl` does not slow every `mortar` command."""
    if name in ("Simulation", "Connection"):
        from sitl_mock import simulation
        return getattr(simulation, name)
    if name == "WorldReport":
        from sitl_mock.world import WorldReport
        return WorldReport
    raise AttributeError(f"module 'sitl_mock' has no attribute {name!r}")
