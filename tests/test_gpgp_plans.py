"""Every gpgp plan passes the independent checker; runs are deterministic; failures are clear."""

from __future__ import annotations

import pytest

from bench.table1 import CRITERIA
from conftest import MISSIONS
from planner.check import check_plan
from planner.gpgp.agent import PlanningAgent
from planner.gpgp.params import GpgpParams
from planner.gpgp.scheduler import LocalTask, schedule
from planner.gpgp.transport import InProcessTransport
from planner.gpgp.view import subjective_view
from planner.mission import load_mission
from planner.problem import derive_problem
from planner.solvers import SolveOptions, SolverError, plan_mission, solve
from planner.timing import Evaluator

SHIPPED = ("paper_mission1", "paper_mission2", "mbzirc2020")


def random_missions(count: int, seed: int = 7, **spec):
    """Seeded random missions (paper_mission1 size unless `spec` says otherwise)."""
    bench = pytest.importorskip("bench.missions")
    return [bench.load(bench.generate(bench.MissionSpec(seed=seed * 100 + k, **spec)))
            for k in range(count)]


def plan_ok(mission, variant, **params):
    plan, result = plan_mission(mission, "gpgp", SolveOptions(variant=variant, params=params))
    assert check_plan(mission, plan) == []
    assert plan.solver["name"] == "gpgp" and plan.solver["variant"] == variant
    return plan, result


@pytest.mark.parametrize("variant", ["mortar", "paper"])
@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_missions(name, variant):
    mission = load_mission(MISSIONS / f"{name}.yaml")
    for crit in ((None, None, None),) + CRITERIA[:2] + CRITERIA[4:]:
        plan, result = plan_ok(mission.with_criteria(*crit), variant)
        assert result.info["commit_rounds"] >= 2
        assert result.info["messages"] >= 3 * len(mission.agents)


@pytest.mark.parametrize("variant", ["mortar", "paper"])
def test_random_small_missions(variant):
    for k, mission in enumerate(random_missions(6)):
        plan_ok(mission.with_criteria(*CRITERIA[k % len(CRITERIA)]), variant)


@pytest.mark.parametrize("variant", ["mortar", "paper"])
def test_random_missions_with_other_teams(variant):
    teams = random_missions(2, seed=8, bricks=16, uavs=3, ugvs=2) + \
        random_missions(2, seed=9, bricks=12, uavs=4, ugvs=0)
    for k, mission in enumerate(teams):
        plan, _ = plan_ok(mission.with_criteria(*CRITERIA[k % len(CRITERIA)]), variant)
        assert set(plan.agents) == {a.id for a in mission.agents}


def test_deterministic_for_a_seed(mission1):
    p = derive_problem(mission1.with_criteria(0.35, 0.15, 0.5))
    runs = [solve(p, "gpgp", SolveOptions(seed=3, trace=True)) for _ in range(2)]
    assert runs[0].schedule == runs[1].schedule
    assert runs[0].trace == runs[1].trace
    assert runs[0].info == runs[1].info


def test_seed_changes_only_the_perturbations(mission1):
    p = derive_problem(mission1)
    ev = Evaluator(p)
    scores = set()
    for seed in range(3):
        r = solve(p, "gpgp", SolveOptions(seed=seed))
        scores.add(round(ev.score([r.schedule[b.id].option for b in p.bricks]), 9))
    assert len(scores) == 1          # the optimum is found from every seed on this mission


@pytest.mark.parametrize("rounds", [0, 1])
def test_non_convergence_is_a_clear_error(mission1, rounds):
    p = derive_problem(mission1)
    with pytest.raises(SolverError, match=r"did not converge within \d+ round"):
        solve(p, "gpgp", SolveOptions(params={"max_rounds": rounds}))


def test_enough_rounds_converge(mission1):
    p = derive_problem(mission1)
    needed = solve(p, "gpgp", SolveOptions()).info["commit_rounds"]
    solve(p, "gpgp", SolveOptions(params={"max_rounds": needed}))
    with pytest.raises(SolverError, match="did not converge"):
        solve(p, "gpgp", SolveOptions(params={"max_rounds": needed - 1}))


def test_bad_settings_are_refused(mission1):
    p = derive_problem(mission1)
    with pytest.raises(SolverError, match="unknown gpgp parameter.*no_such_knob"):
        solve(p, "gpgp", SolveOptions(params={"no_such_knob": 1}))
    with pytest.raises(SolverError, match="unknown variant"):
        solve(p, "gpgp", SolveOptions(variant="fast"))
    with pytest.raises(SolverError, match="r2_mode"):
        solve(p, "gpgp", SolveOptions(params={"r2_mode": "sometimes"}))
    with pytest.raises(SolverError, match="trade_restarts must be int"):
        solve(p, "gpgp", SolveOptions(params={"trade_restarts": "many"}))
    with pytest.raises(SolverError, match="delta must lie in"):
        solve(p, "gpgp", SolveOptions(params={"delta": 1.5}))
    ok = solve(p, "gpgp", SolveOptions(params={"max_rounds": 40.0, "delta": 1}))
    assert ok.info["params"] == {"max_rounds": 40, "delta": 1.0}


