"""The web view's server: page and static files served, loopback by default, the SSE stream
delivers updates as records come and at the end, replay of a run directory at any time,
clear errors for bad addresses and bad run directories."""

from __future__ import annotations

import http.client
import json
import socket
import threading
import time

import pytest

from executive.log import ExecLog, Record
from executive.view.live import LiveView
from executive.view.replay import ReplaySource
from executive.view.server import ViewServer, parse_address, static_file
from executive.view.state import scene_of_mission
from planner.fields import InputError


@pytest.fixture(scope="module")
def mission():
    from mortar.paths import DEFAULT_MISSION
    from planner.mission import load_mission
    return load_mission(DEFAULT_MISSION)


@pytest.fixture(scope="module")
def plan(mission):
    from planner.solvers import plan_mission
    return plan_mission(mission, "gpgp")[0]


@pytest.fixture
def view(mission, plan):
    v = LiveView(scene_of_mission(mission), port=0)
    v.set_plan(plan)
    v.start()
    yield v
    v.close()


def get(url_or_view, path: str) -> tuple[int, str, bytes]:
    host, port = url_or_view.server.server_address[:2]
    c = http.client.HTTPConnection(host, port, timeout=5)
    c.request("GET", path)
    r = c.getresponse()
    body = r.read()
    c.close()
    return r.status, r.getheader("Content-Type"), body


class SSE:
    """A plain server-sent-event reader on its own thread."""

    def __init__(self, view):
        host, port = view.server.server_address[:2]
        self.conn = http.client.HTTPConnection(host, port, timeout=10)
        self.conn.request("GET", "/events")
        self.resp = self.conn.getresponse()
        assert self.resp.status == 200
        assert self.resp.getheader("Content-Type") == "text/event-stream"
        self.states: list[dict] = []
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self):
        try:
            while True:
                line = self.resp.readline()
                if not line:
                    return
                if line.startswith(b"data: "):
                    self.states.append(json.loads(line[6:]))
        except (OSError, ValueError):
            return

    def wait_for(self, pred, timeout=5.0) -> dict:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for s in list(self.states):
                if pred(s):
                    return s
            time.sleep(0.02)
        raise AssertionError(f"no state matching within {timeout} s "
                             f"({len(self.states)} received)")

    def close(self):
        self.conn.close()


def test_address_parsing():
    assert parse_address("8080") == ("127.0.0.1", 8080)
    assert parse_address("0") == ("127.0.0.1", 0)
    assert parse_address("0.0.0.0:9000") == ("0.0.0.0", 9000)
    assert parse_address(":9000") == ("127.0.0.1", 9000)
    assert parse_address("[::1]:9000") == ("::1", 9000)
    for bad in ("x", "70000", "host:", "-1"):
        with pytest.raises(InputError) as e:
            parse_address(bad)
        assert "--view" in str(e.value.problems[0]) and bad in str(e.value.problems[0])


def test_binds_loopback_by_default_and_serves_the_page_and_static_files(view):
    assert view.server.server_address[0] == "127.0.0.1"
    assert view.url.startswith("http://127.0.0.1:")
    status, kind, body = get(view, "/")
    assert status == 200 and kind.startswith("text/html")
    html = body.decode()
    for needle in ('id="map"', 'id="wall"', 'id="gantt"', 'id="events"', 'id="verdict"',
                   'src="app.js"', 'href="style.css"'):
        assert needle in html, needle
    assert "http://" not in html and "https://" not in html      # no CDN, nothing remote
    status, kind, body = get(view, "/app.js")
    assert status == 200 and "javascript" in kind and b"EventSource" in body
    assert b"https://" not in body
    status, kind, body = get(view, "/style.css")
    assert status == 200 and kind.startswith("text/css") and body == static_file("style.css")
    assert get(view, "/nothing")[0] == 404
    status, _, body = get(view, "/meta")
    assert status == 200 and json.loads(body)["mode"] == "live"
    assert get(view, "/state?t=abc")[0] == 400


