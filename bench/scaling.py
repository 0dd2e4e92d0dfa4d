"""Scaling: planning time and peak memory of every solver from 10 to 200 bricks, 3 to 10 agents.

Each solve runs in a fresh (spawned) process so that its memory is its own: peak RSS of
that process (CP-SAT's C++ memory included) and the growth of the peak during the solve;
for the Python solvers also tracemalloc's peak of Python allocations, from a second solve
(tracemalloc slows Python down, so the timed solve runs without it).  Exact runs within a
time limit and reports its best bound and proven gap.  A plot of time against size goes to
docs/, a section to docs/BENCHMARKS.md.
"""

from __future__ import annotations

import math
import multiprocessing
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from bench import missions as gen
from bench.report import (RESULTS, SolverSpec, gpgp_available, machine, num, pct,
                          update_section, write_csv)

SIZES = (10, 20, 50, 100, 200)
AGENTS = (3, 4, 6, 10)
SOLVERS = (SolverSpec("gpgp", "gpgp", "mortar"), SolverSpec("gpgp-paper", "gpgp", "paper"),
           SolverSpec("auction", "auction", "mortar"), SolverSpec("exact", "exact"),
           SolverSpec("cpsat-cold", "exact", params=(("hint", False),)))
DEFAULT_SOLVERS = ("gpgp", "gpgp-paper", "auction", "exact")
DEFAULT_CSV = RESULTS / "scaling.csv"
DEFAULT_PLOT = Path(__file__).resolve().parent.parent / "docs" / "scaling.png"
SECTION = "scaling"
ZONES_SECTION = "scaling-zones"
ZONES_CSV = RESULTS / "scaling-zones.csv"
ZONES_PLOT = Path(__file__).resolve().parent.parent / "docs" / "scaling-zones.png"
ZONE_TARGET_TIME_S, ZONE_TARGET_GAP = 6.0, 0.02      # issue 10: a tenth of 60 s, 2 %
TARGET_SIZES, TARGET_AGENTS, TARGET_TIME_S = (100, 200), (6, 10), 10.0


@dataclass(frozen=True)
class Measurement:
    bricks: int
    agents: int
    uavs: int
    ugvs: int
    seed: int
    alpha: float
    beta: float
    gamma: float
    solver: str
    engine: str
    variant: str
    objective: float
    quality: float
    makespan_s: float
    cost: float
    time_s: float
    peak_rss_mb: float          # peak resident memory of the solving process
    rss_growth_mb: float        # how much the solve raised that peak
    python_peak_mb: float       # tracemalloc peak of the Python solvers (second solve)
    status: str
    proven_optimal: bool
    best_bound: float
    proven_gap: float
    hint_source: str
    check_ok: bool
    violations: int
    error: str
    first_violation: str
    model: str = "chain"        # domain model: the paper's chain or mortar's zones


def _rss_mb() -> float:
    import resource
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0   # Linux: KiB


