"""How long the mock's slow things take: the UGV arm's grab and release cycles and the
locate phase at a pile (the time a vehicle must be over a brick before it can grip it).

Each value is a number of simulated seconds, a range (lo, hi) drawn uniformly per event
(seeded per vehicle), or None for the plan's assumption: the mission's `timing.grab_s`,
`timing.release_s` and `timing.locate_s`.  Hover noise and tracking lag (the real-autopilot
realism work) are meant to join this dataclass.
"""

from __future__ import annotations

import random
from dataclasses import dataclass

Spec = float | tuple[float, float] | None


@dataclass(frozen=True)
class Timings:
    arm_grab_s: Spec = None       # UGV arm: DO_GRIPPER grab until the gripper state changes
    arm_release_s: Spec = None    # UGV arm: release cycle
    locate_s: Spec = None         # over a pile brick this long before a grab can close on it
    uav_grip_s: Spec = 0.0        # a UAV's gripper (magnetic): acts at once
    seed: int = 0

    @classmethod
    def instant(cls) -> "Timings":
        """The mock as it was: every gripper acts at once, nothing to locate."""
        return cls(0.0, 0.0, 0.0, 0.0)

    def validate(self) -> None:
        for name in ("arm_grab_s", "arm_release_s", "locate_s", "uav_grip_s"):
            v = getattr(self, name)
            lo, hi = (v, v) if not isinstance(v, tuple) else v
            if v is not None and not (0 <= lo <= hi):
                raise ValueError(f"timings.{name} must be >= 0 (a range lo <= hi), got {v!r}")


class Drawer:
    """One vehicle's timings, resolved against the mission and drawn from its own stream."""

    def __init__(self, timings: Timings, mission_timing, vehicle_key: int):
        timings.validate()
        self.t = timings
        self.m = mission_timing
        self.rng = random.Random(timings.seed * 1009 + vehicle_key)

    def _draw(self, spec: Spec, default: float) -> float:
        if spec is None:
            return float(default)
        if isinstance(spec, tuple):
            return self.rng.uniform(*spec)
        return float(spec)

    def grip_cycle(self, kind: str, grab: bool) -> float:
        if kind != "ugv":
            return self._draw(self.t.uav_grip_s, 0.0)
        if grab:
            return self._draw(self.t.arm_grab_s, self.m.grab_s)
        return self._draw(self.t.arm_release_s, self.m.release_s)

    def locate(self) -> float:
        return self._draw(self.t.locate_s, self.m.locate_s)
