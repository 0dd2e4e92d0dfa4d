"""The paper's Table I, measured: optimality gaps of gpgp and the auction against CP-SAT.

N seeded paper_mission1-size missions × the paper's five criteria.  Per mission and
criteria the exact solver (CP-SAT) gives F*; every other solver's plan is scored by the
same objective, gap = (F* − F) / F* (F is maximised, so the gap is ≥ 0 and lower is
better, as in the paper).  Raw ratios D/D*, C/C*, Q*/Q and planning times are kept too.
Every plan is checked by `planner.check.check_plan`.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from bench import missions as gen
from bench.report import (RESULTS, SolverSpec, gpgp_available, machine, mean_sd, median, num,
                          pct, run_solver, update_section, write_csv)
from planner.objective import gap as objective_gap
from planner.problem import derive_problem
from planner.solvers import SolveOptions

CRITERIA = ((0.5, 0.35, 0.15), (0.35, 0.15, 0.5), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0),
            (0.0, 0.0, 1.0))
# Table I of the paper (mean, σ of the gap in %), per criteria above.
PAPER = {
    "proposed": ((11.15, 6.26), (6.43, 10.96), (0.0, 0.0), (42.38, 11.54), (2.61, 1.62)),
    "auction": ((8.18, 6.00), (8.10, 3.82), (0.0, 0.0), (2.18, 4.187), (0.0, 0.0)),
}
EXACT = SolverSpec("exact", "exact")
HEURISTICS = (SolverSpec("gpgp", "gpgp", "mortar"), SolverSpec("gpgp-paper", "gpgp", "paper"),
              SolverSpec("auction", "auction", "mortar"),
              SolverSpec("auction-paper", "auction", "paper"))
DEFAULT_CSV = RESULTS / "table1.csv"
SECTION = "table1"
ZONES_CSV = RESULTS / "table1-zones.csv"
ZONES_SECTION = "table1-zones"


@dataclass(frozen=True)
class Row:
    mission: str
    mission_seed: int
    bricks: int
    layers: int
    alpha: float
    beta: float
    gamma: float
    solver: str
    engine: str
    variant: str
    objective: float
    exact_objective: float
    gap: float
    quality: float
    makespan_s: float
    cost: float
    ratio_makespan: float      # D / D*
    ratio_cost: float          # C / C*
    ratio_quality: float       # Q* / Q
    planning_time_s: float
    cpsat_time_s: float        # exact rows: CP-SAT's own solve time
    exact_proven: bool
    check_ok: bool
    violations: int
    error: str
    first_violation: str
    model: str = "chain"       # domain model: the paper's chain or mortar's zones


def _ratio(a: float, b: float) -> float:
    if not (math.isfinite(a) and math.isfinite(b)):
        return math.nan
    if b == 0:
        return 1.0 if a == 0 else math.inf
    return a / b


def solver_specs(include_gpgp: bool | None = None, names: list[str] | None = None
                 ) -> list[SolverSpec]:
    """The heuristic rows to run: gpgp rows only when planner.gpgp.solver imports."""
    gpgp = gpgp_available() if include_gpgp is None else include_gpgp
    specs = [s for s in HEURISTICS if gpgp or s.engine != "gpgp"]
    if names:
        unknown = set(names) - {s.label for s in HEURISTICS}
        if unknown:
            raise ValueError(f"unknown solver row(s) {', '.join(sorted(unknown))} "
                             f"(expected {', '.join(s.label for s in HEURISTICS)})")
        specs = [s for s in specs if s.label in names]
    return specs


def run(seed: int = 1, count: int = 20, time_limit: float = 60.0,
        specs: list[SolverSpec] | None = None, criteria=CRITERIA,
        progress: Callable[[str], None] | None = print,
        csv_path: str | Path | None = None, model: str = "chain") -> list[Row]:
    """Solve every mission × criteria with the exact solver and each heuristic."""
    specs = solver_specs() if specs is None else specs
    rows: list[Row] = []
    for k, generated in enumerate(gen.paper_size_missions(seed, count)):
        base = gen.load(generated)
        started = time.perf_counter()
        per: dict[str, list[str]] = {s.label: [] for s in specs}
        proven, exact_times, bad = 0, [], []
        for crit in criteria:
            mission = base.with_criteria(*crit)
            problem = derive_problem(mission, model=model)
            ex = run_solver(mission, problem, EXACT,
                            SolveOptions(seed=0, time_limit_s=time_limit))
            info = ex.info or {}
            is_proven = bool(info.get("proven_optimal"))
            proven += is_proven
            exact_times.append(ex.time_s)
            outcomes = [(EXACT, ex)] + [(s, run_solver(mission, problem, s,
                                                       SolveOptions(variant=s.variant, seed=0)))
                                        for s in specs]
            for spec, out in outcomes:
                g = objective_gap(ex.objective, out.objective) if ex.ok and out.ok else math.nan
                rows.append(Row(
                    mission=generated.name, mission_seed=generated.spec.seed,
                    bricks=generated.n_bricks, layers=len(generated.layers),
                    alpha=crit[0], beta=crit[1], gamma=crit[2], solver=spec.label,
                    engine=spec.engine, variant=spec.variant, objective=out.objective,
                    exact_objective=ex.objective, gap=g, quality=out.quality,
                    makespan_s=out.makespan_s, cost=out.cost,
                    ratio_makespan=_ratio(out.makespan_s, ex.makespan_s),
                    ratio_cost=_ratio(out.cost, ex.cost),
                    ratio_quality=_ratio(ex.quality, out.quality),
                    planning_time_s=out.time_s,
                    cpsat_time_s=float((out.info or {}).get("solver_time_s", math.nan))
                    if spec.engine == "exact" else math.nan,
                    exact_proven=is_proven, check_ok=out.ok, violations=len(out.violations),
                    error=out.error, first_violation=out.violations[0] if out.violations else "",
                    model=model))
                if not out.ok:
                    bad.append(f"{spec.label}@{_crit(crit)}: "
                               f"{out.error or out.violations[0]}")
                if spec.engine != "exact":
                    per[spec.label].append("err" if not out.ok else f"{100 * g:.1f}")
        if csv_path:
            write_csv(rows, csv_path)
        if progress:
            gaps = "  ".join(f"{label} {'/'.join(v)}" for label, v in per.items())
            progress(f"[{k + 1:>2}/{count}] {generated.name:<18} {generated.n_bricks:>2} bricks "
                     f"{len(generated.layers)} layers | exact {median(exact_times):.3f} s "
                     f"({proven}/{len(criteria)} proven) | gap % {gaps} | "
                     f"{'checks ok' if not bad else 'FAILED: ' + '; '.join(bad)} "
                     f"({time.perf_counter() - started:.1f} s)")
    return rows


def _crit(c) -> str:
    return "(" + ", ".join(f"{x:g}" for x in c) + ")"


@dataclass(frozen=True)
class Cell:
    """Summary of one solver under one criteria."""

    gap_mean: float
    gap_sd: float
    n: int
    failures: int
    ratio_makespan: float
    ratio_cost: float
    ratio_quality: float
    gap_max: float


def summarise(rows: list[Row]) -> dict[tuple[str, tuple[float, float, float]], Cell]:
    out = {}
    keys = sorted({(r.solver, (r.alpha, r.beta, r.gamma)) for r in rows})
    for label, crit in keys:
        rs = [r for r in rows if r.solver == label and (r.alpha, r.beta, r.gamma) == crit]
        m, sd, n = mean_sd(r.gap for r in rs)
        finite = [r.gap for r in rs if math.isfinite(r.gap)]
        out[(label, crit)] = Cell(
            m, sd, n, sum(not r.check_ok for r in rs),
            mean_sd(r.ratio_makespan for r in rs)[0], mean_sd(r.ratio_cost for r in rs)[0],
            mean_sd(r.ratio_quality for r in rs)[0], max(finite) if finite else math.nan)
    return out


def markdown(rows: list[Row], seed: int, count: int, time_limit: float, command: str,
             elapsed_s: float, csv_path: str | Path | None = DEFAULT_CSV,
             model: str = "chain") -> str:
    """The docs/BENCHMARKS.md section of a table1 run."""
    cells = summarise(rows)
    labels = [label for label in ["gpgp", "gpgp-paper", "auction", "auction-paper"]
              if any(r.solver == label for r in rows)]
    crits = sorted({(r.alpha, r.beta, r.gamma) for r in rows}, key=lambda c: CRITERIA.index(c)
                   if c in CRITERIA else 99)
    exact_rows = [r for r in rows if r.solver == "exact"]
    n_exact = len(exact_rows)
    n_proven = sum(r.exact_proven for r in exact_rows)
    failures = [r for r in rows if not r.check_ok]
    lines = [
        "## Table I: optimality gap against the exact optimum" if model == "chain" else
        "## Table I under the zone model: gap against CP-SAT's best plan",
        "",
        *([] if model == "chain" else [
            "The same missions and criteria planned under the zone model (no offset chain; "
            "piles and wall sections one at a time).  CP-SAT rarely proves these optimal "
            "within its limit, so F* is its best plan and a negative gap means the heuristic "
            "beat it.", ""]),
        f"Command: `{command}` — {count} missions (seed {seed}) × {len(crits)} criteria; "
        f"CP-SAT time limit {time_limit:g} s; whole run {elapsed_s:.0f} s.",
        f"Machine: {machine()} (shared with other jobs during the run).",
        "",
        f"F* from the exact solver: proven optimal in {n_proven} of {n_exact} cases"
        + ("." if n_proven == n_exact else " (the rest are its best plan at the time limit, "
           "so those gaps are against a plan, not the optimum)."),
        "Gap = (F* − F) / F* with F = α·Q/Q_max + β·(1 − D/D_ref) + γ·(1 − C/C_ref) "
        "maximised, so 0 is optimal and larger is worse (the paper's convention). "
        "μ = mean, σ = sample standard deviation over the missions.",
        "",
        "| criteria (α, β, γ) | " + " | ".join(labels) + " | paper: proposed | paper: auction |",
        "|---|" + "---|" * (len(labels) + 2),
    ]
    for crit in crits:
        row = [_crit(crit)]
        for label in labels:
            c = cells.get((label, crit))
            if c is None:
                row.append("–")
                continue
            text = f"{pct(c.gap_mean)} ± {pct(c.gap_sd)}"
            if c.failures:
                text += f" ({c.failures} failed)"
            row.append(text)
        if crit in CRITERIA:
            i = CRITERIA.index(crit)
            for key in ("proposed", "auction"):
                m, sd = PAPER[key][i]
                row.append(f"{m:g} % ± {sd:g} %")
        else:
            row += ["–", "–"]
        lines.append("| " + " | ".join(row) + " |")
    lines += ["", "Worst single gap per criteria:", "",
              "| criteria | " + " | ".join(labels) + " |", "|---|" + "---|" * len(labels)]
    for crit in crits:
        lines.append("| " + _crit(crit) + " | " + " | ".join(
            pct(cells[(lb, crit)].gap_max) if (lb, crit) in cells else "–" for lb in labels)
            + " |")
    lines += ["", "Raw ratios (means over the missions): D/D* (makespan), C/C* (cost), "
              "Q*/Q (quality); 1 is the optimum plan's value, above 1 is worse. Under a "
              "criterion that ignores a quantity the optimum's value of it is arbitrary, "
              "so a ratio below 1 there is no contradiction.", "",
              "| criteria | solver | D/D* | C/C* | Q*/Q |", "|---|---|---|---|---|"]
    for crit in crits:
        for label in labels:
            c = cells.get((label, crit))
            if c:
                lines.append(f"| {_crit(crit)} | {label} | {num(c.ratio_makespan)} | "
                             f"{num(c.ratio_cost)} | {num(c.ratio_quality)} |")
    lines += ["", "Planning time per plan (all missions and criteria of this run; exact: "
              "the whole solver including its auction warm start, and CP-SAT's own time):",
              "", "| solver | median | 90th percentile | max |", "|---|---|---|---|"]
    for label in labels + ["exact"]:
        ts = sorted(r.planning_time_s for r in rows if r.solver == label
                    and math.isfinite(r.planning_time_s))
        if ts:
            lines.append(f"| {label} | {_ms(median(ts))} | {_ms(ts[int(0.9 * (len(ts) - 1))])} | "
                         f"{_ms(ts[-1])} |")
    cp = sorted(r.cpsat_time_s for r in exact_rows if math.isfinite(r.cpsat_time_s))
    if cp:
        lines.append(f"| exact: CP-SAT alone | {_ms(median(cp))} | "
                     f"{_ms(cp[int(0.9 * (len(cp) - 1))])} | {_ms(cp[-1])} |")
    lines += ["", "Targets of issue 4:", ""]
    lines += targets(rows, cells, crits)
    lines += ["", f"Plans failing the checker or solver errors: {len(failures)}."]
    for r in failures[:20]:
        lines.append(f"- {r.mission} {r.solver} {_crit((r.alpha, r.beta, r.gamma))}: "
                     f"{r.error or r.first_violation}")
    if csv_path:
        lines += ["", f"Per-plan results: `{_rel(csv_path)}`."]
    return "\n".join(lines)


def targets(rows: list[Row], cells, crits) -> list[str]:
    out = []
    if not any(r.solver == "gpgp" for r in rows):
        return ["- gpgp rows absent (planner.gpgp.solver did not import): targets not measured."]
    worst = max(crits, key=lambda c: cells[("gpgp", c)].gap_mean)
    ok = all(cells[("gpgp", c)].gap_mean <= 0.02 for c in crits)
    out.append(f"- gpgp mean gap ≤ 2 % on every criteria: {'met' if ok else 'NOT met'} "
               f"(worst {pct(cells[('gpgp', worst)].gap_mean)} under {_crit(worst)}).")
    if any(r.solver == "auction" for r in rows):
        worse = [c for c in crits if cells[("gpgp", c)].gap_mean
                 > cells[("auction", c)].gap_mean + 1e-12]
        out.append("- gpgp no worse than the auction on any criteria: "
                   + ("met." if not worse else "NOT met under " + ", ".join(map(_crit, worse))
                      + "."))
    t = median(r.planning_time_s for r in rows if r.solver == "gpgp")
    te = median(r.planning_time_s for r in rows if r.solver == "exact")
    cp = median(r.cpsat_time_s for r in rows if r.solver == "exact")
    out.append(f"- gpgp median planning time < 0.1 s: {'met' if t < 0.1 else 'NOT met'} "
               f"({_ms(t)}; in the same run the exact solver's median is {_ms(te)}, "
               f"CP-SAT's own {_ms(cp)}).")
    return out


def _rel(path: str | Path) -> str:
    from mortar.paths import ROOT

    p = Path(path).resolve()
    return str(p.relative_to(ROOT)) if p.is_relative_to(ROOT) else str(p)


def _ms(t: float) -> str:
    return "–" if not math.isfinite(t) else (f"{1000 * t:.1f} ms" if t < 10 else f"{t:.1f} s")


def main(seed: int = 1, count: int = 20, time_limit: float = 60.0,
         csv_path: str | Path | None = DEFAULT_CSV, out: str | Path | None = None,
         solvers: list[str] | None = None, command: str = "", model: str = "chain") -> int:
    if model == "both":
        return max(main(seed, count, time_limit, csv_path, out, solvers, command, "chain"),
                   main(seed, count, time_limit, None, out, solvers, command, "zones"))
    section = SECTION
    if model == "zones":
        csv_path, section = csv_path or ZONES_CSV, ZONES_SECTION
    specs = solver_specs(names=solvers)
    print(f"table1: {count} missions (seed {seed}) × {len(CRITERIA)} criteria; exact + "
          f"{', '.join(s.label for s in specs)}; CP-SAT limit {time_limit:g} s", flush=True)
    if not any(s.engine == "gpgp" for s in specs) and not solvers:
        print("note: planner.gpgp.solver does not import; gpgp rows are left out",
              file=sys.stderr)
    started = time.perf_counter()
    rows = run(seed, count, time_limit, specs,
               progress=lambda line: print(line, flush=True), csv_path=csv_path, model=model)
    elapsed = time.perf_counter() - started
    body = markdown(rows, seed, count, time_limit, command or "mortar bench table1", elapsed,
                    csv_path, model)
    print()
    print(body)
    if csv_path:
        print(f"\nwrote {csv_path}", file=sys.stderr)
    if out:
        update_section(section, body, out)
        print(f"updated section '{section}' of {out}", file=sys.stderr)
    failed = sum(not r.check_ok for r in rows)
    return 1 if failed else 0
