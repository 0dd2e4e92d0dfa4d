"""Shared benchmark plumbing: which solvers exist, running one checked solve, the machine,
CSV output and the marked sections of docs/BENCHMARKS.md."""

from __future__ import annotations

import csv
import importlib
import math
import os
import platform
import re
import statistics
import traceback
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Iterable

from mortar.paths import ROOT
from planner.check import check_plan
from planner.mission import Mission
from planner.problem import Problem
from planner.solvers import SolveOptions, plan_mission

DOC = ROOT / "docs" / "BENCHMARKS.md"
RESULTS = ROOT / "bench" / "results"


@dataclass(frozen=True)
class SolverSpec:
    """One row of a benchmark: an engine with a variant."""

    label: str
    engine: str
    variant: str = "mortar"
    params: tuple[tuple[str, object], ...] = ()   # engine parameters (SolveOptions.params)


def gpgp_available() -> bool:
    try:
        importlib.import_module("planner.gpgp.solver")
    except Exception:  # noqa: BLE001 - absent or broken: the benchmark runs without it
        return False
    return True


@dataclass(frozen=True)
class Outcome:
    """What one solve produced, checked by the independent checker."""

    objective: float
    quality: float
    makespan_s: float
    cost: float
    time_s: float
    violations: tuple[str, ...]
    error: str = ""
    info: dict[str, Any] | None = None

    @property
    def ok(self) -> bool:
        return not self.error and not self.violations


def run_solver(mission: Mission, problem: Problem, spec: SolverSpec,
               options: SolveOptions) -> Outcome:
    """Plan with one solver and check the plan; an exception becomes a reported failure."""
    try:
        plan, result = plan_mission(mission, spec.engine, options, problem=problem)
    except Exception as exc:  # noqa: BLE001 - reported in the results, never hidden
        last = traceback.extract_tb(exc.__traceback__)[-1]
        return Outcome(math.nan, math.nan, math.nan, math.nan, math.nan, (),
                       f"{type(exc).__name__}: {exc} ({Path(last.filename).name}:{last.lineno})")
    m = plan.metrics
    violations = tuple(check_plan(mission, plan))
    return Outcome(m.objective, m.quality, m.makespan_s, m.cost, m.planning_time_s, violations,
                   info=dict(result.info))


def machine() -> str:
    """One line describing the machine the numbers were measured on."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    try:
        import ortools
        ort = f", OR-Tools {ortools.__version__}"
    except Exception:  # noqa: BLE001
        ort = ""
    return (f"{cpu}, {cores} cores available, {platform.system()} {platform.release()}, "
            f"Python {platform.python_version()}{ort}")


def mean_sd(values: Iterable[float]) -> tuple[float, float, int]:
    """Mean and sample standard deviation of the finite values, and their count."""
    xs = [v for v in values if v is not None and math.isfinite(v)]
    if not xs:
        return math.nan, math.nan, 0
    return statistics.fmean(xs), (statistics.stdev(xs) if len(xs) > 1 else 0.0), len(xs)


def median(values: Iterable[float]) -> float:
    xs = [v for v in values if v is not None and math.isfinite(v)]
    return statistics.median(xs) if xs else math.nan


def write_csv(rows: list, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    names = [f.name for f in fields(rows[0])] if rows else []
    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(names)
        for r in rows:
            w.writerow([_cell(getattr(r, n)) for n in names])
    return path


def read_csv_rows(cls, path: str | Path) -> list:
    """Rows of a dataclass of plain fields (int, float, str, bool, or one of them | None)
    back from write_csv: an empty cell is None where the field allows it, else NaN for a
    float and "" for a string."""
    def value(kind: str, text: str) -> Any:
        if text == "" and "None" in kind:
            return None
        if "bool" in kind:
            return text == "True"
        if kind.startswith("int"):
            return int(text)
        if "float" in kind:
            return float(text) if text != "" else math.nan
        return text
    kinds = {f.name: str(f.type) for f in fields(cls)}
    with open(path, newline="", encoding="utf-8") as f:
        return [cls(**{k: value(kinds[k], v) for k, v in row.items()})
                for row in csv.DictReader(f)]


def _cell(v: Any) -> Any:
    if isinstance(v, float):
        return "" if math.isnan(v) else f"{v:.9g}"
    return v


DOC_HEAD = """# Benchmarks

Measured by `mortar bench table1` and `mortar bench scaling`; each command rewrites only
its own section below (between its markers).  Every plan of every run is checked by the
independent plan checker (`planner/check.py`); a failed check or a solver error is
counted in the tables, never dropped.
"""


def update_section(name: str, body: str, path: str | Path = DOC) -> Path:
    """Replace the text between `<!-- BEGIN name -->` and `<!-- END name -->` (or append)."""
    path = Path(path)
    text = path.read_text(encoding="utf-8") if path.exists() else DOC_HEAD
    begin, end = f"<!-- BEGIN {name} -->", f"<!-- END {name} -->"
    block = f"{begin}\n{body.rstrip()}\n{end}"
    pattern = re.compile(re.escape(begin) + r".*?" + re.escape(end), re.S)
    if pattern.search(text):
        text = pattern.sub(lambda _m: block, text)
    else:
        text = text.rstrip() + "\n\n" + block + "\n"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text if text.endswith("\n") else text + "\n", encoding="utf-8")
    return path


def pct(x: float, digits: int = 2) -> str:
    return "–" if x is None or not math.isfinite(x) else f"{100 * x:.{digits}f} %"


def num(x: float, digits: int = 3) -> str:
    return "–" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"
