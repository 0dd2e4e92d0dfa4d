"""Is a (valid) plan safe to fly in this arena?  Checked by `mortar run` before any link opens.

Pure: the plan, the arena and the agent configs in, one located problem per reason out.
Unsafe means a place the plan sends a vehicle to that lies outside the arena, below the
ground or above the ceiling: every action's target (the gripping point), for a UAV also
the vehicle's own origin at that target (target minus the gripper offset, as the executive
flies it), every UAV's cruise altitude, and each vehicle's home (where it returns to).  The geofence that clamps each setpoint in
flight is another module's job; this one refuses a bad plan before anything arms.
"""

from __future__ import annotations

import math

from mavlink_iface import frames
from planner.agent_config import AgentConfig
from planner.fields import Problem
from planner.mission import Arena
from planner.plan import Plan

TOL_M = 1e-6        # plan numbers are rounded to mm; this only absorbs float noise


def _where(p: tuple[float, float, float], arena: Arena) -> str:
    """Why `p` is unsafe, or "" if it is inside the arena's box."""
    x, y, z = p
    if not (arena.x_min - TOL_M <= x <= arena.x_max + TOL_M
            and arena.y_min - TOL_M <= y <= arena.y_max + TOL_M):
        return (f"outside the arena (x {arena.x_min:g}..{arena.x_max:g}, "
                f"y {arena.y_min:g}..{arena.y_max:g})")
    if z < -TOL_M:
        return "below the ground (z < 0)"
    if z > arena.ceiling + TOL_M:
        return f"above the arena ceiling ({arena.ceiling:g} m)"
    return ""


def _fmt(p) -> str:
    return "(" + ", ".join(f"{v:.2f}" for v in p) + ")"


def plan_safety_problems(plan: Plan, arena: Arena, configs: dict[str, AgentConfig],
                         file: str = "") -> list[Problem]:
    """Every reason the plan is unsafe in `arena`, each located in the plan file."""
    out: list[Problem] = []
    for aid, entry in plan.agents.items():
        cfg = configs.get(aid)
        if cfg is not None:                   # the executive flies every vehicle home at the end
            why = _where(cfg.home, arena)
            if why:
                out.append(Problem(f"agents.{aid}", f"home of {aid} {_fmt(cfg.home)} "
                                   f"({cfg.path or 'agent config'}) is {why}", file))
        if cfg is not None and cfg.type == "uav":
            if cfg.cruise_altitude > arena.ceiling + TOL_M:
                out.append(Problem(f"agents.{aid}", f"{aid} would cruise at "
                                   f"{cfg.cruise_altitude:g} m ({cfg.path or 'agent config'}), "
                                   f"above the arena ceiling ({arena.ceiling:g} m)", file))
        for i, a in enumerate(entry["actions"]):
            path = f"agents.{aid}.actions[{i}].target"
            why = _where(a.target, arena)
            if why:
                out.append(Problem(path, f"{a.id} sends {aid} to {_fmt(a.target)}, {why}", file))
                continue
            if cfg is not None and cfg.type == "uav":
                ox, oy, oz = cfg.gripper.offset
                rx, ry = frames.rotate(ox, oy, math.radians(a.yaw_deg))
                body = (a.target[0] - rx, a.target[1] - ry, a.target[2] - oz)
                why = _where(body, arena)
                if why:
                    out.append(Problem(path, f"{a.id} puts {aid} itself at {_fmt(body)} "
                                       f"(gripper offset {list(cfg.gripper.offset)}), {why}",
                                       file))
    return out
