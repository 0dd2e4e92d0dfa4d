"""Vehicle parameters and their wire encoding (PX4 packs INT32 bit for bit into the float
field; ArduPilot casts the integer to float)."""

from __future__ import annotations

import struct
from dataclasses import dataclass

MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9


@dataclass
class Param:
    name: str
    value: float | int
    type: int  # MAV_PARAM_TYPE_*


def encode_value(value: float | int, ptype: int, flavour: str) -> float:
    """The float that goes into PARAM_VALUE.param_value."""
    if ptype == MAV_PARAM_TYPE_REAL32:
        return float(value)
    if flavour == "px4":
        return struct.unpack("<f", struct.pack("<i", int(value)))[0]
    return float(int(value))


def decode_value(raw: float, ptype: int, flavour: str) -> float | int:
    """The value a PARAM_SET carries in its float field."""
    if ptype == MAV_PARAM_TYPE_REAL32:
        return float(raw)
    if flavour == "px4":
        return struct.unpack("<i", struct.pack("<f", raw))[0]
    return int(round(raw))


def default_params(flavour: str, vehicle_type: str, system_id: int) -> list[Param]:
    f, i = MAV_PARAM_TYPE_REAL32, MAV_PARAM_TYPE_INT32
    if flavour == "px4":
        items = [("MAV_SYS_ID", system_id, i), ("MAV_TYPE", 2 if vehicle_type == "uav" else 10, i),
                 ("SYS_AUTOSTART", 4001 if vehicle_type == "uav" else 50000, i),
                 ("COM_OF_LOSS_T", 1.0, f), ("COM_OBL_RC_ACT", 5, i), ("COM_DISARM_LAND", 2.0, f), ("COM_DISARM_PRFLT", 10.0, f),
                 ("COM_RCL_EXCEPT", 4, i), ("NAV_RCL_ACT", 0, i), ("NAV_DLL_ACT", 0, i),
                 ("MIS_TAKEOFF_ALT", 2.5, f), ("MPC_XY_VEL_MAX", 12.0, f),
                 ("MPC_Z_VEL_MAX_UP", 3.0, f), ("MPC_LAND_SPEED", 0.7, f),
                 ("BAT1_N_CELLS", 4, i), ("BAT_CRIT_THR", 0.07, f), ("SYS_HITL", 0, i),
                 ("GRIPPER_ENABLE", 1, i)]
    else:
        items = [("SYSID_THISMAV", system_id, i), ("FRAME_CLASS", 1 if vehicle_type == "uav" else 1, i),
                 ("ARMING_CHECK", 1, i), ("WPNAV_SPEED", 500.0, f), ("LAND_SPEED", 50.0, f),
                 ("RTL_ALT", 1500.0, f), ("GRIP_ENABLE", 1, i), ("BATT_LOW_VOLT", 14.0, f),
                 ("GUID_TIMEOUT", 3.0, f)]
    return [Param(n, v, t) for n, v, t in items]


class ParamStore:
    """Ordered parameters of one vehicle."""

    def __init__(self, params: list[Param], flavour: str):
        self.flavour = flavour
        self._list = list(params)
        self._index = {p.name: k for k, p in enumerate(self._list)}

    def __len__(self) -> int:
        return len(self._list)

    def get(self, name: str, default=None):
        k = self._index.get(name)
        return default if k is None else self._list[k].value

    def lookup(self, name: str | None = None, index: int = -1) -> tuple[int, Param] | None:
        if name:
            k = self._index.get(name)
        else:
            k = index if 0 <= index < len(self._list) else None
        return None if k is None else (k, self._list[k])

    def set(self, name: str, raw: float, ptype: int) -> tuple[int, Param] | None:
        """Apply a PARAM_SET; unknown names are ignored (None), as autopilots do."""
        found = self.lookup(name)
        if found is None:
            return None
        k, p = found
        p.value = decode_value(raw, p.type, self.flavour)
        return k, p

    def wire(self, p: Param) -> float:
        return encode_value(p.value, p.type, self.flavour)
