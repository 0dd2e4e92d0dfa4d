"""The web view's state fold (pure): slots, vehicles, Gantt bars, events, the verdict, the
replay at a time; the executor's tick-lateness record and the hooks the view uses."""

from __future__ import annotations

import json
import math

import pytest

from executive.log import ExecLog, Record
from executive.ticks import TickLateness
from executive.view.state import (TRACK_MAX_POINTS, VehicleSnapshot, ViewState, replay,
                                  scene_of_mission, scene_of_plan, verdict)


@pytest.fixture(scope="module")
def mission():
    from mortar.paths import DEFAULT_MISSION
    from planner.mission import load_mission
    return load_mission(DEFAULT_MISSION)


@pytest.fixture(scope="module")
def plan(mission):
    from planner.solvers import plan_mission
    return plan_mission(mission, "gpgp")[0]


def state_of(mission, plan) -> ViewState:
    st = ViewState(scene_of_mission(mission))
    st.add_plan(plan)
    return st


def brick_actions(plan, brick):
    return sorted((a for a in plan.actions() if a.brick == brick),
                  key=lambda a: ("GP", "PU", "GW", "PD").index(a.action))


def slot(st, sid):
    return next(s for s in st.to_dict()["slots"] if s["id"] == sid)


def brick_records(plan, brick, t=0.0, pos=(1.0, 2.0, 3.0)) -> list[Record]:
    """The log of one brick flown: start/done of its four actions, grab and release."""
    out = []
    for a in brick_actions(plan, brick):
        out.append(Record(t, a.agent, a.id, "start", pos))
        if a.action in ("PU", "PD"):
            out.append(Record(t + 1, a.agent, a.id, "grab" if a.action == "PU" else "release",
                              pos, brick))
        t += 5
        out.append(Record(t, a.agent, a.id, "done", pos))
    return out


def fly_brick(st, plan, brick, t=0.0):
    for r in brick_records(plan, brick, t):
        st.apply(r)


def test_the_scene_has_every_slot_pile_and_agent_of_the_mission(mission, plan):
    scene = scene_of_mission(mission)
    assert [s["id"] for s in scene["wall"]["slots"]] == sorted(plan.bricks, key=lambda b: (
        int(b[1:].split(".")[0]), int(b.split(".")[1])))
    assert {p["colour"] for p in scene["piles"]} == set(mission.piles)
    assert set(scene["agents"]) == {a.id for a in mission.agents}
    assert scene["arena"]["x_min"] == mission.arena.x_min
    json.dumps(scene)


def test_a_slot_goes_planned_in_progress_placed_as_its_actions_come(mission, plan):
    st = state_of(mission, plan)
    b = "B1.1"
    assert slot(st, b)["state"] == "planned"
    gp, pu, gw, pd = brick_actions(plan, b)
    st.apply(Record(1.0, gp.agent, gp.id, "start", (0, 0, 0)))
    assert slot(st, b)["state"] == "in_progress"
    st.apply(Record(2.0, gp.agent, gp.id, "done", (0, 0, 0)))
    assert slot(st, b)["state"] == "in_progress"
    st.apply(Record(3.0, pd.agent, pd.id, "start", (0, 0, 0)))
    st.apply(Record(9.0, pd.agent, pd.id, "done", (0, 0, 0)))
    d = st.to_dict()
    assert slot(st, b)["state"] == "placed"
    assert d["slot_counts"]["placed"] == 1 and d["slot_counts"]["planned"] == len(plan.bricks) - 1
    assert d["t"] == 9.0
    # how far behind the plan: the latest finished action's end against its planned end
    assert d["last_delay_s"] == pytest.approx(9.0 - pd.end_s, abs=1e-3)


