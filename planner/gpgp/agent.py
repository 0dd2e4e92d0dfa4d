"""A GPGP planning agent: one per team member, knowing only its subjective view and messages.

Event driven: `start()` says hello, every incoming message is filed by (phase, round)
and `_advance()` moves on whenever the current phase has heard from every team member.

    discovery    Hello from everyone -> broadcast my task assessments
    assessment   everyone's assessments -> the shared view (union of assessments);
                 as referee of joint bricks: carriers by branch and bound
    complex      every complex decision -> as referee of redundant bricks: the winner
    simple       every simple decision -> the allocation; mortar: trade, else schedule
    trade        (mortar) rounds of F-improving proposals; every agent applies the same
                 accepted ones in the same order, so all stay in agreement; when stuck,
                 a seeded perturbation of the best allocation (the same on every agent)
    commit       rounds of local scheduling and commitments (ends of actions others
                 wait for, ready times of joint bricks) until no commitment changes
    final        every final schedule received -> done

Decisions are replicated, not imposed: each referee broadcasts its decisions and every
agent applies all of them; phases that need a common choice (trade acceptance, the
perturbation) are pure functions of data every agent holds.
"""

from __future__ import annotations

import random
from collections import defaultdict
from typing import Any

from planner.domain import ACTIONS
from planner.gpgp import construct, market, referee
from planner.gpgp.fastzones import ZoneEvaluator
from planner.gpgp.local_zoned import ZonedLocalScheduler
from planner.gpgp.messages import (Assessment, Commitment, Commitments, Decisions, Hello,
                                   Message, Move, Proposal, Ready, ScheduledTask, Schedules,
                                   TradeProposals)
from planner.gpgp.params import GpgpParams
from planner.gpgp.scheduler import (LocalSchedule, local_tasks, needed_by_others, schedule,
                                    zone_commitments)
from planner.gpgp.transport import Transport
from planner.gpgp.view import AgentView, shared_problem
from planner.problem import AgentInfo, Problem
from planner.timing import ACTION_INDEX


class ProtocolError(Exception):
    """The coordination cannot finish (with a reason a person can act on)."""


def _key(message: Message) -> tuple:
    if isinstance(message, Hello):
        return ("hello",)
    if isinstance(message, Assessment):
        return ("assessment",)
    if isinstance(message, Decisions):
        return ("decisions", message.stage)
    if isinstance(message, TradeProposals):
        return ("trade", message.round)
    if isinstance(message, Commitments):
        return ("commit", message.round)
    if isinstance(message, Schedules):
        return ("final",)
    raise ProtocolError(f"unexpected message {type(message).__name__} from {message.sender}")