def test_a_silent_agent_is_reported_not_waited_for(mission1):
    """With one team member missing, the others stop at discovery and say whom they wait for."""
    p = derive_problem(mission1)
    t = InProcessTransport()
    agents = [PlanningAgent(subjective_view(p, a), t, GpgpParams()) for a in ("uav1", "uav2")]
    for a in agents:
        a.start()
    t.run()
    assert [a.phase for a in agents] == ["discovery", "discovery"]
    assert "ugv1" in agents[0].waiting_for()


def test_each_agent_sees_only_its_part(mission1):
    p = derive_problem(mission1)
    ugv = subjective_view(p, "ugv1")
    colours = {t.colour for t in ugv.tasks}
    assert colours == {"red", "green"}                     # no blue, no orange for the UGV
    for agent in ("uav1", "uav2", "ugv1"):
        for t in subjective_view(p, agent).tasks:
            assert t.options and all(agent in o.agents for o in t.options)


def test_variants_and_options_are_reported(mission1):
    _, mortar = plan_ok(mission1, "mortar")
    _, paper = plan_ok(mission1, "paper")
    assert "trade" in mortar.info["protocol"] and mortar.info["r2"] == "binary"
    assert "trade" not in paper.info["protocol"] and paper.info["r2"] == "endtime"
    assert paper.info["trade_rounds"] == 0
    _, tuned = plan_ok(mission1, "mortar", trade=False, delta=0.9)
    assert tuned.info["trade_rounds"] == 0 and tuned.info["delta"] == 0.9
    assert tuned.info["params"] == {"trade": False, "delta": 0.9}


def test_local_scheduler_honours_commitments_slot_and_joint_start():
    d = (10.0, 5.0, 10.0, 5.0)
    tasks = [LocalTask("A", ("uav1",), d, ((), (), (), ())),
             LocalTask("J", ("uav1", "uav2"), d, ((("X", 1, 0.0),), (), (), ())),
             LocalTask("C", ("uav1",), d, ((), (), (), (("A", 3, 2.0),)))]
    s = schedule(tasks, known={}, partner_ready={})
    assert s.starts["A"] == (0.0, 10.0, 15.0, 25.0)
    assert s.starts["J"][0] == 30.0                        # carry slot: after PD(A)
    assert s.ready == {"J": 30.0}
    s = schedule(tasks, known={("X", 1): 42.0}, partner_ready={"J": 50.0})
    assert s.starts["J"][0] == 50.0                        # common start with the partner
    s = schedule(tasks, known={("X", 1): 70.0}, partner_ready={"J": 50.0})
    assert s.starts["J"] == (70.0, 80.0, 85.0, 95.0)       # PU(X) of another agent enables GP(J)
    assert s.ends["C"][3] == pytest.approx(s.starts["C"][3] + 5.0)
    assert s.starts["C"][0] == s.ends["J"][3]


def test_a_team_of_one_plans_alone(mission1):
    """No partner to wait for: every barrier is the agent's own message (no deep recursion)."""
    import dataclasses

    p = derive_problem(mission1)
    keep = [b for b in p.bricks if any(o.agents == ("uav1",) for o in b.options)]
    ids = {b.id for b in keep}
    bricks = tuple(dataclasses.replace(b, options=tuple(o for o in b.options
                                                        if o.agents == ("uav1",)))
                   for b in keep)
    solo = dataclasses.replace(
        p, agents=tuple(a for a in p.agents if a.id == "uav1"), bricks=bricks,
        precedences=tuple(x for x in p.precedences if x.frm[0] in ids and x.to[0] in ids),
        carry_capacity={"uav1": 1})
    r = solve(solo, "gpgp", SolveOptions(params={"trade_restarts": 2000,
                                                 "trade_max_rounds": 2000}))
    assert set(r.schedule) == ids
    assert r.info["trade_rounds"] > 1000          # far deeper than the recursion limit allows


def test_a_stranger_is_refused(mission1):
    from planner.gpgp.agent import ProtocolError
    from planner.gpgp.messages import Hello

    p = derive_problem(mission1)
    agent = PlanningAgent(subjective_view(p, "uav1"), InProcessTransport(), GpgpParams())
    with pytest.raises(ProtocolError, match="not in the team"):
        agent.handle(Hello("intruder", "uav", 1))


def test_deterministic_across_processes():
    """Same seed, different hash seeds: the same conversation and plan (no set-order luck)."""
    import os
    import subprocess
    import sys

    code = ("import hashlib, json\n"
            "from planner.mission import load_mission\n"
            "from planner.problem import derive_problem\n"
            "from planner.solvers import solve, SolveOptions\n"
            f"p = derive_problem(load_mission({str(MISSIONS / 'paper_mission2.yaml')!r}))\n"
            "r = solve(p, 'gpgp', SolveOptions(trace=True, seed=5))\n"
            "s = sorted((k, v.option, v.starts) for k, v in r.schedule.items())\n"
            "print(hashlib.sha256(json.dumps([r.trace, s]).encode()).hexdigest())\n")
    digests = set()
    for h in ("1", "2"):
        env = {**os.environ, "PYTHONHASHSEED": h}
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                             text=True, check=True)
        digests.add(out.stdout.strip())
    assert len(digests) == 1
