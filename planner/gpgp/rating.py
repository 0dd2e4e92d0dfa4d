"""The referee's formulas (paper III-B): criteria rating R, r1, r2 and R_total.

Min–max normalisation over the competing candidates; when every candidate has the same
value the ratings are all 1 (equal assessments, equal ratings, no division by zero).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence


@dataclass(frozen=True)
class Assessed:
    """One candidate's assessment of one task: quality, duration, cost."""

    quality: float
    duration: float
    cost: float


def benefit(values: Sequence[float]) -> list[float]:
    """(x − min)/(max − min): more is better."""
    lo, hi = min(values), max(values)
    if hi - lo <= 0:
        return [1.0] * len(values)
    return [(v - lo) / (hi - lo) for v in values]


def costlike(values: Sequence[float]) -> list[float]:
    """(max − x)/(max − min): less is better."""
    lo, hi = min(values), max(values)
    if hi - lo <= 0:
        return [1.0] * len(values)
    return [(hi - v) / (hi - lo) for v in values]


def criteria_rating(cands: Sequence[Assessed], alpha: float, beta: float,
                    gamma: float) -> list[float]:
    """R_i(j) = α r_Q + β r_D + γ r_C for every competitor i of one task j."""
    rq = benefit([c.quality for c in cands])
    rd = costlike([c.duration for c in cands])
    rc = costlike([c.cost for c in cands])
    return [alpha * q + beta * d + gamma * c for q, d, c in zip(rq, rd, rc)]


def r2_binary(n: int, chosen: int | None) -> list[float]:
    """Paper: 1 for the candidate the market allocation S gives the task to, else 0."""
    return [1.0 if i == chosen else 0.0 for i in range(n)]


def r2_endtime(ends: Sequence[float], threshold: float) -> list[float]:
    """Authors' code: (maxEnd − end)/(maxEnd − minEnd), 0 when the gain is under
    `threshold` · maxEnd; all 1 when every end is the same."""
    lo, hi = min(ends), max(ends)
    if hi - lo <= 0:
        return [1.0] * len(ends)
    return [0.0 if hi - e < threshold * abs(hi) else (hi - e) / (hi - lo) for e in ends]


def total_rating(R: Sequence[float], r2: Sequence[float], delta: float) -> tuple[list[float], list[float]]:
    """(r1, R_total): r1 = min–max of R, R_total = δ r1 + (1 − δ) r2."""
    r1 = benefit(R)
    return r1, [delta * a + (1.0 - delta) * b for a, b in zip(r1, r2)]


def best(totals: Sequence[float], r2: Sequence[float], names: Sequence[str],
         eps: float = 1e-12) -> int:
    """Index of the winner: highest total; ties by higher r2, then smaller name."""
    top = max(totals)
    tied = [i for i, t in enumerate(totals) if t >= top - eps]
    return min(tied, key=lambda i: (-r2[i], names[i]))
