"""One process per robot over Zenoh on loopback: `mortar agent --plan-only` processes plan
paper_mission2 into the in-process plan; a killed agent is seen at once, a frozen one by
the transport lease, a restarted one as a new participant; TLS with user/password works
and keeps out peers without the right certificate or password."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import AGENTS, MISSIONS, ROOT

zenoh = pytest.importorskip("zenoh")

from transport.liveness import Liveness  # noqa: E402
from transport.zenoh_transport import ZenohSettings, open_session, unused_tcp_port  # noqa: E402

PYTHON = sys.executable


def mortar(*args: str, **kw) -> subprocess.Popen:
    return subprocess.Popen([PYTHON, "-m", "mortar", *args], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **kw)


def agent_args(mission: Path, agent: str, ports: dict[str, int], out: Path, scheme="tcp",
               extra=()) -> list[str]:
    order = sorted(ports)
    k = order.index(agent)
    args = ["agent", str(mission), "--agent", str(AGENTS / f"{agent}.yaml"), "--plan-only",
            "-o", str(out), "--listen", f"{scheme}/127.0.0.1:{ports[agent]}", *extra]
    for peer in order[:k]:
        args += ["--connect", f"{scheme}/127.0.0.1:{ports[peer]}"]
    return args


def run_team(mission: Path, team: list[str], out: Path, scheme="tcp", extra=()):
    ports = {a: unused_tcp_port() for a in team}
    procs = {a: mortar(*agent_args(mission, a, ports, out, scheme, extra)) for a in team}
    results = {}
    try:
        for a, p in procs.items():
            stdout, stderr = p.communicate(timeout=50)
            results[a] = (p.returncode, stdout, stderr)
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
                p.wait()
    return results


def plan_in_process(mission: Path, out: Path) -> dict:
    """The same mission planned in one process, under the default model (the agents')."""
    subprocess.run([PYTHON, "-m", "mortar", "plan", str(mission), "-o", str(out)], cwd=ROOT,
                   check=True, capture_output=True)
    return json.loads(out.read_text())


def same_plan(a: dict, b: dict) -> None:
    assert a["agents"] == b["agents"]
    assert a["bricks"] == b["bricks"]
    for key in ("quality", "makespan_s", "cost", "objective"):
        assert a["metrics"][key] == b["metrics"][key]


def test_four_processes_plan_paper_mission2_like_one(tmp_path):
    mission = MISSIONS / "paper_mission2.yaml"
    out = tmp_path / "schedules"
    results = run_team(mission, ["uav1", "uav2", "uav3", "ugv1"], out)
    for a, (code, stdout, stderr) in results.items():
        assert code == 0, f"{a}: {stderr}"
        assert f"{a}: planned" in stdout
    assert sorted(p.name for p in out.glob("*.json")) == [
        "uav1.json", "uav2.json", "uav3.json", "ugv1.json"]
    plan = tmp_path / "plan.json"
    done = subprocess.run([PYTHON, "-m", "mortar", "plan-assemble", str(mission), str(out),
                           "-o", str(plan)], cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    check = subprocess.run([PYTHON, "-m", "mortar", "check", str(mission), str(plan)], cwd=ROOT,
                           capture_output=True, text=True)
    assert check.returncode == 0 and check.stdout.startswith("ok:"), check.stdout
    distributed = json.loads(plan.read_text())
    same_plan(distributed, plan_in_process(mission, tmp_path / "local.json"))
    assert distributed["solver"]["transport"] == "zenoh"
    assert distributed["solver"]["processes"] == 4


def test_plan_assemble_refuses_an_incomplete_team(tmp_path):
    mission = MISSIONS / "paper_mission1.yaml"
    out = tmp_path / "schedules"
    results = run_team(mission, ["uav1", "uav2", "ugv1"], out)
    assert all(code == 0 for code, _o, _e in results.values())
    (out / "uav2.json").unlink()
    (out / "junk.json").write_text("{not json")
    done = subprocess.run([PYTHON, "-m", "mortar", "plan-assemble", str(mission), str(out),
                           "-o", str(tmp_path / "plan.json")], cwd=ROOT, capture_output=True,
                          text=True)
    assert done.returncode == 1 and "Traceback" not in done.stderr
    assert "junk.json: not JSON" in done.stderr
    (out / "junk.json").unlink()
    done = subprocess.run([PYTHON, "-m", "mortar", "plan-assemble", str(mission), str(out),
                           "-o", str(tmp_path / "plan.json")], cwd=ROOT, capture_output=True,
                          text=True)
    assert done.returncode == 1 and "no schedule from uav2" in done.stderr
    assert not (tmp_path / "plan.json").exists()


def test_agent_cli_refuses_bad_input(tmp_path):
    mission = MISSIONS / "paper_mission1.yaml"
    p = mortar("agent", str(mission), "--agent", str(AGENTS / "uav3.yaml"), "--plan-only",
               "--retry-s", "0", "--mission-id", "a/b")
    _out, err = p.communicate(timeout=30)
    assert p.returncode == 1 and "Traceback" not in err
    assert "uav3 is not in the team of paper_mission1" in err
    assert "--retry-s: must be positive" in err
    assert "--plan-only needs an output directory" in err
    assert "mission id 'a/b' cannot name a Zenoh key" in err


# ---------------------------------------------------------------- liveness
def waiting_agent(port: int, out: Path) -> subprocess.Popen:
    """uav1 of paper_mission1 alone: its token is up while it waits for its team."""
    return mortar("agent", str(MISSIONS / "paper_mission1.yaml"), "--agent",
                  str(AGENTS / "uav1.yaml"), "--plan-only", "-o", str(out), "--join-s", "40",
                  "--listen", f"tcp/127.0.0.1:{port}")


class Monitor:
    def __init__(self, port: int, mission="paper_mission1", scheme="tcp", config=None):
        self.session = open_session(ZenohSettings(config, connect=(f"{scheme}/127.0.0.1:{port}",)))
        self.live = Liveness(self.session, mission, None, "monitor")

    def wait_event(self, kind: str, agent: str, start: int, timeout: float):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for e in self.live.events(start):
                if e.kind == kind and e.agent == agent:
                    return e
            time.sleep(0.005)
        return None

    def close(self):
        self.live.close()
        self.session.close()


def test_kill_9_is_seen_at_once_and_a_restart_is_a_new_participant(tmp_path):
    port = unused_tcp_port()
    proc = waiting_agent(port, tmp_path)
    monitor = Monitor(port)
    try:
        joined = monitor.wait_event("join", "uav1", 0, 20)
        assert joined is not None, "no token from uav1"
        n = len(monitor.live.events())
        killed = time.monotonic()
        proc.send_signal(signal.SIGKILL)
        left = monitor.wait_event("leave", "uav1", n, 5)
        assert left is not None and left.session == joined.session
        assert left.mono_time - killed < 0.5                       # loopback: TCP reset
        proc.wait()
        n = len(monitor.live.events())
        proc = waiting_agent(port, tmp_path)                      # the same robot comes back
        again = monitor.wait_event("join", "uav1", n, 20)
        assert again is not None and again.session != joined.session
    finally:
        proc.kill()
        proc.wait()
        monitor.close()


@pytest.mark.skipif(not hasattr(signal, "SIGSTOP"), reason="needs SIGSTOP")
def test_a_frozen_peer_is_seen_within_the_lease(tmp_path):
    """SIGSTOP: the process keeps its TCP connection but says nothing (a dead radio)."""
    port = unused_tcp_port()
    proc = waiting_agent(port, tmp_path)
    monitor = Monitor(port)
    try:
        assert monitor.wait_event("join", "uav1", 0, 20) is not None
        n = len(monitor.live.events())
        stopped = time.monotonic()
        proc.send_signal(signal.SIGSTOP)
        left = monitor.wait_event("leave", "uav1", n, 8)
        assert left is not None, "a frozen peer was never noticed"
        took = left.mono_time - stopped
        assert 0.3 < took < 3.0                                    # by the 1 s lease, not a reset
    finally:
        proc.send_signal(signal.SIGCONT)
        proc.kill()
        proc.wait()
        monitor.close()


# ---------------------------------------------------------------- TLS and user/password
def make_certificates(directory: Path) -> tuple[Path, Path, Path]:
    """A test CA and a certificate for 127.0.0.1 signed by it (cryptography, else openssl)."""
    ca, cert, key = directory / "ca.pem", directory / "peer.pem", directory / "peer.key"
    try:
        _with_cryptography(ca, cert, key)
        return ca, cert, key
    except ImportError:
        pass
    if not shutil.which("openssl"):
        pytest.skip("neither the cryptography package nor openssl is available to make a "
                    "test certificate")
    run = lambda *a: subprocess.run(["openssl", *a], check=True, capture_output=True, cwd=directory)  # noqa: E731
    run("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", "ca.key", "-out", "ca.pem",
        "-days", "1", "-subj", "/CN=mortar test CA")
    run("req", "-newkey", "rsa:2048", "-nodes", "-keyout", "peer.key", "-out", "peer.csr",
        "-subj", "/CN=localhost")
    (directory / "san.cnf").write_text("subjectAltName=IP:127.0.0.1,DNS:localhost\n")
    run("x509", "-req", "-in", "peer.csr", "-CA", "ca.pem", "-CAkey", "ca.key",
        "-CAcreateserial", "-out", "peer.pem", "-days", "1", "-extfile", "san.cnf")
    return ca, cert, key


def _with_cryptography(ca_path: Path, cert_path: Path, key_path: Path) -> None:
    import datetime
    import ipaddress

    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import NameOID

    now = datetime.datetime.now(datetime.timezone.utc)
    ca_key, key = ec.generate_private_key(ec.SECP256R1()), ec.generate_private_key(ec.SECP256R1())
    ca_name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "mortar test CA")])
    ca = (x509.CertificateBuilder().subject_name(ca_name).issuer_name(ca_name)
          .public_key(ca_key.public_key()).serial_number(x509.random_serial_number())
          .not_valid_before(now).not_valid_after(now + datetime.timedelta(days=1))
          .add_extension(x509.BasicConstraints(ca=True, path_length=None), critical=True)
          .sign(ca_key, hashes.SHA256()))
    cert = (x509.CertificateBuilder()
            .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "localhost")]))
            .issuer_name(ca_name).public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(now).not_valid_after(now + datetime.timedelta(days=1))
            .add_extension(x509.SubjectAlternativeName(
                [x509.DNSName("localhost"), x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]),
                critical=False)
            .sign(ca_key, hashes.SHA256()))
    pem = serialization.Encoding.PEM
    ca_path.write_bytes(ca.public_bytes(pem))
    cert_path.write_bytes(cert.public_bytes(pem))
    key_path.write_bytes(key.private_bytes(pem, serialization.PrivateFormat.PKCS8,
                                           serialization.NoEncryption()))


