"""MAVLink 2 message signing for the executive's links: key files and variables, the signing
timestamp, verification of incoming signatures and the policy for unsigned messages.

The wire format is the MAVLink 2 signing spec: a signed frame ends in link id (1 byte),
timestamp (6 bytes, 10 µs units since 2015-01-01 UTC) and the first 6 bytes of
SHA-256(secret + frame up to and including the timestamp).  pymavlink signs outgoing
frames; incoming ones are checked here, signature first and timestamp second, so a forged
frame cannot move a stream's timestamp forward (pymavlink 2.4.50 records the timestamp
before it checks the signature).  Timestamps must increase per (system, component, link
id); a stream never seen before may start at most one minute behind our own timestamp.

Unsigned messages: RADIO_STATUS is always accepted (the spec's exception: radios insert it
unsigned).  `required: true` refuses every other unsigned message; `required: false`
accepts unsigned messages from a system until it has sent one correctly signed message,
and refuses them from then on (a vehicle that signs never sends unsigned traffic).
"""

from __future__ import annotations

import hashlib
import hmac
import os
import stat
import time
from dataclasses import dataclass, field
from pathlib import Path

KEY_BYTES = 32
EPOCH_2015 = 1420070400                 # 2015-01-01 00:00:00 UTC, Unix seconds
NEW_STREAM_SLACK = 6_000_000            # 60 s in 10 µs units
RADIO_STATUS = 109
UNSIGNED_ALWAYS_OK = frozenset({RADIO_STATUS})
IFLAG_SIGNED = 0x01


class SigningError(Exception):
    """A key cannot be read or is not a key; the message names the file or variable."""


def timestamp_now(unix_s: float | None = None) -> int:
    """The signing timestamp for `unix_s` (default: now), 10 µs units since 2015."""
    t = time.time() if unix_s is None else unix_s
    return max(0, int((t - EPOCH_2015) * 100_000))


def parse_key(data: bytes, where: str) -> bytes:
    """A key file's or variable's content: 64 hex digits (whitespace ignored) or 32 raw bytes."""
    text = data.strip()
    try:
        key = bytes.fromhex(text.decode("ascii"))
    except (UnicodeDecodeError, ValueError):
        key = data if len(data) == KEY_BYTES else b""
    if len(key) != KEY_BYTES:
        raise SigningError(f"{where}: not a signing key (expected 64 hex digits or "
                           f"{KEY_BYTES} bytes)")
    if not any(key):
        raise SigningError(f"{where}: an all-zero key switches signing off; use "
                           "`mortar keys new` for a real one")
    return key


def format_key(key: bytes) -> str:
    return key.hex() + "\n"


def load_key(signing) -> bytes:
    """The secret of an agent config's `signing` section (planner.agent_config.Signing)."""
    if signing.key_env:
        value = os.environ.get(signing.key_env)
        if value is None:
            raise SigningError(f"environment variable {signing.key_env} (signing.key_env) "
                               "is not set")
        return parse_key(value.encode("utf-8", "replace"), f"${signing.key_env}")
    path = signing.key_path
    try:
        mode = path.stat().st_mode
        data = path.read_bytes()
    except FileNotFoundError:
        raise SigningError(f"key file {path} not found (make it with `mortar keys new`)") \
            from None
    except OSError as exc:
        raise SigningError(f"key file {path}: {exc.strerror}") from None
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise SigningError(f"key file {path} can be read by others (mode "
                           f"{stat.S_IMODE(mode):04o}): chmod 600 it")
    return parse_key(data, f"key file {path}")


def write_key(path: Path, key: bytes, force: bool = False) -> None:
    """Write a key file with mode 0600; refuses to overwrite unless `force`."""
    path.parent.mkdir(parents=True, exist_ok=True)
    flags = os.O_WRONLY | os.O_CREAT | (os.O_TRUNC if force else os.O_EXCL)
    fd = os.open(path, flags, 0o600)
    try:
        os.fchmod(fd, 0o600)
        os.write(fd, format_key(key).encode("ascii"))
    finally:
        os.close(fd)


def new_key() -> bytes:
    return os.urandom(KEY_BYTES)


