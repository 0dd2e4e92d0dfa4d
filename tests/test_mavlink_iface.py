"""mavlink_iface against a tiny fake vehicle (pymavlink on loopback UDP): command ACK retries
with incrementing confirmation, timeout then confirmation by vehicle state, IN_PROGRESS,
arming retried while not ready, mode encodings of both flavours, link loss."""

from __future__ import annotations

import os
import threading
import time

import pytest

os.environ["MAVLINK20"] = "1"

from mavlink_iface import modes  # noqa: E402
from mavlink_iface.link import Link, LinkError, mav  # noqa: E402
from pymavlink import mavutil  # noqa: E402
from sitl_mock.link import unused_udp_port  # noqa: E402

SYS = 7


class FastClock:
    """Seconds × speedup since creation (like the SITL mock's clock)."""

    def __init__(self, speedup: float = 10.0):
        self.speedup = speedup
        self.t0 = time.monotonic()

    def now(self) -> float:
        return (time.monotonic() - self.t0) * self.speedup

    def sleep(self, s: float) -> None:
        time.sleep(max(0.0, s) / self.speedup)



class FakeVehicle:
    """Heartbeats (custom_mode, armed) and a per-command answer script.

    script: command id -> list of answers per received COMMAND_LONG: an int MAV_RESULT,
    None (no ACK), or "arm-silent" (arm but send no ACK)."""

    def __init__(self, port: int, script: dict | None = None, heartbeat_hz: float = 20.0):
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=SYS,
                                               source_component=1)
        self.script = {k: list(v) for k, v in (script or {}).items()}
        self.received: list[tuple[int, int, tuple]] = []      # (command, confirmation, params)
        self.custom_mode = 0
        self.armed = False
        self.beating = True
        self.streaming = False                  # ATTITUDE at the heartbeat rate
        self.period = 1.0 / heartbeat_hz
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        next_hb = 0.0
        while not self._stop.is_set():
            now = time.monotonic()
            if (self.beating or self.streaming) and now >= next_hb \
                    and getattr(self.conn, "clients", None):
                base = 1 | (128 if self.armed else 0)
                if self.beating:
                    self.conn.mav.heartbeat_send(2, 12, base, self.custom_mode, 4, 3)
                if self.streaming:
                    self.conn.mav.attitude_send(int(now * 1000) % 2**32, 0, 0, 0, 0, 0, 0)
                next_hb = now + self.period
            msg = self.conn.recv_match(blocking=True, timeout=0.01)
            if msg is None or msg.get_type() != "COMMAND_LONG":
                continue
            params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6,
                      msg.param7)
            self.received.append((msg.command, msg.confirmation, params))
            answers = self.script.get(msg.command, [0])
            answer = answers.pop(0) if len(answers) > 1 else answers[0]
            if msg.command == mav.MAV_CMD_COMPONENT_ARM_DISARM and answer in (0, "arm-silent"):
                self.armed = params[0] > 0.5
            if msg.command == mav.MAV_CMD_DO_SET_MODE and answer == 0:
                self.custom_mode = modes.px4_custom_mode(int(params[1]), int(params[2]))
            if answer in (None, "arm-silent") or not (self.beating or self.streaming):
                continue                       # (a silent vehicle answers nothing either)
            self.conn.mav.command_ack_send(msg.command, answer, 0, 0, 255, 190)

    def commands(self, command: int) -> list[int]:
        """Confirmations of every received `command`."""
        return [c for cmd, c, _ in self.received if cmd == command]

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
        self.conn.close()


@pytest.fixture
def peer():
    made = []

    def make(script=None, heartbeat_hz=20.0):
        port = unused_udp_port()
        v = FakeVehicle(port, script, heartbeat_hz)
        link = Link("fake", f"udpout://127.0.0.1:{port}", SYS, FastClock(10.0)).open()
        made.append((v, link))
        link.connect(20.0)
        return v, link

    yield make
    for v, link in made:
        link.close()
        v.close()


ARM = mav.MAV_CMD_COMPONENT_ARM_DISARM
GRIP = mav.MAV_CMD_DO_GRIPPER


def test_ack_retries_increment_confirmation(peer):
    v, link = peer({GRIP: [None, None, 0]})
    result = link.command(GRIP, (1, 1), timeout_s=1.0, retries=3)
    assert result.status == "accepted" and result.attempts == 3
    assert v.commands(GRIP) == [0, 1, 2]


def test_no_ack_at_all_is_unknown_after_retries(peer):
    v, link = peer({GRIP: [None]})
    result = link.command(GRIP, (1, 1), timeout_s=0.5, retries=2)
    assert result.status == "unknown" and not result.ok
    assert v.commands(GRIP) == [0, 1, 2]
    assert "no answer after 3 attempt(s)" in result.describe()


def test_lost_ack_is_confirmed_by_state_not_resent(peer):
    v, link = peer({ARM: ["arm-silent"]})
    result = link.arm_tracker(True, timeout_s=1.0, retries=3)
    while (r := result.poll()) is None:
        time.sleep(0.005)
    assert r.status == "confirmed" and r.ok
    assert v.commands(ARM) == [0]            # armed once: never sent again


