"""`mortar bench faults`: seeded fault campaigns in the SITL mock, flown with recovery on.

Per mission (paper_mission1, paper_mission2) and fault kind, N seeded runs of `mortar
demo`'s flight (plan with gpgp, fly at speed-up in an in-process mock, re-plan on
failures).  Per kind: the share of complete walls; slots built against the most a
perfect re-planner could still build (the remaining problem of the run's final losses
— vehicles out, bricks lost — planned from an empty wall); the executed makespan against
the fault-free run; re-plans and their planning time (median, worst); and two safety
checks on every run: no vehicle left airborne, no brick placed twice.
"""

from __future__ import annotations

import random
import statistics
import time
from dataclasses import dataclass, replace
from pathlib import Path

from bench.report import RESULTS, update_section

DEFAULT_CSV = RESULTS / "faults.csv"

KINDS = ("grasp", "drop", "uav_death", "ugv_death", "loss", "outage", "mixture")
MISSIONS = ("paper_mission1", "paper_mission2")


@dataclass
class RunRow:
    mission: str
    kind: str
    seed: int
    complete: bool
    built: int
    bound: int
    slots: int
    makespan_s: float | None
    replans: int
    planning_s: list[float]
    airborne_left: list[str]
    placed_twice: list[str]
    failure: str
    wall_s: float


def faults_for(kind: str, seed: int, mission, makespan: float):
    """The fault settings of one seeded run (and the mission, with spares for drops)."""
    from sitl_mock import Faults

    rng = random.Random(f"{kind}:{seed}")
    uavs = [a.id for a in mission.agents if a.type == "uav"]
    ugvs = [a.id for a in mission.agents if a.type == "ugv"]
    spared = replace(mission, piles={c: replace(p, spares=max(p.spares, 1))
                                     for c, p in mission.piles.items()})
    t = rng.uniform(0.1, 0.6) * makespan
    if kind == "grasp":
        return mission, Faults(gripper_failure_p=0.2, seed=seed)
    if kind == "drop":
        return spared, Faults(drop_at={rng.choice(uavs): t}, seed=seed)
    if kind == "uav_death":
        return mission, Faults(die={rng.choice(uavs): t}, seed=seed)
    if kind == "ugv_death":
        return mission, Faults(die={rng.choice(ugvs): t}, seed=seed)
    if kind == "loss":
        return mission, Faults(packet_loss=0.2, seed=seed)
    if kind == "outage":
        return mission, Faults(outages=[(t, t + 3.0)], seed=seed)
    if kind == "mixture":
        return spared, Faults(gripper_failure_p=0.1, packet_loss=0.1,
                              drop_at={rng.choice(uavs): t}, outages=[(t / 2, t / 2 + 3.0)],
                              seed=seed)
    raise ValueError(f"unknown fault kind '{kind}' (expected one of: {', '.join(KINDS)})")


def perfect_bound(mission, result, run_dir: Path | None = None) -> int:
    """Slots a perfect re-planner could still build after this run's losses: what was on
    the wall when the first re-plan began (state-1.json), plus the rest re-planned from
    there with every vehicle that went out left out and the lost bricks' pile positions
    emptied (as if all losses had happened at that moment)."""
    from planner.problem import derive_problem
    from planner.state import AgentState, MissionState, read_state, restrict

    placed: tuple[str, ...] = ()
    first = run_dir / "state-1.json" if run_dir else None
    if first is not None and first.exists():
        placed = read_state(first).placed

    out = result.outcome.out if result.outcome else {}
    lost = getattr(result.outcome, "lost", {}) or {}
    plan_bricks = result.outcome.versions[0][1].bricks if result.outcome else {}
    taken: dict[str, list[int]] = {}
    for b in list(lost) + list(placed):       # each consumed a pile brick
        colour = plan_bricks.get(b, {}).get("colour")
        if colour:
            taken.setdefault(colour, []).append(len(taken.get(colour, [])))
    # a brick that fell onto the wall (its true resting place, from the world) blocks the
    # unbuilt slots under it for any re-planner
    from planner.debris import blocked_slots
    wall = (result.summary.wall if result.summary else None) or {}
    built = {x["id"] for x in wall.get("slots", []) if x.get("placed")} | set(placed)
    blocked: dict[str, str] = {}
    for d in wall.get("debris", []):
        if d.get("colour") in mission.bricks:
            blocked.update(blocked_slots(mission, built, tuple(d["position"][:2]),
                                         d.get("yaw_deg", 0.0), d["colour"]))
    state = MissionState(mission.sha256, 0.0, 0, placed, (),
                         tuple(AgentState(a.id, a.id not in out, None, 0.0, None, out.get(a.id, ""))
                               for a in mission.agents),
                         {c: tuple(v) for c, v in taken.items()}, {}, blocked)
    r = restrict(derive_problem(mission), state, mission)
    return len(r.placed) + len(r.problem.bricks)


