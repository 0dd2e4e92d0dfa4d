"""One process per robot: the `Transport` interface over a Zenoh session.

Key expressions (a mission id keeps two teams on one network apart):

    mortar/<mission>/<channel>/all/<sender>          broadcasts
    mortar/<mission>/<channel>/to/<recipient>/<sender>  messages to one agent

Each message is one `Envelope` as compact JSON (`transport.registry`).  Zenoh's threads
only queue the bytes; `poll()` decodes and delivers them in the caller's thread.

Repeats and lost messages: a family of messages may give a `slot` function (message ->
hashable; one message per sender and slot, e.g. GPGP's phase and round).  Then the
transport drops a second message of a slot from the same sender (de-duplication),
`resend()` repeats the last broadcast marked as a retry, and a retry of a slot this agent
has already sent a message for is answered with that message, sent straight to the one
retrying (an answer is never a retry, so answers never bounce).  Messages from a session
other than the one admitted for an agent (a restarted agent is a new participant) and
from agents outside the team are refused and listed in `refused`.

`zenoh_config(...)` builds the session config: mortar's default (peer mode, multicast
scouting off, transport lease `DEFAULT_LEASE_MS`) or a Zenoh JSON5 file taken as is, with
`--listen`/`--connect` endpoints on top.
"""

from __future__ import annotations

import queue
import re
import secrets
import time
from dataclasses import dataclass
from typing import Any, Callable, Hashable

from transport.base import Envelope, Handler, Transport, TransportError
from transport.registry import MESSAGES, MessageRegistry

DEFAULT_LEASE_MS = 1000          # a silent link is closed after this (Zenoh's default: 10 s)
DEFAULT_KEEP_ALIVE = 4           # keep-alive messages per lease
NAME = re.compile(r"^[A-Za-z0-9_.\-]{1,64}$")

Slot = Callable[[Any], Hashable]


@dataclass(frozen=True)
class ZenohSettings:
    """How to open the Zenoh session: a config file or mortar's default, plus endpoints."""

    config_file: str | None = None          # a Zenoh JSON5 config, taken as is
    listen: tuple[str, ...] = ()            # e.g. tcp/127.0.0.1:7448, tls/0.0.0.0:7448
    connect: tuple[str, ...] = ()
    scouting: bool = False                  # multicast scouting (default config only)
    lease_ms: int = DEFAULT_LEASE_MS        # default config only


DEFAULT_BASE_PORT = 7448


def loopback_endpoints(team: tuple[str, ...], agent: str, base_port: int = DEFAULT_BASE_PORT,
                       ) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The zero-configuration loopback team: the k-th agent (sorted ids) listens on
    tcp/127.0.0.1:base_port+k and connects to every agent before it."""
    order = sorted(team)
    k = order.index(agent)
    return ((f"tcp/127.0.0.1:{base_port + k}",),
            tuple(f"tcp/127.0.0.1:{base_port + j}" for j in range(k)))


def unused_tcp_port(host: str = "127.0.0.1") -> int:
    """A TCP port nothing listens on right now (the OS picks it)."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def check_name(kind: str, value: str) -> str:
    """A mission or agent id usable as one chunk of a key expression, or ValueError."""
    if not NAME.match(value or ""):
        raise ValueError(f"{kind} {value!r} cannot name a Zenoh key: use 1-64 letters, digits, "
                         "'_', '-' or '.'")
    return value


def zenoh_config(settings: ZenohSettings):
    """The zenoh.Config for `settings`; TransportError with the reason if it is unusable."""
    import json

    import zenoh

    try:
        if settings.config_file:
            config = zenoh.Config.from_file(settings.config_file)
        else:
            config = zenoh.Config()
            config.insert_json5("mode", '"peer"')
            config.insert_json5("scouting/multicast/enabled",
                                "true" if settings.scouting else "false")
            config.insert_json5("transport/link/tx/lease", str(int(settings.lease_ms)))
            config.insert_json5("transport/link/tx/keep_alive", str(DEFAULT_KEEP_ALIVE))
        if settings.listen:
            config.insert_json5("listen/endpoints", json.dumps(list(settings.listen)))
        if settings.connect:
            config.insert_json5("connect/endpoints", json.dumps(list(settings.connect)))
    except Exception as exc:  # noqa: BLE001 - zenoh raises its own ZError / ValueError
        where = settings.config_file or "the Zenoh settings"
        raise TransportError(f"{where}: {_plain(exc)}") from None
    return config


def lease_ms(config) -> int:
    """The transport lease a config gives (ms): the bound on noticing a silent peer."""
    try:
        return int(config.get_json("transport/link/tx/lease"))
    except Exception:  # noqa: BLE001
        return 10_000


def open_session(settings: ZenohSettings):
    import zenoh

    config = zenoh_config(settings)
    try:
        return zenoh.open(config)
    except Exception as exc:  # noqa: BLE001
        raise TransportError(f"cannot open the Zenoh session: {_plain(exc)}") from None


def _plain(exc: Exception) -> str:
    """Zenoh's error text without the Rust source location it appends."""
    return re.sub(r"\s+at \S+\.rs:\d+\.?", "", str(exc)).strip()


def new_session_id() -> str:
    """A fresh id for one life of an agent (a restarted agent gets another)."""
    return secrets.token_hex(6)


