"""Clocks for the plan: the wall clock (the field, at 1x), and a clock that runs at the
vehicles' own rate, measured from their time_boot_ms (a SITL running sped up).

Both have `now()` and `sleep(seconds)`; the SITL mock's `Simulation.clock` is a third
with the same two methods.
"""

from __future__ import annotations

import time

RATE_WINDOW_S = 1.0        # wall seconds between rate estimates
MIN_RATE, MAX_RATE = 0.05, 100.0


class WallClock:
    def __init__(self):
        self._t0 = time.monotonic()

    def now(self) -> float:
        return time.monotonic() - self._t0

    def sleep(self, seconds: float) -> None:
        time.sleep(max(0.0, seconds))


class VehicleClock:
    """Seconds at the rate the reference vehicle's time_boot_ms advances against the wall.

    Continuous and monotonic: the rate is re-estimated about once per wall second and the
    clock keeps its value across a change of rate.  Until the vehicle has talked for a
    second it runs at `initial_rate`."""

    def __init__(self, initial_rate: float = 1.0):
        self.rate = float(initial_rate)
        self.link = None
        self._anchor_wall = time.monotonic()
        self._anchor_t = 0.0
        self._sample: tuple[int, float] | None = None     # (boot_ms, wall) of the last estimate
        self.estimates = 0

    @property
    def speedup(self) -> float:
        return self.rate

    def attach(self, link) -> None:
        """Take the rate from this link's vehicle (anything with a `boot_time` attribute)."""
        self.link = link

    def _update(self, wall: float) -> None:
        obs = getattr(self.link, "boot_time", None) if self.link is not None else None
        if obs is None:
            return
        if self._sample is None or obs[0] < self._sample[0]:     # first, or the vehicle rebooted
            self._sample = obs
            return
        d_wall = obs[1] - self._sample[1]
        if d_wall < RATE_WINDOW_S:
            return
        rate = (obs[0] - self._sample[0]) / 1000.0 / d_wall
        self._sample = obs
        if MIN_RATE <= rate <= MAX_RATE:
            self._anchor_t = self._value(wall)
            self._anchor_wall = wall
            self.rate = rate
            self.estimates += 1

    def settle(self, timeout_wall_s: float = 3.0) -> bool:
        """Block until the vehicle's rate has been measured once (True) or the timeout."""
        end = time.monotonic() + timeout_wall_s
        while self.estimates == 0 and time.monotonic() < end:
            self.now()
            time.sleep(0.05)
        return self.estimates > 0

    def _value(self, wall: float) -> float:
        return self._anchor_t + (wall - self._anchor_wall) * self.rate

    def now(self) -> float:
        wall = time.monotonic()
        self._update(wall)
        return self._value(wall)

    def sleep(self, seconds: float) -> None:
        time.sleep(max(0.0, seconds) / self.rate)
