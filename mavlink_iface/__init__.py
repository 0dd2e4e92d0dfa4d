"""MAVLink 2 vehicle links for mortar (pymavlink): connection, telemetry, commands, modes, missions.

Importing this package sets MAVLINK20=1 before pymavlink is imported, so every module
here speaks MAVLink 2 (pymavlink picks its dialect version at import time).
"""

import os

os.environ.setdefault("MAVLINK20", "1")
