"""Every tuning constant of the GPGP planner, overridable through `SolveOptions.params`."""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Any


@dataclass(frozen=True)
class GpgpParams:
    # protocol
    max_rounds: int | None = None       # commitment rounds; None: bricks + rounds_margin
    rounds_margin: int = 10             # automatic max_rounds beyond one round per brick
    max_steps: int = 5_000_000          # transport deliveries before giving up (safety net)
    wire: bool = False                  # pass every message through JSON (as a network would)
    # simple redundancy
    delta: float | None = None          # None: the mission's criteria delta
    r2_mode: str = ""                   # "binary" (paper text) / "endtime" (authors' code); "" = by variant
    r2_threshold: float = 0.05          # endtime r2: gains under this share of maxEnd count 0
    # market S (mortar)
    market_improve_passes: int = 1      # single-brick improvement passes after the auction
    market_complex_passes: int = 0      # the same for the S that guides complex redundancy
    # trade phase (mortar)
    trade: bool | None = None           # None: on for mortar, off for paper
    trade_max_rounds: int = 400         # rounds of proposals (bounded)
    trade_proposals: int = 3            # best moves each agent proposes per round
    trade_swap_window: int = 4          # swap partners within this distance in wall order
    trade_restarts: int = 4             # seeded perturbations when stuck
    trade_perturb_size: int = 3         # bricks changed by one perturbation
    trade_max_work: int = 400_000       # brick timings in the trade phase, all agents together
    tie_weight: float = 1e-6            # secondary score: mean agent finish, breaks F plateaus
    balance_weight: float = 1e-6        # tertiary: Σ busy² (equal F: spread work over the team)
    eps: float = 1e-9                   # a gain smaller than this is no gain

    @classmethod
    def from_options(cls, params: dict[str, Any] | None) -> "GpgpParams":
        params = dict(params or {})
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(params) - known)
        if unknown:
            raise ValueError(f"unknown gpgp parameter(s): {', '.join(unknown)} "
                             f"(known: {', '.join(sorted(known))})")
        out = replace(cls(), **params)
        if out.max_rounds is not None and int(out.max_rounds) != out.max_rounds:
            raise ValueError(f"max_rounds must be an integer, got {out.max_rounds!r}")
        if out.r2_mode not in ("", "binary", "endtime"):
            raise ValueError(f"r2_mode must be binary or endtime, got {out.r2_mode!r}")
        return out

    def as_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}
