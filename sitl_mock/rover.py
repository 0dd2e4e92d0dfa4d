"""Ground rover as a unicycle (local ENU): tracks a forward speed and yaw rate, a velocity
vector (steers toward it) or a point (pursues it), within speed, acceleration and yaw-rate
limits.  Like a real rover's speed loop it may have a dead band (small speed or yaw-rate
commands do not move it) and a speed-estimate bias (commanded speeds are met short)."""

from __future__ import annotations

import math

from sitl_mock.multicopter import Limits, Target, wrap


def _clamp(v: float, limit: float) -> float:
    return max(-limit, min(limit, v))


class Rover:
    K_HEADING = 2.0  # heading error -> yaw rate (1/s)

    def __init__(self, position: tuple[float, float, float], yaw: float, limits: Limits,
                 dead_band: float = 0.0, speed_bias: float = 0.0, yaw_dead_band: float = 0.0):
        self.x, self.y, self.z = position
        self.yaw = yaw
        self.speed = 0.0
        self.yaw_speed = 0.0
        self.accel = 0.0
        self.limits = limits
        self.dead_band = dead_band
        self.speed_bias = speed_bias
        self.yaw_dead_band = yaw_dead_band

    @property
    def position(self) -> tuple[float, float, float]:
        return (self.x, self.y, self.z)

    @property
    def velocity(self) -> tuple[float, float, float]:
        return (self.speed * math.cos(self.yaw), self.speed * math.sin(self.yaw), 0.0)

    @property
    def on_ground(self) -> bool:
        return True

    def attitude(self) -> tuple[float, float]:
        return (0.0, 0.0)

    def _commands(self, t: Target | None) -> tuple[float, float]:
        lim = self.limits
        if t is None:
            return 0.0, 0.0
        v_max = min(lim.v_xy, t.max_speed) if t.max_speed else lim.v_xy
        if t.body_speed is not None:
            return _clamp(t.body_speed, v_max), (t.yaw_rate or 0.0)
        if t.vel is not None and math.hypot(t.vel[0], t.vel[1]) > 1e-3:
            err = wrap(math.atan2(t.vel[1], t.vel[0]) - self.yaw)
            speed = math.hypot(t.vel[0], t.vel[1]) * max(0.0, math.cos(err))
            return min(speed, v_max), self.K_HEADING * err
        if t.pos is not None:
            ex, ey = t.pos[0] - self.x, t.pos[1] - self.y
            d = math.hypot(ex, ey)
            if d < 0.05:
                if t.yaw is not None:
                    return 0.0, self.K_HEADING * wrap(t.yaw - self.yaw)
                return 0.0, 0.0
            err = wrap(math.atan2(ey, ex) - self.yaw)
            speed = min(v_max, 1.0 * d, math.sqrt(2 * lim.a * 0.8 * d)) * max(0.0, math.cos(err))
            return speed, self.K_HEADING * err
        if t.yaw is not None:
            return 0.0, self.K_HEADING * wrap(t.yaw - self.yaw)
        return 0.0, (t.yaw_rate or 0.0)

    def step(self, dt: float, target: Target | None, armed: bool) -> None:
        lim = self.limits
        speed_cmd, rate_cmd = self._commands(target) if armed else (0.0, 0.0)
        rate_cmd = _clamp(rate_cmd, lim.yaw_rate)
        if abs(speed_cmd) < max(self.dead_band, 1e-12):
            speed_cmd = 0.0
        elif self.speed_bias:
            speed_cmd -= math.copysign(min(self.speed_bias, abs(speed_cmd)), speed_cmd)
        if abs(rate_cmd) < self.yaw_dead_band:
            rate_cmd = 0.0
        dv = _clamp(speed_cmd - self.speed, lim.a * dt)
        self.accel = dv / dt if dt > 0 else 0.0
        self.speed += dv
        dw = _clamp(rate_cmd - self.yaw_speed, 4.0 * lim.yaw_rate * dt)
        self.yaw_speed += dw
        self.x += self.speed * math.cos(self.yaw) * dt
        self.y += self.speed * math.sin(self.yaw) * dt
        self.yaw = wrap(self.yaw + self.yaw_speed * dt)
