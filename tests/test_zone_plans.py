"""The zone model end to end: every solver's plans obey it, the checker catches overlapping
zone holds, the paper variant keeps the chain, gpgp ends with the Evaluator's schedule."""

from __future__ import annotations

import dataclasses
import random

import pytest

from bench import missions as gen
from conftest import MISSIONS
from planner.check import check_plan
from planner.domain import build_structure
from planner.mission import load_mission
from planner.problem import derive_problem
from planner.solvers import SolveOptions, plan_mission
from planner.taems import text as taems_text
from planner.timing import Calendars, Evaluator
from planner.zones import build_zones

SHIPPED = ["paper_mission1", "paper_mission2", "mbzirc2020"]


def _shipped(name):
    return load_mission(MISSIONS / f"{name}.yaml")


def _random_missions():
    out = [gen.load(g) for g in gen.paper_size_missions(7, 2)]
    out.append(gen.load(gen.generate(gen.scaling_spec(3, 30, 6))))
    return out


@pytest.fixture(scope="module")
def plans():
    """Plans of every solver, zone model, on the shipped and some random missions."""
    out = {}
    missions = [(n, _shipped(n)) for n in SHIPPED] + [(m.name, m) for m in _random_missions()]
    for name, m in missions:
        for solver in ("gpgp", "auction", "exact"):
            opts = SolveOptions(time_limit_s=3.0 if solver == "exact" else None, model="zones")
            out[(name, solver)] = (m, *plan_mission(m, solver, opts))
    return out


def test_every_solvers_zone_plans_pass_the_checker(plans):
    for (name, solver), (m, plan, _res) in plans.items():
        assert plan.solver["model"] == "zones"
        assert check_plan(m, plan) == [], (name, solver)
        # the plan names the zones its actions hold, as the zone model says
        z = build_zones(m)
        for a in plan.actions():
            want = z.pick[a.brick] if a.action in ("GP", "PU") else z.place[a.brick]
            assert a.zones == want, a.id


def test_zones_beat_the_chain_on_mbzirc2020(plans):
    m, plan, _ = plans[("mbzirc2020", "gpgp")]
    chain, _ = plan_mission(m, "gpgp", problem=derive_problem(m, model="chain"))
    assert chain.solver["model"] == "chain"
    assert chain.metrics.makespan_s == pytest.approx(1432.767, abs=1e-3)   # issue 10's figure
    # issue 10 asks for 0.6x; with the UAVs' take-off and the joint pairs' rendezvous in the
    # zone model (not in the chain's) the plan is 875 s, 0.61x (issue 10 note, 2026-12-16)
    assert plan.metrics.makespan_s <= 0.62 * chain.metrics.makespan_s


def test_gpgp_ends_with_the_evaluators_schedule_in_its_order(plans):
    for (name, solver), (m, plan, res) in plans.items():
        if solver != "gpgp":
            continue
        p = derive_problem(m, model="zones")
        index = {b.id: k for k, b in enumerate(p.bricks)}
        order = [index[b] for b in res.info["priority_order"]]
        choice = [res.schedule[b.id].option for b in p.bricks]
        t = Evaluator(p).timeline(choice, order)
        for k, b in enumerate(p.bricks):
            assert res.schedule[b.id].starts == pytest.approx(t.starts[k], abs=1.5e-3), name


def test_zone_plans_are_deterministic():
    m = _shipped("paper_mission2")
    for solver in ("gpgp", "auction"):
        a = plan_mission(m, solver, SolveOptions(model="zones"))[1].schedule
        b = plan_mission(m, solver, SolveOptions(model="zones"))[1].schedule
        assert a == b, solver


def test_overlapping_zone_holds_are_refused_naming_both_bricks_and_the_zone(plans):
    m, plan, _ = plans[("mbzirc2020", "gpgp")]
    by_brick = {}
    for a in plan.actions():
        by_brick.setdefault(a.brick, []).append(a)
    pair = None
    for b1, acts1 in by_brick.items():
        for b2, acts2 in by_brick.items():
            if b1 < b2 and plan.bricks[b1]["colour"] == plan.bricks[b2]["colour"] == "red":
                pair = (b1, b2)
                break
        if pair:
            break
    b1, b2 = pair
    pu1 = next(a for a in by_brick[b1] if a.action == "PU")
    pu2 = next(a for a in by_brick[b2] if a.action == "PU")
    shift = pu1.start_s - pu2.start_s + 1.0           # b2 picks 1 s after b1 starts picking
    agents = {}
    for aid, entry in plan.agents.items():
        acts = [dataclasses.replace(a, start_s=round(a.start_s + shift, 3),
                                    end_s=round(a.end_s + shift, 3))
                if a.brick == b2 else a for a in entry["actions"]]
        agents[aid] = {**entry, "actions": acts}
    bad = dataclasses.replace(plan, agents=agents)
    found = [v for v in check_plan(m, bad) if v.startswith("zone pile:red:")]
    assert any(b1 in v and b2 in v and "overlap" in v for v in found), found


