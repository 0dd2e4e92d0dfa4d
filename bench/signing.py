"""`mortar bench signing`: what MAVLink 2 signing buys and costs, measured against the mock.

1. Command outcomes: arm, take-off, mode switch and mission start sent to a vehicle whose
   mock runs `signing: required`, by a client that signs with the right key, sends
   unsigned, signs with a wrong key, or replays a recorded signed frame — the effect on the
   vehicle and whether a COMMAND_ACK came back.
2. CPU: the executive's process CPU time (os.times, user + system) for 4 vehicle links, each
   streaming setpoints at 20 Hz and receiving the mock's telemetry, signed against
   unsigned, in one run (phases alternate; the mocks run in child processes so their CPU
   is not counted).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

COMMANDS = ("arm", "takeoff", "mode", "mission start")
SENDERS = ("signed", "unsigned", "wrong key", "replay")
ACK_WAIT_S = 1.0
PX4_POSCTL = (129, 3, 0)
PX4_HOLD = (129, 4, 3)


@dataclass(frozen=True)
class Outcome:
    command: str
    sender: str
    effect: bool
    ack: int | None          # MAV_RESULT, None: no ACK

    def cell(self) -> str:
        ack = "no ACK" if self.ack is None else f"ACK {_RESULT.get(self.ack, self.ack)}"
        return f"{'**effect**' if self.effect else 'no effect'}, {ack}"


_RESULT = {0: "accepted", 1: "temporarily rejected", 2: "denied", 3: "unsupported", 4: "failed"}


class _Sender:
    """A pymavlink client of one vehicle: unsigned, or signing with `key`."""

    def __init__(self, port: int, system: int, key: bytes | None, source_system: int):
        from sitl_mock.client import Client

        self.c = Client(port, system, source_system=source_system)
        if key is not None:
            self.c.conn.setup_signing(key, sign_outgoing=True,
                                      allow_unsigned_callback=lambda *_: True, link_id=1)
        self.c.heartbeat()

    def frame(self, command: int, params) -> bytes:
        """One COMMAND_LONG packed (and signed, if signing) now, not sent."""
        p = list(params) + [0.0] * (7 - len(params))
        msg = self.c.mav.command_long_encode(self.c.target_system, 1, command, 0, *p)
        return bytes(msg.pack(self.c.mav))

    def send_frame(self, command: int, buf: bytes):
        since = self.c.mark()
        self.c.conn.write(buf)
        return self.c.wait("COMMAND_ACK", lambda m: m.command == command, ACK_WAIT_S, since)

    def send(self, command: int, params):
        return self.send_frame(command, self.frame(command, params))

    def close(self) -> None:
        self.c.close()


def _wait(cond, timeout: float = 1.5) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.02)
    return cond()


def command_outcomes(mission=None, speedup: float = 1.0) -> tuple[list[Outcome], dict]:
    """Every command × sender against a fresh PX4-flavour mock with signing required (uav1).

    Returns the outcomes and the mock's rejection counts for uav1."""
    from planner.mission import load_mission
    from mortar.paths import DEFAULT_MISSION
    from sitl_mock import Faults, Simulation
    from sitl_mock.signing import SimSigning

    mission = mission or load_mission(DEFAULT_MISSION)
    key, wrong = os.urandom(32), os.urandom(32)
    outcomes: list[Outcome] = []
    counts: dict = {}
    for command in COMMANDS:
        sim = Simulation.from_mission(mission, speedup=speedup, flavour="px4",
                                      ports={a.id: 0 for a in mission.agents},
                                      faults=Faults(arm_ready_after_s=0.2),
                                      signing=SimSigning("required", {"uav1": key}))
        with sim:
            v = sim.vehicle("uav1")
            good = _Sender(v.port, v.system_id, key, 255)
            bad = _Sender(v.port, v.system_id, wrong, 251)
            plain = _Sender(v.port, v.system_id, None, 250)
            try:
                sim.wait_until(0.5)
                outcomes += _row(command, sim, v, good, bad, plain)
            finally:
                for s in (good, bad, plain):
                    s.close()
            counts = {k: counts.get(k, 0) + n for k, n in sim.world_report().signing["uav1"].items()}
    return outcomes, counts


