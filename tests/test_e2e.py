"""End to end: paper_mission1 planned, then flown by the executive in the SITL mock (PX4 and
ArduPilot flavours) — and the failure paths: a vehicle that never answers, arming refused,
a gripper that closes on nothing, a vehicle dying mid-run."""

from __future__ import annotations

import json
import re
from dataclasses import replace
from pathlib import Path

import pytest

from executive.demo import fly_in_mock
from sitl_mock import Faults

SPEEDUP = 10.0
# the tests that judge flight fidelity (executed / planned within 0.9-1.1) fly at the demo's
# default 5x: at 10x on the 2-core CI machine the setpoint ticks' lateness alone took the
# paper_mission1 zone plan to 1.106 (5x: 1.068), a limit of the machine, not of the plan
FIDELITY_SPEEDUP = 5.0
AGENTS = Path(__file__).resolve().parent.parent / "configs" / "agents"


@pytest.fixture(scope="module")
def mission():
    from mortar.paths import DEFAULT_MISSION
    from planner.mission import load_mission
    return load_mission(DEFAULT_MISSION)


@pytest.fixture(scope="module")
def plan(mission):
    from planner.solvers import plan_mission
    try:
        return plan_mission(mission, "gpgp")[0]
    except ImportError:                          # the gpgp engine not installed yet
        return plan_mission(mission, "exact")[0]


@pytest.fixture(scope="module")
def chain(mission):
    """The chain model's plan, for a scenario timed against it (uav2 dies at 30 s, between
    its bricks; under the zone plan it is then in the joint descent of B1.3)."""
    from planner.solvers import SolveOptions, plan_mission
    return plan_mission(mission, "gpgp", SolveOptions(model="chain"))[0]


def quiet(_text: str) -> None:
    pass


def check_wall(result, plan):
    assert result.ok, result.summary and result.summary.failure
    wall = result.summary.wall
    assert wall["ok"]
    assert not wall["missing"] and not wall["dropped"] and not wall["extra"]
    assert len(wall["slots"]) == len(plan.bricks)
    for slot in wall["slots"]:
        assert slot["placed"] and slot["error_m"] <= 0.05, slot
        assert slot["support_order_ok"], slot
    # joint partners fly 1.2 m apart; nobody else comes closer than 1 m
    assert min(wall["pair_min_separation"].values()) >= 1.0
    s = result.summary
    assert s.bricks_placed_count == len(plan.bricks)
    assert 0.9 <= s.ratio <= 1.1, f"executed/planned makespan {s.ratio:.3f}"


def test_mortar_demo_builds_paper_mission1_in_px4_flavour(tmp_path, capsys):
    from mortar.cli import main

    out = tmp_path / "demo"
    code = main(["demo", "-o", str(out), "--speedup", str(FIDELITY_SPEEDUP),
                 "--flavour", "px4", "--quiet"])
    text = capsys.readouterr().out
    assert code == 0, text
    assert "demo OK: the wall is right" in text and "bricks placed: 11/11" in text
    for name in ("plan.json", "execution.jsonl", "summary.json", "world.json",
                 "gantt-plan.png", "gantt-executed.png"):
        assert (out / name).stat().st_size > 0, name
    summary = json.loads((out / "summary.json").read_text())
    wall = summary["wall"]
    assert summary["ok"] and wall["ok"] and not wall["missing"] and not wall["dropped"]
    assert all(s["error_m"] <= 0.05 and s["support_order_ok"] for s in wall["slots"])
    assert min(wall["pair_min_separation"].values()) >= 1.0
    assert 0.9 <= summary["executed_makespan_ratio"] <= 1.1


