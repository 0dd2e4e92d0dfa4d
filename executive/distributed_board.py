"""The Board of one robot's process, replicated over a network transport.

Every mutation a runner makes (start, finish, fail, rendezvous arrival, airspace request,
grant, release) is one `BoardEvent`, numbered per sender, and is broadcast; peers' events
are applied in `poll()`, per sender in order.  Every piece of state is a fold over the set
of events (each action is started/finished/failed by its one owner; a rendezvous is the set
of its arrivals; releases only grow), so applying an event twice, or events of different
senders in any order, gives the same board.

Delivery: each process broadcasts a `BoardBeat` every BEAT_S wall seconds with its
position, the number of its last event and, per peer, how many of that peer's events it
holds without a gap.  A sender re-sends (straight to the peer) what a peer's beat says is
missing, so a lost event costs one beat.  Positions travel only in beats (latest wins).

Rendezvous: an arrival carries the arrival time on the shared mission clock; once every
member has arrived, each process sets the common start to the latest arrival + `lead_s`
(a few network delays), the same number everywhere.

Airspace: the runners' leases (executive/airspace.py) are kept in a `NetAirspace`, whose
zone uses are granted only with this agent's column claim, and claims follow
executive/distributed_airspace.py's rule (release events only), plus the check that no
other vehicle stands in the column (replicated positions).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from typing import Any

from executive.distributed_airspace import Claim, NetAirspace, blockers, granted
from executive.events import Board, Rendezvous
from transport.registry import MESSAGES

BEAT_S = 0.1                 # wall seconds between beats
RESEND_S = 0.2               # wall seconds between re-sends to one peer
RESEND_MAX = 64              # events per re-send


@dataclass(frozen=True)
class BoardEvent:
    sender: str
    n: int                                  # 1, 2, ... per sender (and session)
    kind: str                               # ready refused start finish fail meet request
    #                                         grant release bye
    key: str = ""                           # action id / rendezvous key
    t: float = 0.0                          # mission clock (ready: unix time)
    detail: str = ""
    members: tuple[str, ...] = ()
    duration: float = 0.0
    index: int = -1                         # claim index (request, grant, release)
    xy: tuple[float, float] | None = None
    version: int = 1                        # plan version (claims, halt, idle)

    def to_dict(self) -> dict[str, Any]:
        d = {"type": "BoardEvent", "sender": self.sender, "n": self.n, "kind": self.kind}
        for name, default in (("key", ""), ("t", 0.0), ("detail", ""), ("duration", 0.0),
                              ("index", -1), ("version", 1)):
            value = getattr(self, name)
            if value != default:
                d[name] = value
        if self.members:
            d["members"] = list(self.members)
        if self.xy is not None:
            d["xy"] = list(self.xy)
        return d

    @staticmethod
    def from_dict(d: dict[str, Any]) -> "BoardEvent":
        xy = d.get("xy")
        return BoardEvent(str(d["sender"]), int(d["n"]), str(d["kind"]), str(d.get("key", "")),
                          float(d.get("t", 0.0)), str(d.get("detail", "")),
                          tuple(str(m) for m in d.get("members", ())),
                          float(d.get("duration", 0.0)), int(d.get("index", -1)),
                          None if xy is None else (float(xy[0]), float(xy[1])),
                          int(d.get("version", 1)))


@dataclass(frozen=True)
class BoardBeat:
    sender: str
    last: int                               # the sender's last event number
    acks: dict[str, int]                    # peer -> its events held without a gap
    pos: tuple[float, float, float] | None = None

    def to_dict(self) -> dict[str, Any]:
        d = {"type": "BoardBeat", "sender": self.sender, "last": self.last,
             "acks": dict(self.acks)}
        if self.pos is not None:
            d["pos"] = [round(v, 3) for v in self.pos]
        return d

    @staticmethod
    def from_dict(d: dict[str, Any]) -> "BoardBeat":
        pos = d.get("pos")
        return BoardBeat(str(d["sender"]), int(d["last"]),
                         {str(k): int(v) for k, v in dict(d["acks"]).items()},
                         None if pos is None else tuple(float(v) for v in pos))


MESSAGES.register([BoardEvent], BoardEvent.from_dict)
MESSAGES.register([BoardBeat], BoardBeat.from_dict)


@dataclass
class Meeting:
    times: dict[str, float] = field(default_factory=dict)     # agent -> arrival (clock)


class NetBoard(Board):
    """This agent's replica of the Board; `poll()` sends beats and applies peers' events."""

    def __init__(self, me: str, team: tuple[str, ...], transport, claims: list[Claim] = (),
                 lead_s: float = 0.5, wall=time.monotonic, airspace: NetAirspace | None = None):
        super().__init__()
        self.me = me
        # columns claimed / wanted: agent -> (xy, brick); claims for one brick never conflict
        self.claims: dict[str, tuple[tuple[float, float], str]] = {}
        self.requests: dict[str, tuple[tuple[float, float], str]] = {}
        self.claim_radius_m = 2.0
        self.airspace = airspace if airspace is not None else NetAirspace()
        self.airspace.board = self
        self.team = tuple(sorted(team))
        self.peers_ = tuple(a for a in self.team if a != me)
        self.transport = transport
        self.lead_s = lead_s
        self.wall = wall
        self.version = 1                              # the plan version flown
        self.claim_list = list(claims)
        self.blocking = blockers(self.claim_list, self.claim_radius_m)
        self._released: dict[int, set[int]] = {}      # plan version -> claims released
        self.held: set[int] = set()                   # my claims granted, not released
        self._requested: set[int] = set()
        self.mine: list[BoardEvent] = []
        self.have: dict[str, int] = {p: 0 for p in self.peers_}
        self._buffer: dict[str, dict[int, BoardEvent]] = {p: {} for p in self.peers_}
        self.peer_last: dict[str, int] = {p: 0 for p in self.peers_}
        self.acked: dict[str, int] = {p: 0 for p in self.peers_}   # my events each peer holds
        self._resent: dict[str, float] = {p: -1e9 for p in self.peers_}
        self._beat_t = -1e9
        self._meet_times: dict[str, Meeting] = {}
        self.ready_at: dict[str, float] = {}          # agent -> unix time it was ready
        self.refusals: dict[str, str] = {}
        self.byes: dict[str, str] = {}
        self.failures: list[tuple[str, str, str]] = []  # (agent, action, reason) of peers
        self.halts: dict[int, dict[str, dict]] = {}     # version -> agent -> its halt
        self.idle: dict[int, set[str]] = {}             # version -> agents done with it
        self.events_of: dict[str, list[BoardEvent]] = {p: [] for p in self.peers_}
        self.cut: set[str] = set()                      # peers whose events are no longer taken
        self.stats = {"events": 0, "applied": 0, "duplicates": 0, "resent": 0, "beats": 0}
        self.holding_joint = lambda: False      # set by the flight: my vehicle holds a joint brick
        transport.register(me, self._receive)

    # ------------------------------------------------------------------ publishing
    def _emit(self, kind: str, **fields) -> BoardEvent:
        ev = BoardEvent(self.me, len(self.mine) + 1, kind, **fields)
        self.mine.append(ev)
        self.stats["events"] += 1
        self.transport.broadcast(ev)
        return ev

    def announce_ready(self, unix_t: float) -> None:
        self.ready_at[self.me] = unix_t
        self._emit("ready", t=unix_t)

    def refuse(self, reason: str) -> None:
        self.refusals[self.me] = reason
        self._emit("refused", detail=reason)

    @property
    def released(self) -> set[int]:
        """The claims of the current plan version released so far."""
        return self._released.setdefault(self.version, set())

    def halt(self, t: float, data: dict) -> None:
        """I stopped for a re-plan: my view (position, carried brick, relayed events)."""
        ev = self._emit("halt", t=t, detail=json.dumps(data, separators=(",", ":")),
                        version=self.version)
        self.halts.setdefault(self.version, {})[self.me] = json.loads(ev.detail)

    def say_idle(self) -> None:
        self.idle.setdefault(self.version, set()).add(self.me)
        self._emit("idle", version=self.version)

    def relay_of(self, agent: str) -> list[dict]:
        """The events of `agent` I hold (for survivors to agree on what a lost one did)."""
        return [e.to_dict() for e in self.events_of.get(agent, [])]

    def absorb(self, events: list[dict]) -> None:
        """Take relayed events (de-duplicated and ordered like any other)."""
        for d in events:
            self._event(BoardEvent.from_dict(d))

    def new_version(self, version: int, claims: list[Claim]) -> None:
        """Fly plan `version` from now: its claims; rendezvous keys carry the version."""
        self.version = version
        self.claim_list = list(claims)
        self.blocking = blockers(self.claim_list, self.claim_radius_m)
        self.held = set()
        self._requested = set()
        self.claims.clear()
        self.requests.clear()
        # my claims whose action was done under an earlier version (a carried brick's GP,
        # a GW flown before the re-plan): no claim() will come for them, so they are
        # released now if their hold is over too (PU / PD done), else held until my next
        # free() — otherwise a later claim would wait for their release for ever
        for c in self.claim_list:
            if c.agent != self.me or c.action not in self.finished:
                continue
            end = c.action.replace("/GP/", "/PU/").replace("/GW/", "/PD/")
            if end in self.finished:
                self.released.add(c.index)
                self._emit("release", index=c.index, version=self.version)
            else:
                self.held.add(c.index)
                self.claims[self.me] = (c.xy, c.brick)
                self._emit("grant", index=c.index, xy=c.xy, key=c.brick, version=self.version)

    def bye(self, detail: str) -> None:
        self.byes[self.me] = detail
        self._emit("bye", detail=detail)

    # ------------------------------------------------------------------ Board mutations
    def start(self, action_id: str, t: float) -> None:
        super().start(action_id, t)
        self._emit("start", key=action_id, t=t)

    def finish(self, action_id: str, t: float) -> None:
        super().finish(action_id, t)
        self._emit("finish", key=action_id, t=t)

    def fail(self, action_id: str, reason: str) -> None:
        super().fail(action_id, reason)
        self._emit("fail", key=action_id, detail=reason)

    def meet(self, key: str, agent: str, members: tuple[str, ...], now: float,
             duration: float = 0.0) -> Rendezvous:
        key = f"v{self.version}:{key}"          # a re-plan starts every rendezvous afresh
        r = self.meetings.get(key)
        first = r is None or agent not in r.arrived
        r = self._arrive(key, agent, tuple(members), now, duration)
        if first and agent == self.me:
            self._emit("meet", key=key, t=now, members=tuple(sorted(r.members)),
                       duration=duration)
        return r

    def _arrive(self, key, agent, members, t, duration) -> Rendezvous:
        r = self.meetings.get(key)
        if r is None:
            r = self.meetings[key] = Rendezvous(frozenset(members) | {agent})
        times = self._meet_times.setdefault(key, Meeting()).times
        if agent not in r.arrived:
            r.arrived[agent] = duration
            times[agent] = t
        if r.start_t is None and set(r.arrived) >= r.members:
            r.start_t = max(times.values()) + self.lead_s
            r.duration = max(r.arrived.values())
        return r

    # ------------------------------------------------------------------ airspace
    def partners(self, brick: str) -> set[str]:
        """The agents the plan gives `brick` to (a joint brick's pair).  They stand 1.2 m
        apart carrying it, so one never keeps the other's claim from being granted; taken
        from the plan, not from the partner's request, which may not have arrived yet."""
        return {c.agent for c in self.claim_list if c.brick == brick}

    def _my_claim(self, brick: str | None) -> Claim | None:
        for c in self.claim_list:
            if c.agent == self.me and c.brick == brick and c.index not in self.released:
                return c
        return None

    def claim(self, agent: str, xy, brick: str) -> bool:
        if agent != self.me:
            raise ValueError(f"{self.me}'s board cannot claim for {agent}")
        c = self._my_claim(brick)
        if c is None:
            raise ValueError(f"{agent} claims airspace for {brick}, which the plan does not "
                             "give it a claim for")
        xy = (float(xy[0]), float(xy[1]))
        if c.index in self.held:
            return True
        mates = self.partners(brick)
        clear = all(other == agent or other in mates or _dist(p, xy) >= self.claim_radius_m
                    for other, p in self.positions.items())
        if granted(c.index, self.blocking, self.released) and clear:
            self.held.add(c.index)
            self.requests.pop(agent, None)
            self.claims[agent] = (xy, brick)
            self._emit("grant", index=c.index, xy=xy, key=brick, version=self.version)
            return True
        self.requests[agent] = (xy, brick)
        if c.index not in self._requested:
            self._requested.add(c.index)
            self._emit("request", index=c.index, xy=xy, key=brick, version=self.version)
        return False

    def free(self, agent: str) -> None:
        if agent != self.me:
            raise ValueError(f"{self.me}'s board cannot free {agent}'s airspace")
        self.claims.pop(agent, None)
        self.requests.pop(agent, None)
        for k in sorted(self.held):
            self.held.discard(k)
            self.released.add(k)
            self._emit("release", index=k, version=self.version)

    def holding(self) -> set[int]:
        return set(self.held)

    def in_the_way(self, agent: str, xy, brick: str | None) -> list[tuple]:
        """As in process, except that a vehicle holding a joint brick never makes way on
        its own (it would pull the brick out of its partner's grip while they hover for a
        re-plan)."""
        if self.holding_joint():
            return []
        spots = [c for a, (c, b) in list(self.claims.items()) + list(self.requests.items())
                 if a != agent and b != brick]
        return [c for c in spots if _dist(c, xy) < self.claim_radius_m + 0.3]

    # ------------------------------------------------------------------ the network
    def poll(self) -> int:
        """Beat if due, then apply what arrived; returns the number of messages handled."""
        now = self.wall()
        if now - self._beat_t >= BEAT_S:
            self._beat_t = now
            self.stats["beats"] += 1
            self.transport.broadcast(BoardBeat(self.me, len(self.mine), dict(self.have),
                                               self.positions.get(self.me)))
        return self.transport.poll(0.0)

    def unacked(self, peers) -> list[str]:
        """Peers (of `peers`) that do not yet hold every event of mine."""
        return [p for p in peers if self.acked.get(p, 0) < len(self.mine)]

    def _receive(self, message) -> None:
        if isinstance(message, BoardBeat):
            self._beat(message)
        elif isinstance(message, BoardEvent):
            self._event(message)

    def _beat(self, b: BoardBeat) -> None:
        p = b.sender
        if p not in self.have:
            return
        if b.pos is not None:
            if self.positions.get(p) != b.pos:
                self.airspace.version += 1    # a column may have come clear: ask again
            self.positions[p] = b.pos
        self.peer_last[p] = max(self.peer_last[p], b.last)
        got = b.acks.get(self.me, 0)
        self.acked[p] = max(self.acked[p], got)
        now = self.wall()
        if got < len(self.mine) and now - self._resent[p] >= RESEND_S:
            self._resent[p] = now
            for ev in self.mine[got:got + RESEND_MAX]:
                self.stats["resent"] += 1
                self.transport.send(ev, p)

    def _event(self, ev: BoardEvent) -> None:
        p = ev.sender
        if p not in self.have or p in self.cut:
            return
        if ev.n <= self.have[p] or ev.n in self._buffer[p]:
            self.stats["duplicates"] += 1
            return
        self._buffer[p][ev.n] = ev
        while self.have[p] + 1 in self._buffer[p]:
            nxt = self._buffer[p].pop(self.have[p] + 1)
            self.have[p] += 1
            self.events_of[p].append(nxt)
            self._apply(nxt)

    def _apply(self, ev: BoardEvent) -> None:
        """Fold one peer event into the board (each sender's events in order)."""
        self.stats["applied"] += 1
        p, k = ev.sender, ev.kind
        if k in ("request", "grant", "release"):
            self.airspace.version += 1        # my waiting requests are looked at again
        if k == "start":
            self.started.setdefault(ev.key, ev.t)
        elif k == "finish":
            self.finished.setdefault(ev.key, ev.t)
        elif k == "fail":
            self.failed.setdefault(ev.key, ev.detail)
            self.failures.append((p, ev.key, ev.detail))
        elif k == "meet":
            self._arrive(ev.key, p, ev.members, ev.t, ev.duration)
        elif k == "request" and ev.version == self.version:
            self.requests[p] = (ev.xy, ev.key)
        elif k == "grant" and ev.version == self.version:
            self.requests.pop(p, None)
            self.claims[p] = (ev.xy, ev.key)
        elif k == "release":
            self._released.setdefault(ev.version, set()).add(ev.index)
            if ev.version == self.version:
                self.claims.pop(p, None)
                self.requests.pop(p, None)
        elif k == "halt":
            data = json.loads(ev.detail)
            self.halts.setdefault(ev.version, {})[p] = data
            for agent, events in data.get("relay", {}).items():
                self.absorb(events)
        elif k == "idle":
            self.idle.setdefault(ev.version, set()).add(p)
        elif k == "ready":
            self.ready_at[p] = ev.t
        elif k == "refused":
            self.refusals[p] = ev.detail
        elif k == "bye":
            self.byes[p] = ev.detail


def _dist(a, b) -> float:
    return ((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2) ** 0.5