def test_executed_bars_grow_from_start_to_done(mission, plan):
    st = state_of(mission, plan)
    a = plan.actions()[0]
    st.apply(Record(2.0, a.agent, a.id, "start", None))
    bar = next(e for e in st.to_dict()["executed"] if e["id"] == a.id)
    assert bar["start"] == 2.0 and bar["end"] is None and bar["status"] == "started"
    st.apply(Record(7.5, a.agent, a.id, "done", None))
    bar = next(e for e in st.to_dict()["executed"] if e["id"] == a.id)
    assert bar["end"] == 7.5 and bar["status"] == "done" and bar["action"] == a.action
    planned = st.to_dict()["plans"][0]["bars"]
    assert len(planned) == len(plan.actions())


def test_carried_brick_doing_and_waiting_follow_the_log(mission, plan):
    st = state_of(mission, plan)
    gp, pu, gw, pd = brick_actions(plan, "B1.2")
    agent = gp.agent
    st.apply(Record(0.5, agent, gp.id, "wait", (0, 0, 0), "for uav9/PD/B0"))
    v = next(v for v in st.to_dict()["vehicles"] if v["id"] == agent)
    assert v["waiting"] == "for uav9/PD/B0"
    st.apply(Record(1.0, agent, gp.id, "start", (0, 0, 0)))
    st.apply(Record(2.0, agent, pu.id, "grab", (0, 0, 0), "B1.2"))
    v = next(v for v in st.to_dict()["vehicles"] if v["id"] == agent)
    assert v["carrying"] == "B1.2" and v["doing"] == gp.id and v["waiting"] == ""
    st.apply(Record(3.0, agent, pd.id, "release", (0, 0, 0), "B1.2"))
    v = next(v for v in st.to_dict()["vehicles"] if v["id"] == agent)
    assert v["carrying"] == ""
    events = st.to_dict()["events"]
    assert [e["event"] for e in events] == ["wait"] and events[0]["detail"] == "for uav9/PD/B0"


def test_a_failed_action_marks_its_slot_missing_with_the_reason(mission, plan):
    st = state_of(mission, plan)
    gp = brick_actions(plan, "B2.1")[0]
    st.apply(Record(1.0, gp.agent, gp.id, "start", None))
    st.apply(Record(4.0, gp.agent, gp.id, "failed", None, "link lost (no heartbeat for 3.1 s)"))
    st.apply(Record(4.5, gp.agent, "", "safe_state", None, "hold accepted"))
    s = slot(st, "B2.1")
    assert s["state"] == "missing" and "link lost" in s["why"]
    d = st.to_dict()
    assert [e["event"] for e in d["events"]] == ["failed", "safe_state"]
    v = next(v for v in d["vehicles"] if v["id"] == gp.agent)
    assert "link lost" in v["failed"]


def test_at_the_end_the_world_report_decides_and_the_verdict_names_what_is_missing(mission,
                                                                                    plan):
    st = state_of(mission, plan)
    fly_brick(st, plan, "B1.1")
    fly_brick(st, plan, "B1.2")
    slots = [{"id": s["id"], "placed": s["id"] == "B1.1", "error_m": 0.01}
             for s in st.scene["wall"]["slots"]]
    summary = {"bricks_placed": ["B1.1", "B1.2"], "bricks_planned": len(plan.bricks),
               "ok": False, "failure": "",
               "wall": {"ok": False, "slots": slots, "missing": ["B1.2"], "dropped": ["red#1"]}}
    st.finish(summary)
    d = st.to_dict()
    assert d["ended"]
    assert slot(st, "B1.1")["state"] == "placed"
    # the log said placed, the world says it is not there: the world wins
    assert slot(st, "B1.2")["state"] == "missing"
    assert d["slot_counts"]["placed"] == 1 == sum(1 for s in slots if s["placed"])
    assert not d["verdict"]["ok"]
    assert "missing B1.2" in d["verdict"]["text"] and "dropped red#1" in d["verdict"]["text"]


