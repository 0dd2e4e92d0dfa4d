"""`mortar sitl MISSION`: run every vehicle of a mission's team as a simulated MAVLink vehicle
on the ports of its agent configs until Ctrl-C / SIGTERM, then print the wall report."""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
from dataclasses import replace

from planner.fields import FILE_EXIT_CODE, InputError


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
    g = p.add_argument_group("MAVLink 2 signing (docs/security.md)")
    g.add_argument("--signing", choices=("off", "permissive", "required"), default="off",
                   help="off (default): no signing support; required: a vehicle with a key "
                        "refuses unsigned, wrongly signed and replayed messages; permissive: "
                        "accepts unsigned ones")
    g.add_argument("--signing-key", metavar="FILE|configs", default=None,
                   help="preload this key file on every vehicle, or 'configs': each vehicle "
                        "the key its agent config names (default: no key until `mortar keys "
                        "provision`)")
    add_realism_args(p)
    p.set_defaults(handler=run)


def add_realism_args(p) -> None:
    """The realism flags (sitl_mock.realism), shared by `mortar sitl` and `mortar demo`."""
    r = p.add_argument_group("realism (default: like real ArduPilot/PX4 SITL; see docs/sitl.md)")
    r.add_argument("--ideal", action="store_true",
                   help="exact dynamics: no lag, offsets, noise or dead band; default streams")
    r.add_argument("--hover-offset", type=float, metavar="M",
                   help="copter hover offset from estimator bias, m (default 0.03)")
    r.add_argument("--position-noise", type=float, metavar="M",
                   help="noise on the reported position, m per axis (default 0.008)")
    r.add_argument("--rover-dead-band", type=float, metavar="MPS",
                   help="rover speed-loop dead band, m/s (default 0.08)")
    r.add_argument("--gusts", type=float, metavar="MPS2",
                   help="wind gusts, peak horizontal acceleration m/s^2 (default 0: calm)")
    r.add_argument("--realism-seed", type=int, metavar="N", help="seed of the disturbances")


def realism_from_args(args):
    from sitl_mock.realism import Realism

    base = Realism.ideal() if args.ideal else Realism()
    changes = {key: getattr(args, attr) for attr, key in (
        ("hover_offset", "hover_offset_m"), ("position_noise", "position_noise_m"),
        ("rover_dead_band", "rover_dead_band_mps"), ("gusts", "gust_accel"),
        ("realism_seed", "seed")) if getattr(args, attr, None) is not None}
    for key, value in changes.items():
        if key != "seed" and value < 0:
            raise ValueError(f"--{key.split('_m')[0].replace('_', '-')} must not be negative, "
                             f"got {value:g}")
    return base.with_changes(**changes)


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


def signing_from_args(args, mission):
    """The SimSigning of --signing / --signing-key (ValueError names a bad key)."""
    from mavlink_iface.signing import SigningError, load_key, parse_key
    from sitl_mock.signing import SimSigning

    if args.signing == "off":
        if args.signing_key:
            raise ValueError("--signing-key needs --signing required or permissive")
        return SimSigning()
    keys = {}
    try:
        if args.signing_key == "configs":
            keys = {a.id: load_key(a.signing) for a in mission.agents if a.signing is not None}
        elif args.signing_key:
            with open(args.signing_key, "rb") as fh:
                key = parse_key(fh.read(), f"key file {args.signing_key}")
            keys = {a.id: key for a in mission.agents}
    except SigningError as exc:
        raise ValueError(str(exc)) from None
    except OSError as exc:
        raise ValueError(f"{args.signing_key}: {exc.strerror}") from None
    return SimSigning(args.signing, keys)


def run(args) -> int:
    from planner.mission import load_mission
    from sitl_mock.faults import team_problems
    from sitl_mock.simulation import Simulation

    mission = load_mission(args.mission)
    try:
        faults = faults_from_args(args)
    except InputError:
        raise                                     # a bad --faults file: listed, exit 2
    except (ValueError, OSError) as exc:
        print(f"error: faults: {exc}", file=sys.stderr)
        return 1
    try:
        signing = signing_from_args(args, mission)
    except ValueError as exc:
        print(f"error: signing: {exc}", file=sys.stderr)
        return 1
    try:
        realism = realism_from_args(args)
    except ValueError as exc:
        print(f"error: realism: {exc}", file=sys.stderr)
        return 1
    strangers = team_problems(faults, mission)
    if strangers:
        raise InputError(strangers, FILE_EXIT_CODE)
    ports = {a.id: (a.port or 0) + args.port_offset for a in mission.agents}
    try:
        sim = Simulation.from_mission(mission, speedup=args.speedup, flavour=args.flavour,
                                      faults=faults, host=args.host, ports=ports,
                                      signing=signing, realism=realism)
    except OSError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    stop = threading.Event()
    previous = signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        sim.start()
        print(f"mortar sitl: {mission.name}, {len(sim.vehicles)} vehicles, speed-up "
              f"{args.speedup:g}x, realism {realism.describe()}  (Ctrl-C to stop)")
        for c in sim.connections():
            sign = "" if signing.mode == "off" else \
                f"  signing {signing.mode}, " + ("key loaded" if c.agent in signing.keys
                                                else "no key yet")
            print(f"  {c.agent:<8} {c.kind} sysid {c.system_id:<3} {c.flavour:<9} "
                  f"connect: {c.url}{sign}")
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
