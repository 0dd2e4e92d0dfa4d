"""The zone model: piles and wall sections, and the soundness of the zone sets actions hold."""

from __future__ import annotations

import itertools
import random

import pytest

from planner.mission import load_mission
from planner.zones import build_zones, gap, segment_distance

from conftest import MISSIONS


@pytest.mark.parametrize("name", ["paper_mission1", "paper_mission2", "mbzirc2020"])
def test_disjoint_zone_sets_mean_separated_work(name):
    """Two actions that hold no zone in common have work shapes min_separation_m apart."""
    m = load_mission(MISSIONS / f"{name}.yaml")
    z = build_zones(m)
    keys = list(z.work)
    for k1, k2 in itertools.combinations(keys, 2):
        h1 = z.pick[k1[0]] if k1[1] == "pick" else z.place[k1[0]]
        h2 = z.pick[k2[0]] if k2[1] == "pick" else z.place[k2[0]]
        if set(h1).isdisjoint(h2):
            assert gap(z.work[k1], z.work[k2]) >= m.min_separation_m - 1e-9, (k1, k2)


def test_every_pile_is_a_zone_and_the_long_wall_has_sections():
    m = load_mission(MISSIONS / "mbzirc2020.yaml")
    z = build_zones(m)
    ids = [x.id for x in z.zones]
    assert [i for i in ids if i.startswith("pile:")] == ["pile:blue", "pile:green",
                                                         "pile:orange", "pile:red"]
    walls = [x for x in z.zones if x.kind == "wall"]
    assert len(walls) >= 3
    # somewhere on the wall two placements can run at once
    assert any(set(a).isdisjoint(b) for a, b in itertools.combinations(set(z.place.values()), 2))
    # every brick is in exactly one wall section and one pile
    for b in z.place:
        assert sum(b in w.bricks for w in walls) == 1


def test_segment_distance_against_sampling():
    rng = random.Random(4)
    for _ in range(300):
        a, b, c, d = [(rng.uniform(-3, 3), rng.uniform(-3, 3)) for _ in range(4)]
        pa = [(a[0] + (b[0] - a[0]) * t / 60, a[1] + (b[1] - a[1]) * t / 60) for t in range(61)]
        pc = [(c[0] + (d[0] - c[0]) * t / 60, c[1] + (d[1] - c[1]) * t / 60) for t in range(61)]
        sampled = min(((p[0] - q[0]) ** 2 + (p[1] - q[1]) ** 2) ** 0.5 for p in pa for q in pc)
        assert segment_distance(a, b, c, d) <= sampled + 1e-9
        assert sampled - segment_distance(a, b, c, d) < 0.15


def test_cruise_altitudes_closer_than_the_separation_are_refused(tmp_path):
    import shutil
    from planner.fields import InputError
    for f in ("uav1.yaml", "uav2.yaml", "ugv1.yaml"):
        shutil.copy(MISSIONS.parent / "agents" / f, tmp_path / f)
    text = (MISSIONS / "paper_mission1.yaml").read_text().replace("../agents/", "")
    text += "\nmin_separation_m: 2.0\n"
    (tmp_path / "m.yaml").write_text(text)
    with pytest.raises(InputError) as e:
        load_mission(tmp_path / "m.yaml")
    assert "cruise altitudes of uav1 (4 m) and uav2 (5.7 m)" in str(e.value)
