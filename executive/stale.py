"""Setpoints that stay safe when they go stale.

An autopilot flying a position setpoint with velocity feed-forward (PX4's trajectory
setpoint, ArduPilot's SET_POSITION_TARGET with velocity) commands
`v = v_ff + K (p_sp - p)`.  When the stream stops (a link outage, a stalled executive) it
keeps flying the last setpoint until its own loss timeout (PX4 COM_OF_LOSS_T) switches it
to a hold, and that setpoint's rest point is not `p_sp` but `p_sp + v_ff / K`: a copter
descending at 1.5 m/s towards a slot comes to rest 1.5 m below the frozen setpoint
(K = 1/s).  Near the end of a descent that rest point lies below the surface it descends
to: the copter sits down on the wall or the pile, its land detector disarms it, and the
brick is lost.

The rule: every setpoint sent has its rest point no lower than a floor,
`-v_ff,z <= K (z_sp - floor)`.  It holds for any outage length and needs no knowledge of
when the stream stops.  `K` is an assumed lower bound of the autopilot's vertical position
gain (PX4 MPC_Z_P and ArduPilot PSC_POSZ_P default to 1.0): a true gain above it only
brings the rest point higher.

`slowed` flies a descent's jerk-limited path on a clock slowed just where its speed would
break the rule (the last metre or two: the speed then falls off as K times the height
above the floor), so the copter still tracks its setpoints and settles as quickly as
before; it costs about a second per descent (tests/test_stale.py).  `cap_descent` is the
same rule applied to each setpoint sent, the net under anything else: it lowers the
feed-forward only, and drops a downward acceleration feed-forward where it bites (an upward
one, the trajectory braking, only raises the rest point).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from executive.trajectory import Motion, State

POSITION_GAIN_Z = 1.0        # 1/s: the least vertical position gain assumed of an autopilot
GROUND_CLEARANCE_M = 0.3     # a stale setpoint never brings a vehicle in flight closer to
                             # the arena floor (a descent's own floor: its gripper compliance)
STEP_S = 0.01                # the slowed clock's table step


def rest_z(state: State, gain: float = POSITION_GAIN_Z) -> float:
    """Where a vehicle comes to rest vertically if `state` is the last setpoint it gets."""
    return state.pos[2] + state.vel[2] / gain


def cap_descent(state: State, floor_z: float, gain: float = POSITION_GAIN_Z) -> State:
    """`state` with its downward feed-forward limited so that its rest point is >= floor_z
    (a setpoint already below the floor gets no downward feed-forward at all)."""
    vx, vy, vz = state.vel
    limit = gain * max(0.0, state.pos[2] - floor_z)
    if vz >= -limit:
        return state
    ax, ay, az = state.acc
    return State(state.pos, (vx, vy, -limit), (ax, ay, max(az, 0.0)))


@dataclass(frozen=True)
class Slowed:
    """A Motion's path on a slowed clock: its state every STEP_S (velocity and acceleration
    of the slowed path), held at the goal after `duration`."""

    goal: tuple[float, float, float]
    duration: float
    table: tuple[State, ...]

    def at(self, t: float) -> State:
        if t >= self.duration or not self.table:
            return State(self.goal)
        k = max(0.0, t) / STEP_S
        i = min(int(k), len(self.table) - 2)
        f = min(1.0, k - i)
        a, b = self.table[i], self.table[i + 1]
        mix = lambda u, v: tuple(x + (y - x) * f for x, y in zip(u, v))    # noqa: E731
        return State(mix(a.pos, b.pos), mix(a.vel, b.vel), mix(a.acc, b.acc))


def _rate(state: State, floor_z: float, gain: float) -> float:
    """How fast the slowed clock may run through `state` (1: the motion's own pace)."""
    down = -state.vel[2]
    limit = gain * max(0.0, state.pos[2] - floor_z)
    return 1.0 if down <= limit or down <= 1e-9 else max(limit / down, 1e-3)


def slowed(motion: Motion, floor_z: float, gain: float = POSITION_GAIN_Z,
           duration: float | None = None) -> Motion | Slowed:
    """`motion` flown so that every setpoint's rest point stays >= floor_z; stretched
    evenly to `duration` if that is longer (joint partners descend together).  A motion
    that never breaks the rule comes back as it is (or re-timed by the caller)."""
    taus, tau = [0.0], 0.0
    while tau < motion.duration:
        tau += STEP_S * _rate(motion.at(tau), floor_z, gain)
        taus.append(min(tau, motion.duration))
    own = (len(taus) - 1) * STEP_S
    if len(taus) - 1 <= math.ceil(motion.duration / STEP_S) + 1 and not duration:
        return motion
    if duration and duration > own:       # even stretch: every rate times own / duration
        n, f = math.ceil(duration / STEP_S), own / duration
        taus = [_interp(taus, k * f) for k in range(n + 1)]
    rates = [(b - a) / STEP_S for a, b in zip(taus, taus[1:])] + [0.0]
    states = [motion.at(t) for t in taus]
    vel = [tuple(x * r for x in s.vel) for s, r in zip(states, rates)]
    acc = [tuple((b[j] - a[j]) / STEP_S for j in range(3)) for a, b in zip(vel, vel[1:])]
    acc.append((0.0, 0.0, 0.0))
    table = tuple(State(s.pos, v, a) for s, v, a in zip(states, vel, acc))
    return Slowed(motion.goal, (len(table) - 1) * STEP_S, table)


def _interp(values: list[float], k: float) -> float:
    """values[k] for a fractional index k (the last value beyond the end)."""
    i = int(k)
    if i >= len(values) - 1:
        return values[-1]
    return values[i] + (values[i + 1] - values[i]) * (k - i)
