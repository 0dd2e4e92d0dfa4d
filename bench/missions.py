"""Seeded random missions for the benchmarks, written as real mission files and validated.

`generate(MissionSpec(seed))` draws a paper_mission1-size mission (8–14 bricks in 2–4
layers, all four colours, random pile positions inside the arena, uav1 + uav2 + ugv1 from
configs/agents/); larger specs give scaling missions with bigger teams.  The same spec
always gives the same documents.  `load(generated)` writes the mission (and any
synthesised agent configs) to a directory and loads it through the ordinary mission
loader, so every generated mission has passed the validator.
"""

from __future__ import annotations

import math
import random
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from mortar.paths import AGENTS
from planner.mission import DEFAULT_BRICKS, Mission, load_mission

COLOURS = ("red", "green", "blue", "orange")
COLOUR_WEIGHTS = (0.36, 0.34, 0.18, 0.12)
COST_FACTORS = {"red": 0.5, "green": 2.0, "blue": 2.5, "orange": 3.0}  # as paper_mission1
GAP = 0.05
PAPER_BRICKS = (8, 14)
PAPER_LAYERS = (2, 4)
ARENA_MIN = (25.0, 30.0)        # half extents of paper_mission1's arena (m)
PILE_MARGIN = 3.0               # piles keep this far from the arena edge (m)
PILE_CLEARANCE = 3.0            # ... from the wall and from each other (m)
TEAMS = {3: (2, 1), 4: (3, 1), 6: (4, 2), 10: (7, 3)}   # agents -> (UAVs, UGVs)


@dataclass(frozen=True)
class MissionSpec:
    """What to draw: None means "random within the paper_mission1 ranges"."""

    seed: int
    bricks: int | None = None
    layers: int | None = None
    uavs: int = 2
    ugvs: int = 1
    criteria: tuple[float, float, float] = (0.5, 0.35, 0.15)

    @property
    def name(self) -> str:
        size = f"n{self.bricks}" if self.bricks else "p1"
        return f"gen-{size}-a{self.uavs + self.ugvs}-s{self.seed}"


@dataclass(frozen=True)
class Generated:
    spec: MissionSpec
    name: str
    document: dict[str, Any]                       # the mission file
    agents: dict[str, dict[str, Any]] = field(default_factory=dict)  # synthesised configs

    @property
    def layers(self) -> list[list[str]]:
        return self.document["wall"]["layers"]

    @property
    def n_bricks(self) -> int:
        return sum(len(layer) for layer in self.layers)


def scaling_spec(seed: int, bricks: int, agents: int) -> MissionSpec:
    """The scaling benchmark's mission of this size and team size."""
    if agents not in TEAMS:
        raise ValueError(f"team size {agents} not supported (expected one of {sorted(TEAMS)})")
    uavs, ugvs = TEAMS[agents]
    return MissionSpec(seed=seed, bricks=bricks, layers=scaling_layers(bricks), uavs=uavs,
                       ugvs=ugvs)


