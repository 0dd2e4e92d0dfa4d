"""Airspace claims across processes: a rule whose grants follow from release events only.

Every process holds the same plan, so every process can list the same *claims*: each GP
and GW action claims the column over its pile brick or slot (held until that agent frees
it after PU or PD).  The claims are put in one total order known to all: the planned start
of the claiming action, then agent id, then action id.  Claim k is *blocked by* every
earlier claim j of another agent, for another brick (joint partners never conflict), whose
column lies closer than the claim radius.

    claim k is granted  <=>  every claim that blocks k has been released.

Why two agents never hold overlapping columns at once, whatever the delay or loss: take
two overlapping claims j < k of different agents for different bricks.  k is granted only
after the release event of j has reached k's process; the owner of j sends it only after
it stopped using j (it climbed out); and j's owner can only hold j before releasing it.  A
release is never taken back (the set of released claims only grows), and j < k in the same
order for every process, so j is never waiting on k.  Delay or loss of a release event can
only delay the grant of k, never make it early; a duplicate changes nothing.  See
docs/distributed.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mavlink_iface import frames
from planner.plan import Plan

CLAIMING = ("GP", "GW")


@dataclass(frozen=True)
class Claim:
    index: int                     # position in the total order
    agent: str
    action: str                    # the claiming action's id
    brick: str
    xy: tuple[float, float]        # the column (the vehicle's origin above the target)
    start_s: float                 # planned start of the claiming action


def column(action, cfg) -> tuple[float, float]:
    """Where the agent's origin stands over the action's target (UAV.body_point in xy)."""
    if cfg is None or cfg.type != "uav":
        return (action.target[0], action.target[1])
    ox, oy, _ = cfg.gripper.offset
    rx, ry = frames.rotate(ox, oy, math.radians(action.yaw_deg))
    return (action.target[0] - rx, action.target[1] - ry)


def claim_table(plan: Plan, configs: dict) -> list[Claim]:
    """Every claim of the plan in the one order all processes agree on."""
    rows = []
    for agent, entry in plan.agents.items():
        for a in entry["actions"]:
            if a.action in CLAIMING:
                rows.append((a.start_s, agent, a.id, a.brick, column(a, configs.get(agent))))
    rows.sort(key=lambda r: (round(r[0], 6), r[1], r[2]))
    return [Claim(k, agent, aid, brick, xy, start)
            for k, (start, agent, aid, brick, xy) in enumerate(rows)]


def blockers(claims: list[Claim], radius_m: float) -> dict[int, tuple[int, ...]]:
    """Claim index -> the earlier claims that must be released before it is granted."""
    out = {}
    for k, c in enumerate(claims):
        out[k] = tuple(j.index for j in claims[:k]
                       if j.agent != c.agent and j.brick != c.brick
                       and math.dist(j.xy, c.xy) < radius_m)
    return out


def granted(k: int, blocking: dict[int, tuple[int, ...]], released: set[int]) -> bool:
    return all(j in released for j in blocking[k])
