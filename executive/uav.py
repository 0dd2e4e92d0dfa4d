"""The UAV runner: GP/PU/GW/PD as jerk-limited motions streamed as position + velocity +
acceleration setpoints, the gripper, take-off and landing — in both autopilot flavours.

GP: take off if landed, fly to above the pile at cruise altitude.  PU: descend, grab,
confirm the brick is held, climb.  GW: fly to above the slot.  PD: descend, release,
climb.  Joint bricks: partners meet before every motion and fly it with one common
duration, so their offsets (the brick's grip span) stay fixed.
"""

from __future__ import annotations

import math
from typing import Iterator

from executive import geofence, stale
from executive.airspace import Lease, disc, path, use_key
from executive.leasing import Leasing
from executive.runner import STREAM_BEFORE_OFFBOARD_S, ActionFailed, Runner
from executive.settle import SettleRule, SettleWindow, Verdict
from executive.trajectory import Limits, State, plan_motion
from mavlink_iface import frames
from mavlink_iface.telemetry import GRIPPER_HOLDING, IN_AIR, ON_GROUND, TAKEOFF
from planner.plan import Action

PLACE_CLEARANCE_M = 0.01   # brick bottom above its support when released
TRIM_MAX_AGE_S = 60.0      # a hover offset learned longer ago than this is not used
GRASP_WAIT_S = 3.0         # for the gripper to report holding
TAKEOFF_TOL_M = 0.3
RETRY_CLIMB_M = 0.5        # climb before locating the brick again after a missed grasp
STAGE_STEPS = 40           # points tried along a leg for the hold short of a busy zone
DETOUR_SLACK_M = 0.3       # a detour round where a vehicle went out keeps this much more


