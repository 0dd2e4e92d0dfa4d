"""How agents reach each other: a `Transport` interface and the in-process FIFO default.

Agents only call `send(message, to)` and `broadcast(message)`; the transport calls each
agent's handler with a message.  `InProcessTransport` delivers in one deterministic FIFO
order (and with `wire=True` passes every message through JSON, as a network transport
would).  Every message is logged once, when sent: sequence, phase, sender, recipients,
type, payload — the `--trace` output.
"""

from __future__ import annotations

import json
from abc import ABC, abstractmethod
from collections import deque
from typing import Any, Callable

from planner.gpgp.messages import Message

Handler = Callable[[Message], None]


class TransportError(Exception):
    """Delivery failed (unknown recipient, too many deliveries)."""


class Transport(ABC):
    """Send to one agent or to every other agent; a handler per registered agent."""

    @abstractmethod
    def register(self, agent_id: str, handler: Handler) -> None: ...

    @abstractmethod
    def send(self, message: Message, to: str) -> None: ...

    @abstractmethod
    def broadcast(self, message: Message) -> None: ...

    @abstractmethod
    def peers(self) -> tuple[str, ...]: ...


class InProcessTransport(Transport):
    """One FIFO queue for the whole team; `run()` delivers until the queue is empty."""

    def __init__(self, wire: bool = False, keep_log: bool = True, max_steps: int = 5_000_000):
        self._handlers: dict[str, Handler] = {}
        self._queue: deque[tuple[Message, tuple[str, ...]]] = deque()
        self.wire = wire
        self.keep_log = keep_log
        self.max_steps = max_steps
        self.log: list[dict[str, Any]] = []
        self.sent = 0            # messages sent (a broadcast is one message)
        self.deliveries = 0      # handler calls
        self.by_phase: dict[str, int] = {}

    def register(self, agent_id: str, handler: Handler) -> None:
        self._handlers[agent_id] = handler

    def peers(self) -> tuple[str, ...]:
        return tuple(sorted(self._handlers))

    def send(self, message: Message, to: str) -> None:
        if to not in self._handlers:
            raise TransportError(f"{message.sender} sent {type(message).__name__} to unknown "
                                 f"agent {to}")
        self._post(message, (to,))

    def broadcast(self, message: Message) -> None:
        self._post(message, tuple(a for a in sorted(self._handlers) if a != message.sender))

    def _post(self, message: Message, recipients: tuple[str, ...]) -> None:
        self.sent += 1
        self.by_phase[message.phase] = self.by_phase.get(message.phase, 0) + 1
        payload = None
        if self.wire or self.keep_log:
            payload = message.to_dict()
        if self.keep_log:
            body = {k: v for k, v in payload.items() if k not in ("type", "sender")}
            self.log.append({"seq": self.sent, "phase": message.phase, "sender": message.sender,
                             "recipients": list(recipients), "type": type(message).__name__,
                             "payload": body})
        if self.wire:
            message = Message.from_dict(json.loads(json.dumps(payload)))
        self._queue.append((message, recipients))

    def run(self) -> None:
        """Deliver every queued message (and the ones handlers send) in FIFO order."""
        while self._queue:
            message, recipients = self._queue.popleft()
            for to in recipients:
                self.deliveries += 1
                if self.deliveries > self.max_steps:
                    raise TransportError(f"more than {self.max_steps} deliveries: the protocol "
                                         "does not settle")
                self._handlers[to](message)
