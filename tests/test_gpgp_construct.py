"""The zone model's drawn list schedules (planner/gpgp/construct.py) and the round-0 plan
proposals built from them."""

from __future__ import annotations

import random

import pytest

from bench import missions as gen
from conftest import MISSIONS
from planner.gpgp import construct, market
from planner.gpgp.fastzones import ZoneEvaluator
from planner.mission import load_mission
from planner.problem import derive_problem
from planner.solvers import SolveOptions, solve
from planner.timing import Evaluator


def _problem(name: str, model: str = "zones"):
    if name.startswith("scale"):                     # scale<bricks>x<agents>
        n, a = name[5:].split("x")
        mission = gen.load(gen.generate(gen.scaling_spec(0, int(n), int(a))))
    else:
        mission = load_mission(MISSIONS / f"{name}.yaml")
    return derive_problem(mission, model=model)


@pytest.fixture(scope="module", params=["paper_mission2", "mbzirc2020", "scale60x6"])
def zone_problem(request):
    return _problem(request.param)


def test_an_undrawn_schedule_is_the_finish_list_schedule(zone_problem):
    """No tail weight, no noise: exactly `market.list_schedule(rule="finish")`, so reusing
    the timings of options no booking touched changes nothing."""
    ev = ZoneEvaluator(zone_problem)
    built = construct.ListScheduler(ev).build(construct.Draw(0.0, 0.0, 0.0), random.Random(0))
    assert (built.choice, built.order) == market.list_schedule(ev, None, "finish")


def test_drawn_schedules_are_valid_and_scored_as_the_evaluator_does(zone_problem):
    ev = ZoneEvaluator(zone_problem)
    plain = Evaluator(zone_problem)
    ls = construct.ListScheduler(ev)
    rng = random.Random(4)
    plans = set()
    for _ in range(6):
        built = ls.build(ls.draw(rng, 0.15, 0.07, 0.05), rng)
        plain.check_order(built.order)               # every brick after its enables' sources
        assert all(0 <= o < len(b.options) for o, b in zip(built.choice, zone_problem.bricks))
        assert built.F == pytest.approx(plain.score(built.choice, built.order), abs=1e-12)
        plans.add((tuple(built.choice), tuple(built.order)))
    assert len(plans) > 1                            # the draws do differ


def test_the_tail_is_the_longest_enables_chain():
    ev = ZoneEvaluator(_problem("paper_mission2"))
    ls = construct.ListScheduler(ev)
    least = [min(sum(d) for d in per) for per in ev.option_durations]
    for k in range(ls.n):
        assert ls.tail[k] == max((ls.tail[j] + least[j] for j in ls.succ[k]), default=0.0)
    assert max(ls.tail) > 0 and min(ls.tail) == 0.0      # the top layer enables nothing


def test_best_drawn_is_deterministic_and_bounded():
    ev = ZoneEvaluator(_problem("scale60x6"))
    a = construct.best_drawn(ev, random.Random("x"), 50_000, 100, 0.15, 0.07, 0.05)
    b = construct.best_drawn(ev, random.Random("x"), 50_000, 100, 0.15, 0.07, 0.05)
    assert a == b
    one = construct.ListScheduler(ev).build(construct.Draw(0, 0, 0), random.Random(0)).steps
    assert 50_000 <= a.steps < 50_000 + 3 * one         # stops once the work is spent
    few = construct.best_drawn(ev, random.Random("x"), 10 ** 9, 3, 0.15, 0.07, 0.05)
    # ... or after `samples` schedules (a drawn one may time a few times what the greedy one
    # does; a hundred would be far beyond this)
    assert few.steps < 10 * one
    assert construct.best_drawn(ev, random.Random("x"), 0, 10, 0.15, 0.07, 0.05) is None


def _round0(trace):
    return [p for m in trace if m["type"] == "TradeProposals" and m["payload"]["round"] == 0
            for p in m["payload"]["proposals"]]


def test_round_zero_proposes_whole_plans_under_zones_only():
    p = _problem("paper_mission2")
    r = solve(p, "gpgp", SolveOptions(seed=0, trace=True))
    proposals = _round0(r.trace)
    plans = [x for x in proposals if x["kind"] == "plan"]
    assert plans and all(x["kind"] in ("plan", "market") for x in proposals)
    for x in plans:                                  # every brick's carriers and an order
        assert sorted(m["brick"] for m in x["moves"]) == sorted(b.id for b in p.bricks)
        assert sorted(x["order"]) == sorted(b.id for b in p.bricks)
    chain = solve(_problem("paper_mission2", "chain"), "gpgp", SolveOptions(seed=0, trace=True))
    assert not any(x["kind"] == "plan" for x in _round0(chain.trace))
    off = solve(p, "gpgp", SolveOptions(seed=0, trace=True, params={"zone_draw_work": 0}))
    assert not any(x["kind"] == "plan" for x in _round0(off.trace))


def test_drawn_plans_beat_the_greedy_start_at_scale():
    """scaling cell 50 bricks x 4 agents: without the drawn plans gpgp stays in the list
    schedule's basin (F 0.7073 measured before them); with them it is above CP-SAT's 60-s
    plan (0.7134, bench/results/scaling-zones.csv)."""
    mission = gen.load(gen.generate(gen.scaling_spec(0, 50, 4))).with_criteria(0.5, 0.35, 0.15)
    problem = derive_problem(mission, model="zones")
    on = solve(problem, "gpgp", SolveOptions(seed=0)).info["objective"]
    off = solve(problem, "gpgp", SolveOptions(seed=0, params={"zone_draw_work": 0})).info[
        "objective"]
    assert on > off + 0.003
    assert on > 0.7134
