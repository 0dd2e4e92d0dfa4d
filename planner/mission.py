"""Mission files (format v1, YAML): load, validate and hold them as plain values.

`load_mission(path)` returns a `Mission` or raises `InputError` listing every problem,
each with its path inside the file.  The format is documented in docs/mission-format.md.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, replace
from pathlib import Path

from planner.agent_config import AgentConfig, ID_PATTERN, load_agent_config
from planner.fields import InputError, Problem, Reader, is_file, join, load_yaml, read_vector

FORMAT_VERSION = 1
COLOURS = ("red", "green", "blue", "orange")


@dataclass(frozen=True)
class BrickType:
    colour: str
    length: float
    width: float
    height: float
    mass: float
    points: dict[str, float]  # agent type -> points for a brick placed by that type
    carriers: int
    cost_factor: float


DEFAULT_BRICKS: dict[str, BrickType] = {
    "red": BrickType("red", 0.30, 0.20, 0.20, 1.0, {"ugv": 1.0, "uav": 2.0}, 1, 1.0),
    "green": BrickType("green", 0.60, 0.20, 0.20, 1.0, {"ugv": 2.0, "uav": 2.8}, 1, 1.0),
    "blue": BrickType("blue", 1.20, 0.20, 0.20, 1.5, {"uav": 6.0}, 1, 1.5),
    "orange": BrickType("orange", 1.80, 0.20, 0.20, 2.0, {"uav": 10.0}, 2, 2.0),
}


@dataclass(frozen=True)
class GeoOrigin:
    lat: float
    lon: float
    alt: float


@dataclass(frozen=True)
class Arena:
    x_min: float
    x_max: float
    y_min: float
    y_max: float
    ceiling: float

    def contains(self, x: float, y: float) -> bool:
        return self.x_min <= x <= self.x_max and self.y_min <= y <= self.y_max


@dataclass(frozen=True)
class Pile:
    colour: str
    position: tuple[float, float]
    heading_deg: float = 0.0
    spacing: float = 0.1  # free space between neighbouring bricks of the pile row
    spares: int = 0       # bricks beyond the wall's need, for replacing lost ones


@dataclass(frozen=True)
class Wall:
    origin: tuple[float, float]
    heading_deg: float
    gap: float
    layers: tuple[tuple[str, ...], ...]


@dataclass(frozen=True)
class Criteria:
    alpha: float = 0.5
    beta: float = 0.35
    gamma: float = 0.15
    delta: float = 0.7

    def as_tuple(self) -> tuple[float, float, float]:
        return (self.alpha, self.beta, self.gamma)


@dataclass(frozen=True)
class Timing:
    locate_s: float = 5.0
    grab_s: float = 10.0
    release_s: float = 10.0


@dataclass(frozen=True)
class ZoneSettings:
    """Where robots can get in each other's way (planner/zones.py; docs/mission-format.md).

    None means "derive the default": margin from nothing (0.3 m), the wall section length
    from min_separation_m and the largest vehicle radius of the team."""

    margin_m: float = 0.3                 # how far a centre may stray from its work point
    wall_section_m: float | None = None   # along-wall length of one wall zone


FAILURE_KINDS = ("grasp_missed", "brick_lost", "link_lost", "mode_lost", "vehicle_lost",
                 "battery_low", "timeout", "command_rejected", "settle_failed", "internal")
RESPONSES = ("replan", "hold", "land", "safe_stop")


@dataclass(frozen=True)
class Recovery:
    """What the executive does per failure kind (executive/recovery.py applies it)."""

    gripper_retries: int = 2              # grasp attempts after the first, before escalating
    responses: tuple[tuple[str, str], ...] = ()   # (kind, response) overriding the defaults
    overrun_share: float = 0.25           # predicted makespan beyond plan by this share ...
    overrun_replan: bool = False          # ... triggers a re-plan (off by default)
    max_replans: int = 20                 # then the safe state


@dataclass(frozen=True)
class Mission:
    name: str
    path: str
    sha256: str
    origin: GeoOrigin | None
    arena: Arena
    bricks: dict[str, BrickType]
    piles: dict[str, Pile]
    wall: Wall
    agents: tuple[AgentConfig, ...]
    criteria: Criteria
    timing: Timing
    min_separation_m: float = 1.5         # least distance between any two vehicles' centres
    zones: ZoneSettings = ZoneSettings()
    recovery: Recovery = Recovery()

    def agent(self, agent_id: str) -> AgentConfig:
        for a in self.agents:
            if a.id == agent_id:
                return a
        raise KeyError(agent_id)

    def with_criteria(self, alpha: float | None = None, beta: float | None = None,
                      gamma: float | None = None, delta: float | None = None) -> "Mission":
        c = self.criteria
        new = Criteria(c.alpha if alpha is None else alpha, c.beta if beta is None else beta,
                       c.gamma if gamma is None else gamma, c.delta if delta is None else delta)
        problems = check_criteria(new, "criteria")
        if problems:
            raise InputError(problems)
        return replace(self, criteria=new)


def check_criteria(c: Criteria, path: str) -> list[Problem]:
    problems = []
    for key in ("alpha", "beta", "gamma"):
        value = getattr(c, key)
        if value < 0:
            problems.append(Problem(join(path, key), f"must be at least 0, got {value:g}"))
    total = c.alpha + c.beta + c.gamma
    if abs(total - 1.0) > 1e-6:
        problems.append(Problem(path, f"alpha + beta + gamma must sum to 1, got {total:g}"))
    if not 0.5 <= c.delta < 1.0:
        problems.append(Problem(join(path, "delta"), f"must lie in [0.5, 1), got {c.delta:g}"))
    return problems


def _brick_types(r: Reader) -> dict[str, BrickType]:
    out = dict(DEFAULT_BRICKS)
    for colour in list(r.data):
        if colour not in COLOURS:
            r.used.add(colour)
            r.error(str(colour), f"unknown colour '{colour}' (expected one of: {', '.join(COLOURS)})")
            continue
        d = DEFAULT_BRICKS[colour]
        b = r.mapping(colour)
        points = d.points
        if b.has("points"):
            p = b.mapping("points")
            points = {}
            for kind in list(p.data):
                if kind not in ("uav", "ugv"):
                    p.used.add(kind)
                    p.error(str(kind), f"unknown agent type '{kind}' (expected uav or ugv)")
                    continue
                points[kind] = p.number(kind, minimum=0.0)
            if not points:
                b.error("points", "at least one agent type must be allowed to place this brick")
        out[colour] = BrickType(
            colour=colour,
            length=b.number("length", d.length, positive=True),
            width=b.number("width", d.width, positive=True),
            height=b.number("height", d.height, positive=True),
            mass=b.number("mass", d.mass, positive=True),
            points=points,
            carriers=b.integer("carriers", d.carriers, minimum=1, maximum=4),
            cost_factor=b.number("cost_factor", d.cost_factor, positive=True),
        )
        b.finish()
    return out


def _piles(r: Reader, problems: list[Problem], file: str) -> dict[str, Pile]:
    piles = {}
    for colour, value in r.data.items():
        r.used.add(colour)
        path = join(r.path, str(colour))
        if colour not in COLOURS:
            r.error(str(colour), f"unknown colour '{colour}' (expected one of: {', '.join(COLOURS)})")
            continue
        if isinstance(value, list):
            pos = read_vector(value, 2, path, problems, file)
            if pos:
                piles[colour] = Pile(colour, pos)
            continue
        p = Reader(value, path, problems, file)
        pos = p.vector("position", 2, required=True)
        piles[colour] = Pile(colour, pos, p.number("heading_deg", 0.0),
                             p.number("spacing", 0.1, minimum=0.0),
                             p.integer("spares", 0, minimum=0, maximum=100))
        p.finish()
    return piles


def _recovery(r: Reader) -> Recovery:
    d = Recovery()
    responses = []
    resp = r.mapping("responses")
    for kind in list(resp.data):
        if kind not in FAILURE_KINDS:
            resp.used.add(kind)
            resp.error(str(kind), f"unknown failure kind (expected one of: "
                                  f"{', '.join(FAILURE_KINDS)})")
            continue
        responses.append((kind, resp.string(kind, choices=RESPONSES)))
    resp.finish()
    out = Recovery(r.integer("gripper_retries", d.gripper_retries, minimum=0, maximum=10),
                   tuple(responses),
                   r.number("overrun_share", d.overrun_share, positive=True),
                   bool(r.raw("overrun_replan", False)),
                   r.integer("max_replans", d.max_replans, minimum=0))
    if not isinstance(r.data.get("overrun_replan", False), bool):
        r.error("overrun_replan", "expected true or false")
    r.finish()
    return out


def _layers(r: Reader) -> tuple[tuple[str, ...], ...]:
    layers = []
    items = r.items("layers", required=True)
    if r.has("layers") and not items and isinstance(r.data.get("layers"), list):
        r.error("layers", "the wall has no layers")
    for i, layer in enumerate(items):
        path = join(join(r.path, "layers"), i)
        if not isinstance(layer, list) or not layer:
            r.problems.append(Problem(path, "expected a non-empty list of colours", r.file))
            layers.append(())
            continue
        row = []
        for j, colour in enumerate(layer):
            if colour not in COLOURS:
                r.problems.append(Problem(join(path, j), f"unknown colour '{colour}' "
                                          f"(expected one of: {', '.join(COLOURS)})", r.file))
            row.append(str(colour))
        layers.append(tuple(row))
    return tuple(layers)


def _team(r: Reader, base: Path, problems: list[Problem], file: str) -> tuple[AgentConfig, ...]:
    agents = []
    entries = r.items("team", required=True)
    if r.has("team") and isinstance(r.data.get("team"), list) and not entries:
        r.error("team", "the team is empty")
    for i, entry in enumerate(entries):
        e = Reader(entry, join("team", i), problems, file)
        agent_id = e.string("id", required=True)
        kind = e.string("type", required=True, choices=("uav", "ugv"))
        config = e.string("config", required=True)
        e.finish()
        if agent_id and not ID_PATTERN.match(agent_id):
            e.error("id", f"'{agent_id}' is not a valid id (lower-case letters, digits, '_')")
        if not config:
            continue
        path = (base / config)
        if not is_file(path):
            e.error("config", f"agent config file '{config}' not found")
            continue
        cfg = load_agent_config(path, problems)
        if cfg is None:
            continue
        if agent_id and cfg.id != agent_id:
            e.error("id", f"'{agent_id}' does not match id '{cfg.id}' in {config}")
        if kind and cfg.type != kind:
            e.error("type", f"'{kind}' does not match type '{cfg.type}' in {config}")
        agents.append(cfg)
    return tuple(agents)


def _check_team(agents: tuple[AgentConfig, ...], problems: list[Problem], file: str) -> None:
    def dup(label: str, key) -> None:
        seen: dict = {}
        for i, a in enumerate(agents):
            k = key(a)
            if k is None:
                continue
            if k in seen:
                problems.append(Problem(join("team", i), f"duplicate {label} {k[-1] if isinstance(k, tuple) else k} "
                                        f"(also used by team[{seen[k]}])", file))
            else:
                seen[k] = i

    dup("agent id", lambda a: a.id)
    dup("system id", lambda a: a.system_id)
    dup("port", lambda a: a.port)
    dup("cruise altitude", lambda a: a.cruise_altitude if a.type == "uav" else None)


def _check_geometry(m: Mission, problems: list[Problem], file: str) -> None:
    from planner import wall as geometry

    arena = m.arena
    used = {c for layer in m.wall.layers for c in layer}
    for colour in sorted(used):
        if colour not in m.piles:
            problems.append(Problem("piles", f"no pile for colour '{colour}' used by the wall", file))
    heights = {m.bricks[c].height for c in used if c in m.bricks}
    if len(heights) > 1:
        problems.append(Problem("bricks", "bricks of one wall must share one height, got "
                                + ", ".join(f"{h:g}" for h in sorted(heights)), file))
        return
    for colour, pile in m.piles.items():
        size = max(geometry.pile_size(m, colour), 1)
        for k, (x, y, _z) in enumerate(geometry.pile_positions(m, colour, size)):
            if not arena.contains(x, y):
                problems.append(Problem(join("piles", colour), f"pile brick {k} at ({x:.2f}, {y:.2f}) "
                                        "lies outside the arena", file))
                break
    bricks = geometry.wall_bricks(m)
    for b in bricks:
        for end in (b.left_xy, b.right_xy):
            if not arena.contains(*end):
                problems.append(Problem(b.path, f"brick {b.id} ({b.colour}) reaches "
                                        f"({end[0]:.2f}, {end[1]:.2f}), outside the arena", file))
                break
    if bricks and (bricks[-1].z_top > arena.ceiling):
        problems.append(Problem("wall.layers", "the wall is taller than the arena ceiling", file))
    for b in bricks:
        if b.layer > 0 and not b.supports:
            problems.append(Problem(b.path, f"brick {b.id} ({b.colour}) floats: nothing below it "
                                    "overlaps it by more than 1 cm", file))
    for a in m.agents:
        if not arena.contains(a.home[0], a.home[1]):
            problems.append(Problem(f"team[{m.agents.index(a)}]", f"home of {a.id} at "
                                    f"({a.home[0]:g}, {a.home[1]:g}) lies outside the arena", file))
        if a.type == "uav" and a.cruise_altitude > arena.ceiling:
            problems.append(Problem(f"team[{m.agents.index(a)}]", f"cruise altitude of {a.id} "
                                    f"({a.cruise_altitude:g} m) is above the arena ceiling", file))
    cruise = sorted((a.cruise_altitude, a.id) for a in m.agents if a.type == "uav")
    for (h1, a1), (h2, a2) in zip(cruise, cruise[1:]):
        if h2 - h1 < m.min_separation_m - 1e-9:
            problems.append(Problem("team", f"cruise altitudes of {a1} ({h1:g} m) and {a2} "
                                    f"({h2:g} m) are less than min_separation_m "
                                    f"({m.min_separation_m:g} m) apart: UAVs in transit would "
                                    "not be kept apart", file))
    by_type: dict[str, list[AgentConfig]] = {}
    for a in m.agents:
        by_type.setdefault(a.type, []).append(a)
    for b in bricks:
        bt = m.bricks[b.colour]
        able = []
        for kind in bt.points:
            agents = by_type.get(kind, [])
            if kind == "ugv":
                agents = [a for a in agents if a.arm and b.z_top <= a.arm.reach_height + 1e-9]
            if len(agents) >= bt.carriers:
                able.append(kind)
        if able:
            continue
        if bt.carriers > 1:
            reason = (f"needs {bt.carriers} carriers of type {'/'.join(bt.points)} at once, "
                      f"the team has {max((len(by_type.get(k, [])) for k in bt.points), default=0)}")
        elif set(bt.points) == {"ugv"} and by_type.get("ugv"):
            reach = max(a.arm.reach_height for a in by_type["ugv"] if a.arm)
            reason = (f"only a ugv may place it and its slot top at {b.z_top:.2f} m is above "
                      f"the arm's reach of {reach:.2f} m")
        else:
            reason = f"may only be placed by {' or '.join(bt.points)} and the team has none"
        problems.append(Problem(b.path, f"brick {b.id} ({b.colour}) cannot be carried: {reason}",
                                file))


def parse_mission(data: object, path: Path, text: bytes) -> Mission:
    """Build a Mission from parsed YAML; raises InputError with every problem."""
    problems: list[Problem] = []
    file = str(path)
    r = Reader(data, "", problems, file)
    version = r.raw("format", required=True)
    if version is not None and version != FORMAT_VERSION:
        r.error("format", f"unsupported format version {version!r} (this mortar reads {FORMAT_VERSION})")
    name = r.string("name", required=True)

    frame = r.mapping("frame")
    origin = None
    if frame.has("origin"):
        o = frame.mapping("origin")
        origin = GeoOrigin(o.number("lat", required=True, minimum=-90, maximum=90),
                           o.number("lon", required=True, minimum=-180, maximum=180),
                           o.number("alt", 0.0))
        o.finish()
    frame.finish()

    a = r.mapping("arena", required=True)
    xs = a.vector("x", 2, required=True)
    ys = a.vector("y", 2, required=True)
    ceiling = a.number("ceiling", 20.0, positive=True)
    a.finish()
    if xs[0] >= xs[1]:
        a.error("x", f"needs min < max, got {list(xs)}")
    if ys[0] >= ys[1]:
        a.error("y", f"needs min < max, got {list(ys)}")
    arena = Arena(xs[0], xs[1], ys[0], ys[1], ceiling)

    bricks = _brick_types(r.mapping("bricks"))
    piles = _piles(r.mapping("piles", required=True), problems, file)

    w = r.mapping("wall", required=True)
    wall = Wall(origin=w.vector("origin", 2, required=True),
                heading_deg=w.number("heading_deg", 0.0),
                gap=w.number("gap", 0.05, minimum=0.0),
                layers=_layers(w))
    w.finish()

    agents = _team(r, path.parent, problems, file)
    _check_team(agents, problems, file)

    c = r.mapping("criteria")
    criteria = Criteria(c.number("alpha", Criteria.alpha), c.number("beta", Criteria.beta),
                        c.number("gamma", Criteria.gamma), c.number("delta", Criteria.delta))
    c.finish()
    problems.extend(Problem(p.path, p.message, file) for p in check_criteria(criteria, "criteria"))

    t = r.mapping("timing")
    timing = Timing(t.number("locate_s", Timing.locate_s, minimum=0.0),
                    t.number("grab_s", Timing.grab_s, minimum=0.0),
                    t.number("release_s", Timing.release_s, minimum=0.0))
    t.finish()
    min_sep = r.number("min_separation_m", 1.5, positive=True)
    z = r.mapping("zones")
    section = z.raw("wall_section_m")
    zones = ZoneSettings(z.number("margin_m", ZoneSettings.margin_m, minimum=0.0),
                         None if section is None else
                         z.number("wall_section_m", None, positive=True))
    z.finish()
    recovery = _recovery(r.mapping("recovery"))
    r.finish()

    mission = Mission(name=name, path=file, sha256=hashlib.sha256(text).hexdigest(),
                      origin=origin, arena=arena, bricks=bricks, piles=piles, wall=wall,
                      agents=agents, criteria=criteria, timing=timing,
                      min_separation_m=min_sep, zones=zones, recovery=recovery)
    structural = ("format", "arena", "bricks", "piles", "wall")
    broken = any(p.path.split(".")[0].split("[")[0] in structural or not p.path for p in problems)
    if not broken and all(math.isfinite(v) for v in (*wall.origin, *xs, *ys)):
        _check_geometry(mission, problems, file)
    if problems:
        raise InputError(problems)
    return mission


def load_mission(path: str | Path) -> Mission:
    """Load and validate a mission file and the agent configs it names."""
    path = Path(path)
    problems: list[Problem] = []
    data = load_yaml(path, problems)
    if problems:
        raise InputError(problems)
    return parse_mission(data, path, path.read_bytes())
