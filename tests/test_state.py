"""Planning from a live state: restrict() (physics, orange with one UAV, ready times, pile
stock), every solver from a state, the checker against a state, `mortar plan --from-state`."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest

from mortar.cli import main
from mortar.paths import MISSIONS
from planner.check import check_plan
from planner.mission import load_mission
from planner.problem import derive_problem
from planner.solvers import SolveOptions, plan_mission
from planner.state import (AgentState, MissionState, empty_state, read_state, restrict,
                           state_to_dict, write_state)


@pytest.fixture(scope="module")
def m1():
    return load_mission(MISSIONS / "paper_mission1.yaml")


@pytest.fixture(scope="module")
def m2():
    return load_mission(MISSIONS / "paper_mission2.yaml")


def state(mission, t=0.0, placed=(), out=(), ready=None, carrying=None, taken=None, lost=None):
    agents = tuple(AgentState(a.id, a.id not in out, None, (ready or {}).get(a.id, t),
                              (carrying or {}).get(a.id), "died" if a.id in out else "")
                   for a in mission.agents)
    return MissionState(mission.sha256, t, 1, tuple(placed), (), agents, dict(taken or {}),
                        dict(lost or {}))


def test_empty_state_is_the_fresh_problem(m1):
    p = derive_problem(m1)
    r = restrict(p, empty_state(m1), m1)
    assert [b.id for b in r.problem.bricks] == [b.id for b in p.bricks]
    assert not r.dropped and not r.placed


def test_orange_with_one_uav_dropped_with_what_rests_on_it(m1):
    p = derive_problem(m1)
    r = restrict(p, state(m1, out=("uav2",)), m1)
    # B1.3 is orange (two UAVs); everything of layers 2 and 3 rests on it directly or not
    assert "B1.3" in r.dropped and "UAV" in r.dropped["B1.3"]
    for b in ("B2.1", "B2.2", "B2.3", "B2.4", "B3.1", "B3.2", "B3.3"):
        assert b in r.dropped and "rests on" in r.dropped[b]
    left = {b.id for b in r.problem.bricks}
    assert left == {"B1.1", "B1.2", "B1.4"}
    assert all("uav2" not in o.agents for b in r.problem.bricks for o in b.options)
    assert [a.id for a in r.problem.agents] == ["uav1", "ugv1"]


def test_placed_bricks_go_and_their_enables_are_satisfied(m1):
    p = derive_problem(m1)
    r = restrict(p, state(m1, placed=("B1.1", "B1.2", "B1.3")), m1)
    ids = {b.id for b in r.problem.bricks}
    assert ids.isdisjoint({"B1.1", "B1.2", "B1.3"})
    assert all(x.frm[0] in ids and x.to[0] in ids for x in r.problem.precedences)
    assert r.placed == ("B1.1", "B1.2", "B1.3")


def test_lost_brick_without_spare_drops_it_and_what_rests_on_it(m1):
    # every green pile brick is taken (two placed + one lost with B1.1's slot still empty)
    p = derive_problem(m1)
    greens = [b.id for b in p.bricks if b.colour == "green"]
    n_green = len(greens)
    st = state(m1, placed=("B1.2", "B1.3", "B1.4"), taken={"green": tuple(range(n_green))},
               lost={"B1.1": "dropped in transit"})
    r = restrict(p, st, m1)
    assert "spare" in r.dropped["B1.1"] or "no brick left" in r.dropped["B1.1"]
    assert "rests on" in r.dropped["B2.1"]          # B2.1 rests on B1.1
    assert "B2.3" not in r.dropped                   # red on the orange: still buildable


def test_spares_replace_a_lost_brick(m1):
    piles = dict(m1.piles)
    piles["green"] = replace(piles["green"], spares=1)
    m = replace(m1, piles=piles)
    p = derive_problem(m)
    st = state(m, placed=("B1.2",), taken={"green": (0,)}, lost={"B1.1": "dropped"})
    r = restrict(p, st, m)
    assert "B1.1" not in r.dropped and "B2.1" not in r.dropped
    plan, _ = plan_mission(m, "gpgp", SolveOptions(), state=st)
    assert plan.bricks["B1.1"]["pile_index"] != 0                 # not the emptied position
    assert check_plan(m, plan, st) == []


def test_ready_times_respected_by_every_solver(m2):
    ready = {"uav1": 120.0, "uav2": 60.0, "uav3": 60.0, "ugv1": 90.0}
    st = state(m2, t=60.0, placed=("B1.1", "B1.2"), ready=ready, taken={"red": (0,),
                                                                        "green": (0,)})
    for solver in ("gpgp", "auction", "exact"):
        plan, _ = plan_mission(m2, solver, SolveOptions(time_limit_s=5), state=st)
        assert check_plan(m2, plan, st) == [], solver
        for aid, entry in plan.agents.items():
            for a in entry["actions"]:
                assert a.start_s >= ready[aid] - 1e-3, (solver, a.id)
        assert "B1.1" not in plan.bricks and "B2.1" in plan.bricks


def test_uav_death_mission2_survivors_plan_everything_they_can(m2):
    st = state(m2, t=100.0, placed=("B1.1", "B1.2", "B1.3"), out=("uav3",),
               taken={"red": (0,), "green": (0,), "orange": (0,)})
    plan, _ = plan_mission(m2, "gpgp", SolveOptions(), state=st)
    assert check_plan(m2, plan, st) == []
    assert not plan.agents.get("uav3", {"actions": []})["actions"]
    # two UAVs are left: the orange B2.4 can still be built, so nothing is out of reach
    assert plan.solver["from_state"]["dropped"] == {}
    assert len(plan.bricks) == 17


def test_carried_brick_keeps_its_carrier_and_goes_first(m1):
    st = state(m1, t=50.0, placed=("B1.1",), carrying={"uav1": "B1.2"},
               taken={"green": (0,), "red": (0,)})
    p = derive_problem(m1)
    r = restrict(p, st, m1)
    b = next(x for x in r.problem.bricks if x.id == "B1.2")
    assert [o.agents for o in b.options] == [("uav1",)]
    assert b.options[0].durations[:2] == (0.0, 0.0)
    plan, _ = plan_mission(m1, "auction", SolveOptions(), state=st)
    assert check_plan(m1, plan, st) == []
    first = plan.agents["uav1"]["actions"][0]
    assert first.brick == "B1.2"


def test_checker_rejects_a_fresh_plan_against_a_state(m1):
    fresh, _ = plan_mission(m1, "gpgp", SolveOptions())
    mine = next(a for a in fresh.agents["uav1"]["actions"] if not a.partners)  # uav1 stays in
    st = state(m1, t=30.0, placed=(mine.brick,), out=("uav2",),
               taken={mine.colour: (0,)})
    problems = check_plan(m1, fresh, st)
    text = "\n".join(problems)
    assert f"{mine.brick}: already placed" in text
    assert "agent uav2 is out" in text
    assert "out of reach" in text                         # B1.3 needs two UAVs
    assert "before uav1 is ready" in text


def test_state_file_round_trip(tmp_path, m1):
    st = state(m1, t=12.5, placed=("B1.1",), out=("uav2",), carrying={"uav1": "B1.2"},
               taken={"green": (0, 1)}, lost={"B1.4": "carrier uav2 died"})
    path = tmp_path / "s.json"
    write_state(st, path)
    assert read_state(path) == st
    assert state_to_dict(read_state(path)) == json.loads(path.read_text())


def test_cli_from_state(tmp_path, m1, capsys):
    st = state(m1, t=30.0, placed=("B1.1", "B1.2"), out=("uav2",),
               taken={"green": (0,), "red": (0,)})
    write_state(st, tmp_path / "s.json")
    rc = main(["plan", str(MISSIONS / "paper_mission1.yaml"), "--from-state",
               str(tmp_path / "s.json"), "-o", str(tmp_path / "p.json")])
    out = capsys.readouterr().out
    assert rc == 0
    assert "out of reach: B1.3" in out and "UAV" in out
    plan = json.loads((tmp_path / "p.json").read_text())
    assert set(plan["bricks"]) == {"B1.4"}


def test_cli_broken_state_file(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"format": "mortar-state/1", "placed": [3],
                               "agents": {"uav1": {"available": "yes"}}}))
    rc = main(["plan", str(MISSIONS / "paper_mission1.yaml"), "--from-state", str(bad),
               "-o", str(tmp_path / "p.json")])
    err = capsys.readouterr().err
    assert rc == 2
    assert f"{bad}: mission_sha256: missing required field" in err
    assert "placed[0]: expected a string" in err
    assert "agents.uav1.available: expected true or false" in err
    assert not (tmp_path / "p.json").exists()
    (tmp_path / "nojson.json").write_text("{")
    assert main(["plan", "--from-state", str(tmp_path / "nojson.json")]) == 2
    assert "cannot parse state" in capsys.readouterr().err


def test_gpgp_replans_by_recoordination_among_the_survivors(m2):
    st = state(m2, t=80.0, placed=("B1.1",), out=("uav2",), ready={"uav1": 95.0},
               taken={"red": (0,)})
    plan, result = plan_mission(m2, "gpgp", SolveOptions(trace=True), state=st)
    senders = {msg["sender"] for msg in result.trace}
    assert senders == {"uav1", "uav3", "ugv1"}          # the same protocol, survivors only
    hellos = [m for m in result.trace if m["type"] == "Hello"]
    assert {h["sender"]: h["payload"]["ready_s"] for h in hellos}["uav1"] == 95.0
    assert check_plan(m2, plan, st) == []


def test_a_brick_fallen_onto_the_wall_blocks_the_slots_under_it(m1):
    from planner.debris import blocked_slots
    from planner.wall import wall_bricks

    slots = {b.id: b for b in wall_bricks(m1)}
    b13 = slots["B1.3"]
    # an orange brick lost in its own descent lies over its slot (and nothing else)
    over = blocked_slots(m1, {"B1.1", "B1.2"}, b13.centre[:2], b13.yaw_deg, "orange")
    assert set(over) == {"B1.3"} and "fell at" in over["B1.3"]
    # a red brick that fell onto a built B1.1 lies under B2.1's slot, not in B1.1's
    b11 = slots["B1.1"]
    on_top = blocked_slots(m1, {"B1.1"}, b11.centre[:2], b11.yaw_deg, "red")
    assert "B1.1" not in on_top and "B2.1" in on_top
    # one that fell a metre beside the wall blocks nothing
    assert blocked_slots(m1, set(), (b13.centre[0], b13.centre[1] + 1.0), 0.0, "orange") == {}


def test_blocked_slot_is_dropped_with_what_rests_on_it(m1):
    p = derive_problem(m1)
    st = replace(state(m1, placed=("B1.1", "B1.2")), blocked={"B1.3": "lost brick B1.3 lies on it"})
    r = restrict(p, st, m1)
    assert r.dropped["B1.3"].startswith("its slot is blocked: lost brick B1.3")
    assert "rests on" in r.dropped["B2.2"]
    assert "B1.4" not in r.dropped
    plan, _ = plan_mission(m1, "gpgp", SolveOptions(), state=st)
    assert "B1.3" not in plan.bricks and check_plan(m1, plan, st) == []



def test_state_file_keeps_blocked_slots(tmp_path, m1):
    st = replace(state(m1, placed=("B1.1",)), blocked={"B2.1": "a red brick lies on it"})
    path = tmp_path / "s.json"
    write_state(st, path)
    assert read_state(path) == st
    bad = json.loads(path.read_text())
    bad["blocked"] = {"B9.9": "x"}
    path.write_text(json.dumps(bad))
    from planner.state import check_state
    assert any("B9.9" in p.message for p in check_state(m1, read_state(path)))


def test_bricks_over_one_whose_carriers_all_hold_others_go_with_it(m2):
    # fault campaign paper_mission2 uav_death seed 0: uav2 and ugv1 out, B1.3 blocked, uav1
    # holds B3.1 and uav3 holds B4.1 - both rest (at last) on B2.1, which no free hand can
    # place: B2.1 goes, and so does everything above it, carried or not
    agents = tuple(AgentState(a.id, a.id not in ("uav2", "ugv1"), None, 285.0,
                              {"uav1": "B3.1", "uav3": "B4.1"}.get(a.id),
                              "out" if a.id in ("uav2", "ugv1") else "")
                   for a in m2.agents)
    st = MissionState(m2.sha256, 285.0, 4, ("B1.1", "B1.2", "B1.4", "B1.5", "B1.6"), (),
                      agents, {}, {}, {"B1.3": "lost brick B1.3 may lie on it"})
    r = restrict(derive_problem(m2), st, m2)
    assert "uav3 holds B4.1" in r.dropped["B2.1"] or "holds" in r.dropped["B2.1"]
    for b in ("B3.1", "B3.2", "B4.1"):
        assert r.dropped[b].startswith("rests on"), (b, r.dropped.get(b))
    assert {b.id for b in r.problem.bricks} == set()


def test_checker_refuses_a_brick_on_a_support_that_is_neither_there_nor_planned(m1):
    st = state(m1, placed=("B1.1", "B1.2", "B1.3", "B1.4"))
    plan, _ = plan_mission(m1, "gpgp", SolveOptions(), state=st)
    assert check_plan(m1, plan, st) == []
    # the same plan judged as if B1.1 were not on the wall: B2.1 would rest on nothing
    problems = check_plan(m1, plan, state(m1, placed=("B1.2", "B1.3", "B1.4")))
    assert "brick B2.1: rests on B1.1, which is neither on the wall nor planned" in problems


def test_a_replanned_version_with_a_carried_brick_reads_back(tmp_path, m1):
    from planner.plan import read_plan, write_plan

    st = state(m1, placed=("B1.1",), carrying={"uav1": "B1.2"})
    plan, _ = plan_mission(m1, "gpgp", SolveOptions(), state=st)
    assert plan.bricks["B1.2"]["pile_index"] == -1          # no pick left for it
    write_plan(plan, tmp_path / "plan-2.json")
    again = read_plan(tmp_path / "plan-2.json")
    assert again.bricks["B1.2"]["pile_index"] == -1 and check_plan(m1, again, st) == []
