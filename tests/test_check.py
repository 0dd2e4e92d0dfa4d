"""The plan checker catches each kind of violation, and the plan file round-trips."""

from __future__ import annotations

import dataclasses
import json

import pytest

from conftest import MISSIONS
from mortar.cli import main
from planner.check import check_plan
from planner.plan import BrickSchedule, Plan, build_plan, read_plan, write_plan
from planner.problem import derive_problem
from planner.timing import Evaluator


def valid_plan(mission) -> Plan:
    p = derive_problem(mission)
    choice = [k % len(b.options) for k, b in enumerate(p.bricks)]
    tl = Evaluator(p).timeline(choice)
    schedule = {b.id: BrickSchedule(choice[k], tl.starts[k]) for k, b in enumerate(p.bricks)}
    return build_plan(mission, p, schedule, {"name": "test"}, 0.0)


def edit(plan: Plan, agent: str, index: int, **changes) -> Plan:
    actions = list(plan.agents[agent]["actions"])
    actions[index] = dataclasses.replace(actions[index], **changes)
    agents = dict(plan.agents)
    agents[agent] = {**plan.agents[agent], "actions": actions}
    return dataclasses.replace(plan, agents=agents)


def drop(plan: Plan, agent: str, pred) -> Plan:
    agents = dict(plan.agents)
    agents[agent] = {**plan.agents[agent],
                     "actions": [a for a in plan.agents[agent]["actions"] if not pred(a)]}
    return dataclasses.replace(plan, agents=agents)


def test_valid_plan_has_no_violation(mission1):
    assert check_plan(mission1, valid_plan(mission1)) == []


def test_round_trip_json_and_yaml(mission1, tmp_path):
    plan = valid_plan(mission1)
    for name in ("p.json", "p.yaml"):
        write_plan(plan, tmp_path / name)
        back = read_plan(tmp_path / name)
        assert back == plan
        assert check_plan(mission1, back) == []
    data = json.loads((tmp_path / "p.json").read_text())   # the standard library reads it
    assert data["format"] == "mortar-plan/1"
    assert set(data["agents"]) == {"uav1", "uav2", "ugv1"}


def test_wrong_duration(mission1):
    plan = valid_plan(mission1)
    a = plan.agents["uav1"]["actions"][0]
    bad = edit(plan, "uav1", 0, end_s=a.end_s + 3)
    assert any(f"{a.id}: lasts" in v for v in check_plan(mission1, bad))


def test_missing_brick(mission1):
    plan = drop(valid_plan(mission1), "uav1", lambda a: a.brick == "B1.1")
    plan = drop(plan, "uav2", lambda a: a.brick == "B1.1")
    plan = drop(plan, "ugv1", lambda a: a.brick == "B1.1")
    assert any("brick B1.1 (green): never placed" in v for v in check_plan(mission1, plan))


def test_disallowed_option(mission1):
    plan = valid_plan(mission1)
    ugv = plan.agents["ugv1"]["actions"]
    # move the UGV's brick's actions onto uav1 twice -> two agents do it, not an option
    moved = [dataclasses.replace(a, agent="uav1", id=a.id.replace("ugv1", "uav1x"))
             for a in ugv[:4]]
    agents = dict(plan.agents)
    agents["uav1"] = {**plan.agents["uav1"], "actions": plan.agents["uav1"]["actions"] + moved}
    bad = dataclasses.replace(plan, agents=agents)
    assert any("which is not an allowed option" in v or "twice" in v
               for v in check_plan(mission1, bad))


