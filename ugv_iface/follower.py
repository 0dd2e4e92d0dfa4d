"""A path follower for a ground vehicle with an arm: from the measured pose to a goal pose by
forward speed and yaw rate, with jerk-limited ramps (ruckig 1-DoF profiles).

Phases: turn in place to face the goal, drive the straight line (a distance profile, with
along-track and heading feedback), turn in place to the goal heading.  Pure: `command`
takes the time and the pose and returns what to send.

A drive finishes only when the along-track AND the cross-track error are both within
`tol_m` and the heading within `tol_yaw`.  A real rover's speed loop has a dead band (and
its speed estimate a bias): a speed proportional to a few cm of error never moves it, so
the final approach and the final turn command at least `min_speed` / `min_yaw_rate`
while outside the tolerance.  A drive that ends off the goal (cross-track error, or
pushed off while turning) re-approaches from where it stands, up to `attempts` times in
all (a final approach that takes longer than FINAL_APPROACH_S counts as one); then the
command says `failed` with the errors.  A goal close by (NUDGE_M), straight ahead or
behind with the heading about right, is re-approached by a *nudge* — forward or in
reverse along the goal heading, at least `min_speed` — instead of turning to face it:
facing a goal 2 cm behind is a half turn each way, and every turn in place pushes a
skid-steer rover off by about as much as it corrects.  A goal close by but a few cm to
the side (a skid-steer cannot move sideways) is approached again as a driver parks:
reverse BACKOFF_M along the goal heading, then drive the short line onto the goal, whose
cross-track feedback takes the offset out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from executive.trajectory import plan_1d
from mavlink_iface.frames import rotate, wrap

K_ALONG = 1.0          # along-track error -> speed (1/s)
K_HEADING = 2.5        # heading error -> yaw rate (1/s)
K_CROSS = 1.5          # cross-track error -> heading correction (rad/m)
FINAL_APPROACH_S = 10.0  # a final approach (after the profile) longer than this starts over
NUDGE_M = 0.25         # a goal this close, ahead or behind, is reached without turning
NUDGE_HEADING = 0.05   # rad: ... when the heading is this close to the goal's
BACKOFF_M = 0.5        # a goal close by but beside the track: back off this far, come again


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
    failed: str = ""        # why the drive gave up ("" = it did not)


def arm_pose(target_xy: tuple[float, float], yaw: float, arm_offset: tuple[float, float]
             ) -> Pose:
    """Where the vehicle stands so that its arm holds a brick at `target_xy`."""
    dx, dy = rotate(arm_offset[0], arm_offset[1], yaw)
    return Pose(target_xy[0] - dx, target_xy[1] - dy, yaw)


class PathFollower:
    def __init__(self, goal: Pose, limits: DriveLimits, tol_m: float = 0.02,
                 tol_yaw: float = 0.01, min_speed: float = 0.0, min_yaw_rate: float = 0.0,
                 attempts: int = 3):
        self.goal = goal
        self.lim = limits
        self.tol_m = tol_m
        self.tol_yaw = tol_yaw
        self.min_speed = min_speed
        self.min_yaw_rate = min_yaw_rate
        self.attempts = attempts
        self.approaches = 0          # straight-line approaches started
        self.phase = "start"
        self._profile = None
        self._t0 = 0.0
        self._turn_from = 0.0
        self._line: tuple[float, float, float, float] | None = None   # x0, y0, ux, uy
        self._length = 0.0

    def errors(self, pose: Pose) -> tuple[float, float, float]:
        """(along, cross, heading) error of `pose` against the goal, in the goal's frame."""
        g = self.goal
        c, s = math.cos(g.yaw), math.sin(g.yaw)
        dx, dy = pose.x - g.x, pose.y - g.y
        return (dx * c + dy * s, -dx * s + dy * c, wrap(pose.yaw - g.yaw))

    def _turn_profile(self, yaw: float, target: float, t: float) -> None:
        lim = self.lim
        self._profile = plan_1d(0.0, 0.0, wrap(target - yaw), lim.yaw_rate, lim.yaw_rate * 2,
                                lim.yaw_rate * 4)
        self._turn_from = yaw
        self._t0 = t

    def _floor(self, value: float, error: float, tol: float, floor: float) -> float:
        """At least `floor` in the error's direction while the error is beyond `tol`."""
        if abs(error) <= tol:
            return 0.0 if abs(value) < floor else value
        return math.copysign(max(abs(value), floor), error)

    def _restart(self, pose: Pose, t: float) -> Command | None:
        """Approach the goal again from here (or give up)."""
        dist = math.hypot(self.goal.x - pose.x, self.goal.y - pose.y)
        if dist <= self.tol_m:
            self.phase = "align"
            self._turn_profile(pose.yaw, self.goal.yaw, t)
            return None
        along, cross, head = self.errors(pose)
        if self.approaches >= self.attempts:
            self.phase = "failed"
            return Command(0.0, 0.0, False,
                           f"did not reach the goal pose after {self.approaches} approach(es): "
                           f"along-track {along:+.3f} m, cross-track {cross:+.3f} m, heading "
                           f"{head:+.3f} rad (tolerance {self.tol_m:g} m, {self.tol_yaw:g} rad)")
        if dist <= NUDGE_M and abs(head) <= NUDGE_HEADING:
            if abs(cross) <= self.tol_m:
                self.phase = "nudge"
                self.approaches += 1
            else:
                self.phase = "backoff"             # the line after it counts as the approach
            self._t0 = t
            return None
        self.phase = "face"
        self._turn_profile(pose.yaw, math.atan2(self.goal.y - pose.y, self.goal.x - pose.x), t)
        return None

    def command(self, t: float, pose: Pose) -> Command:
        g = self.goal
        if self.phase == "start":
            stop = self._restart(pose, t)
            if stop is not None:
                return stop
        if self.phase == "failed":
            along, cross, head = self.errors(pose)
            return Command(0.0, 0.0, False, "drive failed: along-track "
                           f"{along:+.3f} m, cross-track {cross:+.3f} m")
        if self.phase == "nudge":
            along, _cross, _head = self.errors(pose)
            if abs(along) <= self.tol_m / 2 or t - self._t0 > FINAL_APPROACH_S:
                self.phase = "align"              # checks along, cross and heading
                self._turn_profile(pose.yaw, g.yaw, t)
                return Command(0.0, 0.0)
            speed = -math.copysign(max(min(K_ALONG * abs(along), self.lim.v), self.min_speed),
                                   along)
            rate = K_HEADING * wrap(g.yaw - pose.yaw)
            return Command(speed, _clamp(rate, self.lim.yaw_rate))
        if self.phase == "backoff":
            along, _cross, _head = self.errors(pose)
            rest = -BACKOFF_M - along             # to go along the goal heading (reverse < 0)
            if abs(rest) <= self.tol_m * 2 or t - self._t0 > FINAL_APPROACH_S:
                return self._start_line(pose, t)
            speed = math.copysign(max(min(K_ALONG * abs(rest), self.lim.v), self.min_speed),
                                  rest)
            return Command(speed, _clamp(K_HEADING * wrap(g.yaw - pose.yaw), self.lim.yaw_rate))
        if self.phase in ("face", "align"):
            p, v, _ = self._profile.at_time(t - self._t0)
            ref = wrap(self._turn_from + p[0])
            rate = v[0] + K_HEADING * wrap(ref - pose.yaw)
            if t - self._t0 >= self._profile.duration:
                final = g.yaw if self.phase == "align" else ref
                err = wrap(final - pose.yaw)
                tol = self.tol_yaw if self.phase == "align" else 0.05
                if abs(err) <= tol:
                    if self.phase == "align":
                        along, cross, _ = self.errors(pose)
                        if abs(along) <= self.tol_m and abs(cross) <= self.tol_m:
                            self.phase = "done"
                            return Command(0.0, 0.0, True)
                        stop = self._restart(pose, t)      # turning pushed it off the goal
                        return stop or Command(0.0, 0.0)
                    return self._start_line(pose, t)
                rate = self._floor(K_HEADING * err, err, tol / 2, self.min_yaw_rate)
            return Command(0.0, _clamp(rate, self.lim.yaw_rate * 1.2))
        if self.phase == "drive":
            x0, y0, ux, uy = self._line
            along = (pose.x - x0) * ux + (pose.y - y0) * uy
            cross = -(pose.x - x0) * uy + (pose.y - y0) * ux
            p, v, _ = self._profile.at_time(t - self._t0)
            speed = v[0] + K_ALONG * (p[0] - along)
            heading = math.atan2(uy, ux) - _clamp(K_CROSS * cross, 0.5)
            rate = K_HEADING * wrap(heading - pose.yaw)
            if t - self._t0 >= self._profile.duration:
                rest = self._length - along
                if abs(rest) <= self.tol_m or \
                        t - self._t0 > self._profile.duration + FINAL_APPROACH_S:
                    # along-track done; the cross-track error must be within tolerance too
                    if abs(cross) <= self.tol_m and abs(rest) <= self.tol_m:
                        self.phase = "align"
                        self._turn_profile(pose.yaw, g.yaw, t)
                        return Command(0.0, 0.0)
                    stop = self._restart(pose, t)
                    return stop or Command(0.0, 0.0)
                # final approach: at least min_speed, so a rover with a dead band converges
                speed = self._floor(K_ALONG * rest, rest, self.tol_m / 2, self.min_speed)
            return Command(_clamp(speed, self.lim.v), _clamp(rate, self.lim.yaw_rate))
        return Command(0.0, 0.0, self.phase == "done")

    def _start_line(self, pose: Pose, t: float) -> Command:
        g = self.goal
        dist = math.hypot(g.x - pose.x, g.y - pose.y)
        self.phase = "drive"
        self.approaches += 1
        ux, uy = (g.x - pose.x) / max(dist, 1e-9), (g.y - pose.y) / max(dist, 1e-9)
        self._line = (pose.x, pose.y, ux, uy)
        self._length = dist
        lim = self.lim
        self._profile = plan_1d(0.0, 0.0, dist, lim.v, lim.a, lim.j)
        self._t0 = t
        return Command(0.0, 0.0)


def _clamp(v: float, limit: float) -> float:
    return max(-limit, min(limit, v))
