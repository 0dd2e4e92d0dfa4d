"""The replicated Board under message delay and loss (a test-only transport that delays,
drops and reorders): airspace claims are never held by two agents at once, every event
reaches every peer in the end, and a rendezvous gets the same start everywhere."""

from __future__ import annotations

import random

import pytest

from executive.distributed_airspace import Claim, blockers, claim_table
from executive.distributed_board import BoardEvent, NetBoard
from transport.base import Transport
from transport.registry import MESSAGES


class Hub:
    """Test-only network: every message goes through the wire codec and arrives after a
    random delay (so out of order), or never (loss); time is the test's."""

    def __init__(self, seed: int, loss: float, max_delay: float):
        self.rng = random.Random(seed)
        self.loss, self.max_delay = loss, max_delay
        self.now = 0.0
        self.inbox: dict[str, list[tuple[float, bytes]]] = {}
        self.sent = self.dropped = 0

    def endpoint(self, agent: str, team: tuple[str, ...]) -> "HubTransport":
        self.inbox[agent] = []
        return HubTransport(self, agent, team)

    def put(self, sender: str, to: tuple[str, ...], message) -> None:
        from transport.base import Envelope
        data = MESSAGES.dumps(Envelope(sender, "s", 0, to, False, message))
        for a in to:
            self.sent += 1
            if self.rng.random() < self.loss:
                self.dropped += 1
                continue
            self.inbox[a].append((self.now + self.rng.uniform(0, self.max_delay), data))


class HubTransport(Transport):
    def __init__(self, hub: Hub, agent: str, team):
        self.hub, self.id, self.team = hub, agent, tuple(team)
        self.handler = None

    def register(self, agent_id, handler):
        self.handler = handler

    def send(self, message, to):
        self.hub.put(self.id, (to,), message)

    def broadcast(self, message):
        self.hub.put(self.id, tuple(a for a in self.team if a != self.id), message)

    def peers(self):
        return self.team

    def poll(self, timeout=0.0):
        box = self.hub.inbox[self.id]
        due = [m for m in box if m[0] <= self.hub.now]
        box[:] = [m for m in box if m[0] > self.hub.now]
        for _, data in due:
            self.handler(MESSAGES.loads(data).message)
        return len(due)


TEAM = ("a", "b", "c")


def claims_in_a_row(n: int, rng: random.Random) -> list[Claim]:
    """n claims over columns 1 m apart (radius 2 m: neighbours overlap), random owners."""
    rows = []
    for k in range(n):
        agent = TEAM[k % 3]
        rows.append(Claim(k, agent, f"{agent}/GP/x{k}", f"x{k}",
                          (float(rng.randrange(4)), 0.0), float(k)))
    return rows


@pytest.mark.parametrize("seed,loss,delay", [(1, 0.0, 0.5), (2, 0.3, 0.5), (3, 0.5, 2.0),
                                             (4, 0.2, 5.0)])
def test_claims_are_never_held_twice_under_delay_and_loss(seed, loss, delay):
    rng = random.Random(seed)
    hub = Hub(seed, loss, delay)
    claims = claims_in_a_row(18, rng)
    block = blockers(claims, 2.0)
    assert any(block.values())                # the scenario has real conflicts
    boards = {a: NetBoard(a, TEAM, hub.endpoint(a, TEAM), claims, wall=lambda: hub.now)
              for a in TEAM}
    todo = {a: [c for c in claims if c.agent == a] for a in TEAM}
    hold_until: dict[str, float] = {}
    overlaps_seen = 0
    for _step in range(20000):
        hub.now += 0.05
        for a, board in boards.items():
            board.poll()
            if a in hold_until:
                if hub.now >= hold_until[a]:
                    board.free(a)
                    del hold_until[a]
                    todo[a].pop(0)
            elif todo[a]:
                c = todo[a][0]
                if board.claim(a, c.xy, c.brick):
                    hold_until[a] = hub.now + rng.uniform(0.1, 1.5)
        held = [(k, a) for a, b in boards.items() for k in b.holding()]
        for k, a in held:
            for j, b in held:
                if j < k:
                    overlaps_seen += j in block[k]
        if not any(todo.values()) and all(
                len(b.released) == len(claims) for b in boards.values()):
            break
    assert overlaps_seen == 0
    assert not any(todo.values()), "every claim was granted in the end (no deadlock)"
    assert all(b.released == set(range(len(claims))) for b in boards.values())
    if loss:
        assert hub.dropped > 0 and sum(b.stats["resent"] for b in boards.values()) > 0