def secure_config(directory: Path, user: str, password: str) -> Path:
    ca, cert, key = (directory / n for n in ("ca.pem", "peer.pem", "peer.key"))
    (directory / "users.txt").write_text("uav1:s3cret-1\nuav2:s3cret-2\nugv1:s3cret-3\n"
                                         "monitor:s3cret-m\n")
    path = directory / f"zenoh-{user}-{password}.json5"
    path.write_text(f"""{{
  // mortar test: TLS on loopback, and user/password authentication
  mode: "peer",
  scouting: {{ multicast: {{ enabled: false }} }},
  transport: {{
    link: {{
      tx: {{ lease: 1000 }},
      tls: {{
        root_ca_certificate: "{ca}",
        listen_certificate: "{cert}",
        listen_private_key: "{key}",
      }},
    }},
    auth: {{
      usrpwd: {{ user: "{user}", password: "{password}",
                dictionary_file: "{directory / 'users.txt'}" }},
    }},
  }},
}}
""")
    return path


def test_tls_with_user_password_on_loopback(tmp_path):
    make_certificates(tmp_path)
    mission = MISSIONS / "paper_mission1.yaml"
    team = ["uav1", "uav2", "ugv1"]
    ports = {a: unused_tcp_port() for a in team}
    passwords = dict(zip(team, ("s3cret-1", "s3cret-2", "s3cret-3")))

    def start(a):
        return mortar(*agent_args(mission, a, ports, tmp_path / "out", "tls",
                                  ("--zenoh", str(secure_config(tmp_path, a, passwords[a])),
                                   "--join-s", "40")))
    procs = {"uav1": start("uav1")}                 # waits for its team, token up
    outsiders = []
    try:
        # a peer without TLS, and one with TLS and a wrong password, see nobody
        for config in (None, secure_config(tmp_path, "monitor", "wrong")):
            m = Monitor(ports["uav1"], scheme="tls" if config else "tcp",
                        config=str(config) if config else None)
            outsiders.append(m)
        good = Monitor(ports["uav1"], scheme="tls",
                       config=str(secure_config(tmp_path, "monitor", "s3cret-m")))
        outsiders.append(good)
        assert good.wait_event("join", "uav1", 0, 20) is not None
        procs.update({a: start(a) for a in team[1:]})
        results = {a: p.communicate(timeout=50) + (p.returncode,) for a, p in procs.items()}
        for a, (_out, err, code) in results.items():
            assert code == 0, f"{a}: {err}"
        for m in outsiders[:2]:
            assert m.live.events() == []
            assert list(m.session.info.peers_zid()) == []
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
                p.wait()
        for m in outsiders:
            m.close()
    plan = tmp_path / "plan.json"
    done = subprocess.run([PYTHON, "-m", "mortar", "plan-assemble", str(mission),
                           str(tmp_path / "out"), "-o", str(plan)], cwd=ROOT, capture_output=True,
                          text=True)
    assert done.returncode == 0, done.stderr
    same_plan(json.loads(plan.read_text()), plan_in_process(mission, tmp_path / "local.json"))


