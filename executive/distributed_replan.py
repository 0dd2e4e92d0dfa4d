"""Survivors carry on: when a peer's liveliness token goes away, the robots still up agree
on one state and re-plan the rest among themselves over the network.

Plugged into the local Executive as its recovery (the executor's `recover` hooks: `step`,
`on_failure`, `idle`, `fill`):

1. **drain**: my runner finishes the action it is in (a joint action with the lost robot
   is dropped at once) and hovers;
2. **halt**: I publish a `halt` event: my position, the brick I hold, and every event of
   the lost robot I hold (a relay, so all survivors end with the same events of it);
3. **agree**: once a halt of the current plan version from every survivor is in (each
   sender's events arrive in order, so I then hold all their events before the halt), every
   survivor folds the same events into the same `MissionState` (planner/state.py);
4. **re-plan**: the survivors' GPGP agents re-coordinate over Zenoh (channel
   `replan<v>`) on `restrict(problem, state)` — in a worker thread, so setpoints keep
   streaming — and each builds the same new plan from every survivor's final schedule;
5. **apply**: the Board switches to the new version (its claims, fresh rendezvous) and my
   runner gets its new actions (done ones stay done).

If the agreement or the re-plan does not finish within AGREE_S / the planning timeouts,
the survivor fails with the reason and comes to its safe state (hold, then land).  A peer
that comes back is a new session: never one of the survivors (transport/liveness.py).
The executive ends once every robot still up has said `idle` for the current version.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from executive.replan import (Replan, carried_brick, hand_over, picked_positions,
                              placed_bricks, take_over)
from executive.runner import ActionFailed
from planner.state import AgentState, MissionState

AGREE_S = 10.0            # wall s for every survivor's halt to arrive
PARTNER_S = 10.0          # wall s for a joint partner's failure to arrive after its miss


@dataclass
class ReplanContext:
    mission: object
    problem: object                 # the full problem (restricted from each state)
    session: object
    liveness: object
    mission_id: str
    session_id: str
    params: object
    variant: str
    seed: int
    configs: dict
    out_dir: Path
    say: Callable[[str], None]


def agreed_state(mission, plan, version: int, halts: dict[str, dict], finished: dict,
                 pile_taken: set, out: dict[str, str]) -> MissionState:
    """The state every survivor computes from the same halts and events."""
    t = max(h["t"] for h in halts.values())
    placed = placed_bricks(finished)
    held = {a: h.get("carrying") for a, h in halts.items()}
    for a, b in list(held.items()):          # a joint brick needs every carrier still up
        need = set(plan.bricks.get(b, {}).get("agents", [])) if b else set()
        if b and {x for x, y in held.items() if y == b} != need:
            held[a] = None
    agents = [AgentState(a, True, tuple(h["pos"]) if h.get("pos") else None, t, held[a])
              for a, h in sorted(halts.items())]
    for a in mission.agents:
        if a.id not in halts:
            agents.append(AgentState(a.id, False, None, t, None,
                                     out.get(a.id, "not up at the re-plan")))
    taken: dict[str, list[int]] = {}
    for colour, k in sorted(pile_taken):
        taken.setdefault(colour, []).append(k)
    return MissionState(mission.sha256, t, version, tuple(sorted(placed)), (), tuple(agents),
                        {c: tuple(v) for c, v in taken.items()}, {})


def lost_obstacles(halts: dict[str, dict]) -> list[tuple[str, tuple[float, float]]]:
    """Where the lost vehicles were last seen, by any survivor (all of it: conservative,
    and the same list in every process)."""
    seen = set()
    for h in halts.values():
        for agent, pos in (h.get("lost_pos") or {}).items():
            if pos:
                seen.add((agent, (round(pos[0], 3), round(pos[1], 3))))
    return sorted(seen)


def around_obstacles(mission, state: MissionState, problem, obstacles, radius_m: float):
    """A lost vehicle keeps its place (its failsafe holds or lands it there): the pile
    positions within the claim radius of it count as taken (the planner picks others or
    drops the highest bricks), and bricks whose slot lies within it are out of reach, with
    what rests on them.  Returns (state, problem, dropped)."""
    from dataclasses import replace

    from planner.wall import pile_positions, pile_size

    def near(xy) -> str:
        for agent, o in obstacles:
            if math.dist(xy[:2], o) < radius_m:
                return f"{agent} (lost) stays at ({o[0]:.1f}, {o[1]:.1f})"
        return ""
    if not obstacles:
        return state, problem, {}
    taken = {c: set(v) for c, v in state.pile_taken.items()}
    for colour in mission.piles:
        for k, p in enumerate(pile_positions(mission, colour, pile_size(mission, colour))):
            if near(p):
                taken.setdefault(colour, set()).add(k)
    # a survivor holding a brick whose slot is blocked can place it nowhere: it is out
    # (it flies home with it) and the brick with it
    agents = []
    for a in state.agents:
        geometry = next((b.geometry for b in problem.bricks if b.id == a.carrying), None)
        why = near(geometry.centre) if a.carrying and geometry is not None else ""
        agents.append(replace(a, available=False, carrying=None, reason=(
            f"holds {a.carrying}, whose slot is next to where {why}")) if why else a)
    state = replace(state, agents=tuple(agents),
                    pile_taken={c: tuple(sorted(v)) for c, v in taken.items()})
    carried = {a.carrying for a in state.agents if a.carrying}
    dropped: dict[str, str] = {}
    ids = {b.id for b in problem.bricks}
    for b in sorted(problem.bricks, key=lambda x: x.geometry.layer if x.geometry else 0):
        if b.id in carried or b.geometry is None:
            continue
        why = near(b.geometry.centre)
        if why:
            dropped[b.id] = f"its slot is next to where {why}"
        elif any(s in dropped for s in b.geometry.supports):
            dropped[b.id] = f"rests on {', '.join(x for x in b.geometry.supports if x in dropped)}"\
                            ", which will not be there"
    keep = tuple(b for b in problem.bricks if b.id not in dropped)
    ids = {b.id for b in keep}
    problem = replace(problem, bricks=keep, precedences=tuple(
        p for p in problem.precedences if p.frm[0] in ids and p.to[0] in ids))
    return state, problem, dropped


def _let_go(r):
    """Open the gripper on my end of a joint brick the partner did not hold (the brick
    stays on the pile), then hover for the re-plan."""
    yield from r.open_gripper()
    yield from r.hover()


def why_out(lost: dict) -> str:
    """Why a peer is out of the team (Watch.lost's entry for it)."""
    if lost.get("failed"):
        return f"failed: {lost['failed']} (it came to its safe state)"
    return "lost: its liveliness token went away"


class NetRecoverer:
    def __init__(self, executive, board, watch, ctx: ReplanContext):
        self.ex, self.board, self.watch, self.ctx = executive, board, watch, ctx
        self.me = board.me
        self.phase = "run"                 # run | drain | agree | planning
        self.out: dict[str, str] = {}      # robots out: why
        self.reasons: list[str] = []
        self.replans: list[Replan] = []
        self.versions = [(0.0, executive.plan)]
        self.pile_taken: set = set()
        self.current: Replan | None = None
        self.state: MissionState | None = None
        self.deadline = 0.0
        self._thread: threading.Thread | None = None
        self._result: tuple | None = None
        self.timings: list[dict] = []      # per re-plan: detection, agreement, planning (wall)
        self.obstacles: list = []          # (lost agent, xy) where it stays
        self._partner_wait: tuple | None = None   # (wall deadline, my failure) — see on_failure

    @property
    def runner(self):
        return self.ex.runners[0]

    @property
    def version(self) -> int:
        return self.board.version

    def survivors(self) -> list[str]:
        alive = self.ctx.liveness.alive()
        return sorted([self.me] + [p for p in self.board.peers_
                                   if p not in self.out and p not in self.board.byes
                                   and self.watch.sessions.get(p) in alive.get(p, ())])

    # -- the executor's hooks ---------------------------------------------------------------
    @property
    def idle(self) -> bool:
        if self.phase != "run":
            return False
        done = self.board.idle.get(self.version, set())
        return all(p in done or p in self.board.byes for p in self.survivors())

    def on_failure(self, r, exc, t: float):
        """My own failure: my safe state, and the survivors re-plan without me — unless
        the failure was my joint partner's (its end of the brick missed, mine held): then
        I hover and wait for the partner's failure to come in, and re-plan as a survivor.
        If it has not come within PARTNER_S, the failure stands."""
        if exc.kind == "grasp_missed" and getattr(r, "grasp_held", False) \
                and self.phase == "run" and self._partner_wait is None:
            self.ex.log.add(t, r.id, exc.action, "failed", None, f"[{exc.kind}] {exc.reason}")
            self.ex.log.add(t, r.id, exc.action, "recovery", None,
                            "the partner missed its end: hovering, to re-plan without it")
            self._partner_wait = (time.monotonic() + PARTNER_S, exc)
            r.hold_now()
            r._program = _let_go(r)
            return None
        return exc

    def fill(self, out) -> None:
        out.replans = list(self.replans)
        out.versions = list(self.versions)
        out.out = dict(self.out)

    def step(self, t: float):
        if self.phase == "run":
            return self._run(t)
        if self.phase == "drain":
            r = self.runner
            if not (r.hovering or r.done) and (self.me in self.board.requests
                                               or r.waiting_supports):
                r.hold_now()          # waiting for airspace or supports: they may never
                #                       come (the lost vehicle may stand in it, or lay them)
            if r.hovering or r.done:
                self._halt(t)
            return None
        if self.phase == "agree":
            return self._agree(t)
        return self._planning(t)

    # -- phases -----------------------------------------------------------------------------
    def _run(self, t: float):
        new = [a for a in self.watch.lost if a not in self.out]
        if self._partner_wait is not None:
            if new:
                self._partner_wait = None
            elif time.monotonic() > self._partner_wait[0]:
                return self._partner_wait[1]
        if new:
            for a in new:
                self.out[a] = why_out(self.watch.lost[a])
                self.ex.log.add(t, a, "", "lost", None, self.out[a])
            self.reasons.append(", ".join(
                f"{a} {'failed' if self.watch.lost[a].get('failed') else 'lost'}" for a in new))
            self.timings.append({"lost": new, "seen_unix": min(
                self.watch.lost[a]["seen_unix"] for a in new), "drain_unix": time.time()})
            self.ctx.say(f"{self.me}: {', '.join(new)} lost: finishing my action, then "
                         "re-planning with the survivors")
            self._drain()
            self.phase = "drain"
            return None
        if self.runner.done and self.version not in self._said():
            self.board.say_idle()
        return None

    def _said(self) -> set[int]:
        return {v for v, who in self.board.idle.items() if self.me in who}

    def _drain(self) -> None:
        r = self.runner
        carried = getattr(r, "carrying", None)
        if carried and set(self.ex.plan.bricks.get(carried, {}).get("agents", ())) & set(self.out):
            # a joint brick whose partner is lost: it falls with the partner's failsafe, and
            # one carrier alone cannot hold it (restrict() treats it the same way)
            r.carrying = None
            r.log("give_up", f"{carried}: its partner is lost")
        if r.done or r.hovering:
            return
        partners = set(r.current.partners) if r.current else set()
        # waiting for its supports' PDs or for airspace, it may wait for ever on the lost
        # robot (as in process, executive/replan.py): it gives the action up at once
        waiting = r.waiting_supports or self.me in self.board.requests
        if r.current is None or partners & set(self.out) or waiting:
            r.hold_now()
        else:
            r.hold_after = True

    def _halt(self, t: float) -> None:
        r, board = self.runner, self.board
        placed = placed_bricks(board.finished)
        pos = r.position()
        data = {"t": round(t, 6), "pos": None if pos is None else [round(v, 4) for v in pos],
                "carrying": None if r.done else carried_brick(r, self.ex.plan, board.finished,
                                                              placed),
                "relay": {a: board.relay_of(a) for a in sorted(self.out)},
                "lost_pos": {a: board.positions.get(a) for a in sorted(self.out)}}
        board.halt(t, data)
        self.timings[-1]["halt_unix"] = time.time()
        self.deadline = time.monotonic() + AGREE_S
        self.phase = "agree"

    def _agree(self, t: float):
        board = self.board
        new = [a for a in self.watch.lost if a not in self.out]
        for a in new:                      # lost while we agree: out as well
            self.out[a] = why_out(self.watch.lost[a])
        halts = board.halts.get(self.version, {})
        survivors = self.survivors()
        if not all(a in halts for a in survivors):
            if time.monotonic() > self.deadline:
                missing = [a for a in survivors if a not in halts]
                return ActionFailed(self.me, "", f"survivors did not agree on the state within "
                                    f"{AGREE_S:g} s (no halt from {', '.join(missing)})",
                                    "internal")
            return None
        agreed = {a: h for a, h in halts.items() if a in survivors}
        for a in self.out:
            board.cut.add(a)               # every survivor holds the same events of it now
        self.pile_taken |= picked_positions(self.ex.plan, board.finished)
        self.state = agreed_state(self.ctx.mission, self.ex.plan, self.version, agreed,
                                  board.finished, self.pile_taken, self.out)
        self.obstacles = lost_obstacles(agreed)
        self.current = Replan(self.version + 1, self.state.t_s,
                              ", ".join(dict.fromkeys(self.reasons)))
        self.timings[-1]["agreed_unix"] = time.time()
        self.timings[-1]["survivors"] = sorted(agreed)
        self.ex.log.add(t, "", "", "replan_start", None,
                        f"v{self.version + 1}: {self.current.reason}; survivors "
                        f"{', '.join(sorted(agreed))}")
        self._result = None
        self._thread = threading.Thread(target=self._work, args=(self.state, sorted(agreed)),
                                        daemon=True, name="mortar-net-replan")
        self._thread.start()
        self.phase = "planning"
        return None

    def _work(self, state: MissionState, survivors: list[str]) -> None:
        from executive.distributed_run import team_plan
        from planner.check import check_plan
        from planner.gpgp.network import NetParams, plan_agent, slot
        from planner.plan import build_plan
        from dataclasses import replace

        from planner.state import restrict
        from transport.zenoh_transport import ZenohTransport

        c = self.ctx
        started = time.perf_counter()
        transport = None
        try:
            state, _p, _d = around_obstacles(c.mission, state, c.problem, self.obstacles,
                                             self.board.claim_radius_m)
            self.state = state
            r = restrict(c.problem, state, c.mission)
            state, problem, blocked = around_obstacles(c.mission, state, r.problem,
                                                       self.obstacles, self.board.claim_radius_m)
            r = replace(r, problem=problem, dropped={**r.dropped, **blocked})
            solver = {"name": "gpgp", "variant": c.variant, "seed": c.seed,
                      "from_state": {"t_s": state.t_s, "plan_version": state.plan_version + 1,
                                     "placed": list(r.placed), "dropped": dict(r.dropped),
                                     "obstacles": [[a, list(o)] for a, o in self.obstacles]}}
            if self.me not in {a.id for a in r.problem.agents}:     # out of the new plan
                why = next((a.reason for a in state.agents if a.id == self.me), "")
                plan = build_plan(c.mission, replace(r.problem, bricks=(), precedences=()),
                                  {}, {**solver, "excluded": why}, 0.0, state)
            elif not r.problem.bricks:
                plan = build_plan(c.mission, r.problem, {}, {**solver, "note":
                                  "nothing left to plan"}, 0.0, state)
            else:
                transport = ZenohTransport(c.session, c.mission_id, self.me,
                                           tuple(a.id for a in r.problem.agents),
                                           f"replan{state.plan_version + 1}", c.session_id,
                                           slot=slot)
                out = plan_agent(r.problem, self.me, transport, c.liveness, c.params,
                                 c.variant, c.seed, NetParams(join_s=5.0, retry_s=0.5,
                                                              timeout_s=10.0, linger_s=2.0))
                plan = team_plan(c.mission, r.problem, out, solver, state)
            # the checker knows restrict()'s drops, not the bricks next to a lost vehicle
            problems = [] if plan.solver.get("excluded") else [
                v for v in check_plan(c.mission, plan, state)
                        if not any(v.startswith(f"brick {b} (") and v.endswith("never placed")
                                   for b in blocked)]
            if problems:
                raise RuntimeError(f"the new plan violates the model: {problems[0]}")
            self._result = (plan, "", time.perf_counter() - started)
        except Exception as exc:  # noqa: BLE001 - a failed re-plan ends in the safe state
            self._result = (None, f"{type(exc).__name__}: {exc}", time.perf_counter() - started)
        finally:
            if transport is not None:
                transport.close()

    def _planning(self, t: float):
        if self._thread is None or self._thread.is_alive():
            return None
        self._thread = None
        plan, error, secs = self._result
        rp = self.current
        rp.planning_s = secs
        self.timings[-1]["planned_unix"] = time.time()
        self.timings[-1]["planning_s"] = secs
        if plan is None:
            rp.error = error
            self.replans.append(rp)
            return ActionFailed(self.me, "", f"re-plan among the survivors failed: {error}",
                                "internal")
        self._apply(plan, rp, t)
        return None

    def _apply(self, plan, rp: Replan, t: float) -> None:
        from executive.distributed_airspace import claim_table
        from planner.plan import write_plan

        ex, board = self.ex, self.board
        take_over(rp, ex.plan, plan, board, self.state)
        self.replans.append(rp)
        board.new_version(rp.version, claim_table(plan, self.ctx.configs))
        board.airspace.withdraw(self.me)        # a claim refused under the old version
        ex.plan = plan
        self.versions.append((t, plan))
        if not plan.solver.get("excluded"):          # my empty view is not the team's plan
            write_plan(plan, Path(self.ctx.out_dir) / f"plan-{rp.version}.json")
        else:
            self.ctx.say(f"{self.me}: out of the new plan: {plan.solver['excluded']}")
        ex.log.add(t, "", "", "replan", None, rp.line())
        self.ctx.say(f"{self.me}: re-plan " + rp.line())
        hand_over(self.runner, plan, self.state)
        self.reasons = []
        self.phase = "run"