def measure(bricks: int, agents: int, seed: int, criteria: tuple[float, float, float],
            solver: SolverSpec, time_limit: float, python_memory: bool = True,
            model: str = "chain") -> Measurement:
    """One solve of one scaling mission, in this process (run it in a fresh one)."""
    import tracemalloc

    from planner.check import check_plan
    from planner.problem import derive_problem
    from planner.solvers import SolveOptions, plan_mission

    spec = gen.scaling_spec(seed, bricks, agents)
    mission = gen.load(gen.generate(spec)).with_criteria(*criteria)
    problem = derive_problem(mission, model=model)
    options = SolveOptions(variant=solver.variant, seed=0,
                           time_limit_s=time_limit if solver.engine == "exact" else None,
                           params=dict(solver.params))
    base = dict(bricks=bricks, agents=agents, uavs=spec.uavs, ugvs=spec.ugvs, seed=seed,
                alpha=criteria[0], beta=criteria[1], gamma=criteria[2], solver=solver.label,
                engine=solver.engine, variant=solver.variant)
    from planner.solvers import engine

    engine(solver.engine)                    # imports happen before the clock starts
    if solver.engine == "exact":
        import ortools.sat.python.cp_model  # noqa: F401
    before = _rss_mb()
    try:
        started = time.perf_counter()
        plan, result = plan_mission(mission, solver.engine, options, problem=problem)
        elapsed = time.perf_counter() - started
    except Exception as exc:  # noqa: BLE001 - reported, never hidden
        return failed(base, f"{type(exc).__name__}: {exc}", model)
    peak = _rss_mb()
    py_peak = math.nan
    if python_memory and solver.engine != "exact":
        tracemalloc.start()
        plan_mission(mission, solver.engine, options, problem=problem)
        py_peak = tracemalloc.get_traced_memory()[1] / 2 ** 20
        tracemalloc.stop()
    violations = check_plan(mission, plan)
    info = result.info
    m = plan.metrics
    bound = info.get("best_bound")
    return Measurement(
        **base, objective=m.objective, quality=m.quality, makespan_s=m.makespan_s, cost=m.cost,
        time_s=elapsed, peak_rss_mb=peak, rss_growth_mb=max(0.0, peak - before),
        python_peak_mb=py_peak, status=str(info.get("status", "")),
        proven_optimal=bool(info.get("proven_optimal", False)),
        best_bound=float(bound) if bound is not None else math.nan,
        proven_gap=float(info["gap"]) if info.get("gap") is not None else math.nan,
        hint_source=str(info.get("source", "")), check_ok=not violations,
        violations=len(violations), error="",
        first_violation=violations[0] if violations else "", model=model)


def failed(base: dict[str, Any], error: str, model: str = "chain") -> Measurement:
    nan = math.nan
    return Measurement(**base, objective=nan, quality=nan, makespan_s=nan, cost=nan, time_s=nan,
                       peak_rss_mb=nan, rss_growth_mb=nan, python_peak_mb=nan, status="",
                       proven_optimal=False, best_bound=nan, proven_gap=nan, hint_source="",
                       check_ok=False, violations=0, error=error, first_violation="",
                       model=model)


def _child(conn, args) -> None:
    try:
        conn.send(asdict(measure(*args)))
    except BaseException as exc:  # noqa: BLE001 - the parent records it
        conn.send({"error": f"{type(exc).__name__}: {exc}"})
    finally:
        conn.close()


def measure_isolated(bricks: int, agents: int, seed: int, criteria, solver: SolverSpec,
                     time_limit: float, timeout_s: float, python_memory: bool = True,
                     model: str = "chain") -> Measurement:
    """`measure` in a fresh spawned process, killed after `timeout_s`."""
    ctx = multiprocessing.get_context("spawn")
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(child, (bricks, agents, seed, criteria, solver,
                                                     time_limit, python_memory, model)))
    proc.start()
    child.close()
    spec = gen.scaling_spec(seed, bricks, agents)
    base = dict(bricks=bricks, agents=agents, uavs=spec.uavs, ugvs=spec.ugvs, seed=seed,
                alpha=criteria[0], beta=criteria[1], gamma=criteria[2], solver=solver.label,
                engine=solver.engine, variant=solver.variant)
    try:
        if parent.poll(timeout_s):
            data = parent.recv()
        else:
            data = {"error": f"timeout: no result within {timeout_s:g} s (process killed)"}
    except EOFError:
        data = {"error": "the solving process died without a result"}
    finally:
        if proc.is_alive():
            proc.kill()
        proc.join()
    if set(data) == {"error"}:
        return failed(base, data["error"], model)
    return Measurement(**data)


def run(sizes=SIZES, agents=AGENTS, solvers=None, seed: int = 0,
        criteria=((0.5, 0.35, 0.15),), exact_limit: float = 60.0,
        heuristic_timeout: float = 900.0, python_memory: bool = True,
        progress=print, csv_path: str | Path | None = None, model: str = "chain",
        ) -> list[Measurement]:
    solvers = list(SOLVERS if solvers is None else solvers)
    out: list[Measurement] = []
    for crit in criteria:
        for n in sizes:
            for a in agents:
                cell = []
                for s in solvers:
                    timeout = exact_limit + 120.0 if s.engine == "exact" else heuristic_timeout
                    m = measure_isolated(n, a, seed, crit, s, exact_limit, timeout,
                                         python_memory, model)
                    out.append(m)
                    cell.append(m)
                if csv_path:
                    write_csv(out, csv_path)
                if progress:
                    progress(_cell_line(n, a, crit, cell))
    return out