def _row(command: str, sim, v, good, bad, plain) -> list[Outcome]:
    if command == "arm":
        cmd, params = 400, (1.0,)
        effect = lambda: v.armed                                        # noqa: E731
        undo = lambda: good.send(400, (0.0,))                           # noqa: E731
    elif command == "mode":
        cmd, params = 176, PX4_POSCTL
        effect = lambda: v.mode_name == "POSCTL"                        # noqa: E731
        undo = lambda: good.send(176, PX4_HOLD)                         # noqa: E731
    elif command == "takeoff":
        good.send(400, (1.0,))                                          # armed, on the ground
        cmd, params = 22, (0, 0, 0, float("nan"), float("nan"), float("nan"), float("nan"))
        effect = lambda: v.mode_name == "TAKEOFF" or v.position[2] > 0.3  # noqa: E731
        undo = None
    else:
        ack = good.c.upload_mission([(6, 16, 0, 0, 0, 0, 244196000, 544370000, 5)] * 3)
        if ack is None or ack.type != 0:
            raise RuntimeError(f"mission upload (signed) failed: {ack}")
        cmd, params = 300, (0.0, 0.0)
        effect = lambda: v.mode_name == "MISSION"                       # noqa: E731
        undo = None
    rows = []
    recorded = good.frame(cmd, params)        # signed now, sent late: an old timestamp
    for name, sender in (("unsigned", plain), ("wrong key", bad)):
        ack = sender.send(cmd, params)
        rows.append(Outcome(command, name, _wait(effect, 0.5), None if ack is None else ack.result))
    if undo is None:
        good.c.heartbeat()                    # newer signed traffic on the stream
        ack = good.send_frame(cmd, recorded)
        replay = Outcome(command, "replay", _wait(effect, 0.5), None if ack is None else ack.result)
        ack = good.send(cmd, params)
        rows.append(Outcome(command, "signed", _wait(effect), None if ack is None else ack.result))
        rows.append(replay)
    else:
        buf = good.frame(cmd, params)
        ack = good.send_frame(cmd, buf)
        rows.append(Outcome(command, "signed", _wait(effect), None if ack is None else ack.result))
        undo()
        _wait(lambda: not effect())
        ack = good.send_frame(cmd, buf)       # the very frame that was accepted, again
        rows.append(Outcome(command, "replay", _wait(effect, 0.5),
                            None if ack is None else ack.result))
    return rows


def outcome_table(outcomes: list[Outcome]) -> str:
    by = {(o.command, o.sender): o for o in outcomes}
    lines = ["| command | " + " | ".join(SENDERS) + " |", "|---" * (len(SENDERS) + 1) + "|"]
    for c in COMMANDS:
        lines.append(f"| {c} | " + " | ".join(by[(c, s)].cell() for s in SENDERS) + " |")
    return "\n".join(lines)


# --- CPU ------------------------------------------------------------------------------------
def _start_mock(mission: str, offset: int, key_file: str | None) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "mortar", "sitl", mission, "--speedup", "1",
           "--port-offset", str(offset)]
    if key_file:
        cmd += ["--signing", "required", "--signing-key", key_file]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    line = p.stdout.readline()
    if not line.startswith("mortar sitl"):
        p.kill()
        raise RuntimeError(f"the mock did not start: {line.strip()}")
    return p