def one_run(mission, plan, kind: str, seed: int, speedup: float, makespan: float,
            out_dir: Path | None) -> RunRow:
    import json

    from executive.demo import fly_in_mock, wall_verdict

    m, faults = (mission, None) if kind == "none" else faults_for(kind, seed, mission, makespan)
    if m is not mission:
        from planner.solvers import plan_mission
        plan = plan_mission(m, "gpgp")[0]
    started = time.monotonic()
    run_dir = out_dir / f"{m.name}-{kind}-{seed}" if out_dir else None
    result = fly_in_mock(m, plan, run_dir, speedup, None, faults=faults, progress=False,
                         say=lambda _s: None, replan="gpgp")
    wall_s = time.monotonic() - started
    s = result.summary
    if s is None:
        return RunRow(m.name, kind, seed, False, 0, len(plan.bricks), len(plan.bricks), None, 0,
                      [], [], [], result.refused or "not started", wall_s)
    complete, _right = wall_verdict(s)
    built = sum(1 for x in s.wall.get("slots", []) if x.get("placed"))
    ends = [a.end_s for a in s.actions if a.end_s is not None]
    airborne: set[str] = set()
    placed_twice: list[str] = []
    if run_dir is not None and (run_dir / "execution.jsonl").exists():
        pd_done: dict[str, int] = {}
        for line in (run_dir / "execution.jsonl").read_text().splitlines():
            r = json.loads(line)
            if r["event"] == "airborne":
                airborne.add(r["agent"])
            elif r["event"] == "landed":
                airborne.discard(r["agent"])
            elif r["event"] == "done" and "/PD/" in r.get("action", ""):
                b = r["action"].split("/")[2]
                pd_done[b] = pd_done.get(b, 0) + 1
        joint = {b for b, i in plan.bricks.items() if len(i.get("agents", [])) > 1}
        placed_twice = sorted(b for b, n in pd_done.items() if n > (2 if b in joint else 1))
    # a vehicle whose link died is not ours to land: count it only if the mock says so
    out = result.outcome
    dead_links = {a for a, why in out.out.items() if "link" in why}
    if run_dir is not None and (run_dir / "execution.jsonl").exists():
        for line in (run_dir / "execution.jsonl").read_text().splitlines():
            r = json.loads(line)
            if r["event"] == "out" and "link_lost" in r.get("detail", ""):
                dead_links.add(r["agent"])
    left = sorted(airborne - dead_links)
    placed_twice += list(s.wall.get("extra", []))
    # a brick that fell into its slot counts as built for the world, not for the log: the
    # bound is never below what was built
    return RunRow(m.name, kind, seed, complete, built,
                  max(built, perfect_bound(m, result, run_dir)),
                  len(plan.bricks), max(ends) if ends else None, len(out.replans),
                  [r.planning_s for r in out.replans], left, placed_twice, s.failure, wall_s)


LIST_FIELDS = ("planning_s", "airborne_left", "placed_twice")
CSV_FIELDS = tuple(RunRow.__dataclass_fields__)


