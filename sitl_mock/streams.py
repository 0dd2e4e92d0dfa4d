"""Telemetry stream schedule of one vehicle: default rates per message (simulated Hz), changed
by SET_MESSAGE_INTERVAL (or REQUEST_DATA_STREAM by group, as ArduPilot), and turned into
wall-clock due times with a wall-rate cap so a high speed-up does not flood the link.
`all_off` starts every stream but HEARTBEAT at rate 0, as ArduPilot on its first port."""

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
# REQUEST_DATA_STREAM groups (MAV_DATA_STREAM, ArduPilot's assignment; 0 = all)
DATA_STREAMS: dict[int, tuple[int, ...]] = {
    2: (1, 24, 42),          # EXTENDED_STATUS: SYS_STATUS, GPS_RAW_INT, MISSION_CURRENT
    6: (32, 33),             # POSITION: LOCAL_POSITION_NED, GLOBAL_POSITION_INT
    10: (30,),               # EXTRA1: ATTITUDE
    12: (147, 242, 245, 252),  # EXTRA3 (mock): BATTERY_STATUS, HOME, EXTENDED_SYS_STATE, gripper
}


@dataclass
class Stream:
    msg_id: int
    name: str
    interval_s: float | None   # simulated seconds; None = disabled
    due_wall: float = 0.0


class StreamTable:
    def __init__(self, speedup: float, all_off: bool = False):
        self.speedup = speedup
        self.all_off = all_off
        self.streams: dict[int, Stream] = {}
        self.reset()

    def reset(self) -> None:
        """The rates at boot."""
        self.streams = {mid: Stream(mid, name, 1.0 / hz if (mid == 0 or not self.all_off)
                                    else None)
                        for mid, (name, hz) in DEFAULT_RATES.items()}

    def set_data_stream(self, stream_id: int, rate_hz: float, start: bool,
                        now_wall: float) -> bool:
        """REQUEST_DATA_STREAM: every message of the group at `rate_hz` (0 or stop: off)."""
        ids = sorted({m for g in DATA_STREAMS.values() for m in g}) if stream_id == 0 \
            else DATA_STREAMS.get(stream_id)
        if not ids:
            return False
        for mid in ids:
            self.set_interval(mid, 1e6 / rate_hz if start and rate_hz > 0 else -1, now_wall)
        return True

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