class ZenohTransport(Transport):
    """The transport of one agent in its own process; peers are the rest of the team."""

    def __init__(self, session, mission: str, agent_id: str, team: tuple[str, ...],
                 channel: str = "plan", session_id: str | None = None,
                 registry: MessageRegistry = MESSAGES, slot: Slot | None = None):
        self.mission = check_name("mission id", mission)
        self.id = check_name("agent id", agent_id)
        self.channel = check_name("channel", channel)
        if agent_id not in team:
            raise TransportError(f"agent {agent_id} is not in the team ({', '.join(team)})")
        self.team = tuple(sorted(team))
        self.session_id = session_id or new_session_id()
        self.registry = registry
        self.slot = slot
        self._session = session
        self._handler: Handler | None = None
        self._arrived: queue.Queue[bytes] = queue.Queue()
        self._seq = 0
        self._last: Any = None
        self._sent_by_slot: dict[Hashable, Any] = {}
        self._seen: set[tuple[str, Hashable]] = set()
        self.admitted: dict[str, str] = {}          # agent -> session id it speaks with
        self.refused: list[str] = []                # why messages were refused
        self.stats = {"sent": 0, "bytes_sent": 0, "received": 0, "bytes_received": 0,
                      "delivered": 0, "duplicates": 0, "retries": 0, "answers": 0}
        base = f"mortar/{self.mission}/{self.channel}"
        self._all_key = f"{base}/all/{self.id}"
        self._to_base = f"{base}/to"
        self._publisher = session.declare_publisher(self._all_key)
        self._subs = [session.declare_subscriber(f"{base}/all/*", self._arrive),
                      session.declare_subscriber(f"{base}/to/{self.id}/*", self._arrive)]

    # ------------------------------------------------------------------ Zenoh threads
    def _arrive(self, sample) -> None:
        self._arrived.put(sample.payload.to_bytes())

    # ------------------------------------------------------------------ interface
    def register(self, agent_id: str, handler: Handler) -> None:
        if agent_id != self.id:
            raise TransportError(f"this transport carries agent {self.id}, not {agent_id}")
        self._handler = handler

    def peers(self) -> tuple[str, ...]:
        return self.team

    def admit(self, agent: str, session_id: str) -> None:
        """Accept `agent`'s messages from `session_id` only (its current life)."""
        self.admitted[agent] = session_id

    def send(self, message: Any, to: str) -> None:
        if to not in self.team:
            raise TransportError(f"{self.id} sent {type(message).__name__} to unknown agent {to}")
        self._put(f"{self._to_base}/{to}/{self.id}", message, (to,), False)

    def broadcast(self, message: Any) -> None:
        self._last = message
        if self.slot is not None:
            self._sent_by_slot[self.slot(message)] = message
        self._put(None, message, (), False)

    def resend(self) -> bool:
        """Repeat the last broadcast, marked as a retry (False if nothing was sent yet)."""
        if self._last is None:
            return False
        self.stats["retries"] += 1
        self._put(None, self._last, (), True)
        return True

    def _put(self, key: str | None, message: Any, to: tuple[str, ...], retry: bool) -> None:
        self._seq += 1
        data = self.registry.dumps(Envelope(self.id, self.session_id, self._seq, to, retry,
                                            message))
        self.stats["sent"] += 1
        self.stats["bytes_sent"] += len(data)
        if key is None:
            self._publisher.put(data)
        else:
            self._session.put(key, data)

    def poll(self, timeout: float = 0.0) -> int:
        calls = 0
        deadline = time.monotonic() + max(0.0, timeout)
        while True:
            try:
                wait = deadline - time.monotonic()
                data = self._arrived.get(timeout=wait) if wait > 0 and not calls \
                    else self._arrived.get_nowait()
            except queue.Empty:
                return calls
            calls += self._take(data)

    def _take(self, data: bytes) -> int:
        try:
            env = self.registry.loads(data)
        except TransportError as exc:
            self.refused.append(f"undecodable message: {exc}")
            return 0
        if env.sender == self.id and env.session == self.session_id:
            return 0                                   # my own broadcast, seen by Zenoh locally
        if env.sender == self.id:
            self.refused.append(f"another process speaks as {self.id} (session {env.session})")
            return 0
        if env.sender not in self.team:
            self.refused.append(f"message from {env.sender} (session {env.session}), "
                                f"who is not a member of this team")
            return 0
        admitted = self.admitted.setdefault(env.sender, env.session)
        if env.session != admitted:
            self.refused.append(f"{env.sender} spoke from a new session {env.session} (admitted: "
                                f"{admitted}): a restarted agent is a new participant")
            return 0
        self.stats["received"] += 1
        self.stats["bytes_received"] += len(data)
        if self.slot is not None:
            slot = self.slot(env.message)
            if env.retry and slot in self._sent_by_slot:
                self.stats["answers"] += 1
                self.send(self._sent_by_slot[slot], env.sender)
            if (env.sender, slot) in self._seen:
                self.stats["duplicates"] += 1
                return 0
            self._seen.add((env.sender, slot))
        if self._handler is None:
            raise TransportError(f"no handler registered for {self.id}")
        self.stats["delivered"] += 1
        self._handler(env.message)
        return 1

    def close(self) -> None:
        """Stop sending and receiving (the session itself belongs to the caller)."""
        for sub in self._subs:
            sub.undeclare()
        self._subs = []
        if self._publisher is not None:
            self._publisher.undeclare()
            self._publisher = None