def row_cells(r: RunRow) -> list[str]:
    """One CSV line of a run (lists joined with ';')."""
    cells = []
    for name in CSV_FIELDS:
        v = getattr(r, name)
        if name == "planning_s":
            v = ";".join(f"{x:.6f}" for x in v)
        elif name in LIST_FIELDS:
            v = ";".join(v)
        elif isinstance(v, float):
            v = f"{v:.6g}"
        elif v is None:
            v = ""
        cells.append(str(v))
    return cells


def read_rows(path: Path) -> list[RunRow]:
    """The runs of a CSV written by `main` (the inverse of `row_cells`)."""
    import csv

    rows = []
    with open(path, newline="", encoding="utf-8") as fh:
        for d in csv.DictReader(fh):
            def items(name):
                return [x for x in d[name].split(";") if x]
            rows.append(RunRow(d["mission"], d["kind"], int(d["seed"]), d["complete"] == "True",
                               int(d["built"]), int(d["bound"]), int(d["slots"]),
                               float(d["makespan_s"]) if d["makespan_s"] else None,
                               int(d["replans"]), [float(x) for x in items("planning_s")],
                               items("airborne_left"), items("placed_twice"), d["failure"],
                               float(d["wall_s"])))
    return rows


def render(rows: list[RunRow], command: str, rendered: bool = False) -> str:
    """The faults section from stored runs (fault-free baselines are the 'none' rows);
    `rendered`: the command rebuilt the table from stored CSVs, it ran nothing."""
    bases: dict[str, list[float]] = {}
    for r in rows:
        if r.kind == "none" and r.makespan_s:
            bases.setdefault(r.mission, []).append(r.makespan_s)
    # a campaign split over processes flew the fault-free run once in each: their mean
    base = {m: sum(v) / len(v) for m, v in bases.items()}
    runs = [r for r in rows if r.kind != "none"]
    seeds = sorted({r.seed for r in runs})
    per = {}
    for r in runs:
        per[(r.mission, r.kind)] = per.get((r.mission, r.kind), 0) + 1
    counts = sorted(set(per.values()))
    failed = [r for r in runs if r.failure]
    how = (f"Rebuilt by `{command}` from the stored per-run CSVs" if rendered
           else f"Measured with `{command}`")
    lines = [f"{how} ({'/'.join(map(str, counts))} seeded run(s) per fault "
             f"kind and mission, seeds {seeds[0] if seeds else 0}..{seeds[-1] if seeds else 0}; "
             "fault-free makespans "
             + ", ".join(f"{m} {v:.1f} s" for m, v in sorted(base.items())) + ").", "",
             summarise(runs, base)]
    if failed:
        lines += ["", "Runs that ended in a failure (the executive's first unrecovered reason):",
                  ""]
        lines += [f"- {r.mission} {r.kind} seed {r.seed}: {r.failure[:160]}" for r in failed]
    return "\n".join(lines)


