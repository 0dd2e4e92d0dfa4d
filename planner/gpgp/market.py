"""Allocation by market and by F-improving moves, on the shared view's timing.

`Search` times an allocation incrementally (a change at brick k re-times bricks k.. only,
and stops early once the timeline has rejoined the old one).  `eft_market` is the
paper's S (earliest finish in wall order); `auction` is mortar's objective-aware S (each
brick to the bid with the best marginal F, then single-brick improvement); `moves` and
`perturb` feed the trade phase.  Under the zone model `Search` also carries a priority
order and re-times from kept states (no early stop: the calendars differ for good),
`zone_market` / `list_schedule` are the S that also choose the order, and `order_moves`
move a brick within it.
"""

from __future__ import annotations

import random
from dataclasses import dataclass
from typing import Iterable, Sequence

from planner.timing import Evaluator


@dataclass(frozen=True)
class Scored:
    """An allocation's objective F and its search key (F with a tiny tie-breaker)."""

    F: float
    key: float


class Search:
    """Incremental timing of one current allocation and of changes to it."""

    def __init__(self, evaluator: Evaluator, choice: Sequence[int], tie_weight: float = 0.0,
                 balance_weight: float = 0.0, order: Sequence[int] | None = None):
        self.ev = evaluator
        self.order = list(order) if order is not None else None
        self.n = len(choice)
        d_ref = max(evaluator.problem.d_ref, 1e-9)
        self.tie = tie_weight / (evaluator.n_agents * d_ref)
        self.balance = balance_weight / (d_ref * d_ref)
        self.length = [[sum(d) for d in per] for per in evaluator.option_durations]
        span = 0
        for k, per_action in enumerate(evaluator.preds):
            for lst in per_action:
                for i, _a, _d in lst:
                    span = max(span, k - i)
        self.span = span
        self.evaluations = 0
        self.steps = 0              # brick timings done by try_change (the work measure)
        self._loaded = None         # zone model: (order, choice) of the last load
        self._kept = None           # zone model: the timing try_change(keep=True) kept
        self._pred_sets: list[set[int]] | None = None
        self.load(choice)

    def pred_sets(self) -> list[set[int]]:
        """Per brick the bricks it waits for (any action), computed once."""
        if self._pred_sets is None:
            self._pred_sets = [{i for lst in per for i, _a, _d in lst} for per in self.ev.preds]
        return self._pred_sets

    # ---------------------------------------------------------------- full state
    def load(self, choice: Sequence[int], order: Sequence[int] | None = None) -> None:
        self._kept = None
        self.choice = list(choice)
        if order is not None:
            self.order = list(order)
        ev = self.ev
        if ev.zoned:
            self._load_zoned()
            return
        free = ev.start_free()
        self.free_before: list[tuple[float, ...]] = []
        self.ends: list[tuple[float, float, float, float]] = []
        self.max_before: list[float] = []
        mk = 0.0
        for k, o in enumerate(self.choice):
            self.free_before.append(tuple(free))
            self.max_before.append(mk)
            e = self.ev.advance(k, o, free, self.ends)
            self.ends.append(e)
            if e[3] > mk:
                mk = e[3]
        self.free_after = tuple(free)
        self.suffix_max = [0.0] * (self.n + 1)
        for k in range(self.n - 1, -1, -1):
            self.suffix_max[k] = max(self.suffix_max[k + 1], self.ends[k][3])
        self._totals(mk, free)

    def _totals(self, mk: float, free: list[float]) -> None:
        """Quality, cost, makespan, per-agent load and the score of the loaded allocation."""
        ev = self.ev
        self.q = sum(ev.option_quality[k][o] for k, o in enumerate(self.choice))
        self.c = sum(ev.option_cost[k][o] for k, o in enumerate(self.choice))
        self.makespan = mk
        self.busy = [0.0] * ev.n_agents
        for k, o in enumerate(self.choice):
            for a in ev.option_agents[k][o]:
                self.busy[a] += self.length[k][o]
        self.load_sq = sum(b * b for b in self.busy)
        self.current = self._scored(self.q, mk, self.c, sum(free), self.load_sq)

    SNAPSHOT = 8                # zone model: keep the state every this many positions

    def _load_zoned(self) -> None:
        """Zone model: a change can move any brick after it in the priority order (the
        calendars), none before it; the state (agents free, calendars, makespan so far) is
        kept every SNAPSHOT positions so that a change re-times from there on.  A load
        after a change re-times from the kept state before the first position whose brick
        or option differs from the last load (the states before it are the same)."""
        ev = self.ev
        order = list(range(self.n)) if self.order is None else self.order
        self.position = [0] * self.n
        for p, k in enumerate(order):
            self.position[k] = p
        snap = 0
        if self._loaded is not None and self.n:
            old_order, old_choice = self._loaded
            choice, n = self.choice, self.n
            p = 0
            while p < n and order[p] == old_order[p] and choice[order[p]] == old_choice[order[p]]:
                p += 1
            snap = min(p, n - 1) // self.SNAPSHOT
        if snap == 0:
            free = ev.start_free()
            cal = ev.new_calendars()
            ends: list = [None] * self.n
            mk = 0.0
        else:
            free_t, cal0, mk = self.snapshots[snap]
            free, cal = list(free_t), cal0.copy()
            ends = list(self.ends)
        self.snapshots = self.snapshots[:snap] if snap else []
        advance = ev._advance_zoned          # the zone model's advance, without the dispatch
        for p in range(snap * self.SNAPSHOT, self.n):
            k = order[p]
            if p % self.SNAPSHOT == 0:
                self.snapshots.append((tuple(free), cal.copy(), mk))
            e = advance(k, self.choice[k], free, ends, cal, True)
            ends[k] = e
            if e[3] > mk:
                mk = e[3]
        self.ends = ends
        self.free_after = tuple(free)
        self._loaded = (list(order), list(self.choice))
        self._totals(mk, free)

    def try_reorder(self, order: Sequence[int], p0: int) -> Scored:
        """F and key of the current allocation in another priority order that agrees with
        the current one before position p0 (zone model)."""
        self.evaluations += 1
        return self._try_zoned({}, order, p0)

    def _try_zoned(self, changes: dict[int, int], order: Sequence[int] | None = None,
                   p0: int | None = None, keep: bool = False) -> Scored:
        ev = self.ev
        choice = self.choice
        q, c = self.q, self.c
        for k, o in changes.items():
            q += ev.option_quality[k][o] - ev.option_quality[k][choice[k]]
            c += ev.option_cost[k][o] - ev.option_cost[k][choice[k]]
        if p0 is None:
            p0 = min(self.position[k] for k in changes)
        snap = p0 // self.SNAPSHOT
        free_t, cal0, mk = self.snapshots[snap]
        free = list(free_t)
        cal = cal0.copy()
        ends = list(self.ends)
        if order is None:
            order = range(self.n) if self.order is None else self.order
        start = snap * self.SNAPSHOT
        advance = ev._advance_zoned          # the zone model's advance, without the dispatch
        kept = [] if keep else None
        for p in range(start, self.n):
            k = order[p]
            if kept is not None and p % self.SNAPSHOT == 0:
                kept.append((tuple(free), cal.copy(), mk))
            e = advance(k, changes.get(k, choice[k]), free, ends, cal, True)
            ends[k] = e
            if e[3] > mk:
                mk = e[3]
        self.steps += self.n - start
        if kept is not None:        # what loading this allocation would compute
            self._kept = (dict(changes), self.order, snap, kept, ends, free, mk)
        return self._scored(q, mk, c, sum(free), self._load_sq(changes))

    def try_plan(self, choice: Sequence[int], order: Sequence[int] | None) -> Scored:
        """F and key of another allocation under another priority order (zone model)."""
        self.evaluations += 1
        ev = self.ev
        ends, free = ev.run(choice, order)
        self.steps += self.n
        changes = {k: o for k, o in enumerate(choice) if o != self.choice[k]}
        q = sum(ev.option_quality[k][o] for k, o in enumerate(choice))
        c = sum(ev.option_cost[k][o] for k, o in enumerate(choice))
        return self._scored(q, max((e[3] for e in ends), default=0.0), c, sum(free),
                            self._load_sq(changes))

    def _scored(self, q: float, mk: float, c: float, free_sum: float, load_sq: float) -> Scored:
        ev = self.ev
        F = ev.constant + ev.wq * q - ev.wd * mk - ev.wc * c
        return Scored(F, F - self.tie * free_sum - self.balance * load_sq)

    def _load_sq(self, changes: dict[int, int]) -> float:
        """Σ busy² of the agents after `changes` (the balance tie-breaker)."""
        if not self.balance:
            return 0.0
        ev = self.ev
        delta: dict[int, float] = {}
        for k, o in changes.items():
            old = self.choice[k]
            for a in ev.option_agents[k][old]:
                delta[a] = delta.get(a, 0.0) - self.length[k][old]
            for a in ev.option_agents[k][o]:
                delta[a] = delta.get(a, 0.0) + self.length[k][o]
        busy = self.busy
        return self.load_sq + sum((busy[a] + d) ** 2 - busy[a] ** 2 for a, d in delta.items())

    # ---------------------------------------------------------------- changes
    def try_change(self, changes: dict[int, int], keep: bool = False) -> Scored:
        """F and key of the current allocation with `changes` (brick index -> option);
        zone model, `keep`: keep the timing, so that `apply(changes)` next adopts it."""
        self.evaluations += 1
        ev = self.ev
        if ev.zoned:
            return self._try_zoned(changes, keep=keep)
        k0 = min(changes)
        last = max(changes)
        free = list(self.free_before[k0])
        ends = self.ends[:k0]
        mk = self.max_before[k0]
        old = self.ends
        choice = self.choice
        streak = 0
        q, c = self.q, self.c
        for k, o in changes.items():
            q += ev.option_quality[k][o] - ev.option_quality[k][choice[k]]
            c += ev.option_cost[k][o] - ev.option_cost[k][choice[k]]
        span = self.span
        for k in range(k0, self.n):
            o = changes.get(k, choice[k])
            e = self.ev.advance(k, o, free, ends)
            ends.append(e)
            if e[3] > mk:
                mk = e[3]
            if k > last:
                streak = streak + 1 if e == old[k] else 0
                if streak > span and k + 1 < self.n and tuple(free) == self.free_before[k + 1]:
                    self.steps += k + 1 - k0
                    mk = max(mk, self.suffix_max[k + 1])
                    return self._scored(q, mk, c, sum(self.free_after), self._load_sq(changes))
        self.steps += self.n - k0
        return self._scored(q, mk, c, sum(free), self._load_sq(changes))

    def apply(self, changes: dict[int, int]) -> None:
        choice = list(self.choice)
        for k, o in changes.items():
            choice[k] = o
        kept, self._kept = self._kept, None
        if kept is not None and kept[0] == changes and kept[1] is self.order:
            self._adopt(choice, kept)
            return
        self.load(choice)

    def _adopt(self, choice: list[int], kept: tuple) -> None:
        """Zone model: load `choice` (same order) from the timing `try_change(keep=True)`
        kept: the states before its first snapshot are the loaded ones, the rest it made
        exactly as `_load_zoned` would."""
        _changes, _order, snap, snapshots, ends, free, mk = kept
        self.choice = choice
        self.snapshots = self.snapshots[:snap] + snapshots
        self.ends = ends
        self.free_after = tuple(free)
        order = list(range(self.n)) if self.order is None else self.order
        self._loaded = (list(order), list(choice))
        self._totals(mk, free)


