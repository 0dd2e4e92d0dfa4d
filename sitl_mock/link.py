"""One UDP endpoint on loopback: receives MAVLink 2 datagrams, remembers who sent them, sends
every outgoing message to those peers, and applies the link faults (loss, latency, outages).

Several vehicles may share one endpoint (one port); each then filters by target system.
"""

from __future__ import annotations

import heapq
import itertools
import os
import random
import socket
import time
from typing import Callable

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

PEER_EXPIRY_S = 30.0   # wall seconds of silence after which a peer is forgotten


def unused_udp_port(host: str = "127.0.0.1") -> int:
    """A UDP port nothing is bound to right now (the OS picks it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


class Endpoint:
    """A bound UDP socket with its peers and a MAVLink parser."""

    def __init__(self, host: str, port: int, *, loss: float = 0.0, latency_s: float = 0.0,
                 outage: Callable[[], bool] | None = None, seed: int = 0):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        try:
            self.sock.bind((host, port))
        except OSError as exc:
            self.sock.close()
            raise OSError(f"cannot bind UDP {host}:{port}: {exc.strerror}") from exc
        self.sock.setblocking(False)
        self.address = self.sock.getsockname()
        self.loss = loss
        self.latency_s = latency_s
        self.outage = outage or (lambda: False)
        self.rng = random.Random(seed * 7919 + port)
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True
        self.peers: dict[tuple[str, int], float] = {}     # address -> last heard (wall)
        self.fixed_peers: set[tuple[str, int]] = set()
        self._delayed_out: list = []   # heap of (due, n, data)
        self._delayed_in: list = []    # heap of (due, n, msg)
        self._n = itertools.count()
        self.sent = self.received = self.lost = 0

    @property
    def port(self) -> int:
        return self.address[1]

    def fileno(self) -> int:
        return self.sock.fileno()

    def add_peer(self, address: tuple[str, int]) -> None:
        """Send to `address` even before it sends anything (a client listening with udpin)."""
        self.fixed_peers.add(address)

    def close(self) -> None:
        self.sock.close()

    # --- receiving -----------------------------------------------------------------------
    def receive(self) -> list:
        """All MAVLink messages that arrived (after loss, latency and outages)."""
        now = time.monotonic()
        out = []
        while True:
            try:
                data, addr = self.sock.recvfrom(4096)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                break
            self.peers[addr] = now
            if self.outage() or (self.loss and self.rng.random() < self.loss):
                self.lost += 1
                continue
            try:
                msgs = self.parser.parse_buffer(data) or []
            except mavlink.MAVError:
                continue
            for m in msgs:
                if m.get_type() == "BAD_DATA":
                    continue
                self.received += 1
                if self.latency_s:
                    heapq.heappush(self._delayed_in, (now + self.latency_s, next(self._n), m))
                else:
                    out.append(m)
        while self._delayed_in and self._delayed_in[0][0] <= now:
            out.append(heapq.heappop(self._delayed_in)[2])
        for addr, seen in list(self.peers.items()):
            if now - seen > PEER_EXPIRY_S:
                del self.peers[addr]
        return out

    # --- sending -------------------------------------------------------------------------
    def write(self, data: bytes) -> None:
        """Send one packed message to every peer (the `file` of a pymavlink MAVLink)."""
        if self.outage():
            self.lost += 1
            return
        if self.loss and self.rng.random() < self.loss:
            self.lost += 1
            return
        if self.latency_s:
            heapq.heappush(self._delayed_out, (time.monotonic() + self.latency_s,
                                               next(self._n), bytes(data)))
            return
        self._send_now(data)

    def flush(self) -> None:
        """Send the delayed datagrams that are due."""
        now = time.monotonic()
        while self._delayed_out and self._delayed_out[0][0] <= now:
            self._send_now(heapq.heappop(self._delayed_out)[2])

    def _send_now(self, data: bytes) -> None:
        for addr in set(self.peers) | self.fixed_peers:
            try:
                self.sock.sendto(data, addr)
                self.sent += 1
            except OSError:
                pass
