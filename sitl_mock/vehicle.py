"""One simulated vehicle as a MAVLink autopilot: modes and their rules (PX4 or ArduPilot
flavour), arming, commands with COMMAND_ACK, setpoints, parameters, missions, battery,
gripper, and its telemetry streams.  Driven by the Simulation thread only."""

from __future__ import annotations

import logging
import math
import time
from dataclasses import replace

from planner.agent_config import AgentConfig
from sitl_mock import fence, telemetry
from sitl_mock.faults import Faults
from sitl_mock.flavours import MAV_TYPE_GROUND_ROVER, MAV_TYPE_QUADROTOR, Flavour, Mode, flavour_for
from sitl_mock.frames import Geo, LocalFrame, vec_ned, yaw_ned
from sitl_mock.link import Endpoint, mavlink
from sitl_mock.mission_protocol import MissionItem, MissionProtocol
from sitl_mock.mission_runner import COMPLETE, MissionRunner
from sitl_mock.multicopter import Limits, Multicopter, Target
from sitl_mock.params import ParamStore, default_params
from sitl_mock.realism import Disturbances, Realism
from sitl_mock.rover import Rover
from sitl_mock.signing import VehicleSigning
from sitl_mock.streams import StreamTable
from sitl_mock.timings import Drawer, Timings

log = logging.getLogger(__name__)

# MAV_RESULT
ACCEPTED, TEMP_REJECTED, DENIED, UNSUPPORTED, FAILED = 0, 1, 2, 3, 4
# MAV_LANDED_STATE
ON_GROUND, IN_AIR, TAKEOFF, LANDING = 1, 2, 3, 4
FORCE_MAGIC = 21196
ARDU_GUIDED_TIMEOUT_S = 3.0   # ArduPilot: velocity targets expire after this (wall s)
LAND_SPEED = 0.7
AIRBORNE_Z = 0.3              # above ground: counts as having taken off
REBOOT_S = 5.0                # simulated seconds a rebooting vehicle stays silent


