"""The brick world: piles stocked with the mission's bricks, gripper contact rules, carried
bricks, bricks resting on what is below, and the report of the built wall."""

from __future__ import annotations

import math
import random
from dataclasses import asdict, dataclass, field

from planner import wall as geometry
from planner.mission import Mission

GRAB_XY_TOL = 0.25        # m, gripping point to a brick's grip point, horizontally
GRAB_Z_TOL = 0.30         # m, UAV gripping point to the brick's top surface
PAIR_WINDOW_S = 20.0      # s (sim): both ends of a 2-carrier brick must be gripped within it
PAIR_SPAN_TOL = 0.30      # m: a 2-carrier brick drops when the carriers' distance deviates more
PLACE_TOL = geometry.SLOT_TOL_M   # m: a slot is built right when its brick lies this close
YAW_TOL_DEG = 10.0        # deg: a slot is built right when its brick lies this well aligned
MATCH_RADIUS = 0.5        # m: a resting brick this close to a slot of its colour fills it
IN_TRANSIT_S = 3.0        # s (sim) after the grab: a timed drop happens in transit, not at the pile
TRANSIT_HEIGHT_M = 1.5    # ... with the gripping point this high
TRANSIT_CLEAR_M = 2.5     # ... and this far (horizontally) from every slot
EPISODE_HYSTERESIS_M = 0.05   # m beyond min_separation_m that ends a close approach

OPEN, CLOSED, HOLDING = 0, 1, 2   # gripper states as reported in NAMED_VALUE_INT "gripper"


@dataclass
class WorldBrick:
    id: str                       # "<colour>#<k>", k = pick order in its pile
    colour: str
    length: float
    width: float
    height: float
    carriers: int
    centre: list[float]
    yaw: float                    # rad, ENU (CCW from east)
    state: str = "pile"           # pile | carried | placed | dropped
    holders: dict[str, float] = field(default_factory=dict)  # agent -> along-brick grip offset
    rel_yaw: float = 0.0          # brick yaw minus carrier yaw (one carrier)
    placed_at: float | None = None
    placed_by: tuple[str, ...] = ()

    def axis(self) -> tuple[float, float]:
        return (math.cos(self.yaw), math.sin(self.yaw))

    def grip_points(self) -> list[tuple[float, float]]:
        ux, uy = self.axis()
        return [(self.centre[0] + o * ux, self.centre[1] + o * uy)
                for o in geometry.grip_offsets(self.length, self.carriers)]

    @property
    def top(self) -> float:
        return self.centre[2] + self.height / 2

    def contains_xy(self, x: float, y: float) -> bool:
        ux, uy = self.axis()
        dx, dy = x - self.centre[0], y - self.centre[1]
        along = dx * ux + dy * uy
        across = -dx * uy + dy * ux
        return abs(along) <= self.length / 2 and abs(across) <= self.width / 2

    def footprint_samples(self) -> list[tuple[float, float]]:
        ux, uy = self.axis()
        out = []
        for i in range(7):
            a = (i / 6 - 0.5) * self.length * 0.96
            for b in (-0.4, 0.0, 0.4):
                w = b * self.width
                out.append((self.centre[0] + a * ux - w * uy, self.centre[1] + a * uy + w * ux))
        return out


@dataclass
class Gripper:
    state: int = OPEN
    brick: str | None = None           # brick held (or one end gripped, waiting for a partner)
    since: float = 0.0                 # sim time the grip started


@dataclass
class SlotReport:
    id: str
    colour: str
    placed: bool
    brick: str | None
    position: tuple[float, float, float] | None
    target: tuple[float, float, float]
    error_m: float | None
    yaw_error_deg: float | None
    support_order_ok: bool
    placed_at: float | None
    placed_by: tuple[str, ...]


@dataclass(frozen=True)
class Collision:
    a: str
    b: str
    t: float                                  # sim time
    distance_m: float
    radius_m: float                           # the collision radius of the pair
    where: tuple[float, float, float]         # midpoint, mission ENU