# -------------------------------------------------------------------- the market S
Allowed = Sequence[Sequence[int]]


def _allowed(ev: Evaluator, allowed: Allowed | None) -> list[list[int]]:
    if allowed is None:
        return [list(range(len(opts))) for opts in ev.option_agents]
    return [list(a) for a in allowed]


def eft_market(ev: Evaluator, allowed: Allowed | None = None,
               ) -> tuple[list[int], list[dict[int, float]]]:
    """Paper S: in wall order each brick to the option that finishes it first.

    Returns the allocation and, per brick, the finish time each allowed option would
    have had (given the bricks before it)."""
    allowed = _allowed(ev, allowed)
    free = ev.start_free()
    ends: list = []
    choice: list[int] = []
    finish: list[dict[int, float]] = []
    cal = ev.new_calendars()
    for k in range(len(ev.option_agents)):
        per = {}
        for o in allowed[k]:
            f = list(free)
            per[o] = ev.advance(k, o, f, ends, cal, commit=False)[3]
        best = min(allowed[k], key=lambda o: (per[o], o))
        choice.append(best)
        finish.append(per)
        ends.append(ev.advance(k, best, free, ends, cal))
    return choice, finish


def auction(ev: Evaluator, tie_weight: float = 0.0, improve_passes: int = 1,
            allowed: Allowed | None = None, balance_weight: float = 0.0) -> list[int]:
    """Mortar S: sequential auction in wall order, bid = marginal F of the brick given the
    bricks sold so far (α q/Q_max − β Δmakespan/D_ref − γ c/C_ref), ties to the earlier
    finish; then `improve_passes` sweeps of single-brick F-improving changes (among the
    allowed options)."""
    allowed = _allowed(ev, allowed)
    free = ev.start_free()
    ends: list = []
    choice: list[int] = []
    mk = 0.0
    cal = ev.new_calendars()
    for k in range(len(ev.option_agents)):
        best = None
        for o in allowed[k]:
            f = list(free)
            e = ev.advance(k, o, f, ends, cal, commit=False)
            bid = ev.wq * ev.option_quality[k][o] - ev.wc * ev.option_cost[k][o] \
                - ev.wd * (max(mk, e[3]) - mk)
            rank = (-bid, e[3], o)
            if best is None or rank < best[0]:
                best = (rank, o)
        o = best[1]
        choice.append(o)
        e = ev.advance(k, o, free, ends, cal)
        ends.append(e)
        mk = max(mk, e[3])
    search = Search(ev, choice, tie_weight, balance_weight)
    for _ in range(improve_passes):
        if not sweep(search, allowed=allowed):
            break
    return search.choice


