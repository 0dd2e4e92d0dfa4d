"""The field clock: seconds since it was made, and sleeping in those seconds.
(The SITL mock's `Simulation.clock` has the same two methods in simulated seconds.)"""

from __future__ import annotations

import time


class WallClock:
    def __init__(self):
        self._t0 = time.monotonic()

    def now(self) -> float:
        return time.monotonic() - self._t0

    def sleep(self, seconds: float) -> None:
        time.sleep(max(0.0, seconds))
