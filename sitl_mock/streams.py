"""Telemetry stream schedule of one vehicle: default rates per message (simulated Hz), changed
by SET_MESSAGE_INTERVAL, and turned into wall-clock due times with a wall-rate cap so a
high speed-up does not flood the link."""

from __future__ import annotations

from dataclasses import dataclass

# message id -> (name, default rate in simulated Hz)
DEFAULT_RATES: dict[int, tuple[str, float]] = {
    0: ("HEARTBEAT", 1.0),
    1: ("SYS_STATUS", 1.0),
    24: ("GPS_RAW_INT", 1.0),
    30: ("ATTITUDE", 20.0),
    32: ("LOCAL_POSITION_NED", 10.0),
    33: ("GLOBAL_POSITION_INT", 10.0),
    42: ("MISSION_CURRENT", 1.0),
    147: ("BATTERY_STATUS", 0.5),
    242: ("HOME_POSITION", 0.5),
    245: ("EXTENDED_SYS_STATE", 2.0),
    252: ("NAMED_VALUE_INT", 2.0),   # the "gripper" state
}
STREAMABLE = {name: mid for mid, (name, _) in DEFAULT_RATES.items()}
MAX_WALL_HZ = 50.0     # cap per stream, wall-clock


@dataclass
class Stream:
    msg_id: int
    name: str
    interval_s: float | None   # simulated seconds; None = disabled
    due_wall: float = 0.0


class StreamTable:
    def __init__(self, speedup: float):
        self.speedup = speedup
        self.streams = {mid: Stream(mid, name, 1.0 / hz) for mid, (name, hz) in DEFAULT_RATES.items()}

    def wall_interval(self, s: Stream) -> float:
        wall = s.interval_s / self.speedup
        if s.msg_id == 0:
            return min(wall, 1.0)          # a heartbeat at least once per wall second
        return max(wall, 1.0 / MAX_WALL_HZ)

    def set_interval(self, msg_id: int, interval_us: float, now_wall: float) -> bool:
        """SET_MESSAGE_INTERVAL semantics: -1 disables, 0 restores the default, else µs."""
        s = self.streams.get(msg_id)
        if s is None:
            return False
        if interval_us < 0:
            s.interval_s = None
        elif interval_us == 0:
            s.interval_s = 1.0 / DEFAULT_RATES[msg_id][1]
        else:
            s.interval_s = interval_us / 1e6
        s.due_wall = now_wall
        return True

    def interval_us(self, msg_id: int) -> int:
        s = self.streams.get(msg_id)
        if s is None:
            return 0
        return -1 if s.interval_s is None else int(s.interval_s * 1e6)

    def due(self, now_wall: float) -> list[int]:
        """Message ids to send now; advances their due times."""
        out = []
        for s in self.streams.values():
            if s.interval_s is None or now_wall < s.due_wall:
                continue
            out.append(s.msg_id)
            step = self.wall_interval(s)
            s.due_wall = max(s.due_wall + step, now_wall + step * 0.5)
        return out

    def next_due(self) -> float:
        return min((s.due_wall for s in self.streams.values() if s.interval_s is not None),
                   default=float("inf"))
