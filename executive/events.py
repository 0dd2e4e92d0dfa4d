"""What the runners tell each other: actions that really finished (or failed), and
rendezvous points where joint partners wait for each other.

One `Board` is shared by all runners of an execution; it is the only shared state.
Runners are stepped from one thread, so no locks are needed.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class Rendezvous:
    """Partners meet here; the last to arrive fixes the common start and duration."""

    members: frozenset[str]
    arrived: dict[str, float] = field(default_factory=dict)   # agent -> its own duration
    start_t: float | None = None
    duration: float = 0.0

    @property
    def complete(self) -> bool:
        return self.start_t is not None


@dataclass
class Board:
    finished: dict[str, float] = field(default_factory=dict)   # action id -> end time
    started: dict[str, float] = field(default_factory=dict)    # action id -> start time
    failed: dict[str, str] = field(default_factory=dict)       # action id -> reason
    meetings: dict[str, Rendezvous] = field(default_factory=dict)
    # airspace: a UAV claims the column over a pile brick or a slot before it flies in,
    # and frees it once it has climbed out; others wait (and move out of the way).
    # Claims for the same brick (joint partners) never conflict.
    claims: dict[str, tuple[tuple[float, float], str]] = field(default_factory=dict)
    requests: dict[str, tuple[tuple[float, float], str]] = field(default_factory=dict)
    positions: dict[str, tuple[float, float, float]] = field(default_factory=dict)
    claim_radius_m: float = 2.0

    def ready(self, after: tuple[str, ...]) -> bool:
        return all(a in self.finished for a in after)

    def waiting_for(self, after: tuple[str, ...]) -> list[str]:
        return [a for a in after if a not in self.finished]

    def start(self, action_id: str, t: float) -> None:
        self.started[action_id] = t

    def finish(self, action_id: str, t: float) -> None:
        self.finished[action_id] = t

    def fail(self, action_id: str, reason: str) -> None:
        self.failed[action_id] = reason

    def claim(self, agent: str, xy: tuple[float, float], brick: str) -> bool:
        """Claim the column at `xy` for `brick`: granted when no other agent claims one
        nearby for another brick or stands there; a refused claim stays as a request that
        others make way for."""
        r = self.claim_radius_m
        mates = {a for a, (_, b) in {**self.requests, **self.claims}.items() if b == brick}
        for other, (oxy, b) in self.claims.items():
            if other != agent and b != brick and _dist(oxy, xy) < r:
                self.requests[agent] = (tuple(xy), brick)
                return False
        for other, p in self.positions.items():
            if other != agent and other not in mates and _dist(p, xy) < r:
                self.requests[agent] = (tuple(xy), brick)
                return False
        self.requests.pop(agent, None)
        self.claims[agent] = (tuple(xy), brick)
        return True

    def free(self, agent: str) -> None:
        self.claims.pop(agent, None)
        self.requests.pop(agent, None)

    def in_the_way(self, agent: str, xy, brick: str | None) -> list[tuple]:
        """Columns others claim or want (for another brick) that `xy` is too close to."""
        spots = [c for a, (c, b) in list(self.claims.items()) + list(self.requests.items())
                 if a != agent and b != brick]
        return [c for c in spots if _dist(c, xy) < self.claim_radius_m + 0.3]

    def meet(self, key: str, agent: str, members: tuple[str, ...], now: float,
             duration: float = 0.0) -> Rendezvous:
        """Arrive at rendezvous `key` (idempotent); complete once every member arrived."""
        r = self.meetings.get(key)
        if r is None:
            r = self.meetings[key] = Rendezvous(frozenset(members) | {agent})
        if agent not in r.arrived:
            r.arrived[agent] = duration
        if r.start_t is None and set(r.arrived) >= r.members:
            r.start_t = now
            r.duration = max(r.arrived.values())
        return r


def _dist(a, b) -> float:
    return ((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2) ** 0.5
