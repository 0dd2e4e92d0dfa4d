"""The one objective every solver and the benchmark use (../shared/DESIGN.md).

    F = α·Q/Q_max + β·(1 − D/D_ref) + γ·(1 − C/C_ref)      (maximise)

Q_max = Σ_b max quality; D_ref = Σ_b min option duration (all bricks one after another);
C_ref = Σ_b max option cost.  Optimality gap = (F* − F) / F*.
"""

from __future__ import annotations

from dataclasses import dataclass

from planner.mission import Criteria


@dataclass(frozen=True)
class Normalisers:
    q_max: float
    d_ref: float
    c_ref: float


def objective(criteria: Criteria, norm: Normalisers, quality: float, makespan: float,
              cost: float) -> float:
    q = quality / norm.q_max if norm.q_max > 0 else 1.0
    d = makespan / norm.d_ref if norm.d_ref > 0 else 0.0
    c = cost / norm.c_ref if norm.c_ref > 0 else 0.0
    return criteria.alpha * q + criteria.beta * (1.0 - d) + criteria.gamma * (1.0 - c)


def gap(best: float, value: float) -> float:
    """Relative optimality gap (F* − F) / F*; 0 when both are 0."""
    if best == 0:
        return 0.0 if value == 0 else float("inf")
    return (best - value) / abs(best)
