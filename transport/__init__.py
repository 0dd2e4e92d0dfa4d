"""One messaging layer for mortar: the `Transport` interface and its implementations.

Both the planner's GPGP agents and (later) the executive's Board events travel through it;
it knows neither of them.  Modules: `base` (the interface, the envelope, errors),
`registry` (the one table of message types and the JSON wire codec), `inprocess` (the
deterministic FIFO of a single process), `zenoh_transport` (one process per robot over
Zenoh), `liveness` (Zenoh liveliness tokens: who is up, who vanished and when).
`zenoh_transport` and `liveness` import eclipse-zenoh only when used.  See
docs/distributed.md.
"""

from transport.base import Envelope, Handler, Transport, TransportError
from transport.inprocess import InProcessTransport
from transport.registry import MESSAGES, MessageRegistry

__all__ = ["Envelope", "Handler", "Transport", "TransportError", "InProcessTransport",
           "MESSAGES", "MessageRegistry"]
