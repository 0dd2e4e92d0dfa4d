"""`mortar sitl`: prints where to connect, serves the vehicles, stops cleanly on SIGINT/SIGTERM
or after --duration, and writes the wall report."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

from sitl_mock.cli import faults_from_args, register
from sitl_mock.client import Client

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MISSION = os.path.join(ROOT, "configs", "missions", "paper_mission2.yaml")


def _bricks() -> int:
    from planner.mission import load_mission
    from planner.wall import wall_bricks
    return len(wall_bricks(load_mission(MISSION)))


N_BRICKS = _bricks()


def start(*extra):
    return subprocess.Popen([sys.executable, "-m", "mortar.cli", "sitl", MISSION, "--speedup", "10",
                             "--port-offset", "1400", *extra], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def read_connections(proc, n):
    lines = [proc.stdout.readline() for _ in range(n + 1)]
    return lines


def test_cli_serves_and_stops_on_signals():
    for sig in (signal.SIGINT, signal.SIGTERM):
        proc = start()
        try:
            lines = read_connections(proc, 4)
            assert "4 vehicles" in lines[0]
            urls = [ln.split("connect: ")[1].strip() for ln in lines[1:]]
            assert urls == [f"udpout://127.0.0.1:{15941 + k}" for k in range(4)]
            with Client(15942, 2) as c:                         # uav2
                hb = c.wait("HEARTBEAT", timeout=5)
                assert hb is not None and hb.autopilot == 12
            proc.send_signal(sig)
            out, err = proc.communicate(timeout=10)
        finally:
            if proc.poll() is None:
                proc.kill()
        assert proc.returncode == 0, err
        assert "stopped at t =" in out and f"0/{N_BRICKS} bricks placed" in out


def test_cli_duration_report_and_flavour(tmp_path):
    report = tmp_path / "report.json"
    proc = start("--duration", "5", "--flavour", "ardupilot", "--report", str(report),
                 "--packet-loss", "0.1", "--die", "uav1:3")
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    assert "ardupilot" in out
    data = json.loads(report.read_text())
    assert len(data["missing"]) == N_BRICKS and data["ok"] is False


def test_fault_flags_override_the_file(tmp_path):
    import argparse
    p = tmp_path / "f.yaml"
    p.write_text("packet_loss: 0.2\ndie: {uav1: 10}\noutages: [[1, 2]]\n")
    parser = argparse.ArgumentParser()
    register(parser.add_subparsers())
    args = parser.parse_args(["sitl", "m.yaml", "--faults", str(p), "--packet-loss", "0.05",
                              "--die", "uav2:20", "--outage", "5:6", "--low-battery", "ugv1:15",
                              "--drop-command-ack", "2"])
    f = faults_from_args(args)
    assert f.packet_loss == 0.05 and f.die == {"uav1": 10.0, "uav2": 20.0}
    assert f.outages == [(1.0, 2.0), (5.0, 6.0)] and f.low_battery == {"ugv1": 15.0}
    assert f.drop_command_ack == 2