def _phase(links, seconds: float, rate_hz: float = 20.0) -> tuple[float, int, int]:
    """Stream setpoints on every link for `seconds`; returns (CPU s, sent, received)."""
    sent0 = sum(link.sent for link in links)
    recv0 = sum(link.received for link in links)
    t0 = os.times()
    period = 1.0 / rate_hz
    nxt = time.monotonic()
    end = nxt + seconds
    while nxt < end:
        for link in links:
            link.send_position_target((0.0, 0.0, -2.0), (0.1, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0)
        nxt += period
        time.sleep(max(0.0, nxt - time.monotonic()))
    t1 = os.times()
    cpu = (t1.user - t0.user) + (t1.system - t0.system)
    return cpu, sum(link.sent for link in links) - sent0, \
        sum(link.received for link in links) - recv0


def cpu_cost(seconds: float = 20.0, rounds: int = 3, mission: str | None = None) -> dict:
    """Process CPU of 4 links at 20 Hz, unsigned and signed phases alternating."""
    from executive.clock import WallClock
    from mavlink_iface.link import Link
    from mavlink_iface.signing import LinkSigning, new_key, write_key
    from planner.mission import load_mission

    mission = mission or str(Path(__file__).resolve().parent.parent / "configs" / "missions"
                             / "mbzirc2020.yaml")
    team = load_mission(mission).agents
    key = new_key()
    with tempfile.TemporaryDirectory() as tmp:
        key_file = Path(tmp) / "bench.key"
        write_key(key_file, key)
        mocks = [_start_mock(mission, 100, None), _start_mock(mission, 200, str(key_file))]
        try:
            clock = WallClock()
            sets = {}
            for name, offset, signed in (("unsigned", 100, False), ("signed", 200, True)):
                sets[name] = [Link(a.id, f"udpout://127.0.0.1:{a.port + offset}", a.system_id,
                                   clock, vehicle=a.type,
                                   signing=LinkSigning(key, True, 0) if signed else None).open()
                              for a in team]
            for links in sets.values():
                for link in links:
                    link.connect(10.0)
            totals = {n: {"cpu_s": 0.0, "sent": 0, "received": 0, "wall_s": 0.0} for n in sets}
            for _ in range(rounds):
                for name in ("unsigned", "signed"):
                    cpu, sent, recv = _phase(sets[name], seconds)
                    t = totals[name]
                    t["cpu_s"] += cpu
                    t["sent"] += sent
                    t["received"] += recv
                    t["wall_s"] += seconds
            refused = sum(link.signing.refused() for link in sets["signed"])
            for links in sets.values():
                for link in links:
                    link.close()
        finally:
            for p in mocks:
                p.terminate()
                p.wait(timeout=10)
    u, s = totals["unsigned"], totals["signed"]
    return {"vehicles": len(team), "rate_hz": 20.0, "seconds_per_phase": seconds,
            "rounds": rounds, "unsigned": u, "signed": s, "signed_refused": refused,
            "ratio": round(s["cpu_s"] / u["cpu_s"], 3) if u["cpu_s"] > 0 else None}


def format_cpu(r: dict) -> str:
    u, s = r["unsigned"], r["signed"]
    return "\n".join([
        "| links | CPU s | wall s | CPU % of a core | messages sent | received |",
        "|---|---|---|---|---|---|",
        f"| unsigned | {u['cpu_s']:.2f} | {u['wall_s']:.0f} | {100 * u['cpu_s'] / u['wall_s']:.1f} "
        f"| {u['sent']} | {u['received']} |",
        f"| signed | {s['cpu_s']:.2f} | {s['wall_s']:.0f} | {100 * s['cpu_s'] / s['wall_s']:.1f} "
        f"| {s['sent']} | {s['received']} |",
        "",
        f"signed / unsigned CPU: **{r['ratio']:.2f}** ({r['vehicles']} vehicles at "
        f"{r['rate_hz']:g} Hz, {r['rounds']} × {r['seconds_per_phase']:g} s per phase, "
        f"alternating; signed messages refused: {r['signed_refused']})"])


def run(seconds: float = 20.0, rounds: int = 3, say=print) -> int:
    outcomes, counts = command_outcomes()
    say("## Command outcomes (PX4-flavour mock, signing required)\n")
    say(outcome_table(outcomes))
    say(f"\nthe mock's counts for uav1 over the four runs: {counts}\n")
    say("## CPU of signing on the executive\n")
    say(format_cpu(cpu_cost(seconds, rounds)))
    return 0
