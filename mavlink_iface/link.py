"""One vehicle link over pymavlink (MAVLink 2): connect by URL, GCS heartbeat, telemetry,
setpoints, and commands with COMMAND_ACK, retries and timeouts.

A receive thread per link keeps `Telemetry` fresh and collects ACKs and mission messages;
all timing (heartbeat period, timeouts) is in the seconds of the given clock.  Setpoints
are sent only when the caller sends them: the link never repeats a setpoint by itself, so
a stalled executive is seen by the vehicle's own offboard-loss failsafe.
"""

from __future__ import annotations

import collections
import threading
import time
from dataclasses import dataclass
from typing import Callable, Protocol
from urllib.parse import urlparse

import mavlink_iface  # noqa: F401  (sets MAVLINK20 before pymavlink is imported)
from mavlink_iface import modes
from mavlink_iface.streams import SET_MESSAGE_INTERVAL, StreamRequester
from mavlink_iface.telemetry import Telemetry

from pymavlink import mavutil  # noqa: E402

mav = mavutil.mavlink
if getattr(mav, "WIRE_PROTOCOL_VERSION", "2.0") != "2.0":
    raise ImportError("pymavlink was imported before MAVLINK20=1 was set: import mavlink_iface "
                      "first (or set MAVLINK20=1 in the environment)")

GCS_SYSTEM, GCS_COMPONENT = 255, 190
# type_mask bits (set = ignore): 0-2 pos, 3-5 vel, 6-8 acc, 9 force, 10 yaw, 11 yaw rate
MASK_FULL = 1 << 11                                  # pos + vel + acc + yaw (ignore yaw rate)
MASK_POSITION_YAW = 2552
MASK_BODY_VELOCITY_YAW_RATE = 1479                  # vel x/y/z + yaw rate (ignore pos, acc, yaw)
RESULT_NAMES = {0: "accepted", 1: "temporarily rejected", 2: "denied", 3: "unsupported",
                4: "failed", 5: "in progress", 6: "cancelled"}


class Clock(Protocol):
    def now(self) -> float: ...
    def sleep(self, dt: float) -> None: ...


class LinkError(Exception):
    """A vehicle cannot be reached or refused what it was asked (message names the vehicle)."""


@dataclass(frozen=True)
class CommandResult:
    command: int
    status: str            # accepted | rejected | unknown | confirmed (by vehicle state)
    result: int | None     # MAV_RESULT of the last ACK, None if none came
    attempts: int
    text: str = ""         # last STATUSTEXT from the vehicle, for error messages

    @property
    def ok(self) -> bool:
        return self.status in ("accepted", "confirmed")

    def describe(self) -> str:
        name = mav.enums["MAV_CMD"][self.command].name if self.command in mav.enums["MAV_CMD"] \
            else str(self.command)
        what = RESULT_NAMES.get(self.result, str(self.result)) if self.result is not None \
            else "no answer"
        extra = f" ({self.text})" if self.text and not self.ok else ""
        return f"{name}: {self.status}, {what} after {self.attempts} attempt(s){extra}"


def pymavlink_address(url: str) -> tuple[str, int]:
    """mortar's URL form (udpout://host:port, tcp://, serial:///dev/x?baud=N) → pymavlink's."""
    p = urlparse(url)
    if p.scheme == "serial":
        baud = 57600
        for part in p.query.split("&"):
            if part.startswith("baud="):
                baud = int(part[5:])
        return p.path or p.netloc, baud
    scheme = {"udp": "udpin", "tcpin": "tcpin"}.get(p.scheme, p.scheme)
    return f"{scheme}:{p.hostname}:{p.port}", 115200


