"""Conflict zones: the places where robots can get in each other's way, derived once from a
mission and shared by the planner (zones are non-shareable TÆMS resources) and the
executive (zone leases), so that what the plan keeps apart the flight keeps apart.

Every pile is a zone, and the wall is cut along its axis into sections of at most
`zones.wall_section_m` (default: min_separation_m + 2 × the team's largest radius).  A
zone's shape is a capsule (a segment with a radius) that holds every point where a
vehicle's centre can be while it works there: above each grip point for a UAV (the
gripper offset taken back), beside it for the UGV (its arm offset), for every option the
mission allows, widened by `zones.margin_m` for tracking error.

An action that works in a zone holds every zone its own work capsule comes within
`min_separation_m` of (its own zone always; a neighbouring one near a boundary).  Sound by
construction: if two actions hold disjoint zone sets, each one's work shape lies inside
one of its own zones, which the other's work shape is at least min_separation_m away from, so
the two vehicles' centres are at least that far apart while both work.  Transit between
zones is kept apart by the executive (docs/executive.md), not by these zones.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from planner.mission import Mission
from planner.wall import grip_offsets, pile_positions, pile_size, wall_bricks

Point = tuple[float, float]


@dataclass(frozen=True)
class Capsule:
    """All points within `r` of the segment a–b (a disc when a == b)."""

    a: Point
    b: Point
    r: float

    def gap(self, other: "Capsule") -> float:
        """Least distance between the two shapes (negative when they overlap)."""
        return segment_distance(self.a, self.b, other.a, other.b) - self.r - other.r

    def contains(self, p: Point, slack: float = 0.0) -> bool:
        return point_segment_distance(p, self.a, self.b) <= self.r + slack


Shape = tuple[Capsule, ...]      # a union of capsules


def gap(s: Shape, t: Shape) -> float:
    """Least distance between two unions of capsules (negative when they overlap)."""
    return min(a.gap(b) for a in s for b in t)


def inside(s: Shape, p: Point, slack: float = 0.0) -> bool:
    return any(c.contains(p, slack) for c in s)


@dataclass(frozen=True)
class Zone:
    id: str                       # "pile:<colour>" or "wall:<k>" (k from 1, along the wall)
    kind: str                     # "pile" | "wall"
    shape: Shape                  # the union of the work shapes of its bricks
    bricks: tuple[str, ...]       # wall bricks picked from this pile / placed in this section


@dataclass(frozen=True)
class ZoneModel:
    min_separation_m: float
    margin_m: float
    zones: tuple[Zone, ...]
    pick: dict[str, tuple[str, ...]]      # brick -> zones its pick-up holds (GP end, PU, climb)
    place: dict[str, tuple[str, ...]]     # brick -> zones its placement holds (GW end, PD, climb)
    work: dict[tuple[str, str], Shape]    # (brick, "pick" | "place") -> where centres can be

    def zone(self, zone_id: str) -> Zone:
        for z in self.zones:
            if z.id == zone_id:
                return z
        raise KeyError(zone_id)

    def held(self, brick: str, action: str) -> tuple[str, ...]:
        """Zones an action of a brick holds: PU and GP → pick zones, PD and GW → place zones."""
        return self.pick[brick] if action in ("GP", "PU") else self.place[brick]


def point_segment_distance(p: Point, a: Point, b: Point) -> float:
    ax, ay = a
    dx, dy = b[0] - ax, b[1] - ay
    n = dx * dx + dy * dy
    t = 0.0 if n == 0 else max(0.0, min(1.0, ((p[0] - ax) * dx + (p[1] - ay) * dy) / n))
    return math.hypot(p[0] - ax - t * dx, p[1] - ay - t * dy)


def _cross(o: Point, a: Point, b: Point) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def segment_distance(a: Point, b: Point, c: Point, d: Point) -> float:
    """Least distance between segments a–b and c–d."""
    d1, d2 = _cross(c, d, a), _cross(c, d, b)
    d3, d4 = _cross(a, b, c), _cross(a, b, d)
    if ((d1 > 0) != (d2 > 0)) and ((d3 > 0) != (d4 > 0)) and d1 and d2 and d3 and d4:
        return 0.0
    return min(point_segment_distance(a, c, d), point_segment_distance(b, c, d),
               point_segment_distance(c, a, b), point_segment_distance(d, a, b))


def enclosing(points: list[Point], r: float) -> Capsule:
    """A capsule around points that lie roughly on a line: the segment between the two
    farthest apart, with a radius that reaches every point, plus r."""
    if len(points) == 1:
        return Capsule(points[0], points[0], r)
    a, b = max(((p, q) for i, p in enumerate(points) for q in points[i + 1:]),
               key=lambda pq: math.dist(*pq))
    reach = max(point_segment_distance(p, a, b) for p in points)
    return Capsule(a, b, reach + r)


def _rotate(x: float, y: float, yaw: float) -> Point:
    c, s = math.cos(yaw), math.sin(yaw)
    return (c * x - s * y, s * x + c * y)


def body_points(mission: Mission, colour: str, grip: Point, yaw_deg: float
                ) -> dict[str, list[Point]]:
    """Where the centre of each agent that may handle a brick of `colour` stands when its
    gripping point is at `grip` with heading `yaw_deg` (agent id -> points)."""
    out: dict[str, list[Point]] = {}
    yaw = math.radians(yaw_deg)
    bt = mission.bricks[colour]
    for a in mission.agents:
        if a.type not in bt.points or (a.type == "ugv" and a.arm is None):
            continue
        off = a.arm.offset if a.type == "ugv" else a.gripper.offset[:2]
        dx, dy = _rotate(off[0], off[1], yaw)
        out.setdefault(a.id, []).append((grip[0] - dx, grip[1] - dy))
    return out


def _shape(per_agent: list[dict[str, list[Point]]], r: float, fallback: Point) -> Shape:
    """One capsule per agent around the points that agent's centre may take."""
    merged: dict[str, list[Point]] = {}
    for d in per_agent:
        for agent, pts in d.items():
            merged.setdefault(agent, []).extend(pts)
    caps = {enclosing(pts, r) for _agent, pts in sorted(merged.items())}
    return tuple(sorted(caps, key=lambda c: (c.a, c.b, c.r))) or (Capsule(fallback, fallback, r),)


