"""The auction baseline: an iterated sequential single-item auction (TeSSI family).

As in Nunes et al. 2017, a central auctioneer offers, each round, every unallocated brick
whose predecessors (the sources of its enables relations) are all allocated.  Every
bidder — one agent, or a UAV pair for a brick that needs two carriers (our extension: the
paper's auction cannot place orange bricks) — tries every insertion position of the brick
into its own schedule, keeps only the positions at which the simple temporal network
stays consistent, and bids its best one.  The lowest bid wins (ties by brick id, then
bidder id); the winner commits; the rest is offered again until every brick is allocated.

Temporal model: one STN over all allocated bricks (the agents' schedules joined by the
enables edges, so an insertion that shifts a predecessor also moves its successors).
Each brick has five timepoints — the starts of GP, PU, GW, PD and the end of PD — with
minimum separations: the action durations, the enables relations (end of the source +
delay), and in each carrier's sequence end(previous) ≤ GP-start(next) (the carry slot).
A joint brick has one set of timepoints in both carriers' sequences: a common start.
The insertion check is incremental: the new brick's earliest times come from its
predecessors, the delay is propagated forward through the network, and the insertion is
inconsistent exactly when that propagation comes back to raise the new brick itself (a
positive cycle: with positive durations every cycle through it is positive).  `STN` also
has a full Bellman–Ford check for any network (negative weights, i.e. deadlines, too).

Zones (the zone model): each zone is a sequence too, in allocation order — a newly
allocated brick's hold comes after the hold of the zone's last holder: an edge from that
holder's PU (PD) start to the new brick's PU (PD) start, weighted by the holder's action
duration + its hold after + the new brick's hold before.  These edges take part in the
insertion check like the agents' sequences (a position whose delay runs back through a
zone into the new brick is inconsistent), and in the output GP is shifted to end when PU
starts (the wait is spent at cruise altitude, outside the zone).

Bids: variant "mortar" (default) bids the marginal loss of the objective F of the
partial plan (quality and cost of the option, growth of the makespan, weighted by the
criteria); variant "paper" bids the bidder's resulting schedule makespan, as TeSSI does.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

from planner.domain import ACTIONS
from planner.plan import BrickSchedule
from planner.problem import Problem
from planner.solvers import SolveOptions, SolveResult, SolverError
from planner.timing import ACTION_INDEX

SUPPORTS_ZONES = True
Node = tuple[str, int]          # (brick id, k): k = 0..3 start of GP/PU/GW/PD, 4 = end of PD
END = len(ACTIONS)
EPS = 1e-9


@dataclass
class STN:
    """A simple temporal network of minimum separations: t_v − t_u ≥ w for each edge u → v.

    Every timepoint is also ≥ 0 (an implicit origin).  `t` holds the earliest consistent
    times once `earliest()` has run, or as maintained by the auction's commits.
    """

    out: dict[Node, list[tuple[Node, float]]] = field(default_factory=dict)
    into: dict[Node, list[tuple[Node, float]]] = field(default_factory=dict)
    t: dict[Node, float] = field(default_factory=dict)
    floor: dict[Node, float] = field(default_factory=dict)   # t_v >= floor (ready times)

    def add_node(self, n: Node, value: float = 0.0) -> None:
        self.out.setdefault(n, [])
        self.into.setdefault(n, [])
        self.t.setdefault(n, value)

    def add(self, u: Node, v: Node, w: float) -> None:
        """Constraint t_v ≥ t_u + w (a deadline t_v − t_u ≤ c is add(v, u, −c))."""
        self.add_node(u)
        self.add_node(v)
        self.out[u].append((v, w))
        self.into[v].append((u, w))

    def earliest(self) -> dict[Node, float] | None:
        """Earliest times by Bellman–Ford (queue based); None if a positive cycle exists."""
        t = {n: self.floor.get(n, 0.0) for n in self.out}
        queue = deque(t)
        queued = set(t)
        count = {n: 0 for n in t}
        limit = len(t) + 1
        while queue:
            u = queue.popleft()
            queued.discard(u)
            for v, w in self.out[u]:
                if t[u] + w > t[v] + EPS:
                    t[v] = t[u] + w
                    count[v] += 1
                    if count[v] > limit:
                        return None
                    if v not in queued:
                        queued.add(v)
                        queue.append(v)
        return t

    def consistent(self) -> bool:
        return self.earliest() is not None


@dataclass(frozen=True)
class Insertion:
    """A bidder's proposal: brick, option, position in each carrier's sequence, timing."""

    brick: int
    option: int
    positions: tuple[int, ...]
    starts: tuple[float, ...]               # the brick's five timepoints
    raised: dict[Node, float]               # committed timepoints it delays
    makespan: float                         # of the whole partial plan after insertion
    own_finish: float                       # latest end in the carriers' schedules after it
    bid: float


@dataclass
class Auction:
    problem: Problem
    variant: str
    stn: STN = field(default_factory=STN)
    sequences: dict[str, list[int]] = field(default_factory=dict)
    option_of: dict[int, int] = field(default_factory=dict)
    makespan: float = 0.0

    def __post_init__(self) -> None:
        p = self.problem
        self.index = {b.id: i for i, b in enumerate(p.bricks)}
        self.sequences = {a.id: [] for a in p.agents}
        self.preds: list[list[tuple[int, int, int, float]]] = [[] for _ in p.bricks]
        for r in p.precedences:
            i, j = self.index[r.frm[0]], self.index[r.to[0]]
            self.preds[j].append((i, ACTION_INDEX[r.frm[1]], ACTION_INDEX[r.to[1]], r.delay))
        c, norm = p.criteria, p.normalisers
        self.wq = c.alpha / norm.q_max if norm.q_max > 0 else 0.0
        self.wd = c.beta / norm.d_ref if norm.d_ref > 0 else 0.0
        self.wc = c.gamma / norm.c_ref if norm.c_ref > 0 else 0.0
        # zone model: per brick and option {1 or 3 (PU/PD): (zones, before, after)}
        self.holds = [[{ACTION_INDEX[h.action]: (h.zones, h.before, h.after) for h in o.holds}
                       for o in b.options] for b in p.bricks]
        self.zone_last: dict[str, tuple[int, int]] = {}

    # -- timepoints -------------------------------------------------------------------
    def node(self, brick: int, k: int) -> Node:
        return (self.problem.bricks[brick].id, k)

    def durations(self, brick: int) -> tuple[float, ...]:
        return self.problem.bricks[brick].options[self.option_of[brick]].durations

    def entries(self, brick: int) -> list[tuple[Node, int, float]]:
        """Edges into the brick from allocated predecessors: (source node, target k, w)."""
        out = []
        for i, ka, kb, delay in self.preds[brick]:
            out.append((self.node(i, ka), kb, self.durations(i)[ka] + delay))
        for k, (zones, before, _after) in self.holds[brick][self.option_of[brick]].items():
            for z in zones:
                last = self.zone_last.get(z)
                if last is None or last[0] == brick:
                    continue
                p, kp = last
                w = self.durations(p)[kp] + self.holds[p][self.option_of[p]][kp][2] + before
                out.append((self.node(p, kp), k, w))
        return out

    def ancestors(self, sources: list[Node]) -> set[str]:
        """Bricks from which some source is reachable (they must precede the new brick)."""
        seen = set(sources)
        stack = list(sources)
        while stack:
            v = stack.pop()
            for u, _w in self.stn.into.get(v, ()):
                if u not in seen:
                    seen.add(u)
                    stack.append(u)
        return {n[0] for n in seen}

    # -- bidding ----------------------------------------------------------------------
    def try_insert(self, brick: int, option: int, positions: tuple[int, ...],
                   only: str | None = None) -> Insertion | None:
        """Timing of the brick inserted at these positions (one per carrier), or None if the
        STN becomes inconsistent.  `only`: use that carrier's sequence alone (a relaxation)."""
        b = self.problem.bricks[brick]
        opt = b.options[option]
        t = self.stn.t
        into_new: dict[Node, list[tuple[int, float]]] = {}
        lower = [0.0] * END
        for src, k, w in self.entries(brick):
            into_new.setdefault(src, []).append((k, w))
            lower[k] = max(lower[k], t[src] + w)
        exits: list[Node] = []
        for agent, pos in zip(opt.agents, positions):
            if only is not None and agent != only:
                continue
            lower[0] = max(lower[0], self.problem.ready.get(agent, 0.0))
            seq = self.sequences[agent]
            if pos > 0:
                prev = self.node(seq[pos - 1], END)
                into_new.setdefault(prev, []).append((0, 0.0))
                lower[0] = max(lower[0], t[prev])
            if pos < len(seq):
                exits.append(self.node(seq[pos], 0))
        starts = [0.0] * (END + 1)
        cur = 0.0
        for k in range(END):
            cur = max(cur, lower[k])
            starts[k] = cur
            cur += opt.durations[k]
        starts[END] = cur
        raised: dict[Node, float] = {}
        queue = deque()
        for v in exits:
            if cur > t[v] + EPS and cur > raised.get(v, -1.0):
                raised[v] = cur
                queue.append(v)
        while queue:
            u = queue.popleft()
            tu = raised[u]
            for k, w in into_new.get(u, ()):
                if tu + w > starts[k] + EPS:
                    return None          # the delay came back to the new brick: a cycle
            for v, w in self.stn.out[u]:
                cand = tu + w
                if cand > raised.get(v, t[v]) + EPS:
                    raised[v] = cand
                    queue.append(v)
        makespan = max([self.makespan, starts[END]]
                       + [x for n, x in raised.items() if n[1] == END])
        finish = starts[END]
        for agent in opt.agents:
            seq = self.sequences[agent]
            if seq:
                last = self.node(seq[-1], END)
                finish = max(finish, raised.get(last, t[last]))
        if self.variant == "paper":
            value = finish
        else:
            value = -(self.wq * opt.quality - self.wc * opt.cost
                      - self.wd * (makespan - self.makespan))
        return Insertion(brick, option, positions, tuple(starts), raised, makespan, finish, value)

    def candidate_positions(self, brick: int, agent: str) -> list[int]:
        """Positions not before any task the brick must follow (a necessary condition)."""
        seq = self.sequences[agent]
        must_follow = self.ancestors([src for src, _k, _w in self.entries(brick)])
        first = 0
        for pos, other in enumerate(seq):
            if self.problem.bricks[other].id in must_follow:
                first = pos + 1
        return list(range(first, len(seq) + 1))

    def best_bid(self, brick: int, option: int) -> Insertion | None:
        """The bidder's (the option's carriers') best consistent insertion of the brick."""
        opt = self.problem.bricks[brick].options[option]
        self.option_of[brick] = option
        try:
            per_agent = []
            for agent in opt.agents:
                ok = [p for p in self.candidate_positions(brick, agent)
                      if len(opt.agents) == 1 or self._alone(brick, option, agent, p)]
                per_agent.append(ok)
            best = None
            for positions in _product(per_agent):
                ins = self.try_insert(brick, option, positions)
                if ins is not None and (best is None or ins.bid < best.bid - EPS):
                    best = ins
            return best
        finally:
            del self.option_of[brick]

    def _alone(self, brick: int, option: int, agent: str, pos: int) -> bool:
        """A pair position must at least be consistent in that carrier's own sequence."""
        opt = self.problem.bricks[brick].options[option]
        positions = tuple(pos if a == agent else 0 for a in opt.agents)
        return self.try_insert(brick, option, positions, only=agent) is not None

    # -- committing -------------------------------------------------------------------
    def commit(self, ins: Insertion) -> None:
        b = self.problem.bricks[ins.brick]
        opt = b.options[ins.option]
        self.option_of[ins.brick] = ins.option
        stn = self.stn
        for k in range(END + 1):
            stn.add_node(self.node(ins.brick, k), ins.starts[k])
        ready = max((self.problem.ready.get(a, 0.0) for a in opt.agents), default=0.0)
        if ready:
            stn.floor[self.node(ins.brick, 0)] = ready
        for k in range(END):
            stn.add(self.node(ins.brick, k), self.node(ins.brick, k + 1), opt.durations[k])
        for src, k, w in self.entries(ins.brick):
            stn.add(src, self.node(ins.brick, k), w)
        for agent, pos in zip(opt.agents, ins.positions):
            seq = self.sequences[agent]
            if pos > 0:
                stn.add(self.node(seq[pos - 1], END), self.node(ins.brick, 0), 0.0)
            if pos < len(seq):
                stn.add(self.node(ins.brick, END), self.node(seq[pos], 0), 0.0)
            seq.insert(pos, ins.brick)
        stn.t.update(ins.raised)
        self.makespan = ins.makespan
        for k, (zones, _b, _a) in sorted(self.holds[ins.brick][ins.option].items()):
            for z in zones:
                self.zone_last[z] = (ins.brick, k)