def sweep(search: Search, eps: float = 1e-9, allowed: Allowed | None = None) -> bool:
    """One first-improvement pass of single-brick changes; True if anything improved."""
    improved = False
    allowed = _allowed(search.ev, allowed)
    for k in range(search.n):
        for o in allowed[k]:
            if o == search.choice[k]:
                continue
            if search.try_change({k: o}).key > search.current.key + eps:
                search.apply({k: o})
                improved = True
    return improved


# -------------------------------------------------------------------- trade moves
def moves(search: Search, bricks: Iterable[int], window: int) -> list[tuple[str, dict[int, int]]]:
    """Candidate changes of the given bricks: another option, or a swap of carriers with a
    single-carrier brick of another agent at most `window` bricks away in wall order."""
    ev = search.ev
    out: list[tuple[str, dict[int, int]]] = []
    choice = search.choice
    for k in bricks:
        cur = choice[k]
        opts = ev.option_agents[k]
        for o in range(len(opts)):
            if o != cur:
                out.append(("pair" if len(opts[o]) > 1 else "reassign", {k: o}))
        if len(opts[cur]) != 1:
            continue
        mine = opts[cur]
        for k2 in range(max(0, k - window), min(search.n, k + window + 1)):
            if k2 == k:
                continue
            theirs = ev.option_agents[k2][choice[k2]]
            if len(theirs) != 1 or theirs == mine:
                continue
            o1 = _option_of(ev, k, theirs)
            o2 = _option_of(ev, k2, mine)
            if o1 is not None and o2 is not None:
                out.append(("swap", {k: o1, k2: o2}))
    return out


