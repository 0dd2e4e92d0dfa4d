"""Wall geometry: where each brick of a mission goes, what it rests on, where piles lay bricks.

Frame: local ENU metres, z up from the ground.  The wall runs from `wall.origin` along
`wall.heading_deg` (counter-clockwise from east); bricks of a layer are laid left to right
with `wall.gap` between neighbours; layer k has its bottom at k × brick height.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from planner.mission import Mission

SUPPORT_OVERLAP = 0.01  # along-wall overlap (m) above which a brick rests on another
# A slot is built right when its brick lies this close (m, brick centre to slot centre):
# the world's check and the executive's settle tolerances (a share of it) both read it.
SLOT_TOL_M = 0.05


@dataclass(frozen=True)
class Brick:
    id: str                     # "B<layer>.<index>", both 1-based as in the paper
    colour: str
    layer: int                  # 0-based
    index: int                  # 0-based position in its layer
    order: int                  # position in wall order (layers bottom-up, left to right)
    along: tuple[float, float]  # (start, end) along the wall axis
    centre: tuple[float, float, float]
    yaw_deg: float
    length: float
    height: float
    supports: tuple[str, ...]   # ids of the bricks it rests on
    shadows: tuple[str, ...] = ()   # lower bricks whose slots it would close (see wall_bricks)

    @property
    def path(self) -> str:
        return f"wall.layers[{self.layer}][{self.index}]"

    @property
    def z_top(self) -> float:
        return self.centre[2] + self.height / 2

    @property
    def left_xy(self) -> tuple[float, float]:
        return self._end(-1)

    @property
    def right_xy(self) -> tuple[float, float]:
        return self._end(+1)

    def _end(self, sign: int) -> tuple[float, float]:
        c = math.radians(self.yaw_deg)
        h = sign * self.length / 2
        return (self.centre[0] + h * math.cos(c), self.centre[1] + h * math.sin(c))


def brick_id(layer: int, index: int) -> str:
    return f"B{layer + 1}.{index + 1}"


def wall_bricks(mission: Mission) -> tuple[Brick, ...]:
    """All bricks of the wall in wall order, with slots, supports and shadows.

    A brick *shadows* a lower brick it does not rest on when their spans along the wall
    come within SLOT_TOL_M of each other: laid first, with a placement error of a
    centimetre or two, it would overhang the empty slot, and the lower brick, lowered in
    from above, would come to rest on its edge (the mock's world judges it so).  The
    lower brick must be placed first, like a support."""
    wall = mission.wall
    heading = math.radians(wall.heading_deg)
    ux, uy = math.cos(heading), math.sin(heading)
    out: list[Brick] = []
    below: list[Brick] = []
    lower: list[Brick] = []               # every brick of the layers below
    under: dict[str, set[str]] = {}       # every brick a brick rests on, however far down
    for layer, colours in enumerate(wall.layers):
        row: list[Brick] = []
        along = 0.0
        for index, colour in enumerate(colours):
            bt = mission.bricks[colour]
            start, end = along, along + bt.length
            mid = (start + end) / 2
            supports = tuple(b.id for b in below
                             if min(end, b.along[1]) - max(start, b.along[0]) > SUPPORT_OVERLAP)
            beneath = set(supports).union(*(under[x] for x in supports))
            shadows = tuple(b.id for b in lower if b.id not in beneath
                            and min(end, b.along[1]) - max(start, b.along[0]) > -SLOT_TOL_M)
            under[brick_id(layer, index)] = beneath
            z = layer * bt.height + bt.height / 2
            row.append(Brick(brick_id(layer, index), colour, layer, index, len(out) + len(row),
                             (start, end),
                             (wall.origin[0] + mid * ux, wall.origin[1] + mid * uy, z),
                             wall.heading_deg, bt.length, bt.height, supports, shadows))
            along = end + wall.gap
        out.extend(row)
        lower.extend(row)
        below = row
    return tuple(out)


def pile_positions(mission: Mission, colour: str, count: int) -> list[tuple[float, float, float]]:
    """Centres of the `count` bricks of a pile, in the order they are picked.

    A pile lays its bricks on the ground side by side in one row across the brick axis
    (the pile heading), centred on the pile position; picking starts at one end.
    """
    pile = mission.piles[colour]
    bt = mission.bricks[colour]
    heading = math.radians(pile.heading_deg)
    nx, ny = -math.sin(heading), math.cos(heading)
    pitch = bt.width + pile.spacing
    first = -(count - 1) / 2
    return [(pile.position[0] + (first + k) * pitch * nx,
             pile.position[1] + (first + k) * pitch * ny,
             bt.height / 2) for k in range(count)]


def brick_counts(mission: Mission) -> dict[str, int]:
    counts: dict[str, int] = {}
    for layer in mission.wall.layers:
        for colour in layer:
            counts[colour] = counts.get(colour, 0) + 1
    return counts


def grip_offsets(length: float, carriers: int) -> list[float]:
    """Along-brick offsets (m from the centre) where each of `carriers` agents grips a brick."""
    if carriers == 1:
        return [0.0]
    span = length * 2 / 3
    return [-span / 2 + span * i / (carriers - 1) for i in range(carriers)]


def horizontal_distance(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


def pile_size(mission: Mission, colour: str) -> int:
    """Bricks stocked in a pile: what the wall needs plus the pile's spares."""
    pile = mission.piles.get(colour)
    return brick_counts(mission).get(colour, 0) + (pile.spares if pile else 0)
