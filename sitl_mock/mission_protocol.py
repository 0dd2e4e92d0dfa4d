"""The vehicle side of the MAVLink mission protocol: upload (the vehicle requests each item,
re-requests on timeout, ACKs at the end), download (answers requests), clear, for every
mission type.  Timeouts count in wall-clock seconds: the link is real even when the
simulated clock runs fast."""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Callable

from sitl_mock.frames import GLOBAL_FRAMES

MAV_MISSION_ACCEPTED = 0
MAV_MISSION_ERROR = 1
MAV_MISSION_NO_SPACE = 4
MAV_MISSION_INVALID_SEQUENCE = 13
MAV_MISSION_OPERATION_CANCELLED = 15
MAX_ITEMS = 1000


@dataclass(frozen=True)
class MissionItem:
    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: float  # degrees in global frames, metres in local frames, raw in MAV_FRAME_MISSION
    y: float
    z: float
    mission_type: int = 0


def item_from_msg(m, seq: int | None = None) -> MissionItem:
    """From MISSION_ITEM_INT or (legacy) MISSION_ITEM."""
    if m.get_type() == "MISSION_ITEM_INT":
        if m.frame in GLOBAL_FRAMES:
            x, y = m.x / 1e7, m.y / 1e7
        elif m.frame == 2:
            x, y = float(m.x), float(m.y)
        else:
            x, y = m.x / 1e4, m.y / 1e4
    else:
        x, y = float(m.x), float(m.y)
    return MissionItem(m.seq if seq is None else seq, m.frame, m.command, m.current,
                       m.autocontinue, m.param1, m.param2, m.param3, m.param4, x, y, m.z,
                       getattr(m, "mission_type", 0))


def int_xy(item: MissionItem) -> tuple[int, int]:
    if item.frame in GLOBAL_FRAMES:
        return round(item.x * 1e7), round(item.y * 1e7)
    if item.frame == 2:
        return round(item.x), round(item.y)
    return round(item.x * 1e4), round(item.y * 1e4)


@dataclass
class _Upload:
    peer: tuple[int, int]
    mission_type: int
    count: int
    items: list
    deadline: float
    retries: int = 0