def summarise(rows: list[RunRow], baseline: dict[str, float]) -> str:
    lines = ["| mission | fault | runs | complete walls | slots built / perfect re-planner "
             "| makespan overhead (median) | re-plans (mean) | re-planning time median / worst "
             "| airborne left | placed twice | runs failed |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for mission in MISSIONS:
        for kind in KINDS:
            rs = [r for r in rows if r.mission == mission and r.kind == kind]
            if not rs:
                continue
            times = [t for r in rs for t in r.planning_s]
            over = [r.makespan_s / baseline[mission] - 1 for r in rs
                    if r.makespan_s is not None and baseline.get(mission)]
            lines.append(
                f"| {mission} | {kind} | {len(rs)} | "
                f"{sum(r.complete for r in rs)}/{len(rs)} | "
                f"{sum(r.built for r in rs)}/{sum(r.bound for r in rs)} | "
                + (f"{100 * statistics.median(over):+.0f} %" if over else "–") + " | "
                f"{sum(r.replans for r in rs) / len(rs):.1f} | "
                + (f"{1000 * statistics.median(times):.0f} / {1000 * max(times):.0f} ms"
                   if times else "–") + " | "
                f"{sum(len(r.airborne_left) for r in rs)} | "
                f"{sum(len(r.placed_twice) for r in rs)} | "
                f"{sum(bool(r.failure) for r in rs)} |")
    return "\n".join(lines)


def main(runs: int = 2, speedup: float = 20.0, kinds: list[str] | None = None,
         missions: list[str] | None = None, out: str | None = None, seed: int = 0,
         keep: str | None = None, command: str = "", say=print,
         csv_path: str | Path | None = None, render_from: list[str] | None = None) -> int:
    """Run the campaign (each run appended to the CSV as it ends), or with `render_from`
    rebuild the table from stored CSVs (campaigns run in several processes)."""
    if render_from:
        rows = [r for f in render_from for r in read_rows(Path(f))]
        body = render(rows, command, rendered=True)
        say(body)
        if out:
            update_section("faults", body, out)
            say(f"wrote the faults section of {out}")
        return 0
    from mortar.paths import MISSIONS as MISSION_DIR
    from planner.mission import load_mission
    from planner.solvers import plan_mission

    kinds = kinds or list(KINDS)
    bad = [k for k in kinds if k not in KINDS]
    if bad:
        raise ValueError(f"unknown fault kind(s) {', '.join(bad)} (expected {', '.join(KINDS)})")
    keep_dir = Path(keep) if keep else None
    import csv
    import tempfile
    tmp = tempfile.TemporaryDirectory(prefix="mortar-bench-faults-")
    out_dir = keep_dir or Path(tmp.name)
    csv_file = Path(csv_path or DEFAULT_CSV)
    csv_file.parent.mkdir(parents=True, exist_ok=True)
    fh = open(csv_file, "w", newline="", encoding="utf-8")
    writer = csv.writer(fh)
    writer.writerow(CSV_FIELDS)
    rows: list[RunRow] = []

    def keep_row(row: RunRow) -> None:
        rows.append(row)
        writer.writerow(row_cells(row))
        fh.flush()

    total = len(missions or MISSIONS) * (1 + len(kinds) * runs)
    done = 0
    started = time.monotonic()
    for name in missions or MISSIONS:
        mission = load_mission(MISSION_DIR / f"{name}.yaml")
        plan = plan_mission(mission, "gpgp")[0]
        base = one_run(mission, plan, "none", 0, speedup, plan.metrics.makespan_s, out_dir)
        base.makespan_s = base.makespan_s or plan.metrics.makespan_s
        keep_row(base)
        done += 1
        say(f"[{done}/{total}] {name} fault-free: makespan {base.makespan_s:.1f} s, "
            f"{base.built}/{base.slots} slots ({base.wall_s:.0f} s wall)")
        for kind in kinds:
            for k in range(runs):
                try:
                    row = one_run(mission, plan, kind, seed + k, speedup, base.makespan_s,
                                  out_dir)
                except Exception as exc:  # noqa: BLE001 - a crashed run is a failed row
                    row = RunRow(name, kind, seed + k, False, 0, len(plan.bricks),
                                 len(plan.bricks), None, 0, [], [], [],
                                 f"crashed: {type(exc).__name__}: {exc}", 0.0)
                keep_row(row)
                done += 1
                say(f"[{done}/{total}] {name} {kind} seed {seed + k}: "
                    f"{'complete' if row.complete else 'incomplete'}, {row.built}/{row.bound} "
                    f"of the reachable, {row.replans} re-plan(s)"
                    + (f", FAILED: {row.failure[:80]}" if row.failure else "")
                    + (f", AIRBORNE: {row.airborne_left}" if row.airborne_left else "")
                    + f" ({row.wall_s:.0f} s wall, {time.monotonic() - started:.0f} s so far)")
    fh.close()
    say(f"per-run CSV: {csv_file}")
    body = render(rows, command)
    say(body)
    if out:
        update_section("faults", body, out)
        say(f"wrote the faults section of {out}")
    tmp.cleanup()
    return 0