def test_verdicts():
    ok = verdict({"bricks_placed": ["a", "b"], "bricks_planned": 2, "ok": True,
                  "wall": {"ok": True, "slots": []}})
    assert ok == {"ok": True, "text": "the wall is right: 2/2 bricks placed"}
    no_world = verdict({"bricks_placed": ["a"], "bricks_planned": 1, "ok": True})
    assert no_world["ok"] and "not checked" in no_world["text"]
    failed = verdict({"bricks_placed": [], "bricks_planned": 3, "ok": False,
                      "failure": "uav1/GP/B1: timed out"})
    assert not failed["ok"] and "0/3" in failed["text"] and "timed out" in failed["text"]
    refused = verdict(None, "uav2: heartbeat — never answered")
    assert not refused["ok"] and refused["text"].startswith("not started")


def test_snapshots_move_vehicles_and_tracks_keep_a_bounded_length(mission, plan):
    st = state_of(mission, plan)
    st.apply_snapshot(VehicleSnapshot("uav1", 1.0, (0.0, 0.0, 1.0), 90.0, "OFFBOARD", True,
                                      87.0, True, "in air", "holding", "uav1/GW/B1.1"))
    st.apply_snapshot(VehicleSnapshot("uav1", 1.2, (0.1, 0.0, 1.0), 90.0, "OFFBOARD", True,
                                      87.0, True, "in air", "holding", "uav1/GW/B1.1"))
    v = next(v for v in st.to_dict()["vehicles"] if v["id"] == "uav1")
    assert v["pos"] == [0.1, 0.0, 1.0] and v["mode"] == "OFFBOARD" and v["battery_pct"] == 87.0
    assert v["doing"] == "uav1/GW/B1.1" and v["yaw_deg"] == 90.0
    assert len(v["track"]) == 1                       # 0.1 m is below the track step
    for k in range(3 * TRACK_MAX_POINTS):
        st.apply_snapshot(VehicleSnapshot("uav1", 2.0 + k, (k * 1.0, 0.0, 1.0)))
    v = next(v for v in st.to_dict()["vehicles"] if v["id"] == "uav1")
    assert len(v["track"]) <= TRACK_MAX_POINTS
    assert v["track"][0] == [0.0, 0.0] and v["track"][-1][0] == 3 * TRACK_MAX_POINTS - 1
    st.apply_snapshot(VehicleSnapshot("uav1", 9e3, None, link_ok=False))
    v = next(v for v in st.to_dict()["vehicles"] if v["id"] == "uav1")
    assert v["link_ok"] is False and v["pos"] is not None


def test_a_second_plan_version_is_kept_and_listed_as_a_replan(mission, plan):
    st = state_of(mission, plan)
    st.add_plan(plan, t=42.0, label="after uav2 lost")
    d = st.to_dict()
    assert [p["version"] for p in d["plans"]] == [1, 2] and d["plans"][1]["t"] == 42.0
    assert d["events"][-1]["event"] == "replan"


def test_replay_folds_only_what_happened_up_to_t(mission, plan):
    first = brick_records(plan, "B1.1", 0.0)
    records = first + brick_records(plan, "B1.2", first[-1].t + 10)
    t = first[-1].t
    summary = {"bricks_placed": ["B1.1", "B1.2"], "bricks_planned": len(plan.bricks),
               "ok": False, "failure": "stopped"}
    scene = scene_of_mission(mission)
    mid = replay(scene, [plan], records, t + 1, summary).to_dict()
    assert mid["slot_counts"]["placed"] == 1 and not mid["ended"] and mid["t"] == t + 1
    assert mid["verdict"] is None
    end = replay(scene, [plan], records, None, summary).to_dict()
    assert end["ended"] and end["verdict"]["text"].startswith("run FAILED")
    assert end["slot_counts"]["placed"] == 2
    assert end["slot_counts"]["missing"] == len(plan.bricks) - 2     # ended, never placed
    assert mid["mode"] == end["mode"] == "replay"
    unfinished = replay(scene, [plan], records, None, None).to_dict()
    assert not unfinished["ended"] and unfinished["slot_counts"]["placed"] == 2


