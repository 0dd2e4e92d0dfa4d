"""The neutral transport package: registry and codec, the in-process FIFO it took over from
gpgp (plans unchanged), and the Zenoh transport with GPGP agents in threads of one process:
the same plan as in process, also when messages are lost or late; silent and vanished
agents end planning with an error naming them."""

from __future__ import annotations

import threading
import time

import pytest

from conftest import MISSIONS
from planner.gpgp import transport as gpgp_transport
from planner.gpgp.messages import Commitments, Hello, Schedules
from planner.mission import load_mission
from planner.problem import derive_problem
from planner.solvers import SolveOptions, plan_mission
from transport import InProcessTransport, MESSAGES, TransportError
from transport.base import Envelope
from transport.registry import MessageRegistry


def test_gpgp_imports_the_neutral_transport():
    assert gpgp_transport.InProcessTransport is InProcessTransport
    assert gpgp_transport.TransportError is TransportError
    assert {"Hello", "Assessment", "Decisions", "Commitments", "Schedules",
            "TradeProposals"} <= set(MESSAGES.names())


def test_envelope_round_trip_and_refusals():
    env = Envelope("uav1", "abc123", 7, ("uav2",), True, Hello("uav1", "uav", 1))
    assert MESSAGES.loads(MESSAGES.dumps(env)) == env
    with pytest.raises(TransportError, match="unknown message type 'Gossip'"):
        MESSAGES.loads(b'{"v":1,"from":"x","session":"s","seq":1,"to":[],"retry":false,'
                       b'"msg":{"type":"Gossip","sender":"x"}}')
    with pytest.raises(TransportError, match="undecodable"):
        MESSAGES.loads(b"\xff{")
    with pytest.raises(TransportError, match="not registered"):
        MessageRegistry().encode(Hello("uav1"))


def test_registry_refuses_a_second_type_of_the_same_name():
    class Hello:                                     # noqa: F811 - the point of the test
        pass
    with pytest.raises(ValueError, match="registered twice"):
        MESSAGES.register([Hello], lambda d: None)


@pytest.mark.parametrize("name", ["paper_mission1", "paper_mission2"])
def test_in_process_plans_unchanged_by_the_wire(name):
    """Through the JSON codec or not, the plan is the same (and poll() is run())."""
    mission = load_mission(MISSIONS / f"{name}.yaml")
    plain, r1 = plan_mission(mission, "gpgp", SolveOptions())
    wired, r2 = plan_mission(mission, "gpgp", SolveOptions(params={"wire": True}))
    assert plain.agents == wired.agents and plain.bricks == wired.bricks
    assert r1.info["messages"] == r2.info["messages"]


def test_in_process_counts_bytes_on_the_wire():
    t = InProcessTransport(wire=True)
    got = []
    t.register("a", got.append)
    t.register("b", got.append)
    t.broadcast(Hello("a", "uav", 1))
    assert t.poll() == 1 and got == [Hello("a", "uav", 1)]
    assert t.bytes == len(b'{"sender":"a","agent_type":"uav","carry_capacity":1,"ready_s":0.0,'
                          b'"type":"Hello"}')


# ---------------------------------------------------------------- Zenoh, agents in threads
zenoh = pytest.importorskip("zenoh")

from planner.gpgp.assemble import AgentSchedule, assemble_plan  # noqa: E402
from planner.gpgp.network import NetParams, NetworkPlanningError, plan_agent, slot  # noqa: E402
from planner.gpgp.params import GpgpParams  # noqa: E402
from transport.liveness import Liveness  # noqa: E402
from transport.zenoh_transport import (ZenohSettings, ZenohTransport, new_session_id,  # noqa: E402
                                       open_session, unused_tcp_port)


class Lossy(ZenohTransport):
    """Test-only: drops or delays chosen outgoing messages (never a retry or an answer)."""

    def __init__(self, *args, drop=lambda m: False, delay=lambda m: 0.0, **kw):
        super().__init__(*args, **kw)
        self.drop, self.delay = drop, delay
        self.dropped = self.delayed = 0

    def _put(self, key, message, to, retry):
        if not retry and not to and self.drop(message):
            self.dropped += 1
            self._seq += 1
            return
        wait = 0.0 if retry or to else self.delay(message)
        if wait:
            self.delayed += 1
            threading.Timer(wait, ZenohTransport._put, (self, key, message, to, retry)).start()
            return
        super()._put(key, message, to, retry)


class Team:
    """Zenoh sessions of a team in one process (full mesh on loopback)."""

    def __init__(self, mission_id, team):
        self.mission_id, self.team = mission_id, tuple(sorted(team))
        ports = [unused_tcp_port() for _ in self.team]
        self.sessions = {}
        for k, a in enumerate(self.team):
            self.sessions[a] = open_session(ZenohSettings(
                listen=(f"tcp/127.0.0.1:{ports[k]}",),
                connect=tuple(f"tcp/127.0.0.1:{p}" for p in ports[:k])))
        self.parts = []

    def agent(self, a, cls=ZenohTransport, **kw):
        sid = new_session_id()
        t = cls(self.sessions[a], self.mission_id, a, self.team, "plan", sid, slot=slot, **kw)
        live = Liveness(self.sessions[a], self.mission_id, a, sid)
        self.parts += [live, t]
        return t, live

    def close(self):
        for p in self.parts:
            p.close()
        for s in self.sessions.values():
            s.close()


