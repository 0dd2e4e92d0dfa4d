"""The mock as judge of separation and its realistic timings: the collision monitor, the
non-partner separation (joint carriers excluded while they carry), the UGV arm's cycle and
the locate phase at a pile."""

from __future__ import annotations

from sitl_mock.faults import Faults
from sitl_mock.simulation import Simulation
from sitl_mock.timings import Timings
from sitl_mock.world import HOLDING, OPEN, World

from test_sitl_world import grip_above


def test_a_close_pass_is_a_collision_and_the_wall_is_then_not_ok(mission1):
    w = World(mission1)
    far = {"uav1": (0.0, 0.0, 4.0), "uav2": (5.0, 0.0, 4.0), "ugv1": (0.0, -9.0, 0.0)}
    assert w.track_separation(far, 1.0) == []
    near = dict(far, uav2=(0.9, 0.0, 4.0))           # radii 0.5 + 0.5: 0.9 m collides
    (c,) = w.track_separation(near, 2.0)
    assert (c.a, c.b, c.t, c.distance_m) == ("uav1", "uav2", 2.0, 0.9)
    assert c.where == (0.45, 0.0, 4.0)
    r = w.report()
    assert not r.ok and r.collisions == [c]
    assert r.min_nonpartner_separation_m == 0.9
    # one collision per pair is reported, not one per step
    assert w.track_separation(near, 2.1) == []


def test_joint_carriers_are_excluded_while_they_carry_but_not_other_approaches(mission1):
    w = World(mission1)
    b = w.bricks["orange#0"]
    (o1, o2) = (-b.length / 3, b.length / 3)
    p1, p2 = grip_above(b, o1), grip_above(b, o2)
    ugv = (20.0, 20.0, 0.0)
    # approaching the brick together: 1.2 m apart, an episode that will include the carry
    w.track_separation({"uav1": p1, "uav2": p2, "ugv1": ugv}, 0.0)
    assert w.grab("uav1", p1, 0.0, 0.1) == HOLDING and w.grab("uav2", p2, 0.0, 0.2) == HOLDING
    w.track_separation({"uav1": p1, "uav2": p2, "ugv1": ugv}, 0.3)
    w.release("uav1", 0.4)
    w.release("uav2", 0.4)
    w.track_separation({"uav1": (0, 0, 4.0), "uav2": (5, 0, 5.5), "ugv1": ugv}, 1.0)
    r = w.report()
    assert r.pair_min_separation["uav1-uav2"] < 1.5           # they were close ...
    assert r.pair_min_nonpartner["uav1-uav2"] > 5.0           # ... but as partners
    # later, an approach of the same pair without a brick counts
    w.track_separation({"uav1": (0, 0, 4.0), "uav2": (1.2, 0, 4.0), "ugv1": ugv}, 2.0)
    w.track_separation({"uav1": (0, 0, 4.0), "uav2": (5, 0, 4.0), "ugv1": ugv}, 3.0)
    r = w.report()
    assert r.pair_min_nonpartner["uav1-uav2"] == 1.2
    assert r.min_nonpartner_separation_m == 1.2 < r.min_separation_required_m
    assert r.collisions == []


def test_noise_at_the_threshold_does_not_split_a_partners_approach(mission1):
    # partners descending to their joint brick cross 1.5 m with position noise: 1.49, 1.52,
    # 1.45 ... then they carry.  One approach, theirs: nothing counts against them.
    w = World(mission1)
    b = w.bricks["orange#0"]
    p1, p2 = grip_above(b, -b.length / 3), grip_above(b, b.length / 3)
    ugv = (20.0, 20.0, 0.0)
    for t, dz in ((0.0, 1.0), (0.1, 0.87), (0.2, 0.91), (0.3, 0.80), (0.4, 0.0)):
        w.track_separation({"uav1": p1, "uav2": (p2[0], p2[1], p2[2] + dz), "ugv1": ugv}, t)
    assert w.grab("uav1", p1, 0.0, 0.5) == HOLDING and w.grab("uav2", p2, 0.0, 0.5) == HOLDING
    w.track_separation({"uav1": p1, "uav2": p2, "ugv1": ugv}, 0.6)
    w.release("uav1", 0.7)
    w.release("uav2", 0.7)
    w.track_separation({"uav1": (0, 0, 4.0), "uav2": (5, 0, 5.7), "ugv1": ugv}, 1.0)
    assert w.report().pair_min_nonpartner["uav1-uav2"] > 1.5


