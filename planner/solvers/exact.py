"""The exact solver: an OR-Tools CP-SAT model of the flat problem every solver shares.

Model (all times in integer milliseconds — the problem's durations are rounded to ms, so
this is exact):

* per brick one Boolean per option (exactly one is chosen) and four start variables;
  each action lasts the chosen option's duration and the next action of the brick starts
  no earlier than its end;
* the carry slot: per agent an `add_no_overlap` over optional intervals GP-start → PD-end
  of the bricks it carries; a joint option (a UAV pair) makes the interval present on
  both agents (its presence literal is the sum of the options that contain the agent);
* every precedence (enables) as start(to) ≥ end(frm) + delay; makespan ≥ every PD end;
* objective F = α·Q/Q_max + β·(1 − D/D_ref) + γ·(1 − C/C_ref) maximised, scaled to
  integers as follows.

Scaling.  F − const = Σ_b term(option_b) − w_D·D with term(o) = α·q_o/Q_max − γ·c_o/C_ref
and w_D = β/D_ref per second.  We choose a scale K ≥ 10⁹ such that the makespan weight per
millisecond, B = K·w_D/1000, is an exact integer (B = ⌈10⁹·w_D/1000⌉, K = 1000·B/w_D; when
β = 0, K = 10⁹), and round each option's K·term(o) to the nearest integer.  The integer
objective then differs from K·(F − const) by at most n/2 (n = number of bricks), so any
two plans whose F differ by more than n/K ≤ n·10⁻⁹ are ordered exactly as F orders them;
plans closer than that are ties for every purpose of this project.  The bound reported is
the CP-SAT bound converted back to F plus that n/(2K) so it stays a true upper bound.

Zone model: per brick a pick hold interval [s_PU − before, s_PU + d_PU + after] and a
place hold around PD (before/after of the chosen option), and per zone an
`add_no_overlap` over the holds of the bricks that use it (a joint brick has one hold).
When a brick's pick and place zones share a zone, that zone gets one interval spanning
both holds (a slight restriction: no other brick in that zone between them).  The chain
is gone, so the order is CP-SAT's to choose and the problem is truly hard: expect
FEASIBLE with a gap, not OPTIMAL, beyond a few dozen bricks.  The plan returned is the
best of CP-SAT's own timing (GP moved to end when PU starts) and the Evaluator's serial
schedule of CP-SAT's allocation in CP-SAT's order, and the warm start if that is better.

Chain model: the plan returned is the chosen allocation re-timed by `planner.timing.Evaluator`
(earliest starts), which never has a larger makespan than CP-SAT's timing of it, and its
F is computed exactly by the Evaluator.  A warm-start hint comes from the auction baseline
improved by a short one-brick local search.  On a time limit the best plan found is
returned and `info["status"]` is FEASIBLE, `proven_optimal` False, with the bound and gap;
the same is said on stderr.  Parameters (`SolveOptions.params`): num_workers (default 2),
hint (default True), log (default False).  With a seed and no time limit reached the
optimum value is reproducible; the plan may differ between equally good ties.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass

from planner.domain import ACTIONS
from planner.plan import BrickSchedule, Schedule
from planner.problem import ModelError, Problem
from planner.solvers import SolveOptions, SolveResult, SolverError
from planner.timing import ACTION_INDEX, Evaluator

SUPPORTS_ZONES = True
DEFAULT_TIME_LIMIT_S = 30.0
SCALE = 10 ** 9


@dataclass(frozen=True)
class Scaling:
    """Integer objective = Σ option_coef[b][o]·x[b][o] − makespan_coef·D_ms (maximise)."""

    k: float                                   # integer units per unit of F
    makespan_coef: int                         # per millisecond of makespan
    option_coef: tuple[tuple[int, ...], ...]
    constant: float                            # F = constant + objective / k (± n/(2k))
    tolerance: float                           # max |F − that| over all plans = n/(2k)

    def to_f(self, value: float) -> float:
        return self.constant + value / self.k


def ms(seconds: float) -> int:
    return int(round(seconds * 1000.0))


def scaling(problem: Problem) -> Scaling:
    """The integer scaling of F described in the module docstring."""
    c = problem.criteria
    norm = problem.normalisers
    wq = c.alpha / norm.q_max if norm.q_max > 0 else 0.0
    wc = c.gamma / norm.c_ref if norm.c_ref > 0 else 0.0
    wd = c.beta / norm.d_ref if norm.d_ref > 0 else 0.0   # per second
    if wd > 0:
        b = math.ceil(SCALE * wd / 1000.0)
        k = 1000.0 * b / wd
    else:
        b, k = 0, float(SCALE)
    coefs = tuple(tuple(int(round(k * (wq * o.quality - wc * o.cost))) for o in brick.options)
                  for brick in problem.bricks)
    constant = c.beta + c.gamma + (0.0 if norm.q_max > 0 else c.alpha)
    return Scaling(k, b, coefs, constant, len(problem.bricks) / (2.0 * k))


def horizon_ms(problem: Problem) -> int:
    """A makespan no optimal plan exceeds: every brick one after another, slowest option."""
    total = sum(max(sum(ms(d) for d in o.durations) + sum(ms(h.after) for h in o.holds)
                    for o in b.options) for b in problem.bricks)
    return (total + sum(ms(max(p.delay, 0.0)) for p in problem.precedences)
            + ms(max(problem.ready.values(), default=0.0)) + 1)


@dataclass
class Model:
    """The CP-SAT model and the variables needed to read or hint a solution."""

    cp: object
    x: list[list[object]]
    starts: list[list[object]]
    makespan: object
    scaling: Scaling


def build_model(problem: Problem) -> Model:
    from ortools.sat.python import cp_model

    if any(c != 1 for c in problem.carry_capacity.values()):
        raise SolverError("exact: only a carry capacity of 1 brick per agent is modelled")
    sc = scaling(problem)
    h = horizon_ms(problem)
    m = cp_model.CpModel()
    index = {b.id: i for i, b in enumerate(problem.bricks)}
    per_agent: dict[str, list] = {a.id: [] for a in problem.agents}
    xs, starts, dur_expr = [], [], []
    for bi, b in enumerate(problem.bricks):
        x = [m.new_bool_var(f"x[{b.id},{'+'.join(o.agents)}]") for o in b.options]
        m.add_exactly_one(x)
        s = [m.new_int_var(0, h, f"s[{b.id},{a}]") for a in ACTIONS]
        durs = [sum(ms(o.durations[k]) * x[oi] for oi, o in enumerate(b.options))
                for k in range(len(ACTIONS))]
        for k in range(len(ACTIONS) - 1):
            m.add(s[k + 1] >= s[k] + durs[k])
        end = m.new_int_var(0, h, f"end[{b.id}]")
        m.add(end == s[3] + durs[3])
        size = m.new_int_var(0, h, f"carry[{b.id}]")
        m.add(size == end - s[0])
        for agent in per_agent:
            lits = [x[oi] for oi, o in enumerate(b.options) if agent in o.agents]
            if not lits:
                continue
            if len(lits) == 1:
                lit = lits[0]
            else:
                lit = m.new_bool_var(f"on[{b.id},{agent}]")
                m.add(lit == sum(lits))
            per_agent[agent].append(
                m.new_optional_interval_var(s[0], size, end, lit, f"slot[{b.id},{agent}]"))
            if problem.ready.get(agent):                 # re-planning: not before its ready time
                m.add(s[0] >= ms(problem.ready[agent])).only_enforce_if(lit)
        xs.append(x)
        starts.append(s)
        dur_expr.append(durs)
    for agent, intervals in per_agent.items():
        if len(intervals) > 1:
            m.add_no_overlap(intervals)
    per_zone: dict[str, list] = {z: [] for z in problem.zones}
    for bi, b in enumerate(problem.bricks):
        holds = {}
        for k, action in ((1, "PU"), (3, "PD")):
            hs = [next((h for h in o.holds if h.action == action), None) for o in b.options]
            if not any(hs):
                continue
            lo = m.new_int_var(-h, h, f"hold[{b.id},{action}].lo")
            hi = m.new_int_var(0, 2 * h, f"hold[{b.id},{action}].hi")
            m.add(lo == starts[bi][k] - sum(ms(x.before) * xs[bi][oi]
                                            for oi, x in enumerate(hs) if x))
            m.add(hi == starts[bi][k] + dur_expr[bi][k]
                  + sum(ms(x.after) * xs[bi][oi] for oi, x in enumerate(hs) if x))
            zones = set().union(*(x.zones for x in hs if x))
            holds[action] = (lo, hi, zones)
        shared = (holds["PU"][2] & holds["PD"][2]) if len(holds) == 2 else set()
        def interval(lo, hi, name):
            size = m.new_int_var(0, 3 * h, f"{name}.size")
            m.add(size == hi - lo)
            return m.new_interval_var(lo, size, hi, name)

        for action, (lo, hi, zones) in holds.items():
            iv = interval(lo, hi, f"hold[{b.id},{action}]")
            for z in sorted(zones - shared):
                per_zone[z].append(iv)
        if shared:
            lo, hi = holds["PU"][0], holds["PD"][1]
            iv = interval(lo, hi, f"hold[{b.id},both]")
            for z in sorted(shared):
                per_zone[z].append(iv)
    for z, intervals in per_zone.items():
        if len(intervals) > 1:
            m.add_no_overlap(intervals)
    for p in problem.precedences:
        i, j = index[p.frm[0]], index[p.to[0]]
        ka, kb = ACTION_INDEX[p.frm[1]], ACTION_INDEX[p.to[1]]
        m.add(starts[j][kb] >= starts[i][ka] + dur_expr[i][ka] + ms(p.delay))
    makespan = m.new_int_var(0, h, "makespan")
    for bi in range(len(problem.bricks)):
        m.add(makespan >= starts[bi][3] + dur_expr[bi][3])
    m.maximize(sum(c * v for coefs, x in zip(sc.option_coef, xs) for c, v in zip(coefs, x))
               - sc.makespan_coef * makespan)
    return Model(m, xs, starts, makespan, sc)


def local_search(evaluator: Evaluator, choice: list[int], budget_s: float) -> list[int]:
    """Best-improvement on one brick at a time until no move helps or the budget is spent."""
    choice = list(choice)
    best = evaluator.score(choice)
    deadline = time.perf_counter() + budget_s
    improved = True
    while improved and time.perf_counter() < deadline:
        improved = False
        for k, brick in enumerate(evaluator.problem.bricks):
            keep = choice[k]
            for o in range(len(brick.options)):
                if o == keep:
                    continue
                choice[k] = o
                f = evaluator.score(choice)
                if f > best + 1e-12:
                    best, keep, improved = f, o, True
            choice[k] = keep
            if time.perf_counter() >= deadline:
                break
    return choice


def heuristic_choice(problem: Problem, evaluator: Evaluator, budget_s: float) -> list[int]:
    """A good allocation quickly: the auction's plan, then local search."""
    from planner.solvers import auction

    result = auction.solve(problem, SolveOptions())
    start = [result.schedule[b.id].option for b in problem.bricks]
    return local_search(evaluator, start, budget_s)


