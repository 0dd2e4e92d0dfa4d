"""Who is up: Zenoh liveliness tokens, and the moments peers appear and vanish.

Each agent process declares the token `mortar/<mission>/alive/<agent>/<session>`; the
session id is fresh for every life of the process, so an agent that comes back is a new
participant, never the old one re-admitted.  `Liveness` subscribes to
`mortar/<mission>/alive/**` (with history: tokens that existed before it started count)
and records a `PeerEvent` for every token that appears (PUT) or disappears (DELETE),
with the time this process saw it.

Bounds (docs/distributed.md): a process that dies (kill -9, crash) resets its TCP
connections, and its tokens vanish at once; a peer that goes silent without a reset
(radio gone, machine frozen) is only noticed when the transport lease
(`transport/link/tx/lease`, mortar's default 1 s) expires.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

from transport.zenoh_transport import check_name


@dataclass(frozen=True)
class PeerEvent:
    kind: str            # "join" (token appeared) | "leave" (token gone)
    agent: str
    session: str
    wall_time: float     # time.time() when this process saw it
    mono_time: float     # time.monotonic() when this process saw it


class Liveness:
    """My token, and the team's tokens as this process sees them."""

    def __init__(self, session, mission: str, agent_id: str | None, session_id: str):
        self.mission = check_name("mission id", mission)
        self.prefix = f"mortar/{self.mission}/alive/"
        self._lock = threading.Lock()
        self._events: list[PeerEvent] = []
        self._alive: dict[str, set[str]] = {}       # agent -> sessions with a token now
        self._changed = threading.Condition(self._lock)
        self._sub = session.liveliness().declare_subscriber(
            self.prefix + "**", history=True, handler=self._on_sample)
        self._token = None
        if agent_id is not None:
            check_name("agent id", agent_id)
            self._token = session.liveliness().declare_token(
                f"{self.prefix}{agent_id}/{session_id}")

    def _on_sample(self, sample) -> None:
        import zenoh

        key = str(sample.key_expr)
        rest = key[len(self.prefix):].split("/") if key.startswith(self.prefix) else []
        if len(rest) != 2:
            return
        agent, session = rest
        join = sample.kind == zenoh.SampleKind.PUT
        event = PeerEvent("join" if join else "leave", agent, session, time.time(),
                          time.monotonic())
        with self._lock:
            sessions = self._alive.setdefault(agent, set())
            if join:
                sessions.add(session)
            else:
                sessions.discard(session)
            self._events.append(event)
            self._changed.notify_all()

    def events(self, start: int = 0) -> list[PeerEvent]:
        """Every event seen so far, from index `start`."""
        with self._lock:
            return list(self._events[start:])

    def alive(self) -> dict[str, tuple[str, ...]]:
        """Agent -> the sessions that have a token now."""
        with self._lock:
            return {a: tuple(sorted(s)) for a, s in self._alive.items() if s}

    def wait(self, predicate, timeout: float) -> bool:
        """Block until predicate(alive()) holds or `timeout` s pass; the final verdict."""
        deadline = time.monotonic() + timeout
        with self._lock:
            while True:
                now = {a: tuple(sorted(s)) for a, s in self._alive.items() if s}
                if predicate(now):
                    return True
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._changed.wait(left)

    def close(self) -> None:
        """Withdraw my token (peers see me leave) and stop listening; twice is harmless."""
        if self._token is not None:
            self._token.undeclare()
            self._token = None
        if self._sub is not None:
            self._sub.undeclare()
            self._sub = None
