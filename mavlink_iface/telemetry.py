"""What the executive knows about one vehicle: a snapshot updated from its messages."""

from __future__ import annotations

from dataclasses import dataclass, field

# MAV_LANDED_STATE
LANDED_UNDEFINED, ON_GROUND, IN_AIR, TAKEOFF, LANDING = 0, 1, 2, 3, 4
LANDED_NAMES = {0: "undefined", 1: "on_ground", 2: "in_air", 3: "takeoff", 4: "landing"}
# gripper NAMED_VALUE_INT "gripper"
GRIPPER_OPEN, GRIPPER_EMPTY, GRIPPER_HOLDING = 0, 1, 2


@dataclass
class Telemetry:
    """Latest vehicle state; times are clock seconds of reception (None: never received)."""

    heartbeat_t: float | None = None
    heard_t: float | None = None           # last message of any kind from the autopilot
    autopilot: int | None = None
    vehicle_type: int | None = None
    base_mode: int = 0
    custom_mode: int = 0
    mode: str = ""
    armed: bool = False
    system_status: int = 0
    position_t: float | None = None
    position_ned: tuple[float, float, float] | None = None
    velocity_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)
    attitude_t: float | None = None
    yaw_ned: float = 0.0
    landed_state: int = LANDED_UNDEFINED
    battery_pct: float | None = None
    voltage_v: float | None = None
    sensors_present: int = 0
    sensors_health: int = 0
    gripper: int | None = None
    gripper_t: float | None = None
    home_t: float | None = None
    status_texts: list[tuple[float, str]] = field(default_factory=list)
    received: dict[str, float] = field(default_factory=dict)   # message type -> last arrival

    @property
    def landed(self) -> bool:
        return self.landed_state == ON_GROUND

    def last_text(self) -> str:
        return self.status_texts[-1][1] if self.status_texts else ""

    def copy(self) -> "Telemetry":
        t = Telemetry(**{k: getattr(self, k) for k in self.__dataclass_fields__})
        t.status_texts = list(self.status_texts)
        t.received = dict(self.received)
        return t
