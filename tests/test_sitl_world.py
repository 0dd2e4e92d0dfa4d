"""The brick world on its own: grab tolerances, carried bricks, the orange pair rules, resting
on what is below, and the wall report (missing, wrong, extra, dropped, out of order)."""

from __future__ import annotations

import math

import pytest

from planner import wall as geometry
from sitl_mock.world import CLOSED, HOLDING, OPEN, PAIR_WINDOW_S, World

OFFSET = 0.3   # UAV gripping point below the vehicle


def grip_above(brick, off=0.0, dz=0.0):
    ux, uy = brick.axis()
    return (brick.centre[0] + off * ux, brick.centre[1] + off * uy, brick.top + dz)


def carry(world, agent, brick_id, to_xyz, t, yaw=0.0):
    """Grab brick_id at its pile with `agent`, move the gripping point to `to_xyz`, release."""
    b = world.bricks[brick_id]
    assert world.grab(agent, grip_above(b), yaw, t) == HOLDING
    world.update(t + 0.1, {agent: (to_xyz, yaw)}, {agent: False})
    world.release(agent, t + 0.2)


def place_in_slot(world, agent, brick_id, slot, t):
    carry(world, agent, brick_id, (slot.centre[0], slot.centre[1], slot.z_top), t,
          math.radians(slot.yaw_deg))


@pytest.fixture
def world(mission1):
    return World(mission1)


def test_piles_hold_the_wall_bricks(world, mission1):
    counts = geometry.brick_counts(mission1)
    for colour, n in counts.items():
        assert sum(1 for b in world.bricks.values() if b.colour == colour) == n
    assert all(b.state == "pile" for b in world.bricks.values())


def test_grab_tolerances(world):
    b = world.bricks["red#0"]
    x, y, top = grip_above(b)
    assert world.grab("uav1", (x + 0.3, y, top), 0.0, 0.0) == CLOSED     # 0.3 m off: misses
    world.release("uav1", 0.0)
    assert world.gripper_state("uav1") == OPEN
    assert world.grab("uav1", (x, y, top + 0.35), 0.0, 0.0) == CLOSED    # too high above the top
    world.release("uav1", 0.0)
    assert world.grab("uav1", (x + 0.2, y, top + 0.25), 0.0, 0.0) == HOLDING
    assert b.state == "carried"


def test_carried_brick_follows_and_rests_on_the_ground(world):
    b = world.bricks["green#0"]
    world.grab("uav1", grip_above(b), 0.0, 0.0)
    world.update(1.0, {"uav1": ((3.0, -2.0, 2.0), 0.0)}, {"uav1": False})
    assert b.centre == pytest.approx([3.0, -2.0, 2.0 - b.height / 2])
    world.release("uav1", 1.5)
    assert b.state == "placed" and b.centre[2] == pytest.approx(b.height / 2)


def test_gripper_failure_closes_on_nothing(mission1):
    w = World(mission1, gripper_failure_p=1.0)
    b = w.bricks["red#0"]
    assert w.grab("uav1", grip_above(b), 0.0, 0.0) == CLOSED
    assert b.state == "pile"


def test_orange_needs_both_ends_within_the_window(world):
    b = world.bricks["orange#0"]
    left, right = geometry.grip_offsets(b.length, 2)
    assert world.grab("uav1", grip_above(b, left), 0.0, 10.0) == HOLDING
    assert b.state == "pile"                                 # one end is not a lift
    grips = {"uav1": (grip_above(b, left), 0.0), "uav2": (grip_above(b, right), 0.0)}
    world.update(12.0, {"uav1": grips["uav1"]}, {})
    assert world.grab("uav2", grip_above(b, right), 0.0, 13.0) == HOLDING
    assert b.state == "carried"
    # both lift together: the brick follows their midpoint
    up = {k: ((p[0], p[1], p[2] + 2.0), 0.0) for k, (p, _) in grips.items()}
    world.update(14.0, up, {})
    assert b.centre[2] == pytest.approx(up["uav1"][0][2] - b.height / 2)
    assert b.state == "carried"


