"""The executive's geofence: no setpoint leaves the mission's arena (x/y bounds, the ground,
the ceiling), whatever the plan or the trajectory says.

Clamp, not refuse, for the UAVs' position setpoints: a refused setpoint would leave a gap in
the stream (PX4's offboard-loss failsafe after COM_OF_LOSS_T) or freeze the vehicle where
it is; a clamped one keeps the stream alive and stops the vehicle at the fence.  The
velocity and acceleration feed-forward along a clamped axis is zeroed when it points out,
so the vehicle is not pushed against the boundary.  An action whose target really lies
outside then fails by its own checks (it never settles there); preflight and the plan
checks refuse such plans before anything arms.

Refuse, for the UGV's forward-speed commands: a command that would carry the vehicle
(within LOOKAHEAD_S) further outside the box is replaced by a stop; driving back in is
allowed.  Each clamp or refusal episode is logged once ("geofence") when it starts and
once ("geofence_clear") when setpoints are inside again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

GROUND_Z = 0.0           # mission ENU: the arena's floor
LOOKAHEAD_S = 1.0        # UGV: how far ahead a forward command is judged


@dataclass(frozen=True)
class Box:
    x_min: float
    x_max: float
    y_min: float
    y_max: float
    z_min: float
    z_max: float

    @classmethod
    def of(cls, fence, ground: float = GROUND_Z) -> "Box":
        """From an executive.preflight.Fence (or a mission Arena)."""
        return cls(fence.x_min, fence.x_max, fence.y_min, fence.y_max, ground, fence.ceiling)

    def contains(self, p) -> bool:
        return (self.x_min <= p[0] <= self.x_max and self.y_min <= p[1] <= self.y_max
                and self.z_min <= p[2] <= self.z_max)

    def outside_xy(self, x: float, y: float) -> float:
        """How far (x, y) lies outside the box horizontally (0 inside)."""
        dx = max(self.x_min - x, 0.0, x - self.x_max)
        dy = max(self.y_min - y, 0.0, y - self.y_max)
        return math.hypot(dx, dy)


@dataclass(frozen=True)
class Limited:
    pos: tuple[float, float, float]
    vel: tuple[float, float, float]
    acc: tuple[float, float, float]
    clamped: tuple[str, ...] = ()      # which limits acted: "x min", "ceiling", ...


_NAMES = (("x min", "x max"), ("y min", "y max"), ("ground", "ceiling"))


def clamp_setpoint(pos, vel, acc, box: Box) -> Limited:
    """The setpoint moved into `box`; feed-forward along a clamped axis zeroed if outward."""
    lo = (box.x_min, box.y_min, box.z_min)
    hi = (box.x_max, box.y_max, box.z_max)
    p, v, a = list(pos), list(vel), list(acc)
    hits = []
    for k in range(3):
        if not p[k] >= lo[k]:                    # also catches NaN
            p[k], side = lo[k], 0
        elif p[k] > hi[k]:
            p[k], side = hi[k], 1
        else:
            continue
        hits.append(_NAMES[k][side])
        outward = -1.0 if side == 0 else 1.0
        if v[k] * outward > 0 or not math.isfinite(v[k]):
            v[k] = 0.0
        if a[k] * outward > 0 or not math.isfinite(a[k]):
            a[k] = 0.0
    return Limited(tuple(p), tuple(v), tuple(a), tuple(hits))


def limit_forward(x: float, y: float, yaw: float, forward: float, box: Box,
                  lookahead_s: float = LOOKAHEAD_S) -> tuple[float, str]:
    """A ground vehicle's forward speed: 0 if it would carry the vehicle further outside."""
    nx = x + forward * lookahead_s * math.cos(yaw)
    ny = y + forward * lookahead_s * math.sin(yaw)
    ahead = box.outside_xy(nx, ny)
    if ahead > 0.0 and ahead >= box.outside_xy(x, y) - 1e-9 and forward != 0.0:
        return 0.0, f"forward {forward:+.2f} m/s would leave the arena at ({nx:.1f}, {ny:.1f})"
    return forward, ""


# --- the runners' hooks -------------------------------------------------------------------------
def _box(runner) -> Box | None:
    fence = getattr(runner.ctx, "fence", None)
    return None if fence is None else Box.of(fence)


def _note(runner, what: str) -> None:
    """Log the start ("geofence") and end ("geofence_clear") of a clamping episode."""
    before = getattr(runner, "_geofence_note", "")
    if what and not before:
        runner.log("geofence", what)
    elif before and not what:
        runner.log("geofence_clear", before)
    runner._geofence_note = what


def guard_setpoint(runner, state):
    """UavRunner.send_setpoint: the State to send (clamped into the arena)."""
    box = _box(runner)
    if box is None:
        return state
    lim = clamp_setpoint(state.pos, state.vel, state.acc, box)
    if not lim.clamped:
        _note(runner, "")
        return state
    p = state.pos
    _note(runner, f"setpoint ({p[0]:.2f}, {p[1]:.2f}, {p[2]:.2f}) clamped at "
                  f"{', '.join(lim.clamped)}")
    return type(state)(lim.pos, lim.vel, lim.acc)


def guard_forward(runner, forward: float) -> float:
    """UgvRunner.send_setpoint: the forward speed to send (0 if it leaves the arena)."""
    box = _box(runner)
    p = runner.position()
    if box is None or p is None:
        return forward
    out, why = limit_forward(p[0], p[1], runner.yaw(), forward, box)
    _note(runner, why and f"refused: {why}")
    return out
