"""One simulated clock for all vehicles: sim time = wall time elapsed since start × speed-up."""

from __future__ import annotations

import time


class SimClock:
    """Simulated seconds since `start()`; before start the clock reads 0."""

    def __init__(self, speedup: float = 1.0):
        if not speedup > 0:
            raise ValueError(f"speed-up must be positive, got {speedup}")
        self.speedup = float(speedup)
        self._t0: float | None = None

    def start(self) -> None:
        if self._t0 is None:
            self._t0 = time.monotonic()

    @property
    def started(self) -> bool:
        return self._t0 is not None

    def now(self) -> float:
        """Simulated seconds since start."""
        if self._t0 is None:
            return 0.0
        return (time.monotonic() - self._t0) * self.speedup

    def wall(self, sim_seconds: float) -> float:
        """Wall seconds that `sim_seconds` of simulated time take."""
        return sim_seconds / self.speedup

    def sleep(self, sim_seconds: float) -> None:
        """Block the caller for `sim_seconds` of simulated time."""
        time.sleep(max(0.0, sim_seconds) / self.speedup)