def order_moves(search: Search, bricks: Iterable[int], window: int) -> list[tuple]:
    """Zone model: move a brick up to `window` places earlier or later in the priority
    order, never past a brick it enables or is enabled by.  Each candidate is ("order",
    {brick: its option}, (new order, first changed position))."""
    return [_order_move(search, spec) for spec in order_move_specs(search, bricks, window)]


def order_move_specs(search: Search, bricks: Iterable[int], window: int,
                     ) -> list[tuple[int, int, int]]:
    """`order_moves` as (brick, its position, its new position), without building the
    orders (`_order_move` builds one)."""
    order = list(range(search.n)) if search.order is None else search.order
    preds = search.pred_sets()
    out = []
    for k in bricks:
        p = search.position[k]
        for q in range(p - 1, max(-1, p - window - 1), -1):      # earlier
            if order[q] in preds[k]:
                break
            out.append((k, p, q))
        for q in range(p + 1, min(search.n, p + window + 1)):    # later
            if k in preds[order[q]]:
                break
            out.append((k, p, q))
    return out


def _order_move(search: Search, spec: tuple[int, int, int]) -> tuple:
    k, p, q = spec
    order = list(range(search.n)) if search.order is None else list(search.order)
    if q < p:
        new = order[:q] + [k] + order[q:p] + order[p + 1:]
        return ("order", {k: search.choice[k]}, (new, q))
    new = order[:p] + order[p + 1:q + 1] + [k] + order[q + 1:]
    return ("order", {k: search.choice[k]}, (new, p))


def _option_of(ev: Evaluator, k: int, agents: tuple[int, ...]) -> int | None:
    for o, a in enumerate(ev.option_agents[k]):
        if a == agents:
            return o
    return None


