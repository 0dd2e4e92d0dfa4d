"""Per-agent config files (configs/agents/*.yaml): the vehicle facts a team edits on competition day.

Planning reads the speed, cost and home; the SITL mock and the executive read the MAVLink
link, motion limits, cruise altitude, gripper and timeouts from the same file.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import urlparse

from planner.fields import Problem, Reader

AGENT_TYPES = ("uav", "ugv")
AUTOPILOTS = ("px4", "ardupilot")
GRASP_CONFIRM = ("gripper_state", "ack")
ID_PATTERN = re.compile(r"^[a-z][a-z0-9_]{0,31}$")
URL_SCHEMES = ("udpout", "udpin", "udp", "tcp", "tcpin", "serial")
# Upper bounds far above any MBZIRC vehicle: they catch typos and nonsense, not tuning.
MAX_SPEED = 100.0          # m/s
MAX_ACCEL = 100.0          # m/s²
MAX_JERK = 1000.0          # m/s³
MAX_YAW_RATE = 20.0        # rad/s
MAX_ALTITUDE = 1000.0      # m
MAX_COST = 1e6             # per second
MAX_RADIUS = 10.0          # m (body radius, arm reach)
MAX_TIMEOUT_S = 3600.0
MAX_COORD = 1e4            # m, local ENU


@dataclass(frozen=True)
class Timeouts:
    """How long the executive waits for a vehicle (seconds, mission time)."""

    heartbeat_s: float = 3.0
    connect_s: float = 10.0
    command_s: float = 1.0
    command_retries: int = 3
    arm_s: float = 30.0
    mission_item_s: float = 1.5
    action_factor: float = 2.0
    action_margin_s: float = 20.0


@dataclass(frozen=True)
class Tolerances:
    """When a vehicle counts as there (executive/settle.py, ugv_iface/follower.py).

    Distances are shares of the wall's slot tolerance (planner.wall.SLOT_TOL_M, 5 cm): a
    brick released or put down within the settle tolerance, plus what the estimate gets
    wrong, still lands in its slot.  Defaults hold on stock ArduPilot and PX4 (which hold
    position 2-3 cm off target) and on the realistic mock."""

    settle_share: float = 0.5        # UAV: horizontal and vertical settle tolerance / slot tol
    settle_window_s: float = 1.0     # settled = median over this window within tolerance
    settle_samples: int = 4          # ... of at least this many position samples
    settle_speed: float = 0.1        # m/s: median speed over the window at most this
    settle_timeout_s: float = 10.0   # per approach; then one re-approach, then failure
    reapproaches: int = 1
    drive_share: float = 0.4         # UGV: along- and cross-track tolerance / slot tol
    drive_yaw: float = 0.01          # rad: final heading tolerance
    drive_min_speed: float = 0.12    # m/s: final-approach speed floor (above a rover's dead band)
    drive_min_yaw_rate: float = 0.06  # rad/s: final-turn floor
    drive_attempts: int = 3          # approaches to the goal pose before the drive fails


@dataclass(frozen=True)
class Gripper:
    """Where the gripping point sits in the body frame and how a grasp is confirmed."""

    offset: tuple[float, float, float] = (0.0, 0.0, -0.3)
    confirm: str = "gripper_state"
    instance: int = 1
    compliance: float = 0.15     # m the gripping point may be pressed below its goal unharmed


@dataclass(frozen=True)
class Arm:
    """A UGV's arm: the highest slot top it can reach and where it holds a brick (body frame)."""

    reach_height: float = 0.6
    offset: tuple[float, float] = (0.0, 1.0)


@dataclass(frozen=True)
class Signing:
    """MAVLink 2 signing of one vehicle's link: where the 32-byte secret comes from (a key
    file, relative to the config file, or an environment variable; never the YAML itself),
    whether unsigned traffic from the vehicle is refused, and this end's link id."""

    key_file: str = ""                    # as written in the YAML
    key_env: str = ""
    required: bool = True
    link_id: int = 0
    base_dir: str = ""                    # the config file's directory (for key_file)

    @property
    def key_path(self) -> Path | None:
        if not self.key_file:
            return None
        p = Path(self.key_file).expanduser()
        return p if p.is_absolute() or not self.base_dir else Path(self.base_dir) / p


@dataclass(frozen=True)
class AgentConfig:
    id: str
    type: str
    url: str
    system_id: int
    component_id: int = 1
    autopilot: str = "px4"
    speed: float = 1.0
    v_max: float = 2.0
    a_max: float = 1.0
    j_max: float = 2.0
    vz_max: float = 1.0
    yaw_rate_max: float = 1.0
    cruise_altitude: float = 0.0
    cost_per_s: float = 1.0
    home: tuple[float, float, float] = (0.0, 0.0, 0.0)
    home_yaw_deg: float = 0.0
    setpoint_rate_hz: float = 20.0
    battery_min_pct: float = 30.0
    radius_m: float = 0.5                 # body radius (props or chassis), for zones/collisions
    timeouts: Timeouts = field(default_factory=Timeouts)
    tolerances: Tolerances = field(default_factory=Tolerances)
    gripper: Gripper = field(default_factory=Gripper)
    arm: Arm | None = None
    path: str = ""
    signing: Signing | None = None        # None: the link is not signed

    @property
    def port(self) -> int | None:
        """The UDP/TCP port of the link, if the URL names one."""
        return url_port(self.url)


