"""The vehicles' own geofence, as PX4 (GF_ACTION) and ArduPilot (FENCE_ENABLE, FENCE_ACTION)
enforce it: the mission's arena (x/y box and ceiling, as an uploaded inclusion polygon and
a maximum altitude would be) is checked every step while armed; crossing it triggers the
configured action once per breach (the vehicle must come back inside before another breach
counts), says so in a STATUSTEXT, and is recorded in the world report."""

from __future__ import annotations

from sitl_mock.params import MAV_PARAM_TYPE_INT32, Param

# PX4 GF_ACTION: 0 none, 1 warning, 2 hold, 3 return, 4 terminate, 5 land
PX4_ACTIONS = {0: "none", 1: "warn", 2: "hold", 3: "rtl", 4: "land", 5: "land"}
# ArduPilot FENCE_ACTION: 0 report only, 1 RTL or land, 2 land, 3 SmartRTL/RTL/land,
# 4 brake or land, 5 SmartRTL or land (the mock has no SmartRTL: RTL)
ARDU_ACTIONS = {0: "warn", 1: "rtl", 2: "land", 3: "rtl", 4: "hold", 5: "rtl"}
PX4_DEFAULT_ACTION = 3          # PX4 ships 2 (hold); the mock defaults to return, like ArduPilot
ARDU_DEFAULT_ACTION = 1
WORDS = {"rtl": "returning", "land": "landing", "hold": "holding", "warn": "warning only"}


def fence_params(flavour: str) -> list[Param]:
    i = MAV_PARAM_TYPE_INT32
    if flavour == "px4":
        return [Param("GF_ACTION", PX4_DEFAULT_ACTION, i)]
    return [Param("FENCE_ENABLE", 1, i), Param("FENCE_ACTION", ARDU_DEFAULT_ACTION, i)]


def fence_action(flavour: str, params) -> str:
    """none | warn | hold | rtl | land, from the vehicle's parameters."""
    if flavour == "px4":
        return PX4_ACTIONS.get(int(params.get("GF_ACTION", PX4_DEFAULT_ACTION)), "hold")
    if int(params.get("FENCE_ENABLE", 1)) == 0:
        return "none"
    return ARDU_ACTIONS.get(int(params.get("FENCE_ACTION", ARDU_DEFAULT_ACTION)), "rtl")


def breach(arena, position) -> str:
    """What of the arena `position` (mission ENU) lies outside of; "" when inside."""
    x, y, z = position
    out = []
    if x < arena.x_min or x > arena.x_max:
        out.append(f"x {x:.2f} outside [{arena.x_min:g}, {arena.x_max:g}]")
    if y < arena.y_min or y > arena.y_max:
        out.append(f"y {y:.2f} outside [{arena.y_min:g}, {arena.y_max:g}]")
    if z > arena.ceiling:
        out.append(f"altitude {z:.2f} m above the ceiling {arena.ceiling:g} m")
    return "; ".join(out)


class FenceMonitor:
    """One vehicle's fence: `step` after each physics step."""

    def __init__(self, arena):
        self.arena = arena
        self.outside = False

    def step(self, vehicle, t: float) -> None:
        if not vehicle.alive or not vehicle.armed:
            self.outside = False
            return
        what = breach(self.arena, vehicle.position)
        if not what:
            self.outside = False
            return
        if self.outside:
            return
        self.outside = True
        action = fence_action(vehicle.flavour.name, vehicle.params)
        if action == "none":
            return
        f = vehicle.flavour
        mode = {"rtl": f.rtl, "land": f.land or f.hold, "hold": f.hold}.get(action)
        vehicle.world.fence_breaches.append({
            "vehicle": vehicle.id, "t": round(t, 2),
            "position": [round(v, 2) for v in vehicle.position], "outside": what,
            "action": action if mode is None else f"{action} ({mode})"})
        vehicle.status_text(f"Geofence breached: {WORDS[action]}", 2)
        if mode is not None and vehicle.mode.name != mode:
            vehicle.set_mode(f.by_name(mode))
