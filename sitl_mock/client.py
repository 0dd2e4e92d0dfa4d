"""A minimal pymavlink ground station for tests and diagnostics of the mock: connect to one
vehicle port, wait for messages, send commands and read their COMMAND_ACK."""

from __future__ import annotations

import os
import threading
import time

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402


class Client:
    """One udpout link to a vehicle port; a receive thread keeps every message it sees."""

    def __init__(self, port: int, target_system: int, host: str = "127.0.0.1",
                 source_system: int = 255, source_component: int = 190):
        self.target_system = target_system
        self.conn = mavutil.mavlink_connection(f"udpout:{host}:{port}", source_system=source_system,
                                               source_component=source_component)
        self.mav = self.conn.mav
        self.messages: list = []
        self._cv = threading.Condition()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._rx, daemon=True)
        self._thread.start()
        self.heartbeat()

    def _rx(self) -> None:
        while not self._stop.is_set():
            try:
                m = self.conn.recv_match(blocking=True, timeout=0.05)
            except OSError:
                if self._stop.is_set():
                    return
                continue
            if m is None or m.get_type() == "BAD_DATA":
                continue
            with self._cv:
                self.messages.append(m)
                if len(self.messages) > 500000:
                    del self.messages[:250000]
                self._cv.notify_all()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
        self.conn.close()

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def heartbeat(self) -> None:
        self.mav.heartbeat_send(6, 8, 0, 0, 4)

    def mark(self) -> int:
        """Position in the message log; pass to wait(since=...) to see only newer messages."""
        with self._cv:
            return len(self.messages)

    def wait(self, kind: str | tuple[str, ...], cond=None, timeout: float = 5.0, since: int | None = None,
             system: int | None = None):
        """The first message of `kind` (from the target system) after `since` matching `cond`."""
        kinds = (kind,) if isinstance(kind, str) else kind
        system = self.target_system if system is None else system
        end = time.monotonic() + timeout
        i = self.mark() if since is None else since
        with self._cv:
            while True:
                while i < len(self.messages):
                    m = self.messages[i]
                    i += 1
                    if m.get_type() in kinds and m.get_srcSystem() == system and (cond is None or cond(m)):
                        return m
                left = end - time.monotonic()
                if left <= 0:
                    return None
                self._cv.wait(left)

    def _index_after(self, m) -> int:
        with self._cv:
            for k in range(len(self.messages) - 1, -1, -1):
                if self.messages[k] is m:
                    return k + 1
        return 0

    def all(self, kind: str, since: int = 0, system: int | None = None) -> list:
        system = self.target_system if system is None else system
        with self._cv:
            return [m for m in self.messages[since:] if m.get_type() == kind
                    and m.get_srcSystem() == system]

    def command(self, command: int, *params: float, timeout: float = 2.0, target: int | None = None,
                retries: int = 0):
        """Send COMMAND_LONG and return its COMMAND_ACK (None if none came)."""
        p = list(params) + [0.0] * (7 - len(params))
        target = self.target_system if target is None else target
        for attempt in range(retries + 1):
            since = self.mark()
            self.mav.command_long_send(target, 1, command, attempt, *p)
            ack = self.wait("COMMAND_ACK", lambda m: m.command == command, timeout, since, system=target)
            if ack is not None:
                return ack
        return None

    def result(self, command: int, *params: float, **kw) -> int | None:
        ack = self.command(command, *params, **kw)
        return None if ack is None else ack.result

    def set_mode_px4(self, main: int, sub: int = 0, **kw) -> int | None:
        return self.result(176, 129, main, sub, **kw)

    def set_mode_number(self, number: int, **kw) -> int | None:
        return self.result(176, 1, number, **kw)

    def setpoint(self, frame: int, mask: int, pos=(0.0, 0.0, 0.0), vel=(0.0, 0.0, 0.0),
                 acc=(0.0, 0.0, 0.0), yaw: float = 0.0, yaw_rate: float = 0.0) -> None:
        self.mav.set_position_target_local_ned_send(0, self.target_system, 1, frame, mask, *pos,
                                                    *vel, *acc, yaw, yaw_rate)

    # --- mission protocol (the ground station's side) -----------------------------------
    def upload_mission(self, items: list[tuple], mission_type: int = 0, timeout: float = 3.0,
                       skip_first_request: bool = False):
        """Upload items (frame, command, p1, p2, p3, p4, x, y, z) as MISSION_ITEM_INT; returns
        the MISSION_ACK (None on timeout).  x, y are already scaled integers."""
        since = self.mark()
        self.mav.mission_count_send(self.target_system, 1, len(items), mission_type)
        skipped = not skip_first_request
        end = time.monotonic() + timeout * (len(items) + 1)
        while time.monotonic() < end:
            m = self.wait(("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"), since=since,
                          timeout=timeout)
            if m is None:
                return None
            since = self._index_after(m)
            if m.get_type() == "MISSION_ACK":
                return m
            if not skipped:
                skipped = True
                continue
            frame, command, p1, p2, p3, p4, x, y, z = items[m.seq]
            self.mav.mission_item_int_send(self.target_system, 1, m.seq, frame, command,
                                           int(m.seq == 0), 1, p1, p2, p3, p4, x, y, z,
                                           mission_type)
        return None

    def download_mission(self, mission_type: int = 0, timeout: float = 2.0) -> list | None:
        since = self.mark()
        self.mav.mission_request_list_send(self.target_system, 1, mission_type)
        count = self.wait("MISSION_COUNT", since=since, timeout=timeout)
        if count is None:
            return None
        items = []
        for seq in range(count.count):
            since = self.mark()
            self.mav.mission_request_int_send(self.target_system, 1, seq, mission_type)
            it = self.wait("MISSION_ITEM_INT", lambda m, s=seq: m.seq == s, since=since,
                           timeout=timeout)
            if it is None:
                return None
            items.append(it)
        self.mav.mission_ack_send(self.target_system, 1, 0, mission_type)
        return items

    def clear_mission(self, mission_type: int = 0, timeout: float = 2.0):
        since = self.mark()
        self.mav.mission_clear_all_send(self.target_system, 1, mission_type)
        return self.wait("MISSION_ACK", since=since, timeout=timeout)
