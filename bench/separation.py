"""`mortar bench separation`: fly seeded randomised-timing runs of missions in the SITL mock
(UGV arm cycle and locate phase drawn per event from ranges) and report, per run, whether
the wall is right, the collisions, the minimum non-partner separation and the executed /
planned makespan.  Results: bench/results/separation.csv and docs/BENCHMARKS.md (section
separation)."""

from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from bench.report import RESULTS, machine, update_section, write_csv

DEFAULT_CSV = RESULTS / "separation.csv"


@dataclass
class Run:
    mission: str
    seed: int
    speedup: float
    wall_ok: bool
    collisions: int
    min_nonpartner_m: float | None
    min_separation_required_m: float
    planned_s: float
    executed_s: float | None
    ratio: float | None
    waits: int                 # airspace waits logged
    make_way: int
    wall_clock_s: float
    failure: str
    outside_leases: int = 0    # lease_violation events: a setpoint outside the vehicle's leases


def fly_one(mission, plan, seed: int, speedup: float, arm, locate, faults=None) -> Run:
    from executive.demo import fly_in_mock
    from executive.log import read_log
    from sitl_mock.timings import Timings

    timings = Timings(arm_grab_s=arm, arm_release_s=arm, locate_s=locate, seed=seed)
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory() as tmp:
        res = fly_in_mock(mission, plan, Path(tmp), speedup, progress=False,
                          say=lambda s: None, timings=timings, faults=faults)
        log = Path(tmp) / "execution.jsonl"
        records = read_log(log) if log.exists() else []
    s = res.summary
    wall = (s.wall if s else None) or {}
    executed = s.executed_makespan_s if s else None
    planned = plan.metrics.makespan_s
    waits = sum(1 for r in records if r.event == "wait" and r.detail.startswith("for airspace"))
    make_way = sum(1 for r in records if r.event == "make_way")
    outside = sum(1 for r in records if r.event == "lease_violation")
    return Run(mission.name, seed, speedup, bool(wall.get("ok")), len(wall.get("collisions", [])),
               wall.get("min_nonpartner_separation_m"), mission.min_separation_m, planned,
               executed, round(executed / planned, 3) if executed else None, waits, make_way,
               round(time.monotonic() - t0, 1),
               res.refused or (res.outcome.failure if res.outcome else ""), outside)


def render(runs: list[Run], command: str, arm, locate, model: str = "zones",
           flown: str = "") -> str:
    flown = flown or f"plans with gpgp (model {model})"
    lines = ["## Separation under randomised timings", "",
             f"`{command}` — every run {flown} and flies in the mock "
             f"with the UGV arm's grab and release cycle drawn uniformly from {arm[0]:g}–"
             f"{arm[1]:g} s and the locate phase from {locate[0]:g}–{locate[1]:g} s per event "
             "(seeded), the mock's realism on (hover offset, position noise, rover dead band: "
             "its defaults). Machine: " + machine() + ".",
             "", "| mission | seed | speed-up | wall right | collisions | min non-partner "
             "separation (required) | executed / planned makespan | airspace waits / make-way "
             "| outside own leases | wall clock | failure |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in runs:
        sep = "—" if r.min_nonpartner_m is None else f"{r.min_nonpartner_m:.3f} m"
        ratio = "—" if r.ratio is None else f"{r.executed_s:.1f} / {r.planned_s:.1f} s = {r.ratio:.3f}"
        lines.append(f"| {r.mission} | {r.seed} | {r.speedup:g}× | {'yes' if r.wall_ok else 'NO'} "
                     f"| {r.collisions} | {sep} ({r.min_separation_required_m:g} m) | {ratio} | "
                     f"{r.waits} / {r.make_way} | {r.outside_leases} | {r.wall_clock_s:.0f} s | "
                     f"{r.failure or ''} |")
    by: dict[str, list[Run]] = {}
    for r in runs:
        by.setdefault(r.mission, []).append(r)
    lines += ["", "| mission | runs | wall right | collisions | least min non-partner separation "
              "| executed / planned: min – max |", "|---|---|---|---|---|---|"]
    for m, rs in by.items():
        seps = [r.min_nonpartner_m for r in rs if r.min_nonpartner_m is not None]
        ratios = [r.ratio for r in rs if r.ratio is not None]
        lines.append(f"| {m} | {len(rs)} | {sum(r.wall_ok for r in rs)}/{len(rs)} | "
                     f"{sum(r.collisions for r in rs)} | "
                     + (f"{min(seps):.3f} m" if seps else "—") + " | "
                     + (f"{min(ratios):.3f} – {max(ratios):.3f}" if ratios else "—") + " |")
    return "\n".join(lines) + "\n"


def main(missions: list[str], runs: int, seed: int, speedup: float, arm, locate,
         csv_path, out: str | None, command: str, model: str = "zones", faults=None,
         plan_path: str | None = None) -> int:
    """`plan_path`: fly this plan file (of the one mission given, checked against it)
    instead of planning with gpgp."""
    from executive.demo import plan_for
    from planner.check import check_plan
    from planner.mission import load_mission
    from planner.plan import read_plan

    results: list[Run] = []
    flown = ""
    for path in missions:
        mission = load_mission(path)
        if plan_path is None:
            plan = plan_for(mission, "gpgp", lambda s: print(s, flush=True), model)
        else:
            plan = read_plan(plan_path, mission)
            problems = check_plan(mission, plan)
            if problems:
                raise RuntimeError(f"{plan_path} violates the model: {problems[0]}")
            flown = (f"flies the {plan.solver.get('name')} plan {Path(plan_path).name} "
                     f"(model {plan.solver.get('model')}, makespan "
                     f"{plan.metrics.makespan_s:.1f} s)")
        for k in range(runs):
            r = fly_one(mission, plan, seed + k, speedup, arm, locate, faults)
            results.append(r)
            print(f"{r.mission} seed {r.seed}: wall {'right' if r.wall_ok else 'NOT right'}, "
                  f"{r.collisions} collisions, min non-partner {r.min_nonpartner_m} m, "
                  f"ratio {r.ratio}, {r.wall_clock_s:.0f} s {r.failure}", flush=True)
            write_csv(results, csv_path)
    text = render(results, command, arm, locate, model, flown)
    print(text)
    if out:
        update_section("separation", text, out)
    bad = [r for r in results if not r.wall_ok or r.collisions or r.min_nonpartner_m is None
           or r.min_nonpartner_m < r.min_separation_required_m - 1e-9]
    return 1 if bad else 0


def read_runs(path) -> list[Run]:
    """Runs back from a per-run CSV (to render several benchmark runs in one section)."""
    from bench.report import read_csv_rows
    return read_csv_rows(Run, path)
