"""One GPGP planning agent in its own process, over a network transport (Zenoh).

`plan_agent` runs the same `PlanningAgent` the in-process engine runs, so the plan is the
same for the same seed; what it adds is what a network needs:

- **join**: wait until every team member's liveliness token is up (one session each),
  and admit exactly those sessions;
- **retries**: when nothing new arrived for `retry_s`, re-broadcast the current phase's
  message marked as a retry; peers answer a retry with their own message of that phase
  and drop repeats (`ZenohTransport` with `slot`), so a lost message costs one retry;
- **timeouts**: no progress for `timeout_s` ends planning with an error naming the agents
  whose message is missing; a team member whose token goes away before it finished ends
  it at once, naming that agent;
- **finish**: after its final schedule an agent says `Finished` and keeps answering
  retries until every peer has finished too (or `linger_s` passes).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from typing import Any

from planner.gpgp.agent import PlanningAgent, ProtocolError, _key
from planner.gpgp.messages import ScheduledTask, Schedules
from planner.gpgp.params import GpgpParams
from planner.gpgp.transport import TransportError
from planner.gpgp.view import subjective_view
from planner.problem import Problem
from transport.registry import MESSAGES


class NetworkPlanningError(Exception):
    """Planning over the network stopped (with the agent to blame, where one is known)."""


@dataclass(frozen=True)
class Finished:
    """'I hold every final schedule': peers may stop answering me once all said it."""

    sender: str

    def to_dict(self) -> dict[str, Any]:
        return {"type": "Finished", "sender": self.sender}

    @staticmethod
    def from_dict(data: dict[str, Any]) -> "Finished":
        return Finished(str(data["sender"]))


MESSAGES.register([Finished], Finished.from_dict)


def slot(message: Any) -> tuple:
    """One message per sender and slot: GPGP's phase (and round); Finished once."""
    return ("finished",) if isinstance(message, Finished) else _key(message)


@dataclass(frozen=True)
class NetParams:
    join_s: float = 30.0        # wait this long for the whole team's tokens
    retry_s: float = 1.0        # re-send my current message after this long without news
    timeout_s: float = 15.0     # give up after this long without news
    linger_s: float = 5.0       # after finishing, answer peers at most this long
    poll_s: float = 0.05


@dataclass
class AgentOutcome:
    agent: str
    session: str
    final: tuple[ScheduledTask, ...]
    info: dict[str, Any]
    transport: dict[str, int]
    started_unix: float
    finished_unix: float
    planning_s: float
    join_s: float
    cpu_s: float
    refused: list[str] = field(default_factory=list)
    finals: dict[str, tuple[ScheduledTask, ...]] = field(default_factory=dict)  # every agent's
    sessions: dict[str, str] = field(default_factory=dict)   # agent -> session admitted


def _cpu() -> float:
    t = os.times()
    return t.user + t.system