def test_a_rendezvous_starts_at_the_same_time_everywhere():
    hub = Hub(7, 0.3, 1.0)
    boards = {a: NetBoard(a, TEAM, hub.endpoint(a, TEAM), [], lead_s=0.5, wall=lambda: hub.now)
              for a in TEAM}
    ra = boards["a"].meet("B1/GP/transit", "a", ("b",), 10.0, 4.0)
    hub.now = 3.0
    rb = boards["b"].meet("B1/GP/transit", "b", ("a",), 12.5, 5.0)
    for _ in range(400):
        hub.now += 0.05
        for b in boards.values():
            b.poll()
    assert ra.complete and rb.complete
    assert ra.start_t == rb.start_t == 12.5 + 0.5       # the latest arrival + the lead
    assert ra.duration == rb.duration == 5.0
    assert "v1:B1/GP/transit" in boards["c"].meetings    # a bystander folds it in too


def test_events_are_applied_once_and_in_order_per_sender():
    hub = Hub(9, 0.4, 3.0)
    boards = {a: NetBoard(a, TEAM, hub.endpoint(a, TEAM), [], wall=lambda: hub.now)
              for a in TEAM}
    for k in range(30):
        boards["a"].start(f"a/GP/x{k}", float(k))
        boards["a"].finish(f"a/GP/x{k}", k + 0.5)
    boards["b"].fail("b/PU/y", "grasp not confirmed")
    for _ in range(2000):
        hub.now += 0.05
        for b in boards.values():
            b.poll()
    for name in ("b", "c"):
        assert boards[name].finished == boards["a"].finished
        assert boards[name].have["a"] == 60
        assert boards[name].stats["applied"] == 60 + (name == "c")
    assert boards["a"].failures == [("b", "b/PU/y", "grasp not confirmed")]


def test_board_events_survive_the_wire():
    ev = BoardEvent("uav1", 3, "grant", "B1.1", 0.0, "", (), 0.0, 4, (1.5, -2.0))
    assert BoardEvent.from_dict(ev.to_dict()) == ev


def test_the_claim_order_comes_from_the_plan(tmp_path):
    from planner.mission import load_mission
    from planner.solvers import SolveOptions, plan_mission

    from conftest import MISSIONS
    mission = load_mission(MISSIONS / "paper_mission1.yaml")
    plan, _ = plan_mission(mission, "gpgp", SolveOptions())
    configs = {a.id: a for a in mission.agents}
    table = claim_table(plan, configs)
    n = sum(1 for e in plan.agents.values() for a in e["actions"] if a.action in ("GP", "GW"))
    assert len(table) == n and [c.index for c in table] == list(range(n))
    assert [c.use_s for c in table] == sorted(c.use_s for c in table)
    # the same table in another process (another dict order of the configs)
    assert claim_table(plan, dict(reversed(list(configs.items())))) == table


@pytest.mark.parametrize("name", ["paper_mission1", "paper_mission2", "mbzirc2020"])
def test_no_claim_waits_for_one_whose_brick_needs_its_own(name):
    """A claim blocked by a claim for a brick that rests on (or waits for) its own brick is
    a deadlock: the blocker is released only after a PD that needs this brick placed.
    Ordered by the claiming actions' starts, paper_mission1's zone plan had one (ugv1's
    drive to B2.2 starts before the UAV pair's drive to B1.3, which B2.2 rests on)."""
    from planner.mission import load_mission
    from planner.solvers import SolveOptions, plan_mission
    from planner.wall import wall_bricks

    from conftest import MISSIONS
    mission = load_mission(MISSIONS / f"{name}.yaml")
    plan, _ = plan_mission(mission, "gpgp", SolveOptions())
    needs: dict[str, set[str]] = {}
    for b in wall_bricks(mission):          # wall order: lower bricks first
        needs[b.id] = set(b.supports) | set(b.shadows)
        for x in list(needs[b.id]):
            needs[b.id] |= needs[x]
    table = claim_table(plan, {a.id: a for a in mission.agents})
    block = blockers(table, 2.0)
    bad = [(table[k].action, table[j].action) for k, js in block.items() for j in js
           if table[k].brick in needs[table[j].brick]]
    assert bad == []


