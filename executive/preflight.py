"""Preflight checks of every vehicle before a plan starts: heartbeat, telemetry (every
message the executive relies on arrives: mavlink_iface.streams), position estimate, the
ground height (learned from the resting vehicle), battery, armable (pre-arm checks pass),
geofence (the vehicle and every target it will fly to inside the arena).  Each check
gives a clear reason when it fails."""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass

from mavlink_iface import frames, streams
from mavlink_iface.link import Clock, Link
from planner.agent_config import AgentConfig
from planner.plan import Action

PREARM_BIT = 1 << 28        # MAV_SYS_STATUS_PREARM_CHECK
HOME_TOL_M = 1.5            # the vehicle must stand this close to its configured home
GROUND_TOL_M = 0.5          # ... and rest this close to its local origin vertically
GROUND_SAMPLES = 5          # LOCAL_POSITION_NED samples (over GROUND_WINDOW_S) for the ground
GROUND_WINDOW_S = 1.0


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
    telemetry = check_telemetry(cfg, link, clock)
    out.append(telemetry)
    if not telemetry.ok:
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
    if cfg.type == "uav":
        ground = learn_ground(cfg, link, clock)
        out.append(ground)
        if not ground.ok:
            return out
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


def check_telemetry(cfg: AgentConfig, link: Link, clock: Clock) -> Check:
    """Every message the executive relies on arrives (the link asked for them on connect)."""
    need = streams.required(cfg.type, cfg.gripper.confirm == "gripper_state")
    seen = link.tel.received
    since = link.streams.since

    def missing() -> list[streams.Wanted]:
        return [w for w in need if w.name not in seen or (since is not None
                                                          and seen[w.name] < since)]
    _wait(clock, cfg.timeouts.connect_s, lambda: not missing())
    gone = missing()
    if not gone:
        return Check(cfg.id, "telemetry", True, f"{len(need)} messages arrive: "
                     + ", ".join(w.name for w in need))
    req = link.streams
    asked = (f"asked {req.total_rounds}x by SET_MESSAGE_INTERVAL"
             + (" and REQUEST_DATA_STREAM" if req.fallback else "")
             + (f"; answers {', '.join(f'{k} {v}' for k, v in sorted(req.acks.items()))}"
                if req.acks else "; no answer to the requests"))
    names = "; ".join(f"{w.name} ({w.why})" for w in gone)
    return Check(cfg.id, "telemetry", False,
                 f"never received {names} within {cfg.timeouts.connect_s:g} s ({asked})")


def learn_ground(cfg: AgentConfig, link: Link, clock: Clock) -> Check:
    """Where a resting UAV reports itself (LOCAL_NED z): a real autopilot's local origin is
    not at ground level (a SITL copter's sat 9 cm above it).  The median over a short
    window becomes the link's `rest_down_m`, from which the executive measures heights."""
    tel = link.tel
    if tel.armed or tel.landed_state not in (0, 1):
        link.rest_down_m = 0.0
        return Check(cfg.id, "ground", True, "not resting (armed or in the air): heights "
                     "from the configured home")
    samples: list[float] = []
    last_t = None
    start = clock.now()
    while clock.now() - start < GROUND_WINDOW_S * 3:
        if tel.position_t is not None and tel.position_t != last_t and tel.position_ned:
            last_t = tel.position_t
            samples.append(tel.position_ned[2])
        if len(samples) >= GROUND_SAMPLES and clock.now() - start >= GROUND_WINDOW_S:
            break
        clock.sleep(0.02)
    if not samples:
        return Check(cfg.id, "ground", False, "no LOCAL_POSITION_NED while resting")
    down = statistics.median(samples)
    if abs(down) > GROUND_TOL_M:
        return Check(cfg.id, "ground", False,
                     f"resting {down:+.2f} m (LOCAL_NED z) from its local origin, more than "
                     f"{GROUND_TOL_M:g} m: wrong home altitude or frame?")
    link.rest_down_m = down
    return Check(cfg.id, "ground", True, f"rests at LOCAL_NED z {down:+.3f} m "
                 f"(median of {len(samples)}): heights are measured from there")


def preflight(configs: dict[str, AgentConfig], links: dict[str, Link], clock: Clock,
              actions: dict[str, list[Action]], fence: Fence | None) -> list[Check]:
    checks = []
    for agent, cfg in configs.items():
        checks.extend(check_vehicle(cfg, links[agent], clock, actions.get(agent, []), fence))
    return checks