class Link:
    """The connection to one vehicle (system_id, component 1)."""

    def __init__(self, name: str, url: str, system_id: int, clock: Clock, *,
                 flavour: str = "px4", vehicle: str = "uav", component_id: int = 1,
                 heartbeat_timeout_s: float = 3.0, heartbeat_period_s: float = 1.0,
                 loss_floor_wall_s: float = 0.0, signing=None):
        self.name = name
        self.signing = signing       # mavlink_iface.signing.LinkSigning, or None: unsigned
        self.url = url
        self.system_id = system_id
        self.component_id = component_id
        self.clock = clock
        self.flavour = flavour
        self.vehicle = vehicle
        self.heartbeat_timeout_s = heartbeat_timeout_s
        self.heartbeat_period_s = heartbeat_period_s
        # in a sped-up simulation 3 s of clock time can be a fraction of a wall second: a
        # scheduling hiccup on a loaded machine must not count as a lost link
        self.loss_floor_wall_s = loss_floor_wall_s
        self._tel = Telemetry()
        self._lock = threading.Lock()
        self._send_lock = threading.Lock()
        self._acks: dict[int, tuple[int, int, float]] = {}   # command -> (count, result, t)
        self._ack_count = 0
        self._mission: collections.deque = collections.deque(maxlen=256)
        self._mission_cv = threading.Condition(self._lock)
        self._conn = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._next_hb = 0.0
        self.sent = 0
        self.received = 0
        self.rx_cpu_s = 0.0          # CPU seconds of the receive thread so far
        self.boot_time: tuple[int, float] | None = None   # (vehicle time_boot_ms, wall) last seen
        # telemetry is asked for (mavlink_iface.streams), again after a reconnect or reboot
        self.streams = StreamRequester(vehicle, flavour, self._send_interval,
                                       self._send_data_stream)
        self.rest_down_m = 0.0       # LOCAL_NED z the vehicle reports resting on the ground

    # -- connection -------------------------------------------------------------------------
    def open(self) -> "Link":
        device, baud = pymavlink_address(self.url)
        self._conn = mavutil.mavlink_connection(device, baud=baud, source_system=GCS_SYSTEM,
                                                source_component=GCS_COMPONENT,
                                                autoreconnect=True)
        self._conn.mav.robust_parsing = True
        if self.signing is not None:
            self.signing.install(self._conn)
        self._thread = threading.Thread(target=self._rx_loop, name=f"link-{self.name}",
                                        daemon=True)
        self._thread.start()
        self.send_heartbeat()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread:
            self._thread.join(timeout=1.0)
        if self._conn is not None:
            try:
                self._conn.close()
            except OSError:
                pass
        self._conn = None

    def __enter__(self) -> "Link":
        return self.open() if self._conn is None else self

    def __exit__(self, *exc) -> None:
        self.close()

    def wait_heartbeat(self, timeout_s: float) -> bool:
        """True once a heartbeat from the vehicle arrived (within `timeout_s` clock seconds)."""
        end = self.clock.now() + timeout_s
        while self.clock.now() < end:
            if self._tel.heartbeat_t is not None:
                return True
            self.clock.sleep(0.05)
        return self._tel.heartbeat_t is not None

    def connect(self, timeout_s: float) -> None:
        """Open (if needed) and wait for the first heartbeat, or raise LinkError."""
        if self._conn is None:
            self.open()
        if not self.wait_heartbeat(timeout_s):
            raise LinkError(f"{self.name}: no heartbeat from system {self.system_id} at "
                            f"{self.url} within {timeout_s:g} s — is the vehicle on and the "
                            "link right?" + self.signing_hint())

    def signing_hint(self) -> str:
        """Why nothing arrives, if signing refused it ("" otherwise)."""
        if self.signing is None or not self.signing.refused():
            return ""
        return (f" (signing refused {self.signing.describe_refused()} message(s): the vehicle "
                "does not sign with our key — provision it with `mortar keys provision`)")

    # -- receiving --------------------------------------------------------------------------
    def _rx_loop(self) -> None:
        try:
            self._rx_until_stopped()
        finally:
            self.rx_cpu_s = time.thread_time()

    def _rx_until_stopped(self) -> None:
        while not self._stop.is_set():
            self.rx_cpu_s = time.thread_time()
            conn = self._conn
            if conn is None:
                return
            try:
                msg = conn.recv_match(blocking=True, timeout=0.05)
            except (OSError, ValueError):
                msg = None
                time.sleep(0.01)
            now = self.clock.now()
            if now >= self._next_hb:
                self.send_heartbeat()
            self.streams.tick(now, self._tel.received)
            if msg is None:
                continue
            self._handle(msg, now)
            # drain what is queued without blocking
            for _ in range(64):
                try:
                    msg = conn.recv_msg()
                except (OSError, ValueError):
                    break
                if msg is None:
                    break
                self._handle(msg, now)

    def _handle(self, msg, now: float) -> None:
        if msg.get_srcSystem() != self.system_id:
            return
        kind = msg.get_type()
        if kind == "BAD_DATA" or (self.signing is not None and not self.signing.accept(msg)):
            return
        self.received += 1
        t = self._tel
        with self._lock:
            t.received[kind] = now
            if msg.get_srcComponent() == self.component_id:
                t.heard_t = now
            if kind == "HEARTBEAT":
                if msg.get_srcComponent() != self.component_id:
                    return
                if t.heartbeat_t is None or now - t.heartbeat_t > self.heartbeat_timeout_s:
                    self.streams.restart(now, "connected" if t.heartbeat_t is None else
                                         f"heartbeat back after {now - t.heartbeat_t:.1f} s")
                t.heartbeat_t = now
                t.autopilot = msg.autopilot
                t.vehicle_type = msg.type
                t.base_mode = msg.base_mode
                t.custom_mode = msg.custom_mode
                t.armed = bool(msg.base_mode & modes.BASE_ARMED)
                t.system_status = msg.system_status
                t.mode = modes.mode_name(self.flavour, self.vehicle, msg.custom_mode)
            elif kind == "LOCAL_POSITION_NED":
                self._boot_ms(msg.time_boot_ms, now)
                t.position_t = now
                t.position_ned = (msg.x, msg.y, msg.z)
                t.velocity_ned = (msg.vx, msg.vy, msg.vz)
            elif kind == "ATTITUDE":
                self._boot_ms(msg.time_boot_ms, now)
                t.attitude_t = now
                t.yaw_ned = msg.yaw
            elif kind == "EXTENDED_SYS_STATE":
                t.landed_state = msg.landed_state
            elif kind == "SYS_STATUS":
                if msg.battery_remaining >= 0:
                    t.battery_pct = float(msg.battery_remaining)
                if msg.voltage_battery not in (0, 65535):
                    t.voltage_v = msg.voltage_battery / 1000.0
                t.sensors_present = msg.onboard_control_sensors_present
                t.sensors_health = msg.onboard_control_sensors_health
            elif kind == "BATTERY_STATUS":
                if msg.battery_remaining >= 0:
                    t.battery_pct = float(msg.battery_remaining)
            elif kind == "NAMED_VALUE_INT":
                name = msg.name.rstrip("\x00") if isinstance(msg.name, str) else msg.name
                if name == "gripper":
                    t.gripper = int(msg.value)
                    t.gripper_t = now
            elif kind == "HOME_POSITION":
                t.home_t = now
            elif kind == "STATUSTEXT":
                text = msg.text.rstrip("\x00") if isinstance(msg.text, str) else str(msg.text)
                t.status_texts.append((now, text))
                del t.status_texts[:-20]
            elif kind == "COMMAND_ACK":
                if getattr(msg, "target_system", 0) not in (0, GCS_SYSTEM):
                    return
                self._ack_count += 1
                self._acks[msg.command] = (self._ack_count, msg.result, now)
                if msg.command == SET_MESSAGE_INTERVAL:
                    self.streams.on_ack(msg.result, now)
            elif kind.startswith("MISSION_"):
                self._mission.append(msg)
                self._mission_cv.notify_all()

    def _boot_ms(self, ms: int, now: float) -> None:
        """time_boot_ms going backwards (by more than reordering explains): a reboot."""
        last = self.boot_time
        self.boot_time = (ms, time.monotonic())
        if last is not None and ms + 1000 < last[0]:
            self.streams.restart(now, f"vehicle rebooted (time_boot_ms {last[0]} -> {ms})")

    # -- state ------------------------------------------------------------------------------
    def telemetry(self) -> Telemetry:
        with self._lock:
            return self._tel.copy()

    @property
    def tel(self) -> Telemetry:
        """The live telemetry object (read without copying; fields are replaced atomically)."""
        return self._tel

    def alive(self, now: float | None = None) -> bool:
        """Connected (a heartbeat came) and the autopilot was heard — a heartbeat or any
        other message of it — within the heartbeat timeout.  Counting every message, not
        only the 1 Hz heartbeat, keeps a lossy link alive: at 20 % loss three heartbeats
        in a row go missing about once every two minutes, the 10-50 Hz telemetry never."""
        now = self.clock.now() if now is None else now
        floor = self.loss_floor_wall_s * float(getattr(self.clock, "speedup", 1.0))
        return self.silence_s(now) <= max(self.heartbeat_timeout_s, floor)

    def silence_s(self, now: float | None = None) -> float:
        """Seconds since the autopilot was last heard (inf before its first heartbeat)."""
        t = self._tel
        now = self.clock.now() if now is None else now
        if t.heartbeat_t is None:
            return float("inf")
        return now - max(t.heartbeat_t, t.heard_t or t.heartbeat_t)

    # -- sending ----------------------------------------------------------------------------
    def _send(self, msg) -> None:
        conn = self._conn
        if conn is None:
            raise LinkError(f"{self.name}: link is closed")
        with self._send_lock:
            try:
                conn.mav.send(msg)
            except OSError:
                pass           # the network is down: heartbeat loss will tell
            self.sent += 1

    def send_heartbeat(self) -> None:
        self._next_hb = self.clock.now() + self.heartbeat_period_s
        if self._conn is None:
            return
        self._send(mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID,
                                                 0, 0, mav.MAV_STATE_ACTIVE, 3))

    def _send_interval(self, msg_id: int, interval_us: float) -> None:
        if self._conn is not None:
            self.send_command_long(SET_MESSAGE_INTERVAL, (float(msg_id), float(interval_us)))

    def _send_data_stream(self, stream_id: int, rate_hz: float) -> None:
        if self._conn is not None:
            self._send(mav.MAVLink_request_data_stream_message(
                self.system_id, self.component_id, stream_id, max(1, int(round(rate_hz))), 1))

    def boot_ms(self) -> int:
        return int(self.clock.now() * 1000) & 0xFFFFFFFF

    def send_position_target(self, pos_ned, vel_ned=(0.0, 0.0, 0.0), acc_ned=(0.0, 0.0, 0.0),
                             yaw_ned: float = 0.0, type_mask: int = MASK_FULL) -> None:
        """One SET_POSITION_TARGET_LOCAL_NED in MAV_FRAME_LOCAL_NED (the vehicle's home frame)."""
        self._send(mav.MAVLink_set_position_target_local_ned_message(
            self.boot_ms(), self.system_id, self.component_id, mav.MAV_FRAME_LOCAL_NED,
            type_mask, *pos_ned, *vel_ned, *acc_ned, yaw_ned, 0.0))

    def send_body_velocity(self, forward: float, yaw_rate_ned: float) -> None:
        """Ground vehicle: forward speed and yaw rate (MAV_FRAME_BODY_NED)."""
        self._send(mav.MAVLink_set_position_target_local_ned_message(
            self.boot_ms(), self.system_id, self.component_id, mav.MAV_FRAME_BODY_NED,
            MASK_BODY_VELOCITY_YAW_RATE, 0.0, 0.0, 0.0, forward, 0.0, 0.0, 0.0, 0.0, 0.0,
            0.0, yaw_rate_ned))

    def send_command_long(self, command: int, params: tuple[float, ...],
                          confirmation: int = 0) -> None:
        p = tuple(params) + (0.0,) * (7 - len(params))
        self._send(mav.MAVLink_command_long_message(self.system_id, self.component_id, command,
                                                    confirmation, *p))

    def send_message(self, msg) -> None:
        self._send(msg)

    def last_ack(self, command: int) -> tuple[int, int, float] | None:
        with self._lock:
            return self._acks.get(command)

    def ack_counter(self) -> int:
        return self._ack_count

    # -- commands ---------------------------------------------------------------------------
    def start_command(self, command: int, params: tuple[float, ...] = (), *,
                      timeout_s: float = 1.0, retries: int = 3,
                      confirm: Callable[[Telemetry], bool] | None = None) -> "CommandTracker":
        tracker = CommandTracker(self, command, params, timeout_s, retries, confirm)
        tracker.start()
        return tracker

    def command(self, command: int, params: tuple[float, ...] = (), *, timeout_s: float = 1.0,
                retries: int = 3, confirm: Callable[[Telemetry], bool] | None = None,
                poll_s: float = 0.02) -> CommandResult:
        """Send a command and wait for its outcome (blocking, in clock time)."""
        tracker = self.start_command(command, params, timeout_s=timeout_s, retries=retries,
                                     confirm=confirm)
        while True:
            result = tracker.poll()
            if result is not None:
                return result
            self.clock.sleep(poll_s)

    def mode_tracker(self, name: str, timeout_s: float = 1.0, retries: int = 3
                     ) -> "CommandTracker":
        m = modes.mode_command(self.flavour, self.vehicle, name)
        return self.start_command(mav.MAV_CMD_DO_SET_MODE, (m.param1, m.param2, m.param3),
                                  timeout_s=timeout_s, retries=retries,
                                  confirm=lambda t, cm=m.custom_mode: t.custom_mode == cm)

    def arm_tracker(self, arm: bool = True, timeout_s: float = 1.0, retries: int = 3,
                    force: bool = False) -> "CommandTracker":
        return self.start_command(mav.MAV_CMD_COMPONENT_ARM_DISARM,
                                  (1.0 if arm else 0.0, 21196.0 if force else 0.0),
                                  timeout_s=timeout_s, retries=retries,
                                  confirm=lambda t, a=arm: t.armed == a)

    def takeoff_tracker(self, altitude_m: float, timeout_s: float = 1.0, retries: int = 3
                        ) -> "CommandTracker":
        # not idempotent in general: a lost ACK is confirmed by the vehicle leaving the ground
        return self.start_command(mav.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, float("nan"), float("nan"),
                                                            float("nan"), altitude_m),
                                  timeout_s=timeout_s, retries=retries,
                                  confirm=lambda t: t.landed_state in (2, 3))

    def gripper_tracker(self, grab: bool, instance: int = 1, timeout_s: float = 1.0,
                        retries: int = 3) -> "CommandTracker":
        def confirm(t: Telemetry, g=grab) -> bool:
            return t.gripper is not None and ((t.gripper != 0) if g else (t.gripper == 0))
        return self.start_command(mav.MAV_CMD_DO_GRIPPER, (instance, 1.0 if grab else 0.0),
                                  timeout_s=timeout_s, retries=retries, confirm=confirm)

    def set_mode(self, name: str, timeout_s: float = 1.0, retries: int = 3) -> CommandResult:
        return _block(self, self.mode_tracker(name, timeout_s, retries))

    def arm(self, timeout_s: float = 30.0, command_s: float = 1.0, retries: int = 3,
            ) -> CommandResult:
        """Arm, retrying while the vehicle says it is not ready, for up to `timeout_s`."""
        end = self.clock.now() + timeout_s
        while True:
            result = _block(self, self.arm_tracker(True, command_s, retries))
            if result.ok or self.clock.now() >= end or result.status == "unknown":
                if not result.ok:
                    raise LinkError(f"{self.name}: arming refused — {result.describe()}")
                return result
            self.clock.sleep(min(1.0, max(0.0, end - self.clock.now())))

    def disarm(self, timeout_s: float = 1.0, retries: int = 3) -> CommandResult:
        return _block(self, self.arm_tracker(False, timeout_s, retries))

    def takeoff(self, altitude_m: float, timeout_s: float = 1.0, retries: int = 3
                ) -> CommandResult:
        return _block(self, self.takeoff_tracker(altitude_m, timeout_s, retries))

    def land(self, timeout_s: float = 1.0, retries: int = 3) -> CommandResult:
        return self.set_mode("LAND", timeout_s, retries)

    def hold(self, timeout_s: float = 1.0, retries: int = 3) -> CommandResult:
        return self.set_mode("HOLD", timeout_s, retries)

    def gripper(self, grab: bool, instance: int = 1, timeout_s: float = 1.0, retries: int = 3
                ) -> CommandResult:
        return _block(self, self.gripper_tracker(grab, instance, timeout_s, retries))

    # -- mission messages (used by mavlink_iface.mission) ----------------------------------
    def next_mission_message(self, types: tuple[str, ...], timeout_s: float):
        """The next queued MISSION_* message of one of `types` within `timeout_s` (or None)."""
        end = self.clock.now() + timeout_s
        while True:
            with self._lock:
                while self._mission:
                    msg = self._mission.popleft()
                    if msg.get_type() in types:
                        return msg
            if self.clock.now() >= end:
                return None
            self.clock.sleep(0.01)

    def clear_mission_messages(self) -> None:
        with self._lock:
            self._mission.clear()