def run_threads(problem, transports, net):
    out, errors = {}, {}

    def one(a):
        t, live = transports[a]
        try:
            out[a] = plan_agent(problem, a, t, live, GpgpParams(), "mortar", 0, net)
        except NetworkPlanningError as exc:
            errors[a] = str(exc)
    threads = [threading.Thread(target=one, args=(a,)) for a in transports]
    for th in threads:
        th.start()
    for th in threads:
        th.join(60)
    return out, errors


def as_schedules(mission, outcomes):
    return [AgentSchedule(o.agent, mission.name, mission.sha256,
                          {"name": "gpgp", "variant": "mortar", "seed": 0, "params": {}},
                          o.final, o.info, o.transport,
                          {"started_unix": o.started_unix, "finished_unix": o.finished_unix})
            for o in outcomes.values()]


@pytest.fixture
def mission1():
    return load_mission(MISSIONS / "paper_mission1.yaml")


def test_lost_and_late_messages_cost_retries_not_the_plan(mission1):
    problem = derive_problem(mission1)
    reference, _ = plan_mission(mission1, "gpgp", SolveOptions(model=problem.model))
    team = Team("t-loss", [a.id for a in problem.agents])
    try:
        seen = {}

        def drop(m):             # uav2 loses its Hello, commit round 2 and final schedule
            if isinstance(m, (Hello, Schedules)):
                seen[type(m).__name__] = seen.get(type(m).__name__, 0) + 1
                return seen[type(m).__name__] == 1
            return isinstance(m, Commitments) and m.round == 2

        transports = {"uav1": team.agent("uav1"),
                      "uav2": team.agent("uav2", Lossy, drop=drop),
                      "ugv1": team.agent("ugv1", Lossy, delay=lambda m: 0.6 if isinstance(
                          m, Commitments) and m.round == 1 else 0.0)}
        out, errors = run_threads(problem, transports,
                                  NetParams(join_s=10, retry_s=0.3, timeout_s=8, linger_s=3))
    finally:
        team.close()
    assert errors == {}
    t = {a: transports[a][0] for a in transports}
    assert t["uav2"].dropped == 3 and t["ugv1"].delayed == 1
    assert sum(x.stats["retries"] for x in t.values()) >= 2
    assert sum(x.stats["answers"] for x in t.values()) >= 1
    assert sum(x.stats["duplicates"] for x in t.values()) >= 1     # the late one came too
    plan = assemble_plan(mission1, as_schedules(mission1, out), problem)
    assert plan.agents == reference.agents and plan.bricks == reference.bricks


def test_a_silent_agent_is_named(mission1):
    """ugv1 is up (its token is there) but never speaks: the others stop, naming it."""
    problem = derive_problem(mission1)
    team = Team("t-silent", [a.id for a in problem.agents])
    try:
        transports = {a: team.agent(a) for a in ("uav1", "uav2")}
        team.agent("ugv1")
        started = time.monotonic()
        out, errors = run_threads(problem, transports,
                                  NetParams(join_s=10, retry_s=0.3, timeout_s=1.5))
        took = time.monotonic() - started
    finally:
        team.close()
    assert out == {} and set(errors) == {"uav1", "uav2"}
    for text in errors.values():
        assert "no progress for 1.5 s in phase discovery" in text
        assert "silent: ugv1" in text
    assert took < 10


def test_an_agent_that_leaves_is_named_at_once(mission1):
    problem = derive_problem(mission1)
    team = Team("t-leave", [a.id for a in problem.agents])
    try:
        transports = {a: team.agent(a) for a in ("uav1", "uav2")}
        _t, ghost = team.agent("ugv1")
        for _t, live in transports.values():             # both see the whole team first
            assert live.wait(lambda alive: len(alive) == 3, 10)
        threading.Timer(1.0, ghost.close).start()       # its token goes, it never spoke
        started = time.monotonic()
        out, errors = run_threads(problem, transports,
                                  NetParams(join_s=10, retry_s=0.3, timeout_s=20))
        took = time.monotonic() - started
    finally:
        team.close()
    assert set(errors) == {"uav1", "uav2"}
    assert all("ugv1 left during planning" in e for e in errors.values())
    assert took < 5                                     # far below the 20 s timeout


def test_a_restarted_agent_is_a_new_participant():
    team = Team("t-restart", ["a1", "a2"])
    try:
        t1, _ = team.agent("a1")
        got = []
        t1.register("a1", got.append)
        old = ZenohTransport(team.sessions["a2"], "t-restart", "a2", team.team, "plan", "old")
        t1.admit("a2", "old")
        new = ZenohTransport(team.sessions["a2"], "t-restart", "a2", team.team, "plan", "new")
        team.parts += [old, new]
        time.sleep(0.3)
        old.broadcast(Hello("a2", "uav", 1))
        new.broadcast(Hello("a2", "uav", 1))
        deadline = time.monotonic() + 3
        while time.monotonic() < deadline and not (got and t1.refused):
            t1.poll(0.05)
    finally:
        team.close()
    assert got == [Hello("a2", "uav", 1)]
    assert len(t1.refused) == 1 and "new session new" in t1.refused[0]
