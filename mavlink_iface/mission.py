"""The GCS side of the MAVLink mission protocol: upload with the protocol's retries, then
verify by downloading the list back and comparing it item by item.

Items go as MISSION_ITEM_INT (the vehicle requests each one with MISSION_REQUEST_INT);
a missing request or ACK within `item_timeout_s` resends the last message, at most
`retries` times in a row.  Timeouts are in the link clock's seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mavlink_iface.link import Link, LinkError, mav

GLOBAL_FRAMES = (0, 3, 5, 6, 10, 11)   # lat/lon in degE7 on the wire
ACCEPTED = 0


@dataclass(frozen=True)
class MissionItem:
    command: int
    frame: int = 6                        # MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    params: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    x: float = 0.0                        # lat (deg) or local x (m)
    y: float = 0.0
    z: float = 0.0
    autocontinue: int = 1


def _wire_xy(item: MissionItem) -> tuple[int, int]:
    if item.frame in GLOBAL_FRAMES:
        return round(item.x * 1e7), round(item.y * 1e7)
    if item.frame == 2:                   # MAV_FRAME_MISSION: raw
        return round(item.x), round(item.y)
    return round(item.x * 1e4), round(item.y * 1e4)


def _from_wire(m) -> MissionItem:
    if m.frame in GLOBAL_FRAMES:
        x, y = m.x / 1e7, m.y / 1e7
    elif m.frame == 2:
        x, y = float(m.x), float(m.y)
    else:
        x, y = m.x / 1e4, m.y / 1e4
    return MissionItem(m.command, m.frame, (m.param1, m.param2, m.param3, m.param4), x, y,
                       m.z, m.autocontinue)


def same_item(a: MissionItem, b: MissionItem) -> bool:
    """Equal as far as the wire encoding preserves them."""
    def close(u: float, v: float) -> bool:
        return (math.isnan(u) and math.isnan(v)) or abs(u - v) <= 1e-4 * max(1.0, abs(u))
    return (a.command == b.command and a.frame == b.frame and _wire_xy(a) == _wire_xy(b)
            and close(a.z, b.z) and all(close(p, q) for p, q in zip(a.params, b.params)))


def _item_msg(link: Link, seq: int, item: MissionItem, mission_type: int):
    x, y = _wire_xy(item)
    return mav.MAVLink_mission_item_int_message(
        link.system_id, link.component_id, seq, item.frame, item.command, int(seq == 0),
        item.autocontinue, *item.params, x, y, item.z, mission_type)


def upload(link: Link, items: list[MissionItem], mission_type: int = 0,
           item_timeout_s: float = 1.5, retries: int = 5) -> None:
    """Upload `items`; raises LinkError naming the vehicle when the transfer fails."""
    link.clear_mission_messages()
    count_msg = mav.MAVLink_mission_count_message(link.system_id, link.component_id,
                                                  len(items), mission_type)
    last = count_msg
    link.send_message(last)
    misses = 0
    while True:
        msg = link.next_mission_message(("MISSION_REQUEST_INT", "MISSION_REQUEST",
                                         "MISSION_ACK"), item_timeout_s)
        if msg is None:
            misses += 1
            if misses > retries:
                raise LinkError(f"{link.name}: mission upload timed out ({retries} retries)")
            link.send_message(last)
            continue
        if getattr(msg, "mission_type", 0) != mission_type:
            continue
        misses = 0
        if msg.get_type() == "MISSION_ACK":
            if msg.type == ACCEPTED:
                return
            raise LinkError(f"{link.name}: mission upload refused, MAV_MISSION_RESULT "
                            f"{msg.type}")
        if not 0 <= msg.seq < len(items):
            raise LinkError(f"{link.name}: vehicle asked for mission item {msg.seq} of "
                            f"{len(items)}")
        last = _item_msg(link, msg.seq, items[msg.seq], mission_type)
        link.send_message(last)


def download(link: Link, mission_type: int = 0, item_timeout_s: float = 1.5,
             retries: int = 5) -> list[MissionItem]:
    """Download the vehicle's list (requesting each item, retrying each request)."""
    link.clear_mission_messages()

    def ask(request, want: str):
        for _ in range(retries + 1):
            link.send_message(request)
            msg = link.next_mission_message((want,), item_timeout_s)
            while msg is not None and getattr(msg, "mission_type", 0) != mission_type:
                msg = link.next_mission_message((want,), item_timeout_s)
            if msg is not None:
                return msg
        raise LinkError(f"{link.name}: mission download timed out waiting for {want}")

    count = ask(mav.MAVLink_mission_request_list_message(link.system_id, link.component_id,
                                                         mission_type), "MISSION_COUNT").count
    out = []
    for seq in range(count):
        req = mav.MAVLink_mission_request_int_message(link.system_id, link.component_id, seq,
                                                      mission_type)
        msg = ask(req, "MISSION_ITEM_INT")
        while msg.seq != seq:
            msg = ask(req, "MISSION_ITEM_INT")
        out.append(_from_wire(msg))
    link.send_message(mav.MAVLink_mission_ack_message(link.system_id, link.component_id,
                                                      ACCEPTED, mission_type))
    return out


def upload_verified(link: Link, items: list[MissionItem], mission_type: int = 0,
                    item_timeout_s: float = 1.5, retries: int = 5,
                    skip_first: bool | None = None) -> None:
    """Upload, download and compare; ArduPilot's item 0 (home) is not compared."""
    upload(link, items, mission_type, item_timeout_s, retries)
    back = download(link, mission_type, item_timeout_s, retries)
    if len(back) != len(items):
        raise LinkError(f"{link.name}: mission verify failed: {len(back)} items stored, "
                        f"{len(items)} sent")
    skip = (link.flavour == "ardupilot" and mission_type == 0) if skip_first is None \
        else skip_first
    for k, (a, b) in enumerate(zip(items, back)):
        if k == 0 and skip:
            continue
        if not same_item(a, b):
            raise LinkError(f"{link.name}: mission verify failed at item {k}: sent {a}, "
                            f"stored {b}")