def test_paper_mission1_is_built_in_ardupilot_flavour(mission, plan, tmp_path):
    # realism on (as everywhere in the e2e tests) and explicit: hover offset, noise, origin
    # 9 cm above ground, ArduPilot streams off until the link asks for them
    from executive.log import read_log
    from sitl_mock import Realism

    result = fly_in_mock(mission, plan, tmp_path, FIDELITY_SPEEDUP, "ardupilot",
                         progress=False, say=quiet, realism=Realism(seed=3))
    check_wall(result, plan)
    assert (tmp_path / "execution.jsonl").stat().st_size > 0
    assert (tmp_path / "gantt-executed.png").exists()
    assert any(c.name == "telemetry" and c.ok for c in result.checks)
    settled = [r for r in read_log(tmp_path / "execution.jsonl") if r.event == "settled"]
    releases = [r for r in settled if r.detail.startswith("over the slot")]
    uav_pds = [a for agent, e in plan.agents.items() if agent.startswith("uav")
               for a in e["actions"] if a.action == "PD"]
    assert len(releases) == len(uav_pds)     # one per UAV release (both carriers of orange)
    for r in releases:                      # the release error is logged and within 2.5 cm
        xy, z = (float(v) for v in re.findall(r"(?:xy|z) ([0-9.]+) m", r.detail))
        assert xy <= 0.025 and z <= 0.025, r.detail


def test_mortar_run_refuses_when_no_vehicle_answers(tmp_path, capsys, plan):
    from mortar.cli import main
    from planner.plan import write_plan

    agents = tmp_path / "agents"
    agents.mkdir()
    for src in sorted(AGENTS.glob("*.yaml")):
        text = src.read_text().replace("127.0.0.1:1454", "127.0.0.1:1") \
            .replace("  connect_s: 10.0", "  connect_s: 0.5")
        if "timeouts:" not in text:
            text += "timeouts:\n  connect_s: 0.5\n"
        (agents / src.name).write_text(text)
    write_plan(plan, tmp_path / "plan.json")
    code = main(["run", str(tmp_path / "plan.json"), "--agents", str(agents), "-o",
                 str(tmp_path / "out"), "--quiet"])
    captured = capsys.readouterr()
    assert code == 2
    assert "not started" in captured.err
    assert "uav1: heartbeat — no heartbeat from system 1 at udpout://127.0.0.1:11" in captured.err


def test_a_vehicle_that_never_answers_is_refused_by_name(mission, plan):
    configs = {a.id: replace(a, timeouts=replace(a.timeouts, connect_s=3.0))
               for a in mission.agents}
    result = fly_in_mock(mission, plan, None, SPEEDUP, progress=False, say=quiet,
                         configs=configs, unreachable=("uav2",))
    assert not result.ok and result.outcome is None
    assert "uav2: heartbeat — no heartbeat from system 2" in result.refused
    assert "uav1" not in result.refused


def test_arming_refused_is_a_clear_failure(mission, plan):
    # a critically low battery: the preflight minimum is lowered so that arming itself refuses
    configs = {a.id: replace(a, battery_min_pct=0.0, timeouts=replace(a.timeouts, arm_s=3.0))
               for a in mission.agents}
    result = fly_in_mock(mission, plan, None, SPEEDUP, faults=Faults(low_battery={"uav1": 5.0}),
                         progress=False, say=quiet, configs=configs)
    assert not result.ok
    failure = result.outcome.failure
    assert failure.startswith("uav1/GP/") and "arming refused" in failure
    assert "battery" in failure


def test_a_gripper_that_closes_on_nothing_fails_the_pickup(mission, plan):
    result = fly_in_mock(mission, plan, None, SPEEDUP, faults=Faults(gripper_failure_p=1.0),
                         progress=False, say=quiet)
    assert not result.ok
    failure = result.outcome.failure
    assert "/PU/" in failure and "grasp not confirmed: gripper reports closed on nothing" in failure
    assert all("landed" in line or "already on the ground" in line or line.startswith("ugv")
               for line in result.outcome.safe_state), result.outcome.safe_state


def test_a_vehicle_dying_mid_run_stops_everything_safely(mission, chain):
    plan = chain
    result = fly_in_mock(mission, plan, None, SPEEDUP, faults=Faults(die={"uav2": 30.0}),
                         progress=False, say=quiet)
    assert not result.ok
    out = result.outcome
    assert out.failed_agent == "uav2" and "link lost (nothing heard for" in out.failure
    lines = {line.split(":")[0]: line for line in out.safe_state}
    assert "landed" in lines["uav1"]
    assert "link lost" in lines["uav2"]
    assert result.summary.bricks_placed_count < len(plan.bricks)
    assert not result.summary.wall["ok"]