def test_orange_second_end_too_late(world):
    b = world.bricks["orange#0"]
    left, right = geometry.grip_offsets(b.length, 2)
    world.grab("uav1", grip_above(b, left), 0.0, 0.0)
    assert not world.update(PAIR_WINDOW_S - 0.5, {"uav1": (grip_above(b, left), 0.0)}, {})
    changed = world.update(PAIR_WINDOW_S + 0.5, {"uav1": (grip_above(b, left), 0.0)}, {})
    assert "uav1" in changed and world.gripper_state("uav1") == CLOSED
    assert world.grab("uav2", grip_above(b, right), 0.0, PAIR_WINDOW_S + 0.6) == HOLDING
    assert b.state == "pile"


def test_orange_drops_when_the_carriers_separate(world):
    b = world.bricks["orange#0"]
    left, right = geometry.grip_offsets(b.length, 2)
    p1, p2 = grip_above(b, left), grip_above(b, right)
    world.grab("uav1", p1, 0.0, 0.0)
    world.grab("uav2", p2, 0.0, 0.5)
    world.update(1.0, {"uav1": ((p1[0], p1[1], 3.0), 0.0), "uav2": ((p2[0], p2[1], 3.0), 0.0)}, {})
    assert b.state == "carried"
    changed = world.update(2.0, {"uav1": ((p1[0] - 0.4, p1[1], 3.0), 0.0),
                                 "uav2": ((p2[0], p2[1], 3.0), 0.0)}, {})
    assert b.state == "dropped" and {"uav1", "uav2"} <= changed
    assert world.gripper_state("uav1") == CLOSED and world.gripper_state("uav2") == CLOSED
    assert b.centre[2] == pytest.approx(b.height / 2)
    assert b.id in world.report().dropped


def test_dead_carrier_drops_its_brick(world):
    b = world.bricks["blue#0"]
    world.grab("uav1", grip_above(b), 0.0, 0.0)
    world.update(1.0, {"uav1": ((0.0, 0.0, 3.0), 0.0)}, {})
    world.kill("uav1", 2.0)
    assert b.state == "dropped"


def test_ugv_arm_reaches_pile_bricks(world):
    b = world.bricks["red#1"]
    # the UGV's arm point lies anywhere near the brick; height is the arm's business
    assert world.grab("ugv1", (b.centre[0], b.centre[1], 0.0), 0.0, 0.0, reach_height=0.6) == HOLDING
    world.update(1.0, {"ugv1": ((1.0, 1.0, 0.0), 0.0)}, {"ugv1": True})
    assert b.centre[:2] == pytest.approx([1.0, 1.0])


def build_wall(world, mission1, skip=(), order=None):
    slots = list(geometry.wall_bricks(mission1))
    if order is not None:
        slots = [slots[k] for k in order]
    used = {c: 0 for c in mission1.bricks}
    t = 0.0
    for s in slots:
        if s.id in skip:
            continue
        bid = f"{s.colour}#{used[s.colour]}"
        used[s.colour] += 1
        b = world.bricks[bid]
        t += 10.0
        if s.colour == "orange":
            left, right = geometry.grip_offsets(b.length, 2)
            world.grab("uav1", grip_above(b, left), 0.0, t)
            world.grab("uav2", grip_above(b, right), 0.0, t + 1)
            dx, dy = math.cos(math.radians(s.yaw_deg)), math.sin(math.radians(s.yaw_deg))
            world.update(t + 2, {"uav1": ((s.centre[0] + left * dx, s.centre[1] + left * dy, s.z_top), 0.0),
                                 "uav2": ((s.centre[0] + right * dx, s.centre[1] + right * dy, s.z_top), 0.0)},
                         {})
            world.release("uav1", t + 3)
            world.release("uav2", t + 3)
        else:
            place_in_slot(world, "uav1", bid, s, t)


def test_complete_wall_is_ok(world, mission1):
    build_wall(world, mission1)
    r = world.report()
    assert r.ok, r.to_dict()
    assert not r.missing and not r.extra and not r.dropped
    assert all(s.error_m < 0.01 and s.support_order_ok for s in r.slots)


