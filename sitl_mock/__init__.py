"""MAVLink SITL mock: simulated PX4/ArduPilot multicopters and rovers on loopback UDP, the brick
world they build in, and fault injection.  `Simulation.from_mission(mission).start()`."""

import os

os.environ["MAVLINK20"] = "1"   # before anything imports pymavlink

from sitl_mock.faults import Faults  # noqa: E402
from sitl_mock.simulation import Connection, Simulation  # noqa: E402
from sitl_mock.world import WorldReport  # noqa: E402

__all__ = ["Simulation", "Faults", "Connection", "WorldReport"]
