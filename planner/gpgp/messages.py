"""The messages GPGP agents exchange: frozen dataclasses of plain data that round-trip JSON.

`to_dict` gives a JSON-ready dict (tuples become lists, nested records become dicts, with
a "type" tag); `from_dict` rebuilds the exact message.  Records inside messages are
dataclasses too, so a message is self-describing and a network transport can carry it.
"""

from __future__ import annotations

import dataclasses
import functools
import typing
from dataclasses import dataclass
from typing import Any, ClassVar


# ---------------------------------------------------------------- records inside messages
@dataclass(frozen=True)
class Hold:
    """A zone hold of an option: `zones` from `before` s before `action` starts to `after`
    s after it ends."""

    action: str
    zones: tuple[str, ...]
    before: float
    after: float


@dataclass(frozen=True)
class OptionAssessment:
    """One way of doing a task as its carrier(s) assess it: Q, D (per action), C."""

    agents: tuple[str, ...]
    durations: tuple[float, ...]                # GP, PU, GW, PD (joint: longest per action)
    quality: float
    cost: float
    agent_durations: tuple[tuple[float, ...], ...] = ()
    agent_costs: tuple[float, ...] = ()
    holds: tuple[Hold, ...] = ()              # zone model: the option's zone holds


@dataclass(frozen=True)
class Relation:
    """An enables interrelationship: `to` may start once `frm` has ended (+ delay)."""

    frm_brick: str
    frm_action: str
    to_brick: str
    to_action: str
    delay: float = 0.0
    kind: str = ""


@dataclass(frozen=True)
class TaskAssessment:
    brick: str
    order: int
    colour: str
    options: tuple[OptionAssessment, ...]
    relations: tuple[Relation, ...]


@dataclass(frozen=True)
class Rating:
    """The referee's numbers for one candidate (agent or carriers) of a task (or an end)."""

    agents: tuple[str, ...]
    end: int                                    # subtask (end) index; -1 for a whole task
    R: float
    r1: float
    r2: float
    total: float


@dataclass(frozen=True)
class Decision:
    brick: str
    agents: tuple[str, ...]                     # the chosen option's carriers
    ratings: tuple[Rating, ...] = ()


@dataclass(frozen=True)
class Commitment:
    """"Brick b's action will end at t" (promised by one of b's carriers)."""

    brick: str
    action: str
    end: float


@dataclass(frozen=True)
class Ready:
    """Carrier `agent` can start joint brick b at `time` (common start = max of carriers)."""

    brick: str
    agent: str
    time: float


@dataclass(frozen=True)
class ScheduledTask:
    brick: str
    agents: tuple[str, ...]
    starts: tuple[float, ...]


@dataclass(frozen=True)
class Move:
    brick: str
    agents: tuple[str, ...]                     # the option the brick moves to


@dataclass(frozen=True)
class Proposal:
    kind: str                                   # "reassign" | "swap" | "pair" | "market" | "plan"
    moves: tuple[Move, ...]
    gain: float
    order: tuple[str, ...] = ()                 # zone model: a new priority order (brick ids)


# ---------------------------------------------------------------- messages
@dataclass(frozen=True)
class Message:
    sender: str
    phase: ClassVar[str] = ""

    def to_dict(self) -> dict[str, Any]:
        out = _encode(self)
        out["type"] = type(self).__name__
        return out

    @staticmethod
    def from_dict(data: dict[str, Any]) -> "Message":
        data = dict(data)
        kind = MESSAGE_TYPES.get(data.pop("type", None))
        if kind is None:
            raise ValueError(f"unknown message type in {data!r}")
        return _decode(kind, data)


@dataclass(frozen=True)
class Hello(Message):
    phase: ClassVar[str] = "discovery"
    agent_type: str = ""
    carry_capacity: int = 1
    ready_s: float = 0.0                        # re-planning: when the agent can start


@dataclass(frozen=True)
class Assessment(Message):
    phase: ClassVar[str] = "assessment"
    tasks: tuple[TaskAssessment, ...] = ()


@dataclass(frozen=True)
class Decisions(Message):
    phase: ClassVar[str] = "redundancy"
    stage: str = ""                             # "complex" | "simple"
    decisions: tuple[Decision, ...] = ()


@dataclass(frozen=True)
class Commitments(Message):
    phase: ClassVar[str] = "commitments"
    round: int = 0
    changed: bool = True
    ends: tuple[Commitment, ...] = ()
    ready: tuple[Ready, ...] = ()


@dataclass(frozen=True)
class Schedules(Message):
    phase: ClassVar[str] = "schedules"
    stage: str = "final"
    tasks: tuple[ScheduledTask, ...] = ()


@dataclass(frozen=True)
class TradeProposals(Message):
    phase: ClassVar[str] = "trade"
    round: int = 0
    proposals: tuple[Proposal, ...] = ()
    work: int = 0                               # brick timings the sender spent so far


MESSAGE_TYPES: dict[str, type] = {t.__name__: t for t in
                                  (Hello, Assessment, Decisions, Commitments, Schedules,
                                   TradeProposals)}


# ---------------------------------------------------------------- codec
def _encode(value: Any) -> Any:
    if dataclasses.is_dataclass(value):
        return {f.name: _encode(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, (tuple, list)):
        return [_encode(v) for v in value]
    return value


@functools.lru_cache(maxsize=None)
def _hints(kind: type) -> dict[str, Any]:
    """A record's field types, resolved once (resolving them is most of the decode time)."""
    return typing.get_type_hints(kind)


def _decode(kind: Any, data: Any) -> Any:
    if dataclasses.is_dataclass(kind):
        hints = _hints(kind)
        return kind(**{f.name: _decode(hints[f.name], data[f.name])
                       for f in dataclasses.fields(kind) if f.name in data})
    origin = typing.get_origin(kind)
    if origin is tuple:
        args = typing.get_args(kind)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_decode(args[0], v) for v in data)
        return tuple(_decode(a, v) for a, v in zip(args, data))
    if kind is float:
        return float(data)
    return data
