"""The iterated auction: valid plans everywhere (orange bricks by pair bids), its STN, its bids."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from bench import missions as gen
from bench.table1 import CRITERIA
from conftest import exhaustive_optimum
from planner.check import check_plan
from planner.mission import load_mission
from planner.problem import derive_problem
from planner.solvers import SolveOptions, SolverError, plan_mission, solve
from planner.solvers.auction import STN, Auction, run_auction

MISSIONS = sorted((Path(__file__).resolve().parent.parent / "configs" / "missions").glob("*.yaml"))
def _orange_pairs(plan) -> list[list[str]]:
    return [b["agents"] for b in plan.bricks.values() if b["colour"] == "orange"]


@pytest.mark.parametrize("path", MISSIONS, ids=lambda p: p.stem)
@pytest.mark.parametrize("variant", ["mortar", "paper"])
@pytest.mark.parametrize("criteria", [CRITERIA[0], CRITERIA[1], CRITERIA[3]])
def test_auction_plans_pass_the_checker_on_shipped_missions(path, variant, criteria):
    mission = load_mission(path).with_criteria(*criteria)
    plan, result = plan_mission(mission, "auction", SolveOptions(variant=variant))
    assert check_plan(mission, plan) == []
    assert result.info["rounds"] == len(plan.bricks)
    assert all(len(pair) == 2 for pair in _orange_pairs(plan))


@pytest.mark.parametrize("seed", range(8))
def test_auction_plans_pass_the_checker_on_random_missions(seed):
    mission = gen.load(gen.generate(gen.MissionSpec(seed=100 + seed)))
    problem = derive_problem(mission)
    for criteria in CRITERIA:
        m = mission.with_criteria(*criteria)
        plan, _ = plan_mission(m, "auction", problem=derive_problem(m))
        assert check_plan(m, plan) == []
        pairs = _orange_pairs(plan)
        assert pairs and all(sorted(p) == ["uav1", "uav2"] for p in pairs)
    assert any(b.colour == "orange" for b in problem.bricks)


@pytest.mark.parametrize("bricks,agents", [(30, 4), (50, 6), (40, 10)])
def test_auction_on_larger_teams_with_several_pairs(bricks, agents):
    mission = gen.load(gen.generate(gen.scaling_spec(seed=2, bricks=bricks, agents=agents)))
    for variant in ("mortar", "paper"):
        plan, _ = plan_mission(mission, "auction", SolveOptions(variant=variant))
        assert check_plan(mission, plan) == []
        assert len(_orange_pairs(plan)) >= 1


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_auction_never_beats_the_optimum(seed):
    mission = gen.load(gen.generate(gen.MissionSpec(seed=seed, bricks=6, layers=2)))
    for criteria in CRITERIA:
        m = mission.with_criteria(*criteria)
        problem = derive_problem(m)
        best = exhaustive_optimum(problem)
        for variant in ("mortar", "paper"):
            plan, _ = plan_mission(m, "auction", SolveOptions(variant=variant), problem=problem)
            assert plan.metrics.objective <= best + 1e-9


def test_paper_variant_bids_makespan_only(mission1):
    """TeSSI bids: the allocation does not depend on the criteria weights at all."""
    allocations = set()
    for criteria in CRITERIA:
        problem = derive_problem(mission1.with_criteria(*criteria))
        result = solve(problem, "auction", SolveOptions(variant="paper"))
        assert result.info["bids"] == "makespan (TeSSI)"
        allocations.add(tuple(result.schedule[b.id].option for b in problem.bricks))
    assert len(allocations) == 1
    mortar = set()
    for criteria in CRITERIA:
        problem = derive_problem(mission1.with_criteria(*criteria))
        result = solve(problem, "auction", SolveOptions(variant="mortar"))
        mortar.add(tuple(result.schedule[b.id].option for b in problem.bricks))
    assert len(mortar) > 1            # the mortar bids follow the criteria


def test_paper_bid_is_the_bidders_finish_time(mission1):
    problem = derive_problem(mission1)
    auction, _ = run_auction(problem, "paper")
    # the first brick went to the bidder that finishes it soonest
    first = problem.bricks[0]
    fresh = Auction(problem, "paper")
    finish = {o: fresh.best_bid(0, o).own_finish for o in range(len(first.options))}
    assert len(set(finish.values())) > 1               # a real choice: the UGV is slower
    assert auction.option_of[0] == min(finish, key=lambda o: (finish[o], o))  # ties: by id


def test_schedule_is_the_earliest_timing_of_the_networks(mission1):
    problem = derive_problem(mission1)
    auction, _ = run_auction(problem, "mortar")
    full = auction.stn.earliest()
    assert full is not None
    for node, value in auction.stn.t.items():   # the incremental times are the earliest
        assert value == pytest.approx(full[node], abs=1e-6)
    for agent, seq in auction.sequences.items():
        ends = [full[(problem.bricks[i].id, 4)] for i in seq]
        starts = [full[(problem.bricks[i].id, 0)] for i in seq]
        assert all(s >= e - 1e-9 for e, s in zip(ends, starts[1:]))


def test_stn_earliest_times_and_cycles():
    stn = STN()
    stn.add(("a", 0), ("b", 0), 5.0)
    stn.add(("b", 0), ("c", 0), 2.0)
    stn.add(("a", 0), ("c", 0), 4.0)
    assert stn.earliest() == {("a", 0): 0.0, ("b", 0): 5.0, ("c", 0): 7.0}
    stn.add(("c", 0), ("a", 0), -7.0)           # deadline: c at most 7 after a: still fine
    assert stn.consistent()
    stn.add(("c", 0), ("a", 0), -6.0)           # c at most 6 after a: impossible
    assert not stn.consistent()


def test_unsolvable_problems_raise_solver_errors(mission1):
    problem = derive_problem(mission1)
    p = problem.precedences[0]
    cyclic = dataclasses.replace(problem, precedences=problem.precedences
                                 + (dataclasses.replace(p, frm=p.to, to=p.frm),))
    with pytest.raises(SolverError, match="cycle"):
        solve(cyclic, "auction")
    first = problem.bricks[0]
    no_option = dataclasses.replace(problem, bricks=(dataclasses.replace(first, options=()),)
                                    + problem.bricks[1:])
    with pytest.raises(SolverError, match="no agent of the team can place brick"):
        solve(no_option, "auction")
    with pytest.raises(SolverError, match="unknown variant"):
        solve(problem, "auction", SolveOptions(variant="fancy"))