def signature(key: bytes, frame_to_timestamp: bytes) -> bytes:
    return hashlib.sha256(key + frame_to_timestamp).digest()[:6]


def frame_fields(buf: bytes) -> tuple[int, int]:
    """(link id, timestamp) of a signed frame."""
    return buf[-13], int.from_bytes(buf[-12:-6], "little")


@dataclass
class Verifier:
    """Checks signed frames with one key and keeps the per-stream timestamps."""

    key: bytes
    timestamp: int = 0                                   # ours: max of what we saw
    streams: dict[tuple[int, int, int], int] = field(default_factory=dict)

    def check(self, buf: bytes, system: int, component: int) -> str:
        """'ok', 'bad_signature', or 'replay' (timestamp not newer than the stream's last)."""
        if len(buf) < 13 + 12 or not hmac.compare_digest(signature(self.key, bytes(buf[:-6])),
                                                          bytes(buf[-6:])):
            return "bad_signature"
        link_id, ts = frame_fields(buf)
        stream = (system, component, link_id)
        last = self.streams.get(stream)
        if last is not None and ts <= last:
            return "replay"
        if last is None and ts + NEW_STREAM_SLACK < self.timestamp:
            return "replay"
        self.streams[stream] = ts
        self.timestamp = max(self.timestamp, ts)
        return "ok"


@dataclass
class LinkSigning:
    """One link's signing: installed on a pymavlink connection, it verifies what comes in
    and decides on unsigned messages; counts every kind it accepts or refuses."""

    key: bytes
    required: bool = True
    link_id: int = 0
    counts: dict[str, int] = field(default_factory=lambda: {
        "signed": 0, "unsigned_accepted": 0, "unsigned": 0, "bad_signature": 0, "replay": 0})
    signers: set[int] = field(default_factory=set)      # systems seen signing correctly
    _verifier: Verifier | None = None
    _failed: str | None = None

    def install(self, conn) -> "LinkSigning":
        """Sign everything `conn` (a pymavlink connection) sends; verify what it receives."""
        conn.setup_signing(self.key, sign_outgoing=True,
                           allow_unsigned_callback=self._unsigned_callback,
                           initial_timestamp=timestamp_now(), link_id=self.link_id)
        mav = conn.mav
        self._verifier = Verifier(self.key, mav.signing.timestamp)
        mav.check_signature = lambda buf, system, component: self._check(mav, buf, system,
                                                                         component)
        return self

    def _check(self, mav, buf, system: int, component: int) -> bool:
        v = self._verifier
        v.timestamp = max(v.timestamp, mav.signing.timestamp)
        result = v.check(buf, system, component)
        if result != "ok":
            self._failed = result
            return False
        self._failed = None
        mav.signing.timestamp = max(mav.signing.timestamp, v.timestamp)
        return True

    def _unsigned_callback(self, mav, msg_id: int) -> bool:
        """pymavlink asks: a frame with a failed signature is refused here; a frame without
        one is let through to `accept`, which knows its sender."""
        if self._failed is not None:
            self.counts[self._failed] += 1
            self._failed = None
            return False
        return True

    def accept(self, msg) -> bool:
        """The policy for one decoded message (signed ones passed verification)."""
        if msg.get_signed():
            self.counts["signed"] += 1
            self.signers.add(msg.get_srcSystem())
            return True
        if msg.get_msgId() in UNSIGNED_ALWAYS_OK or (
                not self.required and msg.get_srcSystem() not in self.signers):
            self.counts["unsigned_accepted"] += 1
            return True
        self.counts["unsigned"] += 1
        return False

    def refused(self) -> int:
        return self.counts["unsigned"] + self.counts["bad_signature"] + self.counts["replay"]

    def describe_refused(self) -> str:
        parts = [f"{n} {k.replace('_', ' ')}" for k, n in self.counts.items()
                 if k in ("unsigned", "bad_signature", "replay") and n]
        return ", ".join(parts)


def link_signing(signing) -> LinkSigning | None:
    """A LinkSigning for an agent config's `signing` section (None: no signing)."""
    if signing is None:
        return None
    return LinkSigning(load_key(signing), signing.required, signing.link_id)
