"""Multicopter point-mass dynamics (local ENU): tracks position, velocity and acceleration
setpoints within velocity and acceleration limits; yaw tracks a heading or a rate.  The
gains, a lag of the achieved acceleration and an external (wind) acceleration come from
sitl_mock.realism."""

from __future__ import annotations

import math
from dataclasses import dataclass

G = 9.81


@dataclass
class Target:
    """What the flight controller is asked to do this instant (ENU, radians, yaw CCW from east)."""

    pos: tuple[float, float, float] | None = None
    vel: tuple[float, float, float] | None = None
    acc: tuple[float, float, float] | None = None
    yaw: float | None = None
    yaw_rate: float | None = None
    max_speed: float | None = None       # horizontal speed cap (missions, DO_CHANGE_SPEED)
    body_speed: float | None = None      # rover only: forward speed (m/s) with yaw_rate


@dataclass
class Limits:
    v_xy: float
    v_z: float
    a: float
    yaw_rate: float


def wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


def _clamp_norm(x: float, y: float, limit: float) -> tuple[float, float]:
    n = math.hypot(x, y)
    if n > limit > 0:
        return x * limit / n, y * limit / n
    return x, y


def _clamp(v: float, limit: float) -> float:
    return max(-limit, min(limit, v))


class Multicopter:
    KP = 1.2   # position error -> velocity (1/s)
    KV = 3.0   # velocity error -> acceleration (1/s)

    def __init__(self, position: tuple[float, float, float], yaw: float, limits: Limits,
                 ground_z: float = 0.0, kp: float = KP, kv: float = KV,
                 accel_lag_s: float = 0.0, gust=None):
        self.x, self.y, self.z = position
        self.vx = self.vy = self.vz = 0.0
        self.ax = self.ay = self.az = 0.0
        self.yaw = yaw
        self.yaw_speed = 0.0
        self.limits = limits
        self.ground_z = ground_z
        self.KP, self.KV = kp, kv
        self.accel_lag_s = accel_lag_s
        self.gust = gust            # t -> (ax, ay) wind acceleration, or None
        self.t = 0.0

    @property
    def position(self) -> tuple[float, float, float]:
        return (self.x, self.y, self.z)

    @property
    def velocity(self) -> tuple[float, float, float]:
        return (self.vx, self.vy, self.vz)

    @property
    def on_ground(self) -> bool:
        return self.z <= self.ground_z + 0.02

    def attitude(self) -> tuple[float, float]:
        """(roll, pitch) in the MAVLink sense (FRD body), from the commanded acceleration."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        fwd = self.ax * c + self.ay * s
        left = -self.ax * s + self.ay * c
        return (math.atan2(-left, G), math.atan2(-fwd, G))

    def step(self, dt: float, target: Target | None, armed: bool) -> None:
        lim = self.limits
        self.t += dt
        if not armed:
            self.ax = self.ay = 0.0
            self.yaw_speed = 0.0
            if self.on_ground:
                self.vx = self.vy = self.vz = self.az = 0.0
                self.z = self.ground_z
                return
            self.az = -G  # unpowered: falls
            self.vz += self.az * dt
            self.z = max(self.ground_z, self.z + self.vz * dt)
            if self.z <= self.ground_z:
                self.vx = self.vy = self.vz = 0.0
            return
        t = target or Target(pos=self.position)
        v_xy = min(lim.v_xy, t.max_speed) if t.max_speed else lim.v_xy
        vcx, vcy, vcz = t.vel if t.vel is not None else (0.0, 0.0, 0.0)
        if t.pos is not None:
            ex, ey, ez = t.pos[0] - self.x, t.pos[1] - self.y, t.pos[2] - self.z
            d = math.hypot(ex, ey)
            if d > 1e-9:
                s = min(self.KP * d, math.sqrt(2 * lim.a * 0.8 * d))
                vcx += ex / d * s
                vcy += ey / d * s
            dz = abs(ez)
            if dz > 1e-9:
                vcz += math.copysign(min(self.KP * dz, math.sqrt(2 * lim.a * 0.8 * dz)), ez)
        elif t.vel is None and t.acc is None:
            vcx = vcy = vcz = 0.0
        vcx, vcy = _clamp_norm(vcx, vcy, v_xy)
        vcz = _clamp(vcz, lim.v_z)
        fx, fy, fz = t.acc if t.acc is not None else (0.0, 0.0, 0.0)
        if t.pos is None and t.vel is None and t.acc is not None:
            ax, ay, az = fx, fy, fz
        else:
            ax = self.KV * (vcx - self.vx) + fx
            ay = self.KV * (vcy - self.vy) + fy
            az = self.KV * (vcz - self.vz) + fz
        ax, ay = _clamp_norm(ax, ay, lim.a)
        az = _clamp(az, lim.a)
        if self.accel_lag_s > 0:        # attitude and motors respond with a lag
            k = min(1.0, dt / self.accel_lag_s)
            ax = self.ax + (ax - self.ax) * k
            ay = self.ay + (ay - self.ay) * k
            az = self.az + (az - self.az) * k
        self.ax, self.ay, self.az = ax, ay, az
        if self.gust is not None and not self.on_ground:
            gx, gy = self.gust(self.t)
            ax, ay = ax + gx, ay + gy
        self.vx += ax * dt
        self.vy += ay * dt
        self.vz += az * dt
        self.vx, self.vy = _clamp_norm(self.vx, self.vy, lim.v_xy)
        self.vz = _clamp(self.vz, lim.v_z)
        if self.on_ground and self.vz <= 0.0:
            # resting on the ground: no sliding, no sinking
            self.vx = self.vy = self.vz = 0.0
            self.z = self.ground_z
        else:
            self.x += self.vx * dt
            self.y += self.vy * dt
            self.z = max(self.ground_z, self.z + self.vz * dt)
        if t.yaw is not None:
            rate = _clamp(2.0 * wrap(t.yaw - self.yaw), lim.yaw_rate)
        elif t.yaw_rate is not None:
            rate = _clamp(t.yaw_rate, lim.yaw_rate)
        else:
            rate = 0.0
        self.yaw_speed = rate
        self.yaw = wrap(self.yaw + rate * dt)
