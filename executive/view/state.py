"""The web view's state: everything the page shows, folded from what a run knows.

Pure: no threads, no I/O.  A `ViewState` starts from a scene (arena, piles, wall slots —
`scene_of_mission` or, without a mission file, `scene_of_plan`), takes plan versions
(`add_plan`), execution-log records as they come (`apply`), vehicle snapshots
(`apply_snapshot`) and the end of the run (`finish`), and gives one JSON-able dict
(`to_dict`) that the page draws.  `replay` folds a finished run's log up to any time.

Slot states: planned (nothing started), in_progress (an action of its brick started),
placed (its PD done; at the end the world report decides), missing (a failed action of
its brick, or not placed at the end; `why` says which).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Iterable

from executive.log import Record

TRACK_STEP_M = 0.25          # a track point every this many metres of movement
TRACK_MAX_POINTS = 1200      # per vehicle; older points are thinned beyond this
EVENT_MAX = 400              # the event list keeps the latest this many
NOTABLE = ("wait", "failed", "stall", "safe_state", "link_lost", "make_way", "landed",
           "retry", "recover")
BRICK_LENGTH = {"red": 0.30, "green": 0.60, "blue": 1.20, "orange": 1.80}


@dataclass(frozen=True)
class VehicleSnapshot:
    """What the executive knows of one vehicle at plan time t (from its telemetry)."""

    agent: str
    t: float
    pos: tuple[float, float, float] | None
    yaw_deg: float | None = None
    mode: str = ""
    armed: bool = False
    battery_pct: float | None = None
    link_ok: bool = True
    landed: str = ""
    gripper: str = ""
    doing: str = ""                  # action id in progress
    waiting: str = ""                # action id waited for (its dependencies not done)


# -- scenes ---------------------------------------------------------------------------------
def scene_of_mission(mission) -> dict:
    """Arena, piles and wall slots of a mission, as plain data."""
    from planner import wall as geometry

    a = mission.arena
    counts = geometry.brick_counts(mission)
    piles = []
    for colour, pile in sorted(mission.piles.items()):
        bt = mission.bricks[colour]
        pts = geometry.pile_positions(mission, colour, counts.get(colour, 0))
        piles.append({"colour": colour, "x": pile.position[0], "y": pile.position[1],
                      "heading_deg": pile.heading_deg, "length": bt.length, "width": bt.width,
                      "bricks": [[round(p[0], 3), round(p[1], 3)] for p in pts]})
    slots = [{"id": b.id, "colour": b.colour, "layer": b.layer, "index": b.index,
              "along": [round(b.along[0], 3), round(b.along[1], 3)], "height": b.height,
              "centre": [round(v, 3) for v in b.centre], "yaw_deg": b.yaw_deg,
              "length": b.length, "width": mission.bricks[b.colour].width}
             for b in geometry.wall_bricks(mission)]
    w = mission.wall
    return {"mission": mission.name,
            "arena": {"x_min": a.x_min, "x_max": a.x_max, "y_min": a.y_min, "y_max": a.y_max,
                      "ceiling": a.ceiling},
            "piles": piles,
            "wall": {"origin": list(w.origin), "heading_deg": w.heading_deg,
                     "length": max((s["along"][1] for s in slots), default=0.0),
                     "slots": slots},
            "agents": {ag.id: {"type": ag.type, "home": list(ag.home)} for ag in mission.agents}}


def scene_of_plan(plan) -> dict:
    """The scene as far as a plan file tells it (no mission file): slots from the bricks'
    slot centres, piles from the pick points, no geofence."""
    bricks = plan.bricks or {}
    slots = []
    heading = next((b.get("yaw_deg", 0.0) for b in bricks.values()), 0.0)
    ux, uy = math.cos(math.radians(heading)), math.sin(math.radians(heading))
    for bid, b in bricks.items():
        m = re.fullmatch(r"B(\d+)\.(\d+)", bid)
        layer, index = (int(m.group(1)) - 1, int(m.group(2)) - 1) if m else (0, len(slots))
        c = b.get("slot", [0.0, 0.0, 0.0])
        length = BRICK_LENGTH.get(b.get("colour", ""), 0.3)
        mid = c[0] * ux + c[1] * uy
        slots.append({"id": bid, "colour": b.get("colour", ""), "layer": layer, "index": index,
                      "along": [round(mid - length / 2, 3), round(mid + length / 2, 3)],
                      "height": 0.2, "centre": list(c), "yaw_deg": b.get("yaw_deg", 0.0),
                      "length": length, "width": 0.2})
    if slots:
        lo = min(s["along"][0] for s in slots)
        for s in slots:
            s["along"] = [round(s["along"][0] - lo, 3), round(s["along"][1] - lo, 3)]
    piles: dict[str, dict] = {}
    for b in bricks.values():
        p = piles.setdefault(b.get("colour", ""), {"colour": b.get("colour", ""), "bricks": [],
                                                   "length": BRICK_LENGTH.get(b.get("colour", ""), 0.3),
                                                   "width": 0.2, "heading_deg": 0.0})
        p["bricks"].append([b["pick"][0], b["pick"][1]])
    for p in piles.values():
        p["x"] = sum(q[0] for q in p["bricks"]) / len(p["bricks"])
        p["y"] = sum(q[1] for q in p["bricks"]) / len(p["bricks"])
    slots.sort(key=lambda s: (s["layer"], s["index"]))
    return {"mission": plan.mission_name, "arena": None, "piles": list(piles.values()),
            "wall": {"origin": None, "heading_deg": heading,
                     "length": max((s["along"][1] for s in slots), default=0.0),
                     "slots": slots},
            "agents": {aid: {"type": e.get("type", ""), "home": None}
                       for aid, e in plan.agents.items()}}


# -- the fold -------------------------------------------------------------------------------
class ViewState:
    def __init__(self, scene: dict, mode: str = "live"):
        self.scene = scene
        self.mode = mode
        self.t = 0.0
        self.plans: list[dict] = []
        self.executed: dict[str, dict] = {}
        self.vehicles: dict[str, dict] = {aid: _vehicle(aid, a.get("type", ""))
                                          for aid, a in scene.get("agents", {}).items()}
        self.events: list[dict] = []
        self.brick_started: set[str] = set()
        self.brick_placed: set[str] = set()
        self.brick_failed: dict[str, str] = {}
        self.ended = False
        self.started = False
        self.summary: dict | None = None
        self.verdict: dict | None = None
        self.wall_report: dict | None = None
        self.last_delay_s: float | None = None

    # plans
    def add_plan(self, plan, t: float = 0.0, label: str = "") -> None:
        """A plan version (the first, or a re-plan from plan time t on)."""
        version = len(self.plans) + 1
        bars = [{"id": a.id, "agent": a.agent, "action": a.action, "brick": a.brick,
                 "start": a.start_s, "end": a.end_s} for a in plan.actions()]
        solver = plan.solver.get("name", "") if isinstance(plan.solver, dict) else ""
        self.plans.append({"version": version, "t": t, "label": label or solver,
                           "makespan_s": plan.metrics.makespan_s, "bars": bars})
        for aid, entry in plan.agents.items():
            self.vehicles.setdefault(aid, _vehicle(aid, entry.get("type", "")))
        if version > 1:
            self._event(t, "", "", "replan", f"plan version {version}")

    # log records
    def apply(self, r: Record) -> None:
        self.started = True
        self.t = max(self.t, r.t)
        v = self.vehicles.setdefault(r.agent, _vehicle(r.agent, "")) if r.agent else None
        brick = _brick_of(r.action)
        if v is not None and r.pos is not None and not v["live"]:
            _move(v, r.pos)
        if r.event == "start" and r.action:
            self.executed[r.action] = {"id": r.action, "agent": r.agent,
                                       "action": _kind_of(r.action), "brick": brick,
                                       "start": r.t, "end": None, "status": "started"}
            if brick:
                self.brick_started.add(brick)
            if v is not None:
                v["doing"], v["waiting"] = r.action, ""
        elif r.event == "done" and r.action:
            e = self.executed.setdefault(r.action, {"id": r.action, "agent": r.agent,
                                                    "action": _kind_of(r.action),
                                                    "brick": brick, "start": r.t})
            e["end"], e["status"] = r.t, "done"
            planned = self._planned(r.action)
            if planned is not None:
                self.last_delay_s = round(r.t - planned["end"], 3)
            if _kind_of(r.action) == "PD" and brick:
                self.brick_placed.add(brick)
            if v is not None and v["doing"] == r.action:
                v["doing"] = ""
        elif r.event == "failed":
            if r.action:
                e = self.executed.get(r.action)
                if e is not None:
                    e["status"], e["end"] = "failed", r.t
                if brick:
                    self.brick_failed[brick] = r.detail or "failed"
            if v is not None:
                v["failed"] = r.detail or "failed"
        elif r.event == "wait" and v is not None:
            v["waiting"] = r.detail
        elif r.event == "grab" and v is not None:
            v["carrying"] = r.detail or brick
        elif r.event == "release" and v is not None:
            v["carrying"] = ""
        elif r.event == "link_lost" and v is not None:
            v["link_ok"] = False
        elif r.event in ("landed", "holding") and v is not None:
            v["doing"], v["waiting"] = "", ""
        if r.event in NOTABLE or r.event.startswith("replan"):
            self._event(r.t, r.agent, r.action, r.event, r.detail)

    def _planned(self, action_id: str) -> dict | None:
        for p in reversed(self.plans):
            for b in p["bars"]:
                if b["id"] == action_id:
                    return b
        return None

    def _event(self, t: float, agent: str, action: str, event: str, detail: str) -> None:
        self.events.append({"t": round(t, 2), "agent": agent, "action": action,
                            "event": event, "detail": detail})
        if len(self.events) > EVENT_MAX:
            del self.events[: len(self.events) - EVENT_MAX]

    # telemetry
    def apply_snapshot(self, s: VehicleSnapshot) -> None:
        self.t = max(self.t, s.t)
        v = self.vehicles.setdefault(s.agent, _vehicle(s.agent, ""))
        v["live"] = True
        if s.pos is not None:
            _move(v, s.pos)
        v.update(yaw_deg=None if s.yaw_deg is None else round(s.yaw_deg, 1), mode=s.mode,
                 armed=s.armed, battery_pct=s.battery_pct, link_ok=s.link_ok,
                 landed=s.landed, gripper=s.gripper, doing=s.doing,
                 waiting=(v["waiting"] or f"for {s.waiting}") if s.waiting else "")

    def tick(self, t: float) -> None:
        """The plan clock moved on (no record, no snapshot)."""
        self.t = max(self.t, t)

    # the end
    def finish(self, summary: dict | None, refused: str = "", extra: dict | None = None) -> None:
        """The run ended: its summary (Summary.to_dict(), with `wall` = the world report when
        a simulator checked the wall) and the verdict; `refused`: it never started."""
        self.ended = True
        self.summary = dict(summary or {})
        if extra:
            self.summary.update(extra)
        wall = (summary or {}).get("wall") or None
        self.wall_report = wall
        self.verdict = verdict(summary, refused)
        for a in (summary or {}).get("actions", []):
            e = self.executed.get(a["id"])
            if e is None and a.get("start_s") is not None:
                self.executed[a["id"]] = e = {"id": a["id"], "agent": a["agent"],
                                              "action": a["action"], "brick": a["brick"],
                                              "start": a["start_s"], "end": a.get("end_s"),
                                              "status": a["status"]}
        if summary and summary.get("failure"):
            self._event(self.t, "", "", "run_failed", summary["failure"])
        if refused:
            self._event(self.t, "", "", "refused", refused)

    # slots
    def slot_states(self) -> list[dict]:
        report = {s["id"]: s for s in (self.wall_report or {}).get("slots", [])}
        out = []
        for s in self.scene["wall"]["slots"]:
            sid, why = s["id"], ""
            rep = report.get(sid)
            if rep is not None:
                state = "placed" if rep.get("placed") else "missing"
                if rep.get("placed") and rep.get("error_m") is not None:
                    why = f"error {rep['error_m'] * 100:.1f} cm"
                elif not rep.get("placed"):
                    why = self.brick_failed.get(sid, "not on the wall")
            elif sid in self.brick_placed:
                state = "placed"
            elif sid in self.brick_failed:
                state, why = "missing", self.brick_failed[sid]
            elif self.ended and self.started:
                state, why = "missing", "not placed"
            elif sid in self.brick_started:
                state = "in_progress"
            else:
                state = "planned"
            out.append({"id": sid, "state": state, "why": why})
        return out

    def to_dict(self) -> dict:
        slots = self.slot_states()
        counts = {k: sum(1 for s in slots if s["state"] == k)
                  for k in ("planned", "in_progress", "placed", "missing")}
        return {"mode": self.mode, "t": round(self.t, 2), "scene": self.scene,
                "plans": self.plans, "executed": list(self.executed.values()),
                "vehicles": [_public(v) for v in self.vehicles.values()],
                "slots": slots, "slot_counts": counts, "events": self.events,
                "last_delay_s": self.last_delay_s, "ended": self.ended,
                "summary": self.summary, "verdict": self.verdict}


def verdict(summary: dict | None, refused: str = "") -> dict:
    """One line saying whether the run did what was asked."""
    if refused:
        return {"ok": False, "text": f"not started: {refused}"}
    s = summary or {}
    placed, planned = len(s.get("bricks_placed", [])), s.get("bricks_planned", 0)
    wall = s.get("wall") or {}
    if wall:
        if wall.get("ok") and s.get("ok", True):
            return {"ok": True, "text": f"the wall is right: {placed}/{planned} bricks placed"}
        bits = []
        if wall.get("missing"):
            bits.append("missing " + ", ".join(wall["missing"]))
        if wall.get("dropped"):
            bits.append("dropped " + ", ".join(wall["dropped"]))
        if s.get("failure"):
            bits.append(s["failure"])
        return {"ok": False, "text": "the wall is NOT right: " + ("; ".join(bits) or
                                                                  f"{placed}/{planned} placed")}
    if s.get("ok"):
        return {"ok": True, "text": f"plan completed: {placed}/{planned} bricks placed "
                                    "(no world report: the wall was not checked)"}
    return {"ok": False, "text": f"run FAILED: {placed}/{planned} bricks placed"
                                 + (f" — {s['failure']}" if s.get("failure") else "")}


def replay(scene: dict, plans: list, records: Iterable[Record], t: float | None = None,
           summary: dict | None = None) -> ViewState:
    """The state at plan time t of a finished run (t None or past the end: the end, with
    the summary and verdict when there is a summary)."""
    st = ViewState(scene, mode="replay")
    for p in plans:
        st.add_plan(p)
    last = 0.0
    for r in records:
        last = max(last, r.t)
        if t is not None and r.t > t:
            continue
        st.apply(r)
    if t is not None:
        st.tick(min(t, last))
    if (t is None or t >= last) and summary is not None:
        st.finish(summary)
    return st


# -- helpers --------------------------------------------------------------------------------
def _vehicle(agent: str, kind: str) -> dict:
    return {"id": agent, "type": kind, "pos": None, "track": [], "yaw_deg": None, "mode": "",
            "armed": False, "battery_pct": None, "link_ok": True, "landed": "", "gripper": "",
            "carrying": "", "doing": "", "waiting": "", "failed": "", "live": False}


def _public(v: dict) -> dict:
    return {k: val for k, val in v.items() if k != "live"}


def _move(v: dict, pos) -> None:
    p = [round(float(pos[0]), 2), round(float(pos[1]), 2), round(float(pos[2]), 2)]
    v["pos"] = p
    track = v["track"]
    if not track or math.hypot(p[0] - track[-1][0], p[1] - track[-1][1]) >= TRACK_STEP_M:
        track.append(p[:2])
        if len(track) > TRACK_MAX_POINTS:
            v["track"] = track[::2] if len(track) % 2 else track[::2] + [track[-1]]


def _kind_of(action_id: str) -> str:
    parts = action_id.split("/")
    return parts[1] if len(parts) == 3 else ""


def _brick_of(action_id: str) -> str:
    parts = action_id.split("/")
    return parts[2] if len(parts) == 3 else ""