class PlanningAgent:
    """One team member's planner.  After the run, `final` holds its schedule."""

    def __init__(self, view: AgentView, transport: Transport, params: GpgpParams,
                 variant: str = "mortar", seed: int = 0):
        self.view = view
        self.id = view.agent
        self.team = tuple(sorted(view.team))
        self.transport = transport
        self.params = params
        self.variant = variant
        self.seed = seed
        self.delta = view.criteria.delta if params.delta is None else params.delta
        self.r2_mode = params.r2_mode or ("endtime" if variant == "paper" else "binary")
        self.trade = (variant == "mortar") if params.trade is None else bool(params.trade)
        self.inbox: dict[tuple, dict[str, Message]] = defaultdict(dict)
        self.phase = "idle"
        self.stats: dict[str, Any] = {"trade_rounds": 0, "trade_accepted": 0,
                                      "restarts": 0, "commit_rounds": 0}
        self.final: tuple[ScheduledTask, ...] | None = None
        self._s_cache: dict[tuple, list[int]] = {}
        self._s_order: dict[tuple, list[int]] = {}
        self.market_order: list[int] | None = None
        self.market_s: list[int] | None = None     # S after complex redundancy (mortar)
        self.order: list[int] | None = None        # zone model: the brick priority order
        transport.register(self.id, self.handle)

    # ------------------------------------------------------------------ plumbing
    def start(self) -> None:
        self.phase = "discovery"
        self._broadcast(Hello(self.id, self.view.agent_type, self.view.carry_capacity,
                              self.view.ready_s))
        self._advance()

    def handle(self, message: Message) -> None:
        if message.sender not in self.team:
            raise ProtocolError(f"{self.id} got {type(message).__name__} from {message.sender}, "
                                f"who is not in the team ({', '.join(self.team)})")
        self.inbox[_key(message)][message.sender] = message
        self._advance()

    def _broadcast(self, message: Message) -> None:
        """Send to the team and file my own copy (the `_advance` loop then moves on)."""
        self.inbox[_key(message)][self.id] = message
        self.transport.broadcast(message)

    def _heard_all(self, key: tuple) -> bool:
        got = self.inbox.get(key, {})
        return all(a in got for a in self.team)

    def _take(self, key: tuple) -> list[Message]:
        """The messages of one barrier, in team order (then forgotten)."""
        got = self.inbox.pop(key)
        return [got[a] for a in self.team]

    def waiting_for(self) -> str:
        """What the agent still waits for (for error messages)."""
        key = {"discovery": ("hello",), "assessment": ("assessment",),
               "complex": ("decisions", "complex"), "simple": ("decisions", "simple"),
               "trade": ("trade", getattr(self, "trade_round", 0)),
               "commit": ("commit", getattr(self, "commit_round", 0)),
               "final": ("final",)}.get(self.phase)
        if key is None:
            return "nothing"
        missing = [a for a in self.team if a not in self.inbox.get(key, {})]
        return f"{'/'.join(map(str, key))} from {', '.join(missing) or 'nobody'}"

    def _advance(self) -> None:
        progressed = True
        while progressed:
            progressed = False
            if self.phase == "discovery" and self._heard_all(("hello",)):
                self._on_hellos(self._take(("hello",)))
                progressed = True
            elif self.phase == "assessment" and self._heard_all(("assessment",)):
                self._on_assessments(self._take(("assessment",)))
                progressed = True
            elif self.phase == "complex" and self._heard_all(("decisions", "complex")):
                self._on_complex(self._take(("decisions", "complex")))
                progressed = True
            elif self.phase == "simple" and self._heard_all(("decisions", "simple")):
                self._on_simple(self._take(("decisions", "simple")))
                progressed = True
            elif self.phase == "trade" and self._heard_all(("trade", self.trade_round)):
                self._on_trade(self._take(("trade", self.trade_round)))
                progressed = True
            elif self.phase == "commit" and self._heard_all(("commit", self.commit_round)):
                self._on_commitments(self._take(("commit", self.commit_round)))
                progressed = True
            elif self.phase == "final" and self._heard_all(("final",)):
                self._take(("final",))
                self.phase = "done"

    # ------------------------------------------------------------------ discovery
    def _on_hellos(self, hellos: list[Message]) -> None:
        self.agents = tuple(AgentInfo(h.sender, h.agent_type) for h in hellos)
        self.capacity = {h.sender: h.carry_capacity for h in hellos}
        self.ready = {h.sender: h.ready_s for h in hellos if h.ready_s}
        self.phase = "assessment"
        self._broadcast(Assessment(self.id, self.view.tasks))

    # ------------------------------------------------------------------ assessments
    def _on_assessments(self, messages: list[Message]) -> None:
        tasks = [t for m in messages for t in m.tasks]
        self.shared: Problem = shared_problem(self.view.agent + "-view", self.agents,
                                              self.capacity, self.view.criteria, tasks,
                                              self.ready)
        self.index = {b.id: k for k, b in enumerate(self.shared.bricks)}
        self.ev = ZoneEvaluator(self.shared)
        self.allowed: list[list[int]] = [list(range(len(b.options))) for b in self.shared.bricks]
        decisions = []
        joint = [k for k, b in enumerate(self.shared.bricks) if referee.is_joint(b)]
        preferred = None
        if joint and self.variant == "mortar" and any(
                referee.referee(self.shared.bricks[k]) == self.id for k in joint):
            preferred = self._market_s(self.params.market_complex_passes)
        for k in joint:
            b = self.shared.bricks[k]
            if referee.referee(b) != self.id:
                continue
            pref = tuple(b.options[preferred[k]].agents) if preferred else None
            decision, _ = referee.complex_decision(b, self.view.criteria, self.delta, pref)
            decisions.append(decision)
        self.phase = "complex"
        self._broadcast(Decisions(self.id, "complex", tuple(decisions)))

    def _market_s(self, passes: int | None = None) -> list[int]:
        """Mortar's allocation S over the options still allowed (computed once per stage)."""
        passes = self.params.market_improve_passes if passes is None else passes
        key = (passes, tuple(map(tuple, self.allowed)))
        if key not in self._s_cache:
            if self.ev.zoned:          # the zone model's S also sets the priority order
                self._s_cache[key], self._s_order[key] = market.zone_market(
                    self.ev, self.params.tie_weight, self.params.zone_market_passes,
                    self.allowed, self.params.balance_weight)
            else:
                self._s_cache[key] = market.auction(self.ev, self.params.tie_weight, passes,
                                                    self.allowed, self.params.balance_weight)
        self.market_order = self._s_order.get(key)
        return self._s_cache[key]

    def _apply(self, messages: list[Message]) -> None:
        for m in messages:
            for d in m.decisions:
                k = self.index[d.brick]
                opts = self.shared.bricks[k].options
                match = [o for o in range(len(opts)) if tuple(opts[o].agents) == tuple(d.agents)]
                if not match:
                    raise ProtocolError(f"{m.sender} decided {d.brick} for {'+'.join(d.agents)}, "
                                        "which is no option of it")
                self.allowed[k] = match

    # ------------------------------------------------------------------ redundancy
    def _on_complex(self, messages: list[Message]) -> None:
        self._apply(messages)
        decisions = []
        mine = [k for k, b in enumerate(self.shared.bricks)
                if len(self.allowed[k]) > 1 and referee.referee(b, self.allowed[k]) == self.id]
        if mine:
            if self.r2_mode == "endtime":
                preferred, finish = market.eft_market(self.ev, self.allowed)
            else:
                preferred, finish = self._market_s(), None
            for k in mine:
                b = self.shared.bricks[k]
                decision, _ = referee.simple_decision(
                    b, self.allowed[k], self.view.criteria, self.delta, self.r2_mode,
                    preferred[k], finish[k] if finish else None, self.params.r2_threshold)
                decisions.append(decision)
        if self.trade and self.id == self.team[0]:
            self.market_s = self._market_s()        # proposed in the first trade round
        self.phase = "simple"
        self._broadcast(Decisions(self.id, "simple", tuple(decisions)))

    def _on_simple(self, messages: list[Message]) -> None:
        self._apply(messages)
        undecided = [self.shared.bricks[k].id for k, a in enumerate(self.allowed) if len(a) != 1]
        if undecided:
            raise ProtocolError(f"no decision arrived for {', '.join(undecided)}")
        self.choice = [a[0] for a in self.allowed]
        if self.trade:
            self._start_trade()
        else:
            self._start_commitments()

    # ------------------------------------------------------------------ trade (mortar)
    def _start_trade(self) -> None:
        p = self.params
        self.search = market.Search(self.ev, self.choice, p.tie_weight, p.balance_weight,
                                    self.order)
        self.best_choice = list(self.choice)
        self.best_order = self.order
        self.best_key = self.search.current.key
        self.plan_starts: list[tuple[list[int], list[int]]] = []   # drawn plans not taken
        self.trade_round = 0
        self.phase = "trade"
        self._propose()

    def _lead(self, k: int) -> bool:
        return self.ev.problem.agents[self.ev.option_agents[k][self.search.choice[k]][0]].id == self.id

    def _propose(self) -> None:
        p = self.params
        s = self.search
        proposals: list[Proposal] = []
        if self.trade_round == 0 and self.id == self.team[0] and self.market_s:
            target = self.market_s
            changes = {k: o for k, o in enumerate(target) if o != s.choice[k]}
            order = self.market_order
            if order is not None and order != (s.order or list(range(s.n))):
                gain = s.try_plan(target, order).key - s.current.key
                if gain > p.eps:
                    proposals.append(self._proposal("market", changes, gain, order))
            elif changes:
                gain = s.try_change(changes).key - s.current.key
                if gain > p.eps:
                    proposals.append(self._proposal("market", changes, gain))
        if self.trade_round == 0 and self.ev.zoned and p.zone_draw_work > 0 \
                and p.zone_draw_samples > 0:          # round 0: whole plans, no moves
            self._propose_drawn(proposals)
            self._broadcast(TradeProposals(self.id, 0, tuple(proposals), s.steps))
            return
        mine = [k for k in range(s.n) if self._lead(k)]
        sample = None
        if self.ev.zoned:           # a seeded sample of the candidates (the same every run)
            size = p.trade_zone_max_work // max(1, p.trade_zone_rounds * len(self.team) * s.n)
            sample = (max(8, min(p.trade_zone_sample, size)),
                      random.Random(f"{self.seed}:{self.id}:"
                                                         f"{self.trade_round}:"
                                                         f"{self.stats['restarts']}"))
        for gain, kind, changes, order in market.best_moves(s, mine, p.trade_swap_window,
                                                            p.trade_proposals, p.eps, sample):
            proposals.append(self._proposal(kind, changes, gain, order))
        self._broadcast(TradeProposals(self.id, self.trade_round, tuple(proposals),
                                       s.steps))

    def _propose_drawn(self, proposals: list[Proposal]) -> None:
        """Zone model, trade round 0: my share of the drawn list schedules (my own seeded
        draws, so the team's shares differ); the best, if it beats the allocation, goes
        out as a whole plan (every brick's carriers and the priority order)."""
        p = self.params
        s = self.search
        size = len(self.team)
        built = construct.best_drawn(self.ev, random.Random(f"{self.seed}:{self.id}:draw"),
                                     p.zone_draw_work // size,
                                     max(1, p.zone_draw_samples // size), p.zone_draw_tail,
                                     p.zone_draw_key_noise, p.zone_draw_bid_noise)
        if built is None:
            return
        gain = s.try_plan(built.choice, built.order).key - s.current.key
        if gain > p.eps:
            proposals.append(self._proposal("plan", dict(enumerate(built.choice)), gain,
                                            built.order))

    def _proposal(self, kind: str, changes: dict[int, int], gain: float,
                  order: list[int] | None = None) -> Proposal:
        bricks = self.shared.bricks
        moves = tuple(Move(bricks[k].id, tuple(bricks[k].options[o].agents))
                      for k, o in sorted(changes.items()))
        return Proposal(kind, moves, gain, tuple(bricks[k].id for k in order or ()))

    def _changes(self, proposal: Proposal) -> dict[int, int]:
        out = {}
        for mv in proposal.moves:
            k = self.index[mv.brick]
            opts = self.shared.bricks[k].options
            out[k] = next(o for o in range(len(opts)) if tuple(opts[o].agents) == tuple(mv.agents))
        return out

    def _on_trade(self, messages: list[Message]) -> None:
        p = self.params
        s = self.search
        self.stats["trade_rounds"] += 1
        ranked = sorted(((pr.gain, m.sender, n, pr) for m in messages
                         for n, pr in enumerate(m.proposals)),
                        key=lambda x: (-x[0], x[1], x[2]))
        accepted = 0
        for _gain, _sender, _n, pr in ranked:
            changes = self._changes(pr)
            if pr.order:
                order = [self.index[b] for b in pr.order]
                self.ev.check_order(order)
                choice = list(s.choice)
                for k, o in changes.items():
                    choice[k] = o
                if s.try_plan(choice, order).key > s.current.key + p.eps:
                    s.load(choice, order)
                    accepted += 1
                elif len(self.plan_starts) < p.zone_draw_starts:
                    self.plan_starts.append((choice, order))    # a later descent's start
            elif s.try_change(changes, keep=True).key > s.current.key + p.eps:
                s.apply(changes)
                accepted += 1
        self.stats["trade_accepted"] += accepted
        if s.current.key > self.best_key + p.eps:
            self.best_key, self.best_choice = s.current.key, list(s.choice)
            self.best_order = list(s.order) if s.order is not None else None
        work = sum(m.work for m in messages)
        self.stats["trade_work"] = work
        self.trade_round += 1
        out_of_budget = (self.trade_round >= p.trade_max_rounds
                         or work >= (p.trade_zone_max_work if self.ev.zoned
                                     else p.trade_max_work))
        if accepted and not out_of_budget:
            self.stall = 0
            self._propose()
            return
        # zone model: the candidates were a sample; a round without a gain is no local
        # optimum yet, so draw new samples for a few rounds before perturbing
        self.stall = getattr(self, "stall", 0) + 1
        if self.ev.zoned and self.stall <= p.trade_zone_stall and not out_of_budget:
            self._propose()
            return
        self.stall = 0
        if not accepted and not out_of_budget and self.plan_starts:
            choice, order = self.plan_starts.pop(0)     # descend from the next drawn plan
            s.load(choice, order)
            self._propose()
            return
        if not accepted and self.stats["restarts"] < p.trade_restarts and not out_of_budget:
            self.stats["restarts"] += 1
            rng = random.Random(f"{self.seed}:{self.stats['restarts']}")
            s.order = self.best_order
            s.load(self.best_choice)
            s.apply(market.perturb(s, rng, p.trade_perturb_size))
            self._propose()
            return
        self.choice = list(self.best_choice)
        self.order = self.best_order
        self._start_commitments()

    # ------------------------------------------------------------------ commitments
    def _start_commitments(self) -> None:
        self.tasks = local_tasks(self.shared, self.choice, self.id)
        self.needed = needed_by_others(self.shared, self.choice, self.id)
        if self.ev.zoned:
            self.needed = sorted(set(self.needed) | set(zone_commitments(self.shared, self.choice,
                                                                         self.id)),
                                 key=lambda k: (self.index[k[0]], k[1]))
        self.known: dict[tuple[str, int], float] = {}
        self.partner_ready: dict[str, float] = {}
        self.sent_ends: dict[tuple[str, int], float] = {}
        self.sent_ready: dict[str, float] = {}
        self.commit_round = 0
        self.phase = "commit"
        self._commit_round()

    def _limit(self) -> int:
        p = self.params
        if p.max_rounds is None:
            return len(self.shared.bricks) + p.rounds_margin
        return int(p.max_rounds)

    def _commit_round(self) -> None:
        self.commit_round += 1
        if self.commit_round > self._limit():
            raise ProtocolError(
                f"the commitment exchange did not converge within {self._limit()} round(s) "
                f"(max_rounds={self.params.max_rounds}); schedules still violate commitments "
                "of other agents — raise max_rounds")
        self.stats["commit_rounds"] = self.commit_round
        if self.ev.zoned:
            if self.commit_round == 1:   # schedule_zoned, re-timed from the first change
                self.zoned_local = ZonedLocalScheduler(self.ev, self.choice, self.order, self.id)
            self.local: LocalSchedule = self.zoned_local.schedule(self.known, self.partner_ready)
        else:
            self.local = schedule(self.tasks, self.known, self.partner_ready,
                                  self.ready.get(self.id, 0.0))
        ends = {k: self.local.end(k) for k in self.needed}
        ready = dict(self.local.ready)
        new_ends = tuple(Commitment(b, ACTIONS[a], e) for (b, a), e in ends.items()
                         if self.sent_ends.get((b, a)) != e)
        new_ready = tuple(Ready(b, self.id, t) for b, t in ready.items()
                          if self.sent_ready.get(b) != t)
        changed = self.commit_round == 1 or bool(new_ends or new_ready)
        self.sent_ends, self.sent_ready = ends, ready
        self._broadcast(Commitments(self.id, self.commit_round, changed, new_ends, new_ready))

    def _on_commitments(self, messages: list[Message]) -> None:
        changed = False
        for m in messages:
            changed = changed or m.changed
            if m.sender == self.id:
                continue
            # chain: times only grow over the rounds, keep the latest bound; zones: a
            # brick can move earlier once a stale booking ahead of it is gone, keep the
            # latest value (the order is acyclic, so the values settle brick by brick)
            keep = (lambda old, new: new) if self.ev.zoned else max
            for c in m.ends:
                key = (c.brick, ACTION_INDEX[c.action])
                self.known[key] = keep(self.known.get(key, 0.0), c.end)
            for r in m.ready:
                self.partner_ready[r.brick] = keep(self.partner_ready.get(r.brick, 0.0), r.time)
        if changed:
            self._commit_round()
            return
        self.final = tuple(ScheduledTask(t.brick, t.agents, self.local.starts[t.brick])
                           for t in self.tasks)
        self.phase = "final"
        self._broadcast(Schedules(self.id, "final", self.final))
