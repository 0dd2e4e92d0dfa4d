"""Preflight checks of every vehicle before a plan starts: heartbeat, position estimate,
battery, armable (pre-arm checks pass), geofence (the vehicle and every target it will
fly to inside the arena).  Each check gives a clear reason when it fails."""

from __future__ import annotations

import math
from dataclasses import dataclass

from mavlink_iface import frames
from mavlink_iface.link import Clock, Link
from planner.agent_config import AgentConfig
from planner.plan import Action

PREARM_BIT = 1 << 28        # MAV_SYS_STATUS_PREARM_CHECK
HOME_TOL_M = 1.5            # the vehicle must stand this close to its configured home


@dataclass(frozen=True)
class Check:
    agent: str
    name: str
    ok: bool
    detail: str

    def line(self) -> str:
        return f"{self.agent}: {self.name} {'ok' if self.ok else 'FAILED'} — {self.detail}"


@dataclass(frozen=True)
class Fence:
    x_min: float
    x_max: float
    y_min: float
    y_max: float
    ceiling: float

    def contains(self, p) -> bool:
        return (self.x_min <= p[0] <= self.x_max and self.y_min <= p[1] <= self.y_max
                and p[2] <= self.ceiling)


def _wait(clock: Clock, timeout_s: float, cond) -> bool:
    end = clock.now() + timeout_s
    while not cond():
        if clock.now() >= end:
            return False
        clock.sleep(0.05)
    return True


def check_vehicle(cfg: AgentConfig, link: Link, clock: Clock, actions: list[Action],
                  fence: Fence | None) -> list[Check]:
    """All checks of one vehicle; stops at the first that makes the rest meaningless."""
    out: list[Check] = []
    t = cfg.timeouts
    if not link.wait_heartbeat(t.connect_s):
        out.append(Check(cfg.id, "heartbeat", False,
                         f"no heartbeat from system {cfg.system_id} at {cfg.url} within "
                         f"{t.connect_s:g} s: is the vehicle on and the link right?"
                         + link.signing_hint()))
        return out
    tel = link.tel
    out.append(Check(cfg.id, "heartbeat", True, f"system {cfg.system_id}, mode {tel.mode}"))
    if tel.autopilot is not None:
        want = 12 if cfg.autopilot == "px4" else 3
        if tel.autopilot != want:
            out.append(Check(cfg.id, "autopilot", False,
                             f"config says {cfg.autopilot} but the vehicle reports autopilot "
                             f"{tel.autopilot}"))
            return out
    if not _wait(clock, t.connect_s, lambda: link.tel.position_ned is not None):
        out.append(Check(cfg.id, "position", False, "no position estimate (LOCAL_POSITION_NED)"))
        return out
    pos = frames.ned_to_enu(link.tel.position_ned, cfg.home)
    off = math.hypot(pos[0] - cfg.home[0], pos[1] - cfg.home[1])
    out.append(Check(cfg.id, "position", off <= HOME_TOL_M,
                     f"at ({pos[0]:.2f}, {pos[1]:.2f}, {pos[2]:.2f}), {off:.2f} m from its "
                     f"configured home" + ("" if off <= HOME_TOL_M else
                                          f" (more than {HOME_TOL_M:g} m: wrong home or frame?)")))
    _wait(clock, 3.0, lambda: link.tel.battery_pct is not None)
    bat = link.tel.battery_pct
    if bat is None:
        out.append(Check(cfg.id, "battery", False, "the vehicle reports no battery level"))
    else:
        out.append(Check(cfg.id, "battery", bat >= cfg.battery_min_pct,
                         f"{bat:.0f} % (minimum {cfg.battery_min_pct:g} %)"))
    if actions:
        ready = _wait(clock, t.arm_s, lambda: (link.tel.sensors_present & PREARM_BIT) == 0
                      or bool(link.tel.sensors_health & PREARM_BIT))
        out.append(Check(cfg.id, "armable", ready,
                         "pre-arm checks pass" if ready else
                         f"pre-arm checks still failing after {t.arm_s:g} s"
                         + (f" ({link.tel.last_text()})" if link.tel.last_text() else "")))
    if fence is not None:
        outside = [a.id for a in actions if not fence.contains(a.target)]
        if not fence.contains(pos):
            outside.insert(0, "the vehicle itself")
        hi = cfg.cruise_altitude
        if cfg.type == "uav" and hi > fence.ceiling:
            outside.append(f"cruise altitude {hi:g} m above the ceiling {fence.ceiling:g} m")
        out.append(Check(cfg.id, "geofence", not outside,
                         "inside the arena" if not outside else
                         "outside the arena: " + ", ".join(outside[:5])))
    return out


def preflight(configs: dict[str, AgentConfig], links: dict[str, Link], clock: Clock,
              actions: dict[str, list[Action]], fence: Fence | None) -> list[Check]:
    checks = []
    for agent, cfg in configs.items():
        checks.extend(check_vehicle(cfg, links[agent], clock, actions.get(agent, []), fence))
    return checks