def test_a_port_in_use_is_a_clear_error(mission):
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen(1)
    port = s.getsockname()[1]
    try:
        with pytest.raises(InputError) as e:
            LiveView(scene_of_mission(mission), port=port)
        assert f"127.0.0.1:{port}" in str(e.value.problems[0])
    finally:
        s.close()


def test_the_event_stream_delivers_records_as_they_come_and_the_end(view, plan):
    sse = SSE(view)
    try:
        first = sse.wait_for(lambda s: s["plans"])
        assert first["mode"] == "live" and not first["ended"]
        assert len(first["plans"][0]["bars"]) == len(plan.actions())
        a = next(x for x in plan.actions() if x.action == "PD")
        view.on_record(Record(12.0, a.agent, a.id, "start", (0.0, 0.0, 1.0)))
        got = sse.wait_for(lambda s: any(e["id"] == a.id for e in s["executed"]), timeout=2.0)
        assert got["t"] == 12.0
        assert next(x for x in got["slots"] if x["id"] == a.brick)["state"] == "in_progress"
        view.on_record(Record(20.0, a.agent, a.id, "done", (0.0, 0.0, 1.0)))
        got = sse.wait_for(lambda s: s["slot_counts"]["placed"] == 1, timeout=2.0)
        view.finish({"bricks_placed": [a.brick], "bricks_planned": len(plan.bricks),
                     "ok": False, "failure": "stopped by the test"})
        end = sse.wait_for(lambda s: s["ended"], timeout=2.0)
        assert not end["verdict"]["ok"] and "stopped by the test" in end["verdict"]["text"]
        # a client that comes after the end gets the final state at once
        late = SSE(view)
        try:
            assert late.wait_for(lambda s: True, timeout=2.0)["ended"]
        finally:
            late.close()
        # and /state says the same
        assert json.loads(get(view, "/state")[2])["verdict"] == end["verdict"]
    finally:
        sse.close()
    assert view.updates >= 3


def test_the_executive_thread_only_queues(mission, plan):
    """on_record (called on the setpoint thread) neither folds nor encodes: the view's own
    thread does, on its next update."""
    v = LiveView(scene_of_mission(mission), port=0)       # not started: no view thread
    try:
        a = plan.actions()[0]
        v.on_record(Record(3.0, a.agent, a.id, "start", None))
        assert v.hub.version == 0 and v.state.t == 0.0 and not v.state.executed
        v._update()
        assert v.hub.version == 1 and v.state.t == 3.0 and a.id in v.state.executed
        assert json.loads(v.hub.data)["executed"][0]["id"] == a.id
    finally:
        v.server.server_close()


def write_run(tmp_path, plan, mission, n_bricks=3, summary=True):
    from planner.plan import write_plan

    d = tmp_path / "run"
    d.mkdir()
    write_plan(plan, d / "plan.json")
    log = ExecLog(d / "execution.jsonl")
    order = [s["id"] for s in scene_of_mission(mission)["wall"]["slots"]][:n_bricks]
    t = 0.0
    for b in order:
        for a in sorted((x for x in plan.actions() if x.brick == b),
                        key=lambda x: ("GP", "PU", "GW", "PD").index(x.action)):
            log.add(t, a.agent, a.id, "start", (1.0, 1.0, 1.0))
            t += 4.0
            log.add(t, a.agent, a.id, "done", (2.0, 1.0, 1.0))
    log.close()
    if summary:
        (d / "summary.json").write_text(json.dumps({
            "bricks_placed": order, "bricks_planned": len(plan.bricks), "ok": False,
            "failure": "", "wall": {"ok": False, "missing": [], "dropped": [],
                                    "slots": [{"id": b, "placed": b in order, "error_m": 0.0}
                                              for b in plan.bricks]}}))
    return d, order, t