@dataclass
class WorldReport:
    slots: list[SlotReport]
    missing: list[str]
    extra: list[str]
    dropped: list[str]
    min_separation_m: float | None
    pair_min_separation: dict[str, float]
    tolerance_m: float
    ok: bool
    fence_breaches: list[dict] = field(default_factory=list)   # vehicle, t, position, ...
    signing: dict[str, dict[str, int]] = field(default_factory=dict)  # agent -> counts
    debris: list[dict] = field(default_factory=list)   # dropped bricks: id, colour, where
    collisions: list[Collision] = field(default_factory=list)
    min_nonpartner_separation_m: float | None = None
    pair_min_nonpartner: dict[str, float] = field(default_factory=dict)
    min_separation_required_m: float | None = None
    nonpartner_min_at: dict[str, tuple] = field(default_factory=dict)   # pair -> (t, pos a, pos b)

    def to_dict(self) -> dict:
        return asdict(self)


class World:
    """Bricks and grippers; called from the simulation thread only (holds no lock itself)."""

    def __init__(self, mission: Mission, gripper_failure_p: float = 0.0, seed: int = 0,
                 faults=None, collision_radius_m: float | None = None):
        self.mission = mission
        self.grab_misses = dict(getattr(faults, "grab_misses", {}) or {})
        self.drop_p_per_s = float(getattr(faults, "drop_p_per_s", 0.0) or 0.0)
        self.drop_at = dict(getattr(faults, "drop_at", {}) or {})
        self.drop_rng = random.Random(f"{seed}:drops")
        self._last_t: float | None = None
        self.slots = geometry.wall_bricks(mission)
        self.bricks: dict[str, WorldBrick] = {}
        self.grippers: dict[str, Gripper] = {}
        self.gripper_failure_p = gripper_failure_p
        self.rng = random.Random(seed)
        self.min_separation: float | None = None
        self.pair_min: dict[str, float] = {}
        self.events: list[tuple[float, str, str]] = []   # (t, kind, text)
        self.fence_breaches: list[dict] = []              # filled by sitl_mock.fence
        self.signing: dict[str, dict[str, int]] = {}      # agent -> sitl_mock.signing counts
        self.over: dict[str, tuple[str, float]] = {}     # agent -> (pile brick below, since)
        self.min_sep_m = mission.min_separation_m
        self.radii = {a.id: a.radius_m for a in mission.agents}
        self.collision_radius_m = collision_radius_m     # None: the two vehicles' radii
        self.collisions: list[Collision] = []
        self.collided: set[str] = set()
        self.episodes: dict[str, list] = {}              # pair -> [min d, carried together]
        self.pair_nonpartner: dict[str, float] = {}
        self.nonpartner_at: dict[str, tuple] = {}        # pair -> (t, position a, position b)
        for colour in sorted(geometry.brick_counts(mission)):
            count = geometry.pile_size(mission, colour)       # the wall's need + spares
            bt = mission.bricks[colour]
            yaw = math.radians(mission.piles[colour].heading_deg)
            for k, c in enumerate(geometry.pile_positions(mission, colour, count)):
                bid = f"{colour}#{k}"
                self.bricks[bid] = WorldBrick(bid, colour, bt.length, bt.width, bt.height,
                                              bt.carriers, list(c), yaw)

    # --- grippers -------------------------------------------------------------------
    def gripper(self, agent: str) -> Gripper:
        return self.grippers.setdefault(agent, Gripper())

    def gripper_state(self, agent: str) -> int:
        return self.gripper(agent).state

    def grab(self, agent: str, point: tuple[float, float, float], yaw: float, t: float,
             reach_height: float | None = None) -> int:
        """Close `agent`'s gripper at `point`; returns the new gripper state.

        reach_height None: a UAV gripper (needs the brick's top within GRAB_Z_TOL);
        otherwise a UGV arm that reaches any brick whose top is at most reach_height."""
        g = self.gripper(agent)
        if g.state == HOLDING:
            return g.state
        g.state, g.brick, g.since = CLOSED, None, t
        if self.grab_misses.get(agent, 0) > 0:
            self.grab_misses[agent] -= 1
            self.events.append((t, "grab_failed", f"{agent}: gripper failure (injected, first "
                                                  "grabs)"))
            return g.state
        if self.gripper_failure_p and self.rng.random() < self.gripper_failure_p:
            self.events.append((t, "grab_failed", f"{agent}: gripper failure (injected)"))
            return g.state
        best = None
        for b in self.bricks.values():
            if b.state != "pile":
                continue
            if reach_height is None:
                if abs(point[2] - b.top) > GRAB_Z_TOL:
                    continue
            elif b.top > reach_height + 1e-9:
                continue
            taken = set(b.holders.values())
            for off, gp in zip(geometry.grip_offsets(b.length, b.carriers), b.grip_points()):
                if off in taken:
                    continue
                d = math.hypot(point[0] - gp[0], point[1] - gp[1])
                if d <= GRAB_XY_TOL and (best is None or d < best[0]):
                    best = (d, b, off)
        if best is None:
            return g.state
        _, b, off = best
        b.holders[agent] = off
        g.state, g.brick = HOLDING, b.id
        if b.carriers == 1:
            b.state = "carried"
            b.rel_yaw = b.yaw - yaw
        elif len(b.holders) >= b.carriers:
            b.state = "carried"
        self.events.append((t, "grab", f"{agent} grips {b.id}"))
        return g.state

    def release(self, agent: str, t: float, reach_height: float | None = None) -> set[str]:
        """Open `agent`'s gripper; returns the agents whose gripper state changed.

        reach_height (a UGV arm): a brick that would come to rest with its top above it
        cannot be put there by the arm; it is dropped instead."""
        g = self.gripper(agent)
        changed = {agent} if g.state != OPEN else set()
        brick = self.bricks.get(g.brick) if g.brick else None
        g.state, g.brick = OPEN, None
        if brick is None:
            return changed
        holders = list(brick.holders)
        brick.holders.pop(agent, None)
        if brick.state == "pile":       # one end of a 2-carrier brick, never lifted
            return changed
        for other in holders:
            if other != agent:
                og = self.gripper(other)
                og.state, og.brick = CLOSED, None
                changed.add(other)
        brick.holders.clear()
        self._rest(brick)
        if reach_height is not None and brick.top > reach_height + 1e-6:
            brick.state, brick.placed_at = "dropped", t
            self.events.append((t, "drop", f"{brick.id} dropped: {agent}'s arm cannot reach "
                                f"{brick.top:.2f} m (reach {reach_height:.2f} m)"))
            return changed
        brick.state, brick.placed_at, brick.placed_by = "placed", t, tuple(holders)
        self.events.append((t, "release", f"{'+'.join(holders)} place {brick.id} at "
                            f"({brick.centre[0]:.2f}, {brick.centre[1]:.2f}, {brick.centre[2]:.2f})"))
        return changed

    def kill(self, agent: str, t: float) -> set[str]:
        """A carrier died: whatever it held falls.  Returns the agents whose gripper changed."""
        g = self.gripper(agent)
        brick = self.bricks.get(g.brick) if g.brick else None
        g.state, g.brick = OPEN, None
        if brick is None:
            return {agent}
        holders = set(brick.holders) | {agent}
        self._drop(brick, t, f"carrier {agent} died")
        g.state = OPEN
        return holders

    def _drop(self, brick: WorldBrick, t: float, why: str) -> None:
        for other in list(brick.holders):
            og = self.gripper(other)
            og.state, og.brick = CLOSED, None
        brick.holders.clear()
        if brick.state == "pile":
            return
        self._rest(brick)
        brick.state = "dropped"
        brick.placed_at = t
        self.events.append((t, "drop", f"{brick.id} dropped: {why}"))

    def _rest(self, brick: WorldBrick) -> None:
        """Let `brick` fall onto the highest brick top under its footprint (or the ground)."""
        floor = 0.0
        samples = brick.footprint_samples()
        for other in self.bricks.values():
            if other is brick or other.state == "carried":
                continue
            if any(other.contains_xy(x, y) for x, y in samples):
                floor = max(floor, other.top)
        brick.centre[2] = floor + brick.height / 2

    # --- stepping -------------------------------------------------------------------
    def update(self, t: float, grips: dict[str, tuple[tuple[float, float, float], float]],
               kinds: dict[str, bool]) -> set[str]:
        """Move carried bricks with their carriers; enforce the pair window and span.

        grips: agent -> (gripping point, carrier yaw); kinds: agent -> True for a UGV arm.
        Returns the agents whose gripper state changed."""
        changed: set[str] = set()
        dt = 0.0 if self._last_t is None else max(0.0, t - self._last_t)
        self._last_t = t
        for b in self.bricks.values():
            if b.state == "carried" and b.holders and self._falls(b, t, dt, grips):
                holders = list(b.holders)
                self._drop(b, t, "fell in transit (injected)")
                changed.update(holders)
                continue
            if not b.holders:
                continue
            if b.state == "pile":
                for agent, off in list(b.holders.items()):
                    g = self.gripper(agent)
                    gp = self._grip_point_of(b, off)
                    p = grips.get(agent, (None, 0.0))[0]
                    slipped = p is None or math.hypot(p[0] - gp[0], p[1] - gp[1]) > PAIR_SPAN_TOL \
                        or (not kinds.get(agent) and abs(p[2] - b.top) > PAIR_SPAN_TOL)
                    if t - g.since > PAIR_WINDOW_S or slipped:
                        b.holders.pop(agent)
                        g.state, g.brick = CLOSED, None
                        changed.add(agent)
                        self.events.append((t, "slip", f"{agent} lost its end of {b.id}"))
                continue
            if b.state != "carried":
                continue
            if b.carriers == 1:
                agent = next(iter(b.holders))
                if agent not in grips:
                    continue
                p, yaw = grips[agent]
                b.yaw = yaw + b.rel_yaw
                b.centre[0], b.centre[1] = p[0], p[1]
                if not kinds.get(agent):
                    b.centre[2] = p[2] - b.height / 2
                continue
            pts = sorted(((off, grips[a][0]) for a, off in b.holders.items() if a in grips))
            if len(pts) < 2:
                continue
            (o1, p1), (o2, p2) = pts[0], pts[-1]
            span = o2 - o1
            dist = math.dist(p1, p2)
            mx, my = (p1[0] + p2[0]) / 2, (p1[1] + p2[1]) / 2
            if abs(dist - span) > PAIR_SPAN_TOL:
                holders = list(b.holders)
                self._drop(b, t, f"carriers {'/'.join(holders)} {dist:.2f} m apart, "
                                 f"grip span {span:.2f} m")
                changed.update(holders)
                continue
            b.yaw = math.atan2(p2[1] - p1[1], p2[0] - p1[0])
            off_mid = (o1 + o2) / 2
            ux, uy = b.axis()
            b.centre[0], b.centre[1] = mx - off_mid * ux, my - off_mid * uy
            b.centre[2] = (p1[2] + p2[2]) / 2 - b.height / 2
        return changed

    def _falls(self, b: WorldBrick, t: float, dt: float, grips=None) -> bool:
        """Does a carried brick fall now (a drop rate per carried second, or a timed drop —
        that one in transit: high up and away from the wall)?"""
        for agent in b.holders:
            if agent in self.drop_at and t >= self.drop_at[agent] \
                    and t - self.gripper(agent).since >= IN_TRANSIT_S \
                    and self._in_transit(b, grips or {}):
                del self.drop_at[agent]
                return True
        if self.drop_p_per_s and dt > 0:
            return self.drop_rng.random() < 1.0 - (1.0 - self.drop_p_per_s) ** dt
        return False

    def _in_transit(self, b: WorldBrick, grips) -> bool:
        for agent in b.holders:
            p = grips.get(agent, (None, 0.0))[0]
            if p is None or p[2] < TRANSIT_HEIGHT_M:
                return False
            if any(math.hypot(p[0] - s.centre[0], p[1] - s.centre[1]) < TRANSIT_CLEAR_M
                   for s in self.slots):
                return False
        return True

    def _grip_point_of(self, b: WorldBrick, off: float) -> tuple[float, float]:
        ux, uy = b.axis()
        return (b.centre[0] + off * ux, b.centre[1] + off * uy)

    # --- locate: how long each vehicle has been over a pile brick ------------------------
    def track_over(self, t: float, grips: dict[str, tuple[tuple[float, float, float], float]]
                   ) -> None:
        """Note, per vehicle, the pile brick whose free grip point its gripping point is over
        (horizontally within GRAB_XY_TOL) and since when."""
        for agent, (p, _yaw) in grips.items():
            brick = None
            for b in self.bricks.values():
                if b.state != "pile" or abs(b.centre[0] - p[0]) > b.length or \
                        abs(b.centre[1] - p[1]) > b.length:
                    continue
                taken = set(b.holders.values())
                if any(off not in taken and math.hypot(p[0] - gp[0], p[1] - gp[1]) <= GRAB_XY_TOL
                       for off, gp in zip(geometry.grip_offsets(b.length, b.carriers),
                                          b.grip_points())):
                    brick = b.id
                    break
            cur = self.over.get(agent)
            if brick is None:
                self.over.pop(agent, None)
            elif cur is None or cur[0] != brick:
                self.over[agent] = (brick, t)

    def over_for(self, agent: str, t: float) -> float | None:
        """Seconds `agent` has been over the pile brick below it (None: over none)."""
        cur = self.over.get(agent)
        return None if cur is None else t - cur[1]

    def partners(self, a: str, b: str) -> bool:
        """Whether a and b grip the same brick right now (carrying a joint brick)."""
        ga, gb = self.grippers.get(a), self.grippers.get(b)
        return ga is not None and gb is not None and ga.brick is not None and ga.brick == gb.brick

    def track_separation(self, positions: dict[str, tuple[float, float, float]],
                         t: float = 0.0) -> list["Collision"]:
        """Update the separation records; returns the collisions that happened now.

        Non-partner separation: a close approach (an episode below min_separation_m, ending
        once the pair is EPISODE_HYSTERESIS_M beyond it) in which the pair carried a brick
        together at some point is theirs to have; every other approach counts."""
        ids = sorted(positions)
        new: list[Collision] = []
        for i, a in enumerate(ids):
            for b in ids[i + 1:]:
                d = math.dist(positions[a], positions[b])
                key = f"{a}-{b}"
                if key not in self.pair_min or d < self.pair_min[key]:
                    self.pair_min[key] = d
                if self.min_separation is None or d < self.min_separation:
                    self.min_separation = d
                ep = self.episodes.get(key)
                # an approach ends only EPISODE_HYSTERESIS_M beyond the separation: position
                # noise around the threshold does not split one approach into several
                if d < self.min_sep_m or (ep is not None and
                                          d < self.min_sep_m + EPISODE_HYSTERESIS_M):
                    if ep is None:
                        ep = self.episodes[key] = [d, False, t, positions[a], positions[b]]
                    if d < ep[0]:
                        ep[0], ep[2], ep[3], ep[4] = d, t, positions[a], positions[b]
                    ep[1] = ep[1] or self.partners(a, b)
                else:
                    if ep is not None:
                        self._close_episode(key)
                    self._nonpartner(key, d, t, positions[a], positions[b])
                limit = self.collision_radius(a, b)
                if d < limit and key not in self.collided:
                    mid = tuple(round((positions[a][k] + positions[b][k]) / 2, 3) for k in range(3))
                    c = Collision(a, b, round(t, 3), round(d, 3), round(limit, 3), mid)
                    self.collided.add(key)
                    self.collisions.append(c)
                    self.events.append((t, "collision", f"{a} and {b} {d:.2f} m apart at "
                                        f"{mid} (collision radius {limit:.2f} m)"))
                    new.append(c)
        return new

    def collision_radius(self, a: str, b: str) -> float:
        if self.collision_radius_m is not None:
            return self.collision_radius_m
        return self.radii.get(a, 0.5) + self.radii.get(b, 0.5)

    def _nonpartner(self, key: str, d: float, t: float, pa, pb) -> None:
        if key not in self.pair_nonpartner or d < self.pair_nonpartner[key]:
            self.pair_nonpartner[key] = d
            self.nonpartner_at[key] = (round(t, 3), tuple(round(v, 3) for v in pa),
                                       tuple(round(v, 3) for v in pb))

    def _close_episode(self, key: str) -> None:
        d, joint, t, pa, pb = self.episodes.pop(key)
        if not joint:
            self._nonpartner(key, d, t, pa, pb)

    # --- report ---------------------------------------------------------------------
    def report(self) -> WorldReport:
        resting = [b for b in self.bricks.values() if b.state == "placed"]
        used: dict[str, WorldBrick] = {}
        taken: set[str] = set()
        # closest pairs first: a brick in its slot is never credited to an empty neighbour
        pairs = sorted((math.dist(b.centre, s.centre), k, b.id, s.id, b)
                       for k, s in enumerate(self.slots) for b in resting
                       if b.colour == s.colour and math.dist(b.centre, s.centre) <= MATCH_RADIUS)
        for _d, _k, bid, sid, b in pairs:
            if sid not in used and bid not in taken:
                used[sid] = b
                taken.add(bid)
        slots = []
        for s in self.slots:
            b = used.get(s.id)
            order_ok = b is not None and all(
                sup in used and used[sup].placed_at is not None and b.placed_at is not None
                and used[sup].placed_at < b.placed_at for sup in s.supports)
            if b is None:
                slots.append(SlotReport(s.id, s.colour, False, None, None, tuple(s.centre), None,
                                        None, False, None, ()))
                continue
            yaw_err = abs(math.degrees(math.remainder(b.yaw - math.radians(s.yaw_deg), math.pi)))
            slots.append(SlotReport(s.id, s.colour, True, b.id, tuple(round(v, 4) for v in b.centre),
                                    tuple(s.centre), round(math.dist(b.centre, s.centre), 4),
                                    round(yaw_err, 2), order_ok, b.placed_at, b.placed_by))
        missing = [s.id for s in slots if not s.placed]
        extra = sorted(b.id for b in resting if b.id not in taken)
        dropped = sorted(b.id for b in self.bricks.values() if b.state == "dropped")
        nonpartner = dict(self.pair_nonpartner)
        at = dict(self.nonpartner_at)
        for key, (d, joint, t, pa, pb) in self.episodes.items():      # approaches still open
            if not joint and d < nonpartner.get(key, math.inf):
                nonpartner[key], at[key] = d, (round(t, 3), pa, pb)
        ok = (not missing and not extra and not dropped and not self.collisions
              and all(s.error_m is not None and s.error_m <= PLACE_TOL and s.support_order_ok
                      and s.yaw_error_deg <= YAW_TOL_DEG for s in slots))
        return WorldReport(slots, missing, extra, dropped,
                           None if self.min_separation is None else round(self.min_separation, 3),
                           {k: round(v, 3) for k, v in sorted(self.pair_min.items())},
                           PLACE_TOL, ok, [dict(b) for b in self.fence_breaches],
                           {a: dict(c) for a, c in sorted(self.signing.items())},
                           [{"brick": b.id, "colour": b.colour,
                             "position": [round(v, 4) for v in b.centre],
                             "yaw_deg": round(math.degrees(b.yaw), 2)}
                            for b in sorted(self.bricks.values(), key=lambda b: b.id)
                            if b.state == "dropped"],
                           list(self.collisions),
                           round(min(nonpartner.values()), 3) if nonpartner else None,
                           {k: round(v, 3) for k, v in sorted(nonpartner.items())},
                           self.min_sep_m, dict(sorted(at.items())))