def schedule_of(problem: Problem, evaluator: Evaluator, choice: list[int]) -> Schedule:
    t = evaluator.timeline(choice)
    return {b.id: BrickSchedule(choice[k], tuple(round(v, 3) for v in t.starts[k]))
            for k, b in enumerate(problem.bricks)}


def _hint(model: Model, problem: Problem, evaluator: Evaluator, choice: list[int]) -> None:
    t = evaluator.timeline(choice)
    for k, b in enumerate(problem.bricks):
        for oi, v in enumerate(model.x[k]):
            model.cp.add_hint(v, oi == choice[k])
        for a, v in enumerate(model.starts[k]):
            model.cp.add_hint(v, ms(t.starts[k][a]))
    model.cp.add_hint(model.makespan, ms(t.makespan))


def solve(problem: Problem, options: SolveOptions) -> SolveResult:
    from ortools.sat.python import cp_model

    started = time.perf_counter()
    limit = DEFAULT_TIME_LIMIT_S if options.time_limit_s is None else float(options.time_limit_s)
    params = options.params
    workers = int(params.get("num_workers", 2))
    if not problem.bricks:
        return SolveResult({}, {"status": "OPTIMAL", "proven_optimal": True, "note": "nothing to plan"})
    empty = [b.id for b in problem.bricks if not b.options]
    if empty:
        raise SolverError(f"exact: no agent of the team can place brick(s) {', '.join(empty)}; "
                          "there is no plan")
    try:
        evaluator = Evaluator(problem)
    except ModelError as exc:
        raise SolverError(f"exact: {exc}") from None
    model = build_model(problem)
    hint = None
    if params.get("hint", True):
        hint = heuristic_choice(problem, evaluator, budget_s=min(2.0, 0.1 * limit))
        _hint(model, problem, evaluator, hint)
    solver = cp_model.CpSolver()
    remaining = max(0.01, limit - (time.perf_counter() - started))
    solver.parameters.max_time_in_seconds = remaining
    solver.parameters.num_workers = workers
    solver.parameters.random_seed = int(options.seed)
    solver.parameters.log_search_progress = bool(params.get("log", False))
    status = solver.solve(model.cp)
    wall = time.perf_counter() - started
    name = solver.status_name(status)
    sc = model.scaling
    timed = None                      # zone model: a schedule other than the Evaluator's
    if status in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        choice = [next(oi for oi, v in enumerate(x) if solver.boolean_value(v)) for x in model.x]
        source = "cp-sat"
        if problem.zones:
            timed, f_cp, how = _best_zone_timing(problem, evaluator, model, solver, choice)
            source = f"cp-sat ({how})"
            if hint is not None and evaluator.score(hint) > f_cp:
                choice, timed, source = hint, None, "heuristic hint (better than CP-SAT's)"
        elif hint is not None and evaluator.score(hint) > evaluator.score(choice):
            choice = hint
    elif status == cp_model.UNKNOWN and hint is not None:
        choice, source = hint, "heuristic hint (CP-SAT found no solution in time)"
    elif status == cp_model.INFEASIBLE:
        raise SolverError("exact: the model has no feasible plan (CP-SAT proved it INFEASIBLE): "
                          "the enables relations and carry slots cannot all be met")
    elif status == cp_model.UNKNOWN:
        raise SolverError(f"exact: no plan found within the time limit of {limit:g} s "
                          "(CP-SAT status UNKNOWN, no warm-start hint); raise the time limit "
                          "or enable the hint")
    else:
        raise SolverError(f"exact: CP-SAT returned {name} "
                          f"({solver.solution_info() or 'no solution'})")
    f = evaluator.score(choice) if timed is None else _score(problem, timed)
    proven = status == cp_model.OPTIMAL
    if proven:
        bound = f
    elif status == cp_model.UNKNOWN:
        bound = sc.to_f(solver.best_objective_bound) + sc.tolerance
    else:
        bound = sc.to_f(solver.best_objective_bound) + sc.tolerance
    if not math.isfinite(bound):
        bound = float("nan")
    gap = 0.0 if proven else ((bound - f) / abs(bound) if bound and math.isfinite(bound)
                              else float("nan"))
    limit_hit = not proven
    info = {
        "status": name,
        "proven_optimal": proven,
        "objective": round(f, 12),
        "best_bound": round(bound, 12) if math.isfinite(bound) else None,
        "gap": round(max(gap, 0.0), 12) if math.isfinite(gap) else None,
        "wall_time_s": round(wall, 4),
        "solver_time_s": round(solver.wall_time, 4),
        "time_limit_s": limit,
        "time_limit_reached": limit_hit,
        "num_workers": workers,
        "scale": sc.k,
        "rounding_tolerance": sc.tolerance,
        "source": source,
    }
    if limit_hit:
        msg = (f"exact: time limit of {limit:g} s reached; returning the best plan found, "
               f"NOT proven optimal (F = {f:.6f}, bound {bound:.6f}, gap ≤ {100 * gap:.2f} %; "
               f"plan from {source})")
        info["note"] = msg
        print(msg, file=sys.stderr)
    return SolveResult(timed or schedule_of(problem, evaluator, choice), info)


