"""Airspace leases: the separation guarantee of the executive (docs/executive.md,
"Separation").

A lease is a region of space — a 2-D shape (a union of capsules, planner/zones.py) times an
altitude band — that one vehicle may occupy.  The Airspace grants a lease only if it is at
least `min_separation_m` (3-D) away from every lease another vehicle holds, and a vehicle
moves only inside the leases it holds (the shapes and bands carry its tracking tolerance), so
any two vehicles are at least min_separation_m apart at every instant, whatever the timing.
Leases of joint partners of one brick (the same `group`) never conflict with each other.

Grants follow the plan: a request waits while it conflicts with a pending request of
another vehicle whose action is planned earlier (`priority`, the planned start), and a
vehicle that waits while holding a lease that such an earlier request needs is asked to
make way (`must_yield`).  Pure bookkeeping: no I/O, no clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

from planner.zones import Capsule, Shape, gap

Point = tuple[float, float]
GROUND_BAND_TOP_M = 1.0      # a UGV with its arm, and a UAV standing on the ground, fit below
TRACK_XY_M = 0.2             # horizontal tracking tolerance of holds, columns and transits
TOL_Z_M = 0.1                # vertical tracking tolerance of a UAV (band half-height)


@dataclass(frozen=True)
class Lease:
    holder: str
    shape: Shape
    band: tuple[float, float]       # (lowest, highest) centre altitude, m
    what: str                        # for the log: "transit to (x, y) at 5.5 m", "work pile:red"
    group: str | None = None         # joint brick: partners' leases never conflict

    @cached_property
    def box(self) -> tuple[float, float, float, float]:
        """Horizontal bounding box (x0, y0, x1, y1) of the shape."""
        return (min(min(c.a[0], c.b[0]) - c.r for c in self.shape),
                min(min(c.a[1], c.b[1]) - c.r for c in self.shape),
                max(max(c.a[0], c.b[0]) + c.r for c in self.shape),
                max(max(c.a[1], c.b[1]) + c.r for c in self.shape))

    def closer_than(self, other: "Lease", d: float) -> bool:
        """distance(other) < d, with a cheap bounding-box test first."""
        gz = max(0.0, other.band[0] - self.band[1], self.band[0] - other.band[1])
        if gz >= d:
            return False
        a, b = self.box, other.box
        gx = max(0.0, b[0] - a[2], a[0] - b[2])
        gy = max(0.0, b[1] - a[3], a[1] - b[3])
        if gx * gx + gy * gy + gz * gz >= d * d:
            return False
        return self.distance(other) < d

    def distance(self, other: "Lease") -> float:
        """Least 3-D distance between any point of one and any point of the other."""
        gh = max(0.0, gap(self.shape, other.shape))
        gz = max(0.0, other.band[0] - self.band[1], self.band[0] - other.band[1])
        return math.hypot(gh, gz)


def disc(p: Point, r: float) -> Shape:
    return (Capsule((p[0], p[1]), (p[0], p[1]), r),)


def path(a: Point, b: Point, r: float) -> Shape:
    return (Capsule((a[0], a[1]), (b[0], b[1]), r),)


@dataclass
class Request:
    holder: str
    leases: tuple[Lease, ...]
    priority: float | None           # planned start of the action; None: making way (no order)
    group: str | None = None         # joint request: granted with all members' at once
    members: frozenset[str] = frozenset()
    since: float = 0.0
    checked: int = -1                # Airspace.version of the last refusal
    use: str | None = None           # the zone use it is for ("B1.4/place"; see ZoneTurns)


def use_key(brick: str, action: str) -> str:
    """The zone use an action belongs to: GP and PU use the pick zones, GW and PD the
    place zones (planner/zones.py, ZoneModel.held)."""
    return f"{brick}/{'pick' if action in ('GP', 'PU') else 'place'}"


@dataclass
class ZoneTurns:
    """The plan's order of zone use, as plain data a fold over grant/release events
    rebuilds: per zone, the uses (a brick's pick or place, by all its carriers) in
    planned order; a use may be granted only once every earlier use of each of its zones
    has been released by all its users.  Grants therefore follow releases only: a late,
    lost or repeated message can delay a grant, never let two uses of a zone overlap."""

    queue: dict[str, list[str]] = field(default_factory=dict)       # zone -> uses, in order
    zones: dict[str, tuple[str, ...]] = field(default_factory=dict)  # use -> its zones
    users: dict[str, frozenset[str]] = field(default_factory=dict)   # use -> agents
    start: dict[str, float] = field(default_factory=dict)  # use -> planned start of its PU/PD
    released: set[tuple[str, str]] = field(default_factory=set)      # (use, agent) done

    @classmethod
    def of(cls, plan, zones, released=()) -> "ZoneTurns":
        """From a plan (planner.plan.Plan) and its mission's zone model."""
        start: dict[str, float] = {}
        users: dict[str, set[str]] = {}
        for agent, entry in plan.agents.items():
            for a in entry["actions"]:
                if a.action not in ("PU", "PD") or a.brick not in zones.pick:
                    continue
                k = use_key(a.brick, a.action)
                start[k] = min(start.get(k, math.inf), a.start_s)
                users.setdefault(k, set()).add(agent)
        t = cls(released=set(released))
        for k in sorted(start, key=lambda k: (start[k], k)):
            brick, kind = k.rsplit("/", 1)
            t.zones[k] = zones.held(brick, "PU" if kind == "pick" else "PD")
            t.users[k] = frozenset(users[k])
            t.start[k] = start[k]
            for z in t.zones[k]:
                t.queue.setdefault(z, []).append(k)
        return t

    def done(self, use: str) -> bool:
        return all((use, a) in self.released for a in self.users.get(use, ()))

    def before(self, use: str) -> list[tuple[str, str]]:
        """(zone, use) of every earlier use of `use`'s zones not yet released."""
        out = []
        for z in self.zones.get(use, ()):
            q = self.queue[z]
            out += [(z, j) for j in q[:q.index(use)] if not self.done(j)]
        return out


@dataclass
class Airspace:
    min_separation_m: float = 1.5
    margin_m: float = TRACK_XY_M     # horizontal tracking tolerance (holds/transits widened by it)
    tol_z_m: float = TOL_Z_M
    held: dict[str, list[Lease]] = field(default_factory=dict)
    pending: dict[str, Request] = field(default_factory=dict)
    # where work may happen (every zone, from the ground to the top cruise altitude): a
    # vehicle that makes way parks clear of these, so parked vehicles never block work
    work_areas: list[Lease] = field(default_factory=list)
    bounds: tuple[float, float, float, float] | None = None   # park spots inside (x0, y0, x1, y1)
    version: int = 0           # changes whenever a lease or a request does (for caching)
    turns: ZoneTurns = field(default_factory=ZoneTurns)    # the plan's order of zone use
    out: set[str] = field(default_factory=set)   # holders out of the team (where they stay)
    # ex-partners a re-plan split while they were still side by side: exempt from each
    # other until their leases are apart (they leave in their own columns and layers)
    parting: set[frozenset] = field(default_factory=set)

    def conflicts(self, a: Lease, b: Lease) -> bool:
        if a.holder == b.holder or (a.group is not None and a.group == b.group):
            return False
        if self.parting and frozenset((a.holder, b.holder)) in self.parting:
            return False
        return a.closer_than(b, self.min_separation_m - 1e-9)

    def part(self, pairs: dict[str, str]) -> list[frozenset]:
        """A new plan: holders whose held leases share a joint group (`pairs`: holder ->
        the group it will carry next, or "" for none) and will not carry that brick together
        now are parting.  Returns the pairs that are (still too close to each other)."""
        out = []
        groups: dict[str, set[str]] = {}
        for h, ls in self.held.items():
            for lease in ls:
                if lease.group is not None:
                    groups.setdefault(lease.group, set()).add(h)
        for g, holders in groups.items():
            hs = sorted(holders)
            for i, a in enumerate(hs):
                for b in hs[i + 1:]:
                    if pairs.get(a) == pairs.get(b) == g:
                        continue              # still partners on that brick
                    pair = frozenset((a, b))
                    self.parting.add(pair)
                    out.append(pair)
        if out:
            self.version += 1
        self._parted()
        return [p for p in out if p in self.parting]

    def out_in_the_way(self, leases) -> list[str]:
        """Holders out of the team whose lease (where they stay) conflicts with `leases`."""
        return sorted({h for h in self.out for g in self.held.get(h, [])
                       if any(self.conflicts(x, g) for x in leases)})

    def _parted(self) -> None:
        """Parting pairs whose leases are apart again lose their exemption."""
        for pair in list(self.parting):
            a, b = sorted(pair)
            if not any(x.closer_than(y, self.min_separation_m - 1e-9)
                       for x in self.held.get(a, []) for y in self.held.get(b, [])):
                self.parting.discard(pair)

    # -- holding ---------------------------------------------------------------------------
    def hold_initial(self, lease: Lease) -> list[str]:
        """Where a vehicle is at the start (granted unconditionally); returns the holders
        it already conflicts with (a team placed too close: the guarantee does not hold)."""
        clash = sorted({g.holder for h, ls in self.held.items() if h != lease.holder
                        for g in ls if self.conflicts(lease, g)})
        self.held.setdefault(lease.holder, []).append(lease)
        self.version += 1
        return clash

    def leases_of(self, holder: str) -> list[Lease]:
        return list(self.held.get(holder, []))

    def keep_only(self, holder: str, keep: list[Lease]) -> None:
        """Release every lease of `holder` but `keep` (which must be a subset of what it
        holds or lie inside it: shrinking never creates a conflict)."""
        self.held[holder] = list(keep)
        self.version += 1
        if self.parting:
            self._parted()

    # -- requesting ------------------------------------------------------------------------
    def request(self, holder: str, leases: tuple[Lease, ...], priority: float | None,
                now: float = 0.0, group: str | None = None,
                members: tuple[str, ...] = (), use: str | None = None) -> bool:
        """Ask for `leases` (in addition to what `holder` holds); True once granted.
        `use`: the zone use the leases are for (granted only in its turn, ZoneTurns).
        Idempotent: call again every tick while waiting.  A zone use ranks by the planned
        start of its PU/PD (so requests rank as their turns do)."""
        if use is not None and priority is not None and use in self.turns.start:
            priority = self.turns.start[use]
        r = self.pending.get(holder)
        if r is None or r.leases != leases or r.priority != priority or r.use != use:
            r = self.pending[holder] = Request(holder, leases, priority, group,
                                               frozenset(members) | {holder}, now, use=use)
            self.version += 1
        if r.checked == self.version:
            return False                 # refused before, and nothing changed since
        if group is not None:
            team = [self.pending.get(m) for m in r.members]
            if any(q is None or q.group != group for q in team):
                r.checked = self.version
                return False
        else:
            team = [r]
        if self.blockers_of(team):
            r.checked = self.version
            return False
        for q in team:
            self.held.setdefault(q.holder, []).extend(q.leases)
            del self.pending[q.holder]
        self.version += 1
        return holder not in self.pending

    def granted(self, holder: str, leases: tuple[Lease, ...]) -> bool:
        """True when `leases` are held (a partner's call may have granted them)."""
        have = self.held.get(holder, [])
        return holder not in self.pending and all(lease in have for lease in leases)

    def withdraw(self, holder: str) -> None:
        if self.pending.pop(holder, None) is not None:
            self.version += 1

    def retire(self, holder: str, where=None) -> None:
        """`holder` is out of the team: no request, every use of its released, and no
        lease but, if its last position `where` is known, the column from the ground up
        to it (it stays there: hovering, landing or crashed)."""
        self.pending.pop(holder, None)
        self.held.pop(holder, None)
        if where is not None:
            self.out.add(holder)
            self.held[holder] = [Lease(holder, disc(where[:2], self.margin_m),
                                       (0.0, where[2] + self.tol_z_m),
                                       f"where it went out ({where[0]:.1f}, {where[1]:.1f})")]
        self.turns.released |= {(u, holder) for u, who in self.turns.users.items()
                                if holder in who}
        self.version += 1

    def release_use(self, use: str, holder: str) -> None:
        """`holder` is done with the zones of `use` (its leases there are given back)."""
        if (use, holder) not in self.turns.released:
            self.turns.released.add((use, holder))
            self.version += 1

    def follow(self, plan, zones) -> None:
        """Take the order of zone use from `plan` (again after a re-plan: what was
        released stays released)."""
        self.turns = ZoneTurns.of(plan, zones, self.turns.released)
        self.version += 1

    def blockers_of(self, team: list[Request]) -> list[tuple[str, str]]:
        """(holder, what) of every lease or earlier request that keeps `team` waiting."""
        members = set().union(*(q.members for q in team))
        out: list[tuple[str, str]] = []
        for q in team:
            if q.use is not None:
                out += [(",".join(sorted(self.turns.users.get(j, ()))),
                         f"{z} for {j}, its turn before {q.use}")
                        for z, j in self.turns.before(q.use)]
            for lease in q.leases:
                for other, granted in self.held.items():
                    if other in members or other in self.out and self._inside(q.holder, other):
                        continue
                    out += [(other, g.what) for g in granted if self.conflicts(lease, g)]
                if q.priority is None:
                    continue
                for other, p in self.pending.items():
                    if other in members or not _before(p, q):
                        continue
                    if any(self.conflicts(lease, x) for x in p.leases):
                        out.append((other, f"its earlier request for {p.leases[0].what}"))
        return sorted(set(out))

    def _inside(self, holder: str, out: str) -> bool:
        """Whether `holder` already holds a lease too close to where `out` went out (its
        partner in a joint carry): it is let leave without that check."""
        return any(self.conflicts(h, g) for h in self.held.get(holder, [])
                   for g in self.held.get(out, []))

    def blockers(self, holder: str) -> list[tuple[str, str]]:
        r = self.pending.get(holder)
        if r is None:
            return []
        team = [self.pending[m] for m in r.members if m in self.pending] or [r]
        return self.blockers_of(team)

    def must_yield(self, holder: str) -> Request | None:
        """The earliest pending request of another vehicle (planned before `holder`'s own
        pending request, if any) that a lease of `holder` blocks."""
        mine = self.pending.get(holder)
        if mine is None or mine.priority is None:
            mine = Request(holder, (), math.inf)
        best = None
        for other, r in self.pending.items():
            if other == holder or holder in r.members or not _before(r, mine):
                continue
            if any(self.conflicts(x, g) for x in r.leases for g in self.held.get(holder, [])):
                if best is None or _before(r, best):
                    best = r
        return best

    def free_spot(self, holder: str, lease: Lease, park: bool = False) -> bool:
        """Whether `lease` conflicts with no lease held by others; for a park spot also
        with no pending request of another vehicle and no work area."""
        for other, granted in self.held.items():
            if other != holder and any(self.conflicts(lease, g) for g in granted):
                return False
        if not park:
            return True
        if self.bounds is not None:
            x0, y0, x1, y1 = self.bounds
            if not all(x0 <= c.a[0] <= x1 and y0 <= c.a[1] <= y1 for c in lease.shape):
                return False
        for other, r in self.pending.items():
            if other != holder and any(self.conflicts(lease, x) for x in r.leases):
                return False
        return not any(lease.closer_than(w, self.min_separation_m - 1e-9)
                       for w in self.work_areas)

    def violations(self) -> list[tuple[str, str, float]]:
        """Pairs of held leases of different vehicles that conflict (always empty unless the
        initial positions already did): (holder a, holder b, distance)."""
        out = []
        items = [(h, lease) for h, ls in self.held.items() for lease in ls]
        for i, (h1, l1) in enumerate(items):
            for h2, l2 in items[i + 1:]:
                if h1 != h2 and self.conflicts(l1, l2):
                    out.append((h1, h2, l1.distance(l2)))
        return out


def airspace_of(zones, configs: dict, plan=None) -> Airspace:
    """The lease table of a mission (zones: planner.zones.ZoneModel; configs: agent id ->
    AgentConfig): its separation, its zones as work areas (up to the
    highest cruise altitude), the area park spots may lie in (zones and homes + 3 m) and,
    given the plan, its order of zone use."""
    top = max((c.cruise_altitude for c in configs.values() if c.type == "uav"), default=1.0)
    areas = [Lease("", z.shape, (0.0, top + TOL_Z_M), z.id) for z in zones.zones]
    xs = [c.a[0] for z in zones.zones for c in z.shape] + [c.b[0] for z in zones.zones
                                                          for c in z.shape]
    ys = [c.a[1] for z in zones.zones for c in z.shape] + [c.b[1] for z in zones.zones
                                                          for c in z.shape]
    xs += [c.home[0] for c in configs.values()]
    ys += [c.home[1] for c in configs.values()]
    air = Airspace(zones.min_separation_m, work_areas=areas,
                   bounds=(min(xs) - 3, min(ys) - 3, max(xs) + 3, max(ys) + 3))
    if plan is not None:
        air.turns = ZoneTurns.of(plan, zones)
    return air


def _before(p: Request, q: Request) -> bool:
    """Plan order of two requests: planned start, then holder id (ties are broken, so of
    two vehicles blocking each other exactly one makes way).  Making-way requests (no
    priority) are in no order."""
    if p.priority is None or q.priority is None:
        return False
    return (p.priority, p.holder) < (q.priority, q.holder)
