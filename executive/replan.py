"""Re-planning in flight: the live MissionState from what the executive knows, the re-plan
itself on a worker thread (so the runners keep streaming setpoints while it runs), and
what changed between two plan versions.

The executor drives it (executive/executor.py): on a failure the recovery policy answers
"replan" → every healthy runner finishes the action it is in and hovers → `live_state`
→ `Replanner.start` → the runners hover until `Replanner.poll` returns the new plan →
each runner gets its new action list (actions already done stay done).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from mavlink_iface.telemetry import GRIPPER_HOLDING
from planner.plan import Plan
from planner.state import AgentState, MissionState, write_state

# automatic modes a failsafe holds a vehicle in where it is (PX4's offboard loss: HOLD;
# ArduCopter: BRAKE — its "HOLD" is LOITER, a pilot's mode; ArduRover: HOLD)
FAILSAFE_HOLD_MODES = {("px4", "uav"): ("HOLD",), ("px4", "ugv"): ("HOLD",),
                       ("ardupilot", "uav"): ("BRAKE",), ("ardupilot", "ugv"): ("HOLD",)}


def failsafe_hold(vehicle_type: str, autopilot: str, mode: str | None) -> bool:
    """The vehicle's failsafe holds it where it is (a UAV hovering in the air): control is
    taken back once, and a vehicle that goes out is told to land (a rover: to hold); a
    pilot's mode, RTL or LAND is not fought."""
    return mode in FAILSAFE_HOLD_MODES.get((autopilot, vehicle_type), ())


@dataclass
class Replan:
    """One re-plan, as logged and summarised."""

    version: int                      # the new plan's version (the first plan is 1)
    t_s: float                        # plan clock when the state was taken
    reason: str
    planning_s: float = 0.0
    state_file: str = ""
    placed: int = 0
    to_build: int = 0
    dropped: dict[str, str] = field(default_factory=dict)
    moved: list[str] = field(default_factory=list)    # bricks that changed carriers
    error: str = ""

    def line(self) -> str:
        what = (f"{self.to_build} brick(s) to build, {self.placed} placed"
                + (f", {len(self.dropped)} out of reach" if self.dropped else "")
                + (f", {len(self.moved)} reassigned" if self.moved else ""))
        return (f"v{self.version} at {self.t_s:.1f} s ({self.reason}): {what}; planned in "
                f"{self.planning_s * 1000:.0f} ms" + (f" — FAILED: {self.error}" if self.error
                                                     else ""))


def placed_bricks(finished: dict[str, float]) -> set[str]:
    return {aid.split("/")[2] for aid in finished if aid.count("/") == 2
            and aid.split("/")[1] == "PD"}


def picked_positions(plan: Plan, finished: dict[str, float]) -> set[tuple[str, int]]:
    """(colour, pile index) of every brick of `plan` whose pickup finished."""
    out = set()
    for a in plan.actions():
        if a.action == "PU" and a.id in finished:
            info = plan.bricks.get(a.brick, {})
            k = info.get("pile_index")
            if k is not None and k >= 0:
                out.add((info.get("colour", a.colour), int(k)))
    return out


def carried_brick(runner, plan: Plan, finished: dict[str, float], placed: set[str],
                  lost_t: dict[str, float] | None = None) -> str | None:
    """The brick a healthy runner holds: picked up (after it was last lost), not placed,
    and (if the vehicle reports its gripper) still held."""
    mine = plan.agents.get(runner.id, {}).get("actions", [])
    for a in mine:
        if a.action == "PU" and a.id in finished and a.brick not in placed \
                and finished[a.id] > (lost_t or {}).get(a.brick, -1.0):
            grip = runner.link.tel.gripper
            if runner.cfg.gripper.confirm == "gripper_state" and grip is not None \
                    and grip != GRIPPER_HOLDING:
                return None
            return a.brick
    return None


