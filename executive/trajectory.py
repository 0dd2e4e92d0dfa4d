"""Jerk-limited motions (ruckig): value in, value out.

`plan_motion(start, goal, limits)` gives a `Motion` from a kinematic state to rest at a
point; `Motion.at(t)` samples position, velocity and acceleration.  The horizontal speed
limit is a norm: per-axis limits are scaled by the direction of travel and the axes are
phase-synchronised, so a rest-to-rest move is a straight line within v/a/j.  A
`minimum_duration` stretches a motion so that partners arrive together.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ruckig import InputParameter, Result, Ruckig, Synchronization, Trajectory

Vec3 = tuple[float, float, float]
ZERO: Vec3 = (0.0, 0.0, 0.0)
_FLOOR = 1e-3          # smallest per-axis limit (ruckig needs positive limits)


@dataclass(frozen=True)
class Limits:
    v_xy: float
    v_z: float
    a: float
    j: float


@dataclass(frozen=True)
class State:
    pos: Vec3
    vel: Vec3 = ZERO
    acc: Vec3 = ZERO


class TrajectoryError(Exception):
    """ruckig found no trajectory (the message says why)."""


@dataclass(frozen=True)
class Motion:
    start: State
    goal: Vec3
    duration: float
    _traj: Trajectory | None = None

    def at(self, t: float) -> State:
        """State at `t` seconds after the start (held at the goal afterwards)."""
        if self._traj is None or t >= self.duration:
            return State(self.goal)
        p, v, a = self._traj.at_time(max(0.0, t))
        return State(tuple(p), tuple(v), tuple(a))


def _axis_limits(start: State, goal: Vec3, lim: Limits) -> tuple[list, list, list]:
    dx, dy = goal[0] - start.pos[0], goal[1] - start.pos[1]
    d = math.hypot(dx, dy)
    moving = math.hypot(start.vel[0], start.vel[1]) > 1e-6
    if d > 1e-9 and not moving:
        ux, uy = abs(dx) / d, abs(dy) / d
    else:
        ux = uy = 1 / math.sqrt(2)
    v = [max(_FLOOR, lim.v_xy * ux), max(_FLOOR, lim.v_xy * uy), lim.v_z]
    a = [max(_FLOOR, lim.a * ux), max(_FLOOR, lim.a * uy), lim.a]
    j = [max(_FLOOR, lim.j * ux), max(_FLOOR, lim.j * uy), lim.j]
    return v, a, j


def plan_motion(start: State, goal: Vec3, limits: Limits,
                minimum_duration: float | None = None) -> Motion:
    """A jerk-limited motion from `start` to rest at `goal`."""
    if math.dist(start.pos, goal) < 1e-6 and not any(start.vel) and not any(start.acc) \
            and not minimum_duration:
        return Motion(start, tuple(goal), 0.0)
    inp = InputParameter(3)
    inp.current_position = list(start.pos)
    inp.current_velocity = list(start.vel)
    inp.current_acceleration = list(start.acc)
    inp.target_position = list(goal)
    inp.target_velocity = [0.0, 0.0, 0.0]
    inp.target_acceleration = [0.0, 0.0, 0.0]
    v, a, j = _axis_limits(start, goal, limits)
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = v, a, j
    inp.synchronization = Synchronization.Phase
    if minimum_duration:
        inp.minimum_duration = float(minimum_duration)
    traj = Trajectory(3)
    result = Ruckig(3).calculate(inp, traj)
    if result not in (Result.Working, Result.Finished):
        # phase synchronisation is not always possible: fall back to time synchronisation
        inp.synchronization = Synchronization.Time
        result = Ruckig(3).calculate(inp, traj)
        if result not in (Result.Working, Result.Finished):
            raise TrajectoryError(f"no trajectory from {start} to {goal}: {result}")
    return Motion(start, tuple(goal), float(traj.duration), traj)


def motion_duration(start: State, goal: Vec3, limits: Limits) -> float:
    return plan_motion(start, goal, limits).duration


def plan_1d(position: float, velocity: float, goal: float, v_max: float, a_max: float,
            j_max: float, acceleration: float = 0.0) -> Trajectory:
    """A 1-DoF jerk-limited profile (the UGV's distance along its path, or its heading)."""
    inp = InputParameter(1)
    inp.current_position, inp.current_velocity = [position], [velocity]
    inp.current_acceleration = [acceleration]
    inp.target_position, inp.target_velocity, inp.target_acceleration = [goal], [0.0], [0.0]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [v_max], [a_max], [j_max]
    traj = Trajectory(1)
    result = Ruckig(1).calculate(inp, traj)
    if result not in (Result.Working, Result.Finished):
        raise TrajectoryError(f"no 1-D profile from {position} to {goal}: {result}")
    return traj
