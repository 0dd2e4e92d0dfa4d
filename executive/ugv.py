"""The UGV runner: GP/GW drive to where the arm reaches the pile brick / the slot (path
follower → body-frame velocity commands every tick); PU/PD close/open the arm's gripper."""

from __future__ import annotations

import math
from typing import Iterator

from executive.runner import Runner
from mavlink_iface import modes
from mavlink_iface.telemetry import GRIPPER_HOLDING, GRIPPER_OPEN
from planner.plan import Action
from ugv_iface.follower import Command, DriveLimits, PathFollower, Pose, arm_pose

GRIP_WAIT_S = 3.0
STREAM_BEFORE_OFFBOARD_S = 1.2


class UgvRunner(Runner):
    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        c = self.cfg
        self.limits = DriveLimits(c.v_max, c.a_max, c.j_max, c.yaw_rate_max)
        self.cmd = Command(0.0, 0.0)
        self.armed = False

    def send_setpoint(self) -> None:
        # ENU yaw rate (counter-clockwise) -> NED yaw rate (clockwise)
        self.link.send_body_velocity(self.cmd.forward, -self.cmd.yaw_rate)

    def pose(self) -> Pose | None:
        p = self.position()
        return None if p is None else Pose(p[0], p[1], self.yaw())

    def prepare(self) -> Iterator:
        if not self.actions:
            return
        tout = self.cfg.timeouts
        self.cmd = Command(0.0, 0.0)
        self.streaming = True
        start = self.now
        while self.now - start < STREAM_BEFORE_OFFBOARD_S:
            yield
        control = modes.control_mode(self.cfg.autopilot)
        yield from self.await_command(self.link.mode_tracker(control, tout.command_s,
                                                             tout.command_retries),
                                      f"switching to {control}")
        end = self.now + tout.arm_s
        while True:
            result = yield from self.poll_command(self.link.arm_tracker(True, tout.command_s,
                                                                       tout.command_retries))
            if result.ok:
                break
            if result.status == "unknown" or self.now + 1.0 > end:
                raise self.fail(f"arming refused — {result.describe()}")
            yield from self.wait(1.0)
        self.log("armed")

    def perform(self, a: Action) -> Iterator:
        if a.action in ("GP", "GW"):
            yield from self.drive(a)
        else:
            yield from self.grip(a.action == "PU", a)

    def drive(self, a: Action) -> Iterator:
        arm = self.cfg.arm
        offset = arm.offset if arm else (0.0, 0.0)
        goal = arm_pose((a.target[0], a.target[1]), math.radians(a.yaw_deg), offset)
        follower = PathFollower(goal, self.limits)
        while True:
            pose = self.pose()
            if pose is None:
                self.cmd = Command(0.0, 0.0)
            else:
                self.cmd = follower.command(self.now, pose)
                if self.cmd.done:
                    break
            yield
        self.cmd = Command(0.0, 0.0)

    def grip(self, grab: bool, a: Action) -> Iterator:
        g, tout = self.cfg.gripper, self.cfg.timeouts
        what = "grab" if grab else "release"
        yield from self.await_command(self.link.gripper_tracker(grab, g.instance, tout.command_s,
                                                                tout.command_retries),
                                      f"arm gripper {what}")
        if g.confirm == "gripper_state":
            want = GRIPPER_HOLDING if grab else GRIPPER_OPEN
            end = self.now + GRIP_WAIT_S
            while self.link.tel.gripper != want:
                if self.now > end:
                    raise self.fail(f"{'grasp' if grab else 'release'} not confirmed: arm "
                                    f"gripper reports {self.link.tel.gripper}")
                yield
        self.log(what, a.brick)

    def finish(self) -> Iterator:
        if not self.actions:
            return
        self.cmd = Command(0.0, 0.0)
        tout = self.cfg.timeouts
        yield from self.await_command(self.link.mode_tracker("HOLD", tout.command_s,
                                                             tout.command_retries), "hold")
        self.streaming = False
        self.log("holding")
