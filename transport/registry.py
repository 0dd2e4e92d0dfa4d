"""The one table of message types that may travel, and the JSON wire codec built on it.

A message family registers its classes with the function that rebuilds one from its dict
(`to_dict()` on the message gives the dict, with a "type" tag naming the class).  The
transport then encodes any registered message, inside an `Envelope`, as one compact JSON
object, and refuses to decode anything whose type nobody registered.
"""

from __future__ import annotations

import json
from typing import Any, Callable, Iterable

from transport.base import Envelope, TransportError

WIRE_VERSION = 1


class MessageRegistry:
    def __init__(self) -> None:
        self._decoders: dict[str, Callable[[dict[str, Any]], Any]] = {}
        self._types: dict[str, type] = {}

    def register(self, types: Iterable[type], decode: Callable[[dict[str, Any]], Any]) -> None:
        """Make `types` transportable; `decode(dict)` rebuilds one from `msg.to_dict()`."""
        for kind in types:
            name = kind.__name__
            if name in self._types and self._types[name] is not kind:
                raise ValueError(f"message type name {name} registered twice "
                                 f"({self._types[name].__module__}, {kind.__module__})")
            self._types[name] = kind
            self._decoders[name] = decode

    def names(self) -> tuple[str, ...]:
        return tuple(sorted(self._types))

    def encode(self, message: Any) -> dict[str, Any]:
        name = type(message).__name__
        if self._types.get(name) is not type(message):
            raise TransportError(f"message type {name} is not registered for transport")
        return message.to_dict()

    def decode(self, data: dict[str, Any]) -> Any:
        name = data.get("type") if isinstance(data, dict) else None
        decode = self._decoders.get(name)
        if decode is None:
            raise TransportError(f"unknown message type {name!r} (registered: "
                                 f"{', '.join(self.names()) or 'none'})")
        try:
            return decode(data)
        except (KeyError, TypeError, ValueError) as exc:
            raise TransportError(f"malformed {name} message: {exc}") from None

    def dumps(self, envelope: Envelope) -> bytes:
        body = {"v": WIRE_VERSION, "from": envelope.sender, "session": envelope.session,
                "seq": envelope.seq, "to": list(envelope.to), "retry": envelope.retry,
                "msg": self.encode(envelope.message)}
        return json.dumps(body, separators=(",", ":")).encode("utf-8")

    def loads(self, data: bytes) -> Envelope:
        try:
            body = json.loads(data.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise TransportError(f"undecodable message ({exc})") from None
        if not isinstance(body, dict) or body.get("v") != WIRE_VERSION:
            raise TransportError(f"not a mortar wire message of version {WIRE_VERSION}")
        try:
            return Envelope(str(body["from"]), str(body["session"]), int(body["seq"]),
                            tuple(str(t) for t in body["to"]), bool(body["retry"]),
                            self.decode(body["msg"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise TransportError(f"malformed envelope: {exc}") from None


MESSAGES = MessageRegistry()
"""The registry every transport uses by default (GPGP messages register themselves)."""