def url_port(url: str) -> int | None:
    parsed = urlparse(url)
    if parsed.scheme == "serial":
        return None
    try:
        return parsed.port
    except ValueError:
        return None


def _read_url(r: Reader) -> str:
    url = r.string("url", required=True)
    if not url:
        return url
    parsed = urlparse(url)
    if parsed.scheme not in URL_SCHEMES:
        r.error("url", f"unknown link '{url}' (expected {'://, '.join(URL_SCHEMES)}://...)")
    elif parsed.scheme != "serial":
        try:
            port = parsed.port
        except ValueError:
            port = None
        if not parsed.hostname or port is None:
            r.error("url", f"'{url}' needs a host and a port, e.g. udpout://127.0.0.1:14541")
    return url


KEY_LITERAL = re.compile(r"^(?:[0-9a-fA-F]{2}[:\s]?){32}$|^[A-Za-z0-9+/]{43}=$")


def _read_signing(r: Reader, file: str) -> Signing | None:
    """The `signing:` section: key_file or key_env (exactly one), required, link_id."""
    if not r.has("signing"):
        return None
    s = r.mapping("signing")
    key_file = s.string("key_file", "")
    key_env = s.string("key_env", "")
    for name in ("key", "secret", "secret_key"):
        if s.has(name):
            s.raw(name)
            s.error(name, "the key itself must not be in the config file: put it in a file "
                          "(key_file, made by `mortar keys new`) or an environment variable "
                          "(key_env)")
    for name, value in (("key_file", key_file), ("key_env", key_env)):
        if value and KEY_LITERAL.match(value.strip()):
            s.error(name, "this looks like a key, not a file name or variable name: the key "
                          "itself must not be in the config file")
    if key_env and not re.match(r"^[A-Za-z_][A-Za-z0-9_]*$", key_env):
        s.error("key_env", f"'{key_env}' is not an environment variable name")
    if bool(key_file) == bool(key_env) and not any(s.has(n) for n in ("key", "secret",
                                                                      "secret_key")):
        s.error("", "needs exactly one of key_file (a path) or key_env (a variable name)")
    required = s.raw("required", True)
    if not isinstance(required, bool):
        s.error("required", f"expected true or false, got {required!r}")
        required = True
    link_id = s.integer("link_id", 0, minimum=0, maximum=255)
    s.finish()
    return Signing(key_file, key_env, required, link_id,
                   str(Path(file).parent) if file else "")
def _bounded(r: Reader, key: str, vector: tuple[float, ...], limit: float) -> tuple[float, ...]:
    if any(abs(v) > limit for v in vector):
        r.error(key, f"each number must lie within ±{limit:g}, got {list(vector)}")
    return vector


