"""The CP-SAT solver against the oracle: exhaustive enumeration of every option choice.

The Evaluator times an allocation exactly (the wall domain forces each agent's brick order),
so the best score over all option choices is the true optimum of a tiny mission.
"""

from __future__ import annotations

import dataclasses
import math

import pytest

from bench import missions as gen
from bench.table1 import CRITERIA
from conftest import all_choices, exhaustive_optimum
from planner.check import check_plan
from planner.fields import InputError
from planner.problem import derive_problem
from planner.solvers import SolveOptions, SolverError, plan_mission, solve
from planner.solvers import exact
from planner.timing import Evaluator

def tiny(seed: int, bricks: int = 6, uavs: int = 2, ugvs: int = 1):
    return gen.load(gen.generate(gen.MissionSpec(seed=seed, bricks=bricks, layers=2, uavs=uavs,
                                                 ugvs=ugvs)))


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("criteria", CRITERIA)
def test_exact_equals_exhaustive_optimum(seed, criteria):
    mission = tiny(seed).with_criteria(*criteria)
    problem = derive_problem(mission)
    best = exhaustive_optimum(problem)
    plan, result = plan_mission(mission, "exact", SolveOptions(seed=0), problem=problem)
    info = result.info
    assert info["status"] == "OPTIMAL" and info["proven_optimal"] is True
    assert info["time_limit_reached"] is False
    assert plan.metrics.objective == pytest.approx(best, abs=1e-6)
    assert info["objective"] == pytest.approx(best, abs=1e-9)
    assert info["best_bound"] == pytest.approx(best, abs=1e-9)
    assert info["gap"] == 0.0
    assert info["wall_time_s"] >= 0
    assert check_plan(mission, plan) == []


@pytest.mark.parametrize("criteria", [(0.35, 0.15, 0.5), (0.0, 1.0, 0.0)])
def test_exact_with_three_uavs_and_pair_options(criteria):
    """Three UAVs give an orange brick three possible pairs; still the exhaustive optimum."""
    mission = tiny(5, bricks=6, uavs=3, ugvs=1).with_criteria(*criteria)
    problem = derive_problem(mission)
    assert any(len(b.options) == 3 and b.options[0].joint for b in problem.bricks)
    plan, result = plan_mission(mission, "exact", problem=problem)
    assert plan.metrics.objective == pytest.approx(exhaustive_optimum(problem), abs=1e-6)
    assert check_plan(mission, plan) == []


def test_exact_without_hint_is_still_optimal():
    mission = tiny(3).with_criteria(0.0, 1.0, 0.0)
    problem = derive_problem(mission)
    _plan, result = plan_mission(mission, "exact", SolveOptions(params={"hint": False}),
                                 problem=problem)
    assert result.info["proven_optimal"]
    assert result.info["objective"] == pytest.approx(exhaustive_optimum(problem), abs=1e-9)


def test_integer_scaling_orders_plans_as_f_does():
    """The integer objective of any allocation is within the stated tolerance of F."""
    mission = tiny(4).with_criteria(0.5, 0.35, 0.15)
    problem = derive_problem(mission)
    ev = Evaluator(problem)
    sc = exact.scaling(problem)
    assert sc.tolerance <= len(problem.bricks) * 1e-9
    for choice in all_choices(problem):
        _q, makespan, _c = ev.totals(choice)
        value = sum(sc.option_coef[k][o] for k, o in enumerate(choice)) \
            - sc.makespan_coef * exact.ms(makespan)
        assert abs(sc.to_f(value) - ev.score(choice)) <= sc.tolerance + 1e-12


def test_time_limit_returns_a_plan_and_says_it_is_not_proven(capsys):
    mission = gen.load(gen.generate(gen.scaling_spec(seed=0, bricks=100, agents=10)))
    mission = mission.with_criteria(0.0, 1.0, 0.0)
    plan, result = plan_mission(mission, "exact", SolveOptions(time_limit_s=0.05))
    info = result.info
    assert info["proven_optimal"] is False
    assert info["status"] in ("FEASIBLE", "UNKNOWN")
    assert info["time_limit_reached"] is True
    assert "NOT proven optimal" in info["note"]
    assert "NOT proven optimal" in capsys.readouterr().err
    assert info["best_bound"] is None or info["best_bound"] >= info["objective"] - 1e-9
    assert check_plan(mission, plan) == []


def test_no_plan_without_hint_in_time_is_a_clear_error():
    mission = gen.load(gen.generate(gen.scaling_spec(seed=1, bricks=200, agents=10)))
    problem = derive_problem(mission.with_criteria(0.0, 1.0, 0.0))
    try:
        result = solve(problem, "exact", SolveOptions(time_limit_s=0.001, params={"hint": False}))
    except SolverError as exc:
        assert "time limit" in str(exc)
    else:  # CP-SAT found something within the limit after all: it must say it is unproven
        assert result.info["proven_optimal"] is False


def test_paper_mission1_optimum(mission1):
    problem = derive_problem(mission1)
    plan, result = plan_mission(mission1, "exact", problem=problem)
    assert result.info["proven_optimal"]
    assert plan.metrics.objective == pytest.approx(exhaustive_optimum(problem), abs=1e-6)


def test_mission_no_team_can_build_is_refused_by_the_loader(tmp_path):
    g = gen.generate(gen.MissionSpec(seed=0, bricks=6, layers=2))
    doc = dict(g.document)
    doc["team"] = [e for e in doc["team"] if e["id"] != "uav2"]    # orange needs two UAVs
    bad = dataclasses.replace(g, document=doc)
    with pytest.raises(InputError) as err:
        gen.load(bad, tmp_path)
    assert "cannot be carried" in str(err.value) and "needs 2 carriers" in str(err.value)


def test_unsolvable_problems_raise_solver_errors(mission1):
    problem = derive_problem(mission1)
    first = problem.bricks[0]
    no_option = dataclasses.replace(problem, bricks=(dataclasses.replace(first, options=()),)
                                    + problem.bricks[1:])
    with pytest.raises(SolverError, match="no agent of the team can place brick"):
        solve(no_option, "exact")
    p = problem.precedences[0]
    cyclic = dataclasses.replace(problem, precedences=problem.precedences
                                 + (dataclasses.replace(p, frm=p.to, to=p.frm),))
    with pytest.raises(SolverError, match="exact:"):
        solve(cyclic, "exact")
    two = dataclasses.replace(problem, carry_capacity={k: 2 for k in problem.carry_capacity})
    with pytest.raises(SolverError, match="carry capacity"):
        solve(two, "exact")


def test_horizon_bounds_every_schedule(mission1):
    problem = derive_problem(mission1)
    ev = Evaluator(problem)
    h = exact.horizon_ms(problem)
    worst = [max(range(len(b.options)), key=lambda o: b.options[o].duration)
             for b in problem.bricks]
    assert ev.totals(worst)[1] * 1000 <= h
    assert math.isfinite(exact.scaling(problem).k)
