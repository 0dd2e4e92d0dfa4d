"""MAVLink 2 signing: keys in agent configs, the executive's verifier and unsigned policy, the
mock's signing (unsigned, wrongly keyed and replayed commands have no effect and no ACK),
SETUP_SIGNING provisioning, and `mortar keys`."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from bench.signing import COMMANDS, command_outcomes
from mavlink_iface.signing import (LinkSigning, SigningError, Verifier, load_key, parse_key,
                                   timestamp_now, write_key)
from planner.agent_config import Signing, parse_agent_config
from planner.fields import Problem

from pymavlink.dialects.v20 import common as mavlink  # noqa: E402  (MAVLINK20 set by conftest)

BASE = {"id": "uav1", "type": "uav", "mavlink": {"url": "udpout://127.0.0.1:14541",
                                                 "system_id": 1},
        "motion": {"speed": 1.0, "v_max": 2.0, "a_max": 1.0, "j_max": 2.0},
        "cruise_altitude": 4.0, "cost_per_s": 1.0, "home": [0, 0, 0],
        "gripper": {"offset": [0.0, 0.0, -0.3]}}   # (without it: a tuple default trips fields.py)


def parse(signing) -> tuple[object, list[Problem]]:
    problems: list[Problem] = []
    cfg = parse_agent_config({**BASE, "signing": signing}, problems, "/x/uav1.yaml")
    return cfg, problems


# --- agent configs -------------------------------------------------------------------------
def test_signing_section_names_a_key_file_relative_to_the_config():
    cfg, problems = parse({"key_file": "keys/uav1.key", "link_id": 3})
    assert not problems
    assert cfg.signing == Signing("keys/uav1.key", "", True, 3, "/x")
    assert str(cfg.signing.key_path) == "/x/keys/uav1.key"
    cfg, problems = parse({"key_env": "MORTAR_KEY_UAV1", "required": False})
    assert not problems and cfg.signing.key_env == "MORTAR_KEY_UAV1"
    assert not cfg.signing.required


@pytest.mark.parametrize("section, message", [
    ({"key": "00" * 32}, "the key itself must not be in the config file"),
    ({"key_file": "ab" * 32}, "looks like a key"),
    ({"key_env": "4Xf1" * 10 + "abc="}, "looks like a key"),
    ({"key_file": "a.key", "key_env": "K"}, "exactly one of key_file"),
    ({"required": True}, "exactly one of key_file"),
    ({"key_env": "not a name"}, "not an environment variable name"),
    ({"key_file": "a.key", "required": "yes"}, "expected true or false"),
    ({"key_file": "a.key", "link_id": 300}, "must be at most 255"),
    ({"key_file": "a.key", "pin": 1}, "unknown key"),
])
def test_bad_signing_sections_are_refused_with_the_reason(section, message):
    _, problems = parse(section)
    assert any(message in p.message and p.path.startswith("signing") for p in problems), problems


def test_keys_load_from_files_and_variables(tmp_path, monkeypatch):
    key = os.urandom(32)
    f = tmp_path / "k.key"
    write_key(f, key)
    assert stat.S_IMODE(f.stat().st_mode) == 0o600
    assert load_key(Signing(key_file=str(f))) == key
    with pytest.raises(FileExistsError):
        write_key(f, os.urandom(32))
    f.chmod(0o644)
    with pytest.raises(SigningError, match="can be read by others"):
        load_key(Signing(key_file=str(f)))
    monkeypatch.setenv("K1", key.hex())
    assert load_key(Signing(key_env="K1")) == key
    with pytest.raises(SigningError, match="K2 .* is not set"):
        load_key(Signing(key_env="K2"))
    with pytest.raises(SigningError, match="all-zero key"):
        parse_key(b"00" * 32, "x")
    with pytest.raises(SigningError, match="not a signing key"):
        parse_key(b"hello", "x")
    with pytest.raises(SigningError, match="not found"):
        load_key(Signing(key_file=str(tmp_path / "none.key")))


# --- the executive's verifier ----------------------------------------------------------------
def signed_frame(key: bytes, timestamp: int, link_id: int = 0, system: int = 1) -> bytes:
    mav = mavlink.MAVLink(None, srcSystem=system, srcComponent=1)
    mav.signing.secret_key, mav.signing.sign_outgoing = key, True
    mav.signing.timestamp, mav.signing.link_id = timestamp, link_id
    return bytes(mav.heartbeat_encode(2, 12, 0, 0, 0).pack(mav))


def test_verifier_checks_signature_then_timestamp_per_stream():
    key, other = os.urandom(32), os.urandom(32)
    t = timestamp_now()
    v = Verifier(key, t)
    assert v.check(signed_frame(key, t + 5), 1, 1) == "ok"
    assert v.check(signed_frame(key, t + 5), 1, 1) == "replay"          # same timestamp
    assert v.check(signed_frame(key, t + 4), 1, 1) == "replay"          # older
    assert v.check(signed_frame(key, t + 4, link_id=2), 1, 1) == "ok"   # another link's stream
    assert v.check(signed_frame(other, t + 9), 1, 1) == "bad_signature"
    # a forged frame with a far-future timestamp must not block the real stream
    forged = bytearray(signed_frame(other, t + 10 ** 9))
    assert v.check(bytes(forged), 1, 1) == "bad_signature"
    assert v.check(signed_frame(key, t + 6), 1, 1) == "ok"
    # a new stream more than a minute behind our timestamp is a replay
    assert v.check(signed_frame(key, t - 7_000_000), 5, 1) == "replay"
    assert v.check(signed_frame(key, t - 1_000_000), 6, 1) == "ok"


def test_unsigned_policy_required_and_not():
    key = os.urandom(32)
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    unsigned = mav.parse_buffer(mav.heartbeat_encode(2, 12, 0, 0, 0).pack(mav))[0]
    radio = mav.parse_buffer(mav.radio_status_encode(1, 1, 1, 1, 1, 0, 0).pack(mav))[0]
    rx = mavlink.MAVLink(None)
    signed = rx.parse_buffer(signed_frame(key, timestamp_now()))[0]
    strict = LinkSigning(key, required=True)
    assert not strict.accept(unsigned) and strict.accept(radio)
    loose = LinkSigning(key, required=False)
    assert loose.accept(unsigned)                     # the vehicle has not signed yet
    signed._signed = True                             # as pymavlink marks a verified frame
    assert loose.accept(signed)
    assert not loose.accept(unsigned)                 # it signs now: unsigned is refused
    assert loose.accept(radio)
    assert strict.counts["unsigned"] == 1 and loose.counts["unsigned"] == 1


# --- the mock ----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def outcomes():
    rows, counts = command_outcomes()
    return {(o.command, o.sender): o for o in rows}, counts


@pytest.mark.parametrize("command", COMMANDS)
def test_only_correctly_signed_commands_act_on_a_signing_vehicle(outcomes, command):
    by, _ = outcomes
    signed = by[(command, "signed")]
    assert signed.effect and signed.ack == 0, signed
    for sender in ("unsigned", "wrong key", "replay"):
        o = by[(command, sender)]
        assert not o.effect and o.ack is None, o


def test_the_mock_counts_what_it_refused(outcomes):
    _, counts = outcomes
    # per command: the unsigned client's command and heartbeats, the wrong key's command
    # and heartbeat, one replayed frame
    assert counts["replay"] == len(COMMANDS)
    assert counts["bad_signature"] >= len(COMMANDS)
    assert counts["unsigned"] >= len(COMMANDS)
    assert counts["unsigned_accepted"] == 0


# --- command line errors ---------------------------------------------------------------------
def test_sitl_signing_flags_are_checked(tmp_path, capsys):
    from mortar.cli import main

    mission = str(Path(__file__).resolve().parent.parent / "configs" / "missions"
                  / "paper_mission1.yaml")
    bad = tmp_path / "bad.key"
    bad.write_text("not a key\n")
    assert main(["sitl", mission, "--signing", "required", "--signing-key", str(bad),
                 "--duration", "0"]) == 1
    assert "signing: key file" in capsys.readouterr().err
    assert main(["sitl", mission, "--signing-key", str(bad), "--duration", "0"]) == 1
    assert "needs --signing required or permissive" in capsys.readouterr().err


def test_provision_names_a_vehicle_that_does_not_answer(tmp_path, capsys):
    from mortar.cli import main
    from sitl_mock.link import unused_udp_port

    agents = tmp_path / "agents"
    agents.mkdir()
    text = (Path(__file__).resolve().parent.parent / "configs" / "agents" / "uav1.yaml").read_text()
    text = text.replace("udpout://127.0.0.1:14541", f"udpout://127.0.0.1:{unused_udp_port()}")
    (agents / "uav1.yaml").write_text(text + "signing:\n  key_file: uav1.key\n")
    assert main(["keys", "provision", "--agents", str(agents)]) == 1
    assert "uav1.key not found" in capsys.readouterr().err
    assert main(["keys", "new", "--agents", str(agents)]) == 0
    assert main(["keys", "provision", "--agents", str(agents), "--timeout", "1"]) == 1
    assert "error: uav1: no heartbeat from system 1" in capsys.readouterr().err


def test_the_mock_accepts_unsigned_radio_status_only():
    from sitl_mock.signing import VehicleSigning

    key = os.urandom(32)
    vmav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    vehicle = VehicleSigning("required", key, vmav)
    gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    rx = mavlink.MAVLink(None)
    radio = rx.parse_buffer(gcs.radio_status_encode(1, 1, 1, 1, 1, 0, 0).pack(gcs))[0]
    arm = rx.parse_buffer(gcs.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(gcs))[0]
    assert vehicle.accept(radio) and not vehicle.accept(arm)
    assert vehicle.counts["unsigned_accepted"] == 1 and vehicle.counts["unsigned"] == 1
    loose = VehicleSigning("permissive", key, vmav)
    assert loose.accept(arm) and loose.counts["unsigned_accepted"] == 1
    keyless = VehicleSigning("required", None, vmav)       # not provisioned: accepts all
    assert keyless.accept(arm) and not keyless.active


def test_a_signed_link_to_an_unsigned_vehicle_says_why_it_hears_nothing(mission1):
    from executive.clock import WallClock
    from mavlink_iface.link import Link, LinkError
    from sitl_mock import Simulation

    with Simulation.from_mission(mission1, speedup=5.0,
                                 ports={a.id: 0 for a in mission1.agents}) as sim:
        c = next(c for c in sim.connections() if c.agent == "uav1")
        link = Link("uav1", c.url, c.system_id, WallClock(),
                    signing=LinkSigning(os.urandom(32), required=True))
        with pytest.raises(LinkError, match=r"signing refused \d+ unsigned message"):
            link.connect(2.0)
        link.close()
        assert link.signing.counts["unsigned"] > 0 and link.received == 0