def live_state(mission, plan: Plan, version: int, t_s: float, runners, finished,
               pile_taken: set[tuple[str, int]], lost: dict[str, str],
               lost_t: dict[str, float] | None = None,
               blocked: dict[str, str] | None = None) -> MissionState:
    """The executive's knowledge now, as the planner reads it."""
    placed = placed_bricks(finished)
    held = {r.id: None if r.out else carried_brick(r, plan, finished, placed, lost_t)
            for r in runners}
    # a joint brick is carried only while every one of its carriers still holds it
    for rid, b in list(held.items()):
        need = set(plan.bricks.get(b, {}).get("agents", [])) if b else set()
        if b and {x for x, y in held.items() if y == b} != need:
            held[rid] = None
    agents = []
    for r in runners:
        agents.append(AgentState(r.id, not r.out, r.position(), t_s, held[r.id],
                                 r.out_reason if r.out else ""))
    taken: dict[str, list[int]] = {}
    for colour, k in sorted(pile_taken):
        taken.setdefault(colour, []).append(k)
    known = {r.id for r in runners}
    for a in mission.agents:                 # agents without a runner (not in the plan)
        if a.id not in known:
            agents.append(AgentState(a.id, False, None, t_s, None, "not in the plan"))
    return MissionState(mission.sha256, t_s, version, tuple(sorted(placed)), (),
                        tuple(agents), {c: tuple(v) for c, v in taken.items()},
                        {b: why for b, why in lost.items() if b not in placed},
                        {b: why for b, why in (blocked or {}).items() if b not in placed})


def changes(old: Plan, new: Plan) -> list[str]:
    """Bricks whose carriers differ between two versions (both still planned)."""
    out = []
    for b, info in new.bricks.items():
        before = old.bricks.get(b)
        if before and before.get("agents") != info.get("agents"):
            out.append(f"{b}: {'+'.join(before['agents'])} -> {'+'.join(info['agents'])}")
    return out


def take_over(rp: Replan, old: Plan, new: Plan, board, state: MissionState) -> None:
    """A new plan version arrives: fill in what the re-plan changed, and forget the started
    and finished actions of bricks that are neither on the wall nor carried (the new
    version does them again)."""
    info = new.solver.get("from_state", {})
    rp.dropped = dict(info.get("dropped", {}))
    rp.placed = len(info.get("placed", []))
    rp.to_build = len(new.bricks)
    rp.moved = changes(old, new)
    keep = set(placed_bricks(board.finished))
    keep |= {a.carrying for a in state.agents if a.carrying}
    for table in (board.finished, board.started):
        for aid in [k for k in table if k.count("/") == 2 and k.split("/")[2] not in keep]:
            del table[aid]


def hand_over(runner, plan: Plan, state: MissionState) -> None:
    """A runner still in the team takes its part of a new plan version."""
    held = {a.id: a.carrying for a in state.agents}
    if hasattr(runner, "carrying"):    # what it holds now is what the state says:
        runner.carrying = held.get(runner.id)   # a brick lost meanwhile is not held twice
    if runner.done:
        runner._prepared = False       # it finished (landed / holding): start again
    runner.new_plan(plan.agents.get(runner.id, {}).get("actions", []))


def part_pairs(ex, plan: Plan, t: float, log) -> None:
    """Ex-partners the new plan splits while they still hover side by side (a joint
    brick lost, or given to others) may leave each other (executive/airspace.py part)."""
    air = getattr(ex.ctx.board, "airspace", None)
    if air is None:
        return
    nxt = {}
    for x in ex.runners:
        acts = plan.agents.get(x.id, {}).get("actions", [])
        first = next((a for a in acts if a.id not in ex.ctx.board.finished), None)
        nxt[x.id] = first.brick if first is not None and first.partners else ""
    for pair in air.part(nxt):
        a, b = sorted(pair)
        log(t, a, "", "parting", f"{a} and {b} leave each other after the re-plan: "
            "not separated until their leases are apart")