class Vehicle:
    """A multicopter or rover speaking MAVLink as PX4 or ArduPilot would."""

    def __init__(self, config: AgentConfig, flavour: str, clock, world, faults: Faults,
                 endpoint: Endpoint, geo: Geo, realism: Realism | None = None,
                 timings: Timings | None = None):
        self.config = config
        self.realism = r = realism if realism is not None else Realism.ideal()
        self.dist = Disturbances(r, config.system_id)
        self._disturbed = not r.is_ideal
        self.id = config.id
        self.kind = config.type
        self.system_id = config.system_id
        self.component_id = config.component_id
        self.flavour: Flavour = flavour_for(flavour, config.type)
        self.clock = clock
        self.world = world
        self.faults = faults
        self.endpoint = endpoint
        self.geo = geo
        self.home = tuple(float(v) for v in config.home)
        # a copter's local origin sits above where it rests (realism.origin_above_ground_m)
        up = r.origin_above_ground_m if config.type == "uav" else 0.0
        self.local = LocalFrame((self.home[0], self.home[1], self.home[2] + up))
        yaw0 = math.radians(config.home_yaw_deg)   # ENU, CCW from east
        self.home_yaw_ned = yaw_ned(yaw0)
        if self.kind == "uav":
            self.mav_type = MAV_TYPE_QUADROTOR
            self.dyn = Multicopter(self.home, yaw0, Limits(config.v_max * 1.25, config.vz_max * 1.25,
                                                           config.a_max * 1.5, 2.0),
                                   ground_z=self.home[2], kp=r.kp, kv=r.kv,
                                   accel_lag_s=r.accel_lag_s, gust=self.dist.gust)
        else:
            self.mav_type = MAV_TYPE_GROUND_ROVER
            self.dyn = Rover(self.home, yaw0, Limits(config.v_max * 1.1, 0.0, config.a_max * 1.5,
                                                     config.yaw_rate_max * 1.25),
                             dead_band=r.rover_dead_band_mps, speed_bias=r.rover_speed_bias_mps,
                             yaw_dead_band=r.rover_yaw_dead_band)
        self.mav = mavlink.MAVLink(endpoint, srcSystem=self.system_id,
                                   srcComponent=self.component_id)
        self.params = ParamStore(default_params(self.flavour.name, self.kind, self.system_id)
                                 + fence.fence_params(self.flavour.name), self.flavour.name)
        self.signing = VehicleSigning("off", None, self.mav)    # the Simulation sets it
        self.fence = fence.FenceMonitor(world.mission.arena)
        self.mission = MissionProtocol(self.mav, self.send, self._mission_stored, self.flavour.name,
                                       home_item=self._home_item)
        self.runner = MissionRunner(self)
        self.streams = StreamTable(clock.speedup, all_off=self.flavour.name == "ardupilot"
                                   and r.ardupilot_streams_off)
        self.boot_t0 = 0.0                        # sim time of the last boot (time_boot_ms)
        self.rebooting_until: float | None = None
        self.requests: dict[str, int] = {}        # telemetry requests received, by kind
        self.mode: Mode = self.flavour.by_name(self.flavour.initial)
        self.armed = False
        self.alive = True
        self.battery_pct = float(faults.low_battery.get(self.id, 100.0))
        self.battery_critical_pct = 7.0        # PX4 BAT_CRIT_THR default
        self.battery_emergency_pct = 5.0       # PX4 BAT_EMERGEN_THR default
        self.cells = 4 if self.kind == "uav" else 3
        self._low_warned = False
        self.gripper_state = 0
        self.timing = Drawer(timings or Timings(), world.mission.timing, self.system_id)
        self.pending_grip: list | None = None     # [grab, locate_s, cycle start, cycle_s]
        self.hold_point = self.home
        self.hold_yaw = yaw0
        self.setpoint: Target | None = None
        self.setpoint_t: float | None = None      # sim time of the last setpoint
        self.setpoint_wall: float | None = None   # wall time of the last setpoint
        self.setpoint_vel_only = False
        self.takeoff_goal: tuple[float, float, float] | None = None
        self.airborne = False
        self.armed_at = 0.0
        self.landed_at: float | None = None
        self.max_speed: float | None = None
        self.ack_drops: dict = {}
        self.mission_ack_drops = 0
        self.died_at: float | None = None
        self.last_t = 0.0
        self.errors = 0

    # --- state views ---------------------------------------------------------------------
    @property
    def position(self) -> tuple[float, float, float]:
        return self.dyn.position

    @property
    def velocity(self) -> tuple[float, float, float]:
        return self.dyn.velocity

    @property
    def yaw(self) -> float:
        """ENU yaw, radians CCW from east."""
        return self.dyn.yaw

    def reported_position(self) -> tuple[float, float, float]:
        """What the estimator says (true position + estimate error + noise), mission ENU."""
        r, d = self.realism, self.dist
        x, y, z = self.position
        if self.kind == "ugv":
            n = r.rover_position_noise_m
            return (x + d.noise(n), y + d.noise(n), z)
        e = d.estimate_error(self.last_t)
        n = r.position_noise_m
        return (x + e[0] + d.noise(n), y + e[1] + d.noise(n), z + e[2] + d.noise(n))

    def reported_velocity(self) -> tuple[float, float, float]:
        n = self.realism.velocity_noise_mps if self.kind == "uav" else 0.0
        vx, vy, vz = self.velocity
        if not n or (self.kind == "uav" and self.dyn.on_ground):
            return (vx, vy, vz)
        d = self.dist
        return (vx + d.noise(n), vy + d.noise(n), vz + d.noise(n))

    @property
    def mode_name(self) -> str:
        return self.mode.name

    @property
    def port(self) -> int:
        return self.endpoint.port

    @property
    def landed(self) -> bool:
        return self.kind == "ugv" or self.dyn.on_ground

    def ready(self) -> bool:
        return self.clock.now() >= self.faults.arm_ready_after_s

    def landed_state(self) -> int:
        if self.kind == "ugv":
            return ON_GROUND
        if self.dyn.on_ground and self.dyn.vz <= 0.05:
            if self.mode.behaviour == "takeoff" and self.armed:
                return TAKEOFF
            return ON_GROUND
        if self.mode.behaviour == "land" or (self.mode.behaviour == "rtl" and self.dyn.vz < -0.1):
            return LANDING
        if self.mode.behaviour == "takeoff":
            return TAKEOFF
        return IN_AIR

    def voltage(self) -> float:
        return self.cells * (3.5 + 0.7 * max(0.0, self.battery_pct) / 100.0)

    def current_a(self) -> float:
        if not self.armed:
            return 0.3
        return 18.0 if (self.kind == "uav" and not self.dyn.on_ground) else 3.0

    def consumed_mah(self) -> float:
        return (100.0 - self.battery_pct) / 100.0 * 5000.0

    def time_remaining_s(self) -> float:
        return max(0.0, self.battery_pct) / max(self._drain_rate(), 1e-9)

    def grip_point(self) -> tuple[float, float, float]:
        """Where the gripper (UAV) or the arm's hand (UGV) is, mission ENU."""
        x, y, z = self.position
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        if self.kind == "ugv":
            fwd, left = self.config.arm.offset if self.config.arm else (0.0, 0.0)
            up = 0.0
        else:
            fwd, left, up = self.config.gripper.offset
        return (x + fwd * c - left * s, y + fwd * s + left * c, z + up)

    # --- sending -------------------------------------------------------------------------
    def send(self, msg) -> None:
        if not self.alive or self.rebooting_until is not None:
            return
        kind = msg.get_type()
        if kind == "COMMAND_ACK" and self._drop_ack(msg.command):
            return
        if kind == "MISSION_ACK" and self.mission_ack_drops < self.faults.drop_mission_ack:
            self.mission_ack_drops += 1
            return
        self.mav.send(msg)

    def _drop_ack(self, command: int) -> bool:
        spec = self.faults.drop_command_ack
        if isinstance(spec, dict):
            limit, key = spec.get(command, 0), command
        else:
            limit, key = spec, "all"
        n = self.ack_drops.get(key, 0)
        if n < limit:
            self.ack_drops[key] = n + 1
            return True
        return False

    def status_text(self, text: str, severity: int = 6) -> None:
        self.send(self.mav.statustext_encode(severity, text[:50].encode()))

    def send_now(self, msg_id: int) -> None:
        enc = telemetry.ENCODERS.get(msg_id)
        if enc is not None:
            self.send(enc(self, self.mav))

    def send_streams(self, now_wall: float) -> None:
        if not self.alive or self.rebooting_until is not None:
            return
        for mid in self.streams.due(now_wall):
            self.send_now(mid)

    # --- receiving -----------------------------------------------------------------------
    def addressed_to_me(self, m) -> bool:
        ts = getattr(m, "target_system", 0)
        tc = getattr(m, "target_component", 0)
        return ts in (0, self.system_id) and tc in (0, self.component_id)

    def handle(self, m) -> None:
        """Process one incoming message; a message the mock cannot digest is logged, not fatal."""
        try:
            self._handle(m)
        except Exception:   # noqa: BLE001 - a bad datagram must not stop the vehicle
            self.errors += 1
            log.exception("%s: cannot handle %s", self.id, m)

    def _handle(self, m) -> None:
        if not self.alive or m.get_srcSystem() == self.system_id or \
                self.rebooting_until is not None:
            return
        if not self.addressed_to_me(m) or not self.signing.accept(m):
            return
        kind = m.get_type()
        if kind == "SETUP_SIGNING":
            text = self.signing.setup(m, self.armed)
            if text:
                self.status_text(text, 5)
        elif kind in ("COMMAND_LONG", "COMMAND_INT"):
            self._command(m)
        elif kind in ("SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT"):
            self._setpoint(m)
        elif kind == "REQUEST_DATA_STREAM":
            self.requests["data_stream"] = self.requests.get("data_stream", 0) + 1
            self.streams.set_data_stream(m.req_stream_id, m.req_message_rate,
                                         bool(m.start_stop), time.monotonic())
        elif kind.startswith("PARAM_"):
            self._param(m)
        elif kind == "MISSION_SET_CURRENT":
            self._set_current(m.seq)
        elif kind.startswith("MISSION_"):
            self.mission.handle(m)

    # --- commands ------------------------------------------------------------------------
    def _ack(self, m, result: int) -> None:
        self.send(self.mav.command_ack_encode(m.command, result, 0, 0, m.get_srcSystem(),
                                              m.get_srcComponent()))

    def _command(self, m) -> None:
        cmd = m.command
        p = [m.param1, m.param2, m.param3, m.param4]
        if m.get_type() == "COMMAND_INT":
            p += [m.x / 1e7 if m.frame in (0, 3, 5, 6, 10, 11) else m.x / 1e4,
                  m.y / 1e7 if m.frame in (0, 3, 5, 6, 10, 11) else m.y / 1e4, m.z]
        else:
            p += [m.param5, m.param6, m.param7]
        handler = _COMMANDS.get(cmd)
        if handler is None:
            self._ack(m, UNSUPPORTED)
            return
        result = handler(self, p, m)
        if result is not None:
            self._ack(m, result)

    def _cmd_arm(self, p, m) -> int:
        force = _int(p[1]) == FORCE_MAGIC
        if _num(p[0]) >= 0.5:
            return self.arm(force)
        return self.disarm(force)

    def arm(self, force: bool = False) -> int:
        if self.armed:
            return ACCEPTED
        refuse = TEMP_REJECTED if self.flavour.name == "px4" else FAILED
        if not force:
            if not self.ready():
                self.status_text("Arming denied: position estimate not ready" if self.flavour.name
                                 == "px4" else "PreArm: Need Position Estimate", 4)
                return refuse
            if self.battery_pct < self.battery_critical_pct:
                self.status_text("Arming denied: battery critically low"
                                 if self.flavour.name == "px4" else "PreArm: Battery below minimum", 4)
                return refuse
            if self.kind == "uav" and self.mode.behaviour == "land":
                self.status_text("Arming denied: not in a mode that can arm", 4)
                return refuse
        self.armed = True
        self.armed_at = self.clock.now()
        self.airborne = False
        self.landed_at = None
        self.hold_point = self.position
        self.hold_yaw = self.yaw
        self.status_text("Armed by external command" if self.flavour.name == "px4" else "Arming motors")
        self.send_now(0)
        return ACCEPTED

    def disarm(self, force: bool = False, reason: str = "Disarmed by external command") -> int:
        if not self.armed:
            return ACCEPTED
        if not force and self.kind == "uav" and not self.dyn.on_ground:
            self.status_text("Disarming denied: not landed", 4)
            return DENIED
        self.armed = False
        self.airborne = False
        self.takeoff_goal = None
        self.status_text(reason)
        self.send_now(0)
        return ACCEPTED

    def _cmd_set_mode(self, p, m) -> int:
        mode = self.flavour.decode_set_mode(_num(p[0]), _num(p[1]), _num(p[2]))
        if mode is None:
            return DENIED
        return self.request_mode(mode)

    def request_mode(self, mode: Mode) -> int:
        if mode.name == self.mode.name:
            return ACCEPTED
        if mode.behaviour == "setpoint" and self.flavour.name == "px4" and not self._stream_ok():
            self.status_text("Switching to Offboard rejected: no setpoint stream", 4)
            return TEMP_REJECTED
        if mode.behaviour == "mission" and len(self.mission.items(0)) <= self.runner.first_seq():
            self.status_text("Mission rejected: no mission" if self.flavour.name == "px4"
                             else "Mode change to AUTO failed: no mission", 4)
            return DENIED if self.flavour.name == "px4" else FAILED
        if mode.behaviour == "takeoff":
            self.takeoff_goal = None
        self.set_mode(mode)
        return ACCEPTED

    def set_mode(self, mode: Mode, reason: str | None = None) -> None:
        old = self.mode
        self.mode = mode
        self.hold_point = self.position
        self.hold_yaw = self.yaw
        if mode.behaviour == "mission" and self.runner.state == COMPLETE:
            self.runner.reset()
        if mode.behaviour == "setpoint" and self.flavour.name == "ardupilot":
            self.setpoint = None     # GUIDED starts by holding
        if reason:
            self.status_text(reason, 4)
        if old.name != mode.name:
            self.send_now(0)

    def _cmd_takeoff(self, p, m) -> int:
        if self.kind != "uav":
            return UNSUPPORTED
        if not self.armed:
            self.status_text("Takeoff denied: disarmed", 4)
            return DENIED
        x, y, z = self.position
        if self.flavour.name == "px4":
            default = self.home[2] + float(self.params.get("MIS_TAKEOFF_ALT", 2.5))
            alt = p[6]
            goal = default if math.isnan(alt) else alt - self.geo.alt
            if goal < z + 1.0:
                self.status_text("Takeoff altitude below vehicle: using MIS_TAKEOFF_ALT", 4)
                goal = max(default, z + 1.0)
            self.takeoff_goal = (x, y, goal)
            self.set_mode(self.flavour.by_name("TAKEOFF"))
            return ACCEPTED
        if self.mode.behaviour != "setpoint":
            self.status_text("Takeoff: only in GUIDED", 4)
            return FAILED
        if not self.dyn.on_ground:
            return FAILED
        alt = p[6] if not math.isnan(p[6]) else 2.5
        self.takeoff_goal = (x, y, self.home[2] + max(alt, 0.5))
        self.setpoint = Target(pos=self.takeoff_goal, yaw=self.yaw)
        self.setpoint_vel_only = False
        return ACCEPTED

    def _cmd_land(self, p, m) -> int:
        if self.flavour.land is None:
            return UNSUPPORTED
        self.set_mode(self.flavour.by_name(self.flavour.land))
        return ACCEPTED

    def _cmd_rtl(self, p, m) -> int:
        self.set_mode(self.flavour.by_name(self.flavour.rtl))
        return ACCEPTED

    def _cmd_hold(self, p, m) -> int:
        self.set_mode(self.flavour.by_name(self.flavour.hold))
        return ACCEPTED

    def _cmd_gripper(self, p, m) -> int:
        instance = _int(p[0])
        if instance not in (0, self.config.gripper.instance):
            self.status_text(f"Gripper {instance}: no such gripper", 4)
            return FAILED
        self.gripper_action(instance, _num(p[1]) >= 0.5)
        return ACCEPTED

    def gripper_action(self, instance: int, grab: bool) -> None:
        """Start a grab or release.  It acts at once unless the timings give it a cycle (the
        UGV arm) or a grab must first locate the brick below (sitl_mock/timings.py); the
        gripper state then changes when the cycle ends (grip_step)."""
        cycle = self.timing.grip_cycle(self.kind, grab)
        locate = self.timing.locate() if grab else 0.0
        if cycle > 0 or locate > 0:
            self.pending_grip = [grab, locate, None, cycle]
            return
        self.pending_grip = None
        self._grip_now(grab)

    def grip_step(self, t: float) -> None:
        """Finish a pending grab/release: the locate phase (over a pile brick for its locate
        time; nothing below: no wait, the grab closes on nothing), then the cycle."""
        pg = self.pending_grip
        if pg is None or not self.alive:
            return
        grab, locate, started, cycle = pg
        if started is None:
            over = self.world.over_for(self.id, t)
            if locate > 0 and over is not None and over < locate:
                return
            pg[2] = started = t
        if t >= started + cycle:
            self.pending_grip = None
            self._grip_now(grab)

    def _grip_now(self, grab: bool) -> None:
        t = self.clock.now()
        if grab:
            reach = self.config.arm.reach_height if (self.kind == "ugv" and self.config.arm) else None
            self.world.grab(self.id, self.grip_point(), self.yaw, t, reach_height=reach)
        else:
            reach = self.config.arm.reach_height if (self.kind == "ugv" and self.config.arm) else None
            for agent in self.world.release(self.id, t, reach_height=reach):
                self.world_changed(agent)
        self.gripper_changed()

    def gripper_changed(self) -> None:
        self.gripper_state = self.world.gripper_state(self.id)
        self.send_now(252)

    def world_changed(self, agent: str) -> None:
        """Hook the simulation replaces to notify another vehicle of a gripper change."""

    def _cmd_change_speed(self, p, m) -> int:
        if _num(p[1]) > 0:
            self.max_speed = p[1]
            self.runner.max_speed = p[1]
        return ACCEPTED

    def _cmd_set_current(self, p, m) -> int:
        return ACCEPTED if self._set_current(_int(p[0])) else DENIED

    def _set_current(self, seq: int) -> bool:
        ok = self.runner.set_current(seq)
        if ok:
            self.send_now(42)
        return ok

    def _cmd_mission_start(self, p, m) -> int:
        if len(self.mission.items(0)) <= self.runner.first_seq():
            return DENIED
        first = _int(p[0])
        if self.flavour.name == "ardupilot" and (self.mode.behaviour != "mission" or not self.armed):
            self.status_text("Mission start: arm in AUTO first", 4)
            return FAILED
        if first > 0:
            self.runner.set_current(first)
        elif self.runner.state == COMPLETE:
            self.runner.reset()
        return self.request_mode(self.flavour.by_name(self.flavour.mission))

    def _cmd_reposition(self, p, m) -> int:
        if self.kind != "uav" or math.isnan(p[4]) or math.isnan(p[5]):
            return UNSUPPORTED if self.kind != "uav" else DENIED
        x, y = self.geo.to_enu(p[4], p[5])
        z = self.position[2] if math.isnan(p[6]) else p[6] - self.geo.alt
        self.set_mode(self.flavour.by_name(self.flavour.hold))
        self.hold_point = (x, y, z)
        return ACCEPTED

    def _cmd_message_interval(self, p, m) -> int:
        self.requests["message_interval"] = self.requests.get("message_interval", 0) + 1
        return ACCEPTED if self.streams.set_interval(_int(p[0]), _num(p[1]), time.monotonic()) else DENIED

    def _cmd_reboot(self, p, m) -> int:
        """PREFLIGHT_REBOOT_SHUTDOWN p1 = 1: silent for REBOOT_S, then boots afresh (disarmed,
        initial mode, time_boot_ms from 0, stream rates as at boot)."""
        if _int(p[0]) != 1:
            return UNSUPPORTED
        if self.armed:
            return DENIED
        self._ack(m, ACCEPTED)
        self.rebooting_until = self.clock.now() + REBOOT_S
        return None

    def _boot(self, t: float) -> None:
        self.rebooting_until = None
        self.boot_t0 = t
        self.streams.reset()
        self.mode = self.flavour.by_name(self.flavour.initial)
        self.setpoint = None
        self.status_text("Vehicle rebooted")

    def _cmd_get_interval(self, p, m) -> int:
        mid = _int(p[0])
        self.send(self.mav.message_interval_encode(mid, self.streams.interval_us(mid)))
        return ACCEPTED

    def _cmd_request_message(self, p, m) -> int:
        mid = _int(p[0])
        if mid not in telemetry.ENCODERS:
            return DENIED
        self._ack(m, ACCEPTED)
        self.send_now(mid)
        return None

    # --- setpoints -----------------------------------------------------------------------
    def _setpoint(self, m) -> None:
        t = self.clock.now()
        mask = m.type_mask
        use_pos = (mask & 0b111) != 0b111
        use_vel = (mask & 0b111000) != 0b111000
        use_acc = (mask & 0b111000000) != 0b111000000
        use_yaw = not mask & 1024
        use_rate = not mask & 2048
        frame = m.coordinate_frame
        x, y, z = self.position
        yaw = self.yaw
        c, s = math.cos(yaw), math.sin(yaw)
        tgt = Target()
        if m.get_type() == "SET_POSITION_TARGET_GLOBAL_INT":
            if frame not in (0, 3, 5, 6, 10, 11):
                return
            if use_pos:
                gx, gy = self.geo.to_enu(m.lat_int / 1e7, m.lon_int / 1e7)
                gz = m.alt - self.geo.alt if frame in (0, 5) else self.home[2] + m.alt
                tgt.pos = (gx, gy, gz)
            if use_vel:
                tgt.vel = vec_ned((m.vx, m.vy, m.vz))
            if use_acc:
                tgt.acc = vec_ned((m.afx, m.afy, m.afz))
        elif frame == 1:      # LOCAL_NED, origin at home
            if use_pos:
                tgt.pos = self.local.enu(m.x, m.y, m.z)
            if use_vel:
                tgt.vel = vec_ned((m.vx, m.vy, m.vz))
            if use_acc:
                tgt.acc = vec_ned((m.afx, m.afy, m.afz))
        elif frame == 7:      # LOCAL_OFFSET_NED
            if use_pos:
                tgt.pos = (x + m.y, y + m.x, z - m.z)
            if use_vel:
                tgt.vel = vec_ned((m.vx, m.vy, m.vz))
            if use_acc:
                tgt.acc = vec_ned((m.afx, m.afy, m.afz))
        elif frame in (8, 9):  # BODY_NED / BODY_OFFSET_NED: forward-right-down
            def body(f, r, d):
                return (f * c + r * s, f * s - r * c, -d)
            if use_pos:
                dx, dy, dz = body(m.x, m.y, m.z)
                tgt.pos = (x + dx, y + dy, z + dz)
            if use_vel:
                if self.kind == "ugv":
                    tgt.body_speed = m.vx
                else:
                    tgt.vel = body(m.vx, m.vy, m.vz)
            if use_acc:
                tgt.acc = body(m.afx, m.afy, m.afz)
        else:
            return
        for name in ("pos", "vel", "acc"):          # a NaN component makes the part unusable
            value = getattr(tgt, name)
            if value is not None and not all(math.isfinite(c) for c in value):
                setattr(tgt, name, None)
        if tgt.body_speed is not None and not math.isfinite(tgt.body_speed):
            tgt.body_speed = None
        if tgt.pos is None and tgt.vel is None and tgt.acc is None and tgt.body_speed is None \
                and (use_pos or use_vel or use_acc):
            return
        if use_yaw and not math.isnan(m.yaw):
            tgt.yaw = yaw_ned(m.yaw)
        if use_rate and not math.isnan(m.yaw_rate):
            tgt.yaw_rate = -m.yaw_rate
        if self.kind == "ugv" and tgt.body_speed is not None and tgt.yaw_rate is None:
            tgt.yaw_rate = 0.0
        if self.kind == "ugv" and tgt.pos is not None:
            tgt.pos = (tgt.pos[0], tgt.pos[1], 0.0)
        if self.flavour.name == "ardupilot":
            if self.mode.behaviour != "setpoint":
                return       # ArduPilot follows targets in GUIDED only
            if self.kind == "uav" and self.dyn.on_ground and not self.airborne \
                    and self.takeoff_goal is None:
                return       # ArduCopter needs a takeoff first
        now = time.monotonic()
        self.setpoint = tgt
        self.setpoint_t = t
        self.setpoint_wall = now
        self.setpoint_vel_only = tgt.pos is None

    def _loss_timeout(self) -> float:
        return float(self.params.get("COM_OF_LOSS_T", 1.0)) if self.flavour.name == "px4" \
            else ARDU_GUIDED_TIMEOUT_S

    def _stream_ok(self) -> bool:
        """PX4: OFFBOARD needs a live setpoint stream (one within COM_OF_LOSS_T)."""
        return self.setpoint_wall is not None and \
            time.monotonic() - self.setpoint_wall <= self._loss_timeout()

    def setpoint_age(self) -> float:
        """Wall seconds since the last setpoint (the link's clock, see docs/sitl.md)."""
        return math.inf if self.setpoint_wall is None else time.monotonic() - self.setpoint_wall

    # --- params --------------------------------------------------------------------------
    def _param_value(self, k: int, p) -> None:
        self.send(self.mav.param_value_encode(p.name.encode(), self.params.wire(p), p.type,
                                              len(self.params), k))

    def _param(self, m) -> None:
        kind = m.get_type()
        if kind == "PARAM_REQUEST_LIST":
            for k in range(len(self.params)):
                self._param_value(k, self.params.lookup(index=k)[1])
        elif kind == "PARAM_REQUEST_READ":
            name = m.param_id.rstrip("\x00") if isinstance(m.param_id, str) else m.param_id
            found = self.params.lookup(name if m.param_index < 0 else None, m.param_index)
            if found:
                self._param_value(*found)
        elif kind == "PARAM_SET":
            name = m.param_id.rstrip("\x00") if isinstance(m.param_id, str) else m.param_id
            found = self.params.set(name, m.param_value, m.param_type)
            if found:
                self._param_value(*found)

    # --- missions ------------------------------------------------------------------------
    def _home_item(self) -> MissionItem:
        lat, lon, alt = self.geo.to_geo(*self.home)
        return MissionItem(0, 0, 16, 0, 1, 0, 0, 0, 0, lat, lon, alt)

    def _mission_stored(self, mission_type: int) -> None:
        if mission_type == 0:
            self.runner.reset()

    def mission_current_changed(self) -> None:
        self.send_now(42)

    def mission_item_reached(self, seq: int) -> None:
        self.send(self.mav.mission_item_reached_encode(seq))

    def mission_complete(self) -> None:
        self.send_now(42)
        if self.flavour.name == "px4":
            self.hold_point = self.position
            self.hold_yaw = self.yaw

    # --- stepping ------------------------------------------------------------------------
    def land_target(self, x: float, y: float) -> Target:
        pz = self.position[2]
        return Target(pos=(x, y, pz), vel=(0.0, 0.0, -LAND_SPEED))

    def _hold_target(self) -> Target:
        if self.kind == "ugv":
            return Target(body_speed=0.0, yaw_rate=0.0)
        return Target(pos=self.hold_point, yaw=self.hold_yaw, max_speed=self.max_speed)

    def _target(self, t: float) -> Target | None:
        b = self.mode.behaviour
        if b == "setpoint":
            if self.setpoint is None:
                return self._hold_target()
            if self.setpoint_age() > self._loss_timeout():
                if self.flavour.name == "px4":
                    self.set_mode(self.flavour.by_name(self.flavour.hold),
                                  "Offboard lost: holding position")
                    return self._hold_target()
                if self.setpoint_vel_only:      # ArduPilot: velocity targets time out
                    self.setpoint = None
                    self.hold_point, self.hold_yaw = self.position, self.yaw
                    return self._hold_target()
            return self.setpoint
        if b == "takeoff":
            if self.takeoff_goal is None:
                x, y, z = self.position
                self.takeoff_goal = (x, y, self.home[2] + float(self.params.get("MIS_TAKEOFF_ALT", 2.5)))
            if not self.armed:
                return self._hold_target()
            if self.position[2] >= self.takeoff_goal[2] - 0.1:
                self.set_mode(self.flavour.by_name(self.flavour.hold))
                self.hold_point = self.takeoff_goal
                return self._hold_target()
            return Target(pos=self.takeoff_goal, yaw=self.hold_yaw)
        if b == "land":
            return self.land_target(self.hold_point[0], self.hold_point[1])
        if b == "rtl":
            if self.kind == "ugv":
                if math.hypot(self.position[0] - self.home[0], self.position[1] - self.home[1]) < 0.3:
                    self.set_mode(self.flavour.by_name(self.flavour.hold))
                    return self._hold_target()
                return Target(pos=self.home)
            x, y, z = self.position
            if math.hypot(x - self.home[0], y - self.home[1]) > 0.3:
                return Target(pos=(self.home[0], self.home[1], max(self.hold_point[2], z)))
            return self.land_target(self.home[0], self.home[1])
        if b == "mission":
            return self.runner.step(t)
        return self._hold_target()

    def _drain_rate(self) -> float:
        if not self.armed:
            return 100.0 / 72000
        if self.kind == "uav":
            return 100.0 / 1200 if not self.dyn.on_ground else 100.0 / 7200
        return 100.0 / 3600

    def step(self, t: float, dt: float) -> None:
        self.last_t = t
        if self.alive and self.id in self.faults.die and t >= self.faults.die[self.id]:
            self.alive = False
            self.died_at = t
            self.armed = False
            for agent in self.world.kill(self.id, t) - {self.id}:
                self.world_changed(agent)
            self.gripper_state = self.world.gripper_state(self.id)
        if self.rebooting_until is not None and t >= self.rebooting_until:
            self._boot(t)
        if not self.alive:
            self.dyn.step(dt, None, False)
            return
        target = self._target(t) if self.armed else None
        if target is not None and target.pos is not None and self.kind == "uav" \
                and self._disturbed:
            # the position loop holds the *estimate* at target + hover offset
            o, e = self.dist.hover_offset(t), self.dist.estimate_error(t)
            target = replace(target, pos=tuple(p + a - b for p, a, b in zip(target.pos, o, e)))
        self.dyn.step(dt, target, self.armed)
        self.battery_pct = max(0.0, self.battery_pct
                               - self._drain_rate() * self.faults.battery_drain_x * dt)
        self._failsafes(t)
        self.fence.step(self, t)

    def _failsafes(self, t: float) -> None:
        if self.battery_pct < 20.0 and not self._low_warned:
            self._low_warned = True
            self.status_text(f"Low battery: {self.battery_pct:.0f}% remaining", 4)
        # the autopilots' low-battery failsafe: return home at the critical level (PX4
        # COM_LOW_BAT_ACT "return at critical", ArduPilot BATT_FS_CRT_ACT RTL), land where it
        # is at the emergency level
        if (self.battery_pct < self.battery_emergency_pct and self.armed and self.kind == "uav"
                and not self.dyn.on_ground and self.mode.behaviour != "land"):
            self.set_mode(self.flavour.by_name(self.flavour.land), "Battery emergency: landing")
        elif (self.battery_pct < self.battery_critical_pct and self.armed and self.kind == "uav"
                and not self.dyn.on_ground and self.mode.behaviour not in ("land", "rtl")):
            self.set_mode(self.flavour.by_name(self.flavour.rtl), "Battery critical: returning")
        if self.kind != "uav" or not self.armed:
            return
        z = self.position[2]
        if z > self.home[2] + AIRBORNE_Z and not self.dyn.on_ground:
            self.airborne = True
            self.landed_at = None
        if self.dyn.on_ground:
            if self.airborne:
                self.airborne = False
                self.landed_at = t
            if self.landed_at is not None:
                delay = float(self.params.get("COM_DISARM_LAND", 2.0)) if self.flavour.name == "px4" \
                    else (1.0 if self.mode.behaviour == "land" else 10.0)
                if t - self.landed_at >= delay:
                    self.disarm(True, "Landing detected: disarmed" if self.flavour.name == "px4"
                                else "Disarming motors")
            elif self.mode.behaviour not in ("takeoff",):
                delay = float(self.params.get("COM_DISARM_PRFLT", 10.0)) if self.flavour.name == "px4" \
                    else 10.0
                if delay > 0 and t - self.armed_at >= delay and not self._climbing():
                    self.disarm(True, "Disarmed: no takeoff after arming")

    def _climbing(self) -> bool:
        return self.dyn.vz > 0.05 or self.takeoff_goal is not None and self.mode.behaviour == "takeoff"