class UavRunner(Leasing, Runner):
    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        c = self.cfg
        self.limits = Limits(c.v_max, c.vz_max, c.a_max, c.j_max)
        self.sp: State | None = None
        self.sp_yaw = math.radians(c.home_yaw_deg)
        self.stream_since: float | None = None
        self.flavour = c.autopilot
        self.settle_rule = SettleRule.from_tolerances(c.tolerances)
        self.trim: tuple[float, float, float] = (0.0, 0.0, 0.0)   # learned hover offset
        self.trim_t: float | None = None
        self.carrying: str | None = None       # brick held since its grasp was confirmed
        self.floor_z: float | None = None      # a descent's floor for stale setpoints

    # -- frame ----------------------------------------------------------------------------
    def frame_home(self) -> tuple[float, float, float]:
        """The LOCAL_NED origin in mission ENU: the configured home, its height corrected by
        where the vehicle reported itself resting at preflight (Link.rest_down_m), so an
        origin above the ground does not bias heights."""
        h = self.cfg.home
        return (h[0], h[1], h[2] + getattr(self.link, "rest_down_m", 0.0))

    def position(self) -> tuple[float, float, float] | None:
        p = self.link.tel.position_ned
        return None if p is None else frames.ned_to_enu(p, self.frame_home())

    # -- setpoints ------------------------------------------------------------------------
    def send_setpoint(self) -> None:
        if self.sp is None:
            return
        h, sp = self.frame_home(), geofence.guard_setpoint(self, self.sp)
        sp = stale.cap_descent(sp, self.stale_floor())
        self.check_inside(sp.pos)
        self.link.send_position_target(frames.enu_to_ned(sp.pos, h),
                                       frames.enu_vec_to_ned(sp.vel),
                                       frames.enu_vec_to_ned(sp.acc),
                                       frames.yaw_enu_to_ned(self.sp_yaw))

    def stale_floor(self) -> float:
        """The lowest rest point a setpoint may have (executive/stale.py): the current
        descent's floor, and above the arena floor in any case."""
        ground = geofence.GROUND_Z + stale.GROUND_CLEARANCE_M
        return ground if self.floor_z is None else max(ground, self.floor_z)

    def start_stream(self) -> None:
        if self.sp is None:
            self.sp = State(self.position() or tuple(self.cfg.home))
        if not self.streaming:
            self.streaming = True
            self.stream_since = self.now

    def stop_motion(self) -> None:
        if self.sp is not None:
            self.sp = State(self.sp.pos)

    def hover_here(self) -> None:
        self.sp = State(self.position() or tuple(self.cfg.home))

    # -- geometry -------------------------------------------------------------------------
    def body_point(self, grip_enu, yaw: float) -> tuple[float, float, float]:
        """Vehicle origin that puts the gripping point at `grip_enu` with heading `yaw`."""
        ox, oy, oz = self.cfg.gripper.offset      # body frame: x forward, y left, z up
        rx, ry = frames.rotate(ox, oy, yaw)
        return (grip_enu[0] - rx, grip_enu[1] - ry, grip_enu[2] - oz)

    def cruise(self, action: Action | None = None) -> float:
        a = action or self.current
        alts = [self.cfg.cruise_altitude]
        if a is not None and a.partners:
            alts += [self.ctx.configs[p].cruise_altitude for p in a.partners
                     if p in self.ctx.configs]
        return max(alts)

    # -- motion ---------------------------------------------------------------------------
    def fly(self, goal, step: str, sync: bool = True) -> Iterator:
        """One jerk-limited leg from the current setpoint to rest at `goal`."""
        start, floor = self.sp, self.floor_z
        base = plan_motion(start, goal, self.limits)
        own = base if floor is None else stale.slowed(base, floor)
        motion = own
        t0 = self.now
        if sync and self.current is not None and self.current.partners:
            r = yield from self.meet(step, own.duration)
            t0 = r.start_t
            if r.duration > own.duration + 1e-3:
                motion = plan_motion(start, goal, self.limits, minimum_duration=r.duration) \
                    if floor is None else stale.slowed(base, floor, duration=r.duration)
        while True:
            t = self.now - t0
            self.sp = motion.at(t)
            if t >= motion.duration:
                break
            yield
        self.sp = State(tuple(goal))

    def descend(self, low, step: str, sync: bool = True) -> Iterator:
        """The leg down to rest at `low` (over a brick or a slot), flown so that a stale
        setpoint cannot bring the vehicle lower than the gripper's compliance below `low`
        (executive/stale.py)."""
        goal = self.trimmed(low)
        self.floor_z = goal[2] - self.cfg.gripper.compliance
        yield from self.fly(goal, step, sync=sync)

    def climb_to(self, z: float, step: str) -> Iterator:
        self.floor_z = None
        p = self.sp.pos
        if abs(p[2] - z) > 0.05 or (self.current and self.current.partners):
            yield from self.fly((p[0], p[1], z), step)

    def trimmed(self, goal) -> tuple[float, float, float]:
        """The setpoint that brings the vehicle to `goal`, given the hover offset it showed
        at its last settle (a real copter holds a few cm off target, slowly varying); an
        offset older than TRIM_MAX_AGE_S is forgotten."""
        if self.trim_t is None or self.now - self.trim_t > TRIM_MAX_AGE_S:
            return tuple(goal)
        return tuple(goal[k] - self.trim[k] for k in range(3))

    def settle(self, what: str, goal=None) -> Iterator:
        """Hover until settled at `goal` (default: the setpoint) — executive/settle.py: the
        median of a short window within the tolerance, slow, not drifting.  A vehicle that
        holds steady but off target, or has not settled within
        tolerances.settle_timeout_s, re-approaches (tolerances.reapproaches times, default
        once) with its median error taken off the setpoint; then the action fails.  Logs
        "settled" with the time and the error, and keeps the offset for the next time."""
        tol = self.cfg.tolerances
        window = SettleWindow(self.settle_rule)
        goal = tuple(self.sp.pos if goal is None else goal)   # where the vehicle must be
        start = attempt = self.now
        approaches = 0
        last_t = None
        verdict: Verdict = window.verdict()
        while True:
            tel = self.link.tel
            p = self.position()
            if p is not None and tel.position_t != last_t:
                last_t = tel.position_t
                err = tuple(p[k] - goal[k] for k in range(3))
                window.add(self.now, err, frames.ned_vec_to_enu(tel.velocity_ned))
                verdict = window.verdict()
                if verdict.settled:
                    break
            # steady but off target, for two windows' time: waiting will not help
            stuck = verdict.steady and not verdict.settled and \
                self.now - attempt >= 2 * self.settle_rule.window_s
            if stuck or self.now - attempt > tol.settle_timeout_s:
                if approaches >= tol.reapproaches:
                    if self.now - attempt > tol.settle_timeout_s:
                        raise self.fail(
                            f"did not settle {what} within {tol.settle_timeout_s:g} s after "
                            f"{approaches} re-approach(es): {verdict.describe()} (tolerance "
                            f"{self.settle_rule.tol_xy:.3f} m, speed {self.settle_rule.speed:g} "
                            "m/s)" if p else f"no position while settling {what}",
                            "settle_failed")
                else:
                    approaches += 1
                    e = verdict.error if verdict.steady and verdict.error else (0.0, 0.0, 0.0)
                    self.log("reapproach", f"{what}: {verdict.describe()}")
                    corrected = tuple(self.sp.pos[k] - e[k] for k in range(3))
                    yield from self.fly(corrected, "reapproach", sync=False)
                    window.clear()
                    verdict = window.verdict()
                    attempt = self.now
                    continue
            yield
        # the offset it holds: measured error plus what the setpoint already corrects
        self.trim = tuple(verdict.error[k] + goal[k] - self.sp.pos[k] for k in range(3))
        self.trim_t = self.now
        self.log("settled", f"{what}: {self.now - start:.2f} s, xy {verdict.error_xy:.4f} m, "
                 f"z {verdict.error_z:.4f} m, speed {verdict.speed:.3f} m/s, "
                 f"reapproaches {approaches}")
        return verdict

    # -- airspace (leases, executive/airspace.py) ------------------------------------------
    def here(self) -> tuple[float, float, float]:
        if self.sp is not None:
            return self.sp.pos
        return self.position() or tuple(self.cfg.home)

    def band(self, lo: float, hi: float | None = None) -> tuple[float, float]:
        """Heights lo..hi, widened by the vertical tolerance.  A vehicle already within the
        tolerance of hi (a hover a few cm off its layer) is in hi's band: its column does not
        reach lower, so a neighbour one layer down does not block it."""
        tol = self.air.tol_z_m
        if hi is None or abs(hi - lo) <= tol:
            lo = hi if hi is not None else lo
            return (lo - tol, lo + tol)
        return (min(lo, hi) - tol, max(lo, hi) + tol)

    def hold_lease(self) -> Lease:
        p = self.here()
        group, _ = self.joint() if self.current else (None, ())
        return Lease(self.id, disc(p[:2], self.air.margin_m), self.band(p[2]),
                     f"hold at ({p[0]:.1f}, {p[1]:.1f}, {p[2]:.1f})", group)

    def work_lease(self, a: Action, kind: str, above, alt: float) -> Lease:
        """Where this vehicle works on the brick — its centre over the grip point, within the
        zone model's margin — from the ground up to the cruise altitude: descend, grab or
        release, climb out.  (A subset of the brick's work shape in the zone model, so
        actions the plan runs in parallel, in disjoint zones, never conflict.)"""
        z = self.ctx.zones
        r = z.margin_m if z is not None else self.air.margin_m
        where = ("pile " + a.colour) if kind == "pick" else ("slot of " + a.brick)
        if z is not None and a.brick in z.pick:
            where += " (" + ", ".join(z.held(a.brick, a.action)) + ")"
        return Lease(self.id, disc(above, r), (0.0, alt + self.air.tol_z_m), f"work at {where}",
                     self.joint()[0])

    def transit_leases(self, goal_xy, alt: float, where: str, group: str | None = None
                       ) -> tuple[Lease, ...]:
        """Climb (or descend) here to `alt`, then the straight leg at `alt` to goal_xy."""
        p, m, g = self.here(), self.air.margin_m, group
        return (Lease(self.id, disc(p[:2], m), self.band(p[2], alt),
                      f"column at ({p[0]:.1f}, {p[1]:.1f}) to {alt:g} m", g),
                Lease(self.id, path(p[:2], goal_xy, m), self.band(alt),
                      f"transit to {where} at {alt:g} m", g))

    def park_leases(self, spot):
        p, m = self.here(), self.air.margin_m
        return (Lease(self.id, path(p[:2], spot, m), self.band(p[2]),
                      f"move to ({spot[0]:.1f}, {spot[1]:.1f}) at {p[2]:.1f} m"),
                Lease(self.id, disc(spot, m), self.band(p[2]),
                      f"hold at ({spot[0]:.1f}, {spot[1]:.1f}, {p[2]:.1f})"))

    def can_make_way(self) -> bool:
        # not in the middle of a joint action (partners fly together)
        return self.sp is not None and self.in_air() and not (self.current and
                                                              self.current.partners)

    def park_origin(self):
        return self.here()

    def move_to(self, spot) -> Iterator:
        yield from self.fly((spot[0], spot[1], self.sp.pos[2]), "park", sync=False)

    def go_work(self, a: Action, kind: str) -> Iterator:
        """GP/GW: lease the way (climb here, the leg at cruise) and the hold above the
        target; fly there.  Joint partners fly their GP each on its own, at its own cruise
        altitude (their legs may cross: no exemption before they carry); they carry the
        brick in formation at the pair's altitude from PU's climb to PD's release."""
        solo = kind == "pick"
        alt = self.cfg.cruise_altitude if solo else self.cruise(a)
        group = None if solo and not self.with_partners(a) else self.joint()[0]
        above = self.body_point((a.target[0], a.target[1], 0.0), math.radians(a.yaw_deg))
        where = ("pile " + a.colour) if kind == "pick" else ("slot of " + a.brick)
        if not a.partners:
            yield from self.round_out(above[:2], alt, where)
        # partners hover over their own grip points of the brick (the grip span apart, at
        # their own altitudes), waiting to descend together: their holds never conflict
        hold = Lease(self.id, disc(above[:2], self.air.margin_m), self.band(alt),
                     f"hold above {where} at {alt:g} m", self.joint()[0])
        use = use_key(a.brick, a.action) if not a.partners or solo else None
        way = lambda: self.transit_leases(above[:2], alt, where, group) + (hold,)  # noqa: E731
        if use is not None and self.in_air() and self.sp is not None:
            if self.air.request(self.id, way(), a.start_s, self.now, use=use):
                way = None                               # its turn: granted at once
            else:
                self.air.withdraw(self.id)
                yield from self.wait_short_of(a, above[:2], alt, where)
        if way is not None:
            yield from self.acquire(way, a.start_s, joint=not solo, use=use)
        if not self.in_air():
            yield from self.take_off(alt)
        if self.sp is None:
            self.start_stream()
        if abs(self.sp.pos[2] - alt) > 0.05 or not solo:
            yield from self.fly((self.sp.pos[0], self.sp.pos[1], alt), "climb", sync=not solo)
        yield from self.fly((above[0], above[1], alt), "transit", sync=not solo)
        self.keep(hold)
        if kind == "pick":
            # the plan's locate phase: hover over the brick while it is found (joint partners
            # then grab within a few seconds of each other, inside the pair's grip window)
            yield from self.wait(self.ctx.locate_s)

    def with_partners(self, a: Action) -> bool:
        """Whether a joint action's partners are already next to this vehicle (after a
        re-plan that gives the pair a new brick where they worked together): they move on
        as the pair they are, each in its own column, so their leases do not conflict."""
        here, pos = self.here(), self.ctx.board.positions
        near = self.air.min_separation_m + 2 * self.air.margin_m
        return bool(a.partners) and all(
            p in pos and math.hypot(pos[p][0] - here[0], pos[p][1] - here[1]) < near
            for p in a.partners)

    def round_out(self, goal_xy, alt: float, where: str) -> Iterator:
        """A straight leg to `goal_xy` that passes too close to where a vehicle went out
        (it stays there, executive/airspace.py retire) is flown as two: first to a point
        beside it, clear of it (`detour`)."""
        if not self.in_air() or self.sp is None:
            return
        obstacles = [lease for h in sorted(self.air.out)
                     for lease in self.air.held.get(h, [])]
        clear = self.air.min_separation_m + 2 * self.air.margin_m + DETOUR_SLACK_M
        via = detour(self.here()[:2], goal_xy, [o.shape[0].a for o in obstacles
                                               if o.band[1] > alt - clear], clear)
        if via is None:
            return
        what = f"round where a vehicle went out, on the way to {where}"
        hold = Lease(self.id, disc(via, self.air.margin_m), self.band(alt),
                     f"hold {what} at {alt:g} m")
        self.log("detour", f"{what}: via ({via[0]:.1f}, {via[1]:.1f})")
        yield from self.acquire(lambda: self.transit_leases(via, alt, what) + (hold,),
                                self.pending.start_s if self.pending else math.inf,
                                joint=False)
        if abs(self.sp.pos[2] - alt) > 0.05:
            yield from self.fly((self.sp.pos[0], self.sp.pos[1], alt), "climb", sync=False)
        yield from self.fly((via[0], via[1], alt), "detour", sync=False)
        self.keep(hold)

    def wait_short_of(self, a: Action, above, alt: float, where: str) -> Iterator:
        """Not yet the turn of the target's zones: fly the leg only as far as a hold clear
        of them (the last point of the straight leg more than min_separation_m from their
        work areas) and wait there, not at the last work spot."""
        z = self.ctx.zones
        ids = set(z.held(a.brick, a.action)) if z is not None and a.brick in z.pick else set()
        areas = [w for w in self.air.work_areas if w.what in ids]
        p, m = self.here(), self.air.margin_m
        d = self.air.min_separation_m - 1e-9

        def clear(q) -> bool:
            probe = Lease(self.id, disc(q, m), self.band(alt), "")
            return not any(probe.closer_than(w, d) for w in areas)
        if not areas or not clear(p[:2]):
            return
        stop = p[:2]
        for k in range(1, STAGE_STEPS + 1):
            q = (p[0] + k / STAGE_STEPS * (above[0] - p[0]),
                 p[1] + k / STAGE_STEPS * (above[1] - p[1]))
            if not clear(q):
                break
            stop = q
        if math.hypot(stop[0] - p[0], stop[1] - p[1]) < 0.05 and abs(p[2] - alt) < 0.05:
            return
        short = f"short of {where}"
        hold = Lease(self.id, disc(stop, m), self.band(alt), f"hold {short} at {alt:g} m")
        yield from self.acquire(lambda: self.transit_leases(stop, alt, short) + (hold,),
                                a.start_s, joint=False)
        if abs(self.sp.pos[2] - alt) > 0.05:
            yield from self.fly((self.sp.pos[0], self.sp.pos[1], alt), "climb", sync=False)
        yield from self.fly((stop[0], stop[1], alt), "short", sync=False)
        self.keep(hold)

    def lease_work(self, a: Action, kind: str) -> Iterator:
        """PU/PD: lease the work column (ground to cruise) over the target before
        descending.  A vehicle that made way while it waited first flies back above the
        target at its altitude (leased with the column) and, at a pile, locates again."""
        alt = self.cruise(a)
        above = self.body_point((a.target[0], a.target[1], 0.0), math.radians(a.yaw_deg))
        work = self.work_lease(a, kind, above[:2], alt)

        def away() -> bool:
            p = self.here()
            return math.hypot(p[0] - above[0], p[1] - above[1]) > 0.05

        def leases():          # from where the vehicle is now (it may make way meanwhile)
            if not away():
                return (work,)
            p = self.here()
            return (Lease(self.id, path(p[:2], above[:2], self.air.margin_m), self.band(p[2]),
                          f"back above {work.what[8:]}", self.joint()[0]), work)
        yield from self.acquire(leases, a.start_s, use=use_key(a.brick, a.action))
        moved = away()
        if moved or a.partners:
            yield from self.fly((above[0], above[1], self.here()[2]), "back")
        if moved and kind == "pick":
            yield from self.wait(self.ctx.locate_s)

    def leave_work(self, a: Action) -> Iterator:
        """After PU/PD: hold above the target.  Joint partners hold as a pair after PU
        (carrying); after PD they first part vertically to their own cruise altitudes
        (inside the joint lease), then each holds there."""
        group = None
        if a.partners and a.action == "PD":
            yield from self.climb_to(self.cfg.cruise_altitude, "part")
            yield from self.meet("apart")
        elif a.partners:
            group = a.brick                   # still carrying it together
        self.keep(Lease(self.id, disc(self.here()[:2], self.air.margin_m),
                        self.band(self.here()[2]), "hold after " + a.action + " of " + a.brick,
                        group))
        self.done_with_zone(a)

    # -- program --------------------------------------------------------------------------
    def prepare(self) -> Iterator:
        self.lease_start()
        if self.flavour == "px4" and self.actions:
            self.start_stream()          # PX4 needs setpoints before OFFBOARD
        yield
        if self.actions and not self.in_air():
            yield from self.take_off_at_home()

    def take_off_at_home(self) -> Iterator:
        """Every UAV with work takes off at the start, over its home, to its cruise
        altitude: the plan's GP is the flight from there (take-off is no part of it)."""
        alt, h = self.cfg.cruise_altitude, self.here()
        up = Lease(self.id, disc(h[:2], self.air.margin_m), self.band(h[2], alt),
                   f"take-off at home ({h[0]:.1f}, {h[1]:.1f}) to {alt:g} m")
        try:
            yield from self.acquire(lambda: (up,), -math.inf, joint=False)
            yield from self.take_off(alt)
        except ActionFailed as exc:          # the take-off is the first action's
            if exc.action:
                raise
            raise ActionFailed(self.id, self.actions[0].id, exc.reason, exc.kind) from None
        self.keep(Lease(self.id, disc(self.here()[:2], self.air.margin_m), self.band(alt),
                        f"hold over home at {alt:g} m"))

    def perform(self, action: Action) -> Iterator:
        self.sp_yaw = math.radians(action.yaw_deg)
        yield from {"GP": self.go_to_pile, "PU": self.pick_up, "GW": self.go_to_wall,
                    "PD": self.place}[action.action](action)

    def in_air(self) -> bool:
        t = self.link.tel
        if t.landed_state in (IN_AIR, TAKEOFF):
            return True
        if t.landed_state == ON_GROUND or not t.armed:
            return False
        p = self.position()
        return p is not None and p[2] - self.cfg.home[2] > 0.3

    def take_off(self, altitude: float) -> Iterator:
        link, tout = self.link, self.cfg.timeouts
        if self.flavour == "px4":
            self.start_stream()
            self.hover_here()
            while self.now - self.stream_since < STREAM_BEFORE_OFFBOARD_S:
                yield
            yield from self.control_and_arm()
            yield from self.fly(self._above_here(altitude), "takeoff", sync=False)
        else:
            self.streaming = False
            yield from self.control_and_arm()
            rel = altitude - self.cfg.home[2]
            yield from self.await_command(link.takeoff_tracker(rel, tout.command_s,
                                                               tout.command_retries), "take-off")
            end = self.now + 10.0 + rel / max(0.1, self.cfg.vz_max) * 3
            while True:
                p = self.position()
                if p is not None and p[2] >= altitude - TAKEOFF_TOL_M:
                    break
                if self.now > end:
                    raise self.fail(f"take-off to {altitude:g} m did not reach it", "timeout")
                yield
            self.hover_here()
            self.sp = State((self.sp.pos[0], self.sp.pos[1], self.sp.pos[2]))
            self.start_stream()
            yield from self.fly(self._above_here(altitude), "takeoff", sync=False)
        self.log("airborne")

    def _above_here(self, z: float):
        p = self.sp.pos
        return (p[0], p[1], z)

    def go_to_pile(self, a: Action) -> Iterator:
        yield from self.go_work(a, "pick")

    def go_to_wall(self, a: Action) -> Iterator:
        yield from self.wait_for_supports(a)
        yield from self.go_work(a, "place")

    def _grip_height(self, a: Action, clearance: float = 0.0) -> float:
        """The gripping point's height: the brick's top (in the pile or in its slot)."""
        return a.target[2] + self.ctx.height(a.colour) / 2 + clearance

    def pick_up(self, a: Action) -> Iterator:
        """Descend, grab, confirm; a grasp not confirmed: open, climb, locate the brick
        again and retry, up to `retries` times, then escalate (grasp_missed).  Joint
        partners retry together: one that holds its end keeps it (and stays down) while
        the other retries, so each attempt only has to win the missing end."""
        yield from self.lease_work(a, "pick")
        yaw = math.radians(a.yaw_deg)
        low = self.body_point((a.target[0], a.target[1], self._grip_height(a)), yaw)
        retries = self.grasp_retries()
        self.grasp_held = False
        keep = False          # a joint partner that holds its end keeps it while the other retries
        solo = False          # ... and the other's retry moves are its own (not synchronised)
        for attempt in range(retries + 1):
            started = self.now
            if keep and self.link.tel.gripper not in (None, GRIPPER_HOLDING):
                keep = False                       # its end slipped meanwhile: grab again here,
                solo = True                        # on its own clock, as the partner retries
            if not keep:
                yield from self.descend(low, "descend" if attempt == 0
                                        else f"descend{attempt}", sync=not solo)
                yield from self.settle("over the brick", low)
            yield from self.meet("grab" if attempt == 0 else f"grab{attempt}")
            if keep:
                held, why = True, ""
            else:
                try:
                    yield from self.grip(True, a)
                    held, why = True, ""
                except ActionFailed as exc:
                    if exc.kind != "grasp_missed":
                        raise
                    held, why = False, exc.reason
            r = yield from self.meet("held" if attempt == 0 else f"held{attempt}",
                                     1.0 if held else 0.0)
            all_held = held if r is None else all(v > 0 for v in r.arrived.values())
            if all_held:
                self.carrying = a.brick
                break
            if attempt == retries:
                self.grasp_held = held             # the miss was the partner's, not ours
                raise self.fail(f"{why or 'a partner did not confirm its grasp'} "
                                f"({retries + 1} attempt(s))", "grasp_missed")
            self.log("retry", f"grasp {attempt + 2}/{retries + 1}: "
                     + (why or "a partner missed its grasp, holding my end"))
            if held and r is not None:
                keep = True
                if self.deadline is not None:     # and the partner's retry is not either
                    self.deadline += self.now - started + (a.end_s - a.start_s)
                continue
            solo = r is not None and any(v > 0 for k, v in r.arrived.items() if k != self.id)
            if held or self.link.tel.gripper is not None:
                yield from self.open_gripper()
            yield from self.fly(_lift(low, RETRY_CLIMB_M), f"retry{attempt}", sync=not solo)
            if self.deadline is not None:         # a retry is not this action overrunning
                self.deadline += self.now - started
        yield from self.climb_to(self.cruise(a), "climb")
        yield from self.leave_work(a)

    def check_payload(self) -> None:
        if self.carrying and self.cfg.gripper.confirm == "gripper_state" \
                and self.link.tel.gripper not in (None, GRIPPER_HOLDING):
            brick, self.carrying = self.carrying, None
            self.lost_brick = brick
            raise self.fail(f"brick {brick} lost: the gripper reports "
                            f"{_gripper_name(self.link.tel.gripper)} while carrying it",
                            "brick_lost")

    def grasp_retries(self) -> int:
        rec = self.ctx.recovery
        return rec.gripper_retries if rec is not None else 0

    def open_gripper(self) -> Iterator:
        """Open the gripper without judging the result (before a new grasp attempt)."""
        g, tout = self.cfg.gripper, self.cfg.timeouts
        yield from self.poll_command(self.link.gripper_tracker(False, g.instance, tout.command_s,
                                                               tout.command_retries))
        yield from self.wait(0.5)

    def place(self, a: Action) -> Iterator:
        yield from self.lease_work(a, "place")
        yaw = math.radians(a.yaw_deg)
        low = self.body_point((a.target[0], a.target[1], self._grip_height(a, PLACE_CLEARANCE_M)),
                              yaw)
        yield from self.descend(low, "descend")
        yield from self.settle("over the slot", low)
        if self.link.tel.gripper is not None and self.link.tel.gripper != GRIPPER_HOLDING \
                and self.cfg.gripper.confirm == "gripper_state":
            raise self.fail(f"no brick in the gripper before release (gripper reports "
                            f"{_gripper_name(self.link.tel.gripper)})", "brick_lost")
        self.carrying = None      # from here a partner's release opens our grip too
        yield from self.meet("release")
        yield from self.grip(False, a)
        yield from self.meet("released")
        yield from self.climb_to(self.cruise(a), "climb")
        yield from self.leave_work(a)

    def grip(self, grab: bool, a: Action) -> Iterator:
        g, tout = self.cfg.gripper, self.cfg.timeouts
        what = "grab" if grab else "release"
        tracker = self.link.gripper_tracker(grab, g.instance, tout.command_s,
                                            tout.command_retries)
        yield from self.await_command(tracker, f"gripper {what}")
        if g.confirm == "gripper_state":
            # a grab may first have to locate the brick: allow the plan's locate time twice
            since = self.now
            end = self.now + GRASP_WAIT_S + (2 * self.ctx.locate_s if grab else 0.0)
            # a joint partner's release leaves our gripper closed on nothing: not holding
            while (self.link.tel.gripper != GRIPPER_HOLDING) if grab else \
                    (self.link.tel.gripper in (None, GRIPPER_HOLDING)):
                if self.now > end:
                    state = self.link.tel.gripper
                    raise self.fail(
                        f"{'grasp not confirmed' if grab else 'release not confirmed'}: gripper "
                        f"reports {_gripper_name(state)} after {end - since:.3g} s",
                        "grasp_missed" if grab else "command_rejected")
                yield
        self.log("grab" if grab else "release", a.brick)

    def finish(self) -> Iterator:
        """Plan done: fly home at cruise altitude and land there."""
        if self.sp is None or (not self.actions and not self.in_air()):
            return
        alt = self.cfg.cruise_altitude
        h = self.cfg.home
        yield from self.round_out(h[:2], alt, "home")
        down = Lease(self.id, disc(h[:2], self.air.margin_m), self.band(h[2], alt),
                     f"landing at home ({h[0]:.1f}, {h[1]:.1f})")
        yield from self.acquire(lambda: self.transit_leases(h[:2], alt, "home") + (down,),
                                math.inf)
        yield from self.climb_to(alt, "home-climb")
        yield from self.fly((h[0], h[1], alt), "home")
        self.keep(down)
        yield from self.land()
        self.keep(Lease(self.id, disc(h[:2], self.air.margin_m), self.band(h[2]),
                        "on the ground at home"))

    def land(self) -> Iterator:
        tout = self.cfg.timeouts
        self.take_control(None)
        yield from self.await_command(self.link.mode_tracker("LAND", tout.command_s,
                                                             tout.command_retries), "landing")
        self.streaming = False
        self.log("landing")
        end = self.now + 60.0
        while self.now < end:
            t = self.link.tel
            if t.landed_state == ON_GROUND or not t.armed:
                self.log("landed")
                return
            yield
        raise self.fail("did not land within 60 s", "timeout")