def _block(link: Link, tracker: "CommandTracker") -> CommandResult:
    while True:
        result = tracker.poll()
        if result is not None:
            return result
        link.clock.sleep(0.02)


class CommandTracker:
    """One COMMAND_LONG in flight, polled without blocking (so setpoints keep streaming).

    Sends with confirmation 0; each resend after `timeout_s` without an ACK increments
    the confirmation.  Before a resend the vehicle state is asked (`confirm`): a lost ACK
    for a command that did take effect is reported as 'confirmed', not sent again.
    IN_PROGRESS extends the wait.  Out of retries without an ACK: 'unknown'.
    """

    def __init__(self, link: Link, command: int, params, timeout_s: float, retries: int,
                 confirm: Callable[[Telemetry], bool] | None):
        self.link = link
        self.command = command
        self.params = tuple(params)
        self.timeout_s = timeout_s
        self.retries = retries
        self.confirm = confirm
        self.attempts = 0
        self.deadline = 0.0
        self.result: CommandResult | None = None
        self._seen = 0
        self._texts_before = len(link.tel.status_texts)
        self._t_start = link.clock.now()

    def start(self) -> None:
        self._send()

    def _send(self) -> None:
        last = self.link.last_ack(self.command)
        self._seen = last[0] if last else 0
        self.link.send_command_long(self.command, self.params, confirmation=self.attempts)
        self.attempts += 1
        self.deadline = self.link.clock.now() + self.timeout_s

    def _finish(self, status: str, result: int | None) -> CommandResult:
        texts = [txt for t, txt in list(self.link.tel.status_texts) if t >= self._t_start]
        self.result = CommandResult(self.command, status, result, self.attempts,
                                    texts[-1] if texts else "")
        return self.result

    def poll(self) -> CommandResult | None:
        if self.result is not None:
            return self.result
        last = self.link.last_ack(self.command)
        if last and last[0] > self._seen:
            self._seen = last[0]
            code = last[1]
            if code == mav.MAV_RESULT_IN_PROGRESS:
                self.deadline = self.link.clock.now() + self.timeout_s
            elif code == mav.MAV_RESULT_ACCEPTED:
                return self._finish("accepted", code)
            else:
                return self._finish("rejected", code)
        if self.link.clock.now() < self.deadline:
            return None
        if self.confirm is not None and self.confirm(self.link.tel):
            return self._finish("confirmed", None)
        if self.attempts > self.retries:
            return self._finish("unknown", None)
        self._send()
        return None
