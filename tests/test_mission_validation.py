"""Broken mission files: each gives one line per problem with its field path, exit 1, no traceback."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest
import yaml

from conftest import AGENTS, MISSIONS
from mortar.cli import main


def base_mission() -> dict:
    data = yaml.safe_load((MISSIONS / "paper_mission1.yaml").read_text())
    for entry in data["team"]:
        entry["config"] = str(AGENTS / Path(entry["config"]).name)
    return data


def agent(name: str) -> dict:
    return yaml.safe_load((AGENTS / f"{name}.yaml").read_text())


def run_validate(tmp_path: Path, data, capsys, text: str | None = None) -> tuple[int, list[str]]:
    path = tmp_path / "mission.yaml"
    path.write_text(text if text is not None else yaml.safe_dump(data, sort_keys=False))
    code = main(["validate", str(path)])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return code, [line for line in err.splitlines() if line.startswith("error: ")]


def write_agent(tmp_path: Path, name: str, data: dict) -> str:
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return str(path)


def mutate(fn):
    data = base_mission()
    fn(data)
    return data


CASES = [
    ("unknown top-level key", lambda d: d.update(colour="blue"), ["colour: unknown key"]),
    ("unknown colour in a layer", lambda d: d["wall"]["layers"][2].__setitem__(1, "purple"),
     ["wall.layers[2][1]: unknown colour 'purple'"]),
    ("missing name", lambda d: d.pop("name"), ["name: missing required field"]),
    ("missing wall", lambda d: d.pop("wall"), ["wall: missing required field"]),
    ("wrong type of gap", lambda d: d["wall"].__setitem__("gap", "wide"),
     ["wall.gap: expected a number, got a string"]),
    ("criteria not summing to 1", lambda d: d["criteria"].update(alpha=0.6),
     ["criteria: alpha + beta + gamma must sum to 1, got 1.1"]),
    ("negative criterion", lambda d: d["criteria"].update(alpha=-0.1, beta=0.95),
     ["criteria.alpha: must be at least 0, got -0.1"]),
    ("delta too small", lambda d: d["criteria"].update(delta=0.4),
     ["criteria.delta: must lie in [0.5, 1), got 0.4"]),
    ("delta equal to one", lambda d: d["criteria"].update(delta=1.0),
     ["criteria.delta: must lie in [0.5, 1), got 1"]),
    ("floating brick", lambda d: d["wall"]["layers"].append(["red", "red", "red", "red", "red",
                                                             "red", "red", "red", "red", "red"]),
     ["floats: nothing below it"]),
    ("pile outside the arena", lambda d: d["piles"]["red"].update(position=[40.0, 0.0]),
     ["piles.red: pile brick 0 at (40.00, -0.60) lies outside the arena"]),
    ("wall outside the arena", lambda d: d["wall"].update(origin=[24.0, 0.0]),
     ["outside the arena"]),
    ("wrong format version", lambda d: d.update(format=2),
     ["format: unsupported format version 2"]),
    ("layers not a list", lambda d: d["wall"].update(layers="red, green"),
     ["wall.layers: expected a list, got a string"]),
    ("empty layer", lambda d: d["wall"]["layers"].insert(1, []),
     ["wall.layers[1]: expected a non-empty list of colours"]),
    ("no pile for a used colour", lambda d: d["piles"].pop("blue"),
     ["piles: no pile for colour 'blue' used by the wall"]),
    ("unknown brick catalogue colour", lambda d: d["bricks"].update(purple={"length": 1}),
     ["bricks.purple: unknown colour 'purple'"]),
    ("non-positive brick length", lambda d: d["bricks"]["red"].update(length=0),
     ["bricks.red.length: must be positive, got 0"]),
    ("unknown agent type in points", lambda d: d["bricks"]["red"].update(points={"boat": 3}),
     ["bricks.red.points.boat: unknown agent type 'boat'"]),
    ("missing agent config file", lambda d: d["team"][0].update(config="nowhere/uav9.yaml"),
     ["team[0].config: agent config file 'nowhere/uav9.yaml' not found"]),
    ("duplicate agent id", lambda d: d["team"].append(copy.deepcopy(d["team"][0])),
     ["team[3]: duplicate agent id uav1 (also used by team[0])",
      "team[3]: duplicate system id 1 (also used by team[0])",
      "team[3]: duplicate port 14541 (also used by team[0])"]),
    ("team type does not match config", lambda d: d["team"][0].update(type="ugv"),
     ["team[0].type: 'ugv' does not match type 'uav'"]),
    ("orange with one UAV", lambda d: d.update(team=[d["team"][0], d["team"][2]]),
     ["wall.layers[0][2]: brick B1.3 (orange) cannot be carried: needs 2 carriers of type uav "
      "at once, the team has 1"]),
    ("blue without a UAV", lambda d: (d.update(team=[d["team"][2]]),
                                      d["wall"].update(layers=[["blue", "red"]])),
     ["wall.layers[0][0]: brick B1.1 (blue) cannot be carried: may only be placed by uav and "
      "the team has none"]),
    ("ugv-only brick out of reach", lambda d: (d["bricks"].update(red={"points": {"ugv": 1}}),
                                               d["wall"].update(layers=[["green", "green"],
                                                                        ["green", "green"],
                                                                        ["green", "green"],
                                                                        ["red"]])),
     ["wall.layers[3][0]: brick B4.1 (red) cannot be carried: only a ugv may place it and its "
      "slot top at 0.80 m is above the arm's reach of 0.60 m"]),
    ("arena min above max", lambda d: d["arena"].update(x=[10.0, -10.0]),
     ["arena.x: needs min < max, got [10.0, -10.0]"]),
    ("pile position with three numbers", lambda d: d["piles"]["red"].update(position=[1, 2, 3]),
     ["piles.red.position: expected a list of 2 numbers, got a list of 3"]),
    ("negative timing", lambda d: d["timing"].update(grab_s=-1),
     ["timing.grab_s: must be at least 0, got -1"]),
]


@pytest.mark.parametrize("name,fn,expected", CASES, ids=[c[0] for c in CASES])
def test_broken_mission(tmp_path, capsys, name, fn, expected):
    code, lines = run_validate(tmp_path, mutate(fn), capsys)
    assert code == 1
    for want in expected:
        assert any(want in line for line in lines), f"{want!r} not in {lines}"


def test_yaml_syntax_error_names_the_line(tmp_path, capsys):
    text = (MISSIONS / "paper_mission1.yaml").read_text().replace("name: paper_mission1",
                                                                   "name: [paper_mission1")
    code, lines = run_validate(tmp_path, None, capsys, text=text)
    assert code == 1
    assert len(lines) == 1 and "YAML syntax error: line" in lines[0]


def test_every_problem_reported_at_once(tmp_path, capsys):
    def many(d):
        d.update(extra=1)
        d["criteria"].update(delta=2.0)
        d["wall"]["layers"][0][0] = "pink"
        d["team"][1].update(config="missing.yaml")
    code, lines = run_validate(tmp_path, mutate(many), capsys)
    assert code == 1
    joined = "\n".join(lines)
    for want in ("extra: unknown key", "criteria.delta: must lie in [0.5, 1)",
                 "wall.layers[0][0]: unknown colour 'pink'", "team[1].config:"):
        assert want in joined
    assert len(lines) == 4


AGENT_CASES = [
    ("non-positive speed", lambda a: a["motion"].update(speed=0),
     "motion.speed: must be positive, got 0"),
    ("speed above v_max", lambda a: a["motion"].update(speed=5.0),
     "motion.speed: planning speed 5 m/s exceeds v_max 3 m/s"),
    ("unknown autopilot", lambda a: a.update(autopilot="betaflight"),
     "autopilot: unknown value 'betaflight'"),
    ("bad link url", lambda a: a["mavlink"].update(url="carrier-pigeon"),
     "mavlink.url: unknown link 'carrier-pigeon'"),
    ("system id out of range", lambda a: a["mavlink"].update(system_id=300),
     "mavlink.system_id: must be at most 254, got 300"),
    ("unknown key in motion", lambda a: a["motion"].update(warp=9),
     "motion.warp: unknown key"),
    ("missing cost", lambda a: a.pop("cost_per_s"), "cost_per_s: missing required field"),
]


@pytest.mark.parametrize("name,fn,expected", AGENT_CASES, ids=[c[0] for c in AGENT_CASES])
def test_broken_agent_config(tmp_path, capsys, name, fn, expected):
    cfg = agent("uav1")
    fn(cfg)
    data = base_mission()
    data["team"][0]["config"] = write_agent(tmp_path, "uav1", cfg)
    code, lines = run_validate(tmp_path, data, capsys)
    assert code == 1
    assert any(expected in line and "uav1.yaml" in line for line in lines), lines


def test_duplicate_cruise_altitude(tmp_path, capsys):
    cfg = agent("uav2")
    cfg["cruise_altitude"] = agent("uav1")["cruise_altitude"]
    data = base_mission()
    data["team"][1]["config"] = write_agent(tmp_path, "uav2", cfg)
    code, lines = run_validate(tmp_path, data, capsys)
    assert code == 1
    assert any("team[1]: duplicate cruise altitude 4.0" in line for line in lines), lines


def test_shipped_missions_validate(capsys):
    paths = sorted(str(p) for p in MISSIONS.glob("*.yaml"))
    assert len(paths) >= 3
    assert main(["validate", *paths]) == 0
    out = capsys.readouterr().out
    assert out.count("ok: ") == len(paths)
