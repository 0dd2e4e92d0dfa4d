"""What happened against what was planned: executed makespan, per-action delays, bricks
placed — from the plan and the execution log alone (pure functions)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

from executive.log import Record
from planner.plan import Plan


@dataclass(frozen=True)
class ActionResult:
    id: str
    agent: str
    action: str
    brick: str
    planned_start_s: float
    planned_end_s: float
    start_s: float | None
    end_s: float | None
    status: str                        # done | failed | started | not_started

    @property
    def delay_s(self) -> float | None:
        """How much later than planned the action ended (negative: earlier)."""
        return None if self.end_s is None else self.end_s - self.planned_end_s


@dataclass(frozen=True)
class Summary:
    planned_makespan_s: float
    executed_makespan_s: float | None
    actions: list[ActionResult]
    bricks_planned: int
    bricks_placed: list[str]
    failure: str = ""
    wall: dict = field(default_factory=dict)       # the world report, when a simulator gave one

    @property
    def ok(self) -> bool:
        return not self.failure and self.bricks_placed_count == self.bricks_planned

    @property
    def bricks_placed_count(self) -> int:
        return len(self.bricks_placed)

    @property
    def ratio(self) -> float | None:
        if self.executed_makespan_s is None or not self.planned_makespan_s:
            return None
        return self.executed_makespan_s / self.planned_makespan_s

    def executed_entries(self) -> list[dict]:
        """Executed actions in the form planner.gantt.draw_gantt takes."""
        return [{"agent": a.agent, "action": a.action, "brick": a.brick, "id": a.id,
                 "start_s": a.start_s, "end_s": a.end_s}
                for a in self.actions if a.start_s is not None and a.end_s is not None]

    def to_dict(self) -> dict:
        d = asdict(self)
        d["executed_makespan_ratio"] = self.ratio
        d["ok"] = self.ok
        for a, src in zip(d["actions"], self.actions):
            a["delay_s"] = src.delay_s
        return d


def summarise(plan: Plan, records: list[Record], failure: str = "",
              wall: dict | None = None) -> Summary:
    starts: dict[str, float] = {}
    ends: dict[str, float] = {}
    failed: set[str] = set()
    for r in records:
        if not r.action:
            continue
        if r.event == "start":
            starts.setdefault(r.action, r.t)
        elif r.event == "done":
            ends[r.action] = r.t
        elif r.event == "failed":
            failed.add(r.action)
    results = []
    for a in sorted(plan.actions(), key=lambda x: (x.start_s, x.agent)):
        status = ("done" if a.id in ends else "failed" if a.id in failed
                  else "started" if a.id in starts else "not_started")
        results.append(ActionResult(a.id, a.agent, a.action, a.brick, a.start_s, a.end_s,
                                    starts.get(a.id), ends.get(a.id), status))
    placed = sorted({a.brick for a in results if a.action == "PD" and a.status == "done"})
    all_done = bool(results) and all(a.status == "done" for a in results)
    makespan = max((a.end_s for a in results if a.end_s is not None), default=None)
    return Summary(plan.metrics.makespan_s, makespan if all_done else None, results,
                   len(plan.bricks) or len({a.brick for a in results}), placed, failure,
                   wall or {})


def format_summary(s: Summary) -> str:
    """The text printed at the end of a run."""
    lines = []
    if s.executed_makespan_s is not None:
        lines.append(f"executed makespan {s.executed_makespan_s:.1f} s against "
                     f"{s.planned_makespan_s:.1f} s planned (ratio {s.ratio:.3f})")
    else:
        lines.append(f"execution incomplete (planned makespan {s.planned_makespan_s:.1f} s)")
    lines.append(f"bricks placed: {s.bricks_placed_count}/{s.bricks_planned}"
                 + (f" ({', '.join(s.bricks_placed)})" if s.bricks_placed else ""))
    delays = [a for a in s.actions if a.delay_s is not None]
    if delays:
        worst = max(delays, key=lambda a: a.delay_s)
        mean = sum(a.delay_s for a in delays) / len(delays)
        lines.append(f"action end delays: mean {mean:+.1f} s, latest {worst.id} "
                     f"{worst.delay_s:+.1f} s")
    by_brick: dict[str, float] = {}
    for a in s.actions:
        if a.action == "PD" and a.delay_s is not None:
            by_brick[a.brick] = max(by_brick.get(a.brick, -1e9), a.delay_s)
    if by_brick:
        lines.append("placement delays: " + ", ".join(f"{b} {d:+.1f} s"
                                                      for b, d in sorted(by_brick.items())))
    if s.wall:
        errs = [x["error_m"] for x in s.wall.get("slots", []) if x.get("error_m") is not None]
        order = all(x.get("support_order_ok") for x in s.wall.get("slots", []))
        lines.append(f"wall: {'OK' if s.wall.get('ok') else 'NOT RIGHT'}; "
                     + (f"max slot error {max(errs) * 100:.1f} cm, " if errs else "")
                     + f"support order {'ok' if order else 'violated'}, "
                     f"missing {s.wall.get('missing') or 'none'}, "
                     f"dropped {s.wall.get('dropped') or 'none'}, "
                     f"min separation {s.wall.get('min_separation_m')} m")
    if s.failure:
        lines.append(f"FAILED: {s.failure}")
    return "\n".join(lines)