def _cell_line(n: int, a: int, crit, cell: list[Measurement]) -> str:
    parts = []
    for m in cell:
        if m.error:
            parts.append(f"{m.solver} ERROR {m.error[:60]}")
            continue
        extra = ""
        if m.engine == "exact":
            extra = f" {'proven' if m.proven_optimal else 'gap≤' + pct(m.proven_gap)}"
        parts.append(f"{m.solver} {m.time_s:.2f} s F={m.objective:.4f}{extra}"
                     f"{'' if m.check_ok else ' CHECK FAILED'}")
    return f"{n:>4} bricks {a:>2} agents {_crit(crit)} | " + " | ".join(parts)


def _crit(c) -> str:
    return "(" + ", ".join(f"{x:g}" for x in c) + ")"


def plot(rows: list[Measurement], path: str | Path) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    crits = sorted({(r.alpha, r.beta, r.gamma) for r in rows}, reverse=True)
    fig, axes = plt.subplots(1, len(crits), figsize=(7.5 * len(crits), 5), squeeze=False)
    styles = {"gpgp": "o-", "gpgp-paper": "s--", "auction": "^-.", "exact": "D:",
              "cpsat-cold": "x:"}
    colours = {3: "tab:blue", 4: "tab:orange", 6: "tab:green", 10: "tab:red"}
    for ax, crit in zip(axes[0], crits):
        rs = [r for r in rows if (r.alpha, r.beta, r.gamma) == crit and not r.error]
        for label in dict.fromkeys(r.solver for r in rs):
            for a in sorted({r.agents for r in rs}):
                pts = sorted((r.bricks, r.time_s) for r in rs if r.solver == label
                             and r.agents == a)
                if pts:
                    ax.plot([p[0] for p in pts], [max(p[1], 1e-4) for p in pts],
                            styles.get(label, "x-"), color=colours.get(a), alpha=0.85,
                            label=f"{label}, {a} agents", markersize=4)
        ax.axhline(TARGET_TIME_S, color="grey", lw=0.8)
        ax.set_xscale("log")
        sizes = sorted({r.bricks for r in rs})
        ax.set_xticks(sizes, [str(x) for x in sizes])
        ax.minorticks_off()
        ax.set_yscale("log")
        ax.set_xlabel("bricks")
        ax.set_ylabel("planning time (s)")
        ax.set_title(f"planning time, criteria {_crit(crit)}")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=6, ncol=2)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def markdown(rows: list[Measurement], command: str, exact_limit: float, elapsed_s: float,
             plot_path: str | Path | None, csv_path: str | Path | None = DEFAULT_CSV) -> str:
    crits = sorted({(r.alpha, r.beta, r.gamma) for r in rows}, reverse=True)
    labels = list(dict.fromkeys(r.solver for r in rows))
    lines = ["## Scaling: planning time and memory", "",
             f"Command: `{command}`; CP-SAT time limit {exact_limit:g} s; whole run "
             f"{elapsed_s:.0f} s.", f"Machine: {machine()}. Other jobs shared the machine, so "
             "times carry some noise.", "",
             "One seeded mission per cell (bricks × agents; teams: 3 = 2 UAVs + 1 UGV, "
             "4 = 3 + 1, 6 = 4 + 2, 10 = 7 + 3). Time = wall-clock solve time; memory = peak "
             "RSS of the fresh solving process (imports included, CP-SAT's native memory "
             "included) and, for the Python solvers, tracemalloc's peak of Python "
             "allocations during the solve. Exact = CP-SAT warm-started with the auction's "
             "plan improved by one-brick local search; its bound gives the proven gap. "
             "cpsat-cold (when run) = the same model without that warm start."]
    if plot_path:
        lines += ["", f"![planning time against size]({Path(plot_path).name})"]
    for crit in crits:
        rs = [r for r in rows if (r.alpha, r.beta, r.gamma) == crit]
        lines += ["", f"### Criteria {_crit(crit)}", "",
                  "| bricks | agents | " + " | ".join(f"{lb} time" for lb in labels)
                  + " | " + " | ".join(f"{lb} F" for lb in labels)
                  + " | CP-SAT status (proven gap) |",
                  "|---|---|" + "---|" * (2 * len(labels) + 1)]
        for n in sorted({r.bricks for r in rs}):
            for a in sorted({r.agents for r in rs}):
                cell = {r.solver: r for r in rs if r.bricks == n and r.agents == a}
                if not cell:
                    continue
                times = [_t(cell.get(lb)) for lb in labels]
                fs = [_f(cell.get(lb)) for lb in labels]
                status = " / ".join(f"{lb}: {_status(cell[lb])}" for lb in ("exact", "cpsat-cold")
                                    if lb in cell) or "–"
                lines.append(f"| {n} | {a} | " + " | ".join(times) + " | " + " | ".join(fs)
                             + f" | {status} |")
        lines += ["", "Memory (peak RSS of the solving process / Python peak by tracemalloc):",
                  "", "| bricks | agents | " + " | ".join(labels) + " |",
                  "|---|---|" + "---|" * len(labels)]
        for n in sorted({r.bricks for r in rs}):
            for a in sorted({r.agents for r in rs}):
                cell = {r.solver: r for r in rs if r.bricks == n and r.agents == a}
                if cell:
                    lines.append(f"| {n} | {a} | " + " | ".join(_mem(cell.get(lb))
                                                               for lb in labels) + " |")
        lines += ["", *target_lines(rs)]
    return "\n".join(lines + _footer(rows, csv_path))