def _score(problem: Problem, schedule: Schedule) -> float:
    q = c = mk = 0.0
    for b in problem.bricks:
        s = schedule[b.id]
        o = b.options[s.option]
        q, c = q + o.quality, c + o.cost
        mk = max(mk, s.starts[3] + o.durations[3])
    return problem.score(q, mk, c)


def _best_zone_timing(problem: Problem, evaluator: Evaluator, model: Model, solver,
                      choice: list[int]) -> tuple[Schedule, float, str]:
    """The better of CP-SAT's own timing and the Evaluator's serial schedule of the same
    allocation in CP-SAT's order (by PD start, which respects every enables)."""
    raw = {}
    for k, b in enumerate(problem.bricks):
        d = b.options[choice[k]].durations
        st = [solver.value(v) / 1000.0 for v in model.starts[k]]
        st[0] = st[1] - d[0]             # GP ends when PU starts: wait outside the zone
        raw[b.id] = BrickSchedule(choice[k], tuple(round(x, 3) for x in st))
    best = (_score(problem, raw), raw, "own timing")
    order = sorted(range(len(problem.bricks)),
                   key=lambda k: (solver.value(model.starts[k][3]), k))
    t = evaluator.timeline(choice, order)
    sgs = {b.id: BrickSchedule(choice[k], tuple(round(v, 3) for v in t.starts[k]))
           for k, b in enumerate(problem.bricks)}
    f = _score(problem, sgs)
    if f > best[0] + 1e-12:
        best = (f, sgs, "serial schedule in its order")
    return best[1], best[0], best[2]
