"""Fault injection settings: lossy or late links, outages, dropped ACKs, gripper failures
(random, or an agent's first grabs), bricks dropped in transit (a rate per carried second,
or once at a time), dying vehicles and low batteries.  Loadable from YAML, a dict, or `mortar sitl` flags."""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from pathlib import Path

from planner.agent_config import ID_PATTERN
from planner.fields import (FILE_EXIT_CODE, InputError, Problem, Reader, check_values, join,
                            load_document, read_vector)


@dataclass
class Faults:
    packet_loss: float = 0.0                 # probability 0..1 per datagram, each direction
    latency_s: float = 0.0                   # added one-way delay (wall seconds), each direction
    outages: list[tuple[float, float]] = field(default_factory=list)  # [(t0, t1)] sim seconds
    drop_command_ack: int | dict[int, int] = 0  # first N COMMAND_ACKs per vehicle, or {command id: N}
    drop_mission_ack: int = 0                # first N MISSION_ACKs each vehicle sends
    gripper_failure_p: float = 0.0           # probability a grab closes on nothing
    grab_misses: dict[str, int] = field(default_factory=dict)   # agent -> its first N grabs miss
    drop_p_per_s: float = 0.0                # probability a carried brick falls, per second
    drop_at: dict[str, float] = field(default_factory=dict)     # agent -> sim time: the brick
    #                                          it carries then (or next) falls, once
    die: dict[str, float] = field(default_factory=dict)          # agent id -> sim time of death
    low_battery: dict[str, float] = field(default_factory=dict)  # agent id -> start percent
    battery_drain_x: float = 1.0             # battery drain rate multiplier (endurance / x)
    arm_ready_after_s: float = 2.0           # arming refused ("not ready") before this sim time
    seed: int = 0

    def __post_init__(self) -> None:
        if not 0.0 <= self.packet_loss <= 1.0:
            raise ValueError(f"packet_loss must lie in [0, 1], got {self.packet_loss}")
        if not 0.0 <= self.drop_p_per_s <= 1.0:
            raise ValueError(f"drop_p_per_s must lie in [0, 1], got {self.drop_p_per_s}")
        if not 0.0 <= self.gripper_failure_p <= 1.0:
            raise ValueError(f"gripper_failure_p must lie in [0, 1], got {self.gripper_failure_p}")
        if self.battery_drain_x <= 0:
            raise ValueError(f"battery_drain_x must be positive, got {self.battery_drain_x}")
        if self.latency_s < 0:
            raise ValueError(f"latency_s must be at least 0, got {self.latency_s}")
        self.outages = [(float(a), float(b)) for a, b in self.outages]
        for a, b in self.outages:
            if b < a:
                raise ValueError(f"outage ({a}, {b}) ends before it starts")
        if isinstance(self.drop_command_ack, dict):
            self.drop_command_ack = {int(k): int(v) for k, v in self.drop_command_ack.items()}
        else:
            self.drop_command_ack = int(self.drop_command_ack)
        self.die = {str(k): float(v) for k, v in self.die.items()}
        self.low_battery = {str(k): float(v) for k, v in self.low_battery.items()}
        self.grab_misses = {str(k): int(v) for k, v in self.grab_misses.items()}
        self.drop_at = {str(k): float(v) for k, v in self.drop_at.items()}

    def in_outage(self, t: float) -> bool:
        return any(a <= t < b for a, b in self.outages)

    @classmethod
    def from_dict(cls, data: dict | None, file: str = "") -> "Faults":
        """Faults from a mapping; raises FaultsError (an InputError, exit code 2, and a
        ValueError) listing every problem with its path."""
        problems: list[Problem] = []
        check_values(data, problems, file)
        faults = parse_faults(data, problems, file)
        if problems:
            raise FaultsError(problems, FILE_EXIT_CODE)
        return faults

    @classmethod
    def from_yaml(cls, path: str | Path) -> "Faults":
        """Faults from a YAML file: the settings at the top level or under `faults:`.  The
        file is read with every safeguard of planner.fields.load_document."""
        problems: list[Problem] = []
        file = str(path)
        data = load_document(path, problems, kind="fault file", syntax="yaml", allow_empty=True)
        faults = None
        if data is not None:
            if isinstance(data, dict) and "faults" in data:
                top = Reader(data, "", problems, file)
                faults = parse_faults(top.raw("faults"), problems, file, "faults")
                top.finish()
            else:
                faults = parse_faults(data, problems, file)
        if problems or faults is None:
            raise FaultsError(problems, FILE_EXIT_CODE)
        return faults