def detour(a, b, obstacles, clear: float):
    """A point beside the nearest obstacle (x, y) that the straight leg a -> b passes
    closer than `clear` to, from which both legs keep `clear` of every obstacle; None if
    the leg is clear (or no such point is found)."""
    def gap(p, q, o) -> float:
        dx, dy = q[0] - p[0], q[1] - p[1]
        n = dx * dx + dy * dy
        k = 0.0 if n == 0 else max(0.0, min(1.0, ((o[0] - p[0]) * dx + (o[1] - p[1]) * dy) / n))
        return math.hypot(p[0] + k * dx - o[0], p[1] + k * dy - o[1])
    hit = sorted((o for o in obstacles if gap(a, b, o) < clear),
                 key=lambda o: math.hypot(o[0] - a[0], o[1] - a[1]))
    if not hit or math.hypot(a[0] - hit[0][0], a[1] - hit[0][1]) < clear \
            or math.hypot(b[0] - hit[0][0], b[1] - hit[0][1]) < clear:
        return None                      # starts or ends next to it: nothing to go round
    o = hit[0]
    dx, dy = b[0] - a[0], b[1] - a[1]
    d = math.hypot(dx, dy)
    for side in (1.0, -1.0):
        for r in (clear + 0.3, clear + 1.0, clear + 2.0):
            via = (o[0] - side * dy / d * r, o[1] + side * dx / d * r)
            if all(gap(a, via, x) >= clear and gap(via, b, x) >= clear for x in obstacles):
                return via
    return None


def _lift(p, dz: float) -> tuple[float, float, float]:
    return (p[0], p[1], p[2] + dz)


def _gripper_name(state) -> str:
    return {None: "nothing", 0: "open", 1: "closed on nothing", 2: "holding"}.get(state,
                                                                               str(state))