def _offset(p, heading_deg: float, along: float) -> Point:
    h = math.radians(heading_deg)
    return (p[0] + along * math.cos(h), p[1] + along * math.sin(h))


def section_length(mission: Mission) -> float:
    z = mission.zones
    if z.wall_section_m is not None:
        return z.wall_section_m
    radius = max((a.radius_m for a in mission.agents), default=0.5)
    return mission.min_separation_m + 2 * radius


def build_zones(mission: Mission) -> ZoneModel:
    """The zone model of a mission (deterministic: same mission, same zones)."""
    margin = mission.zones.margin_m
    sep = mission.min_separation_m
    bricks = wall_bricks(mission)
    counts: dict[str, int] = {}
    for b in bricks:
        counts[b.colour] = counts.get(b.colour, 0) + 1
    work: dict[tuple[str, str], Capsule] = {}
    zones: list[Zone] = []
    for colour in sorted(counts):
        pile = mission.piles[colour]
        bt = mission.bricks[colour]
        points = [body_points(mission, colour, _offset(centre, pile.heading_deg, off),
                              pile.heading_deg)
                  for centre in pile_positions(mission, colour, pile_size(mission, colour))
                  for off in grip_offsets(bt.length, bt.carriers)]
        shape = _shape(points, margin, pile.position)
        zones.append(Zone(f"pile:{colour}", "pile", shape,
                          tuple(b.id for b in bricks if b.colour == colour)))
        for b in bricks:
            if b.colour == colour:
                work[(b.id, "pick")] = shape      # any brick of the pile may be the one taken
    length = section_length(mission)
    ordered = sorted(bricks, key=lambda b: ((b.along[0] + b.along[1]) / 2, b.order))
    sections: list[list] = []
    for b in ordered:
        mid = (b.along[0] + b.along[1]) / 2
        if not sections or mid - sections[-1][0] > length:
            sections.append([mid, []])
        sections[-1][1].append(b)
    for k, (_start, members) in enumerate(sections, start=1):
        caps: set[Capsule] = set()
        for b in members:
            bt = mission.bricks[b.colour]
            points = [body_points(mission, b.colour, _offset(b.centre, b.yaw_deg, off),
                                  b.yaw_deg) for off in grip_offsets(b.length, bt.carriers)]
            work[(b.id, "place")] = _shape(points, margin, b.centre[:2])
            caps.update(work[(b.id, "place")])
        zones.append(Zone(f"wall:{k}", "wall", tuple(sorted(caps, key=lambda c: (c.a, c.b))),
                          tuple(b.id for b in sorted(members, key=lambda x: x.order))))
    pick: dict[str, tuple[str, ...]] = {}
    place: dict[str, tuple[str, ...]] = {}
    for b in bricks:
        for kind, out in (("pick", pick), ("place", place)):
            shape = work[(b.id, kind)]
            out[b.id] = tuple(z.id for z in zones if gap(shape, z.shape) < sep)
    return ZoneModel(sep, margin, tuple(zones), pick, place, work)
