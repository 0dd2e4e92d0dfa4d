"""How much the mock behaves like a real autopilot instead of an ideal point mass: every
imperfection as a parameter (`Realism`), with defaults in the range real ArduPilot/PX4
SITL shows, and the seeded disturbances one vehicle draws from them (`Disturbances`).

- Position loop (multicopter): gains like ArduCopter's stock PSC_POSXY_P = 1, and a lag
  between commanded and achieved acceleration (attitude and motor response), which gives
  tracking lag and a little overshoot.
- Hover offset: the estimator's velocity bias makes a real copter hold its position a few
  cm off the target (2.3–2.6 cm measured on stock ArduCopter SITL); here a horizontal
  offset of `hover_offset_m` ± a third, whose direction turns slowly, plus a smaller
  vertical one.  The offset is in what the vehicle reports as well as where it is.
- Estimate error: the reported position differs from the true one by a slowly varying
  error (`estimate_error_m`) and white noise (`position_noise_m`, per message).
- Rover: speed commands below `rover_dead_band_mps` do not move it (the speed loop's dead
  band), commanded speeds are met short by `rover_speed_bias_mps` (speed-estimate bias),
  and yaw rates below `rover_yaw_dead_band` do not turn it.
- Origin above ground: LOCAL_POSITION_NED's origin sits `origin_above_ground_m` above
  where a copter rests (z at rest is not 0).
- ArduPilot flavour: stream rates are 0 until requested (`ardupilot_streams_off`), as on
  ArduPilot's first port; PX4 keeps its default streams.
- Optional wind gusts: horizontal acceleration bursts of `gust_accel` m/s².

`Realism.ideal()` is the exact mock of before: no lag, no offsets, no noise, default
streams in both flavours.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, fields, replace


@dataclass(frozen=True)
class Realism:
    # multicopter position loop
    kp: float = 1.0                      # position error -> velocity (1/s), ArduCopter default
    kv: float = 3.0                      # velocity error -> acceleration (1/s)
    accel_lag_s: float = 0.12            # first-order lag of the achieved acceleration
    # hover offset (controller + estimator bias), seen in reported and true position
    hover_offset_m: float = 0.03         # horizontal magnitude (varies by ± a third)
    hover_offset_z_m: float = 0.01       # vertical magnitude
    hover_offset_period_s: float = 600.0  # the offset's direction turns once per this long
    # reported vs true position
    estimate_error_m: float = 0.008      # slowly varying, per axis amplitude
    position_noise_m: float = 0.008      # white noise per LOCAL_POSITION_NED, σ per axis
    velocity_noise_mps: float = 0.01     # white noise on the reported velocity, σ per axis
    # rover speed loop
    rover_dead_band_mps: float = 0.08
    rover_speed_bias_mps: float = 0.02
    rover_yaw_dead_band: float = 0.02    # rad/s
    rover_position_noise_m: float = 0.003
    # frames and streams
    origin_above_ground_m: float = 0.09  # copters only
    ardupilot_streams_off: bool = True
    # wind
    gust_accel: float = 0.0              # m/s² peak; 0 = calm
    gust_period_s: float = 20.0
    seed: int = 0

    @classmethod
    def ideal(cls) -> "Realism":
        """Today's exact dynamics: the gains of the ideal mock, nothing else."""
        return cls(kp=1.2, kv=3.0, accel_lag_s=0.0, hover_offset_m=0.0, hover_offset_z_m=0.0,
                   estimate_error_m=0.0, position_noise_m=0.0, velocity_noise_mps=0.0,
                   rover_dead_band_mps=0.0, rover_speed_bias_mps=0.0, rover_yaw_dead_band=0.0,
                   rover_position_noise_m=0.0, origin_above_ground_m=0.0,
                   ardupilot_streams_off=False, gust_accel=0.0)

    @property
    def is_ideal(self) -> bool:
        return replace(self, seed=0) == Realism.ideal()

    def with_changes(self, **changes) -> "Realism":
        known = {f.name for f in fields(self)}
        bad = sorted(set(changes) - known)
        if bad:
            raise ValueError(f"unknown realism parameter(s): {', '.join(bad)}")
        return replace(self, **changes)

    def describe(self) -> str:
        if self.is_ideal:
            return "ideal (exact dynamics)"
        return (f"hover offset {self.hover_offset_m * 100:.1f} cm, noise "
                f"{self.position_noise_m * 100:.1f} cm, rover dead band "
                f"{self.rover_dead_band_mps:g} m/s, origin +{self.origin_above_ground_m:g} m, "
                f"ArduPilot streams {'off until requested' if self.ardupilot_streams_off else 'on'}"
                + (f", gusts {self.gust_accel:g} m/s²" if self.gust_accel else "")
                + f", seed {self.seed}")


class Disturbances:
    """The seeded disturbances of one vehicle (pure functions of simulated time, plus a
    white-noise generator)."""

    def __init__(self, r: Realism, key: int):
        self.r = r
        rng = random.Random(r.seed * 7919 + key)
        self.rng = random.Random(rng.random())
        self.phase = rng.uniform(0, 2 * math.pi)
        self.mag_phase = rng.uniform(0, 2 * math.pi)
        self.z_sign = rng.choice((-1.0, 1.0))
        self.est = [(rng.uniform(0, 2 * math.pi), rng.uniform(40.0, 90.0)) for _ in range(3)]
        self.gust_phase = [rng.uniform(0, 2 * math.pi) for _ in range(2)]

    def hover_offset(self, t: float) -> tuple[float, float, float]:
        r = self.r
        if not r.hover_offset_m and not r.hover_offset_z_m:
            return (0.0, 0.0, 0.0)
        w = 2 * math.pi / r.hover_offset_period_s
        mag = r.hover_offset_m * (1.0 + math.sin(0.37 * w * t + self.mag_phase) / 3.0)
        a = self.phase + w * t
        z = self.z_sign * r.hover_offset_z_m * (1.0 + math.sin(0.5 * w * t + self.phase) / 3.0)
        return (mag * math.cos(a), mag * math.sin(a), z)

    def estimate_error(self, t: float) -> tuple[float, float, float]:
        e = self.r.estimate_error_m
        if not e:
            return (0.0, 0.0, 0.0)
        return tuple(e * math.sin(2 * math.pi * t / period + ph) for ph, period in self.est)

    def noise(self, sigma: float) -> float:
        return self.rng.gauss(0.0, sigma) if sigma else 0.0

    def gust(self, t: float) -> tuple[float, float]:
        g = self.r.gust_accel
        if not g:
            return (0.0, 0.0)
        w = 2 * math.pi / self.r.gust_period_s
        # bursts: a slow envelope raised to a power, times a faster carrier per axis
        env = max(0.0, math.sin(w * t)) ** 3
        return (g * env * math.sin(5 * w * t + self.gust_phase[0]),
                g * env * math.sin(7 * w * t + self.gust_phase[1]))