def test_report_catches_missing_and_extra(world, mission1):
    build_wall(world, mission1, skip=("B3.3",))
    # an extra red brick dropped off beside the wall
    carry(world, "uav1", "red#4", (5.0, 3.0, 0.2), 500.0)
    r = world.report()
    assert not r.ok
    assert r.missing == ["B3.3"]
    assert r.extra == ["red#4"]


def test_report_catches_out_of_order(world, mission1):
    n = len(geometry.wall_bricks(mission1))
    # place the top layer first: it falls to the ground, nothing supports it yet
    order = list(range(n - 3, n)) + list(range(n - 3))
    build_wall(world, mission1, order=order)
    r = world.report()
    assert not r.ok
    top = [s for s in r.slots if s.id.startswith("B3.")]
    assert all(not s.placed or not s.support_order_ok for s in top)


def test_report_catches_wrong_colour(world, mission1):
    slot = geometry.wall_bricks(mission1)[1]          # B1.2 is red
    assert slot.colour == "red"
    carry(world, "uav1", "green#0", (slot.centre[0], slot.centre[1], slot.z_top), 1.0)
    r = world.report()
    s = next(x for x in r.slots if x.id == slot.id)
    assert not s.placed and slot.id in r.missing
    assert "green#0" in r.extra or any(x.brick == "green#0" for x in r.slots)


def test_separation_tracking(world):
    world.track_separation({"a": (0, 0, 0), "b": (3, 4, 0), "c": (0, 0, 10)})
    world.track_separation({"a": (0, 0, 0), "b": (0, 2, 0), "c": (0, 0, 10)})
    r = world.report()
    assert r.min_separation_m == pytest.approx(2.0)
    assert r.pair_min_separation["a-b"] == pytest.approx(2.0)
    assert r.pair_min_separation["a-c"] == pytest.approx(10.0)


def test_ugv_arm_cannot_place_above_its_reach(world):
    low, high = world.bricks["red#0"], world.bricks["red#1"]
    for b in (low, high):
        world.grab("ugv1", (b.centre[0], b.centre[1], 0.0), 0.0, 0.0, reach_height=0.3)
        world.update(1.0, {"ugv1": ((2.0, 2.0, 0.0), 0.0)}, {"ugv1": True})
        world.release("ugv1", 2.0, reach_height=0.3)
    assert low.state == "placed" and low.top == pytest.approx(0.2)
    assert high.state == "dropped"                  # would rest at 0.4 m > 0.3 m reach


def test_partner_of_a_dead_carrier_closes_on_nothing(world):
    b = world.bricks["orange#0"]
    left, right = geometry.grip_offsets(b.length, 2)
    world.grab("uav1", grip_above(b, left), 0.0, 0.0)
    world.grab("uav2", grip_above(b, right), 0.0, 0.5)
    assert world.kill("uav1", 1.0) == {"uav1", "uav2"}
    assert world.gripper_state("uav2") == CLOSED and world.gripper_state("uav1") == OPEN


def test_a_brick_is_credited_to_its_own_slot_not_an_empty_neighbour():
    # mbzirc2020's red B1.7 and B1.8 lie 0.35 m apart (inside the match radius): a brick in
    # B1.8's slot, B1.7 still empty, is B1.8's (slot order once credited it to B1.7)
    from conftest import MISSIONS
    from planner.mission import load_mission

    mission = load_mission(MISSIONS / "mbzirc2020.yaml")
    slots = {b.id: b for b in geometry.wall_bricks(mission)}
    assert slots["B1.7"].colour == slots["B1.8"].colour == "red"
    w = World(mission)
    red = next(b for b in w.bricks.values() if b.colour == "red" and b.state == "pile")
    place_in_slot(w, "uav1", red.id, slots["B1.8"], 1.0)
    r = w.report()
    by = {s.id: s for s in r.slots}
    assert by["B1.8"].placed and by["B1.8"].error_m < 0.01
    assert not by["B1.7"].placed and "B1.7" in r.missing
