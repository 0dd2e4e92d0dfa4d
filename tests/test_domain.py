"""The wall domain's formulas on a small mission computed by hand."""

from __future__ import annotations

import pytest
import yaml

from conftest import AGENTS
from planner.domain import build_structure
from planner.mission import load_mission
from planner.problem import derive_problem
from planner.timing import Evaluator
from planner.wall import pile_positions, wall_bricks

# red slot (0.15, 0): pile 10 m away; green slot (0.65, 0): pile 5 m away (3-4-5);
# blue slot (0.6, 0): pile 6 m away.  uav1: 2 m/s, 1.0/s; ugv1: 0.8 m/s, 0.5/s.
HAND = {
    "format": 1, "name": "hand",
    "arena": {"x": [-20, 20], "y": [-20, 20]},
    "piles": {"red": [0.15, 10.0], "green": [3.65, 4.0], "blue": [0.6, -6.0]},
    "wall": {"origin": [0.0, 0.0], "heading_deg": 0, "gap": 0.05,
             "layers": [["red", "green"], ["blue"]]},
    "team": [{"id": "uav1", "type": "uav", "config": str(AGENTS / "uav1.yaml")},
             {"id": "ugv1", "type": "ugv", "config": str(AGENTS / "ugv1.yaml")}],
    "criteria": {"alpha": 0.5, "beta": 0.35, "gamma": 0.15, "delta": 0.7},
    "timing": {"locate_s": 5, "grab_s": 10, "release_s": 10},
}


@pytest.fixture
def hand(tmp_path):
    path = tmp_path / "hand.yaml"
    path.write_text(yaml.safe_dump(HAND))
    return load_mission(path)


def test_slots_and_supports(hand):
    red, green, blue = wall_bricks(hand)
    assert (red.id, green.id, blue.id) == ("B1.1", "B1.2", "B2.1")
    assert red.centre == pytest.approx((0.15, 0.0, 0.1))
    assert green.centre == pytest.approx((0.65, 0.0, 0.1))   # 0.30 + 0.05 + 0.60 / 2
    assert blue.centre == pytest.approx((0.6, 0.0, 0.3))     # layer 1: bottom at 0.20
    assert blue.supports == ("B1.1", "B1.2")
    assert red.supports == ()


def test_options_durations_costs(hand):
    p = derive_problem(hand)
    red, green, blue = p.bricks
    by_agent = {o.agents: o for o in red.options}
    assert by_agent[("uav1",)].durations == pytest.approx((10.0, 10.0, 5.0, 10.0))
    assert by_agent[("uav1",)].cost == pytest.approx(35.0)
    assert by_agent[("uav1",)].quality == pytest.approx(2.0)
    assert by_agent[("ugv1",)].durations == pytest.approx((17.5, 10.0, 12.5, 10.0))
    assert by_agent[("ugv1",)].cost == pytest.approx(25.0)
    assert by_agent[("ugv1",)].quality == pytest.approx(1.0)
    g = {o.agents: o for o in green.options}
    assert g[("ugv1",)].durations == pytest.approx((11.25, 10.0, 6.25, 10.0))
    assert g[("uav1",)].quality == pytest.approx(2.8)
    assert [o.agents for o in blue.options] == [("uav1",)]   # blue: UAV only
    assert blue.options[0].cost == pytest.approx(31 * 1.5)
    assert (p.q_max, p.d_ref, p.c_ref) == pytest.approx((10.8, 96.0, 111.5))


def test_precedences(hand):
    p = derive_problem(hand)
    got = {(x.kind, x.frm, x.to) for x in p.precedences}
    assert got == {
        ("support", ("B1.1", "PD"), ("B2.1", "PD")),
        ("support", ("B1.2", "PD"), ("B2.1", "PD")),
        ("offset", ("B1.1", "PU"), ("B1.2", "GP")),
        ("offset", ("B1.2", "PU"), ("B2.1", "GP")),
    }


def test_timeline_and_objective_by_hand(hand):
    p = derive_problem(hand)
    ev = Evaluator(p)
    pick = [next(k for k, o in enumerate(b.options) if o.agents == (a,))
            for b, a in zip(p.bricks, ("ugv1", "uav1", "uav1"))]
    tl = ev.timeline(pick)
    assert tl.starts[0] == pytest.approx((0.0, 17.5, 27.5, 40.0))
    assert tl.starts[1] == pytest.approx((27.5, 35.0, 45.0, 47.5))   # GP waits for PU(B1.1)
    assert tl.starts[2] == pytest.approx((57.5, 65.5, 75.5, 78.5))   # carry slot: after PD(B1.2)
    q, d, c = ev.totals(pick)
    assert (q, d, c) == pytest.approx((9.8, 88.5, 101.5))
    expected = 0.5 * 9.8 / 10.8 + 0.35 * (1 - 88.5 / 96) + 0.15 * (1 - 101.5 / 111.5)
    assert ev.score(pick) == pytest.approx(expected)
    assert p.score(q, d, c) == pytest.approx(expected)


