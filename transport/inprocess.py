"""The in-process transport: one deterministic FIFO queue for a whole team in one process.

Agents only call `send(message, to)` and `broadcast(message)`; `poll()` (or `run()`)
calls each recipient's handler in one deterministic FIFO order.  With `wire=True` every
message passes through the JSON codec of the registry, as over a network, and `bytes`
counts what that JSON weighs.  Every message is logged once, when sent: sequence, phase,
sender, recipients, type, payload — the `--trace` output.
"""

from __future__ import annotations

import json
from collections import deque
from typing import Any

from transport.base import Handler, Transport, TransportError
from transport.registry import MESSAGES, MessageRegistry


class InProcessTransport(Transport):
    """One FIFO queue for the whole team; `run()` delivers until the queue is empty."""

    def __init__(self, wire: bool = False, keep_log: bool = True, max_steps: int = 5_000_000,
                 registry: MessageRegistry = MESSAGES):
        self._handlers: dict[str, Handler] = {}
        self._queue: deque[tuple[Any, tuple[str, ...]]] = deque()
        self.wire = wire
        self.keep_log = keep_log
        self.max_steps = max_steps
        self.registry = registry
        self.log: list[dict[str, Any]] = []
        self.sent = 0            # messages sent (a broadcast is one message)
        self.deliveries = 0      # handler calls
        self.bytes = 0           # JSON bytes of the messages sent (counted with wire=True)
        self.by_phase: dict[str, int] = {}

    def register(self, agent_id: str, handler: Handler) -> None:
        self._handlers[agent_id] = handler

    def peers(self) -> tuple[str, ...]:
        return tuple(sorted(self._handlers))

    def send(self, message: Any, to: str) -> None:
        if to not in self._handlers:
            raise TransportError(f"{message.sender} sent {type(message).__name__} to unknown "
                                 f"agent {to}")
        self._post(message, (to,))

    def broadcast(self, message: Any) -> None:
        self._post(message, tuple(a for a in sorted(self._handlers) if a != message.sender))

    def _post(self, message: Any, recipients: tuple[str, ...]) -> None:
        self.sent += 1
        phase = getattr(message, "phase", "")
        self.by_phase[phase] = self.by_phase.get(phase, 0) + 1
        payload = None
        if self.wire or self.keep_log:
            payload = self.registry.encode(message)
        if self.keep_log:
            body = {k: v for k, v in payload.items() if k not in ("type", "sender")}
            self.log.append({"seq": self.sent, "phase": phase, "sender": message.sender,
                             "recipients": list(recipients), "type": type(message).__name__,
                             "payload": body})
        if self.wire:
            text = json.dumps(payload, separators=(",", ":"))
            self.bytes += len(text.encode("utf-8"))
            message = self.registry.decode(json.loads(text))
        self._queue.append((message, recipients))

    def poll(self, timeout: float = 0.0) -> int:
        """Deliver every queued message (and the ones handlers send) in FIFO order."""
        calls = 0
        while self._queue:
            message, recipients = self._queue.popleft()
            for to in recipients:
                self.deliveries += 1
                if self.deliveries > self.max_steps:
                    raise TransportError(f"more than {self.max_steps} deliveries: the protocol "
                                         "does not settle")
                self._handlers[to](message)
                calls += 1
        return calls

    def run(self) -> None:
        """Deliver until the team falls silent (the same as `poll()`)."""
        self.poll()
