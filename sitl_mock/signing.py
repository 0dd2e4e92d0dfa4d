"""MAVLink 2 signing in the simulated vehicles, as PX4 (1.17+) and ArduPilot do it.

A vehicle without a key accepts everything and signs nothing.  Once it holds a key
(preloaded — the key file on the SD card — or installed with SETUP_SIGNING) it signs
everything it sends and, in mode `required`, refuses every incoming message that is
unsigned (RADIO_STATUS excepted, as the spec says), wrongly signed, or a replay (a
timestamp not newer than the last one of its (system, component, link id) stream, or a
new stream more than a minute behind the vehicle's own timestamp).  A refused message has
no effect and gets no answer.  Mode `permissive` accepts unsigned messages but still
refuses wrong signatures and replays; mode `off` is a vehicle without signing support
(SETUP_SIGNING ignored).  Changing or clearing a key needs a message signed with the
current key, and is refused while armed.  The signature is checked here independently of
the executive's code (mavlink_iface.signing), so each tests the other.
"""

from __future__ import annotations

import hashlib
import hmac
import time
from dataclasses import dataclass, field

MODES = ("off", "permissive", "required")
RADIO_STATUS = 109
EPOCH_2015 = 1420070400
MINUTE = 6_000_000                      # 10 µs units


def now_timestamp() -> int:
    return int((time.time() - EPOCH_2015) * 100_000)


@dataclass
class SimSigning:
    """The simulation's signing settings: the mode of every vehicle and preloaded keys."""

    mode: str = "off"
    keys: dict[str, bytes] = field(default_factory=dict)    # agent id -> 32-byte key

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"signing mode must be one of {', '.join(MODES)}, got {self.mode!r}")
        for agent, key in self.keys.items():
            if len(key) != 32:
                raise ValueError(f"signing key of {agent}: expected 32 bytes, got {len(key)}")


class VehicleSigning:
    """One vehicle's signing state; `mav` is the vehicle's pymavlink encoder (for signing
    what it sends)."""

    def __init__(self, mode: str, key: bytes | None, mav):
        self.mode = mode
        self.mav = mav
        self.key: bytes | None = None
        self.timestamp = now_timestamp()
        self.streams: dict[tuple[int, int, int], int] = {}
        self.counts = {"signed": 0, "unsigned_accepted": 0, "unsigned": 0,
                       "bad_signature": 0, "replay": 0}
        if key is not None and mode != "off":
            self._set_key(key, 0)

    @property
    def active(self) -> bool:
        return self.key is not None

    def _set_key(self, key: bytes | None, initial_timestamp: int) -> None:
        self.key = key
        self.streams.clear()
        self.timestamp = max(self.timestamp, initial_timestamp, now_timestamp())
        s = self.mav.signing
        s.secret_key = key
        s.sign_outgoing = key is not None
        s.link_id = 0
        s.timestamp = self.timestamp

    # --- receiving -----------------------------------------------------------------------
    def accept(self, m) -> bool:
        """True if message `m` may act; counts what it refuses."""
        if self.mode == "off" or self.key is None:
            return True
        if not m.get_header().incompat_flags & 0x01:
            if m.get_msgId() == RADIO_STATUS or self.mode == "permissive":
                self.counts["unsigned_accepted"] += 1
                return True
            self.counts["unsigned"] += 1
            return False
        verdict = self._verify(bytes(m.get_msgbuf()), m.get_srcSystem(), m.get_srcComponent())
        self.counts["signed" if verdict == "ok" else verdict] += 1
        return verdict == "ok"

    def _verify(self, buf: bytes, system: int, component: int) -> str:
        if len(buf) < 25:
            return "bad_signature"
        body, sig = buf[:-6], buf[-6:]
        if not hmac.compare_digest(hashlib.sha256(self.key + body).digest()[:6], sig):
            return "bad_signature"
        link_id = buf[-13]
        ts = int.from_bytes(buf[-12:-6], "little")
        stream = (system, component, link_id)
        last = self.streams.get(stream)
        if (last is not None and ts <= last) or (last is None and ts + MINUTE < self.timestamp):
            return "replay"
        self.streams[stream] = ts
        self.timestamp = max(self.timestamp, ts)
        self.mav.signing.timestamp = max(self.mav.signing.timestamp, ts)
        return "ok"

    # --- SETUP_SIGNING -------------------------------------------------------------------
    def setup(self, m, armed: bool) -> str | None:
        """Apply SETUP_SIGNING (already accepted by `accept`); returns a STATUSTEXT or None."""
        if self.mode == "off":
            return None
        signed = bool(m.get_header().incompat_flags & 0x01)
        if self.active and not signed:
            self.counts["unsigned"] += 1
            return "Signing: key change refused: not signed with the current key"
        if armed:
            return "Signing: key change refused while armed"
        key = bytes(m.secret_key)
        if not any(key):
            if not self.active:
                return None
            self._set_key(None, 0)
            return "Signing: disabled"
        was = self.active
        self._set_key(key, int(m.initial_timestamp))
        return "Signing: key changed" if was else "Signing: enabled"
