"""Recovery end to end in the SITL mock: a missed grasp retried, a brick lost with and
without a spare, a UAV dying (the survivors finish what they can), the safe state when
the policy gives up — and the policy table itself."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest

from executive.demo import fly_in_mock, wall_verdict
from executive.recovery import DEFAULT_RESPONSES, decide
from planner.mission import FAILURE_KINDS, Recovery
from sitl_mock import Faults

SPEEDUP = 10.0


def quiet(_text: str) -> None:
    pass


@pytest.fixture(scope="module")
def mission():
    from mortar.paths import DEFAULT_MISSION
    from planner.mission import load_mission
    return load_mission(DEFAULT_MISSION)


@pytest.fixture(scope="module")
def plan(mission):
    """The default plan: the zone model."""
    from planner.solvers import plan_mission
    return plan_mission(mission, "gpgp")[0]


@pytest.fixture(scope="module")
def chain(mission):
    """The chain model's plan: the scenarios below whose fault times and colours were chosen
    against it (which brick uav1 carries at 8 s, what uav2 does at 30 or 85 s) fly it; the
    recovery they test does not depend on the model."""
    return plan_of(mission, "chain")


def with_spares(mission, **spares):
    piles = {c: replace(p, spares=spares.get(c, p.spares)) for c, p in mission.piles.items()}
    return replace(mission, piles=piles)


def plan_of(mission, model=None):
    from planner.solvers import SolveOptions, plan_mission
    return plan_mission(mission, "gpgp", SolveOptions(model=model))[0]


def events(result, kind):
    path = result.files["log"]
    return [json.loads(line) for line in path.read_text().splitlines()
            if json.loads(line)["event"] == kind]


def no_vehicle_airborne(result):
    # every UAV that flew ended landed (its log says so) or is out with a dead link
    out = result.outcome.out
    for line in result.outcome.safe_state:
        assert "still not landed" not in line, line
    landed = {e["agent"] for e in events(result, "landed")}
    airborne = {e["agent"] for e in events(result, "airborne")}
    assert airborne - landed <= {a for a, why in out.items() if "link" in why}, (airborne, landed)


# -- the policy table -----------------------------------------------------------------------

def test_every_kind_has_a_default_response():
    assert set(DEFAULT_RESPONSES) == set(FAILURE_KINDS)
    policy = Recovery()
    assert decide("grasp_missed", policy, 0).response == "replan"
    assert not decide("brick_lost", policy, 0).agent_out
    d = decide("battery_low", policy, 0, answers=True)
    assert d.agent_out and d.command == "LAND"
    assert decide("link_lost", policy, 0, answers=False).command == ""
    assert decide("mode_lost", policy, 0, own_failsafe=True).command == ""     # not fought
    assert decide("internal", policy, 0).response == "safe_stop"
    assert decide("brick_lost", policy, policy.max_replans).response == "safe_stop"
    assert decide("brick_lost", None, 0).response == "safe_stop"
    again = decide("timeout", policy, 0, repeats=2)           # the same action again
    assert again.response == "land" and again.agent_out


def test_a_failsafe_hold_is_taken_back_a_pilot_is_not_fought():
    from executive.replan import failsafe_hold

    assert failsafe_hold("uav", "px4", "HOLD")             # PX4 offboard loss: hovers
    assert failsafe_hold("ugv", "px4", "HOLD")
    assert failsafe_hold("uav", "ardupilot", "BRAKE")
    assert failsafe_hold("ugv", "ardupilot", "HOLD")
    assert not failsafe_hold("uav", "ardupilot", "HOLD")   # ArduCopter LOITER: a pilot's
    for mode in ("POSCTL", "ALTCTL", "RTL", "LAND", "STABILIZE", "MANUAL"):
        assert not failsafe_hold("uav", "px4", mode)
    d = decide("mode_lost", Recovery(), 0, answers=True, own_failsafe=False)
    assert d.agent_out and d.command == "LAND"
    d = decide("mode_lost", Recovery(), 0, answers=True, own_failsafe=True)
    assert d.agent_out and d.command == ""


def test_after_an_outage_the_failsafe_hold_is_taken_back_and_the_wall_built(mission, plan,
                                                                            tmp_path):
    # a 20 s outage (2 s of wall time at 10x) outlasts PX4's offboard-loss timeout (1 s):
    # every vehicle streaming setpoints drops to HOLD. Heartbeat limit 60 s, so no link is
    # lost: control is taken back, the rest re-planned, the wall built.
    configs = {a.id: replace(a, timeouts=replace(a.timeouts, heartbeat_s=60.0))
               for a in mission.agents}
    result = fly_in_mock(mission, plan, tmp_path, SPEEDUP, "px4", progress=False, say=quiet,
                         configs=configs, faults=Faults(outages=[(60.0, 80.0)]),
                         replan="gpgp")
    failed = [e for e in events(result, "failed") if "left OFFBOARD (now HOLD)" in e["detail"]]
    assert failed, "the outage did not trip the offboard loss"
    regained = {e["agent"] for e in events(result, "regained")}
    assert regained >= {e["agent"] for e in failed}
    assert not result.outcome.out
    complete, right = wall_verdict(result.summary)
    assert complete and right and result.ok, result.summary.wall
    no_vehicle_airborne(result)


def test_mission_overrides_a_response(mission):
    policy = replace(mission.recovery, responses=(("link_lost", "safe_stop"),))
    assert decide("link_lost", policy, 0).response == "safe_stop"
    assert decide("brick_lost", policy, 0).response == "replan"


def test_recovery_section_is_validated(tmp_path):
    from mortar.paths import DEFAULT_MISSION
    from planner.fields import InputError
    from planner.mission import load_mission

    text = DEFAULT_MISSION.read_text()
    base = DEFAULT_MISSION.parent
    bad = tmp_path / "m.yaml"
    bad.write_text(text + "\nrecovery:\n  gripper_retries: -1\n  responses:\n"
                   "    grasp_missed: pray\n    meteor: land\n")
    import shutil
    for f in base.parent.joinpath("agents").glob("*.yaml"):
        (tmp_path.parent / "agents").mkdir(exist_ok=True)
        shutil.copy(f, tmp_path.parent / "agents" / f.name)
    with pytest.raises(InputError) as err:
        load_mission(bad)
    text = str(err.value)
    assert "recovery.gripper_retries: must be at least 0" in text
    assert "recovery.responses.grasp_missed: unknown value 'pray'" in text
    assert "recovery.responses.meteor: unknown failure kind" in text


# -- end to end in the mock ------------------------------------------------------------------

@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_a_missed_grasp_is_retried_and_the_wall_is_built(mission, plan, tmp_path, flavour):
    result = fly_in_mock(mission, plan, tmp_path, SPEEDUP, flavour, progress=False, say=quiet,
                         faults=Faults(grab_misses={"uav1": 2}), replan="gpgp")
    retries = events(result, "retry")
    own = [e for e in retries if e["agent"] == "uav1"]
    assert len(own) == 2, retries
    assert "grasp 2/3" in own[0]["detail"] and "grasp 3/3" in own[1]["detail"]
    # a joint partner (if uav1's first brick is the orange) holds its end meanwhile
    assert all("holding my end" in e["detail"] for e in retries if e["agent"] != "uav1")
    assert result.outcome.replans == []                 # retries sufficed: no re-plan
    complete, right = wall_verdict(result.summary)
    assert complete and right and result.ok
    no_vehicle_airborne(result)


def test_a_joint_partner_keeps_its_end_while_the_other_retries(mission, chain, tmp_path):
    # gripper failures p = 0.2, seed 30: under the chain plan the world's draws give the two
    # grabs before it a hold and exactly one miss on one end of the orange B1.3 (later
    # grabs may miss too)
    result = fly_in_mock(mission, chain, tmp_path, SPEEDUP, "px4", progress=False, say=quiet,
                         faults=Faults(gripper_failure_p=0.2, seed=30), replan="gpgp")
    retries = [e for e in events(result, "retry") if e["action"].endswith("/B1.3")]
    assert len(retries) == 2
    holder = [e for e in retries if "holding my end" in e["detail"]]
    missed = [e for e in retries if "not confirmed" in e["detail"]]
    assert len(holder) == 1 and len(missed) == 1 and holder[0]["agent"] != missed[0]["agent"]
    # the holder grabbed once; the other end was grabbed again
    grabs = [e["agent"] for e in events(result, "grab") if e["action"].endswith("PU/B1.3")]
    assert grabs.count(holder[0]["agent"]) == 1 and grabs.count(missed[0]["agent"]) == 1
    complete, right = wall_verdict(result.summary)
    assert complete and right and result.ok
    no_vehicle_airborne(result)


def test_without_retries_a_missed_grasp_is_re_planned_around(mission, plan, tmp_path):
    m = replace(mission, recovery=replace(mission.recovery, gripper_retries=0))
    m = with_spares(m, green=1, red=1)
    result = fly_in_mock(m, plan_of(m), tmp_path, SPEEDUP, "px4", progress=False, say=quiet,
                         faults=Faults(grab_misses={"uav1": 1}), replan="gpgp")
    out = result.outcome
    assert len(out.replans) == 1 and "grasp_missed" in out.replans[0].reason
    state = json.loads((tmp_path / "state-1.json").read_text())
    # a first miss at a pile position: the brick is probably still there, tried again
    assert state["format"] == "mortar-state/1" and not state["lost"]
    complete, right = wall_verdict(result.summary)
    assert complete and right, result.summary.wall
    assert result.summary.bricks_placed_count == 11
    no_vehicle_airborne(result)


def test_a_brick_lost_in_transit_is_replaced_from_a_spare(mission, tmp_path):
    m = with_spares(mission, green=1, red=1)
    result = fly_in_mock(m, plan_of(m, "chain"), tmp_path, SPEEDUP, "px4", progress=False,
                         say=quiet,
                         faults=Faults(drop_at={"uav1": 8.0}), replan="gpgp")
    out = result.outcome
    assert out.replans and "brick_lost" in out.replans[0].reason
    assert out.replans[0].planning_s < 5.0
    assert not out.out_of_reach
    complete, right = wall_verdict(result.summary)
    assert complete and right, result.summary.wall
    assert len(result.summary.wall["dropped"]) == 1         # the lost one lies on the ground
    replans = events(result, "replan")
    assert replans and "v2" in replans[0]["detail"]
    assert (tmp_path / "gantt-executed.png").stat().st_size > 0
    no_vehicle_airborne(result)


def test_a_brick_lost_without_a_spare_leaves_a_slot_and_what_rests_on_it(mission, chain,
                                                                         tmp_path):
    # uav1's first brick (green B1.1) falls in transit; the green pile has no spare: the wall
    # is one green brick short.  The lost slot is rebuilt with the pile's next green brick,
    # and the highest green slot (it holds up least) stays empty with what rests on it.
    result = fly_in_mock(mission, chain, tmp_path, SPEEDUP, "px4", progress=False, say=quiet,
                         faults=Faults(drop_at={"uav1": 8.0}), replan="gpgp")
    s = result.summary
    assert result.outcome.replans and "brick_lost" in result.outcome.replans[0].reason
    short = {b: why for b, why in s.out_of_reach.items() if "pile has no" in why}
    assert len(short) == 1
    (b, why), = short.items()
    colour = chain.bricks[b]["colour"]
    assert colour in why
    highest = max((x for x in chain.bricks if chain.bricks[x]["colour"] == colour),
                  key=lambda x: (int(x[1:].split(".")[0]), x))
    assert b == highest
    for other, why in s.out_of_reach.items():
        assert other == b or "rests on" in why
    complete, right = wall_verdict(s)
    assert not complete and right and s.best_allowed and not s.failure
    built = {x["id"] for x in s.wall["slots"] if x["placed"]}
    assert built == set(chain.bricks) - set(s.out_of_reach)
    no_vehicle_airborne(result)


def test_a_joint_brick_lost_in_transit_is_lost_once_and_replaced_from_the_spare(tmp_path,
                                                                               mission):
    # the orange B1.3 falls in transit: both carriers notice; it is one lost brick, and
    # the one orange spare replaces it (in the fault campaign, paper_mission1 mixture seed
    # 0, the second carrier noticed only after the re-plan — a lost gripper report — and
    # the stale "carrying" made it a second loss that used up the spare; the re-plan now
    # resets what each runner holds to the state's)
    m = with_spares(mission, orange=1)
    result = fly_in_mock(m, plan_of(m, "chain"), tmp_path, SPEEDUP, "px4", progress=False,
                         say=quiet,
                         faults=Faults(drop_at={"uav2": 85.0}), replan="gpgp")
    s = result.summary
    assert s.wall["debris"] and s.wall["debris"][0]["colour"] == "orange"
    assert "B1.3" not in s.out_of_reach, s.out_of_reach
    complete, right = wall_verdict(s)
    assert complete and right, s.wall
    no_vehicle_airborne(result)


def test_a_uav_dying_leaves_the_survivors_to_build_what_they_can(mission, chain, tmp_path):
    # uav2 dies early: the orange B1.3 needs two UAVs, so it and all that rests on it go
    result = fly_in_mock(mission, chain, tmp_path, SPEEDUP, "px4", progress=False, say=quiet,
                         faults=Faults(die={"uav2": 30.0}), replan="gpgp")
    out, s = result.outcome, result.summary
    assert "uav2" in out.out and "link" in out.out["uav2"]
    assert "B1.3" in s.out_of_reach and "UAV" in s.out_of_reach["B1.3"]
    built = {x["id"] for x in s.wall["slots"] if x["placed"]}
    assert built == set(chain.bricks) - set(s.out_of_reach) == {"B1.1", "B1.2", "B1.4"}
    assert s.best_allowed and not s.failure
    no_vehicle_airborne(result)


def test_a_carrier_dying_over_the_slot_leaves_its_brick_there_and_nothing_on_it(
        mission, chain, tmp_path):
    # uav2 dies in the joint descent of the orange B1.3 (flown about 95-101 s after the
    # start, the mock clock runs ~3.6 s ahead of the plan clock): the brick
    # falls into its slot; no spare could go there, so neither it nor what rests on it is
    # built — nobody stacks bricks on the fallen one.  uav2 stays where it died, over the
    # wall: the slots next to it (B1.4, and the layers above) cannot be worked on without
    # coming closer than min_separation_m, so they are out too, and nobody collides with it
    result = fly_in_mock(mission, chain, tmp_path, SPEEDUP, "px4", progress=False, say=quiet,
                         faults=Faults(die={"uav2": 100.0}), replan="gpgp")
    s = result.summary
    assert any(e["detail"].startswith("B1.3: lost brick B1.3 may lie on it")
               for e in events(result, "blocked"))
    assert s.out_of_reach["B1.3"].startswith("its slot is blocked")
    assert "uav2 (out) stays at" in s.out_of_reach["B1.4"]
    assert not s.wall["collisions"]
    built = {x["id"] for x in s.wall["slots"] if x["placed"]}
    assert built == {"B1.1", "B1.2"}
    assert wall_verdict(s)[1], s.wall                  # what was built is right
    assert s.best_allowed and not s.failure
    no_vehicle_airborne(result)


def test_a_low_battery_lands_the_uav_and_the_others_carry_on(mission, chain, tmp_path):
    # uav1 starts at 45 % (its battery_min_pct is 40): after about a minute in the air it
    # is told to land and is out; the others re-plan (ArduPilot flavour)
    result = fly_in_mock(mission, chain, tmp_path, SPEEDUP, "ardupilot", progress=False,
                         say=quiet, faults=Faults(low_battery={"uav1": 45.0}), replan="gpgp")
    out, s = result.outcome, result.summary
    assert "battery_low" in out.out["uav1"] and "below battery_min_pct" in out.out["uav1"]
    assert "uav1" in {e["agent"] for e in events(result, "landed")}
    assert out.replans and "uav1 battery_low" in out.replans[0].reason
    built = {x["id"] for x in s.wall["slots"] if x["placed"]}
    assert built == set(chain.bricks) - set(s.out_of_reach) and "B1.3" not in built
    assert wall_verdict(s)[1] and s.best_allowed and not s.failure
    no_vehicle_airborne(result)


def test_the_ugv_dying_leaves_its_bricks_to_the_uavs(tmp_path):
    # paper_mission2 (the UGV has work there), ArduPilot flavour: ugv1 dies at 60 s
    from mortar.paths import MISSIONS
    from planner.mission import load_mission

    m2 = load_mission(MISSIONS / "paper_mission2.yaml")
    plan2 = plan_of(m2, "chain")
    assert any(i["agents"] == ["ugv1"] for i in plan2.bricks.values())
    result = fly_in_mock(m2, plan2, tmp_path, SPEEDUP, "ardupilot", progress=False,
                         say=quiet, faults=Faults(die={"ugv1": 60.0}), replan="gpgp")
    out, s = result.outcome, result.summary
    assert "link" in out.out["ugv1"]
    assert any("ugv1 ->" in m for r in out.replans for m in r.moved)
    built = {x["id"] for x in s.wall["slots"] if x["placed"]}
    assert built == set(plan2.bricks) - set(s.out_of_reach)
    assert wall_verdict(s)[1] and s.best_allowed and not s.failure
    no_vehicle_airborne(result)


def test_the_safe_state_when_the_policy_gives_up(mission, chain, tmp_path):
    m = replace(mission, recovery=replace(mission.recovery,
                                          responses=(("link_lost", "safe_stop"),)))
    result = fly_in_mock(m, chain, tmp_path, SPEEDUP, "px4", progress=False, say=quiet,
                         faults=Faults(die={"uav2": 30.0}), replan="gpgp")
    out = result.outcome
    assert not out.ok and "link lost" in out.failure and out.replans == []
    lines = {line.split(":")[0]: line for line in out.safe_state}
    assert "landed" in lines["uav1"] or "already on the ground" in lines["uav1"]
    assert not result.summary.best_allowed


# -- the demo command -------------------------------------------------------------------------

def test_demo_with_faults_exits_3_listing_what_is_missing(tmp_path, capsys):
    from mortar.cli import main

    faults = tmp_path / "f.yaml"
    faults.write_text("faults:\n  die: {uav2: 12}\n  seed: 1\n")
    rc = main(["demo", "--faults", str(faults), "--speedup", str(SPEEDUP), "--flavour", "px4",
               "--model", "chain", "--quiet", "-o", str(tmp_path / "demo")])
    out = capsys.readouterr().out
    assert rc == 3, out
    assert "demo: the best the faults allowed — 8 slot(s) missing: B1.3 (needs 2 UAVs" in out
    assert "re-plan v2" in out and "out: uav2" in out
    assert (tmp_path / "demo" / "state-1.json").exists()


def test_demo_with_a_broken_faults_file_exits_2_without_a_traceback(tmp_path, capsys):
    from mortar.cli import main

    bad = tmp_path / "f.yaml"
    bad.write_text("faults:\n  packet_loss: 2\n")
    assert main(["demo", "--faults", str(bad), "-o", str(tmp_path / "d")]) == 2
    out = capsys.readouterr().out
    assert "faults.packet_loss: must be at most 1, got 2" in out and "Traceback" not in out
    bad.write_text("faults: [\n")
    assert main(["demo", "--faults", str(bad), "-o", str(tmp_path / "d")]) == 2
    assert "faults file" in capsys.readouterr().out
    assert main(["demo", "--faults", str(tmp_path / "none.yaml"), "-o", str(tmp_path / "d")]) == 2


def test_overrun_replans_when_switched_on(mission, chain, tmp_path):
    # a tiny share: the first action that ends late predicts an overrun -> one re-plan per
    # version, and the wall is still built
    m = replace(mission, recovery=replace(mission.recovery, overrun_replan=True,
                                          overrun_share=0.01))
    result = fly_in_mock(m, chain, tmp_path, SPEEDUP, "px4", progress=False, say=quiet,
                         replan="gpgp")
    reasons = [r.reason for r in result.outcome.replans]
    assert reasons and all(r == "overrun" for r in reasons)
    complete, right = wall_verdict(result.summary)
    assert complete and right
    no_vehicle_airborne(result)


class _Runner:
    """What hand_over touches of a runner."""

    def __init__(self, rid, carrying, done=False):
        self.id, self.carrying, self.done, self._prepared = rid, carrying, done, True
        self.actions = None

    def new_plan(self, actions):
        self.actions = actions


def test_hand_over_gives_a_runner_what_the_state_says_it_holds(plan):
    """The in-process and the distributed re-plan both hand a version over this way: a
    brick lost in the meantime is not held (and so lost) twice, and a finished runner is
    prepared again."""
    from executive.replan import hand_over
    from planner.state import AgentState, MissionState

    agent = next(iter(plan.agents))
    state = MissionState(plan.mission_sha256, agents=(AgentState(agent, carrying=None),))
    r = _Runner(agent, carrying="B1.1", done=True)
    hand_over(r, plan, state)
    assert r.carrying is None
    assert r._prepared is False
    assert r.actions == plan.agents[agent]["actions"]
    kept = _Runner(agent, carrying=None)
    hand_over(kept, plan, MissionState(plan.mission_sha256,
                                       agents=(AgentState(agent, carrying="B2.1"),)))
    assert kept.carrying == "B2.1" and kept._prepared is True
