"""GPGP's speed-ups change no plan: the fast zone timing is the Evaluator's to the bit, the
incremental local schedule is `schedule_zoned`'s in every commitment round, and the plans
(and every message the agents exchange) are pinned by digests computed with the code
before the speed-ups."""

from __future__ import annotations

import hashlib
import json
import random

import pytest

from bench import missions as gen
from conftest import MISSIONS
from planner.mission import load_mission
from planner.plan import plan_to_dict
from planner.problem import derive_problem
from planner.solvers import SolveOptions, plan_mission
from planner.timing import Evaluator


def _mission(name: str):
    if name.startswith("scale"):           # scale<bricks>x<agents>s<seed>
        n, rest = name[5:].split("x")
        a, s = rest.split("s")
        return gen.load(gen.generate(gen.scaling_spec(int(s), int(n), int(a))))
    return load_mission(MISSIONS / f"{name}.yaml")


def _live_state(mission, kind: str):
    """Re-planning from a live state: later ready times, or a UAV dead (tests/test_state.py)."""
    from planner.state import AgentState, MissionState
    if kind == "ready":
        t, placed, out, taken = 60.0, ("B1.1", "B1.2"), (), {"red": (0,), "green": (0,)}
        ready = {"uav1": 120.0, "uav2": 60.0, "uav3": 60.0, "ugv1": 90.0}
    else:
        t, placed, out = 100.0, ("B1.1", "B1.2", "B1.3"), ("uav3",)
        taken, ready = {"red": (0,), "green": (0,), "orange": (0,)}, {}
    agents = tuple(AgentState(a.id, a.id not in out, None, ready.get(a.id, t), None,
                              "died" if a.id in out else "") for a in mission.agents)
    return MissionState(mission.sha256, t, 1, placed, (), agents, taken, {})


def digest(name: str, model: str, variant: str = "mortar", seed: int = 0,
           criteria: tuple[float, ...] = (), state: str = "") -> tuple[str, str]:
    """sha256 of the plan JSON (planning time left out; for a generated mission also its
    file's hash, which names this checkout's agent configs) and of the message log."""
    m = _mission(name)
    if criteria:
        m = m.with_criteria(*criteria)
    plan, result = plan_mission(m, "gpgp", SolveOptions(variant=variant, seed=seed, trace=True,
                                                         model=model),
                                state=_live_state(m, state) if state else None)
    d = plan_to_dict(plan)
    d["metrics"].pop("planning_time_s")
    if name.startswith("scale"):
        d["mission"].pop("sha256")
    return (hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16],
            hashlib.sha256(json.dumps(result.trace, sort_keys=True).encode()).hexdigest()[:16])


# computed with the code before the speed-ups (main at cce013f, with the cruise layers and
# vehicle limits of the lease executive; first pinned at 2cb29a2): (mission, model, variant,
# seed, criteria[, state]) -> (plan, message log).  The zone model's mortar cases re-pinned
# when trade round 0 became the drawn list schedules (planner/gpgp/construct.py: new plans
# by design); the chain and paper-variant cases are the old pins, unchanged.  Every case
# re-pinned when a brick came to wait for the lower bricks it shadows (planner/wall.py: a
# new enables relation, so new messages and, under zones, new plans), and the zone cases
# again when the zone model got the UAVs' take-off and the joint pairs' rendezvous time.
PINNED = {
    ('paper_mission1', 'zones', 'mortar', 0, ()): ('1bb7e6d891f15370', 'dae615f965188b36'),
    ('paper_mission1', 'zones', 'mortar', 3, (0, 1, 0)): ('c6b9fc355845f395', '3621eb33a5087ee2'),
    ('paper_mission2', 'zones', 'mortar', 0, ()): ('bcef2ad98fc2d41e', 'e94edcbfca4fd789'),
    ('paper_mission2', 'zones', 'paper', 0, ()): ('7c929ad3ec1093a3', 'd1ae8edf37c5ac01'),
    ('paper_mission2', 'chain', 'mortar', 0, ()): ('0eb6e587eaca2c76', 'a9cec0e2cc70b2d0'),
    ('mbzirc2020', 'zones', 'mortar', 0, ()): ('3684d8297ce92121', 'd066f2ff6a380107'),
    ('mbzirc2020', 'chain', 'mortar', 0, ()): ('2804afe68853a1e1', '818ec3cb8818089e'),
    ('scale60x6s4', 'zones', 'mortar', 0, ()): ('d467c4dd85700a42', 'acc20ea5daf18926'),
    ('scale30x10s2', 'zones', 'mortar', 1, (0.35, 0.15, 0.5)): ('09253fb7a22ae541', '7913e4d670c96620'),
    # re-planning from a live state
    ('paper_mission2', 'zones', 'mortar', 0, (), 'ready'): ('01d410186982367a', 'bf288bbd93252e1d'),
    ('paper_mission2', 'zones', 'mortar', 0, (), 'dead'): ('bd5b6b6e3b4f92af', '69b8e2d3081af0e8'),
    ('paper_mission2', 'chain', 'mortar', 0, (), 'dead'): ('f536954efa4446b9', 'f3481213dc3e8b13'),
}