# ---------------------------------------------------------------- flying, one process each
def test_demo_distributed_builds_paper_mission1(tmp_path):
    """Three agent processes plan over Zenoh and fly their own schedules against the mock
    (the joint orange brick included): one log, one summary, the wall right, each process's
    CPU reported."""
    out = tmp_path / "demo"
    p = mortar("demo", str(MISSIONS / "paper_mission1.yaml"), "--distributed", "-o", str(out),
               "--speedup", "3", "--quiet")
    stdout, stderr = p.communicate(timeout=600)
    assert p.returncode == 0, stdout[-3000:] + stderr[-2000:]
    assert "demo OK: the wall is right" in stdout and "bricks placed: 11/11" in stdout
    for a in ("uav1", "uav2", "ugv1"):
        assert f"process {a}: exit 0, CPU " in stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ok"] and summary["wall"]["ok"]
    # the zone plan, flown across processes: 1.131 measured at 3x, 2026-12-16 (1.07 in
    # process; the claims' one total order makes a vehicle that is ready first wait for an
    # earlier claim, docs/distributed.md)
    assert 0.9 <= summary["executed_makespan_ratio"] <= 1.2
    procs = summary["processes"]
    assert set(procs) == {"uav1", "uav2", "ugv1"}
    assert all(v["exit"] == 0 and v["cpu_s"] > 0 for v in procs.values())
    records = [json.loads(line) for line in (out / "execution.jsonl").read_text().splitlines()]
    assert {r["agent"] for r in records} >= {"uav1", "uav2"}
    assert [r["t"] for r in records] == sorted(r["t"] for r in records)
    joint = [r for r in records if r["event"] == "grab" and r["detail"] == "B1.3"]
    assert {r["agent"] for r in joint} == {"uav1", "uav2"}     # the joint carry, two processes
    plan = json.loads((out / "plan.json").read_text())
    assert plan["solver"]["transport"] == "zenoh" and plan["solver"]["processes"] == 3
    assert plan["solver"]["model"] == "zones"


