"""The telemetry the executive asks every vehicle for: which messages, at what rate, and
which of them preflight waits for; and the requester that sends (and re-sends) the
requests over a Link.

A ground station must ask for what it needs: ArduPilot streams nothing on a port whose
stream rates are 0 (the default on its first port), and sends EXTENDED_SYS_STATE only on
request; PX4 has default streams but honours the same requests.  Each message is asked
for with MAV_CMD_SET_MESSAGE_INTERVAL; an ArduPilot that answers it UNSUPPORTED (old
firmware), or does not answer at all, also gets REQUEST_DATA_STREAM for the stream
groups that carry the messages.  Requests are sent again after a reconnect (heartbeat
back after a loss) and after a vehicle reboot (time_boot_ms going backwards), and while a
requested message has not arrived.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

SET_MESSAGE_INTERVAL = 511
RESULT_ACCEPTED, RESULT_UNSUPPORTED = 0, 3


@dataclass(frozen=True)
class Wanted:
    """One message the executive relies on."""

    msg_id: int
    name: str
    rate_hz: float          # in vehicle (simulated) seconds
    ardupilot_stream: int   # MAV_DATA_STREAM group carrying it (REQUEST_DATA_STREAM fallback)
    why: str
    kinds: tuple[str, ...] = ("uav", "ugv")   # vehicle types that need it
    required: bool = True   # preflight waits for it (see `required`)


# MAV_DATA_STREAM: 2 EXTENDED_STATUS, 6 POSITION, 10 EXTRA1, 12 EXTRA3
MESSAGES: tuple[Wanted, ...] = (
    Wanted(32, "LOCAL_POSITION_NED", 20.0, 6, "position and velocity: every motion, settle, "
           "the drive follower"),
    Wanted(30, "ATTITUDE", 20.0, 10, "yaw: the UGV follower, the vehicle clock"),
    Wanted(1, "SYS_STATUS", 2.0, 2, "pre-arm health, battery level"),
    Wanted(245, "EXTENDED_SYS_STATE", 4.0, 12, "landed state: take-off, landing, safe state",
           kinds=("uav",)),
    Wanted(252, "NAMED_VALUE_INT", 5.0, 12, "gripper state (name 'gripper'): grasp "
           "confirmation", required=False),
    Wanted(147, "BATTERY_STATUS", 1.0, 12, "battery level (SYS_STATUS has it too)",
           required=False),
    Wanted(33, "GLOBAL_POSITION_INT", 2.0, 6, "position on the map (logs, the view)",
           required=False),
    Wanted(242, "HOME_POSITION", 0.5, 12, "home, for the record", required=False),
)
BY_NAME = {w.name: w for w in MESSAGES}


def wanted_for(kind: str) -> tuple[Wanted, ...]:
    return tuple(w for w in MESSAGES if kind in w.kinds)


def required(kind: str, gripper_state: bool) -> tuple[Wanted, ...]:
    """What preflight waits for: the required messages of `kind`, plus the gripper state
    when grasps are confirmed by it (agent config gripper.confirm: gripper_state)."""
    return tuple(w for w in wanted_for(kind)
                 if w.required or (w.name == "NAMED_VALUE_INT" and gripper_state))


def interval_us(rate_hz: float) -> float:
    return 1e6 / rate_hz


@dataclass(frozen=True)
class RequestPolicy:
    retry_s: float = 2.0          # re-request messages still missing after this long
    retries: int = 5              # ... this many times per (re)connection
    fallback_after: int = 1       # ArduPilot: REQUEST_DATA_STREAM after this many unanswered rounds
    stale_periods: float = 10.0   # a stream silent this many of its periods (and >= stale_s) ...
    stale_s: float = 3.0          # ... was forgotten by the vehicle (a reboot): ask again


class StreamRequester:
    """Sends the requests of one link; fed by the link's receive thread (not thread-safe
    on its own: the link calls it under its lock or from one thread).

    send_interval(msg_id, interval_us) and send_data_stream(stream_id, rate_hz) do the I/O."""

    def __init__(self, kind: str, flavour: str, send_interval: Callable[[int, float], None],
                 send_data_stream: Callable[[int, float], None],
                 policy: RequestPolicy = RequestPolicy()):
        self.wanted = wanted_for(kind)
        self.flavour = flavour
        self.send_interval = send_interval
        self.send_data_stream = send_data_stream
        self.policy = policy
        self.rounds = 0               # request rounds sent since the last (re)connection
        self.total_rounds = 0
        self.requested_at: float | None = None
        self.acks: dict[str, int] = {}          # "accepted"/"unsupported"/... counts
        self.fallback = False                   # REQUEST_DATA_STREAM sent in this connection
        self.reason = ""                        # why the last round was sent
        self.since: float | None = None         # clock time of the last (re)connection
        self._next_check = 0.0

    def missing(self, seen: dict[str, float], since: float | None) -> list[Wanted]:
        """Wanted messages not received since `since` (clock seconds; None: ever)."""
        return [w for w in self.wanted
                if w.name not in seen or (since is not None and seen[w.name] < since)]

    def request(self, now: float, which: list[Wanted] | None = None, reason: str = "") -> None:
        for w in which if which is not None else self.wanted:
            self.send_interval(w.msg_id, interval_us(w.rate_hz))
        if self.fallback:
            self._data_streams(which)
        self.rounds += 1
        self.total_rounds += 1
        self.requested_at = now
        self.reason = reason

    def _data_streams(self, which: list[Wanted] | None) -> None:
        groups: dict[int, float] = {}
        for w in which if which is not None else self.wanted:
            groups[w.ardupilot_stream] = max(groups.get(w.ardupilot_stream, 0.0), w.rate_hz)
        for stream, hz in sorted(groups.items()):
            self.send_data_stream(stream, hz)

    def restart(self, now: float, reason: str) -> None:
        """A new connection or a rebooted vehicle: everything is asked for again."""
        self.rounds = 0
        self.since = now
        self.request(now, None, reason)

    def on_ack(self, result: int, now: float) -> None:
        key = {RESULT_ACCEPTED: "accepted", RESULT_UNSUPPORTED: "unsupported"}.get(result,
                                                                                  "refused")
        self.acks[key] = self.acks.get(key, 0) + 1
        if result == RESULT_UNSUPPORTED and self.flavour == "ardupilot" and not self.fallback:
            self.fallback = True
            self._data_streams(None)

    def stale(self, now: float, seen: dict[str, float]) -> list[Wanted]:
        p = self.policy
        return [w for w in self.wanted if w.name in seen and
                now - seen[w.name] > max(p.stale_s, p.stale_periods / w.rate_hz)]

    def tick(self, now: float, seen: dict[str, float]) -> None:
        """Re-request what has not arrived since the last round (a few times), and
        everything when streams that did arrive fall silent (the vehicle forgot them)."""
        if self.requested_at is None or now - self.requested_at < self.policy.retry_s \
                or now < self._next_check:
            return
        self._next_check = now + 0.5            # the receive loop calls this very often
        stale = self.stale(now, seen)
        if stale:
            self.restart(now, "streams stopped: " + ", ".join(w.name for w in stale))
            return
        missing = self.missing(seen, self.since)
        if not missing or self.rounds > self.policy.retries:
            return
        if self.flavour == "ardupilot" and not self.fallback and \
                self.rounds >= self.policy.fallback_after:
            self.fallback = True            # nothing answered: old firmware, try the old way
        self.request(now, missing, "missing " + ", ".join(w.name for w in missing))
