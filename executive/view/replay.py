"""Replay a finished run in the view: its directory's execution.jsonl, plan.json,
summary.json and world.json, folded up to any plan time the page's slider asks for."""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path

from executive.log import Record
from executive.view.server import Hub, Source
from executive.view.state import replay, scene_of_mission, scene_of_plan
from planner.fields import InputError, Problem


def read_records(path: Path) -> list[Record]:
    """The execution log, with a clear error naming the line that is not a record."""
    out = []
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except OSError as exc:
        raise InputError([Problem("", f"cannot read: {exc.strerror or exc}", str(path))]) from None
    for n, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            d = json.loads(line)
            pos = d.get("pos")
            out.append(Record(float(d["t"]), str(d["agent"]), str(d["action"]), str(d["event"]),
                              tuple(float(v) for v in pos) if pos else None,
                              str(d.get("detail", ""))))
        except (ValueError, KeyError, TypeError) as exc:
            raise InputError([Problem(f"line {n}", f"not an execution-log record ({exc})",
                                      str(path))]) from None
    return out


def _read_json(path: Path) -> dict | None:
    if not path.exists():
        return None
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise InputError([Problem("", f"not valid JSON ({exc})", str(path))]) from None


class ReplaySource(Source):
    def __init__(self, run_dir: str | Path, plan_path: str | Path | None = None,
                 mission_path: str | None = None):
        from executive.cli import _find_mission
        from planner.plan import read_plan

        d = Path(run_dir)
        if not d.is_dir():
            raise InputError([Problem("RUN_DIR", "not a directory", str(d))])
        log = d / "execution.jsonl"
        if not log.exists():
            raise InputError([Problem("RUN_DIR", "no execution.jsonl here (not a run "
                                                 "directory of mortar run/demo)", str(d))])
        plan_file = Path(plan_path) if plan_path else d / "plan.json"
        if not plan_file.exists():
            raise InputError([Problem("--plan", "no plan.json in the run directory; give the "
                                                "plan file with --plan", str(plan_file))])
        self.plan = read_plan(plan_file)
        self.records = read_records(log)
        self.summary = _read_json(d / "summary.json")
        world = _read_json(d / "world.json")
        if self.summary is not None and world and not self.summary.get("wall"):
            self.summary["wall"] = world
        mission = _find_mission(self.plan, mission_path)
        self.scene = scene_of_mission(mission) if mission else scene_of_plan(self.plan)
        self.t_end = max((r.t for r in self.records), default=0.0)
        self.hub = Hub()
        self.hub.publish(self.state_at(None))
        self._cached = lru_cache(maxsize=64)(self._encode)

    def meta(self) -> dict:
        return {"mode": "replay", "mission": self.scene.get("mission", ""),
                "t_end": self.t_end, "records": len(self.records),
                "finished": self.summary is not None}

    def state_at(self, t: float | None) -> bytes:
        key = None if t is None or t >= self.t_end - 0.05 else round(max(0.0, t), 1)
        cached = getattr(self, "_cached", None)
        return cached(key) if cached else self._encode(key)

    def _encode(self, t: float | None) -> bytes:
        st = replay(self.scene, [self.plan], self.records, t, self.summary)
        return json.dumps(st.to_dict(), separators=(",", ":")).encode()
