"""How late the executive's setpoint ticks run against their schedule.

The executor adds one sample per runner tick: the plan time it was due and how late it ran
(clock seconds).  `stats` gives count, median, p99 and max for any window of plan time, in
milliseconds of the clock and of the wall (clock seconds / speed-up), so a benchmark can
compare two phases of one run.
"""

from __future__ import annotations

import math
from array import array
from dataclasses import dataclass, field


@dataclass
class TickLateness:
    speedup: float = 1.0                           # clock seconds per wall second
    t: array = field(default_factory=lambda: array("d"))      # plan time of each tick
    late: array = field(default_factory=lambda: array("d"))   # clock seconds late

    def add(self, t: float, late: float) -> None:
        self.t.append(t)
        self.late.append(late)

    def __len__(self) -> int:
        return len(self.late)

    def window(self, t_from: float = -math.inf, t_to: float = math.inf) -> list[float]:
        return [x for t, x in zip(self.t, self.late) if t_from <= t < t_to]

    def stats(self, t_from: float = -math.inf, t_to: float = math.inf) -> dict:
        """count, median/p99/max lateness in clock ms and in wall ms, over [t_from, t_to)."""
        xs = sorted(self.window(t_from, t_to))
        out: dict = {"count": len(xs), "speedup": self.speedup}
        if not xs:
            return out
        values = {"median": _quantile(xs, 0.5), "p99": _quantile(xs, 0.99), "max": xs[-1]}
        for name, v in values.items():
            out[f"{name}_ms"] = round(v * 1000, 3)
            out[f"{name}_wall_ms"] = round(v * 1000 / (self.speedup or 1.0), 3)
        return out


def _quantile(sorted_xs: list[float], q: float) -> float:
    """Nearest-rank quantile of sorted values."""
    k = max(0, min(len(sorted_xs) - 1, math.ceil(q * len(sorted_xs)) - 1))
    return sorted_xs[k]