class FaultsError(InputError, ValueError):
    """Bad fault settings: an InputError (listed by `mortar`, exit 2) that callers catching
    ValueError, as before, still catch."""


def team_problems(faults: Faults, mission, file: str = "") -> list[Problem]:
    """Fault settings (file or flags) naming agents the mission's team does not have."""
    team = [a.id for a in mission.agents]
    return [Problem(f"{key}.{aid}", f"'{aid}' is not in the team of mission {mission.name} "
                                    f"({', '.join(team)})", file)
            for key in ("die", "low_battery") for aid in getattr(faults, key) if aid not in team]


MAX_LATENCY_S = 10.0
MAX_TIME_S = 1e6
MAX_COMMAND_ID = 65535


def parse_faults(data: object, problems: list[Problem], file: str = "",
                 path: str = "") -> Faults:
    """Read fault settings field by field; problems are appended, defaults returned if any."""
    before = len(problems)
    r = Reader(data, path, problems, file)
    values: dict = {
        "packet_loss": r.number("packet_loss", 0.0, minimum=0.0, maximum=1.0),
        "latency_s": r.number("latency_s", 0.0, minimum=0.0, maximum=MAX_LATENCY_S),
        "drop_mission_ack": r.integer("drop_mission_ack", 0, minimum=0),
        "gripper_failure_p": r.number("gripper_failure_p", 0.0, minimum=0.0, maximum=1.0),
        "arm_ready_after_s": r.number("arm_ready_after_s", 2.0, minimum=0.0, maximum=MAX_TIME_S),
        "seed": r.integer("seed", 0),
    }
    outages = []
    for i, window in enumerate(r.items("outages")):
        where = join(join(r.path, "outages"), i)
        pair = read_vector(window, 2, where, problems, file)
        if pair is None:
            continue
        if pair[0] < 0:
            problems.append(Problem(where, f"starts at {pair[0]:g} s, before time 0", file))
        if max(pair) > MAX_TIME_S:
            problems.append(Problem(where, f"must lie within {MAX_TIME_S:g} s of simulated "
                                    "time", file))
        if pair[1] < pair[0]:
            problems.append(Problem(where, f"ends at {pair[1]:g} s, before it starts at "
                                    f"{pair[0]:g} s", file))
        outages.append(pair)
    values["outages"] = outages
    values["drop_command_ack"] = _drop_command_ack(r)
    for key, hi in (("die", None), ("low_battery", 100.0)):
        m = r.mapping(key)
        values[key] = {}
        for agent, _value, _where in m.entries():
            if not ID_PATTERN.match(agent):
                m.error(agent, f"'{agent}' is not an agent id")
            values[key][agent] = m.number(agent, required=True, minimum=0.0,
                                          maximum=hi or MAX_TIME_S)
    known = [f.name for f in fields(Faults)]
    for name in known:                          # settings added later read themselves
        if name not in values and r.has(name):
            values[name] = r.raw(name)
    for key in r.data:
        if key not in r.used:
            r.error(str(key), f"unknown fault setting (known: {', '.join(known)})")
    if len(problems) > before:
        return Faults()
    try:
        return Faults(**values)
    except (ValueError, TypeError) as exc:
        problems.append(Problem(path, str(exc), file))
        return Faults()


def _drop_command_ack(r: Reader) -> int | dict[int, int]:
    value = r.raw("drop_command_ack", 0)
    if not isinstance(value, dict):
        return r.integer("drop_command_ack", 0, minimum=0)
    out = {}
    where = join(r.path, "drop_command_ack")
    for key, n in value.items():
        command = int(key) if isinstance(key, str) and key.isdigit() else key
        if isinstance(command, bool) or not isinstance(command, int) \
                or not 0 <= command <= MAX_COMMAND_ID:
            r.problems.append(Problem(join(where, str(key)), "expected a MAV_CMD number "
                                      f"(0..{MAX_COMMAND_ID}) as key", r.file))
            continue
        if isinstance(n, bool) or not isinstance(n, int) or n < 0:
            r.problems.append(Problem(join(where, str(key)), "expected a whole number of ACKs "
                                      f"to drop (at least 0), got {n!r}", r.file))
            continue
        out[command] = n
    return out
