"""The paper's findings on its missions, reproduced by mortar-variant gpgp (section IV).

The findings are those of the paper's model, where every pickup waits for the previous
one (the chain): mission 1's numbers are chosen for it.  Under the zone model the UGV
works in parallel and earns its place, so these tests plan with the chain model."""

from __future__ import annotations

import re

import pytest

from conftest import MISSIONS
from planner.check import check_plan
from planner.mission import load_mission
from planner.problem import derive_problem
from planner.solvers import SolveOptions, plan_mission

S1, S2, S3 = (0.5, 0.35, 0.15), (0.35, 0.15, 0.5), (0.0, 0.0, 1.0)


def test_the_mission_file_states_the_three_settings():
    text = (MISSIONS / "paper_mission1.yaml").read_text()
    stated = {tuple(float(x) for x in m.split(","))
              for m in re.findall(r"^# - \(([\d., ]+)\):", text, re.M)}
    assert stated == {S1, S2, S3}


def carriers(mission, criteria, variant="mortar"):
    m = mission.with_criteria(*criteria)
    plan, _ = plan_mission(m, "gpgp", SolveOptions(variant=variant),
                           problem=derive_problem(m, model="chain"))
    assert check_plan(m, plan) == []
    return plan, {b: tuple(info["agents"]) for b, info in plan.bricks.items()}


def colour_of(plan, brick):
    return plan.bricks[brick]["colour"]


@pytest.fixture(scope="module")
def mission():
    return load_mission(MISSIONS / "paper_mission1.yaml")


def test_s1_only_uavs_and_alternately(mission):
    plan, who = carriers(mission, S1)
    assert plan.agents["ugv1"]["actions"] == []
    singles = [who[b] for b in plan.bricks if len(who[b]) == 1]     # wall order
    assert {a for (a,) in singles} == {"uav1", "uav2"}
    assert all(x != y for x, y in zip(singles, singles[1:]))         # never twice in a row


def test_s2_greens_to_the_ugv_reds_to_uavs(mission):
    plan, who = carriers(mission, S2)
    for b, agents in who.items():
        colour = colour_of(plan, b)
        if colour == "green":
            assert agents == ("ugv1",), b
        elif colour == "red":
            assert agents[0].startswith("uav"), b


def test_s3_red_and_green_to_the_ugv_blue_stays_with_uavs(mission):
    plan, who = carriers(mission, S3)
    for b, agents in who.items():
        colour = colour_of(plan, b)
        if colour in ("red", "green"):
            assert agents == ("ugv1",), b
        else:
            assert all(a.startswith("uav") for a in agents), b


@pytest.mark.parametrize("criteria", [S1, S2, S3])
def test_orange_is_carried_by_two_uavs_at_once(mission, criteria):
    plan, who = carriers(mission, criteria)
    for b in plan.bricks:
        if colour_of(plan, b) != "orange":
            continue
        assert len(who[b]) == 2 and all(a.startswith("uav") for a in who[b])
        acts = [[a for a in plan.agents[x]["actions"] if a.brick == b] for x in who[b]]
        assert [(a.action, a.start_s, a.end_s) for a in acts[0]] == \
               [(a.action, a.start_s, a.end_s) for a in acts[1]]


def test_mission2_every_agent_takes_part():
    m = load_mission(MISSIONS / "paper_mission2.yaml")
    plan, _ = carriers(m, m.criteria.as_tuple())
    assert all(entry["actions"] for entry in plan.agents.values())