def options_of(plan):
    """SolveOptions that re-plan under the plan's own model (a plan without one is the
    chain's, as the checker reads it)."""
    from planner.solvers import SolveOptions

    return SolveOptions(model=plan.solver.get("model", "chain"))


class Replanner:
    """Plans the rest of the mission from a state with one solver, on a worker thread."""

    def __init__(self, mission, solver: str = "gpgp", options=None,
                 out_dir: Path | None = None):
        from planner.solvers import SolveOptions

        self.mission = mission
        self.solver = solver
        self.options = options or SolveOptions()
        self.out_dir = out_dir
        self._thread: threading.Thread | None = None
        self._result: tuple | None = None

    def start(self, state: MissionState) -> str:
        """Write the state file (if there is a run directory) and start planning."""
        path = ""
        if self.out_dir is not None:
            p = Path(self.out_dir) / f"state-{state.plan_version}.json"
            write_state(state, p)
            path = str(p)
        self._result = None
        self._thread = threading.Thread(target=self._work, args=(state,), daemon=True,
                                        name="mortar-replan")
        self._thread.start()
        return path

    def _work(self, state: MissionState) -> None:
        from planner.check import check_plan
        from planner.solvers import plan_mission

        started = time.perf_counter()
        try:
            plan, _ = plan_mission(self.mission, self.solver, self.options, state=state)
            problems = check_plan(self.mission, plan, state)
            if problems:
                raise RuntimeError(f"the new plan violates the model: {problems[0]}")
            self._result = (plan, "", time.perf_counter() - started)
        except Exception as exc:  # noqa: BLE001 - a failed re-plan ends in the safe state
            self._result = (None, f"{type(exc).__name__}: {exc}", time.perf_counter() - started)

    def poll(self) -> tuple | None:
        """(plan or None, error, planning seconds) once done, else None."""
        if self._thread is None or self._thread.is_alive():
            return None
        self._thread = None
        return self._result


