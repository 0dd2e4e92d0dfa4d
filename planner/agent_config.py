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


@dataclass(frozen=True)
class Arm:
    """A UGV's arm: the highest slot top it can reach and where it holds a brick (body frame)."""

    reach_height: float = 0.6
    offset: tuple[float, float] = (0.0, 1.0)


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
    speed = motion.number("speed", required=True, positive=True)
    v_max = motion.number("v_max", required=True, positive=True)
    a_max = motion.number("a_max", required=True, positive=True)
    j_max = motion.number("j_max", required=True, positive=True)
    vz_max = motion.number("vz_max", 1.0, positive=True)
    yaw_rate = motion.number("yaw_rate_max", 1.0, positive=True)
    if speed == speed and v_max == v_max and speed > v_max:
        motion.error("speed", f"planning speed {speed:g} m/s exceeds v_max {v_max:g} m/s")
    motion.finish()

    cruise = r.number("cruise_altitude", 0.0 if kind == "ugv" else None,
                      required=kind == "uav", minimum=0.0)
    if kind == "uav" and cruise == cruise and cruise < 1.0:
        r.error("cruise_altitude", f"a UAV needs a cruise altitude of at least 1 m, got {cruise:g}")
    cost = r.number("cost_per_s", required=True, positive=True)
    home = r.vector("home", 3, required=True)
    home_yaw = r.number("home_yaw_deg", 0.0)
    rate = r.number("setpoint_rate_hz", 20.0, minimum=2.0, maximum=100.0)
    battery_min = r.number("battery_min_pct", 30.0, minimum=0.0, maximum=100.0)
    radius = r.number("radius_m", 0.5 if kind != "ugv" else 0.6, positive=True)

    t = r.mapping("timeouts")
    timeouts = Timeouts(
        heartbeat_s=t.number("heartbeat_s", Timeouts.heartbeat_s, positive=True),
        connect_s=t.number("connect_s", Timeouts.connect_s, positive=True),
        command_s=t.number("command_s", Timeouts.command_s, positive=True),
        command_retries=t.integer("command_retries", Timeouts.command_retries, minimum=0,
                                  maximum=20),
        arm_s=t.number("arm_s", Timeouts.arm_s, positive=True),
        mission_item_s=t.number("mission_item_s", Timeouts.mission_item_s, positive=True),
        action_factor=t.number("action_factor", Timeouts.action_factor, minimum=1.0),
        action_margin_s=t.number("action_margin_s", Timeouts.action_margin_s, minimum=0.0),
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
        offset=g.vector("offset", 3, default_offset),
        confirm=g.string("confirm", "gripper_state", choices=GRASP_CONFIRM),
        instance=g.integer("instance", 1, minimum=1, maximum=255),
    )
    g.finish()

    arm = None
    if r.has("arm") or kind == "ugv":
        a = r.mapping("arm", required=kind == "ugv")
        if kind != "ugv":
            r.error("arm", "only a ugv has an arm")
        arm = Arm(reach_height=a.number("reach_height", required=True, positive=True),
                  offset=a.vector("offset", 2, (0.0, 1.0)))
        a.finish()
    r.finish()
    return AgentConfig(
        id=agent_id, type=kind, url=url, system_id=system_id, component_id=component_id,
        autopilot=autopilot, speed=speed, v_max=v_max, a_max=a_max, j_max=j_max,
        vz_max=vz_max, yaw_rate_max=yaw_rate, cruise_altitude=cruise, cost_per_s=cost,
        home=home, home_yaw_deg=home_yaw, setpoint_rate_hz=rate, battery_min_pct=battery_min,
        radius_m=radius, timeouts=timeouts, tolerances=tolerances, gripper=gripper, arm=arm, path=file,
    )


def load_agent_config(path: Path, problems: list[Problem]) -> AgentConfig | None:
    from planner.fields import load_yaml

    before = len(problems)
    data = load_yaml(path, problems)
    if len(problems) > before:
        return None
    return parse_agent_config(data, problems, str(path))
