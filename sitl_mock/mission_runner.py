"""Flies a stored mission: NAV_TAKEOFF, NAV_WAYPOINT, NAV_LOITER_TIME, NAV_LAND,
NAV_RETURN_TO_LAUNCH, DO_GRIPPER and DO_CHANGE_SPEED, one item at a time, reporting
MISSION_CURRENT changes and MISSION_ITEM_REACHED through the vehicle."""

from __future__ import annotations

import math
from dataclasses import dataclass

from sitl_mock.frames import GLOBAL_FRAMES, RELATIVE_ALT_FRAMES
from sitl_mock.mission_protocol import MissionItem
from sitl_mock.multicopter import Target

NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TIME, NAV_RTL, NAV_LAND, NAV_TAKEOFF = 16, 17, 19, 20, 21, 22
DO_CHANGE_SPEED, DO_GRIPPER = 178, 211
NAV_COMMANDS = {NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TIME, NAV_RTL, NAV_LAND, NAV_TAKEOFF}
DEFAULT_ACCEPT_M = 0.3
ALT_ACCEPT_M = 0.3

# MISSION_STATE
NO_MISSION, NOT_STARTED, ACTIVE, PAUSED, COMPLETE = 1, 2, 3, 4, 5


@dataclass
class _Phase:
    seq: int = -1
    goal: tuple[float, float, float] | None = None
    arrived_at: float | None = None
    reached_sent: bool = False