def parse_agent_config(data: object, problems: list[Problem], file: str = "") -> AgentConfig:
    """Read one agent config document; problems are appended, a best-effort value is returned."""
    r = Reader(data, "", problems, file)
    agent_id = r.string("id", required=True)
    if agent_id and not ID_PATTERN.match(agent_id):
        r.error("id", f"'{agent_id}' is not a valid id (lower-case letters, digits, '_'; "
                      "starting with a letter)")
    kind = r.string("type", required=True, choices=AGENT_TYPES)

    link = r.mapping("mavlink", required=True)
    url = _read_url(link)
    system_id = link.integer("system_id", required=True, minimum=1, maximum=254)
    component_id = link.integer("component_id", 1, minimum=1, maximum=255)
    link.finish()

    autopilot = r.string("autopilot", "px4", choices=AUTOPILOTS)
    motion = r.mapping("motion", required=True)
    speed = motion.number("speed", required=True, positive=True, maximum=MAX_SPEED)
    v_max = motion.number("v_max", required=True, positive=True, maximum=MAX_SPEED)
    a_max = motion.number("a_max", required=True, positive=True, maximum=MAX_ACCEL)
    j_max = motion.number("j_max", required=True, positive=True, maximum=MAX_JERK)
    vz_max = motion.number("vz_max", 1.0, positive=True, maximum=MAX_SPEED)
    yaw_rate = motion.number("yaw_rate_max", 1.0, positive=True, maximum=MAX_YAW_RATE)
    if speed == speed and v_max == v_max and speed > v_max:
        motion.error("speed", f"planning speed {speed:g} m/s exceeds v_max {v_max:g} m/s")
    motion.finish()

    cruise = r.number("cruise_altitude", 0.0 if kind == "ugv" else None,
                      required=kind == "uav", minimum=0.0, maximum=MAX_ALTITUDE)
    if kind == "uav" and cruise == cruise and cruise < 1.0:
        r.error("cruise_altitude", f"a UAV needs a cruise altitude of at least 1 m, got {cruise:g}")
    cost = r.number("cost_per_s", required=True, positive=True, maximum=MAX_COST)
    home = _bounded(r, "home", r.vector("home", 3, required=True), MAX_COORD)
    home_yaw = r.number("home_yaw_deg", 0.0)
    rate = r.number("setpoint_rate_hz", 20.0, minimum=2.0, maximum=100.0)
    battery_min = r.number("battery_min_pct", 30.0, minimum=0.0, maximum=100.0)
    radius = r.number("radius_m", 0.5 if kind != "ugv" else 0.6, positive=True,
                      maximum=MAX_RADIUS)

    t = r.mapping("timeouts")
    timeouts = Timeouts(
        heartbeat_s=t.number("heartbeat_s", Timeouts.heartbeat_s, positive=True,
                             maximum=MAX_TIMEOUT_S),
        connect_s=t.number("connect_s", Timeouts.connect_s, positive=True,
                           maximum=MAX_TIMEOUT_S),
        command_s=t.number("command_s", Timeouts.command_s, positive=True,
                           maximum=MAX_TIMEOUT_S),
        command_retries=t.integer("command_retries", Timeouts.command_retries, minimum=0,
                                  maximum=20),
        arm_s=t.number("arm_s", Timeouts.arm_s, positive=True,
                       maximum=MAX_TIMEOUT_S),
        mission_item_s=t.number("mission_item_s", Timeouts.mission_item_s, positive=True,
                                maximum=MAX_TIMEOUT_S),
        action_factor=t.number("action_factor", Timeouts.action_factor, minimum=1.0,
                               maximum=100.0),
        action_margin_s=t.number("action_margin_s", Timeouts.action_margin_s, minimum=0.0,
                                 maximum=MAX_TIMEOUT_S),
    )
    t.finish()

    tl = r.mapping("tolerances")
    d = Tolerances()
    tolerances = Tolerances(
        settle_share=tl.number("settle_share", d.settle_share, positive=True, maximum=1.0),
        settle_window_s=tl.number("settle_window_s", d.settle_window_s, positive=True),
        settle_samples=tl.integer("settle_samples", d.settle_samples, minimum=1, maximum=100),
        settle_speed=tl.number("settle_speed", d.settle_speed, positive=True),
        settle_timeout_s=tl.number("settle_timeout_s", d.settle_timeout_s, positive=True),
        reapproaches=tl.integer("reapproaches", d.reapproaches, minimum=0, maximum=5),
        drive_share=tl.number("drive_share", d.drive_share, positive=True, maximum=1.0),
        drive_yaw=tl.number("drive_yaw", d.drive_yaw, positive=True),
        drive_min_speed=tl.number("drive_min_speed", d.drive_min_speed, minimum=0.0),
        drive_min_yaw_rate=tl.number("drive_min_yaw_rate", d.drive_min_yaw_rate, minimum=0.0),
        drive_attempts=tl.integer("drive_attempts", d.drive_attempts, minimum=1, maximum=10),
    )
    tl.finish()

    g = r.mapping("gripper")
    default_offset = (0.0, 0.0, -0.3) if kind != "ugv" else (0.0, 0.0, 0.0)
    gripper = Gripper(
        offset=_bounded(g, "offset", g.vector("offset", 3, default_offset), MAX_RADIUS),
        confirm=g.string("confirm", "gripper_state", choices=GRASP_CONFIRM),
        instance=g.integer("instance", 1, minimum=1, maximum=255),
        compliance=g.number("compliance", 0.15, minimum=0.0, maximum=1.0),
    )
    g.finish()

    arm = None
    if r.has("arm") or kind == "ugv":
        a = r.mapping("arm", required=kind == "ugv")
        if kind != "ugv":
            r.error("arm", "only a ugv has an arm")
        arm = Arm(reach_height=a.number("reach_height", required=True, positive=True,
                                        maximum=MAX_RADIUS),
                  offset=_bounded(a, "offset", a.vector("offset", 2, (0.0, 1.0)), MAX_RADIUS))
        a.finish()
    signing = _read_signing(r, file)
    r.finish()
    return AgentConfig(
        id=agent_id, type=kind, url=url, system_id=system_id, component_id=component_id,
        autopilot=autopilot, speed=speed, v_max=v_max, a_max=a_max, j_max=j_max,
        vz_max=vz_max, yaw_rate_max=yaw_rate, cruise_altitude=cruise, cost_per_s=cost,
        home=home, home_yaw_deg=home_yaw, setpoint_rate_hz=rate, battery_min_pct=battery_min,
        radius_m=radius, timeouts=timeouts, tolerances=tolerances, gripper=gripper, arm=arm,
        path=file, signing=signing,
    )


def load_agent_config(path: Path, problems: list[Problem]) -> AgentConfig | None:
    """Read one agent config file with every safeguard of planner.fields.load_document."""
    from planner.fields import load_document

    data = load_document(path, problems, kind="agent config", syntax="yaml")
    if data is None:
        return None
    return parse_agent_config(data, problems, str(path))