@pytest.mark.parametrize("case", sorted(PINNED))
def test_plans_and_messages_are_unchanged(case):
    assert digest(*case) == PINNED[case], (
        "the plan or the agents' messages differ from the pinned ones: a speed-up must not "
        "change a plan (if the plan is meant to change, re-pin with tests/test_gpgp_speed.py)")


def _random_order(ev: Evaluator, rng: random.Random) -> list[int]:
    """A random priority order that lists every brick after its enables' sources."""
    n = len(ev.preds)
    preds = [{i for lst in per for i, _a, _d in lst} for per in ev.preds]
    done: set[int] = set()
    order = []
    while len(order) < n:
        ready = [k for k in range(n) if k not in done and preds[k] <= done]
        k = rng.choice(ready)
        order.append(k)
        done.add(k)
    return order


@pytest.fixture(scope="module", params=["paper_mission2", "mbzirc2020", "scale60x6s4"])
def zone_problem(request):
    return derive_problem(_mission(request.param), model="zones")


def test_zone_evaluator_times_as_the_evaluator(zone_problem):
    from planner.gpgp.fastzones import ZoneEvaluator
    plain, fast = Evaluator(zone_problem), ZoneEvaluator(zone_problem)
    rng = random.Random(5)
    for _ in range(30):
        choice = [rng.randrange(len(b.options)) for b in zone_problem.bricks]
        order = _random_order(plain, rng)
        assert fast.run(choice, order) == plain.run(choice, order)
        # and a tentative timing (commit=False) of a brick against a half-built state
        free, ends, cal = plain.start_free(), [None] * len(order), plain.new_calendars()
        free2, ends2, cal2 = fast.start_free(), [None] * len(order), fast.new_calendars()
        half = len(order) // 2
        for k in order[:half]:
            ends[k] = plain.advance(k, choice[k], free, ends, cal)
            ends2[k] = fast.advance(k, choice[k], free2, ends2, cal2)
        assert (cal2.starts, cal2.ends, free2) == (cal.starts, cal.ends, free)
        k = order[half]
        for o in range(len(zone_problem.bricks[k].options)):
            assert fast.advance(k, o, list(free), ends2, cal2, commit=False) == \
                plain.advance(k, o, list(free), ends, cal, commit=False)


def test_zone_market_is_the_same_with_either_evaluator(zone_problem):
    from planner.gpgp import market
    from planner.gpgp.fastzones import ZoneEvaluator
    plain, fast = Evaluator(zone_problem), ZoneEvaluator(zone_problem)
    assert market.zone_market(fast, 1e-6, 1, None, 1e-6) == \
        market.zone_market(plain, 1e-6, 1, None, 1e-6)


def test_incremental_local_schedule_is_schedule_zoned(monkeypatch):
    """Every commitment round of every agent: the incremental schedule equals a fresh
    `schedule_zoned` of what the agent knows in that round."""
    from planner.gpgp import local_zoned
    from planner.gpgp.scheduler import schedule_zoned
    original = local_zoned.ZonedLocalScheduler.schedule
    calls = []

    def checked(self, known, partner_ready):
        got = original(self, known, partner_ready)
        want = schedule_zoned(self.ev, self.choice, self.order, self.me, known, partner_ready)
        assert (got.starts, got.ends, got.ready) == (want.starts, want.ends, want.ready)
        assert list(got.ready) == list(want.ready)          # the Ready messages' order
        calls.append(self.me)
        return got

    monkeypatch.setattr(local_zoned.ZonedLocalScheduler, "schedule", checked)
    for name in ("paper_mission2", "scale60x6s4"):
        plan_mission(_mission(name), "gpgp", SolveOptions(model="zones"))
    assert len(calls) > 20 and len(set(calls)) > 3


def _state(s):
    return ([(f, c.starts, c.ends, mk) for f, c, mk in s.snapshots], s.ends, s.free_after,
            s.current, s.choice, s.position)


def test_search_loads_incrementally_and_adopts_kept_timings(zone_problem):
    """A load after a change (re-timed from the first changed position), and an apply that
    adopts the timing try_change(keep=True) kept, leave the Search exactly as a fresh one."""
    from planner.gpgp import market
    from planner.gpgp.fastzones import ZoneEvaluator
    ev = ZoneEvaluator(zone_problem)
    choice, order = market.list_schedule(ev, None, "finish")
    s = market.Search(ev, choice, 1e-6, 1e-6, order=order)
    rng = random.Random(11)
    movable = [k for k, b in enumerate(zone_problem.bricks) if len(b.options) > 1]
    for step in range(12):
        k = rng.choice(movable)
        o = rng.choice([x for x in range(len(zone_problem.bricks[k].options)) if x != s.choice[k]])
        if step % 3 == 2:                            # a new order too: load(choice, order)
            new_order = _random_order(ev, rng)
            new_choice = list(s.choice)
            new_choice[k] = o
            s.load(new_choice, new_order)
        else:
            s.try_change({k: o}, keep=step % 3 == 0)
            s.apply({k: o})
        fresh = market.Search(ev, s.choice, 1e-6, 1e-6, order=s.order)
        assert _state(s) == _state(fresh)