def _product(lists: list[list[int]]) -> list[tuple[int, ...]]:
    out: list[tuple[int, ...]] = [()]
    for items in lists:
        out = [prefix + (x,) for prefix in out for x in items]
    return out


def run_auction(problem: Problem, variant: str = "mortar") -> tuple[Auction, int]:
    """Allocate every brick; returns the auction state and the number of rounds."""
    if any(c != 1 for c in problem.carry_capacity.values()):
        raise SolverError("auction: only a carry capacity of 1 brick per agent is modelled")
    empty = [b.id for b in problem.bricks if not b.options]
    if empty:
        raise SolverError(f"auction: no agent of the team can place brick(s) {', '.join(empty)}; "
                          "there is no plan")
    a = Auction(problem, variant)
    allocated: set[int] = set()
    rounds = 0
    n = len(problem.bricks)
    while len(allocated) < n:
        rounds += 1
        offered = [j for j in range(n) if j not in allocated
                   and all(i in allocated for i, *_ in a.preds[j])]
        if not offered:
            raise SolverError("auction: the enables relations form a cycle; nothing can be offered")
        best: tuple | None = None
        for j in offered:
            brick = problem.bricks[j]
            for oi, opt in enumerate(brick.options):
                ins = a.best_bid(j, oi)
                if ins is None:
                    continue
                key = (ins.bid, brick.id, "+".join(opt.agents))
                if best is None or key < best[0]:
                    best = (key, ins)
        if best is None:
            raise SolverError("auction: no bidder can insert any offered brick consistently")
        a.commit(best[1])
        allocated.add(best[1].brick)
    return a, rounds


def solve(problem: Problem, options: SolveOptions) -> SolveResult:
    variant = options.variant
    if variant not in ("mortar", "paper"):
        raise SolverError(f"auction: unknown variant '{variant}' (expected mortar or paper)")
    a, rounds = run_auction(problem, variant)
    times = a.stn.earliest()
    if times is None:
        raise SolverError("auction: internal error, the final network is inconsistent")
    schedule = {}
    for k, b in enumerate(problem.bricks):
        starts = [times[(b.id, i)] for i in range(END)]
        if problem.zones:       # GP ends when PU starts: wait outside the zone
            starts[0] = starts[1] - b.options[a.option_of[k]].durations[0]
        schedule[b.id] = BrickSchedule(a.option_of[k], tuple(round(x, 3) for x in starts))
    info = {"bids": "makespan (TeSSI)" if variant == "paper" else "marginal objective F",
            "rounds": rounds, "joint_bids": True, "makespan_s": round(a.makespan, 3)}
    return SolveResult(schedule, info)