def test_scene_of_plan_lays_the_wall_from_the_plan_alone(plan):
    scene = scene_of_plan(plan)
    slots = scene["wall"]["slots"]
    assert {s["id"] for s in slots} == set(plan.bricks)
    assert scene["arena"] is None
    for layer in {s["layer"] for s in slots}:
        row = sorted((s for s in slots if s["layer"] == layer), key=lambda s: s["along"][0])
        for a, b in zip(row, row[1:]):
            assert a["along"][1] <= b["along"][0] + 1e-6, (a, b)
    assert min(s["along"][0] for s in slots) == pytest.approx(0.0, abs=1e-6)


def test_tick_lateness_statistics():
    tl = TickLateness(speedup=10.0)
    for k in range(100):
        tl.add(k * 0.05, 0.001 * (k + 1))          # 1..100 ms late on the clock
    s = tl.stats()
    assert s["count"] == 100 and s["median_ms"] == 50.0 and s["p99_ms"] == 99.0
    assert s["max_ms"] == 100.0 and s["max_wall_ms"] == 10.0
    w = tl.stats(1.0, 2.0)                          # ticks due from 1.0 s to 2.0 s: 20..39
    assert w["count"] == 20 and w["max_ms"] == 40.0
    assert tl.stats(99.0)["count"] == 0


# --- the hooks in the executive: log listeners, tick lateness, snapshots -----------------

class LateClock:
    """Every sleep overshoots by `over` seconds: each tick runs about that late."""

    def __init__(self, over: float):
        self.t, self.over = 0.0, over

    def now(self):
        return self.t

    def sleep(self, dt):
        self.t += max(dt, 0.0) + self.over


def test_the_executor_records_tick_lateness_and_feeds_log_listeners():
    from mavlink_iface.link import CommandResult
    from mavlink_iface.telemetry import Telemetry
    from executive.executor import Executive
    from executive.runner import Runner
    from executive.view.live import snapshots
    from planner.agent_config import AgentConfig
    from planner.plan import Action, Metrics, Plan

    class Link:
        def __init__(self):
            self.tel = Telemetry(position_ned=(1.0, 2.0, -3.0), heartbeat_t=0.0, mode="HOLD")

        def alive(self, now=None):
            return True

        def mode_tracker(self, *a, **k):
            class Done:
                def poll(self):
                    return CommandResult(176, "accepted", 0, 1)
            return Done()

    class Waiting(Runner):
        def send_setpoint(self):
            pass

        def perform(self, action):
            yield from self.wait(action.end_s - action.start_s)

    a = Action("uav1/GP/B1", "uav1", "GP", "B1", "red", 0.0, 2.0, (0, 0, 0), 0.0)
    plan = Plan("t", "0" * 64, {"name": "t"}, {}, Metrics(0, 2, 0, 0, 0, 0, 0, 0),
                {"uav1": {"type": "uav", "actions": [a]}}, {"B1": {"colour": "red"}})
    cfg = AgentConfig(id="uav1", type="uav", url="udpout://127.0.0.1:1", system_id=1,
                      setpoint_rate_hz=20.0)
    clock = LateClock(0.004)
    log = ExecLog()
    heard: list[Record] = []
    log.listeners.append(heard.append)
    seen = []
    ex = Executive(plan, {"uav1": cfg}, {"uav1": Link()}, clock, log,
                   runner_factory=lambda p, c, l, ctx: [Waiting(c["uav1"], l["uav1"],
                                                                p.agents["uav1"]["actions"],
                                                                ctx)])
    log.listeners.append(lambda r: seen.append(snapshots(ex)[0]) if r.event == "start" else None)
    out = ex.run()
    assert out.ok
    assert [r.event for r in heard] == [r.event for r in log.records] == ["start", "done"]
    s = out.ticks.stats()
    assert s["count"] >= 40                           # 2 s at 20 Hz
    assert s["median_ms"] == pytest.approx(4.0, abs=0.5)
    assert s["max_ms"] < 10.0
    snap = seen[0]
    assert snap.agent == "uav1" and snap.doing == a.id and snap.mode == "HOLD"
    assert snap.pos is not None and math.isclose(snap.pos[2], 3.0)