def test_replay_serves_the_run_at_any_time(tmp_path, plan, mission):
    d, order, t_end = write_run(tmp_path, plan, mission)
    src = ReplaySource(d)
    server = ViewServer(src).start()
    try:
        meta = json.loads(get(src_view(server), "/meta")[2])
        assert meta["mode"] == "replay" and meta["t_end"] == pytest.approx(t_end)
        counts = []
        for t in (0.0, 16.5, 32.5, t_end):
            st = json.loads(get(src_view(server), f"/state?t={t}")[2])
            counts.append(st["slot_counts"]["placed"])
            assert st["mode"] == "replay"
        assert counts == [0, 1, 2, 3]
        final = json.loads(get(src_view(server), "/state")[2])
        assert final["ended"] and final["slot_counts"]["placed"] == len(order)
        assert final["slot_counts"]["missing"] == len(plan.bricks) - len(order)
        assert "NOT right" in final["verdict"]["text"]
    finally:
        server.stop()


def src_view(server):
    class V:
        pass
    v = V()
    v.server = server
    return v


def test_replay_refuses_what_is_not_a_run_directory(tmp_path, plan, mission, capsys):
    from mortar.cli import main

    assert main(["view", str(tmp_path / "nope"), "--view", "0"]) == 1
    assert "not a directory" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert main(["view", str(tmp_path / "empty"), "--view", "0"]) == 1
    assert "no execution.jsonl" in capsys.readouterr().err
    d, _, _ = write_run(tmp_path, plan, mission, summary=False)
    with open(d / "execution.jsonl", "a") as f:
        f.write('{"t": 1.0, "agent": "uav1"\n')
    assert main(["view", str(d), "--view", "0"]) == 1
    err = capsys.readouterr().err
    assert "execution.jsonl: line" in err and "not an execution-log record" in err
    assert "Traceback" not in err


def test_mortar_view_serves_then_stops_after_the_linger(tmp_path, plan, mission, capsys):
    from mortar.cli import main

    d, _, _ = write_run(tmp_path, plan, mission)
    t0 = time.monotonic()
    assert main(["view", str(d), "--view", "127.0.0.1:0", "--view-linger", "0.3"]) == 0
    assert time.monotonic() - t0 < 10
    out = capsys.readouterr().out
    assert "view: http://127.0.0.1:" in out and "replay of" in out


def test_demo_refuses_a_bad_view_address_before_anything_runs(tmp_path, capsys):
    from mortar.cli import main

    out = tmp_path / "demo"
    assert main(["demo", "-o", str(out), "--view", "nohost:port"]) == 1
    assert "--view" in capsys.readouterr().err
    assert not out.exists()


def test_mortar_run_with_a_view_shows_why_it_did_not_start(tmp_path, plan, monkeypatch,
                                                            capsys):
    """`mortar run --view`: the view gets the plan and, when preflight refuses, says why;
    then the command lingers (here: the state is read at that moment) and exits 2."""
    from mortar.cli import main
    from mortar.paths import AGENTS
    from planner.plan import write_plan

    agents = tmp_path / "agents"
    agents.mkdir()
    for src in sorted(AGENTS.glob("*.yaml")):              # vehicles nobody answers for
        text = src.read_text().replace("127.0.0.1:1454", "127.0.0.1:1") \
            .replace("  connect_s: 10.0", "  connect_s: 0.5")
        (agents / src.name).write_text(text)
    write_plan(plan, tmp_path / "plan.json")
    seen = {}

    def linger(self, seconds, say=print):
        seen["state"] = json.loads(self.hub.data)
        seen["seconds"] = seconds
    monkeypatch.setattr(LiveView, "linger", linger)
    code = main(["run", str(tmp_path / "plan.json"), "--agents", str(agents), "-o",
                 str(tmp_path / "out"), "--quiet", "--view", "127.0.0.1:0",
                 "--view-linger", "7"])
    assert code == 2
    st = seen["state"]
    assert seen["seconds"] == 7.0
    assert st["ended"] and not st["verdict"]["ok"]
    assert st["verdict"]["text"].startswith("not started") and "uav1: heartbeat" in \
        st["verdict"]["text"]
    assert len(st["plans"]) == 1 and len(st["plans"][0]["bars"]) == len(plan.actions())
    assert "view: http://127.0.0.1:" in capsys.readouterr().out
