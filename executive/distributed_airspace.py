"""Airspace claims across processes: a rule whose grants follow from release events only.

Every process holds the same plan, so every process can list the same *claims*: each GP
and GW action claims the column over its pile brick or slot (held until that agent frees
it after PU or PD).  The claims are put in one total order known to all: the planned start
of the use the claim is for (the PU after a GP, the PD after a GW), then agent id, then
action id.  Not the claiming action's start: under the zone model a UGV's long drive to
the wall can start, and even end, before the drive of the UAVs that lay the brick it rests
on; ordered so, the UGV's claim blocked the UAVs' while the UGV waited for its support — a
deadlock.  Ordered by the plan's own use times, a claim never waits for one whose brick
the plan lays after its own.

Why two agents never hold overlapping columns at once, whatever the delay or loss: take
two overlapping claims j < k of different agents for different bricks.  k is granted only
after the release event of j has reached k's process; the owner of j sends it only after
it stopped using j (it climbed out); and j's owner can only hold j before releasing it.  A
release is never taken back (the set of released claims only grows), and j < k in the same
order for every process, so j is never waiting on k.  Delay or loss of a release event can
only delay the grant of k, never make it early; a duplicate changes nothing.  See
docs/distributed.md.

The runners keep their leases (executive/airspace.py) in a `NetAirspace`: this process's
own lease table, whose zone uses (a brick's pick or place) are granted only together with
the agent's claim for that brick, and given back with it.  Other processes' leases are not
known here; across processes the claims above are what keeps vehicles apart.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from dataclasses import fields

from executive.airspace import Airspace, Lease, Request, airspace_of, disc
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
    use_s: float                   # planned start of the PU or PD it is for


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
        uses = {(a.action, a.brick): a.start_s for a in entry["actions"]
                if a.action in ("PU", "PD")}
        for a in entry["actions"]:
            if a.action in CLAIMING:
                use = uses.get(("PU" if a.action == "GP" else "PD", a.brick), a.end_s)
                rows.append((use, agent, a.id, a.brick, column(a, configs.get(agent))))
    rows.sort(key=lambda r: (round(r[0], 6), r[1], r[2]))
    return [Claim(k, agent, aid, brick, xy, use)
            for k, (use, agent, aid, brick, xy) in enumerate(rows)]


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


class NetAirspace(Airspace):
    """The lease table of one agent's process on a NetBoard (`board`, set by the board).

    - a request for a zone use first needs this agent's next claim for the brick
      (`NetBoard.claim`, granted in claim order); refused, it waits as a pending request;
    - a released use (`release_use`) or a retired holder releases the claim;
    - make-way (`must_yield`) and park spots (`free_spot`) also look at the columns other
      agents claim or want (the replicated claims and requests).
    The plan's order of zone use comes from the claims, so `turns` stays empty here."""

    board = None

    def request(self, holder, leases, priority, now=0.0, group=None, members=(), use=None):
        # a joint request is granted with the partners' at once in process; here the
        # partners' requests are in their own processes (the rendezvous starts the pair
        # together), so it is asked alone — its leases keep the brick's group
        group, members = None, ()
        if use is not None and holder == self.board.me:
            brick = use.rsplit("/", 1)[0]
            c = self.board._my_claim(brick)
            if c is not None and not self.board.claim(holder, c.xy, brick):
                r = self.pending.get(holder)
                if r is None or r.leases != leases or r.use != use:
                    self.pending[holder] = Request(holder, leases, priority, group,
                                                   frozenset(members) | {holder}, now, use=use)
                    self.version += 1
                return False
        return super().request(holder, leases, priority, now, group, members, use)

    def release_use(self, use: str, holder: str) -> None:
        super().release_use(use, holder)
        if holder == self.board.me:
            self.board.free(holder)

    def retire(self, holder: str, where=None) -> None:
        super().retire(holder, where)
        if holder == self.board.me:
            self.board.free(holder)

    def blockers(self, holder: str) -> list[tuple[str, str]]:
        out = super().blockers(holder)
        b = self.board
        if holder == b.me and holder in b.requests:
            xy, brick = b.requests[holder]
            c = b._my_claim(brick)
            if c is not None:
                out += [(b.claim_list[j].agent, f"its earlier claim for "
                         f"{b.claim_list[j].brick}") for j in b.blocking.get(c.index, ())
                        if j not in b.released]
            mates = b.partners(brick)
            out += [(other, f"stands within {b.claim_radius_m:g} m of the column")
                    for other, p in b.positions.items()
                    if other != holder and other not in mates
                    and math.dist(p[:2], xy) < b.claim_radius_m]
        return sorted(set(out))

    def _columns(self, holder: str) -> list[tuple[str, tuple[float, float], str]]:
        b = self.board
        return [(a, xy, brick) for a, (xy, brick) in list(b.claims.items())
                + list(b.requests.items()) if a != holder]

    def must_yield(self, holder: str) -> Request | None:
        mine = super().must_yield(holder)
        if mine is not None or holder != self.board.me:
            return mine
        here = self.board.positions.get(holder)
        if here is None:
            return None
        brick = self.board.requests.get(holder, (None, None))[1]
        spots = self.board.in_the_way(holder, here[:2], brick)
        for other, xy, _ in self._columns(holder):
            if xy in spots:
                return Request(other, (self._column_lease(other, xy),), None)
        return None

    def free_spot(self, holder: str, lease: Lease, park: bool = False) -> bool:
        if not super().free_spot(holder, lease, park):
            return False
        return not park or not any(lease.closer_than(self._column_lease(a, xy), 1e-9)
                                   for a, xy, _ in self._columns(holder))

    def _column_lease(self, agent: str, xy) -> Lease:
        return Lease(agent, disc(xy, self.board.claim_radius_m + 0.3), (-1e3, 1e3),
                     f"the column {agent} claims at ({xy[0]:.1f}, {xy[1]:.1f})")


def net_airspace(zones, configs: dict) -> NetAirspace:
    """The mission's lease table (airspace_of) for one process, without zone turns."""
    air = NetAirspace()
    if zones is not None:
        base = airspace_of(zones, configs)
        for f in fields(Airspace):
            if f.name != "turns":
                setattr(air, f.name, getattr(base, f.name))
    return air
