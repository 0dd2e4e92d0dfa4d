"""`mortar keys new` (make the MAVLink 2 signing keys the agent configs name) and `mortar keys
provision` (install each key on its vehicle with SETUP_SIGNING over a trusted link, then
check that signed traffic works both ways)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from planner.fields import InputError, Problem

SETUP_TRIES = 3
VERIFY_S = 5.0               # wall seconds for a signed heartbeat and a signed command's ACK


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("keys", help="MAVLink 2 signing keys: make them, install them",
                       description="Make the signing keys named by the agent configs' "
                                   "`signing:` sections and install them on the vehicles.")
    ksub = p.add_subparsers(dest="keys_command", metavar="ACTION")
    p.set_defaults(handler=lambda _a: (p.print_help(), 2)[1])

    n = ksub.add_parser("new", help="generate keys (32 random bytes, file mode 0600)",
                        description="Write a new random key to every key_file the agent configs "
                                    "in DIR name (relative to the config file), or to FILE.")
    where = n.add_mutually_exclusive_group(required=True)
    where.add_argument("--agents", metavar="DIR", help="directory of agent configs")
    where.add_argument("--out", metavar="FILE", help="write one key to FILE")
    n.add_argument("--force", action="store_true", help="overwrite existing key files")
    n.set_defaults(handler=cmd_new)

    v = ksub.add_parser("provision", help="install each key on its vehicle (SETUP_SIGNING)",
                        description="Over a trusted link (USB, a wired network: SETUP_SIGNING "
                                    "carries the key in clear), send every vehicle its key, "
                                    "then check it signs and acknowledges signed commands.")
    v.add_argument("--agents", metavar="DIR", required=True, help="directory of agent configs")
    v.add_argument("--old-key", metavar="FILE", default=None,
                   help="key the vehicles sign with now (to change a key: SETUP_SIGNING must "
                        "then be signed with it)")
    v.add_argument("--timeout", type=float, default=10.0, metavar="S",
                   help="seconds to wait for each vehicle's heartbeat (default 10)")
    v.set_defaults(handler=cmd_provision)


def _configs(directory: str) -> dict:
    from executive.cli import load_agents

    d = Path(directory)
    if not d.is_dir():
        raise InputError([Problem("", "not a directory of agent configs", directory)])
    return load_agents(d)


def cmd_new(args: argparse.Namespace) -> int:
    from mavlink_iface.signing import new_key, write_key

    if args.out:
        targets = [("", Path(args.out))]
    else:
        targets = []
        for aid, cfg in sorted(_configs(args.agents).items()):
            s = cfg.signing
            if s is None:
                print(f"{aid}: no signing section: skipped")
            elif s.key_env:
                print(f"{aid}: reads its key from ${s.key_env}: not written here (make one "
                      f"with --out FILE, then export {s.key_env}=$(cat FILE))")
            else:
                targets.append((aid, s.key_path))
    existing = [p for _, p in targets if p.exists()]
    if existing and not args.force:
        for p in existing:
            print(f"error: {p} exists (use --force to replace it; the vehicle then needs "
                  "`mortar keys provision --old-key` with the old one)", file=sys.stderr)
        return 1
    for aid, path in targets:
        try:
            write_key(path, new_key(), force=args.force)
        except OSError as exc:
            print(f"error: cannot write {path}: {exc.strerror}", file=sys.stderr)
            return 1
        print(f"{aid + ': ' if aid else ''}new key written to {path} (mode 0600)")
    return 0


def provision_one(cfg, key: bytes, old_key: bytes | None, timeout_s: float) -> str:
    """Install `key` on one vehicle and verify; returns what happened, raises RuntimeError."""
    from executive.clock import WallClock
    from mavlink_iface.link import GCS_COMPONENT, GCS_SYSTEM, Link, mav, pymavlink_address
    from mavlink_iface.signing import LinkSigning, timestamp_now
    from pymavlink import mavutil

    device, baud = pymavlink_address(cfg.url)
    conn = mavutil.mavlink_connection(device, baud=baud, source_system=GCS_SYSTEM,
                                      source_component=GCS_COMPONENT)
    try:
        if old_key is not None:
            conn.setup_signing(old_key, sign_outgoing=True,
                               allow_unsigned_callback=lambda *_: True,
                               link_id=cfg.signing.link_id)
        conn.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0,
                                mav.MAV_STATE_ACTIVE)
        end = time.monotonic() + timeout_s
        hb = None
        while hb is None and time.monotonic() < end:
            m = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.2)
            if m is not None and m.get_srcSystem() == cfg.system_id:
                hb = m
            elif m is None:
                conn.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0,
                                        mav.MAV_STATE_ACTIVE)
        if hb is None:
            raise RuntimeError(f"no heartbeat from system {cfg.system_id} at {cfg.url} within "
                               f"{timeout_s:g} s")
        for attempt in range(SETUP_TRIES):
            conn.mav.setup_signing_send(cfg.system_id, cfg.component_id, list(key),
                                        timestamp_now())
            link = Link(cfg.id, cfg.url, cfg.system_id, WallClock(), flavour=cfg.autopilot,
                        vehicle=cfg.type, component_id=cfg.component_id,
                        signing=LinkSigning(key, True, cfg.signing.link_id))
            try:
                link.open()
                if not link.wait_heartbeat(VERIFY_S):
                    continue
                result = link.command(mav.MAV_CMD_REQUEST_MESSAGE,
                                      (float(mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION),),
                                      timeout_s=1.0, retries=2)
                if result.status == "accepted":
                    return (f"key installed and verified: signed heartbeats, signed command "
                            f"acknowledged ({attempt + 1} SETUP_SIGNING sent)")
            finally:
                link.close()
        hint = " (it signs with another key: give it with --old-key)" \
            if hb.get_header().incompat_flags & 1 and old_key is None else ""
        raise RuntimeError("the vehicle did not take the key: no signed traffic with it after "
                           f"{SETUP_TRIES} SETUP_SIGNING{hint}")
    finally:
        conn.close()


def cmd_provision(args: argparse.Namespace) -> int:
    from mavlink_iface.signing import SigningError, load_key, parse_key

    configs = _configs(args.agents)
    old = None
    if args.old_key:
        try:
            old = parse_key(Path(args.old_key).read_bytes(), f"key file {args.old_key}")
        except (OSError, SigningError) as exc:
            print(f"error: --old-key: {getattr(exc, 'strerror', None) or exc}", file=sys.stderr)
            return 1
    keys, bad = {}, []
    for aid, cfg in sorted(configs.items()):
        if cfg.signing is None:
            print(f"{aid}: no signing section: skipped")
            continue
        try:
            keys[aid] = load_key(cfg.signing)
        except SigningError as exc:
            bad.append(f"{aid}: {exc}")
    if bad:
        for line in bad:
            print(f"error: {line}", file=sys.stderr)
        return 1
    failed = 0
    for aid, key in keys.items():
        try:
            print(f"{aid}: {provision_one(configs[aid], key, old, args.timeout)}", flush=True)
        except (RuntimeError, OSError) as exc:
            failed += 1
            print(f"error: {aid}: {exc}", file=sys.stderr)
    if not keys:
        print("no agent config has a signing section: nothing to provision")
    return 1 if failed else 0
