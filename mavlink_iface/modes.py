"""Flight-mode encodings of the two autopilot flavours (PX4 custom modes, ArduPilot mode numbers).

`mode_command(flavour, vehicle, name)` gives the MAV_CMD_DO_SET_MODE params for a mode name,
`mode_name(flavour, vehicle, custom_mode)` decodes a HEARTBEAT's custom_mode.
Names mortar uses: OFFBOARD (PX4) / GUIDED (ArduPilot) for setpoint control, HOLD, LAND.
"""

from __future__ import annotations

from dataclasses import dataclass

BASE_CUSTOM = 1          # MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
BASE_ARMED = 128         # MAV_MODE_FLAG_SAFETY_ARMED

# PX4: custom_mode = main << 16 | sub << 24
PX4_MODES: dict[str, tuple[int, int]] = {
    "MANUAL": (1, 0), "ALTCTL": (2, 0), "POSCTL": (3, 0),
    "TAKEOFF": (4, 2), "HOLD": (4, 3), "MISSION": (4, 4), "RTL": (4, 5), "LAND": (4, 6),
    "OFFBOARD": (6, 0),
}
ARDUCOPTER_MODES = {"STABILIZE": 0, "AUTO": 3, "GUIDED": 4, "HOLD": 5, "LOITER": 5, "RTL": 6,
                    "LAND": 9, "BRAKE": 17}
ARDUROVER_MODES = {"MANUAL": 0, "HOLD": 4, "AUTO": 10, "RTL": 11, "GUIDED": 15}


@dataclass(frozen=True)
class ModeCommand:
    """MAV_CMD_DO_SET_MODE parameters and the custom_mode the heartbeat will then show."""

    name: str
    param1: float
    param2: float
    param3: float
    custom_mode: int


def px4_custom_mode(main: int, sub: int) -> int:
    return (main << 16) | (sub << 24)


def _table(flavour: str, vehicle: str) -> dict:
    if flavour == "px4":
        return PX4_MODES
    if flavour == "ardupilot":
        return ARDUROVER_MODES if vehicle == "ugv" else ARDUCOPTER_MODES
    raise ValueError(f"unknown autopilot flavour '{flavour}' (expected px4 or ardupilot)")


def control_mode(flavour: str) -> str:
    """The mode in which a vehicle follows streamed setpoints."""
    return "OFFBOARD" if flavour == "px4" else "GUIDED"


def mode_command(flavour: str, vehicle: str, name: str) -> ModeCommand:
    """DO_SET_MODE params for a mode name ('GUIDED' and 'OFFBOARD' are accepted for both)."""
    name = name.upper()
    if name in ("OFFBOARD", "GUIDED"):
        name = control_mode(flavour)
    table = _table(flavour, vehicle)
    if name not in table:
        raise ValueError(f"{flavour} {vehicle} has no mode '{name}' "
                         f"(known: {', '.join(sorted(table))})")
    if flavour == "px4":
        main, sub = table[name]
        return ModeCommand(name, BASE_CUSTOM | BASE_ARMED, main, sub, px4_custom_mode(main, sub))
    number = table[name]
    return ModeCommand(name, BASE_CUSTOM, number, 0, number)


def mode_name(flavour: str, vehicle: str, custom_mode: int) -> str:
    """Decode a heartbeat's custom_mode; unknown values come back as 'MODE(n)'."""
    try:
        table = _table(flavour, vehicle)
    except ValueError:
        return f"MODE({custom_mode})"
    if flavour == "px4":
        for name, (main, sub) in table.items():
            if px4_custom_mode(main, sub) == custom_mode:
                return name
        main = (custom_mode >> 16) & 0xFF
        for name, (m, s) in table.items():   # PX4 sometimes reports sub 0 for a main mode
            if m == main and s == 0 and (custom_mode >> 24) == 0:
                return name
        return f"MODE({custom_mode})"
    for name, number in table.items():
        if number == custom_mode and name not in ("LOITER",):
            return name
    return f"MODE({custom_mode})"
