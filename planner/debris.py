"""Where a lost brick ends up, and the wall slots it makes unbuildable.

A brick that slips from its carriers falls straight down onto whatever is under it. Over
open ground it is just gone; over the wall it lies on top of the structure, and no brick
can be put where it lies. `blocked_slots` names the unbuilt slots under a fallen brick's
footprint (the executive marks them in the live state, `planner.state.restrict` leaves
them and everything resting on them out of the re-plan, and the fault bench's bound of a
perfect re-planner uses the same rule with the brick's true resting place)."""

from __future__ import annotations

import math

from planner.mission import Mission
from planner.wall import wall_bricks


def footprint(centre_xy: tuple[float, float], yaw_deg: float, length: float,
              width: float, n: int = 9) -> list[tuple[float, float]]:
    """Sample points covering a brick's footprint (just inside its outline, and its middle
    line): a brick touching a slot's edge does not lie in it."""
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    pts = []
    for i in range(n):
        a = (i / (n - 1) - 0.5) * length * 0.96
        for b in (-0.4, 0.0, 0.4):
            w = b * width
            pts.append((centre_xy[0] + a * c - w * s, centre_xy[1] + a * s + w * c))
    return pts


def blocked_slots(mission: Mission, placed: set[str] | tuple[str, ...],
                  centre_xy: tuple[float, float], yaw_deg: float, colour: str,
                  why: str = "a lost brick lies on it") -> dict[str, str]:
    """Unbuilt slots (not in `placed`) that a brick of `colour`, fallen at `centre_xy` with
    heading `yaw_deg`, lies in: under each point of its footprint the lowest unbuilt slot
    (the ones above rest on those, and fall with them in `restrict`): slot id -> reason."""
    bt = mission.bricks[colour]
    pts = footprint(centre_xy, yaw_deg, bt.length, bt.width)
    where = f"{why} (fell at ({centre_xy[0]:.2f}, {centre_xy[1]:.2f}))"
    open_slots = sorted((b for b in wall_bricks(mission) if b.id not in placed),
                        key=lambda b: b.layer)
    out = {}
    for x, y in pts:                       # it rests on the built part: the lowest unbuilt
        for slot in open_slots:            # slot under each point of it is where it lies
            st = mission.bricks[slot.colour]
            c, s = math.cos(math.radians(slot.yaw_deg)), math.sin(math.radians(slot.yaw_deg))
            dx, dy = x - slot.centre[0], y - slot.centre[1]
            if abs(dx * c + dy * s) < slot.length / 2 and abs(-dx * s + dy * c) < st.width / 2:
                out[slot.id] = where
                break
    return out


def near_vehicle(mission: Mission, placed: set[str] | tuple[str, ...],
                 xy: tuple[float, float], radius_m: float, why: str
                 ) -> tuple[dict[str, str], set[tuple[str, int]]]:
    """A vehicle out of the team stays where it went out (its failsafe holds or lands it
    there), and nobody may come within the separation of it: the unbuilt slots any part of
    which lies within `radius_m` of `xy` (slot id -> why; what rests on them falls with
    them in `restrict`), and the pile positions within it ((colour, index), taken)."""
    from planner.wall import pile_positions, pile_size

    slots = {}
    for slot in wall_bricks(mission):
        if slot.id in placed:
            continue
        st = mission.bricks[slot.colour]
        pts = footprint(slot.centre[:2], slot.yaw_deg, slot.length, st.width)
        if any(math.dist(p, xy) < radius_m for p in pts):
            slots[slot.id] = why
    piles = {(colour, k) for colour in mission.piles
             for k, p in enumerate(pile_positions(mission, colour, pile_size(mission, colour)))
             if math.dist(p[:2], xy) < radius_m}
    return slots, piles