def best_moves(search: Search, bricks: Iterable[int], window: int, count: int,
               eps: float = 1e-9, sample: tuple[int, random.Random] | None = None,
               ) -> list[tuple[float, str, dict[int, int]]]:
    """The `count` best improving changes (gain in search key), best first, one per brick;
    `sample` = (size, rng): time only a random sample of that many candidates."""
    base = search.current.key
    found = []
    bricks = list(bricks)
    candidates: list = [(kind, changes, None) for kind, changes in moves(search, bricks, window)]
    if search.ev.zoned:            # orders are built for the sampled candidates only
        candidates += [("order", None, spec) for spec in order_move_specs(search, bricks, window)]
    if sample is not None and len(candidates) > sample[0]:
        # the same draw as sampling the candidates themselves: sample picks by index
        candidates = [candidates[j] for j in sample[1].sample(range(len(candidates)),
                                                              sample[0])]
    candidates = [_order_move(search, c[2]) if c[1] is None else c for c in candidates]
    for kind, changes, order in candidates:
        if order is None:
            gain = search.try_change(changes).key - base
        else:
            gain = search.try_reorder(order[0], order[1]).key - base
        if gain > eps:
            found.append((gain, kind, changes, order[0] if order else None))
    found.sort(key=lambda g: (-g[0], sorted(g[2].items())))
    out, used = [], set()
    for g in found:
        if used.isdisjoint(g[2]):
            out.append(g)
            used.update(g[2])
        if len(out) >= count:
            break
    return out


def perturb(search: Search, rng: random.Random, size: int) -> dict[int, int]:
    """A seeded random change of `size` bricks to another of their options."""
    changes: dict[int, int] = {}
    movable = [k for k in range(search.n) if len(search.ev.option_agents[k]) > 1]
    for k in rng.sample(movable, min(size, len(movable))):
        others = [o for o in range(len(search.ev.option_agents[k])) if o != search.choice[k]]
        changes[k] = rng.choice(others)
    return changes


def list_schedule(ev: Evaluator, allowed: Allowed | None = None, rule: str = "finish",
                  ) -> tuple[list[int], list[int]]:
    """Zone model S: a greedy list schedule that also chooses the priority order.  Each
    step takes, among the bricks whose enabling bricks are already scheduled, the one
    whose best option (by marginal F, ties to the earlier finish) finishes first, and
    books it (serial schedule generation, as the Evaluator does).  Returns (allocation,
    order); ties by brick order, so the result is a pure function of the view."""
    allowed = _allowed(ev, allowed)
    n = len(ev.option_agents)
    waiting, succ = ev.enables()
    ready = [k for k in range(n) if waiting[k] == 0]
    free = ev.start_free()
    ends: list = [None] * n
    cal = ev.new_calendars()
    choice = [0] * n
    order: list[int] = []
    mk = 0.0
    advance = ev._advance_zoned if ev.zoned else ev.advance   # without the dispatch
    while ready:
        best = None
        for k in ready:
            mine = None
            for o in allowed[k]:
                e = advance(k, o, free, ends, cal, False)
                bid = ev.wq * ev.option_quality[k][o] - ev.wc * ev.option_cost[k][o] \
                    - ev.wd * (max(mk, e[3]) - mk)
                rank = (-bid, e[3], o)
                if mine is None or rank < mine[0]:
                    mine = (rank, o)
            if rule == "finish":
                key = (mine[0][1], k)
            elif rule == "start":
                e = advance(k, mine[1], free, ends, cal, False)
                key = (e[0], mine[0][1], k)
            else:
                key = (mine[0], k)
            if best is None or key < best[0]:
                best = (key, None, k, mine[1])
        _f, _r, k, o = best
        ends[k] = advance(k, o, free, ends, cal, True)
        mk = max(mk, ends[k][3])
        choice[k] = o
        order.append(k)
        ready.remove(k)
        for j in succ[k]:
            waiting[j] -= 1
            if waiting[j] == 0:
                ready.append(j)
        ready.sort()
    return choice, order


def zone_market(ev: Evaluator, tie_weight: float = 0.0, improve_passes: int = 1,
                allowed: Allowed | None = None, balance_weight: float = 0.0,
                ) -> tuple[list[int], list[int]]:
    """Zone model S: the best (by F) of the wall-order auction and the list schedules by
    earliest finish and by bid, then `improve_passes` single-brick sweeps in its order.
    Returns (allocation, priority order)."""
    n = len(ev.option_agents)
    candidates = [(auction(ev, tie_weight, 0, allowed, balance_weight), list(range(n)))]
    candidates += [list_schedule(ev, allowed, rule) for rule in ("finish", "bid")]
    best = max(candidates, key=lambda c: ev.score(c[0], c[1]))     # ties: the first
    search = Search(ev, best[0], tie_weight, balance_weight, order=best[1])
    for _ in range(improve_passes):
        if not sweep(search, allowed=allowed):
            break
    return search.choice, list(search.order)