def test_survivors_replan_when_a_uav_agent_is_killed(tmp_path):
    """kill -9 of uav2's agent mid-flight: the survivors see its token go within 3 s,
    agree on one state, re-plan over Zenoh and build all that is left within their reach;
    the demo says the wall is the best the loss allowed (exit 3)."""
    from executive.distributed_demo import run_demo_distributed
    from sitl_mock.realism import Realism

    out = tmp_path / "kill"
    lines: list[str] = []
    code = run_demo_distributed(str(MISSIONS / "paper_mission1.yaml"), out, 3.0, None, False,
                                lines.append, Realism(), None, ("uav2", 30.0))
    text = "\n".join(lines)
    assert code in (0, 3), text[-4000:]
    summary = json.loads((out / "summary.json").read_text())
    procs = summary["processes"]
    assert procs["uav2"]["exit"] == -9 and procs["uav2"]["killed_unix"]
    for a in ("uav1", "ugv1"):
        assert procs[a]["exit"] == 0, text[-3000:]
        seen = [x for x in procs[a]["lost_seen"] if x["agent"] == "uav2"]
        assert seen and 0 <= seen[0]["seen_unix"] - procs["uav2"]["killed_unix"] <= 3.0
    assert summary["out"] == {"uav2": "lost: its liveliness token went away"}
    (rp,) = summary["replans"]
    assert rp["version"] == 2 and not rp["error"] and "uav2 lost" in rp["reason"]
    wall = summary["wall"]
    placed = [s["id"] for s in wall["slots"] if s["placed"]]
    assert len(placed) == rp["placed"] + rp["to_build"]       # all the survivors could
    assert not wall["extra"]                                   # nothing placed twice
    assert all(s["error_m"] <= 0.05 for s in wall["slots"] if s["placed"])
    # both survivors built the same new plan
    plans = [json.loads((out / "agents" / a / "plan-2.json").read_text()) for a in ("uav1", "ugv1")]
    assert plans[0]["agents"] == plans[1]["agents"] and plans[0]["bricks"] == plans[1]["bricks"]


