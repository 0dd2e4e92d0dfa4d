"""`mortar sitl MISSION`: run every vehicle of a mission's team as a simulated MAVLink vehicle
on the ports of its agent configs until Ctrl-C / SIGTERM, then print the wall report."""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
from dataclasses import replace


def _pair(text: str, kind=float) -> tuple[str, float]:
    key, sep, value = text.rpartition(":")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected NAME:VALUE, got {text!r}")
    return key, kind(value)


def _window(text: str) -> tuple[float, float]:
    a, sep, b = text.partition(":")
    if not sep:
        raise argparse.ArgumentTypeError(f"expected T0:T1 (simulated seconds), got {text!r}")
    return float(a), float(b)


def register(sub) -> None:
    p = sub.add_parser("sitl", help="run the mission's team as simulated MAVLink vehicles",
                       description="Start every vehicle of the mission's team on the UDP port of "
                                   "its agent config (127.0.0.1), with the brick world; stop with "
                                   "Ctrl-C.  Clients connect with udpout://127.0.0.1:PORT.")
    p.add_argument("mission", help="mission file (configs/missions/*.yaml)")
    p.add_argument("--speedup", type=float, default=1.0, help="simulated seconds per wall second")
    p.add_argument("--flavour", choices=("px4", "ardupilot"), default=None,
                   help="autopilot flavour of all vehicles (default: each agent config's)")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument("--port-offset", type=int, default=0, help="add this to every agent port")
    p.add_argument("--duration", type=float, default=None,
                   help="stop after this many simulated seconds")
    p.add_argument("--report", default=None, help="write the wall report (JSON) here at the end")
    f = p.add_argument_group("fault injection (override --faults)")
    f.add_argument("--faults", default=None, help="YAML file with fault settings")
    f.add_argument("--packet-loss", type=float, help="probability 0..1 per datagram")
    f.add_argument("--latency", type=float, help="added one-way delay, wall seconds")
    f.add_argument("--outage", type=_window, action="append", metavar="T0:T1",
                   help="link down between simulated times (repeatable)")
    f.add_argument("--drop-command-ack", type=int, metavar="N", help="drop the first N COMMAND_ACKs")
    f.add_argument("--drop-mission-ack", type=int, metavar="N", help="drop the first N MISSION_ACKs")
    f.add_argument("--gripper-failure", type=float, metavar="P", help="grab failure probability")
    f.add_argument("--drop-rate", type=float, metavar="P",
                   help="probability per carried second that a carried brick falls")
    f.add_argument("--drop-at", type=_pair, action="append", metavar="AGENT:T",
                   help="the brick AGENT carries at simulated time T (or next) falls, once")
    f.add_argument("--die", type=_pair, action="append", metavar="AGENT:T",
                   help="the vehicle dies at simulated time T (repeatable)")
    f.add_argument("--low-battery", type=_pair, action="append", metavar="AGENT:PCT",
                   help="the vehicle starts with PCT %% battery (repeatable)")
    f.add_argument("--arm-ready-after", type=float, metavar="S",
                   help="arming is refused before simulated time S (default 2)")
    f.add_argument("--seed", type=int, help="random seed of the faults")
    p.set_defaults(handler=run)


def faults_from_args(args):
    from sitl_mock.faults import Faults

    faults = Faults.from_yaml(args.faults) if args.faults else Faults()
    changes = {}
    for attr, key in (("packet_loss", "packet_loss"), ("latency", "latency_s"),
                      ("drop_command_ack", "drop_command_ack"),
                      ("drop_mission_ack", "drop_mission_ack"),
                      ("gripper_failure", "gripper_failure_p"), ("drop_rate", "drop_p_per_s"),
                      ("arm_ready_after", "arm_ready_after_s"), ("seed", "seed")):
        value = getattr(args, attr)
        if value is not None:
            changes[key] = value
    if args.outage:
        changes["outages"] = list(faults.outages) + list(args.outage)
    if args.die:
        changes["die"] = {**faults.die, **dict(args.die)}
    if args.drop_at:
        changes["drop_at"] = {**faults.drop_at, **dict(args.drop_at)}
    if args.low_battery:
        changes["low_battery"] = {**faults.low_battery, **dict(args.low_battery)}
    return replace(faults, **changes) if changes else faults


def run(args) -> int:
    from planner.mission import load_mission
    from sitl_mock.simulation import Simulation

    mission = load_mission(args.mission)
    try:
        faults = faults_from_args(args)
    except (ValueError, OSError) as exc:
        print(f"error: faults: {exc}", file=sys.stderr)
        return 1
    ports = {a.id: (a.port or 0) + args.port_offset for a in mission.agents}
    try:
        sim = Simulation.from_mission(mission, speedup=args.speedup, flavour=args.flavour,
                                      faults=faults, host=args.host, ports=ports)
    except OSError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    stop = threading.Event()
    previous = signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        sim.start()
        print(f"mortar sitl: {mission.name}, {len(sim.vehicles)} vehicles, speed-up "
              f"{args.speedup:g}x  (Ctrl-C to stop)")
        for c in sim.connections():
            print(f"  {c.agent:<8} {c.kind} sysid {c.system_id:<3} {c.flavour:<9} "
                  f"connect: {c.url}")
        sys.stdout.flush()
        while not stop.is_set():
            if args.duration is not None and sim.clock.now() >= args.duration:
                break
            if sim.error is not None:
                print(f"error: simulation stopped: {sim.error!r}", file=sys.stderr)
                return 1
            stop.wait(0.1)
    except KeyboardInterrupt:
        pass
    finally:
        sim.stop()
        signal.signal(signal.SIGTERM, previous)
    report = sim.world_report()
    placed = sum(1 for s in report.slots if s.placed)
    print(f"stopped at t = {sim.sim_time():.1f} s (simulated): {placed}/{len(report.slots)} "
          f"bricks placed, missing {len(report.missing)}, extra {len(report.extra)}, dropped "
          f"{len(report.dropped)}, wall {'OK' if report.ok else 'not complete'}")
    if args.report:
        with open(args.report, "w", encoding="utf-8") as fh:
            json.dump(report.to_dict(), fh, indent=2)
        print(f"report written to {args.report}")
    return 0
