"""The transport interface every user (planning agents, executive) talks to.

A user registers a handler per agent id, then `send`s to one agent or `broadcast`s to
every other one.  Delivery happens only inside `poll()`: it hands waiting messages to the
handlers in the calling thread, so a user's state is never touched by a network thread.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, Callable

Handler = Callable[[Any], None]


class TransportError(Exception):
    """Delivery failed (unknown recipient, undecodable data, too many deliveries)."""


@dataclass(frozen=True)
class Envelope:
    """A message on the wire: who sent it (agent and session), to whom, and whether it repeats.

    `to` is empty for a broadcast.  `session` tells two lives of one agent apart (an agent
    that restarts comes back with a new one); `seq` counts the sender's messages in that
    session; `retry` marks a repeat of a message already sent.
    """

    sender: str
    session: str
    seq: int
    to: tuple[str, ...]
    retry: bool
    message: Any


class Transport(ABC):
    """Send to one agent or to every other agent; a handler per registered agent."""

    @abstractmethod
    def register(self, agent_id: str, handler: Handler) -> None: ...

    @abstractmethod
    def send(self, message: Any, to: str) -> None: ...

    @abstractmethod
    def broadcast(self, message: Any) -> None: ...

    @abstractmethod
    def peers(self) -> tuple[str, ...]: ...

    @abstractmethod
    def poll(self, timeout: float = 0.0) -> int:
        """Deliver what has arrived (waiting up to `timeout` s for the first message);
        return how many handler calls were made."""

    def close(self) -> None:
        """Release network resources (nothing to do in process)."""
