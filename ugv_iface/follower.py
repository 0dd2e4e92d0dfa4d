"""A path follower for a ground vehicle with an arm: from the measured pose to a goal pose by
forward speed and yaw rate, with jerk-limited ramps (ruckig 1-DoF profiles).

Phases: turn in place to face the goal, drive the straight line (a distance profile, with
along-track and heading feedback), turn in place to the goal heading.  Pure: `command`
takes the time and the pose and returns what to send.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from executive.trajectory import plan_1d
from mavlink_iface.frames import rotate, wrap

K_ALONG = 1.0          # along-track error -> speed (1/s)
K_HEADING = 2.5        # heading error -> yaw rate (1/s)
K_CROSS = 1.5          # cross-track error -> heading correction (rad/m)


@dataclass(frozen=True)
class Pose:
    x: float
    y: float
    yaw: float              # rad, ENU


@dataclass(frozen=True)
class DriveLimits:
    v: float
    a: float
    j: float
    yaw_rate: float


@dataclass(frozen=True)
class Command:
    forward: float          # m/s
    yaw_rate: float         # rad/s, ENU (counter-clockwise)
    done: bool = False


def arm_pose(target_xy: tuple[float, float], yaw: float, arm_offset: tuple[float, float]
             ) -> Pose:
    """Where the vehicle stands so that its arm holds a brick at `target_xy`."""
    dx, dy = rotate(arm_offset[0], arm_offset[1], yaw)
    return Pose(target_xy[0] - dx, target_xy[1] - dy, yaw)


class PathFollower:
    def __init__(self, goal: Pose, limits: DriveLimits, tol_m: float = 0.008,
                 tol_yaw: float = 0.004):
        self.goal = goal
        self.lim = limits
        self.tol_m = tol_m
        self.tol_yaw = tol_yaw
        self.phase = "start"
        self._profile = None
        self._t0 = 0.0
        self._line: tuple[float, float, float, float] | None = None   # x0, y0, ux, uy
        self._length = 0.0

    def _turn_profile(self, yaw: float, target: float, t: float) -> None:
        lim = self.lim
        self._profile = plan_1d(0.0, 0.0, wrap(target - yaw), lim.yaw_rate, lim.yaw_rate * 2,
                                lim.yaw_rate * 4)
        self._turn_from = yaw
        self._t0 = t

    def command(self, t: float, pose: Pose) -> Command:
        g = self.goal
        dist = math.hypot(g.x - pose.x, g.y - pose.y)
        if self.phase == "start":
            if dist > self.tol_m * 2:
                self.phase = "face"
                self._turn_profile(pose.yaw, math.atan2(g.y - pose.y, g.x - pose.x), t)
            else:
                self.phase = "align"
                self._turn_profile(pose.yaw, g.yaw, t)
        if self.phase in ("face", "align"):
            p, v, _ = self._profile.at_time(t - self._t0)
            ref = wrap(self._turn_from + p[0])
            rate = v[0] + K_HEADING * wrap(ref - pose.yaw)
            if t - self._t0 >= self._profile.duration:
                final = self.goal.yaw if self.phase == "align" else ref
                if abs(wrap(final - pose.yaw)) <= (self.tol_yaw if self.phase == "align" else 0.05):
                    if self.phase == "align":
                        self.phase = "done"
                        return Command(0.0, 0.0, True)
                    self.phase = "drive"
                    ux, uy = (g.x - pose.x) / max(dist, 1e-9), (g.y - pose.y) / max(dist, 1e-9)
                    self._line = (pose.x, pose.y, ux, uy)
                    self._length = dist
                    lim = self.lim
                    self._profile = plan_1d(0.0, 0.0, dist, lim.v, lim.a, lim.j)
                    self._t0 = t
                    return Command(0.0, 0.0)
            return Command(0.0, _clamp(rate, self.lim.yaw_rate * 1.2))
        if self.phase == "drive":
            x0, y0, ux, uy = self._line
            along = (pose.x - x0) * ux + (pose.y - y0) * uy
            cross = -(pose.x - x0) * uy + (pose.y - y0) * ux
            p, v, _ = self._profile.at_time(t - self._t0)
            speed = v[0] + K_ALONG * (p[0] - along)
            heading = math.atan2(uy, ux) - _clamp(K_CROSS * cross, 0.5)
            rate = K_HEADING * wrap(heading - pose.yaw)
            finished = t - self._t0 >= self._profile.duration and \
                abs(self._length - along) <= self.tol_m
            if finished:
                self.phase = "align"
                self._turn_profile(pose.yaw, g.yaw, t)
                return Command(0.0, 0.0)
            return Command(_clamp(speed, self.lim.v), _clamp(rate, self.lim.yaw_rate))
        return Command(0.0, 0.0, True)


def _clamp(v: float, limit: float) -> float:
    return max(-limit, min(limit, v))