# ---------------------------------------------------------------- the same over Zenoh links
def test_claims_over_zenoh_links_with_injected_loss_and_delay():
    """Three NetBoards on real Zenoh sessions (loopback), each sending through a test-only
    wrapper that drops 30 % of its messages and delays a third of the rest by up to 0.3 s:
    no two overlapping claims held at once, all granted, the same releases everywhere."""
    import threading
    import time

    pytest.importorskip("zenoh")
    from transport.zenoh_transport import (ZenohSettings, ZenohTransport, open_session,
                                           unused_tcp_port)

    class Lossy(ZenohTransport):
        def __init__(self, *args, seed=0, **kw):
            super().__init__(*args, **kw)
            self.rng = random.Random(seed)
            self.lock = threading.Lock()
            self.dropped = 0
            self.timers: list[threading.Timer] = []

        def _put(self, key, message, to, retry):
            with self.lock:
                r, wait = self.rng.random(), self.rng.uniform(0.0, 0.3)
            if r < 0.3:
                self.dropped += 1
                return
            if r < 0.55:
                timer = threading.Timer(wait, self._late, (key, message, to, retry))
                self.timers.append(timer)
                timer.start()
                return
            super()._put(key, message, to, retry)

        def _late(self, *args):
            if self._publisher is not None:          # not after close
                ZenohTransport._put(self, *args)

        def close(self):
            for timer in self.timers:
                timer.cancel()
            for timer in self.timers:
                timer.join()
            super().close()

    ports = [unused_tcp_port() for _ in TEAM]
    sessions = [open_session(ZenohSettings(listen=(f"tcp/127.0.0.1:{ports[k]}",),
                                           connect=tuple(f"tcp/127.0.0.1:{p}" for p in ports[:k])))
                for k in range(3)]
    rng = random.Random(5)
    claims = claims_in_a_row(12, rng)
    block = blockers(claims, 2.0)
    transports = {a: Lossy(sessions[k], "board-test", a, TEAM, "board", seed=k)
                  for k, a in enumerate(TEAM)}
    try:
        time.sleep(1.0)                                 # the sessions connect
        boards = {a: NetBoard(a, TEAM, transports[a], claims) for a in TEAM}
        todo = {a: [c for c in claims if c.agent == a] for a in TEAM}
        hold_until: dict[str, float] = {}
        overlaps = 0
        end = time.monotonic() + 60
        while time.monotonic() < end:
            now = time.monotonic()
            for a, board in boards.items():
                board.poll()
                if a in hold_until:
                    if now >= hold_until[a]:
                        board.free(a)
                        del hold_until[a]
                        todo[a].pop(0)
                elif todo[a] and board.claim(a, todo[a][0].xy, todo[a][0].brick):
                    hold_until[a] = now + rng.uniform(0.02, 0.2)
            held = [k for b in boards.values() for k in b.holding()]
            overlaps += sum(1 for k in held for j in held if j in block[k])
            if not any(todo.values()) and all(len(b.released) == len(claims)
                                              for b in boards.values()):
                break
            time.sleep(0.01)
        assert overlaps == 0
        assert not any(todo.values())
        assert all(b.released == set(range(len(claims))) for b in boards.values())
        assert sum(t.dropped for t in transports.values()) > 0
    finally:
        for t in transports.values():
            t.close()
        for s in sessions:
            s.close()


def test_the_mission_clock_does_not_jump_when_the_system_clock_steps(monkeypatch):
    """A CI run lost both UAV agents at once — "nothing heard for 54.9 s" and a GP "timed out
    after 55.9 s" at rate 3 — when the system clock stepped by about 18 s: the mission clock
    read time.time() on every call.  It now reads it once and runs on the monotonic clock."""
    import time as _time

    from executive import distributed_run

    real = _time.time
    step = [0.0]
    monkeypatch.setattr(distributed_run.time, "time", lambda: real() + step[0])
    clock = distributed_run.MissionClock(3.0)
    before, unix_before = clock.now(), clock.unix()
    step[0] = 18.3                      # the system clock steps forward
    after, unix_after = clock.now(), clock.unix()
    assert 0.0 <= after - before < 0.3
    assert 0.0 <= unix_after - unix_before < 0.1
    step[0] = -3600.0                   # and back, by an hour
    assert clock.now() >= after
    assert abs(clock.unix() - real()) < 0.1     # it still tells Unix time as it was when made