def test_enables_violated(mission1):
    plan = valid_plan(mission1)
    idx = plan.action_index()
    # shift the whole second brick earlier: its GP now starts before PU of the first ends
    b2 = [a for a in plan.actions() if a.brick == "B1.2"]
    agent = b2[0].agent
    acts = []
    for a in plan.agents[agent]["actions"]:
        if a.brick == "B1.2":
            a = dataclasses.replace(a, start_s=a.start_s - 15, end_s=a.end_s - 15)
        acts.append(a)
    agents = dict(plan.agents)
    agents[agent] = {**plan.agents[agent], "actions": acts}
    bad = dataclasses.replace(plan, agents=agents)
    v = check_plan(mission1, bad)
    pu1 = [a for a in idx.values() if a.brick == "B1.1" and a.action == "PU"][0]
    assert any(f"before {pu1.id} ends" in x and "offset" in x for x in v), v


def test_carry_slot(mission1):
    plan = valid_plan(mission1)
    uav1 = plan.agents["uav1"]["actions"]
    second_gp = [i for i, a in enumerate(uav1) if a.action == "GP"][1]
    first_pd = [a for a in uav1 if a.action == "PD"][0]
    a = uav1[second_gp]
    shift = a.start_s - (first_pd.end_s - 5)
    bad = edit(plan, "uav1", second_gp, start_s=a.start_s - shift, end_s=a.end_s - shift)
    assert any("carry slot overfull" in v for v in check_plan(mission1, bad))


def test_joint_not_simultaneous(mission1):
    plan = valid_plan(mission1)
    i = next(k for k, a in enumerate(plan.agents["uav2"]["actions"]) if a.brick == "B1.3"
             and a.action == "GW")
    a = plan.agents["uav2"]["actions"][i]
    bad = edit(plan, "uav2", i, start_s=a.start_s + 1, end_s=a.end_s + 1)
    assert any("joint GW is not simultaneous" in v for v in check_plan(mission1, bad))


def test_after_must_cover_dependencies(mission1):
    plan = valid_plan(mission1)
    a = next(x for x in plan.actions() if x.brick == "B1.2" and x.action == "GP")
    i = plan.agents[a.agent]["actions"].index(a)
    bad = edit(plan, a.agent, i, after=())
    v = check_plan(mission1, bad)
    assert any(f"{a.id}: its `after` does not include" in x for x in v), v


def test_metrics_recomputed(mission1):
    plan = valid_plan(mission1)
    bad = dataclasses.replace(plan, metrics=dataclasses.replace(plan.metrics, makespan_s=1.0))
    assert any("metrics.makespan_s" in v for v in check_plan(mission1, bad))


def test_wrong_target(mission1):
    plan = valid_plan(mission1)
    i = next(k for k, a in enumerate(plan.agents["uav1"]["actions"]) if a.action == "PD")
    bad = edit(plan, "uav1", i, target=(9.0, 9.0, 9.0))
    assert any("is not the slot grip point" in v for v in check_plan(mission1, bad))


def test_check_cli(mission1, tmp_path, capsys):
    plan = valid_plan(mission1)
    good, bad = tmp_path / "good.json", tmp_path / "bad.json"
    write_plan(plan, good)
    write_plan(dataclasses.replace(plan, metrics=dataclasses.replace(plan.metrics, cost=1.0)), bad)
    mission = str(MISSIONS / "paper_mission1.yaml")
    assert main(["check", mission, str(good)]) == 0
    assert main(["check", mission, str(bad)]) == 1
    out = capsys.readouterr().out
    assert "violation: metrics.cost" in out
    (tmp_path / "junk.json").write_text("{not json")
    assert main(["check", mission, str(tmp_path / "junk.json")]) == 2    # a bad plan file
    assert "junk.json: JSON syntax error: line 1, column 2" in capsys.readouterr().err


def test_gantt_written(mission1, tmp_path):
    from planner.gantt import draw_gantt, shaping_edges
    plan = valid_plan(mission1)
    edges = shaping_edges(plan)
    assert edges and all(plan.action_index()[s].brick != plan.action_index()[d].brick
                         for s, d in edges)
    for name in ("g.png", "g.svg"):
        out = draw_gantt(plan, tmp_path / name)
        assert out.stat().st_size > 5000
    assert (tmp_path / "g.svg").read_text().lstrip().startswith("<?xml")
