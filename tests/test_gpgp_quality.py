"""Mortar gpgp is close to the exact optimum on small missions; its incremental timing is exact."""

from __future__ import annotations

import random

import pytest

from planner.gpgp import market
from planner.objective import gap
from planner.problem import derive_problem
from planner.solvers import SolveOptions, solve
from planner.timing import Evaluator
from test_gpgp_plans import CRITERIA, random_missions

LOOSE_GAP = 0.03    # per instance; the measured mean is far lower (docs/gpgp.md)


def score(p, result):
    return Evaluator(p).score([result.schedule[b.id].option for b in p.bricks])


def test_mortar_is_near_the_exact_optimum():
    pytest.importorskip("ortools")
    gaps = []
    for k, mission in enumerate(random_missions(4, seed=3)):
        for crit in CRITERIA:
            p = derive_problem(mission.with_criteria(*crit))
            best = score(p, solve(p, "exact", SolveOptions(time_limit_s=20,
                                                           params={"num_workers": 1})))
            mine = score(p, solve(p, "gpgp", SolveOptions()))
            g = gap(best, mine)
            assert g >= -1e-9, "gpgp beat a proven optimum: the exact model and gpgp disagree"
            assert g <= LOOSE_GAP, (k, crit, g)
            gaps.append(g)
    assert sum(gaps) / len(gaps) <= 0.02


def test_mortar_improves_on_the_paper_variant_on_makespan(mission1):
    p = derive_problem(mission1.with_criteria(0, 1, 0))
    assert score(p, solve(p, "gpgp", SolveOptions())) >= \
        score(p, solve(p, "gpgp", SolveOptions(variant="paper"))) - 1e-12


def test_incremental_timing_equals_the_evaluator():
    for mission in random_missions(3, seed=5):
        p = derive_problem(mission.with_criteria(0.2, 0.6, 0.2))
        ev = Evaluator(p)
        rng = random.Random(1)
        choice = [rng.randrange(len(b.options)) for b in p.bricks]
        s = market.Search(ev, choice)
        for _ in range(200):
            changes = {}
            for k in rng.sample(range(len(choice)), rng.randint(1, 3)):
                changes[k] = rng.randrange(len(p.bricks[k].options))
            new = list(s.choice)
            for k, o in changes.items():
                new[k] = o
            assert s.try_change(changes).F == pytest.approx(ev.score(new), abs=1e-12)
            if rng.random() < 0.3:
                s.apply(changes)
                assert s.current.F == pytest.approx(ev.score(new), abs=1e-12)


def test_markets_respect_allowed_options(mission1):
    p = derive_problem(mission1)
    ev = Evaluator(p)
    allowed = [[len(b.options) - 1] if len(b.options) == 3 else list(range(len(b.options)))
               for b in p.bricks]                               # reds and greens: UGV only
    for choice in (market.auction(ev, allowed=allowed), market.eft_market(ev, allowed)[0]):
        assert all(o in a for o, a in zip(choice, allowed))
    choice, finish = market.eft_market(ev)
    assert all(finish[k][o] == min(finish[k].values()) for k, o in enumerate(choice))