def test_rejection_is_not_retried(peer):
    v, link = peer({GRIP: [mav.MAV_RESULT_DENIED]})
    result = link.command(GRIP, (1, 1), timeout_s=1.0, retries=3)
    assert result.status == "rejected" and result.result == mav.MAV_RESULT_DENIED
    assert v.commands(GRIP) == [0]


def test_in_progress_extends_the_wait(peer):
    # IN_PROGRESS, then nothing for a while, then ACCEPTED on the resend
    v, link = peer({GRIP: [mav.MAV_RESULT_IN_PROGRESS, 0]})
    result = link.command(GRIP, (1, 1), timeout_s=1.0, retries=3)
    assert result.ok
    assert v.commands(GRIP)[0] == 0


def test_arm_retries_while_not_ready(peer):
    v, link = peer({ARM: [mav.MAV_RESULT_TEMPORARILY_REJECTED,
                          mav.MAV_RESULT_TEMPORARILY_REJECTED, 0]})
    result = link.arm(timeout_s=10.0, command_s=1.0, retries=1)
    assert result.ok and v.armed
    assert len(v.commands(ARM)) == 3


def test_arm_refused_for_good_raises_with_reason(peer):
    v, link = peer({ARM: [mav.MAV_RESULT_DENIED]})
    with pytest.raises(LinkError, match="arming refused"):
        link.arm(timeout_s=2.0, command_s=0.5, retries=0)


def test_set_mode_px4_sends_main_and_sub_and_confirms(peer):
    v, link = peer()
    result = link.set_mode("OFFBOARD")
    assert result.ok
    cmd, _, params = [r for r in v.received if r[0] == mav.MAV_CMD_DO_SET_MODE][-1]
    assert params[:3] == (129.0, 6.0, 0.0)
    deadline = time.monotonic() + 2
    while link.tel.custom_mode != 393216 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert link.tel.mode == "OFFBOARD"


def test_link_loss_after_three_seconds_without_heartbeat(peer):
    v, link = peer()
    assert link.alive()
    v.beating = False
    time.sleep(0.15)                         # 1.5 s of link time: not lost yet
    assert link.alive()
    time.sleep(0.25)                         # > 3 s of link time
    assert not link.alive()
    assert link.silence_s() > 3.0
    v.beating = True
    time.sleep(0.1)
    assert link.alive()


def test_telemetry_keeps_the_link_alive_when_heartbeats_go_missing(peer):
    # a lossy link drops a few heartbeats in a row; the autopilot's other messages still
    # arrive, so the vehicle is not lost
    v, link = peer()
    v.streaming = True
    time.sleep(0.1)
    v.beating = False
    time.sleep(0.45)                         # > 4 s of link time without a heartbeat
    assert link.alive() and link.silence_s() < 1.0
    v.streaming = False
    time.sleep(0.4)
    assert not link.alive() and link.silence_s() > 3.0


def test_connect_names_the_vehicle_when_nothing_answers():
    link = Link("uav9", f"udpout://127.0.0.1:{unused_udp_port()}", 9, FastClock(20.0)).open()
    try:
        with pytest.raises(LinkError, match="uav9: no heartbeat from system 9"):
            link.connect(2.0)
    finally:
        link.close()


@pytest.mark.parametrize("flavour,vehicle,name,expect", [
    ("px4", "uav", "OFFBOARD", (129, 6, 0, 393216)),
    ("px4", "uav", "HOLD", (129, 4, 3, 50593792)),
    ("px4", "uav", "LAND", (129, 4, 6, 100925440)),
    ("px4", "uav", "MISSION", (129, 4, 4, 67371008)),
    ("px4", "ugv", "GUIDED", (129, 6, 0, 393216)),
    ("ardupilot", "uav", "GUIDED", (1, 4, 0, 4)),
    ("ardupilot", "uav", "OFFBOARD", (1, 4, 0, 4)),
    ("ardupilot", "uav", "LAND", (1, 9, 0, 9)),
    ("ardupilot", "uav", "HOLD", (1, 5, 0, 5)),
    ("ardupilot", "ugv", "GUIDED", (1, 15, 0, 15)),
    ("ardupilot", "ugv", "HOLD", (1, 4, 0, 4)),
])
def test_mode_encodings(flavour, vehicle, name, expect):
    m = modes.mode_command(flavour, vehicle, name)
    assert (m.param1, m.param2, m.param3, m.custom_mode) == expect


def test_mode_names_decode_both_flavours():
    assert modes.mode_name("px4", "uav", 393216) == "OFFBOARD"
    assert modes.mode_name("px4", "uav", 100925440) == "LAND"
    assert modes.mode_name("ardupilot", "uav", 4) == "GUIDED"
    assert modes.mode_name("ardupilot", "uav", 5) == "HOLD"
    assert modes.mode_name("ardupilot", "ugv", 15) == "GUIDED"
    assert modes.mode_name("ardupilot", "uav", 99) == "MODE(99)"
    with pytest.raises(ValueError, match="has no mode 'LAND'"):
        modes.mode_command("ardupilot", "ugv", "LAND")
