"""Every file the field CLI reads — plans, agent configs, fault files, missions — gets a
clear answer: each problem with its path, all at once, exit 2 (missions: 1), no traceback.
The messages are checked word for word where a user reads them."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest
import yaml

from conftest import AGENTS, MISSIONS
from mortar.cli import main
from planner import fields
from planner.fields import InputError, Problem, load_document, read_document

MISSION = str(MISSIONS / "paper_mission1.yaml")


@pytest.fixture(scope="module")
def plan():
    from planner.mission import load_mission
    from planner.solvers import SolveOptions, plan_mission

    p, _ = plan_mission(load_mission(MISSION), "gpgp", SolveOptions())
    return p


@pytest.fixture
def plan_doc(plan):
    from planner.plan import plan_to_dict
    return json.loads(json.dumps(plan_to_dict(plan)))


def cli(capsys, *argv) -> tuple[int, list[str]]:
    code = main(list(argv))
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return code, [line for line in err.splitlines() if line.startswith("error: ")]


def has(lines: list[str], *wanted: str) -> None:
    for want in wanted:
        assert any(want in line for line in lines), f"{want!r} not in {lines}"


def write_json(path: Path, doc) -> str:
    path.write_text(json.dumps(doc, indent=1, allow_nan=True))
    return str(path)


def uav1_actions(doc) -> list[dict]:
    return doc["agents"]["uav1"]["actions"]


# -- the two reported cases -------------------------------------------------------------------

def test_run_on_a_plan_that_is_not_utf8(tmp_path, capsys, plan_doc):
    path = tmp_path / "plan.json"
    raw = json.dumps(plan_doc).encode().replace(b'"paper_mission1"', b'"paper_mission\xe9"', 1)
    path.write_bytes(raw)
    code, lines = cli(capsys, "run", str(path), "--quiet", "-o", str(tmp_path / "out"))
    assert code == 2
    assert len(lines) == 1
    assert "plan.json: not UTF-8 text: byte 0xe9 on line 1" in lines[0]
    assert "save the plan file as UTF-8" in lines[0]


def test_check_on_a_plan_whose_agents_is_a_number(tmp_path, capsys, plan_doc):
    plan_doc["agents"] = 5
    code, lines = cli(capsys, "check", MISSION, write_json(tmp_path / "p.json", plan_doc))
    assert code == 2
    assert lines == [f"error: {tmp_path / 'p.json'}: agents: expected a mapping, got a number"]


# -- plan files: the file alone --------------------------------------------------------------

def test_every_plan_problem_at_once_with_its_path(tmp_path, capsys, plan_doc):
    acts = uav1_actions(plan_doc)
    acts[3]["target"] = [1.0, 2.0]
    acts[2]["action"] = "XX"
    acts[1]["start_s"] = float("nan")
    acts[0]["target"][2] = float("inf")
    acts[0]["colur"] = "red"
    acts[4]["after"] = [7]
    acts[4]["partners"] = "uav2"
    plan_doc["metrics"]["cost"] = "cheap"
    code, lines = cli(capsys, "check", MISSION, write_json(tmp_path / "p.json", plan_doc))
    assert code == 2
    has(lines, "agents.uav1.actions[3].target: expected a list of 3 numbers, got a list of 2",
        "agents.uav1.actions[2].action: unknown action 'XX' (expected one of: GP, PU, GW, PD)",
        "agents.uav1.actions[1].start_s: expected a finite number, got nan",
        "agents.uav1.actions[0].target[2]: expected a finite number, got inf",
        "agents.uav1.actions[0].colur: unknown key",
        "agents.uav1.actions[4].after[0]: expected a string, got a number",
        "agents.uav1.actions[4].partners: expected a list of strings, got a string",
        "metrics.cost: expected a number, got a string")
    assert len(lines) == 8          # each once: the NaN walk and the field reader agree


def test_plan_structure_problems(tmp_path, capsys, plan_doc):
    acts = uav1_actions(plan_doc)
    acts[1]["id"] = acts[0]["id"]
    acts[2]["after"] = ["uav1/GP/B9.9"]
    acts[3]["end_s"] = acts[3]["start_s"] - 1
    acts[4]["partners"] = ["uav7"]
    plan_doc["format"] = "mortar-plan/0"
    del plan_doc["mission"]["sha256"]
    code, lines = cli(capsys, "check", MISSION, write_json(tmp_path / "p.json", plan_doc))
    assert code == 2
    has(lines, f"agents.uav1.actions[1].id: duplicate action id '{acts[0]['id']}' (also "
               "agents.uav1.actions[0])",
        "agents.uav1.actions[2].after[0]: names no action of the plan ('uav1/GP/B9.9')",
        "agents.uav1.actions[3].end_s: ends at",
        "agents.uav1.actions[4].partners[0]: 'uav7' is no agent of the plan",
        "format: expected 'mortar-plan/1', got 'mortar-plan/0'",
        "mission.sha256: missing required field")


def test_plan_zones_are_optional_strings(tmp_path, plan_doc):
    from planner.plan import read_plan

    uav1_actions(plan_doc)[0]["zones"] = ["pile.red", "wall.0"]
    uav1_actions(plan_doc)[1].pop("zones", None)        # absent: no zones
    p = read_plan(write_json(tmp_path / "p.json", plan_doc))
    assert p.agents["uav1"]["actions"][0].zones == ("pile.red", "wall.0")
    assert p.agents["uav1"]["actions"][1].zones == ()
    uav1_actions(plan_doc)[1]["zones"] = 5
    with pytest.raises(InputError) as err:
        read_plan(write_json(tmp_path / "p.json", plan_doc))
    assert [str(x).split(": ", 1)[1] for x in err.value.problems] == [
        "agents.uav1.actions[1].zones: expected a list of strings, got a number"]


def test_plan_round_trip_keeps_every_field(tmp_path, plan):
    from planner.plan import read_plan, write_plan

    for name in ("p.json", "p.yaml"):
        write_plan(plan, tmp_path / name)
        assert read_plan(tmp_path / name) == plan


def test_yaml_plan_alias_bomb_is_refused(tmp_path, capsys):
    from bench.fuzz_files import alias_bomb

    path = tmp_path / "p.yaml"
    path.write_bytes(alias_bomb(12))             # 9**12 strings if it were expanded
    code, lines = cli(capsys, "check", MISSION, str(path))
    assert code == 2
    assert lines == [f"error: {path}: YAML: line 2, column 10: alias *a0 is not allowed: "
                     "mortar files may not use YAML anchors and aliases; write the value out"]


def test_binary_and_huge_plan_files(tmp_path, capsys, monkeypatch):
    path = tmp_path / "p.json"
    path.write_bytes(b'{"format": "mortar-plan/1"\x00\x01\x02}')
    code, lines = cli(capsys, "check", MISSION, str(path))
    assert code == 2
    has(lines, "p.json: binary file (NUL byte at offset 26), not a plan file")
    with open(path, "wb") as fh:
        fh.truncate(fields.MAX_PLAN_BYTES + 1)
    opened = []

    def spy(name, *a, **k):
        opened.append(Path(name))
        return open(name, *a, **k)

    monkeypatch.setattr(fields, "open", spy, raising=False)
    code, lines = cli(capsys, "check", MISSION, str(path))
    assert code == 2
    assert Path(MISSION) in opened and path not in opened     # refused before reading
    has(lines, f"p.json: file is {fields.MAX_PLAN_BYTES + 1} bytes, larger than the 16 MiB "
               "limit for a plan file")


# -- plan files against the mission -----------------------------------------------------------

def test_plan_against_its_mission(tmp_path, capsys, plan_doc):
    acts = uav1_actions(plan_doc)
    acts[0]["brick"] = "B9.9"
    plan_doc["bricks"]["B9.9"] = plan_doc["bricks"][acts[1]["brick"]]
    plan_doc["agents"]["ugv1"]["type"] = "uav"
    plan_doc["mission"]["sha256"] = "0" * 64
    code, lines = cli(capsys, "check", MISSION, write_json(tmp_path / "p.json", plan_doc))
    assert code == 2
    has(lines, "agents.uav1.actions[0].brick: brick 'B9.9' is not in the wall of mission "
               "paper_mission1",
        "bricks.B9.9: brick 'B9.9' is not in the wall of mission paper_mission1",
        "agents.ugv1.type: 'uav', but ugv1 is a ugv in mission paper_mission1",
        "mission.sha256: the plan was made for a mission file with sha256 000000000000…")


def test_plan_for_another_mission(tmp_path, capsys, plan_doc):
    other = str(MISSIONS / "paper_mission2.yaml")
    code, lines = cli(capsys, "check", other, write_json(tmp_path / "p.json", plan_doc))
    assert code == 2
    has(lines, "mission.name: the plan is for mission 'paper_mission1'",
        "mission.sha256: the plan was made for a mission file with sha256")


# -- mortar run: unsafe plans are refused before anything connects -----------------------------

def unreachable_agents(tmp_path: Path, cruise: dict[str, float] | None = None) -> str:
    out = tmp_path / "agents"
    out.mkdir()
    for src in sorted(AGENTS.glob("*.yaml")):
        doc = yaml.safe_load(src.read_text())
        doc["mavlink"]["url"] = doc["mavlink"]["url"].replace("127.0.0.1:1454", "127.0.0.1:1")
        doc.setdefault("timeouts", {})["connect_s"] = 0.2
        if cruise and doc["id"] in cruise:
            doc["cruise_altitude"] = cruise[doc["id"]]
        (out / src.name).write_text(yaml.safe_dump(doc))
    return str(out)


def test_run_refuses_an_unsafe_plan_before_connecting(tmp_path, capsys, plan_doc):
    acts = uav1_actions(plan_doc)
    acts[0]["target"] = [40.0, 0.0, 0.1]
    acts[1]["target"] = [acts[1]["target"][0], acts[1]["target"][1], -0.5]
    plan_doc["agents"]["uav2"]["actions"][0]["target"][2] = 25.0
    code = main(["run", write_json(tmp_path / "p.json", plan_doc), "--agents",
                 unreachable_agents(tmp_path, {"uav2": 30.0}), "--mission", MISSION,
                 "-o", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2
    assert "heartbeat" not in err and "preflight" not in err        # nothing connected
    a0, a1 = acts[0]["id"], acts[1]["id"]
    for want in (f"agents.uav1.actions[0].target: {a0} sends uav1 to (40.00, 0.00, 0.10), "
                 "outside the arena (x -25..25, y -30..30)",
                 f"agents.uav1.actions[1].target: {a1} sends uav1 to",
                 "below the ground (z < 0)",
                 "agents.uav2.actions[0].target:", "above the arena ceiling (20 m)",
                 "agents.uav2: uav2 would cruise at 30 m",
                 "not started — the plan is unsafe (4 problems); nothing was connected or armed"):
        assert want in err, (want, err)


def test_a_uav_body_above_the_ceiling_is_unsafe(plan):
    from executive.plan_safety import plan_safety_problems
    from planner.mission import load_mission

    mission = load_mission(MISSION)
    configs = {a.id: a for a in mission.agents}
    assert plan_safety_problems(plan, mission.arena, configs) == []
    act = plan.agents["uav1"]["actions"][0]
    high = dataclasses.replace(act, target=(act.target[0], act.target[1], 19.9))
    agents = dict(plan.agents, uav1={"type": "uav", "actions": [high]})
    bad = plan_safety_problems(dataclasses.replace(plan, agents=agents), mission.arena, configs)
    assert [p.path for p in bad] == ["agents.uav1.actions[0].target"]
    assert "puts uav1 itself at" in bad[0].message and "above the arena ceiling" in bad[0].message
    far = dataclasses.replace(configs["ugv1"], home=(0.0, 99.0, 0.0))
    bad = plan_safety_problems(plan, mission.arena, dict(configs, ugv1=far))
    assert [p.path for p in bad] == ["agents.ugv1"] and "home of ugv1" in bad[0].message


def test_run_with_the_wrong_mission_file(tmp_path, capsys, plan_doc):
    code, lines = cli(capsys, "run", write_json(tmp_path / "p.json", plan_doc), "--agents",
                      unreachable_agents(tmp_path), "--mission",
                      str(MISSIONS / "paper_mission2.yaml"), "--quiet")
    assert code == 2
    has(lines, "mission.sha256: the plan was made for a mission file with sha256")


# -- agent configs ----------------------------------------------------------------------------

def agents_dir(tmp_path: Path, edit=None, raw: bytes | None = None) -> str:
    out = tmp_path / "agents"
    out.mkdir(exist_ok=True)
    for src in sorted(AGENTS.glob("*.yaml")):
        (out / src.name).write_text(src.read_text())
    if raw is not None:
        (out / "uav1.yaml").write_bytes(raw)
    elif edit is not None:
        doc = yaml.safe_load((AGENTS / "uav1.yaml").read_text())
        edit(doc)
        (out / "uav1.yaml").write_text(yaml.safe_dump(doc))
    return str(out)


def run_agents(tmp_path, capsys, plan_doc, directory) -> tuple[int, list[str]]:
    return cli(capsys, "run", write_json(tmp_path / "p.json", plan_doc), "--agents", directory,
               "--quiet", "-o", str(tmp_path / "out"))


@pytest.mark.parametrize("edit,expected", [
    (lambda d: d["motion"].update(v_max=float("nan")),
     "uav1.yaml: motion.v_max: expected a finite number, got nan"),
    (lambda d: d.update(cruise_altitude=None), "uav1.yaml: cruise_altitude: expected a number, "
                                               "got nothing"),
    (lambda d: d.update(home=[0, 1e9, 0]), "uav1.yaml: home: each number must lie within ±10000"),
    (lambda d: d["motion"].update(a_max=1e300), "uav1.yaml: motion.a_max: must be at most 100"),
    (lambda d: d["timeouts"].update(connect_s=[1]),
     "uav1.yaml: timeouts.connect_s: expected a number, got a list"),
    (lambda d: d.update(id="uav2"), "uav2.yaml: id: duplicate agent id 'uav2' (also in"),
], ids=["nan", "null", "home", "huge", "list", "duplicate id"])
def test_broken_agent_config_for_run(tmp_path, capsys, plan_doc, edit, expected):
    code, lines = run_agents(tmp_path, capsys, plan_doc, agents_dir(tmp_path, edit))
    assert code == 2
    has(lines, expected)


def test_agent_config_bytes(tmp_path, capsys, plan_doc):
    text = (AGENTS / "uav1.yaml").read_bytes()
    for raw, want in ((text.replace(b"uav1", b"uav\xff1", 1), "uav1.yaml: not UTF-8 text: byte "
                                                             "0xff on line 1"),
                      (b"base: &b {speed: 1}\nmotion: *b\n", "uav1.yaml: YAML: line 2, column "
                                                             "9: alias *b is not allowed"),
                      (text + b"id: uav9\n", "uav1.yaml: YAML: line"),
                      (b"", "uav1.yaml: the agent config file is empty")):
        code, lines = run_agents(tmp_path, capsys, plan_doc, agents_dir(tmp_path, raw=raw))
        assert code == 2
        has(lines, want)
    code, lines = run_agents(tmp_path, capsys, plan_doc, agents_dir(tmp_path, raw=text + b"id: x\n"))
    has(lines, "duplicate key 'id' (each key may appear once)")


# -- fault files ------------------------------------------------------------------------------

def sitl(capsys, tmp_path, text: str | bytes) -> tuple[int, list[str]]:
    path = tmp_path / "faults.yaml"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    return cli(capsys, "sitl", MISSION, "--faults", str(path), "--duration", "0")


def test_fault_file_every_problem_with_its_path(tmp_path, capsys):
    code, lines = sitl(capsys, tmp_path, "faults:\n  packet_loss: 2\n  outages: [[5, 1], [3]]\n"
                                         "  die: {uav1: soon}\n  drop_command_ack: {400: -1}\n"
                                         "  latency_s: .inf\n  packet_los: 0.1\n")
    assert code == 2
    has(lines, "faults.yaml: faults.packet_loss: must be at most 1, got 2",
        "faults.outages[0]: ends at 1 s, before it starts at 5 s",
        "faults.outages[1]: expected a list of 2 numbers, got a list of 1",
        "faults.die.uav1: expected a number, got a string",
        "faults.drop_command_ack.400: expected a whole number of ACKs to drop",
        "faults.latency_s: expected a finite number, got inf",
        "faults.packet_los: unknown fault setting (known: packet_loss,")
    assert len(lines) == 7


def test_fault_file_bytes_and_strangers(tmp_path, capsys):
    code, lines = sitl(capsys, tmp_path, b"packet_loss: 0.1\xff\n")
    assert code == 2
    has(lines, "faults.yaml: not UTF-8 text: byte 0xff on line 1")
    code, lines = sitl(capsys, tmp_path, "die: {uav9: 10}\n")
    assert code == 2
    has(lines, "die.uav9: 'uav9' is not in the team of mission paper_mission1")


def test_faults_from_dict_is_still_a_value_error():
    from sitl_mock.faults import Faults, FaultsError

    with pytest.raises(ValueError, match="unknown fault setting"):
        Faults.from_dict({"packet_los": 0.1})
    with pytest.raises(FaultsError) as err:
        Faults.from_dict({"low_battery": {"uav1": 120}, "seed": 1.5})
    assert err.value.exit_code == 2
    assert [str(p) for p in err.value.problems] == [
        "seed: expected a whole number, got a number",
        "low_battery.uav1: must be at most 100, got 120"]


# -- missions keep exit code 1 ---------------------------------------------------------------

def test_mission_bytes_and_numbers(tmp_path, capsys):
    text = (MISSIONS / "paper_mission1.yaml").read_text()
    text = text.replace("config: ../agents/", f"config: {AGENTS}/")
    path = tmp_path / "m.yaml"
    path.write_bytes(text.replace("ceiling: 20.0", "ceiling: .nan").encode())
    code, lines = cli(capsys, "validate", str(path))
    assert code == 1
    has(lines, "m.yaml: arena.ceiling: expected a finite number, got nan")
    path.write_bytes(text.encode("utf-16"))
    code, lines = cli(capsys, "validate", str(path))
    assert code == 1
    has(lines, "m.yaml: UTF-16 text; save the YAML file as UTF-8")


# -- the loader any new file kind uses ----------------------------------------------------------

def test_load_document_json_and_yaml(tmp_path):
    problems: list[Problem] = []
    p = tmp_path / "x.json"
    p.write_text('{"a": 1, "b": {"c": [1, NaN, -Infinity]}, "a": 2}')
    assert load_document(p, problems, kind="state") is None
    assert [str(x) for x in problems] == [f"{p}: JSON: duplicate key 'a' (each key may appear "
                                          "once)"]
    problems.clear()
    p.write_text('{"a": 1, "b": {"c": [1, NaN, -Infinity], "d": ' + "9" * 5000 + "}}")
    assert load_document(p, problems, kind="state") is None
    assert [x.message for x in problems] == ["a number has too many digits"]
    problems.clear()
    p.write_text('{"b": {"c": [1, NaN, -Infinity]}, "d": ' + "9" * 400 + "}")
    assert load_document(p, problems, kind="state") is not None
    assert [(x.path, x.message) for x in problems] == [
        ("b.c[1]", "expected a finite number, got nan"),
        ("b.c[2]", "expected a finite number, got -inf"),
        ("d", "number too large (400 digits)")]
    problems.clear()
    p = tmp_path / "x.yaml"
    p.write_text("a:\n" + "".join("  " * (k + 1) + f"k{k}:\n" for k in range(70)) + "  " * 71
                 + "end: 1\n")
    load_document(p, problems, kind="state")
    assert [x.message for x in problems] == ["nested more than 64 levels deep"]


def test_read_document_for_a_new_file_kind(tmp_path, capsys):
    def parse_state(data, problems, file):
        r = fields.Reader(data, "", problems, file)
        placed = r.strings("placed", required=True)
        r.finish()
        return placed

    p = tmp_path / "state.yaml"
    p.write_text("placed: [B1.1, B1.2]\n")
    assert read_document(p, parse_state, kind="state") == ("B1.1", "B1.2")
    p.write_text("placed: [B1.1, 3]\nextra: .nan\n")
    with pytest.raises(InputError) as err:
        read_document(p, parse_state, kind="state")
    assert err.value.exit_code == 2
    assert [str(x) for x in err.value.problems] == [
        f"{p}: extra: expected a finite number, got nan",
        f"{p}: placed[1]: expected a string, got a number",
        f"{p}: extra: unknown key"]
