"""The referee's formulas: min–max normalisation, equal assessments, δ mixing, decisions."""

from __future__ import annotations

import pytest

from planner.gpgp import referee
from planner.gpgp.rating import (Assessed, benefit, best, costlike, criteria_rating, r2_binary,
                                 r2_endtime, total_rating)
from planner.mission import Criteria
from planner.problem import FlatBrick, Option


def test_min_max_normalisation():
    assert benefit([10.0, 20.0, 15.0]) == [0.0, 1.0, 0.5]
    assert costlike([10.0, 20.0, 15.0]) == [1.0, 0.0, 0.5]


def test_equal_assessments_give_equal_ratings():
    assert benefit([3.0, 3.0]) == [1.0, 1.0]
    assert costlike([7.5] * 3) == [1.0, 1.0, 1.0]
    same = [Assessed(4.0, 50.0, 20.0)] * 3
    R = criteria_rating(same, 0.5, 0.35, 0.15)
    assert R == [pytest.approx(1.0)] * 3
    r1, total = total_rating(R, [0.0, 0.0, 0.0], 0.7)
    assert len(set(total)) == 1 and r1 == [1.0, 1.0, 1.0]


def test_criteria_rating_by_hand():
    # UAV: more points, faster, dearer; UGV: fewer points, slower, cheaper
    uav, ugv = Assessed(4.0, 40.0, 30.0), Assessed(2.0, 100.0, 10.0)
    assert criteria_rating([uav, ugv], 0.5, 0.35, 0.15) == [pytest.approx(0.85),
                                                              pytest.approx(0.15)]
    assert criteria_rating([uav, ugv], 0.0, 0.0, 1.0) == [pytest.approx(0.0), pytest.approx(1.0)]
    mid = Assessed(3.0, 70.0, 20.0)
    assert criteria_rating([uav, mid, ugv], 1 / 3, 1 / 3, 1 / 3)[1] == pytest.approx(0.5)


def test_delta_mixes_r1_and_r2():
    R = [0.9, 0.3, 0.5]
    r1, total = total_rating(R, [0.0, 1.0, 0.0], 0.7)
    assert r1 == [pytest.approx(1.0), pytest.approx(0.0), pytest.approx(1 / 3)]
    assert total == [pytest.approx(0.7), pytest.approx(0.3), pytest.approx(0.7 / 3)]
    # δ → 0.5: the market's choice catches up with the best rating but does not pass it
    _, total = total_rating([1.0, 0.0], [0.0, 1.0], 0.5)
    assert total == [pytest.approx(0.5), pytest.approx(0.5)]
    # with δ = 1 only r1 counts; with r1 equal, r2 decides
    _, total = total_rating(R, [0.0, 1.0, 0.0], 1.0)
    assert total == pytest.approx(benefit(R))
    _, total = total_rating([0.4, 0.4], [0.0, 1.0], 0.7)
    assert total[1] > total[0]


def test_r2_variants():
    assert r2_binary(3, 1) == [0.0, 1.0, 0.0]
    assert r2_binary(2, None) == [0.0, 0.0]
    # end times 100, 90, 50: gain of 10 is 10 % of maxEnd (kept), of 0 is nothing
    assert r2_endtime([100.0, 90.0, 50.0], 0.05) == [0.0, pytest.approx(0.2), 1.0]
    # a gain under 5 % of maxEnd counts as none
    assert r2_endtime([100.0, 97.0], 0.05) == [0.0, 0.0]
    assert r2_endtime([80.0, 80.0], 0.05) == [1.0, 1.0]


def test_winner_ties_break_by_r2_then_name():
    assert best([0.7, 0.7], [0.0, 1.0], ["uav1", "uav2"]) == 1
    assert best([0.7, 0.7], [0.0, 0.0], ["uav2", "uav1"]) == 1
    assert best([0.2, 0.9, 0.5], [1.0, 0.0, 0.0], ["a", "b", "c"]) == 1


def _brick(options) -> FlatBrick:
    return FlatBrick("B1", "green", 0, tuple(options), None)


def opt(agents, d, q, c):
    return Option(tuple(agents), (d / 4,) * 4, q, c, ((d / 4,) * 4,) * len(agents),
                  (c / len(agents),) * len(agents))


def test_simple_decision_follows_the_criteria_and_the_market():
    b = _brick([opt(["uav1"], 60.0, 2.8, 60.0), opt(["uav2"], 60.0, 2.8, 60.0),
                opt(["ugv1"], 150.0, 2.0, 30.0)])
    assert referee.referee(b) == "uav1"
    cands = [0, 1, 2]
    quality = Criteria(1.0, 0.0, 0.0, 0.7)
    d, k = referee.simple_decision(b, cands, quality, 0.7, "binary", preferred=1)
    assert d.agents == ("uav2",) and k == 1          # UAVs tie on r1; S breaks the tie
    d, k = referee.simple_decision(b, cands, quality, 0.7, "binary", preferred=2)
    assert d.agents == ("uav1",)                     # S cannot outvote a clearly better r1
    cost = Criteria(0.0, 0.0, 1.0, 0.7)
    d, _ = referee.simple_decision(b, cands, cost, 0.7, "binary", preferred=0)
    assert d.agents == ("ugv1",)
    assert [r.r1 for r in d.ratings] == [0.0, 0.0, 1.0]
    d, _ = referee.simple_decision(b, cands, quality, 0.7, "endtime",
                                   finish={0: 200.0, 1: 120.0, 2: 400.0}, threshold=0.05)
    assert d.agents == ("uav2",)


def test_complex_decision_picks_carriers_by_assignment():
    b = FlatBrick("O1", "orange", 0, (opt(["uav1", "uav2"], 80, 10, 200),
                                      opt(["uav1", "uav3"], 80, 10, 200),
                                      opt(["uav2", "uav3"], 80, 10, 200)), None)
    assert referee.is_joint(b)
    crit = Criteria(0.5, 0.35, 0.15, 0.7)
    d, k = referee.complex_decision(b, crit, 0.7)
    assert d.agents == ("uav1", "uav2") and k == 0    # all equal: deterministic first pair
    d, k = referee.complex_decision(b, crit, 0.7, preferred=("uav2", "uav3"))
    assert d.agents == ("uav2", "uav3") and k == 2    # mortar: the market's pair
    assert sorted(r.end for r in d.ratings) == [0, 1]
    own = {"uav1": 30.0, "uav2": 25.0, "uav3": 20.0}        # each carrier's own action time

    def pair(x, y):
        return Option((x, y), (max(own[x], own[y]),) * 4, 10.0, 200.0,
                      ((own[x],) * 4, (own[y],) * 4), (100.0, 100.0))

    slow = FlatBrick("O2", "orange", 0, (pair("uav1", "uav2"), pair("uav1", "uav3"),
                                         pair("uav2", "uav3")), None)
    d, _ = referee.complex_decision(slow, Criteria(0.0, 1.0, 0.0, 0.7), 0.7)
    assert set(d.agents) == {"uav2", "uav3"}                # the two fastest carriers
    assert {r.agents[0]: r.R for r in d.ratings} == {"uav2": pytest.approx(0.5),
                                                      "uav3": pytest.approx(1.0)}
