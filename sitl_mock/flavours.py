"""Autopilot flavours: how PX4 and ArduPilot encode flight modes and which rules they follow.

Each flavour maps its mode names to the HEARTBEAT custom_mode value and to one of the
mock's behaviours: hold, setpoint (offboard / guided), takeoff, mission, rtl, land.
"""

from __future__ import annotations

from dataclasses import dataclass

MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12
MAV_TYPE_QUADROTOR = 2
MAV_TYPE_GROUND_ROVER = 10


def px4_mode(main: int, sub: int = 0) -> int:
    """PX4 custom_mode: main mode in bits 16..23, sub mode in bits 24..31."""
    return (main << 16) | (sub << 24)


@dataclass(frozen=True)
class Mode:
    name: str
    custom_mode: int
    behaviour: str  # hold | setpoint | takeoff | mission | rtl | land


@dataclass(frozen=True)
class Flavour:
    name: str            # "px4" | "ardupilot"
    autopilot: int       # MAV_AUTOPILOT_*
    modes: tuple[Mode, ...]
    initial: str         # mode after boot
    hold: str            # mode entered by failsafes and at the end of takeoff
    setpoint: str        # mode that follows SET_POSITION_TARGET_* (OFFBOARD / GUIDED)
    mission: str
    land: str | None
    rtl: str

    def by_name(self, name: str) -> Mode:
        for m in self.modes:
            if m.name == name:
                return m
        raise KeyError(name)

    def by_custom(self, custom_mode: int) -> Mode | None:
        for m in self.modes:
            if m.custom_mode == custom_mode:
                return m
        return None

    def decode_set_mode(self, base_mode: float, p2: float, p3: float) -> Mode | None:
        """The mode a DO_SET_MODE (param1 base_mode, param2, param3) asks for, or None."""
        if not int(base_mode) & 1:  # MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            return None
        if self.name == "px4":
            return self.by_custom(px4_mode(int(p2), int(p3)))
        return self.by_custom(int(p2))


# PX4 main modes: MANUAL 1, ALTCTL 2, POSCTL 3, AUTO 4, ACRO 5, OFFBOARD 6, STABILIZED 7;
# AUTO sub modes: READY 1, TAKEOFF 2, LOITER 3, MISSION 4, RTL 5, LAND 6.
_PX4_MODES = (
    Mode("MANUAL", px4_mode(1), "hold"),
    Mode("ALTCTL", px4_mode(2), "hold"),
    Mode("POSCTL", px4_mode(3), "hold"),
    Mode("OFFBOARD", px4_mode(6), "setpoint"),
    Mode("STABILIZED", px4_mode(7), "hold"),
    Mode("READY", px4_mode(4, 1), "hold"),
    Mode("TAKEOFF", px4_mode(4, 2), "takeoff"),
    Mode("HOLD", px4_mode(4, 3), "hold"),
    Mode("MISSION", px4_mode(4, 4), "mission"),
    Mode("RTL", px4_mode(4, 5), "rtl"),
    Mode("LAND", px4_mode(4, 6), "land"),
)

PX4_COPTER = Flavour("px4", MAV_AUTOPILOT_PX4, _PX4_MODES, initial="HOLD", hold="HOLD",
                     setpoint="OFFBOARD", mission="MISSION", land="LAND", rtl="RTL")
PX4_ROVER = Flavour("px4", MAV_AUTOPILOT_PX4,
                    tuple(m for m in _PX4_MODES if m.name not in ("TAKEOFF", "LAND")),
                    initial="HOLD", hold="HOLD", setpoint="OFFBOARD", mission="MISSION",
                    land=None, rtl="RTL")

ARDUCOPTER = Flavour("ardupilot", MAV_AUTOPILOT_ARDUPILOTMEGA, (
    Mode("STABILIZE", 0, "hold"),
    Mode("ALT_HOLD", 2, "hold"),
    Mode("AUTO", 3, "mission"),
    Mode("GUIDED", 4, "setpoint"),
    Mode("LOITER", 5, "hold"),
    Mode("RTL", 6, "rtl"),
    Mode("LAND", 9, "land"),
    Mode("BRAKE", 17, "hold"),
), initial="STABILIZE", hold="LOITER", setpoint="GUIDED", mission="AUTO", land="LAND",
    rtl="RTL")

ARDUROVER = Flavour("ardupilot", MAV_AUTOPILOT_ARDUPILOTMEGA, (
    Mode("MANUAL", 0, "hold"),
    Mode("HOLD", 4, "hold"),
    Mode("AUTO", 10, "mission"),
    Mode("RTL", 11, "rtl"),
    Mode("GUIDED", 15, "setpoint"),
), initial="MANUAL", hold="HOLD", setpoint="GUIDED", mission="AUTO", land=None, rtl="RTL")


def flavour_for(name: str, vehicle_type: str) -> Flavour:
    """The flavour table for autopilot `name` ('px4' | 'ardupilot') and 'uav' | 'ugv'."""
    table = {("px4", "uav"): PX4_COPTER, ("px4", "ugv"): PX4_ROVER,
             ("ardupilot", "uav"): ARDUCOPTER, ("ardupilot", "ugv"): ARDUROVER}
    try:
        return table[(name, vehicle_type)]
    except KeyError:
        raise ValueError(f"unknown flavour {name!r} for a {vehicle_type}") from None
