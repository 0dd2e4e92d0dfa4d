"""What the runners tell each other: actions that really finished (or failed), rendezvous
points where joint partners wait for each other, and the airspace leases
(executive/airspace.py) that keep vehicles apart.

One `Board` is shared by all runners of an execution; it is the only shared state.
Runners are stepped from one thread, so no locks are needed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from executive.airspace import Airspace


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
    # airspace: every vehicle holds leases covering where it is and where it is going;
    # a lease is granted only clear of every other vehicle's (executive/airspace.py)
    airspace: Airspace = field(default_factory=Airspace)
    positions: dict[str, tuple[float, float, float]] = field(default_factory=dict)

    def free(self, agent: str, where=None) -> None:
        """A vehicle out of the team (dead, lost, landing): its request is withdrawn, its
        zone uses are given back, and its leases shrink to where it stays (`where`, its
        last known position: its failsafe holds or lands it there) — others keep clear."""
        self.airspace.retire(agent, where)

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

