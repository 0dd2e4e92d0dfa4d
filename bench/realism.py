"""`mortar bench realism`: the plan flown end to end in the SITL mock with realism on
(sitl_mock.realism: lag, hover offset, estimate noise, rover dead band, origin above
ground, ArduPilot streams off until asked), over missions × flavours × seeds; and release
accuracy and completion against one realism amplitude (the hover offset by default).

Per run: wall right (the world's check on the true brick poses), worst true slot error,
bricks placed, executed ÷ planned makespan, the settle times and re-approaches from the
execution log ("settled" records), and the failure if any.  Runs one after another at the
given speed-up (a loaded 2-core machine sustains 10x for paper_mission1/2).
"""

from __future__ import annotations

import math
import re
import statistics
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from bench.report import RESULTS, machine, median, update_section, write_csv
from mortar.paths import ROOT

DEFAULT_CSV = RESULTS / "realism.csv"


def sweep_csv_of(csv_path: Path) -> Path:
    """The sweep's CSV beside the runs' CSV (realism.csv -> realism_sweep.csv)."""
    return csv_path.with_name(csv_path.stem + "_sweep.csv")
SETTLE_RE = re.compile(r"^([\w ]+): ([\d.]+) s,.*?(?:reapproaches|approaches) (\d+)")


@dataclass
class Run:
    mission: str
    flavour: str
    seed: int
    param: str
    value: float
    ok: bool
    wall_ok: bool
    placed: int
    planned: int
    worst_error_m: float
    mean_error_m: float
    ratio: float
    settles: int
    settle_median_s: float
    settle_p90_s: float
    settle_max_s: float
    reapproaches: int
    wall_s: float
    failure: str
    settle_times: str = ""          # ';'-joined, for the distribution


def fly_once(mission, plan, flavour: str, realism, speedup: float, param: str, value: float
             ) -> Run:
    from executive.demo import fly_in_mock
    from executive.log import read_log

    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="mortar-bench-") as tmp:
        result = fly_in_mock(mission, plan, Path(tmp), speedup, flavour, progress=False,
                             say=lambda _s: None, realism=realism)
        log_path = Path(tmp) / "execution.jsonl"
        records = read_log(log_path) if log_path.exists() else []
    wall_s = time.monotonic() - t0
    times, re_n = [], 0
    for r in records:
        if r.event == "settled" and r.detail:
            m = SETTLE_RE.match(r.detail)
            if m and m.group(1) != "drive":        # UAV settles (a drive's time is the drive)
                times.append(float(m.group(2)))
                re_n += int(m.group(3))
            elif m:
                re_n += max(0, int(m.group(3)) - 1)  # UGV re-approaches
    s = result.summary
    wall = s.wall if s else None
    errors = [x["error_m"] for x in wall["slots"] if x["error_m"] is not None] if wall else []
    failure = result.refused or (s.failure if s else "") or \
        ("" if result.ok else "wall not right")
    times_sorted = sorted(times)
    return Run(mission.name, flavour, realism.seed, param, value, result.ok,
               bool(wall and wall.get("ok")), s.bricks_placed_count if s else 0,
               len(plan.bricks), max(errors) if errors else math.nan,
               statistics.fmean(errors) if errors else math.nan,
               s.ratio if s and s.ratio is not None else math.nan, len(times),
               median(times), _pct(times_sorted, 0.9), max(times) if times else math.nan,
               re_n, round(wall_s, 1), failure[:200], ";".join(f"{t:.2f}" for t in times))


def _pct(xs: list[float], q: float) -> float:
    if not xs:
        return math.nan
    return xs[min(len(xs) - 1, int(math.ceil(q * len(xs))) - 1)]


def plan_of(mission):
    from planner.check import check_plan
    from planner.solvers import plan_mission

    plan = plan_mission(mission, "gpgp")[0]
    problems = check_plan(mission, plan)
    if problems:
        raise RuntimeError(f"the gpgp plan of {mission.name} violates the model: {problems[0]}")
    return plan


def main(missions: list[str], flavours: list[str], seeds: list[int], speedup: float,
         sweep_param: str, sweep_values: list[float], sweep_seeds: list[int],
         sweep_mission: str, sweep_flavour: str, csv_path: Path, sweep_csv: Path,
         out: str | None, command: str, say=None, section: str = "realism") -> int:
    from planner.mission import load_mission
    from sitl_mock.realism import Realism

    say = say or (lambda text: print(text, flush=True))
    started = time.monotonic()
    runs: list[Run] = []
    for name in missions:
        mission = load_mission(_mission_path(name))
        plan = plan_of(mission)
        for flavour in flavours:
            for seed in seeds:
                r = fly_once(mission, plan, flavour, Realism(seed=seed), speedup, "default", 0.0)
                runs.append(r)
                say(_line(r))
    sweep: list[Run] = []
    if sweep_values:
        mission = load_mission(_mission_path(sweep_mission))
        plan = plan_of(mission)
        for value in sweep_values:
            for seed in sweep_seeds:
                realism = Realism(seed=seed).with_changes(**{sweep_param: value})
                r = fly_once(mission, plan, sweep_flavour, realism, speedup, sweep_param, value)
                sweep.append(r)
                say(_line(r))
    if runs:
        say(f"per-run CSV: {write_csv(runs, csv_path)}")
    if sweep:
        say(f"sweep CSV: {write_csv(sweep, sweep_csv)}")
    body = report(runs, sweep, speedup, command, time.monotonic() - started, section)
    if out:
        say(f"section '{section}' of {update_section(section, body, out)} rewritten")
    else:
        say(body)
    return 0


