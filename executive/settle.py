"""When a hovering vehicle counts as settled over its target (pure; value in, value out).

Settled means: within tolerance and slow enough over a short window — the median of the
position samples of the last `window_s` (at least `samples` of them) is within the
horizontal and the vertical tolerance, the median reported speed is at most `speed`,
and the vehicle does not drift: its median velocity (per axis, so noise cancels and a
steady drift does not) would carry it less than the tolerance over the window, and the
medians of the window's first and second halves lie within the tolerance of each other.  Neither one sample nor perfect stillness: noise of
a few cm on single samples is fine, a steady drift through the target is not.

`steady` (slow, no drift, not closing in on the target, but off target) is what lets the
runner re-approach with the median error corrected: a real multicopter holds its
position a few cm off target (estimator bias), and waiting does not remove that.  A
vehicle still converging (its velocity points at the target at more than half the
tolerance per second) is not steady: correcting it early would overshoot.
"""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass

from planner.agent_config import Tolerances
from planner.wall import SLOT_TOL_M


@dataclass(frozen=True)
class SettleRule:
    tol_xy: float
    tol_z: float
    speed: float
    window_s: float
    samples: int

    @classmethod
    def from_tolerances(cls, t: Tolerances, slot_tol: float = SLOT_TOL_M) -> "SettleRule":
        """The settle tolerance is `settle_share` of the wall's slot tolerance, vertically too."""
        tol = t.settle_share * slot_tol
        return cls(tol, tol, t.settle_speed, t.settle_window_s, t.settle_samples)


@dataclass(frozen=True)
class Verdict:
    settled: bool
    steady: bool                 # a full window, slow and not drifting (maybe off target)
    error: tuple[float, float, float] | None   # median (measured - target), ENU
    error_xy: float
    error_z: float
    speed: float
    drift: float
    samples: int
    closing: float = 0.0          # median velocity towards the target, m/s

    def describe(self) -> str:
        if self.error is None:
            return "no position samples"
        return (f"median error {self.error_xy:.3f} m horizontal, {self.error_z:.3f} m vertical, "
                f"speed {self.speed:.3f} m/s (closing {self.closing:+.3f}), drift {self.drift:.3f} m "
                f"over {self.samples} samples")


class SettleWindow:
    """Position samples (time, error vector, velocity vector) of the last window."""

    def __init__(self, rule: SettleRule):
        self.rule = rule
        self.samples: list[tuple[float, tuple[float, float, float],
                                 tuple[float, float, float]]] = []

    def clear(self) -> None:
        self.samples.clear()

    def add(self, t: float, error: tuple[float, float, float],
            velocity: tuple[float, float, float]) -> None:
        """One position sample: error = measured - target, velocity as reported (ENU)."""
        self.samples.append((t, tuple(error), tuple(velocity)))
        cut = t - self.rule.window_s
        while self.samples and self.samples[0][0] < cut:
            self.samples.pop(0)

    def verdict(self) -> Verdict:
        r = self.rule
        s = self.samples
        if not s:
            return Verdict(False, False, None, math.inf, math.inf, math.inf, math.inf, 0)
        med = tuple(statistics.median(e[k] for _, e, _ in s) for k in range(3))
        exy, ez = math.hypot(med[0], med[1]), abs(med[2])
        speed = statistics.median(math.sqrt(sum(x * x for x in v)) for _, _, v in s)
        vel = [statistics.median(v[k] for _, _, v in s) for k in range(3)]
        creep = math.sqrt(sum(x * x for x in vel)) * r.window_s     # m over the window
        closing = statistics.median(-sum(a * b for a, b in zip(e, v)) / max(math.dist(e, (0, 0, 0)), 1e-6)
                                    for _, e, v in s)
        half = len(s) // 2
        if half >= 1:
            a = [statistics.median(e[k] for _, e, _ in s[:half]) for k in range(3)]
            b = [statistics.median(e[k] for _, e, _ in s[half:]) for k in range(3)]
            drift = math.dist(a, b)
        else:
            drift = 0.0
        full = len(s) >= r.samples and s[-1][0] - s[0][0] >= r.window_s * 0.75
        slow = speed <= r.speed
        within = exy <= r.tol_xy and ez <= r.tol_z
        settled = full and slow and within and max(drift, creep) <= min(r.tol_xy, r.tol_z)
        tol = min(r.tol_xy, r.tol_z)
        steady = full and slow and drift <= tol / 2 and closing <= tol / 2
        return Verdict(settled, steady, med, exy, ez, speed, drift, len(s), closing)