def test_structure_shape_and_resources(mission1):
    s = build_structure(mission1)
    orange = s.tasks["TB-B1.3@x2"]
    assert orange.qaf == "q_sum_all" and orange.qaf_local == "q_max"
    assert orange.subtasks == ("TB-B1.3/e1", "TB-B1.3/e2")
    assert s.tasks["TB-B1.3/e1"].subtasks == ("TB-B1.3/e1@uav1", "TB-B1.3/e1@uav2")
    seq = s.tasks["TB-B1.1@ugv1"]
    assert seq.qaf == "q_seq_sum_all"
    assert seq.subtasks == tuple(f"{a}-B1.1@ugv1" for a in ("GP", "PU", "GW", "PD"))
    slot = s.resources["slot@uav1"]
    assert (slot.state, slot.depleted_at, slot.overloaded_at) == (1.0, 0.0, 1.1)
    kinds = {(l.kind, l.frm if l.kind != "limits" else l.to) for l in s.resource_links
             if "B1.1@uav1" in l.frm or "B1.1@uav1" in l.to}
    assert kinds == {("consumes", "GP-B1.1@uav1"), ("limits", "GP-B1.1@uav1"),
                     ("produces", "PD-B1.1@uav1")}
    assert derive_problem(mission1).carry_capacity == {"uav1": 1, "uav2": 1, "ugv1": 1}


def test_orange_isolated_and_pair_option(mission1):
    p = derive_problem(mission1)
    orange = p.brick("B1.3")
    assert [o.agents for o in orange.options] == [("uav1", "uav2")]
    iso = {(x.frm, x.to) for x in p.precedences if x.kind == "isolate"}
    assert iso == {(("B1.2", "PD"), ("B1.3", "GP")), (("B1.3", "PD"), ("B1.4", "GP"))}


def test_ugv_option_not_offered_above_reach(tmp_path):
    data = dict(HAND, wall={"origin": [0, 0], "layers": [["green", "green"], ["green", "green"],
                                                         ["green", "green"], ["red"]]})
    path = tmp_path / "tall.yaml"
    path.write_text(yaml.safe_dump(data))
    p = derive_problem(load_mission(path))
    assert ("ugv1",) in [o.agents for o in p.brick("B3.1").options]      # top 0.6 = reach
    assert ("ugv1",) not in [o.agents for o in p.brick("B4.1").options]  # top 0.8 > reach


def test_pile_row(hand):
    assert pile_positions(hand, "red", 1) == [pytest.approx((0.15, 10.0, 0.1))]
    two = pile_positions(hand, "red", 2)          # across the brick axis, 0.3 m pitch
    assert two[0] == pytest.approx((0.15, 9.85, 0.1)) and two[1] == pytest.approx((0.15, 10.15, 0.1))


def test_a_brick_waits_for_the_lower_slots_it_would_close():
    # B2.4 (layer 2, along 2.25-2.85) ends where B1.4's slot (2.85-3.15) begins: laid first
    # with a centimetre of error it overhangs the slot and B1.4 comes to rest on its edge
    # (seen in the mock under a zone plan). Bricks a brick rests on, however far down, are
    # not listed again.
    from mortar.paths import DEFAULT_MISSION
    from planner.solvers import SolveOptions, plan_mission

    mission = load_mission(DEFAULT_MISSION)
    bricks = {b.id: b for b in wall_bricks(mission)}
    assert bricks["B2.4"].shadows == ("B1.4",) and "B1.4" not in bricks["B2.4"].supports
    assert bricks["B3.1"].shadows == () and bricks["B2.1"].shadows == ()
    structure = build_structure(mission, "zones")
    assert any(r.label.startswith("shadow:") for r in structure.relations)
    for model in ("zones", "chain"):
        plan, _ = plan_mission(mission, "gpgp", SolveOptions(model=model))
        pd = {a.brick: a for a in plan.actions() if a.action == "PD"}
        assert pd["B1.4"].end_s <= pd["B2.4"].start_s + 1e-6
        assert pd["B1.4"].id in pd["B2.4"].after