class MissionProtocol:
    """Stores the missions of one vehicle and runs transfers with its clients.

    send(msg) sends a message built with `mav`; on_stored(mission_type) is called when an
    upload or clear changed a stored list; home_item() gives ArduPilot's item 0."""

    def __init__(self, mav, send: Callable, on_stored: Callable[[int], None],
                 flavour: str, home_item: Callable[[], MissionItem] | None = None,
                 timeout_s: float = 1.5, retries: int = 5):
        self.mav = mav
        self.send = send
        self.on_stored = on_stored
        self.flavour = flavour
        self.home_item = home_item
        self.timeout_s = timeout_s
        self.retries = retries
        self.stored: dict[int, list[MissionItem]] = {}
        self.upload: _Upload | None = None
        self.last_upload: tuple[tuple[int, int], int, int] | None = None  # peer, type, count
        self.uploads_completed = 0

    def items(self, mission_type: int = 0) -> list[MissionItem]:
        items = list(self.stored.get(mission_type, []))
        if self.flavour == "ardupilot" and mission_type == 0 and self.home_item:
            home = self.home_item()
            items = [home] + items[1:] if items else [home]
        return items

    # --- incoming -------------------------------------------------------------------
    def handle(self, m) -> bool:
        kind = m.get_type()
        peer = (m.get_srcSystem(), m.get_srcComponent())
        mtype = getattr(m, "mission_type", 0)
        if kind == "MISSION_COUNT":
            self._start_upload(peer, mtype, m.count)
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            self._item(peer, m)
        elif kind == "MISSION_REQUEST_LIST":
            self.send(self.mav.mission_count_encode(peer[0], peer[1], len(self.items(mtype)),
                                                    mtype))
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            if self.upload is None:
                self._send_item(peer, mtype, m.seq, legacy=kind == "MISSION_REQUEST")
        elif kind == "MISSION_CLEAR_ALL":
            types = [0, 1, 2] if mtype == 255 else [mtype]
            self.upload = None
            for t in types:
                self.stored.pop(t, None)
                self.on_stored(t)
            self._ack(peer, MAV_MISSION_ACCEPTED, mtype)
        elif kind == "MISSION_ACK":
            pass  # end of a download: nothing to keep
        else:
            return False
        return True

    def _start_upload(self, peer, mtype: int, count: int) -> None:
        if count > MAX_ITEMS:
            self._ack(peer, MAV_MISSION_NO_SPACE, mtype)
            return
        if count == 0:
            self.upload = None
            self.stored.pop(mtype, None)
            self.on_stored(mtype)
            self.last_upload = (peer, mtype, 0)
            self._ack(peer, MAV_MISSION_ACCEPTED, mtype)
            return
        self.upload = _Upload(peer, mtype, count, [], time.monotonic() + self.timeout_s)
        self._request(0)

    def _item(self, peer, m) -> None:
        mtype = getattr(m, "mission_type", 0)
        up = self.upload
        if up is None or up.peer != peer or up.mission_type != mtype:
            last = self.last_upload
            if last and last[0] == peer and last[1] == mtype and m.seq == last[2] - 1:
                self._ack(peer, MAV_MISSION_ACCEPTED, mtype)  # our ACK was lost: say it again
            return
        expected = len(up.items)
        if m.seq != expected:
            if m.seq > expected:
                self._request(expected)
            return
        up.items.append(item_from_msg(m))
        up.retries = 0
        if len(up.items) < up.count:
            self._request(len(up.items))
            return
        items = up.items
        if self.flavour == "ardupilot" and mtype == 0 and self.home_item:
            items = [self.home_item()] + items[1:]
        self.stored[mtype] = [replace(it, seq=k) for k, it in enumerate(items)]
        self.upload = None
        self.last_upload = (peer, mtype, up.count)
        self.uploads_completed += 1
        self.on_stored(mtype)
        self._ack(peer, MAV_MISSION_ACCEPTED, mtype)

    # --- outgoing -------------------------------------------------------------------
    def _request(self, seq: int) -> None:
        up = self.upload
        up.deadline = time.monotonic() + self.timeout_s
        self.send(self.mav.mission_request_int_encode(up.peer[0], up.peer[1], seq,
                                                      up.mission_type))

    def _ack(self, peer, result: int, mtype: int) -> None:
        self.send(self.mav.mission_ack_encode(peer[0], peer[1], result, mtype))

    def _send_item(self, peer, mtype: int, seq: int, legacy: bool) -> None:
        items = self.items(mtype)
        if not 0 <= seq < len(items):
            self._ack(peer, MAV_MISSION_INVALID_SEQUENCE, mtype)
            return
        it = items[seq]
        if legacy:
            msg = self.mav.mission_item_encode(peer[0], peer[1], seq, it.frame, it.command,
                                               it.current, it.autocontinue, it.param1,
                                               it.param2, it.param3, it.param4, it.x, it.y,
                                               it.z, mtype)
        else:
            x, y = int_xy(it)
            msg = self.mav.mission_item_int_encode(peer[0], peer[1], seq, it.frame, it.command,
                                                   it.current, it.autocontinue, it.param1,
                                                   it.param2, it.param3, it.param4, x, y, it.z,
                                                   mtype)
        self.send(msg)

    def poll(self) -> None:
        """Re-request an overdue item; give up after the retries."""
        up = self.upload
        if up is None or time.monotonic() < up.deadline:
            return
        if up.retries >= self.retries:
            self.upload = None
            self._ack(up.peer, MAV_MISSION_OPERATION_CANCELLED, up.mission_type)
            return
        up.retries += 1
        self._request(len(up.items))