def test_survivors_replan_when_a_uav_agent_fails(tmp_path):
    """uav1's grabs all miss: after its retries it fails and comes to its own safe state;
    the survivors take it out of the team (as for a lost one), re-plan over Zenoh and
    build what they still can — a peer's failure no longer stops everyone.  Its first
    brick is the joint orange B1.3 with uav2: uav2, whose end held, is not failed with it
    (it lets go, hovers and re-plans as a survivor)."""
    from executive.distributed_demo import run_demo_distributed
    from sitl_mock import Faults
    from sitl_mock.realism import Realism

    out = tmp_path / "fail"
    lines: list[str] = []
    code = run_demo_distributed(str(MISSIONS / "paper_mission1.yaml"), out, 3.0, None, False,
                                lines.append, Realism(), Faults(grab_misses={"uav1": 20}))
    text = "\n".join(lines)
    assert code in (0, 3), text[-4000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["out"]["uav1"].startswith("failed: "), summary["out"]
    assert "grasp" in summary["out"]["uav1"] or "grab" in summary["out"]["uav1"]
    rp = summary["replans"][0]
    assert not rp["error"] and "uav1 failed" in rp["reason"]
    for a in ("uav2", "ugv1"):
        assert summary["processes"][a]["exit"] == 0, text[-3000:]
    wall = summary["wall"]
    placed = [s["id"] for s in wall["slots"] if s["placed"]]
    assert len(placed) == rp["placed"] + rp["to_build"]       # all the survivors could
    assert not wall["extra"] and not wall["collisions"]
    records = [json.loads(line) for line in (out / "execution.jsonl").read_text().splitlines()]
    assert any(r["agent"] == "uav2" and r["event"] == "recovery" and "partner" in r["detail"]
               for r in records)


def test_flying_agent_and_distributed_demo_refuse_bad_input(tmp_path):
    mission = MISSIONS / "paper_mission1.yaml"
    p = mortar("agent", str(mission), "--agent", str(AGENTS / "uav1.yaml"), "--clock-rate", "0",
               "--lease-ms", "-5", "-o", str(tmp_path))
    _out, err = p.communicate(timeout=30)
    assert p.returncode == 1 and "Traceback" not in err
    assert "--clock-rate: must be positive, got 0" in err and "--lease-ms: must be positive" in err
    assert not list(tmp_path.iterdir())                      # nothing half-written
    p = mortar("demo", "--distributed", "--model", "zones", "-o", str(tmp_path / "d"))
    out, err = p.communicate(timeout=30)
    assert p.returncode == 2 and "--model not available with --distributed" in err
