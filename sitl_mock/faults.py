"""Fault injection settings: lossy or late links, outages, dropped ACKs, gripper failures
(random, or an agent's first grabs), bricks dropped in transit (a rate per carried second,
or once at a time), dying vehicles and low batteries.  Loadable from YAML, a dict, or `mortar sitl` flags."""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from pathlib import Path

import yaml


@dataclass
class Faults:
    packet_loss: float = 0.0                 # probability 0..1 per datagram, each direction
    latency_s: float = 0.0                   # added one-way delay (wall seconds), each direction
    outages: list[tuple[float, float]] = field(default_factory=list)  # [(t0, t1)] sim seconds
    drop_command_ack: int | dict[int, int] = 0  # first N COMMAND_ACKs per vehicle, or {command id: N}
    drop_mission_ack: int = 0                # first N MISSION_ACKs each vehicle sends
    gripper_failure_p: float = 0.0           # probability a grab closes on nothing
    grab_misses: dict[str, int] = field(default_factory=dict)   # agent -> its first N grabs miss
    drop_p_per_s: float = 0.0                # probability a carried brick falls, per second
    drop_at: dict[str, float] = field(default_factory=dict)     # agent -> sim time: the brick
    #                                          it carries then (or next) falls, once
    die: dict[str, float] = field(default_factory=dict)          # agent id -> sim time of death
    low_battery: dict[str, float] = field(default_factory=dict)  # agent id -> start percent
    battery_drain_x: float = 1.0             # battery drain rate multiplier (endurance / x)
    arm_ready_after_s: float = 2.0           # arming refused ("not ready") before this sim time
    seed: int = 0

    def __post_init__(self) -> None:
        if not 0.0 <= self.packet_loss <= 1.0:
            raise ValueError(f"packet_loss must lie in [0, 1], got {self.packet_loss}")
        if not 0.0 <= self.drop_p_per_s <= 1.0:
            raise ValueError(f"drop_p_per_s must lie in [0, 1], got {self.drop_p_per_s}")
        if not 0.0 <= self.gripper_failure_p <= 1.0:
            raise ValueError(f"gripper_failure_p must lie in [0, 1], got {self.gripper_failure_p}")
        if self.battery_drain_x <= 0:
            raise ValueError(f"battery_drain_x must be positive, got {self.battery_drain_x}")
        if self.latency_s < 0:
            raise ValueError(f"latency_s must be at least 0, got {self.latency_s}")
        self.outages = [(float(a), float(b)) for a, b in self.outages]
        for a, b in self.outages:
            if b < a:
                raise ValueError(f"outage ({a}, {b}) ends before it starts")
        if isinstance(self.drop_command_ack, dict):
            self.drop_command_ack = {int(k): int(v) for k, v in self.drop_command_ack.items()}
        else:
            self.drop_command_ack = int(self.drop_command_ack)
        self.die = {str(k): float(v) for k, v in self.die.items()}
        self.low_battery = {str(k): float(v) for k, v in self.low_battery.items()}
        self.grab_misses = {str(k): int(v) for k, v in self.grab_misses.items()}
        self.drop_at = {str(k): float(v) for k, v in self.drop_at.items()}

    def in_outage(self, t: float) -> bool:
        return any(a <= t < b for a, b in self.outages)

    @classmethod
    def from_dict(cls, data: dict | None) -> "Faults":
        data = dict(data or {})
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown fault key(s): {', '.join(unknown)} "
                             f"(known: {', '.join(sorted(known))})")
        return cls(**data)

    @classmethod
    def from_yaml(cls, path: str | Path) -> "Faults":
        with open(path, encoding="utf-8") as fh:
            data = yaml.safe_load(fh) or {}
        if not isinstance(data, dict):
            raise ValueError(f"{path}: expected a mapping of fault settings")
        return cls.from_dict(data.get("faults", data))