def target_lines(rs: list[Measurement]) -> list[str]:
    """Issue 4's scale target: gpgp under 10 s and at least CP-SAT's best plan (same limit)."""
    cold = any(r.solver == "cpsat-cold" for r in rs)
    out = [f"Scale target (gpgp at {'/'.join(map(str, TARGET_SIZES))} bricks with "
           f"{'/'.join(map(str, TARGET_AGENTS))} agents: under {TARGET_TIME_S:g} s and F at "
           "least that of the best plan CP-SAT finds within its limit):", "",
           "| bricks | agents | gpgp time | gpgp F | CP-SAT best F | CP-SAT bound | "
           + ("CP-SAT cold F | " if cold else "") + "time < 10 s | F ≥ CP-SAT |",
           "|---|---|---|---|---|---|---|---|" + ("---|" if cold else "")]
    any_cell = False
    for n in TARGET_SIZES:
        for a in TARGET_AGENTS:
            def pick(label):
                return next((r for r in rs if r.bricks == n and r.agents == a
                             and r.solver == label), None)
            g, e, c = pick("gpgp"), pick("exact"), pick("cpsat-cold")
            if g is None:
                continue
            any_cell = True
            best = max((x for x in (e, c) if x is not None and x.check_ok),
                       key=lambda x: x.objective, default=None)
            fast = g.check_ok and g.time_s < TARGET_TIME_S
            good = best is not None and g.check_ok and g.objective >= best.objective - 1e-9
            bound = min((x.best_bound for x in (e, c) if x is not None and x.check_ok
                         and math.isfinite(x.best_bound)), default=math.nan)
            out.append(f"| {n} | {a} | {_t(g)} | {_f(g)} | {_f(best)} | {num(bound, 4)} | "
                       + (f"{_f(c)} | " if cold else "")
                       + f"{'yes' if fast else 'NO'} | "
                       f"{('yes' if good else 'NO') if best else '–'} |")
    if not any_cell:
        return ["Scale target: no gpgp run at 100/200 bricks with 6/10 agents in this run."]
    return out


