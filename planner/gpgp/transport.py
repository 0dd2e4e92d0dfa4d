"""How GPGP agents reach each other: the neutral `transport` package, bound to GPGP messages.

The interface and the in-process FIFO default live in `transport/` (shared with the
executive); this module registers the GPGP message types in the one message registry and
re-exports what the planner has always imported from here.
"""

from __future__ import annotations

from planner.gpgp.messages import MESSAGE_TYPES, Message
from transport.base import Handler, Transport, TransportError
from transport.inprocess import InProcessTransport
from transport.registry import MESSAGES

MESSAGES.register(MESSAGE_TYPES.values(), Message.from_dict)

__all__ = ["Handler", "Transport", "TransportError", "InProcessTransport"]
