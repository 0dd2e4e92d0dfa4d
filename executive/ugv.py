"""The UGV runner: GP/GW drive to where the arm reaches the pile brick / the slot (path
follower → body-frame velocity commands every tick); PU/PD close/open the arm's gripper."""

from __future__ import annotations

import math
from typing import Iterator

from executive import geofence
from executive.airspace import GROUND_BAND_TOP_M, Lease, disc, path, use_key
from executive.leasing import Leasing
from executive.runner import STREAM_BEFORE_OFFBOARD_S, ActionFailed, Runner
from mavlink_iface.telemetry import GRIPPER_HOLDING, GRIPPER_OPEN
from planner.plan import Action
from planner.wall import SLOT_TOL_M
from ugv_iface.follower import Command, DriveLimits, PathFollower, Pose, arm_pose

GRIP_WAIT_S = 3.0
HOME_DRIVE_S = 120.0       # s the drive home may take before the UGV holds where it is
SHRINK_STEP_M = 0.5        # a drive lease shrinks behind the UGV in steps this long
SHRINK_TRAIL_M = 0.3       # and keeps this much of the line behind it


class UgvRunner(Leasing, Runner):
    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        c = self.cfg
        self.limits = DriveLimits(c.v_max, c.a_max, c.j_max, c.yaw_rate_max)
        self.cmd = Command(0.0, 0.0)
        self.armed = False
        self.rest = (c.home[0], c.home[1])     # where the last drive ended (leases start here)

    def stop_motion(self) -> None:
        self.cmd = Command(0.0, 0.0)

    def send_setpoint(self) -> None:
        self.check_inside(self.position(), slack=0.3)      # measured: allow tracking error
        # ENU yaw rate (counter-clockwise) -> NED yaw rate (clockwise)
        self.link.send_body_velocity(geofence.guard_forward(self, self.cmd.forward),
                                     -self.cmd.yaw_rate)

    def pose(self) -> Pose | None:
        p = self.position()
        return None if p is None else Pose(p[0], p[1], self.yaw())

    def prepare(self) -> Iterator:
        p = self.position()
        if p is not None:
            self.rest = (p[0], p[1])
        self.lease_start()
        if not self.actions:
            return
        self.cmd = Command(0.0, 0.0)
        self.streaming = True
        start = self.now
        while self.now - start < STREAM_BEFORE_OFFBOARD_S:
            yield
        yield from self.control_and_arm()
        self.armed = True

    def perform(self, a: Action) -> Iterator:
        xy = (a.target[0], a.target[1])
        arm = self.cfg.arm
        offset = arm.offset if arm else (0.0, 0.0)
        goal = arm_pose(xy, math.radians(a.yaw_deg), offset)
        away = math.hypot(goal.x - self.rest[0], goal.y - self.rest[1]) > 0.05
        if a.action == "GW":
            yield from self.wait_for_supports(a)
        if a.action in ("GP", "GW") or away:       # PU/PD: back there if it made way
            work = self.work_lease(a, (goal.x, goal.y))
            yield from self.acquire(lambda: (self.drive_lease((goal.x, goal.y),
                                                              work.what[8:]), work), a.start_s,
                                    use=use_key(a.brick, a.action))
            yield from self.drive(goal, work)
            self.rest = (goal.x, goal.y)
            self.keep(work)
        if a.action == "PU":
            yield from self.pick_up(a)
            self.keep(self.hold_lease())
            self.done_with_zone(a)
        elif a.action == "PD":
            yield from self.grip(False, a)
            self.keep(self.hold_lease())
            self.done_with_zone(a)

    def pick_up(self, a: Action) -> Iterator:
        """Grab with the arm; a grasp not confirmed: open, and grab again, up to the
        mission's `recovery.gripper_retries` times, then escalate (grasp_missed)."""
        rec = self.ctx.recovery
        retries = rec.gripper_retries if rec is not None else 0
        for attempt in range(retries + 1):
            started = self.now
            try:
                yield from self.grip(True, a)
                return
            except ActionFailed as exc:
                if exc.kind != "grasp_missed" or attempt == retries:
                    raise
                self.log("retry", f"grasp {attempt + 2}/{retries + 1}: {exc.reason}")
            g, tout = self.cfg.gripper, self.cfg.timeouts
            yield from self.poll_command(self.link.gripper_tracker(False, g.instance,
                                                                   tout.command_s,
                                                                   tout.command_retries))
            if self.deadline is not None:         # a retry is not this action overrunning
                self.deadline += self.now - started

    # -- airspace (leases, executive/airspace.py): all on the ground band ------------------
    def ground(self) -> tuple[float, float]:
        return (0.0, GROUND_BAND_TOP_M)

    def hold_lease(self) -> Lease:
        p = self.rest
        return Lease(self.id, disc(p, self.air.margin_m), self.ground(),
                     f"standing at ({p[0]:.1f}, {p[1]:.1f})")

    def work_lease(self, a: Action, goal) -> Lease:
        """Where the UGV stands to work on the brick, within the zone model's margin (a
        subset of the brick's work shape in the zone model)."""
        kind = "pick" if a.action in ("GP", "PU") else "place"
        z = self.ctx.zones
        r = z.margin_m if z is not None else self.air.margin_m
        where = ("pile " + a.colour) if kind == "pick" else ("slot of " + a.brick)
        if z is not None and a.brick in z.pick:
            where += " (" + ", ".join(z.held(a.brick, a.action)) + ")"
        return Lease(self.id, disc(goal, r), self.ground(), f"work at {where}")

    def drive_lease(self, goal, where: str) -> Lease:
        return Lease(self.id, path(self.rest, goal, self.air.margin_m), self.ground(),
                     f"drive to {where}")

    def park_leases(self, spot):
        return (self.drive_lease(spot, f"({spot[0]:.1f}, {spot[1]:.1f})"),
                Lease(self.id, disc(spot, self.air.margin_m), self.ground(),
                      f"standing at ({spot[0]:.1f}, {spot[1]:.1f})"))

    def park_origin(self):
        return self.rest

    def can_make_way(self) -> bool:
        return self.armed

    def move_to(self, spot) -> Iterator:
        yaw = math.atan2(spot[1] - self.rest[1], spot[0] - self.rest[0])
        yield from self.drive(Pose(spot[0], spot[1], yaw))
        self.rest = (spot[0], spot[1])

    def drive(self, goal: Pose, work: Lease | None = None) -> Iterator:
        """To `goal` within the agent's drive tolerances (tolerances.drive_share of the wall's
        slot tolerance along and across the track, drive_yaw in heading).  With `work` (the
        lease at the goal): the drive lease shrinks behind the vehicle as it goes (the rest
        of the line, from SHRINK_TRAIL_M behind it, and `work`), so what it has passed is
        free for others at once."""
        tol = self.cfg.tolerances
        follower = PathFollower(goal, self.limits, tol.drive_share * SLOT_TOL_M, tol.drive_yaw,
                                tol.drive_min_speed, tol.drive_min_yaw_rate, tol.drive_attempts)
        start = self.now
        a, b = self.rest, (goal.x, goal.y)
        length = math.hypot(b[0] - a[0], b[1] - a[1])
        done_m = 0.0                              # along the line, up to where it is released
        while True:
            pose = self.pose()
            if work is not None and pose is not None and length > SHRINK_STEP_M:
                ux, uy = (b[0] - a[0]) / length, (b[1] - a[1]) / length
                along = (pose.x - a[0]) * ux + (pose.y - a[1]) * uy - SHRINK_TRAIL_M
                if along - done_m >= SHRINK_STEP_M and along < length:
                    done_m = along
                    c = (a[0] + along * ux, a[1] + along * uy)
                    self.keep(Lease(self.id, path(c, b, self.air.margin_m), self.ground(),
                                    f"drive on to {work.what[8:]}"), work)
            if pose is None:
                self.cmd = Command(0.0, 0.0)
            else:
                self.cmd = follower.command(self.now, pose)
                if self.cmd.failed:
                    why, self.cmd = self.cmd.failed, Command(0.0, 0.0)
                    raise self.fail(why)
                if self.cmd.done:
                    along, cross, head = follower.errors(pose)
                    self.log("settled", f"drive: {self.now - start:.2f} s, along {along:+.4f} m, "
                             f"cross {cross:+.4f} m, yaw {head:+.4f} rad, "
                             f"approaches {follower.approaches}")
                    break
            yield
        self.cmd = Command(0.0, 0.0)

    def grip(self, grab: bool, a: Action) -> Iterator:
        g, tout = self.cfg.gripper, self.cfg.timeouts
        what = "grab" if grab else "release"
        yield from self.await_command(self.link.gripper_tracker(grab, g.instance, tout.command_s,
                                                                tout.command_retries),
                                      f"arm gripper {what}")
        # the arm's cycle is what the plan's PU/PD duration models: allow that much, and more
        planned = max(0.0, a.end_s - a.start_s)
        if g.confirm == "gripper_state":
            want = GRIPPER_HOLDING if grab else GRIPPER_OPEN
            # twice the plan's arm cycle (and locate, for a grab) before calling it failed
            allow = 2 * (planned + (self.ctx.locate_s if grab else 0.0)) + GRIP_WAIT_S
            end = self.now + allow
            while self.link.tel.gripper != want:
                if self.now > end:
                    raise self.fail(f"{'grasp' if grab else 'release'} not confirmed: arm "
                                    f"gripper reports {self.link.tel.gripper} after "
                                    f"{allow:g} s", "grasp_missed" if grab else "command_rejected")
                yield
        else:                        # no grasp sensor: give the arm its planned time
            end = self.now + planned
            while self.now < end:
                yield
        self.log(what, a.brick)

    def finish(self) -> Iterator:
        """Plan done: drive home (out of everyone's way) and hold."""
        if not self.actions and not self.armed:
            return
        if self.expect_mode is None:      # it held before (a re-plan woke it): drive again
            self.streaming = True
            yield from self.control_and_arm()
        h = self.cfg.home
        home = Lease(self.id, disc(h[:2], self.air.margin_m), self.ground(), "standing at home")
        way = (self.drive_lease(h[:2], "home"), home)
        blocked = self.air.out_in_the_way(way)
        reached = False
        if blocked:                    # a vehicle out stays there: it would wait for ever
            self.log("home", f"the way home passes {', '.join(blocked)} (out, where it "
                     "stays): holding here")
        else:
            yield from self.acquire(lambda: way, math.inf)
            limit = self.now + HOME_DRIVE_S
            reached = True
            for _ in self.drive(Pose(h[0], h[1], math.radians(self.cfg.home_yaw_deg))):
                if self.now > limit:
                    self.log("home", f"not reached within {HOME_DRIVE_S:g} s: holding here")
                    reached = False    # it keeps the lease of its way home, where it stands
                    break
                yield
        if reached:
            self.rest = (h[0], h[1])
            self.keep(home)
        self.cmd = Command(0.0, 0.0)
        tout = self.cfg.timeouts
        self.take_control(None)
        yield from self.await_command(self.link.mode_tracker("HOLD", tout.command_s,
                                                             tout.command_retries), "hold")
        self.streaming = False
        self.log("holding")