def zones_markdown(rows: list[Measurement], command: str, exact_limit: float, elapsed_s: float,
                   plot_path: str | Path | None, csv_path: str | Path | None) -> str:
    """The zone model's scaling section with issue 10's targets."""
    crits = sorted({(r.alpha, r.beta, r.gamma) for r in rows}, reverse=True)
    lines = ["## Scaling under the zone model", "",
             f"Command: `{command}`; CP-SAT time limit {exact_limit:g} s; whole run "
             f"{elapsed_s:.0f} s.", f"Machine: {machine()}. Other jobs shared the machine, so "
             "times carry noise.", "",
             "The same seeded missions as the chain's scaling table, planned under the zone "
             "model (no offset chain; piles and wall sections are one-at-a-time zones). "
             "Best F = the best F any solver found in the cell; gap = (best − F) / best. "
             f"Targets: gpgp F ≥ CP-SAT's {exact_limit:g}-s incumbent in at most "
             f"{ZONE_TARGET_TIME_S:g} s, gpgp's mean gap ≤ {100 * ZONE_TARGET_GAP:g} %, gpgp "
             "never below the auction."]
    if plot_path:
        lines += ["", f"![planning time against size, zone model]({Path(plot_path).name})"]
    for crit in crits:
        rs = [r for r in rows if (r.alpha, r.beta, r.gamma) == crit]
        lines += ["", f"### Criteria {_crit(crit)}", "",
                  "| bricks | agents | gpgp time | gpgp F (makespan) | auction F (makespan) | "
                  "CP-SAT F (makespan) | CP-SAT status (proven gap) | gpgp gap to best | "
                  f"gpgp ≥ CP-SAT in ≤ {ZONE_TARGET_TIME_S:g} s | gpgp ≥ auction |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        gaps = []
        for n in sorted({r.bricks for r in rs}):
            for a in sorted({r.agents for r in rs}):
                cell = {r.solver: r for r in rs if r.bricks == n and r.agents == a}
                g, au, e = cell.get("gpgp"), cell.get("auction"), cell.get("exact")
                if g is None:
                    continue
                ok = [x for x in cell.values() if x.check_ok]
                best = max((x.objective for x in ok), default=math.nan)
                gap = (best - g.objective) / abs(best) if g.check_ok and best else math.nan
                if math.isfinite(gap):
                    gaps.append(gap)
                vs_e = ("–" if e is None or not e.check_ok else
                        "yes" if g.check_ok and g.objective >= e.objective - 1e-9
                        and g.time_s <= ZONE_TARGET_TIME_S else "NO")
                vs_a = ("–" if au is None or not au.check_ok else
                        "yes" if g.check_ok and g.objective >= au.objective - 1e-9 else "NO")
                lines.append(f"| {n} | {a} | {_t(g)} | {_fm(g)} | {_fm(au)} | {_fm(e)} | "
                             f"{_status(e) if e else '–'} | {pct(gap)} | {vs_e} | {vs_a} |")
        if gaps:
            mean = sum(gaps) / len(gaps)
            lines += ["", f"gpgp's mean gap to the best F found: {pct(mean)} over {len(gaps)} "
                          f"cells (target ≤ {100 * ZONE_TARGET_GAP:g} %: "
                          f"{'met' if mean <= ZONE_TARGET_GAP else 'NOT met'})."]
    return "\n".join(lines + _footer(rows, csv_path))


def _fm(r: Measurement | None) -> str:
    return "–" if r is None or r.error else f"{r.objective:.4f} ({r.makespan_s:.0f} s)"


def _status(r: Measurement) -> str:
    if r.error:
        return "error"
    return "OPTIMAL" if r.proven_optimal else f"{r.status} (≤ {pct(r.proven_gap)})"


def read_csv(path: str | Path) -> list[Measurement]:
    """Measurements back from a scaling CSV (to re-render the report)."""
    import csv
    from dataclasses import fields

    kinds = {f.name: f.type for f in fields(Measurement)}
    out = []
    with open(path, newline="", encoding="utf-8") as f:
        for row in csv.DictReader(f):
            values = {}
            for k, v in row.items():
                t = kinds[k]
                if t == "int":
                    values[k] = int(v)
                elif t == "float":
                    values[k] = float(v) if v != "" else math.nan
                elif t == "bool":
                    values[k] = v == "True"
                else:
                    values[k] = v
            out.append(Measurement(**values))
    return out


def _t(r: Measurement | None) -> str:
    if r is None:
        return "–"
    if r.error:
        return "timeout" if r.error.startswith("timeout") else "error"
    return f"{r.time_s:.3f} s" + ("" if r.check_ok else " (check FAILED)")


def _f(r: Measurement | None) -> str:
    return "–" if r is None or r.error else f"{r.objective:.4f}"


def _mem(r: Measurement | None) -> str:
    if r is None or r.error:
        return "–"
    py = "" if math.isnan(r.python_peak_mb) else f" / {r.python_peak_mb:.1f} MB"
    return f"{r.peak_rss_mb:.0f} MB{py}"


def solver_specs(names: list[str] | None = None) -> list[SolverSpec]:
    specs = [s for s in SOLVERS if s.engine != "gpgp" or gpgp_available()]
    names = names or list(DEFAULT_SOLVERS)
    if names:
        unknown = set(names) - {s.label for s in SOLVERS}
        if unknown:
            raise ValueError(f"unknown solver(s) {', '.join(sorted(unknown))} "
                             f"(expected {', '.join(s.label for s in SOLVERS)})")
        specs = [s for s in specs if s.label in names]
    return specs


def main(sizes=SIZES, agents=AGENTS, solvers: list[str] | None = None, seed: int = 0,
         criteria=((0.5, 0.35, 0.15),), exact_limit: float = 60.0,
         heuristic_timeout: float = 900.0, python_memory: bool = True,
         csv_path: str | Path | None = DEFAULT_CSV, plot_path: str | Path | None = DEFAULT_PLOT,
         out: str | Path | None = None, command: str = "", model: str = "chain") -> int:
    if model == "both":
        return max(main(sizes, agents, solvers, seed, criteria, exact_limit, heuristic_timeout,
                        python_memory, csv_path, plot_path, out, command, "chain"),
                   main(sizes, agents, solvers, seed, criteria, exact_limit, heuristic_timeout,
                        python_memory, None, None, out, command, "zones"))
    if model == "zones":
        return _main_zones(sizes, agents, solvers, seed, criteria, exact_limit,
                           heuristic_timeout, python_memory, csv_path or ZONES_CSV,
                           plot_path or ZONES_PLOT, out, command)
    specs = solver_specs(solvers)
    print(f"scaling: sizes {list(sizes)} × agents {list(agents)}; "
          f"{', '.join(s.label for s in specs)}; CP-SAT limit {exact_limit:g} s", flush=True)
    started = time.perf_counter()
    rows = run(sizes, agents, specs, seed, criteria, exact_limit, heuristic_timeout,
               python_memory, progress=lambda line: print(line, flush=True), csv_path=csv_path)
    elapsed = time.perf_counter() - started
    if plot_path:
        plot(rows, plot_path)
        print(f"wrote {plot_path}", file=sys.stderr)
    body = markdown(rows, command or "mortar bench scaling", exact_limit, elapsed, plot_path,
                    csv_path)
    print()
    print(body)
    if out:
        update_section(SECTION, body, out)
        print(f"updated section '{SECTION}' of {out}", file=sys.stderr)
    return 1 if any(not r.check_ok for r in rows) else 0


def _main_zones(sizes, agents, solvers, seed, criteria, exact_limit, heuristic_timeout,
                python_memory, csv_path, plot_path, out, command) -> int:
    specs = solver_specs(solvers or ["gpgp", "auction", "exact"])
    print(f"scaling (zone model): sizes {list(sizes)} × agents {list(agents)}; "
          f"{', '.join(s.label for s in specs)}; CP-SAT limit {exact_limit:g} s", flush=True)
    started = time.perf_counter()
    rows = run(sizes, agents, specs, seed, criteria, exact_limit, heuristic_timeout,
               python_memory, progress=lambda line: print(line, flush=True), csv_path=csv_path,
               model="zones")
    elapsed = time.perf_counter() - started
    if plot_path:
        plot(rows, plot_path)
    body = zones_markdown(rows, command or "mortar bench scaling --model zones", exact_limit,
                          elapsed, plot_path, csv_path)
    print()
    print(body)
    if out:
        update_section(ZONES_SECTION, body, out)
        print(f"updated section '{ZONES_SECTION}' of {out}", file=sys.stderr)
    return 1 if any(not r.check_ok for r in rows) else 0


def _footer(rows, csv_path) -> list[str]:
    """The closing lines of a scaling report: failed plans and where the raw rows are."""
    bad = [r for r in rows if not r.check_ok]
    lines = ["", f"Plans failing the checker, solver errors or timeouts: {len(bad)}."]
    for r in bad[:20]:
        lines.append(f"- {r.bricks} bricks, {r.agents} agents, {r.solver}: "
                     f"{r.error or r.first_violation}")
    if csv_path:
        from bench.table1 import _rel
        lines += ["", f"Per-solve results: `{_rel(csv_path)}`."]
    return lines