def _mission_path(name: str) -> Path:
    p = Path(name)
    if p.suffix in (".yaml", ".yml") and p.exists():
        return p
    return ROOT / "configs" / "missions" / f"{name}.yaml"


def _line(r: Run) -> str:
    what = f"{r.param}={r.value:g}" if r.param != "default" else "defaults"
    return (f"{r.mission} {r.flavour} seed {r.seed} {what}: {'OK' if r.ok else 'FAILED'} "
            f"{r.placed}/{r.planned} bricks, worst slot {100 * r.worst_error_m:.1f} cm, ratio "
            f"{r.ratio:.3f}, settles {r.settles} (median {r.settle_median_s:.2f} s, max "
            f"{r.settle_max_s:.2f} s), re-approaches {r.reapproaches}, {r.wall_s:.0f} s wall"
            + (f" — {r.failure}" if r.failure else ""))


def _finite_max(xs) -> float:
    xs = [x for x in xs if x is not None and math.isfinite(x)]
    return max(xs) if xs else math.nan


def read_runs(path: Path) -> list[Run]:
    """Rows of a CSV written by this benchmark, back as Runs (to re-render a report)."""
    from bench.report import read_csv_rows
    return read_csv_rows(Run, path)


def _cm(x: float) -> str:
    return "–" if x is None or not math.isfinite(x) else f"{100 * x:.1f}"


def report(runs: list[Run], sweep: list[Run], speedup: float, command: str,
           elapsed_s: float, section: str = "realism") -> str:
    title = "the plan flown in the mock as real autopilots behave"
    lines = [f"## {section.capitalize()}: {title}" if section == "realism" else
             f"### {section}: {title}", "",
             f"Measured by `{command}` in {elapsed_s / 60:.0f} min at {speedup:g}x speed-up on "
             f"{machine()} (shared with other jobs). Realism defaults: "
             f"{_defaults()}. Every run flies the gpgp plan with the executive through "
             "preflight (telemetry requested, ground learned), with the mock's world checking "
             "the true brick poses. Raw rows: the CSV named below the command.", ""]
    if runs:
        lines += ["| mission | flavour | runs | wall right | bricks placed | worst true slot "
                  "error (cm) | mean slot error (cm) | executed ÷ planned makespan (min–max) "
                  "| UAV settles | settle time median / p90 / max (s) | re-approaches per run (UAV + UGV) |",
                  "|---|---|---|---|---|---|---|---|---|---|---|"]
        groups: dict[tuple[str, str], list[Run]] = {}
        for r in runs:
            groups.setdefault((r.mission, r.flavour), []).append(r)
        for (mission, flavour), rs in groups.items():
            times = sorted(float(t) for r in rs for t in r.settle_times.split(";") if t)
            ratios = [r.ratio for r in rs if math.isfinite(r.ratio)]
            right = sum(r.wall_ok for r in rs)
            lines.append(
                f"| {mission} | {flavour} | {len(rs)} | {right}/{len(rs)} "
                f"({100 * right / len(rs):.0f} %) | {sum(r.placed for r in rs)}/"
                f"{sum(r.planned for r in rs)} | {_cm(_finite_max(r.worst_error_m for r in rs))} | "
                f"{_cm(statistics.fmean([r.mean_error_m for r in rs if math.isfinite(r.mean_error_m)] or [math.nan]))} | "
                + (f"{statistics.median(ratios):.3f} ({min(ratios):.3f}–{max(ratios):.3f})"
                   if ratios else "–")
                + f" | {len(times)} | {median(times):.2f} / {_pct(times, 0.9):.2f} / "
                  f"{(max(times) if times else math.nan):.2f} | "
                  f"{statistics.fmean([r.reapproaches for r in rs]):.1f} |")
        fails = [r for r in runs if not r.ok]
        if fails:
            lines += ["", "Failed runs:", ""]
            lines += [f"- {r.mission} {r.flavour} seed {r.seed}: {r.failure}" for r in fails]
    if sweep:
        p = sweep[0].param
        lines += ["", f"### Release accuracy and completion against `{p}` "
                      f"({sweep[0].mission}, {sweep[0].flavour}, "
                      f"{len({r.seed for r in sweep})} seed(s) per value)", "",
                  f"| {p} | runs | wall right | bricks placed | worst true slot error (cm) | "
                  "mean slot error (cm) | executed ÷ planned | re-approaches per run | "
                  "settle time median (s) | failures |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        values: dict[float, list[Run]] = {}
        for r in sweep:
            values.setdefault(r.value, []).append(r)
        for v, rs in sorted(values.items()):
            times = [float(t) for r in rs for t in r.settle_times.split(";") if t]
            ratios = [r.ratio for r in rs if math.isfinite(r.ratio)]
            errs = [r.mean_error_m for r in rs if math.isfinite(r.mean_error_m)]
            why = "; ".join(sorted({r.failure[:90] for r in rs if r.failure})) or "–"
            lines.append(
                f"| {v:g} | {len(rs)} | {sum(r.wall_ok for r in rs)}/{len(rs)} | "
                f"{sum(r.placed for r in rs)}/{sum(r.planned for r in rs)} | "
                f"{_cm(_finite_max(r.worst_error_m for r in rs))} | "
                f"{_cm(statistics.fmean(errs) if errs else math.nan)} | "
                f"{(statistics.median(ratios) if ratios else math.nan):.3f} | "
                f"{statistics.fmean([r.reapproaches for r in rs]):.1f} | "
                f"{median(times):.2f} | {why} |")
    return "\n".join(lines) + "\n"


def _defaults() -> str:
    from sitl_mock.realism import Realism
    return Realism().describe().rsplit(", seed", 1)[0]