class MissionRunner:
    """State of mission execution for one vehicle (simulation thread only)."""

    def __init__(self, vehicle):
        self.v = vehicle
        self.current = 0
        self.state = NO_MISSION
        self.phase = _Phase()
        self.max_speed: float | None = None

    # --- helpers -------------------------------------------------------------------------
    def items(self) -> list[MissionItem]:
        return self.v.mission.items(0)

    def first_seq(self) -> int:
        return 1 if self.v.flavour.name == "ardupilot" else 0

    def reset(self) -> None:
        items = self.items()
        self.current = min(self.first_seq(), max(len(items) - 1, 0))
        self.state = NOT_STARTED if len(items) > self.first_seq() else NO_MISSION
        self.phase = _Phase()
        self.v.mission_current_changed()

    def set_current(self, seq: int) -> bool:
        items = self.items()
        if not 0 <= seq < len(items):
            return False
        self.current = max(seq, self.first_seq())
        self.phase = _Phase()
        if self.state == COMPLETE:
            self.state = NOT_STARTED
        self.v.mission_current_changed()
        return True

    def _goal(self, it: MissionItem) -> tuple[float, float, float]:
        """The item's position in mission ENU; 0/NaN coordinates mean 'here'."""
        v = self.v
        x, y, z = v.position
        if it.frame in GLOBAL_FRAMES:
            if it.x == 0 and it.y == 0 or math.isnan(it.x) or math.isnan(it.y):
                gx, gy = x, y
            else:
                gx, gy = v.geo.to_enu(it.x, it.y)
            if math.isnan(it.z):
                gz = z
            elif it.frame in RELATIVE_ALT_FRAMES:
                gz = v.home[2] + it.z
            else:
                gz = it.z - v.geo.alt
        elif it.frame in (1, 7):   # LOCAL_NED (origin home) / LOCAL_OFFSET_NED
            if it.frame == 1:
                gx, gy, gz = v.local.enu(it.x, it.y, it.z)
            else:
                gx, gy, gz = x + it.y, y + it.x, z - it.z
        else:
            gx, gy, gz = x, y, z
        if v.kind == "ugv":
            gz = 0.0
        return gx, gy, gz

    def _advance(self) -> None:
        items = self.items()
        it = items[self.current]
        if not it.autocontinue and it.command in NAV_COMMANDS:
            self.state = PAUSED
            return
        if self.current + 1 >= len(items):
            self.state = COMPLETE
            self.v.mission_complete()
            return
        self.current += 1
        self.phase = _Phase()
        self.v.mission_current_changed()

    def _reached(self) -> None:
        if not self.phase.reached_sent:
            self.phase.reached_sent = True
            self.v.mission_item_reached(self.current)

    # --- stepping ------------------------------------------------------------------------
    def step(self, t: float) -> Target:
        """The target for this instant; runs the item logic."""
        v = self.v
        items = self.items()
        hold = Target(pos=v.hold_point, yaw=v.hold_yaw) if v.kind == "uav" \
            else Target(body_speed=0.0, yaw_rate=0.0)
        if self.state in (NO_MISSION, COMPLETE, PAUSED) or not items or not v.armed:
            return hold
        if self.current < self.first_seq() or self.current >= len(items):
            self.current = self.first_seq()
        self.state = ACTIVE
        for _ in range(len(items)):   # run non-NAV items at once
            it = items[self.current]
            if it.command in NAV_COMMANDS:
                break
            self._do(it, t)
            self._reached()
            self._advance()
            if self.state != ACTIVE:
                return hold
        it = items[self.current]
        ph = self.phase
        if ph.seq != self.current:
            ph.seq = self.current
            ph.goal = self._goal(it)
            if it.command == NAV_TAKEOFF:
                x, y, _ = v.position
                ph.goal = (x, y, ph.goal[2])
            elif it.command in (NAV_LAND, NAV_RTL):
                gx, gy = (v.home[0], v.home[1]) if it.command == NAV_RTL else ph.goal[:2]
                ph.goal = (gx, gy, max(v.position[2], v.home[2]))
        return self._nav(it, t)

    def _nav(self, it: MissionItem, t: float) -> Target:
        v, ph = self.v, self.phase
        gx, gy, gz = ph.goal
        x, y, z = v.position
        if it.command in (NAV_LAND, NAV_RTL):
            if math.hypot(gx - x, gy - y) > DEFAULT_ACCEPT_M and v.kind == "uav":
                return Target(pos=(gx, gy, gz), max_speed=self.max_speed)
            if v.kind == "ugv":
                if math.hypot(gx - x, gy - y) > DEFAULT_ACCEPT_M:
                    return Target(pos=(gx, gy, 0.0), max_speed=self.max_speed)
                self._reached()
                self._advance()
                return Target(body_speed=0.0, yaw_rate=0.0)
            if v.landed:
                self._reached()
                self.state = COMPLETE
                v.mission_complete()
                return Target(pos=(x, y, z))
            return v.land_target(gx, gy)
        if it.command == NAV_TAKEOFF and v.kind == "uav":
            if z >= gz - ALT_ACCEPT_M:
                self._reached()
                self._advance()
            return Target(pos=(gx, gy, gz), yaw=v.hold_yaw)
        radius = it.param2 if it.command == NAV_WAYPOINT and it.param2 > 0 else DEFAULT_ACCEPT_M
        d = math.hypot(gx - x, gy - y)
        dz = 0.0 if v.kind == "ugv" else abs(gz - z)
        if ph.arrived_at is None and d <= radius and dz <= max(ALT_ACCEPT_M, radius):
            ph.arrived_at = t
            self._reached()
        target = Target(pos=(gx, gy, gz), max_speed=self.max_speed)
        if ph.arrived_at is not None:
            wait = it.param1 if it.command in (NAV_WAYPOINT, NAV_LOITER_TIME) else 0.0
            if it.command == NAV_LOITER_UNLIM:
                wait = math.inf
            if t - ph.arrived_at >= wait:
                self._advance()
        return target

    def _do(self, it: MissionItem, t: float) -> None:
        if it.command == DO_GRIPPER:
            self.v.gripper_action(int(it.param1), it.param2 >= 0.5)
        elif it.command == DO_CHANGE_SPEED:
            if it.param2 > 0:
                self.max_speed = it.param2
        else:
            self.v.status_text(f"Mission: item {it.seq} command {it.command} skipped", 4)
