"""What happened against what was planned: executed makespan, per-action delays, bricks
placed, re-plans and what is out of reach — from the plan versions and the execution log
alone (pure functions).  With a simulator's world report, the "bricks placed" count (the
executive's log) is set against the wall the world sees, and any difference is named."""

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
    status: str                        # done | failed | started | not_started | superseded
    earlier: tuple = ()                # (start, end) of attempts given up (a re-plan came)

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
    replans: list[dict] = field(default_factory=list)          # one per re-plan
    out_of_reach: dict[str, str] = field(default_factory=dict)  # brick -> why it was given up
    out: dict[str, str] = field(default_factory=dict)           # vehicle -> why it is out
    slot_ids: list[str] = field(default_factory=list)           # every brick of the wall

    @property
    def ok(self) -> bool:
        return not self.failure and self.bricks_placed_count == self.bricks_planned

    @property
    def best_allowed(self) -> bool:
        """No failure left unrecovered, and every slot not built is out of reach (with a
        reason): the best the faults still allowed."""
        missing = set(self.slots) - set(self.bricks_placed)
        return not self.failure and missing <= set(self.out_of_reach)

    @property
    def slots(self) -> list[str]:
        return self.slot_ids or self.bricks_placed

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
        out = [{"agent": a.agent, "action": a.action, "brick": a.brick, "id": a.id,
                "start_s": s, "end_s": e, "given_up": True}
               for a in self.actions for s, e in a.earlier]
        return out + [{"agent": a.agent, "action": a.action, "brick": a.brick, "id": a.id,
                       "start_s": a.start_s, "end_s": a.end_s}
                      for a in self.actions if a.start_s is not None and a.end_s is not None]

    def to_dict(self) -> dict:
        d = asdict(self)
        d["executed_makespan_ratio"] = self.ratio
        d["ok"] = self.ok
        d["best_allowed"] = self.best_allowed
        for a, src in zip(d["actions"], self.actions):
            a["delay_s"] = src.delay_s
        return d


def summarise(plan: Plan, records: list[Record], failure: str = "",
              wall: dict | None = None, versions: list | None = None, outcome=None) -> Summary:
    """versions: (take-over time, Plan) per plan version of a run that re-planned (the
    first is `plan`); outcome: the executor's Outcome (re-plans, vehicles out)."""
    starts: dict[str, float] = {}
    ends: dict[str, float] = {}
    failed: set[str] = set()
    tries: dict[str, list[list]] = {}        # action id -> [start, end] per attempt
    for r in records:
        if not r.action:
            continue
        if r.event == "start":
            if r.action in starts and r.action not in ends:
                failed.discard(r.action)         # tried again under a new plan version
            starts[r.action] = starts.get(r.action, r.t) if r.action not in tries else r.t
            tries.setdefault(r.action, []).append([r.t, None])
        elif r.event == "done":
            ends[r.action] = r.t
            if tries.get(r.action):
                tries[r.action][-1][1] = r.t
        elif r.event in ("failed", "aborted"):
            if r.event == "failed":
                failed.add(r.action)
            if tries.get(r.action) and tries[r.action][-1][1] is None:
                tries[r.action][-1][1] = r.t
    results = []
    versions = versions or [(0.0, plan)]
    last = versions[-1][1]
    merged: dict = {}
    for _t, v in versions:
        for a in v.actions():
            merged[a.id] = a
    current = {a.id for a in last.actions()}
    for a in sorted(merged.values(), key=lambda x: (x.start_s, x.agent)):
        status = ("done" if a.id in ends else "failed" if a.id in failed
                  else "started" if a.id in starts
                  else "not_started" if a.id in current else "superseded")
        earlier = tuple((s, e) for s, e in tries.get(a.id, [])
                        if e is not None and not (a.id in ends and e == ends[a.id]))
        results.append(ActionResult(a.id, a.agent, a.action, a.brick, a.start_s, a.end_s,
                                    starts.get(a.id), ends.get(a.id), status, earlier))
    placed = sorted({a.brick for a in results if a.action == "PD" and a.status == "done"})
    all_done = bool(results) and all(a.status == "done" for a in results if a.id in current)
    makespan = max((a.end_s for a in results if a.end_s is not None), default=None)
    replans, dropped, out = [], {}, {}
    if outcome is not None:
        replans = [asdict(r) for r in getattr(outcome, "replans", [])]
        dropped = dict(getattr(outcome, "out_of_reach", {}))
        out = dict(getattr(outcome, "out", {}))
    return Summary(plan.metrics.makespan_s, makespan if all_done else None, results,
                   len(plan.bricks) or len({a.brick for a in results}), placed, failure,
                   wall or {}, replans, dropped, out, sorted(plan.bricks))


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
    for r in s.replans:
        lines.append(f"re-plan v{r['version']} at {r['t_s']:.1f} s ({r['reason']}): planned in "
                     f"{r['planning_s'] * 1000:.0f} ms, {r['to_build']} to build"
                     + (f", {len(r['moved'])} reassigned" if r['moved'] else "")
                     + (f" — FAILED: {r['error']}" if r.get('error') else ""))
    for v, why in sorted(s.out.items()):
        lines.append(f"out: {v} ({why})")
    missing = sorted(set(s.slots) - set(s.bricks_placed))
    if missing:
        lines.append("missing: " + "; ".join(
            f"{b} ({s.out_of_reach.get(b, 'not built: the run stopped')})" for b in missing))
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
        built = sorted(x["id"] for x in s.wall.get("slots", []) if x.get("placed"))
        if built != s.bricks_placed:
            only_log = sorted(set(s.bricks_placed) - set(built))
            only_wall = sorted(set(built) - set(s.bricks_placed))
            lines.append(f"note: the world sees {len(built)} slot(s) built, the executive logged "
                         f"{s.bricks_placed_count} placement(s)"
                         + (f"; placed by the log but not in its slot: {', '.join(only_log)}"
                            if only_log else "")
                         + (f"; in a slot without a logged placement: {', '.join(only_wall)}"
                            if only_wall else ""))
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