def test_an_action_overrunning_its_timeout_fails_clearly(mission, plan):
    configs = {a.id: replace(a, timeouts=replace(a.timeouts, action_factor=1.0,
                                                 action_margin_s=0.0))
               for a in mission.agents}
    result = fly_in_mock(mission, plan, None, SPEEDUP, progress=False, say=quiet,
                         configs=configs)
    assert not result.ok
    failure = result.outcome.failure
    assert "timed out after" in failure and "(planned" in failure
    assert result.summary.failure == failure


def test_mortar_run_flies_a_sped_up_sitl_by_the_vehicles_clock(mission, plan, tmp_path, capsys):
    """The field command, against the mock running at 10x as a separate 'SITL'."""
    from mortar.cli import main
    from planner.plan import write_plan
    from sitl_mock import Simulation

    sim = Simulation.from_mission(mission, speedup=SPEEDUP, ports={a.id: 0 for a in mission.agents})
    with sim:
        ports = {c.agent: c.port for c in sim.connections()}
        agents = tmp_path / "agents"
        agents.mkdir()
        for src in sorted(AGENTS.glob("*.yaml")):
            agent = src.stem
            if agent not in ports:
                continue
            text = src.read_text()
            for line in text.splitlines():
                if "url:" in line:
                    text = text.replace(line, f"  url: udpout://127.0.0.1:{ports[agent]}")
            (agents / src.name).write_text(text)
        write_plan(plan, tmp_path / "plan.json")
        code = main(["run", str(tmp_path / "plan.json"), "--agents", str(agents),
                     "--vehicle-clock", "-o", str(tmp_path / "out"), "--quiet"])
        report = sim.world_report()
    out = capsys.readouterr().out
    assert code == 0, out
    rate = re.search(r"plan clock follows the vehicles: ([0-9.]+)x", out)
    assert rate and 9.0 <= float(rate.group(1)) <= 11.0, out
    assert "bricks placed: 11/11" in out
    assert report.ok


def _ugv_mission(tmp_path):
    """paper_mission1's field with a two-brick wall and only the UGV in the team."""
    import re as _re

    from planner.mission import load_mission

    text = (AGENTS.parent / "missions" / "paper_mission1.yaml").read_text()
    text = text.split("# Why the paper")[0].replace("name: paper_mission1", "name: ugv_only")
    text = _re.sub(r"  layers:.*?\nteam:", "  layers:\n    - [green, red]\nteam:", text,
                   flags=_re.S)
    text = _re.sub(r"team:\n(  - .*\n)+",
                   f"team:\n  - {{id: ugv1, type: ugv, config: {AGENTS / 'ugv1.yaml'}}}\n", text)
    path = tmp_path / "ugv_only.yaml"
    path.write_text(text)
    return load_mission(path)


@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_the_ugv_drives_by_body_velocity_and_places_with_its_arm(tmp_path, flavour):
    from planner.solvers import plan_mission

    mission = _ugv_mission(tmp_path)
    plan = plan_mission(mission, "exact")[0]
    assert [a.action for a in plan.agents["ugv1"]["actions"]] == ["GP", "PU", "GW", "PD"] * 2
    result = fly_in_mock(mission, plan, tmp_path / "out", SPEEDUP, flavour, progress=False,
                         say=quiet)
    assert result.ok, result.summary.failure
    wall = result.summary.wall
    assert wall["ok"] and all(s["error_m"] <= 0.02 for s in wall["slots"])
    assert all(list(s["placed_by"]) == ["ugv1"] for s in wall["slots"])


def test_ack_only_grasp_confirmation_trusts_the_ack_and_the_wall_check_catches_it(mission, plan):
    # a vehicle without a grasp sensor: the executive cannot see that every grab closes on
    # nothing, so it flies the whole plan; the world report is what says the wall is wrong
    configs = {a.id: replace(a, gripper=replace(a.gripper, confirm="ack")) for a in mission.agents}
    result = fly_in_mock(mission, plan, None, SPEEDUP, faults=Faults(gripper_failure_p=1.0),
                         progress=False, say=quiet, configs=configs)
    assert result.outcome.ok and not result.outcome.failure, result.outcome.failure
    assert not result.ok
    wall = result.summary.wall
    assert not wall["ok"]
    assert sorted(wall["missing"]) == sorted(plan.bricks)
    # the executive's own count believes every PD worked: only the world knows better
    assert result.summary.bricks_placed_count == len(plan.bricks)
