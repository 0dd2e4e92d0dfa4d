"""Flights in the mock that must keep the separation bound: the case that broke the old
claim heuristic (a 6 s UGV arm cycle brought two UAVs within 0.81 m in paper_mission2)
and randomised arm and locate times.  Each flies a whole plan at 5x (1-2 minutes; 10x is
not stable on a loaded 2-core machine)."""

from __future__ import annotations

from executive.demo import fly_in_mock, plan_for
from planner.mission import load_mission
from sitl_mock.timings import Timings

from conftest import MISSIONS


def _fly(name: str, timings: Timings):
    mission = load_mission(MISSIONS / f"{name}.yaml")
    plan = plan_for(mission, "gpgp", lambda s: None)
    res = fly_in_mock(mission, plan, None, 5.0, progress=False, say=lambda s: None,
                      timings=timings)
    return mission, res, res.summary.wall


def _assert_separated(mission, res, wall):
    assert wall["collisions"] == [], wall["collisions"]
    assert wall["min_nonpartner_separation_m"] >= mission.min_separation_m, \
        wall["pair_min_nonpartner"]
    assert wall["ok"] and res.ok, res.outcome.failure


def test_a_six_second_arm_cycle_keeps_the_bound_in_paper_mission2():
    mission, res, wall = _fly("paper_mission2", Timings(arm_grab_s=6.0, arm_release_s=6.0))
    _assert_separated(mission, res, wall)


def test_random_arm_and_locate_times_keep_the_bound_in_paper_mission1():
    mission, res, wall = _fly("paper_mission1", Timings(arm_grab_s=(4.0, 10.0),
                                                        arm_release_s=(4.0, 10.0),
                                                        locate_s=(3.0, 8.0), seed=7))
    _assert_separated(mission, res, wall)
