"""Signing end to end: `mortar keys new` and `mortar keys provision` against a mock whose
vehicles require signing, then `mortar run` flies paper_mission1 with the right keys; a
wrong key is refused before anything arms; SETUP_SIGNING's rules (key change signed with
the current key, not while armed)."""

from __future__ import annotations

import json
import os
import re
import stat
from pathlib import Path

import pytest

from mortar.cli import main
from sitl_mock import Faults, Simulation
from sitl_mock.client import Client
from sitl_mock.signing import SimSigning

ROOT = Path(__file__).resolve().parent.parent
AGENTS = ROOT / "configs" / "agents"
MISSION = ROOT / "configs" / "missions" / "paper_mission1.yaml"
SPEEDUP = 8.0


@pytest.fixture(scope="module")
def mission():
    from planner.mission import load_mission
    return load_mission(MISSION)


@pytest.fixture(scope="module")
def plan_file(mission, tmp_path_factory):
    from planner.plan import write_plan
    from planner.solvers import plan_mission

    path = tmp_path_factory.mktemp("plan") / "plan.json"
    write_plan(plan_mission(mission, "gpgp")[0], path)
    return path


def agent_dir(tmp: Path, sim: Simulation, key_name=lambda a: f"keys/{a}.key") -> Path:
    """The shipped agent configs of the mission's team, pointed at the simulation's ports,
    each with a signing section."""
    d = tmp / "agents"
    d.mkdir(exist_ok=True)
    for c in sim.connections():
        text = (AGENTS / f"{c.agent}.yaml").read_text()
        text = re.sub(r"udpout://127\.0\.0\.1:\d+", c.url, text)
        text += f"signing:\n  key_file: {key_name(c.agent)}\n  required: true\n"
        (d / f"{c.agent}.yaml").write_text(text)
    return d


def make_sim(mission, mode="required", keys=None) -> Simulation:
    return Simulation.from_mission(mission, speedup=SPEEDUP, ports={a.id: 0 for a in mission.agents},
                                   faults=Faults(arm_ready_after_s=0.5),
                                   signing=SimSigning(mode, keys or {}))


def test_keys_new_refuses_to_overwrite(tmp_path, capsys):
    out = tmp_path / "one.key"
    assert main(["keys", "new", "--out", str(out)]) == 0
    first = out.read_bytes()
    assert len(bytes.fromhex(first.decode().strip())) == 32
    assert stat.S_IMODE(out.stat().st_mode) == 0o600
    assert main(["keys", "new", "--out", str(out)]) == 1
    assert "exists (use --force" in capsys.readouterr().err
    assert out.read_bytes() == first
    assert main(["keys", "new", "--out", str(out), "--force"]) == 0
    assert out.read_bytes() != first


def test_provision_then_mortar_run_flies_the_wall_signed(mission, plan_file, tmp_path, capsys):
    with make_sim(mission) as sim:
        agents = agent_dir(tmp_path, sim)
        assert main(["keys", "new", "--agents", str(agents)]) == 0
        for c in sim.connections():
            key_file = agents / "keys" / f"{c.agent}.key"
            assert stat.S_IMODE(key_file.stat().st_mode) == 0o600
        assert main(["keys", "provision", "--agents", str(agents)]) == 0
        out = capsys.readouterr().out
        assert out.count("key installed and verified") == len(sim.vehicles), out

        # now an unsigned ground station can neither arm nor switch mode
        v = sim.vehicle("uav1")
        with Client(v.port, v.system_id, source_system=250) as c:
            assert c.wait("HEARTBEAT", timeout=3).get_header().incompat_flags & 1
            assert c.command(400, 1.0, timeout=1.0) is None
            assert c.command(176, 129, 3, 0, timeout=1.0) is None
        assert not v.armed and v.mode_name == "HOLD"

        code = main(["run", str(plan_file), "--agents", str(agents), "--mission", str(MISSION),
                     "--vehicle-clock", "-o", str(tmp_path / "run"), "--quiet"])
        text = capsys.readouterr()
        assert code == 0, text.out + text.err
        report = sim.world_report()
    assert report.ok and not report.missing and not report.dropped
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["ok"] and summary["bricks_placed"] and len(summary["bricks_placed"]) == 11
    for agent, counts in report.signing.items():
        assert counts["signed"] > 100, (agent, counts)       # the whole flight was signed
        assert counts["bad_signature"] == 0 and counts["replay"] == 0, (agent, counts)


def test_a_wrong_key_is_refused_before_anything_arms(mission, plan_file, tmp_path, capsys):
    keys = {a.id: os.urandom(32) for a in mission.agents}
    with make_sim(mission, keys=keys) as sim:
        agents = agent_dir(tmp_path, sim)
        assert main(["keys", "new", "--agents", str(agents)]) == 0      # not the vehicles' keys
        code = main(["run", str(plan_file), "--agents", str(agents), "--mission", str(MISSION),
                     "--vehicle-clock", "-o", str(tmp_path / "run"), "--quiet"])
        text = capsys.readouterr()
        assert code == 2, text.out
        assert "not started" in text.err and "bad signature" in text.err, text.err
        assert not any(v.armed for v in sim.vehicles.values())
        report = sim.world_report()
    assert all(c["bad_signature"] > 0 for c in report.signing.values()), report.signing


def test_a_missing_key_file_is_a_clear_error(mission, plan_file, tmp_path, capsys):
    with make_sim(mission) as sim:
        agents = agent_dir(tmp_path, sim)
        code = main(["run", str(plan_file), "--agents", str(agents), "--mission", str(MISSION),
                     "-o", str(tmp_path / "run"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and "not found (make it with `mortar keys new`)" in err, err


def test_setup_signing_rules(mission):
    old, new = os.urandom(32), os.urandom(32)
    with make_sim(mission, keys={"uav1": old}) as sim:
        v = sim.vehicle("uav1")
        sim.wait_until(0.6)
        with Client(v.port, 1, source_system=250) as plain:
            plain.mav.setup_signing_send(1, 1, list(new), 0)      # unsigned: refused
            assert plain.wait("HEARTBEAT", timeout=2) is not None
        assert v.signing.key == old
        with Client(v.port, 1) as c:
            c.conn.setup_signing(old, allow_unsigned_callback=lambda *_: True, link_id=1)
            assert c.result(400, 1.0, timeout=1.0) == 0             # armed with the old key
            c.mav.setup_signing_send(1, 1, list(new), 0)          # refused while armed
            assert c.wait("STATUSTEXT", lambda m: "refused while armed" in m.text, 2)
            assert v.signing.key == old
            assert c.result(400, 0.0, timeout=1.0) == 0
            c.mav.setup_signing_send(1, 1, list(new), 0)          # signed with the old key
            assert c.wait("STATUSTEXT", lambda m: "key changed" in m.text, 2)
            assert v.signing.key == new
            assert c.command(400, 1.0, timeout=1.0) is None         # the old key is void
        assert not v.armed
