"""The UGV runner: GP/GW drive to where the arm reaches the pile brick / the slot (path
follower → body-frame velocity commands every tick); PU/PD close/open the arm's gripper."""

from __future__ import annotations

import math
from typing import Iterator

from executive import geofence
from executive.runner import STREAM_BEFORE_OFFBOARD_S, ActionFailed, Runner
from mavlink_iface.telemetry import GRIPPER_HOLDING, GRIPPER_OPEN
from planner.plan import Action
from planner.wall import SLOT_TOL_M
from ugv_iface.follower import Command, DriveLimits, PathFollower, Pose, arm_pose

GRIP_WAIT_S = 3.0
HOME_DRIVE_S = 120.0       # s the drive home may take before the UGV holds where it is


class UgvRunner(Runner):
    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        c = self.cfg
        self.limits = DriveLimits(c.v_max, c.a_max, c.j_max, c.yaw_rate_max)
        self.cmd = Command(0.0, 0.0)
        self.armed = False

    def stop_motion(self) -> None:
        self.cmd = Command(0.0, 0.0)

    def send_setpoint(self) -> None:
        # ENU yaw rate (counter-clockwise) -> NED yaw rate (clockwise)
        self.link.send_body_velocity(geofence.guard_forward(self, self.cmd.forward),
                                     -self.cmd.yaw_rate)

    def pose(self) -> Pose | None:
        p = self.position()
        return None if p is None else Pose(p[0], p[1], self.yaw())

    def prepare(self) -> Iterator:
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
        if a.action in ("GP", "GW"):
            board = self.ctx.board
            xy = (a.target[0], a.target[1])
            if a.action == "GW":
                yield from self.wait_for_supports(a)
            if not board.claim(self.id, xy, a.brick):
                self.log("wait", f"for space at ({xy[0]:.1f}, {xy[1]:.1f})")
                while not board.claim(self.id, xy, a.brick):
                    yield from self.idle()
            arm = self.cfg.arm
            offset = arm.offset if arm else (0.0, 0.0)
            yield from self.drive(arm_pose(xy, math.radians(a.yaw_deg), offset))
        elif a.action == "PU":
            yield from self.pick_up(a)
            self.ctx.board.free(self.id)
        else:
            yield from self.grip(False, a)
            self.ctx.board.free(self.id)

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

    def idle(self) -> Iterator:
        """Wait; if standing near a spot another agent claims or wants, drive out of the way."""
        p = self.position()
        if p is not None and self.armed and self.ctx.board.in_the_way(self.id, p, self.brick):
            spot = self.park_spot(p)
            self.log("make_way", f"to ({spot[0]:.1f}, {spot[1]:.1f})")
            yaw = math.atan2(spot[1] - p[1], spot[0] - p[0])
            yield from self.drive(Pose(spot[0], spot[1], yaw))
            return
        yield

    def park_spot(self, here) -> tuple[float, float]:
        home = self.cfg.home
        d = math.hypot(home[0] - here[0], home[1] - here[1])
        steps = max(1, int(d / 0.5))
        for k in range(1, steps + 1):
            f = k / steps
            p = (here[0] + f * (home[0] - here[0]), here[1] + f * (home[1] - here[1]))
            if not self.ctx.board.in_the_way(self.id, p, self.brick):
                return p
        return (home[0], home[1])

    def drive(self, goal: Pose) -> Iterator:
        """To `goal` within the agent's drive tolerances (tolerances.drive_share of the wall's
        slot tolerance along and across the track, drive_yaw in heading)."""
        tol = self.cfg.tolerances
        follower = PathFollower(goal, self.limits, tol.drive_share * SLOT_TOL_M, tol.drive_yaw,
                                tol.drive_min_speed, tol.drive_min_yaw_rate, tol.drive_attempts)
        start = self.now
        while True:
            pose = self.pose()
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
            end = self.now + planned + GRIP_WAIT_S
            while self.link.tel.gripper != want:
                if self.now > end:
                    raise self.fail(f"{'grasp' if grab else 'release'} not confirmed: arm "
                                    f"gripper reports {self.link.tel.gripper} after "
                                    f"{planned + GRIP_WAIT_S:g} s",
                                    "grasp_missed" if grab else "command_rejected")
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
        limit = self.now + HOME_DRIVE_S
        for _ in self.drive(Pose(h[0], h[1], math.radians(self.cfg.home_yaw_deg))):
            if self.now > limit:
                self.log("home", f"not reached within {HOME_DRIVE_S:g} s: holding here")
                break
            yield
        self.cmd = Command(0.0, 0.0)
        tout = self.cfg.timeouts
        self.take_control(None)
        yield from self.await_command(self.link.mode_tracker("HOLD", tout.command_s,
                                                             tout.command_retries), "hold")
        self.streaming = False
        self.log("holding")
