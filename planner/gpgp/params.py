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
    # zone model (every timing is a serial schedule generation, dearer than the chain's)
    zone_market_passes: int = 0         # single-brick sweeps after the zone model's S
    trade_zone_sample: int = 200        # most candidate moves an agent times per trade round
    trade_zone_rounds: int = 20         # ... fewer, so that the work budget lasts this many
    trade_zone_max_work: int = 200_000  # trade_max_work under the zone model
    trade_zone_stall: int = 4           # fresh samples after a round without a gain
    # zone model, trade round 0: drawn list schedules (planner/gpgp/construct.py)
    zone_draw_work: int = 300_000       # options timed building them, all agents together (0: off)
    zone_draw_samples: int = 256        # most schedules built, all agents together
    zone_draw_tail: float = 0.15        # tail weight drawn from [0, this] (s of key per s of tail)
    zone_draw_key_noise: float = 0.07   # key noise: [0, this] × the mean least brick duration
    zone_draw_bid_noise: float = 0.05   # bid noise: [0, this] × the mean best brick quality
    zone_draw_starts: int = 2           # further descents from round-0 plans not taken, best first

    @classmethod
    def from_options(cls, params: dict[str, Any] | None) -> "GpgpParams":
        params = dict(params or {})
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(params) - known)
        if unknown:
            raise ValueError(f"unknown gpgp parameter(s): {', '.join(unknown)} "
                             f"(known: {', '.join(sorted(known))})")
        for key, value in params.items():
            params[key] = _typed(key, value, _KINDS[key])
        out = replace(cls(), **params)
        if out.delta is not None and not 0.0 <= out.delta <= 1.0:
            raise ValueError(f"delta must lie in [0, 1] (the paper uses [0.5, 1)), got {out.delta}")
        if out.r2_mode not in ("", "binary", "endtime"):
            raise ValueError(f"r2_mode must be binary or endtime, got {out.r2_mode!r}")
        return out

    def as_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


_KINDS = {f.name: f.type.replace(" ", "") for f in fields(GpgpParams)}


def _typed(key: str, value: Any, kind: str) -> Any:
    """The value as the parameter's type, or ValueError naming the parameter."""
    if value is None and kind.endswith("|None"):
        return None
    base = kind.removesuffix("|None")
    ok = {"bool": isinstance(value, bool),
          "int": isinstance(value, int) and not isinstance(value, bool)
          or isinstance(value, float) and value.is_integer(),
          "float": isinstance(value, (int, float)) and not isinstance(value, bool),
          "str": isinstance(value, str)}[base]
    if not ok:
        raise ValueError(f"parameter {key} must be {base}"
                         f"{' or null' if kind.endswith('|None') else ''}, got {value!r}")
    return {"int": int, "float": float}.get(base, lambda v: v)(value)
