"""The runners' side of the airspace leases (executive/airspace.py): wait for a lease
(logged with what blocks it, with its own time limit), and make way for an earlier-planned
request while waiting.  A mixin of UavRunner and UgvRunner, which say what their leases are
(`hold_lease`, `park_leases`) and how they move (`move_to`)."""

from __future__ import annotations

import math
from typing import Callable, Iterator

from executive.airspace import Airspace, Lease, Request, use_key
from executive.runner import action_timeout
from planner.zones import inside

FINISH_WAIT_S = 300.0     # waiting for the way home (others are still working)
PARK_STEP_M = 0.5         # park spots are tried this far apart on the way home
PARK_RINGS_M = (1.5, 3.0, 4.5, 6.0, 8.0, 10.0)   # and on rings around where the vehicle is
VACATE_IDLE_S = 8.0       # planned idle at a work area from which a vehicle parks clear of it


class Leasing:
    # -- what the vehicle kind provides ----------------------------------------------------
    def hold_lease(self) -> Lease:
        raise NotImplementedError

    def park_leases(self, spot) -> tuple[Lease, Lease]:
        """(the move there, the hold there) for a park spot (x, y)."""
        raise NotImplementedError

    def move_to(self, spot) -> Iterator:
        raise NotImplementedError

    def can_make_way(self) -> bool:
        return True

    # -- shared ----------------------------------------------------------------------------
    @property
    def air(self) -> Airspace:
        return self.ctx.board.airspace

    def joint(self) -> tuple[str | None, tuple[str, ...]]:
        a = self.current or self.pending
        if a is not None and a.partners:
            return a.brick, tuple(a.partners)
        return None, ()

    def lease_start(self) -> None:
        """The lease where the vehicle is when the execution starts."""
        clash = self.air.hold_initial(self.hold_lease())
        if clash:
            self.log("warning", "starts closer than min_separation_m to "
                     + ", ".join(clash) + ": separation not guaranteed until apart")

    def check_inside(self, p, slack: float = 0.0) -> None:
        """Log (once per action) a setpoint or position outside every lease held: the
        protocol's own check that the vehicle moves only inside its leases."""
        held = self.air.held.get(self.id, [])
        if p is None or not held:         # nothing held (before the start, after a re-plan)
            return
        for lease in held:
            if inside(lease.shape, p[:2], slack + 1e-6) and \
                    lease.band[0] - slack - 1e-6 <= p[2] <= lease.band[1] + slack + 1e-6:
                return
        key = self.current.id if self.current else ""
        if getattr(self, "_outside_logged", None) != key:
            self._outside_logged = key
            self.log("lease_violation", f"at ({p[0]:.2f}, {p[1]:.2f}, {p[2]:.2f}) outside "
                     + "; ".join(x.what for x in held))

    def hold_now(self) -> None:
        """A request left pending by the action given up would block others' turns."""
        super().hold_now()
        self.air.withdraw(self.id)

    def keep(self, *leases: Lease) -> None:
        self.air.keep_only(self.id, list(leases))

    def done_with_zone(self, a) -> None:
        """The work leases of action `a` are given back: its zone use is released."""
        self.air.release_use(use_key(a.brick, a.action), self.id)

    def acquire(self, build: Callable[[], tuple[Lease, ...]], priority: float,
                joint: bool = True, use: str | None = None) -> Iterator:
        """Wait (making way for earlier requests) until the leases `build()` describes are
        ours (for a zone use: in its turn, executive/airspace.py ZoneTurns).  Waiting for
        another vehicle does not eat the action's timeout: it has its own limit (the
        action's timeout) on a standstill — blockers that do not change (a queue that
        moves, others finishing their turns, restarts it) — and fails naming them."""
        air = self.air
        group, members = self.joint() if joint else (None, ())
        leases = build()
        if air.request(self.id, leases, priority, self.now, group, members, use):
            return
        began = since = self.now
        shown, seen_at_limit = None, air.version
        limit = (action_timeout(self.current, self.cfg) if self.current
                 else FINISH_WAIT_S)
        seen = None
        while not air.granted(self.id, leases):
            blockers = air.blockers(self.id) if air.version != seen else shown
            seen = air.version
            if blockers != shown:
                if shown is not None and air.version != seen_at_limit:
                    since = self.now      # the queue moved: the limit counts a standstill
                seen_at_limit = air.version
                shown = blockers
                self.log("wait", f"for airspace ({'; '.join(x.what for x in leases)}): "
                         + (", ".join(f"{h} holds {w}" for h, w in blockers)
                            or "partners " + ", ".join(members)))
            if self.now - since > limit:
                air.withdraw(self.id)
                raise self.fail(f"waited {self.now - began:.1f} s for airspace "
                                f"({'; '.join(x.what for x in leases)}), blocked by "
                                + (", ".join(f"{h} ({w})" for h, w in blockers) or "partners")
                                + f", unchanged for {self.now - since:.1f} s (limit {limit:.1f} s)")
            last = self.now
            yield from self.idle()
            if self.deadline is not None:
                self.deadline += self.now - last
            leases = build()
            if air.granted(self.id, leases) or \
                    air.request(self.id, leases, priority, self.now, group, members, use):
                break

    def idle(self) -> Iterator:
        """One tick of waiting; first make way if a lease of ours blocks an earlier-planned
        request of another vehicle and a clear park spot exists."""
        air = self.air
        if getattr(self, "_idle_seen", None) == air.version:
            yield                     # nothing changed since we last looked
            return
        self._idle_seen = air.version
        req = air.must_yield(self.id)
        if req is None and self.idles_at_work():
            yield from self.vacate()
            return
        if req is not None and self.can_make_way():
            found = self.park_spot(req)
            if found is not None:
                spot, (move, hold) = found
                if self.air.request(self.id, (move, hold), None, self.now):
                    self.log("make_way", f"for {req.holder} ({req.leases[0].what}) to "
                             f"({spot[0]:.1f}, {spot[1]:.1f})")
                    yield from self.move_to(spot)
                    self.keep(hold)
                    return
                self.air.withdraw(self.id)
        yield

    def idles_at_work(self) -> bool:
        """Whether the vehicle waits for its next action in the air (or armed) next to a
        work area while the plan has it idle for VACATE_IDLE_S or more (once per action):
        the plan expects it out of the way meanwhile."""
        a = self.pending
        if a is None or self.current is not None or getattr(self, "_vacated", None) == a.id \
                or not self.can_make_way():
            return False
        k = self.actions.index(a) if a in self.actions else 0
        idle = a.start_s - (self.actions[k - 1].end_s if k > 0 else 0.0)
        if idle < VACATE_IDLE_S:
            return False
        d = self.air.min_separation_m - 1e-9
        return any(x.closer_than(w, d) for x in self.air.held.get(self.id, [])
                   for w in self.air.work_areas)

    def vacate(self) -> Iterator:
        """Park clear of every work area (as when making way) until the next action."""
        self._vacated = self.pending.id
        found = self.park_spot(None)
        if found is None:
            yield
            return
        spot, (move, hold) = found
        if not self.air.request(self.id, (move, hold), None, self.now):
            self.air.withdraw(self.id)
            yield
            return
        self.log("make_way", f"idle until {self.pending.id} (planned at "
                 f"{self.pending.start_s:.1f} s): parks out of the work areas at "
                 f"({spot[0]:.1f}, {spot[1]:.1f})")
        yield from self.move_to(spot)
        self.keep(hold)

    def park_spot(self, req: Request | None):
        """The nearest spot (around here, on the way home, or home) whose hold is clear of
        every other vehicle's leases and requests and of every work area, reachable by a
        move clear of others' leases."""
        here, home = self.park_origin(), self.cfg.home
        cands = [(home[0], home[1])]
        d = math.hypot(home[0] - here[0], home[1] - here[1])
        steps = max(1, int(d / PARK_STEP_M))
        cands += [(here[0] + k / steps * (home[0] - here[0]),
                   here[1] + k / steps * (home[1] - here[1])) for k in range(1, steps)]
        cands += [(here[0] + r * math.cos(a), here[1] + r * math.sin(a))
                  for r in PARK_RINGS_M for a in (i * math.pi / 8 for i in range(16))]
        cands.sort(key=lambda p: math.hypot(p[0] - here[0], p[1] - here[1]))
        for spot in cands:
            move, hold = self.park_leases(spot)
            if self.air.free_spot(self.id, hold, park=True) and self.air.free_spot(self.id, move):
                return spot, (move, hold)
        return None

    def park_origin(self):
        p = self.position()
        return p if p is not None else self.cfg.home