def test_a_collision_in_the_simulation_loses_both_vehicles(mission1):
    sim = Simulation.from_mission(mission1, speedup=1.0, ports={a.id: 0 for a in mission1.agents},
                                  faults=Faults())
    try:
        a, b = sim.vehicle("uav1"), sim.vehicle("uav2")
        a.dyn.x, a.dyn.y, a.dyn.z = 0.0, 0.0, 4.0
        b.dyn.x, b.dyn.y, b.dyn.z = 0.5, 0.0, 4.0
        sim._step(0.02, 0.02)
        assert sim.collision is not None and {sim.collision.a, sim.collision.b} == {"uav1", "uav2"}
        sim._step(0.04, 0.02)
        assert not a.alive and not b.alive and sim.vehicle("ugv1").alive
        assert not sim.world_report().ok
    finally:
        sim.stop()


def _uav_over(sim, brick_id, agent="uav1"):
    v = sim.vehicle(agent)
    b = sim.world.bricks[brick_id]
    x, y, top = grip_above(b)
    v.dyn.x, v.dyn.y, v.dyn.z = x, y, top - v.config.gripper.offset[2]
    v.armed, v.airborne, v.hold_point = True, True, v.position     # hovering there (HOLD)
    return v


def _run(sim, t0, t1, dt=0.02):
    t = t0
    while t < t1 - 1e-9:
        t += dt
        sim._step(t, dt)
    return t


def test_a_grab_closes_only_after_the_locate_phase(mission1):
    sim = Simulation.from_mission(mission1, speedup=1.0, ports={a.id: 0 for a in mission1.agents},
                                  timings=Timings(locate_s=3.0))
    try:
        v = _uav_over(sim, "red#0")
        t = _run(sim, 0.0, 1.0)                  # over the brick for 1 s
        v.gripper_action(0, True)
        t = _run(sim, t, 2.9)
        assert sim.world.gripper_state("uav1") == OPEN
        _run(sim, t, 3.3)
        assert sim.world.gripper_state("uav1") == HOLDING
    finally:
        sim.stop()


def test_a_grab_over_nothing_closes_at_once_on_nothing(mission1):
    sim = Simulation.from_mission(mission1, speedup=1.0, ports={a.id: 0 for a in mission1.agents},
                                  timings=Timings(locate_s=3.0))
    try:
        sim.vehicle("uav1").gripper_action(0, True)
        _run(sim, 0.0, 0.1)
        assert sim.world.gripper_state("uav1") == 1          # closed on nothing
    finally:
        sim.stop()


def test_the_ugv_arm_cycle_takes_its_time_and_defaults_to_the_plan(mission1):
    sim = Simulation.from_mission(mission1, speedup=1.0, ports={a.id: 0 for a in mission1.agents})
    try:
        v = sim.vehicle("ugv1")
        assert v.timing.grip_cycle("ugv", True) == mission1.timing.grab_s
        assert v.timing.locate() == mission1.timing.locate_s
        assert v.timing.grip_cycle("uav", True) == 0.0
    finally:
        sim.stop()
    sim = Simulation.from_mission(mission1, speedup=1.0, ports={a.id: 0 for a in mission1.agents},
                                  timings=Timings(arm_grab_s=4.0, arm_release_s=(2.0, 3.0),
                                                  locate_s=0.0))
    try:
        v = sim.vehicle("ugv1")
        v.gripper_action(0, True)                 # nothing at the hand: closes after the cycle
        t = _run(sim, 0.0, 3.9)
        assert sim.world.gripper_state("ugv1") == OPEN and v.pending_grip is not None
        t = _run(sim, t, 4.1)
        assert sim.world.gripper_state("ugv1") == 1 and v.pending_grip is None
        v.gripper_action(0, False)
        t = _run(sim, t, 5.9)
        assert sim.world.gripper_state("ugv1") == 1
        _run(sim, t, 7.2)
        assert sim.world.gripper_state("ugv1") == OPEN
    finally:
        sim.stop()