def test_the_paper_variant_keeps_the_chain_and_its_plans():
    for name in SHIPPED:
        m = _shipped(name)
        p = derive_problem(m)                       # the default model: the chain
        assert p.zones == () and any(x.kind == "offset" for x in p.precedences)
        for solver in ("gpgp", "auction"):
            plan, res = plan_mission(m, solver, SolveOptions(variant="paper"))
            assert plan.solver["model"] == "chain"
            assert all(a.zones == () for a in plan.actions())
            _plan, again = plan_mission(m, solver, SolveOptions(variant="paper"), problem=p)
            assert res.schedule == again.schedule
            assert check_plan(m, plan) == []
    # the paper variant's makespans of the competition mission, measured before the zone
    # model existed (commit cb129bb): gpgp 1836.63 s, the auction 1432.767 s
    m = _shipped("mbzirc2020")
    for solver, expected in (("gpgp", 1836.63), ("auction", 1432.767)):
        plan, _ = plan_mission(m, solver, SolveOptions(variant="paper"))
        assert plan.metrics.makespan_s == pytest.approx(expected, abs=1e-3), solver


def test_orange_isolation_is_dropped_only_where_the_zones_cover_it():
    for name in SHIPPED:
        m = _shipped(name)
        z = build_zones(m)
        p = derive_problem(m, model="zones")
        order = [b.id for b in p.bricks]
        joint = {b.id for b in p.bricks if b.colour == "orange"}
        kept = {(x.frm[0], x.to[0]) for x in p.precedences if x.kind == "isolate"}
        for prev, nxt in zip(order, order[1:]):
            for j, other in ((prev, nxt), (nxt, prev)):
                if j not in joint:
                    continue
                covered = set(z.place[other]) <= set(z.place[j])
                assert covered or (prev, nxt) in kept, (name, prev, nxt)
        # on the shipped walls the orange brick's place zones include its neighbours'
        assert not kept, name


def test_taems_text_round_trip_with_zones():
    m = _shipped("paper_mission2")
    s = build_structure(m, "zones")
    text = taems_text.dumps(s)
    assert "(spec_non_consumable_resource (label zone:pile:red)" in text
    assert "(spec_uses " in text and "(hold_before " in text
    back = taems_text.loads(text)
    assert back == s
    assert derive_problem(m, back) == derive_problem(m, model="zones")


def test_calendars_find_the_earliest_free_gap():
    rng = random.Random(5)
    for _ in range(300):
        cal = Calendars(2)
        booked = {0: [], 1: []}
        for _ in range(rng.randint(0, 8)):
            z = rng.randint(0, 1)
            lo = rng.uniform(0, 50)
            hi = lo + rng.uniform(0.1, 8)
            cal.book([z], lo, hi)
            booked[z].append((lo, hi))
        zones = rng.choice([[0], [1], [0, 1]])
        t, before, span = rng.uniform(0, 40), rng.uniform(0, 3), rng.uniform(0.5, 6)
        s = cal.earliest(zones, t, before, span)

        def free(x):
            return all(hi <= x - before + 1e-9 or lo >= x + span - 1e-9
                       for z in zones for lo, hi in booked[z])
        assert s >= t and free(s)
        # no earlier start is free: candidates are t and the ends of bookings (+ before)
        cands = [t] + [hi + before for z in zones for _lo, hi in booked[z] if hi + before >= t]
        assert s == pytest.approx(min(x for x in cands if free(x)))


def test_taems_yaml_round_trip_with_zones():
    from planner.taems import yaml_io
    m = _shipped("paper_mission1")
    s = build_structure(m, "zones")
    assert yaml_io.loads(yaml_io.dumps(s)) == s


def test_a_plan_file_keeps_the_zones(tmp_path, plans):
    from planner.plan import read_plan, write_plan
    m, plan, _ = plans[("paper_mission1", "gpgp")]
    for suffix in (".json", ".yaml"):
        write_plan(plan, tmp_path / f"p{suffix}")
        back = read_plan(tmp_path / f"p{suffix}")
        assert back.actions() == plan.actions()
        assert check_plan(m, back) == []


def test_bench_table1_measures_the_zone_model_in_its_own_section(tmp_path):
    from bench import table1
    out = tmp_path / "B.md"
    csv = tmp_path / "t.csv"
    rc = table1.main(seed=3, count=1, time_limit=1.0, csv_path=csv, out=out,
                     solvers=["gpgp", "auction"], model="zones")
    text = out.read_text()
    assert rc == 0 and "<!-- BEGIN table1-zones -->" in text and "<!-- BEGIN table1 -->" not in text
    assert "Table I under the zone model" in text
    import csv as csv_module
    rows = list(csv_module.DictReader(csv.open()))
    assert rows and {r["model"] for r in rows} == {"zones"}