def plan_agent(problem: Problem, agent_id: str, transport, liveness, params: GpgpParams,
               variant: str = "mortar", seed: int = 0,
               net: NetParams = NetParams()) -> AgentOutcome:
    """Plan as `agent_id` with its peers; NetworkPlanningError if that cannot finish."""
    team = tuple(sorted(a.id for a in problem.agents))
    cpu0 = _cpu()
    t_join = time.monotonic()
    sessions = _join(agent_id, team, liveness, net.join_s)
    for peer, session in sessions.items():
        if peer != agent_id:
            transport.admit(peer, session)
    if sessions.get(agent_id) != transport.session_id:
        raise NetworkPlanningError(f"{agent_id}: my own liveliness token is not the one up "
                                   f"({sessions.get(agent_id)} != {transport.session_id})")
    started_unix, t0 = time.time(), time.monotonic()
    join_s = t0 - t_join
    agent = PlanningAgent(subjective_view(problem, agent_id), transport, params, variant, seed)
    finished: set[str] = set()
    have_final: set[str] = set()
    finals: dict[str, tuple[ScheduledTask, ...]] = {}

    def handle(message: Any) -> None:
        if isinstance(message, Finished):
            finished.add(message.sender)
            return
        if isinstance(message, Schedules):
            have_final.add(message.sender)
            if message.stage == "final":
                finals[message.sender] = tuple(message.tasks)
        agent.handle(message)

    transport.register(agent_id, handle)
    seen_events = len(liveness.events())
    try:
        agent.start()
        last_news = last_try = time.monotonic()
        while agent.phase != "done":
            got = transport.poll(net.poll_s)
            now = time.monotonic()
            seen_events = _check_gone(liveness, sessions, seen_events, agent_id,
                                      have_final | finished, agent, t0)
            if got:
                last_news = last_try = now
            elif now - last_news >= net.timeout_s:
                missing = _missing(agent)
                raise NetworkPlanningError(
                    f"{agent_id}: no progress for {net.timeout_s:g} s in phase {agent.phase}: "
                    f"waiting for {agent.waiting_for()} ({transport.stats['retries']} retries "
                    f"sent); silent: {', '.join(missing) or 'nobody'}")
            elif now - last_try >= net.retry_s:
                transport.resend()
                last_try = now
    except (ProtocolError, TransportError) as exc:
        raise NetworkPlanningError(f"{agent_id}: {exc}") from None
    finished_unix, t1 = time.time(), time.monotonic()
    transport.broadcast(Finished(agent_id))
    _linger(transport, liveness, sessions, team, agent_id, finished, net)
    info = {"protocol": "discovery, assessments, complex and simple redundancy"
                        + (", trade" if agent.trade else "") + ", commitments",
            "r2": agent.r2_mode, "delta": agent.delta, **agent.stats}
    if agent.order is not None:          # the zone model's brick priority order (agreed)
        info["priority_order"] = [problem.bricks[k].id for k in agent.order]
    return AgentOutcome(agent_id, transport.session_id, agent.final or (), info,
                        dict(transport.stats), started_unix, finished_unix, t1 - t0, join_s,
                        _cpu() - cpu0, list(transport.refused),
                        {**finals, agent_id: tuple(agent.final or ())}, dict(sessions))


def _join(me: str, team: tuple[str, ...], liveness, timeout: float) -> dict[str, str]:
    """Every member's one session, once all tokens are up; error naming who is missing."""
    ok = liveness.wait(lambda alive: all(len(alive.get(a, ())) == 1 for a in team), timeout)
    alive = liveness.alive()
    if not ok:
        missing = [a for a in team if not alive.get(a)]
        twice = [f"{a} ({', '.join(alive[a])})" for a in team if len(alive.get(a, ())) > 1]
        why = []
        if missing:
            why.append(f"no liveliness token from {', '.join(missing)}")
        if twice:
            why.append(f"several processes claim {'; '.join(twice)}")
        raise NetworkPlanningError(f"{me}: the team did not assemble within {timeout:g} s: "
                                   + "; ".join(why))
    return {a: alive[a][0] for a in team}


def _check_gone(liveness, sessions: dict[str, str], start: int, me: str, done: set[str],
                agent: PlanningAgent, t0: float) -> int:
    events = liveness.events(start)
    for e in events:
        if e.kind == "leave" and sessions.get(e.agent) == e.session and e.agent != me \
                and e.agent not in done:
            raise NetworkPlanningError(
                f"{me}: {e.agent} left during planning (its liveliness token went away "
                f"{e.mono_time - t0:.2f} s after the start, in my phase {agent.phase})")
    return start + len(events)


def _missing(agent: PlanningAgent) -> list[str]:
    text = agent.waiting_for()
    _, _, who = text.partition(" from ")
    return [a.strip() for a in who.split(",") if a.strip() and a.strip() != "nobody"]


def _linger(transport, liveness, sessions, team, me, finished: set[str], net: NetParams) -> None:
    """Answer peers' retries until all of them finished, left, or `linger_s` passed."""
    deadline = time.monotonic() + net.linger_s
    while time.monotonic() < deadline:
        alive = liveness.alive()
        if all(a == me or a in finished or sessions[a] not in alive.get(a, ()) for a in team):
            return
        transport.poll(net.poll_s)
