"""The benchmark mission generator: deterministic per seed, valid, within the stated ranges."""

from __future__ import annotations

import pytest

from bench import missions as gen
from planner.problem import derive_problem
from planner.wall import wall_bricks


def test_same_seed_same_mission_other_seed_other_mission():
    a = gen.generate(gen.MissionSpec(seed=7))
    b = gen.generate(gen.MissionSpec(seed=7))
    c = gen.generate(gen.MissionSpec(seed=8))
    assert a.document == b.document and a.agents == b.agents
    assert c.document != a.document
    assert gen.load(a).sha256 == gen.load(b).sha256


@pytest.mark.parametrize("k", range(20))
def test_paper_size_missions_are_valid_and_in_range(k):
    g = gen.paper_size_missions(seed=1, count=20)[k]
    mission = gen.load(g)                     # raises InputError if the validator objects
    bricks = wall_bricks(mission)
    assert 8 <= len(bricks) <= 14
    assert 2 <= len(mission.wall.layers) <= 4
    assert {b.colour for b in bricks} == {"red", "green", "blue", "orange"}
    assert [(a.id, a.type) for a in mission.agents] == [("uav1", "uav"), ("uav2", "uav"),
                                                         ("ugv1", "ugv")]
    assert all(a.path.endswith(f"configs/agents/{a.id}.yaml") for a in mission.agents)
    for colour, pile in mission.piles.items():
        assert mission.arena.contains(*pile.position)
    derive_problem(mission)                   # every brick has an option


def test_paper_size_set_covers_the_ranges():
    sets = gen.paper_size_missions(seed=1, count=20)
    assert len({g.n_bricks for g in sets}) >= 4
    assert len({len(g.layers) for g in sets}) >= 2
    assert len({tuple(g.document["piles"]["red"]["position"]) for g in sets}) == 20


@pytest.mark.parametrize("bricks,agents", [(10, 3), (20, 4), (50, 6), (100, 10), (200, 10)])
def test_scaling_missions_are_valid(bricks, agents):
    g = gen.generate(gen.scaling_spec(seed=0, bricks=bricks, agents=agents))
    mission = gen.load(g)
    assert len(wall_bricks(mission)) == bricks
    assert len(mission.agents) == agents
    uavs, ugvs = gen.TEAMS[agents]
    assert sum(a.type == "uav" for a in mission.agents) == uavs
    assert sum(a.type == "ugv" for a in mission.agents) == ugvs
    assert len({a.system_id for a in mission.agents}) == agents
    assert len({a.port for a in mission.agents}) == agents
    cruise = [a.cruise_altitude for a in mission.agents if a.type == "uav"]
    assert len(set(cruise)) == len(cruise)


def test_written_mission_can_be_reloaded(tmp_path):
    from planner.mission import load_mission

    g = gen.generate(gen.scaling_spec(seed=3, bricks=20, agents=10))
    path = gen.write(g, tmp_path)
    assert (tmp_path / "uav4.yaml").is_file() and (tmp_path / "ugv3.yaml").is_file()
    assert load_mission(path).sha256 == gen.load(g).sha256


def test_bad_specs_are_refused():
    with pytest.raises(ValueError):
        gen.generate(gen.MissionSpec(seed=0, bricks=3))
    with pytest.raises(ValueError):
        gen.scaling_spec(seed=0, bricks=10, agents=5)
    with pytest.raises(ValueError):
        gen.team(1, 1)
