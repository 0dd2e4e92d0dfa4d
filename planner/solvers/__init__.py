"""Solver engines over one flat problem, and the one way to run any of them.

Each engine is a module with `solve(problem, options) -> SolveResult` and a flag
`SUPPORTS_ZONES` (does it honour the zone model's holds); `plan_mission` derives the
problem from the mission's TÆMS structure — the zone model for variant "mortar", the
paper's chain for "paper" — times the solve and builds the plan file every consumer reads.  Engines: gpgp (decentralized agents), exact (CP-SAT),
auction (iterated auction baseline).
"""

from __future__ import annotations

import importlib
import time
from dataclasses import dataclass, field
from typing import Any

from planner.mission import Mission
from planner.plan import Plan, Schedule, build_plan
from planner.problem import Problem, derive_problem

ENGINES = {
    "gpgp": "planner.gpgp.solver",
    "exact": "planner.solvers.exact",
    "auction": "planner.solvers.auction",
}


@dataclass(frozen=True)
class SolveOptions:
    variant: str = "mortar"            # "mortar" (our improvements) or "paper" (as published)
    seed: int = 0
    time_limit_s: float | None = None  # exact: CP-SAT limit; heuristics: improvement budget
    params: dict[str, Any] = field(default_factory=dict)  # engine-specific tuning
    trace: bool = False                # gpgp: keep the message log
    model: str | None = None           # "chain" | "zones"; None: the variant's default


@dataclass(frozen=True)
class SolveResult:
    schedule: Schedule
    info: dict[str, Any]               # settings and status, written into the plan's solver block
    trace: list[dict[str, Any]] | None = None


class SolverError(Exception):
    """A solver could not produce a plan (with a reason a person can act on)."""


def engine(name: str):
    if name not in ENGINES:
        raise SolverError(f"unknown solver '{name}' (expected one of: {', '.join(ENGINES)})")
    return importlib.import_module(ENGINES[name])


def model_of(variant: str, model: str | None = None) -> str:
    """The domain model to plan with: `model` if given, else the variant's: the zone model
    for mortar (piles and wall sections one robot at a time, the rest in parallel, flown
    with airspace leases), the paper's chain (every pickup waits for the previous one) for
    the paper variant."""
    if model is not None:
        if model not in ("chain", "zones"):
            raise SolverError(f"unknown model '{model}' (expected chain or zones)")
        return model
    if variant not in ("mortar", "paper"):
        raise SolverError(f"unknown variant '{variant}' (expected mortar or paper)")
    return "zones" if variant == "mortar" else "chain"


def _supported(module, name: str, problem: Problem) -> None:
    if problem.zones and not getattr(module, "SUPPORTS_ZONES", False):
        raise SolverError(f"solver '{name}' does not support the zone model; use --variant paper "
                          "(the chain model) or another solver")


def solve(problem: Problem, name: str, options: SolveOptions = SolveOptions()) -> SolveResult:
    module = engine(name)
    _supported(module, name, problem)
    return module.solve(problem, options)


def plan_mission(mission: Mission, name: str = "gpgp",
                 options: SolveOptions = SolveOptions(),
                 problem: Problem | None = None, state=None) -> tuple[Plan, SolveResult]:
    """Solve a mission with one engine and return the plan (and the raw result).

    state: a planner.state.MissionState to plan the rest of the mission from; the same
    engine then solves `restrict(problem, state)` (gpgp: the surviving agents' planning
    agents re-coordinate with the same messages).  The plan's solver block says which
    bricks are out of reach and why ("dropped"), and which were placed already."""
    problem = problem or derive_problem(mission, model=model_of(options.variant, options.model))
    extra: dict[str, Any] = {}
    if state is not None:
        from planner.state import restrict

        r = restrict(problem, state, mission)
        problem = r.problem
        extra = {"from_state": {"t_s": state.t_s, "plan_version": state.plan_version + 1,
                                "placed": list(r.placed), "dropped": dict(r.dropped)}}
    module = engine(name)             # imported before the clock starts: time the solve only
    _supported(module, name, problem)
    started = time.perf_counter()
    if problem.bricks:
        result = module.solve(problem, options)
    else:                             # nothing left to plan (all placed or out of reach)
        result = SolveResult({}, {"note": "nothing left to plan"})
    elapsed = time.perf_counter() - started
    solver = {"name": name, "variant": options.variant, "seed": options.seed,
              "model": problem.model, **result.info, **extra}
    return build_plan(mission, problem, result.schedule, solver, elapsed, state), result