def scaling_layers(bricks: int) -> int:
    """Layers of a scaling wall: 2–4 for paper sizes, up to 8 for 200 bricks."""
    if bricks <= PAPER_BRICKS[1]:
        return min(PAPER_LAYERS[1], max(PAPER_LAYERS[0], bricks // 4))
    return max(PAPER_LAYERS[0], min(8, round(1.5 * math.log2(bricks / 5))))


# -- the team -----------------------------------------------------------------------------
def _template(kind: str) -> dict[str, Any]:
    with open(AGENTS / f"{kind}1.yaml", encoding="utf-8") as f:
        return yaml.safe_load(f)


def team(uavs: int, ugvs: int) -> tuple[list[dict[str, Any]], dict[str, dict[str, Any]]]:
    """Team entries of the mission file and the agent configs to synthesise.

    uav1..uav3 and ugv1 are the shipped configs; further agents copy uav1 / ugv1 with
    their own id, port, system id, home and (UAVs) cruise altitude, 1.7 m apart (the
    shipped layers: min_separation_m + both vertical tracking tolerances).
    """
    if uavs < 2:
        raise ValueError("a benchmark team needs at least 2 UAVs (orange bricks need two)")
    entries, synth = [], {}
    templates = {"uav": _template("uav"), "ugv": _template("ugv")}
    for kind, count in (("uav", uavs), ("ugv", ugvs)):
        for k in range(1, count + 1):
            aid = f"{kind}{k}"
            shipped = AGENTS / f"{aid}.yaml"
            if (kind == "uav" and k <= 3) or (kind == "ugv" and k == 1):
                entries.append({"id": aid, "type": kind, "config": str(shipped)})
                continue
            doc = dict(templates[kind])
            doc["id"] = aid
            index = k + (0 if kind == "uav" else 20)
            doc["mavlink"] = {**doc["mavlink"], "url": f"udpout://127.0.0.1:{14600 + index}",
                              "system_id": 10 + index}
            if kind == "uav":
                doc["cruise_altitude"] = 4.0 + 1.7 * (k - 1)   # the shipped layers' spacing
                doc["home"] = [-4.0 + 4.0 * (k - 1), -5.0, 0.0]
            else:
                doc["home"] = [-2.0 - 3.0 * (k - 1), -2.0, 0.0]
            synth[aid] = doc
            entries.append({"id": aid, "type": kind, "config": f"{aid}.yaml"})
    return entries, synth


# -- the wall -----------------------------------------------------------------------------
def _length(colour: str) -> float:
    return DEFAULT_BRICKS[colour].length


def _layer_length(layer: list[str]) -> float:
    return sum(_length(c) for c in layer) + GAP * (len(layer) - 1)


def _floats(layers: list[list[str]]) -> bool:
    """True if some brick above the ground rests on nothing (the validator's rule)."""
    below: list[tuple[float, float]] = []
    for k, layer in enumerate(layers):
        spans, along = [], 0.0
        for colour in layer:
            start, end = along, along + _length(colour)
            if k > 0 and not any(min(end, e) - max(start, s) > 0.01 for s, e in below):
                return True
            spans.append((start, end))
            along = end + GAP
        below = spans
    return False


def _split(rng: random.Random, n: int, layers: int) -> list[int]:
    """Bricks per layer, bottom-up, non-increasing, each at least 1."""
    for _ in range(1000):
        cuts = sorted(rng.sample(range(1, n), layers - 1))
        counts = [b - a for a, b in zip([0] + cuts, cuts + [n])]
        counts.sort(reverse=True)
        if counts[0] - counts[-1] <= max(2, n // layers):
            return counts
    base = [n // layers] * layers
    for k in range(n % layers):
        base[k] += 1
    return base


def _colours(rng: random.Random, n: int) -> list[str]:
    """n colours with every colour at least once; orange kept rare (it stalls the team)."""
    orange = max(1, min(round(0.06 * n), n // 6)) if n >= 8 else 1
    rest = ["red", "green", "blue"] + ["orange"] * orange
    while len(rest) < n:
        rest.append(rng.choices(COLOURS[:3], weights=COLOUR_WEIGHTS[:3])[0])
    rng.shuffle(rest)
    return rest[:n]


def _wall(rng: random.Random, n: int, layers: int) -> list[list[str]]:
    """Layers bottom-up; sorted longest first, so no brick can float (gaps are narrower
    than any brick, so a layer no longer than the one below rests on it everywhere)."""
    counts = _split(rng, n, layers)
    colours = _colours(rng, n)
    out, k = [], 0
    for c in counts:
        out.append(colours[k:k + c])
        k += c
    out.sort(key=_layer_length, reverse=True)
    if _floats(out):
        raise RuntimeError(f"internal: drew a floating wall of {n} bricks in {layers} layers")
    return out


def _segment_distance(p: tuple[float, float], a: tuple[float, float],
                      b: tuple[float, float]) -> float:
    ax, ay = a
    dx, dy = b[0] - ax, b[1] - ay
    t = max(0.0, min(1.0, ((p[0] - ax) * dx + (p[1] - ay) * dy) / (dx * dx + dy * dy or 1.0)))
    return math.hypot(p[0] - ax - t * dx, p[1] - ay - t * dy)


def generate(spec: MissionSpec) -> Generated:
    """The mission document (and synthesised agent configs) of a spec; deterministic."""
    rng = random.Random(f"mortar-bench/{spec.seed}/{spec.bricks}/{spec.layers}/"
                        f"{spec.uavs}/{spec.ugvs}")
    n = spec.bricks if spec.bricks is not None else rng.randint(*PAPER_BRICKS)
    if spec.layers is not None:
        layers = spec.layers
    else:
        layers = rng.randint(PAPER_LAYERS[0], min(PAPER_LAYERS[1], n // 3))
    if n < 4 or not 1 <= layers <= n:
        raise ValueError(f"cannot build a wall of {n} bricks in {layers} layers "
                         "(at least 4 bricks: all four colours)")
    wall = _wall(rng, n, layers)
    length = _layer_length(wall[0])
    hx = float(max(ARENA_MIN[0], math.ceil(length / 2 + 12.0)))
    hy = float(max(ARENA_MIN[1], math.ceil(hx * 1.2)))
    origin = (round(-length / 2, 3), 0.0)
    wall_end = (origin[0] + length, 0.0)
    counts = {c: sum(layer.count(c) for layer in wall) for c in COLOURS}
    piles: dict[str, Any] = {}
    placed: list[tuple[tuple[float, float], float]] = []
    for colour in COLOURS:
        # a pile is a row of bricks: keep the whole row inside the arena and clear of the rest
        half_row = counts[colour] * (DEFAULT_BRICKS[colour].width + 0.1) / 2
        margin = PILE_MARGIN + half_row
        for _ in range(10000):
            p = (round(rng.uniform(-hx + margin, hx - margin), 2),
                 round(rng.uniform(-hy + margin, hy - margin), 2))
            if (_segment_distance(p, origin, wall_end) >= PILE_CLEARANCE + half_row
                    and all(math.dist(p, q) >= PILE_CLEARANCE + half_row + r for q, r in placed)):
                break
        placed.append((p, half_row))
        piles[colour] = {"position": list(p), "heading_deg": rng.choice((0, 45, 90, 135))}
    entries, synth = team(spec.uavs, spec.ugvs)
    a, b, g = spec.criteria
    document = {
        "format": 1,
        "name": spec.name,
        "arena": {"x": [-hx, hx], "y": [-hy, hy], "ceiling": 20.0},
        "bricks": {c: {"cost_factor": f} for c, f in COST_FACTORS.items()},
        "piles": piles,
        "wall": {"origin": list(origin), "heading_deg": 0, "gap": GAP, "layers": wall},
        "team": entries,
        "criteria": {"alpha": a, "beta": b, "gamma": g, "delta": 0.7},
        "timing": {"locate_s": 5.0, "grab_s": 10.0, "release_s": 10.0},
    }
    return Generated(spec, spec.name, document, synth)


def write(generated: Generated, directory: str | Path) -> Path:
    """Write the mission file (and synthesised agent configs beside it); returns its path."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    for aid, doc in generated.agents.items():
        (directory / f"{aid}.yaml").write_text(yaml.safe_dump(doc, sort_keys=False),
                                               encoding="utf-8")
    path = directory / f"{generated.name}.yaml"
    path.write_text(f"# generated by bench.missions from {generated.spec}\n"
                    + yaml.safe_dump(generated.document, sort_keys=False), encoding="utf-8")
    return path


def load(generated: Generated, directory: str | Path | None = None) -> Mission:
    """Write and load a generated mission through the validating loader (InputError if bad)."""
    if directory is not None:
        return load_mission(write(generated, directory))
    with tempfile.TemporaryDirectory(prefix="mortar-bench-") as tmp:
        return load_mission(write(generated, tmp))


def paper_size_missions(seed: int, count: int) -> list[Generated]:
    """The table1 mission set: `count` paper_mission1-size missions from one base seed."""
    return [generate(MissionSpec(seed=seed * 1000 + k)) for k in range(count)]
