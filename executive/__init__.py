"""The executive: flies a plan file over MAVLink, one runner per agent, actions started by
events (their `after` actions really finished), motions by ruckig, and a log of it all."""

import os

os.environ.setdefault("MAVLINK20", "1")