def _num(x: float, default: float = 0.0) -> float:
    """A command parameter with NaN ("unset") read as `default`."""
    return default if x is None or math.isnan(x) else float(x)


def _int(x: float, default: int = 0) -> int:
    x = _num(x, default)
    return int(round(x)) if math.isfinite(x) else default


def _send_then_ack(mid: int):
    """A command answered by an ACK and then one message (legacy requests)."""
    def handler(self: Vehicle, p, m):
        self._ack(m, ACCEPTED)
        self.send_now(mid)
        return None
    return handler


_COMMANDS = {
    400: Vehicle._cmd_arm,
    176: Vehicle._cmd_set_mode,
    22: Vehicle._cmd_takeoff,
    21: Vehicle._cmd_land,
    20: Vehicle._cmd_rtl,
    17: Vehicle._cmd_hold,
    211: Vehicle._cmd_gripper,
    178: Vehicle._cmd_change_speed,
    224: Vehicle._cmd_set_current,
    300: Vehicle._cmd_mission_start,
    192: Vehicle._cmd_reposition,
    511: Vehicle._cmd_message_interval,
    510: Vehicle._cmd_get_interval,
    512: Vehicle._cmd_request_message,
    246: Vehicle._cmd_reboot,
    520: _send_then_ack(148),
    410: _send_then_ack(242),
}