class Recoverer:
    """The executor's recovery: applies the policy to each failure, drains the runners,
    takes the live state, re-plans on the worker thread, hands out the new plan."""

    def __init__(self, executive, replanner: Replanner, policy):
        self.ex = executive
        self.replanner = replanner
        self.policy = policy
        self.phase = "run"                 # run | drain | planning
        self.reasons: list[str] = []
        self.dirty = False                 # a failure arrived while planning: plan again
        self.replans: list[Replan] = []
        self.versions: list[tuple[float, Plan]] = [(0.0, executive.plan)]
        self.pile_taken: set[tuple[str, int]] = set()
        self.lost: dict[str, str] = {}
        self.lost_t: dict[str, float] = {}       # plan clock when each was lost
        self.blocked: dict[str, str] = {}        # unbuilt slots a lost brick lies on
        self.missed: dict[tuple[str, int], int] = {}   # pile position -> grasps missed there
        self.repeats: dict[tuple, int] = {}      # (agent, kind, action) -> failures
        self.recovered: list[str] = []
        self.current: Replan | None = None
        self.state: MissionState | None = None
        self.overrun_version = 0                 # the version an overrun re-plan was made for

    @property
    def idle(self) -> bool:
        return self.phase == "run"

    def _log(self, t: float, agent: str, action: str, event: str, detail: str) -> None:
        self.ex.log.add(t, agent, action, event, None, detail)

    # -- failures -------------------------------------------------------------------------
    def on_failure(self, r, exc, t: float):
        """None when the failure is taken care of; else the failure (-> safe state)."""
        from executive.recovery import decide, responses

        if r.out:                                    # a retiring vehicle
            from executive.runner import RETIRE_GRACE_S
            if exc.kind == "link_lost" and t - getattr(r, "retired_t", t) < RETIRE_GRACE_S:
                return None                          # its link may come back: keep trying
            r.done, r.streaming = True, False
            self.ex.ctx.board.positions.pop(r.id, None)
            self._log(t, r.id, "", "out", f"[{exc.kind}] {exc.reason}")
            return None
        key = (r.id, exc.kind, exc.action)
        # a joint grasp that failed on the partner's end is not this vehicle's repeat
        if not (exc.kind == "grasp_missed" and getattr(r, "grasp_held", False)):
            self.repeats[key] = self.repeats.get(key, 0) + 1
        # a vehicle that left our control mode for a pilot's or a landing mode is not
        # fought; one its failsafe holds where it is (PX4's offboard loss: HOLD) is taken
        # back, and landed if it goes out — or it would hover until its battery ends
        hovering = exc.kind == "mode_lost" and failsafe_hold(r.cfg.type, r.cfg.autopilot,
                                                             r.link.tel.mode)
        if hovering and r.link.alive() and self.repeats.get(key, 1) < 2 \
                and dict(responses(self.policy)).get("mode_lost") == "replan" \
                and len(self.replans) < self.policy.max_replans:
            # its failsafe only holds it (our stream stalled, or the link dropped out): take
            # control back and keep it in the team; a second time on this action, it is out
            self._log(t, r.id, exc.action, "failed", f"[{exc.kind}] {exc.reason}")
            self._log(t, r.id, exc.action, "recovery", "mode_lost: the failsafe holds it, "
                      "taking control back, re-planning from the live state")
            self.recovered.append(f"{exc} [{exc.kind}] -> regain")
            r._program = r.regain()
            next(r._program)                       # (marks it regaining before the drain)
            return self._replan_for(r, exc.kind)
        d = decide(exc.kind, self.policy, len(self.replans), r.link.alive(),
                   exc.kind == "mode_lost" and not hovering, self.repeats.get(key, 1))
        if d.response == "safe_stop":
            return exc
        self._log(t, r.id, exc.action, "failed", f"[{exc.kind}] {exc.reason}")
        self._log(t, r.id, exc.action, "recovery", d.why)
        self.ex.say(f"recovery: {exc} -> {d.why}")
        self.recovered.append(f"{exc} [{exc.kind}] -> {d.response}")
        plan, board = self.ex.plan, self.ex.ctx.board
        brick = exc.action.split("/")[2] if exc.action.count("/") == 2 else ""
        if exc.kind == "grasp_missed" and brick in plan.bricks:
            # the brick is likely still there (a gripper fault): try it again once; a
            # second miss at the same pile position gives that pile brick up
            info = plan.bricks[brick]
            spot = (info["colour"], int(info["pile_index"]))
            self.missed[spot] = self.missed.get(spot, 0) + 1
            if self.missed[spot] >= 2:
                self.pile_taken.add(spot)
                self.lost[brick] = (f"grasp missed twice at {spot[0]} pile brick {spot[1]}")
        if exc.kind == "brick_lost":
            lost = getattr(r, "lost_brick", None) or brick
            if lost:
                self.lost[lost] = exc.reason
                self._taken(plan, lost)
                self._fell(plan, lost, r, t)
        if d.agent_out:
            held = carried_brick(r, plan, board.finished, placed_bricks(board.finished))
            if held:
                self.lost[held] = f"its carrier {r.id} is out ({exc.kind})"
                self._taken(plan, held)
                self._fell(plan, held, r, t)
            where = board.positions.get(r.id) or r.position()
            r.retire(d.command, f"{exc.kind}: {exc.reason}")
            board.free(r.id, where)
            board.positions.pop(r.id, None)
            self._stays(r.id, where, t)
        else:
            r.hold_now()
        return self._replan_for(r, exc.kind)

    def _replan_for(self, r, kind: str) -> None:
        """Ask for a re-plan (again, if one is under way) and drain the runners."""
        self.reasons.append(f"{r.id} {kind}")
        if self.phase == "planning":
            self.dirty = True
        self.phase = "planning" if self.phase == "planning" else "drain"
        self._drain()
        return None

    def _taken(self, plan: Plan, brick: str) -> None:
        """A lost brick's pile position is empty now (it was picked up)."""
        self.lost_t[brick] = self._now()
        info = plan.bricks.get(brick, {})
        if info.get("pile_index", -1) >= 0:
            self.pile_taken.add((info["colour"], int(info["pile_index"])))

    def _fell(self, plan: Plan, brick: str, r, t: float) -> None:
        """A lost brick fell under its carriers (their last known positions): the unbuilt
        slots it may lie on are blocked for every later plan (planner/debris.py)."""
        from planner.debris import blocked_slots

        info = plan.bricks.get(brick, {})
        if not info.get("colour") or info["colour"] not in self.replanner.mission.bricks:
            return
        known = self.ex.ctx.board.positions
        pts = [known[a] for a in info.get("agents", []) if a in known]
        if not pts and r.position() is not None:
            pts = [r.position()]
        if not pts:
            return
        xy = (sum(p[0] for p in pts) / len(pts), sum(p[1] for p in pts) / len(pts))
        placed = placed_bricks(self.ex.ctx.board.finished)
        for slot, why in blocked_slots(self.replanner.mission, placed, xy,
                                       float(info.get("yaw_deg", 0.0)), info["colour"],
                                       f"lost brick {brick} may lie on it").items():
            if slot not in self.blocked:
                self.blocked[slot] = why
                self._log(t, r.id, "", "blocked", f"{slot}: {why}")

    def _stays(self, agent: str, where, t: float) -> None:
        """A vehicle out stays where it went out (its failsafe holds or lands it there):
        the slots and pile positions that work would have to come too close to it for are
        out of every later plan (planner/debris.py, near_vehicle)."""
        from planner.debris import near_vehicle

        if where is None:
            return
        air = self.ex.ctx.board.airspace
        zones = self.ex.ctx.zones
        radius = air.min_separation_m + air.margin_m + (zones.margin_m if zones else
                                                        air.margin_m)
        why = f"{agent} (out) stays at ({where[0]:.1f}, {where[1]:.1f})"
        slots, piles = near_vehicle(self.replanner.mission,
                                    placed_bricks(self.ex.ctx.board.finished),
                                    (where[0], where[1]), radius, why)
        for slot, reason in sorted(slots.items()):
            if slot not in self.blocked:
                self.blocked[slot] = reason
                self._log(t, agent, "", "blocked", f"{slot}: {reason}")
        self.pile_taken |= piles

    def _now(self) -> float:
        ex = self.ex
        return ex.clock.now() - ex.ctx.t0

    def _drain(self) -> None:
        """Every runner still in finishes the action it is in and hovers; joint actions
        whose partner stopped are abandoned at once."""
        runners = [x for x in self.ex.runners if not x.out]
        stopped = {x.id for x in self.ex.runners if x.out or x.hovering}
        air = self.ex.ctx.board.airspace
        changed = True
        while changed:
            changed = False
            for x in runners:
                if x.hovering or x.id in stopped and x.current is None:
                    continue
                partners = set(x.current.partners) if x.current else set()
                # a runner waiting (for its supports' PDs, for airspace) may wait for ever
                # on someone who stopped: it gives its action up at once
                waiting = x.waiting_supports or (air is not None and x.id in air.pending)
                if x.current is None or partners & stopped or waiting:
                    x.hold_now()
                    stopped.add(x.id)
                    changed = True
                else:
                    x.hold_after = True

    # -- stepping -------------------------------------------------------------------------
    def step(self, t: float):
        """Advance the re-plan; returns a failure only when the re-plan itself failed."""
        if self.phase == "drain":
            if all(x.out or x.hovering or x.done for x in self.ex.runners):
                self._start(t)
            return None
        if self.phase == "run":
            self._watch_overrun(t)
            return None
        if self.phase != "planning":
            return None
        res = self.replanner.poll()
        if res is None:
            return None
        plan, error, secs = res
        rp = self.current
        rp.planning_s = secs
        if self.dirty:                         # something else failed meanwhile: again
            self.dirty = False
            self.phase = "drain"
            self._drain()
            return None
        if plan is None:
            rp.error = error
            self.replans.append(rp)
            from executive.runner import ActionFailed
            return ActionFailed("", "", f"re-plan failed: {error}", "internal")
        self._apply(plan, rp, t)
        return None

    def _watch_overrun(self, t: float) -> None:
        """Optional (recovery.overrun_replan): re-plan once per plan version when the
        predicted makespan — the plan's, shifted by how late the latest finished action
        ended — exceeds the plan's by more than recovery.overrun_share."""
        if not self.policy.overrun_replan or self.overrun_version == len(self.versions):
            return
        plan, board = self.ex.plan, self.ex.ctx.board
        index = plan.action_index()
        done = [(end, index[a]) for a, end in board.finished.items() if a in index]
        if not done:
            return
        end, last = max(done, key=lambda x: x[0])
        predicted = plan.metrics.makespan_s + max(0.0, end - last.end_s)
        if predicted > plan.metrics.makespan_s * (1.0 + self.policy.overrun_share):
            self.overrun_version = len(self.versions)
            self._log(t, "", "", "recovery", f"overrun: predicted makespan {predicted:.1f} s "
                      f"against {plan.metrics.makespan_s:.1f} s planned")
            self.reasons.append("overrun")
            self.phase = "drain"
            self._drain()

    def _start(self, t: float) -> None:
        ex = self.ex
        board = ex.ctx.board
        self.pile_taken |= picked_positions(ex.plan, board.finished)
        version = len(self.versions) + 1
        self.state = live_state(self.replanner.mission, ex.plan, version - 1, t, ex.runners,
                                board.finished, self.pile_taken, self.lost, self.lost_t,
                                self.blocked)
        reason = ", ".join(dict.fromkeys(self.reasons)) or "re-plan"
        self.current = Replan(version, t, reason)
        self.current.state_file = self.replanner.start(self.state)
        self._log(t, "", "", "replan_start", f"v{version}: {reason}")
        self.phase = "planning"

    def _apply(self, plan: Plan, rp: Replan, t: float) -> None:
        ex = self.ex
        board = ex.ctx.board
        take_over(rp, ex.plan, plan, board, self.state)
        self.replans.append(rp)
        board.meetings.clear()
        for holder in list(board.airspace.pending):   # requests ranked by the old plan's
            board.airspace.withdraw(holder)           # times: ask anew (leases stay)
        if ex.ctx.zones is not None:                  # zone turns in the new plan's order
            board.airspace.follow(plan, ex.ctx.zones)
        ex.plan = plan
        self.versions.append((t, plan))
        if self.replanner.out_dir is not None:         # every version beside its state
            from planner.plan import write_plan
            write_plan(plan, Path(self.replanner.out_dir) / f"plan-{rp.version}.json")
        self._log(t, "", "", "replan", rp.line())
        ex.say("re-plan " + rp.line())
        for b, why in sorted(rp.dropped.items()):
            ex.say(f"  out of reach: {b}: {why}")
        for x in ex.runners:
            if not x.out:
                hand_over(x, plan, self.state)
        part_pairs(ex, plan, t, self._log)
        self.reasons = []
        self.phase = "run"

    def fill(self, out) -> None:
        out.replans = list(self.replans)
        out.versions = list(self.versions)
        out.out = {x.id: x.out_reason for x in self.ex.runners if x.out}
        out.recovered = list(self.recovered)
        out.lost = dict(self.lost)
        if self.replans:
            out.out_of_reach = dict(self.replans[-1].dropped)
