"""The airspace leases: the 3-D distance between leases, the grant rule (clear of every
other vehicle's leases, in plan order), joint partners, making way, and a randomised
property test of the protocol the runners follow: no two vehicles ever hold conflicting
leases, whatever the timing."""

from __future__ import annotations

import math
import random

import pytest

from executive.airspace import Airspace, Lease, disc, path


def L(holder, shape, band, what="x", group=None):
    return Lease(holder, shape, band, what, group)


def test_distance_is_three_dimensional():
    a = L("a", disc((0, 0), 0.2), (3.9, 4.1))
    b = L("b", disc((1.0, 0), 0.2), (5.4, 5.6))            # 0.6 m apart, 1.3 m higher
    assert a.distance(b) == pytest.approx(math.hypot(0.6, 1.3))
    c = L("c", path((-5, 3), (5, 3), 0.2), (0, 1))          # a UGV drive 3 m away
    assert a.distance(c) == pytest.approx(math.hypot(2.6, 2.9))


def test_grant_only_clear_of_others_and_in_plan_order():
    air = Airspace(1.5)
    air.hold_initial(L("uav1", disc((0, 0), 0.2), (3.9, 4.1), "hold 1"))
    near = (L("uav2", disc((1.0, 0), 0.2), (3.9, 4.1), "near"),)
    assert not air.request("uav2", near, 10.0)
    assert air.blockers("uav2") == [("uav1", "hold 1")]
    # uav3 is planned later and wants what uav2 (earlier) waits for: it waits too
    later = (L("uav3", disc((1.3, 0.3), 0.2), (0, 8.1), "later"),)
    assert not air.request("uav3", later, 20.0)
    assert ("uav2", "its earlier request for near") in air.blockers("uav3")
    # uav1 holds what an earlier request needs: it must make way
    assert air.must_yield("uav1").holder == "uav2"
    air.keep_only("uav1", [])
    assert not air.request("uav3", later, 20.0)             # still behind uav2
    assert air.request("uav2", near, 10.0)
    assert not air.request("uav3", later, 20.0)             # now blocked by uav2's lease


def test_equal_planned_starts_are_ordered_by_id_so_one_makes_way():
    air = Airspace(1.5)
    air.hold_initial(L("uav1", disc((0, 0), 0.2), (3.9, 4.1)))
    air.hold_initial(L("uav2", disc((4, 0), 0.2), (5.4, 5.6)))
    assert not air.request("uav1", (L("uav1", path((0, 0), (4, 0), 0.2), (3.9, 4.1)),), 7.0)
    assert not air.request("uav2", (L("uav2", path((4, 0), (0, 0), 0.2), (5.4, 5.6)),), 7.0)
    assert air.must_yield("uav2").holder == "uav1" and air.must_yield("uav1") is None


def test_joint_partners_are_granted_together_and_never_conflict():
    air = Airspace(1.5)
    a = (L("uav1", disc((0, 0), 0.3), (0, 7.1), "w1", "B1.3"),)
    b = (L("uav2", disc((1.2, 0), 0.3), (0, 7.1), "w2", "B1.3"),)
    assert not air.request("uav1", a, 5.0, group="B1.3", members=("uav2",))
    assert "uav1" not in air.held
    assert air.request("uav2", b, 5.0, group="B1.3", members=("uav1",))
    assert air.granted("uav1", a) and air.granted("uav2", b)
    # a third vehicle is kept away from both
    assert not air.request("uav3", (L("uav3", disc((2.0, 0), 0.2), (3.9, 4.1)),), 1.0)


def _clear(air: Airspace) -> None:
    """The invariant: no two held leases of different vehicles (not joint partners)
    are closer than min_separation_m."""
    bad = air.violations()
    assert not bad, bad


@pytest.mark.parametrize("seed", range(12))
def test_random_timings_never_grant_conflicting_leases(seed):
    """Vehicles run the runners' protocol — hold where they are, request the way and the
    work shape, fly (a random number of steps), keep only the work shape, work (random),
    keep only a hold — in a random interleaving, with random targets in a small area so
    that they contend all the time.  After every step the invariant holds."""
    rng = random.Random(seed)
    air = Airspace(1.5)
    sites = [(rng.uniform(-6, 6), rng.uniform(-6, 6)) for _ in range(8)]
    agents = {}
    for k in range(5):
        kind = "ugv" if k == 4 else "uav"
        alt = 4.0 + 1.5 * k if kind == "uav" else 0.0
        home = (-10.0 + 5 * k, -12.0)
        band = (alt - 0.1, alt + 0.1) if kind == "uav" else (0.0, 1.0)
        air.hold_initial(L(f"v{k}", disc(home, 0.2), band))
        agents[f"v{k}"] = {"at": home, "home": home, "alt": alt, "band": band, "kind": kind,
                           "state": "idle", "left": 0, "goal": None, "req": None, "done": 0}
    _clear(air)
    planned = 0.0
    for step in range(4000):
        name = rng.choice(sorted(agents))
        a = agents[name]
        top = (0.0, a["alt"] + 0.1) if a["kind"] == "uav" else (0.0, 1.0)
        if a["state"] == "idle":
            goal = rng.choice(sites)
            planned += rng.uniform(0, 5)
            a["goal"], a["prio"] = goal, planned
            a["req"] = (L(name, path(a["at"], goal, 0.2), a["band"], "transit"),
                        L(name, disc(goal, 0.5), top, "work"))
            a["state"] = "asking"
        if a["state"] == "asking":
            if air.request(name, a["req"], a["prio"]):
                a["state"], a["left"] = "flying", rng.randint(1, 20)
            elif air.must_yield(name) is not None and a["at"] != a["home"]:
                # make way: go home (the runners pick the nearest clear spot)
                park = (L(name, path(a["at"], a["home"], 0.2), a["band"], "park"),
                        L(name, disc(a["home"], 0.2), a["band"], "parked"))
                if air.request(name, park, None):
                    a["state"], a["left"], a["park"] = "parking", rng.randint(1, 20), park
                else:
                    air.withdraw(name)
        elif a["state"] == "parking":
            a["left"] -= 1
            if a["left"] <= 0:
                air.keep_only(name, [a["park"][1]])
                a["at"] = a["home"]
                a["req"] = (L(name, path(a["at"], a["goal"], 0.2), a["band"], "transit"),
                            L(name, disc(a["goal"], 0.5), top, "work"))
                a["state"] = "asking"
        elif a["state"] == "flying":
            a["left"] -= 1
            if a["left"] <= 0:
                air.keep_only(name, [a["req"][1]])
                a["at"] = a["goal"]
                a["state"], a["left"] = "working", rng.randint(1, 30)
        elif a["state"] == "working":
            a["left"] -= 1
            if a["left"] <= 0:
                air.keep_only(name, [L(name, disc(a["at"], 0.2), a["band"], "hold")])
                a["state"] = "idle"
                a["done"] += 1
        _clear(air)
    # and the protocol made progress: every vehicle worked somewhere
    assert all(a["done"] > 0 for a in agents.values())


def _turns_plan():
    """Three uses of pile:red in planned order (B1 by uav1, B2 by ugv1, B3 by uav1+uav2)
    and one of wall:1 (B1's place)."""
    from types import SimpleNamespace as NS

    from executive.airspace import ZoneTurns

    def act(agent, action, brick, t):
        return NS(agent=agent, action=action, brick=brick, start_s=t)
    plan = NS(agents={
        "uav1": {"actions": [act("uav1", "PU", "B1", 10.0), act("uav1", "PD", "B1", 30.0),
                             act("uav1", "PU", "B3", 50.0)]},
        "ugv1": {"actions": [act("ugv1", "PU", "B2", 20.0)]},
        "uav2": {"actions": [act("uav2", "PU", "B3", 50.0)]}})
    zones = NS(pick={"B1": ("pile:red",), "B2": ("pile:red",), "B3": ("pile:red",)},
               held=lambda b, a: ("pile:red",) if a == "PU" else ("wall:1",))
    return ZoneTurns.of(plan, zones)


def test_zone_turns_follow_the_plans_order_of_zone_use():
    t = _turns_plan()
    assert t.queue["pile:red"] == ["B1/pick", "B2/pick", "B3/pick"]
    assert t.queue["wall:1"] == ["B1/place"]
    assert t.users["B3/pick"] == {"uav1", "uav2"}
    assert t.before("B1/pick") == []
    assert t.before("B3/pick") == [("pile:red", "B1/pick"), ("pile:red", "B2/pick")]


def test_a_use_is_granted_only_after_every_earlier_use_is_released():
    air = Airspace(1.5)
    air.turns = _turns_plan()
    far = (L("ugv1", disc((50, 50), 0.2), (0, 1), "work at pile red"),)   # clear of all
    assert not air.request("ugv1", far, 20.0, use="B2/pick")               # B1 first
    assert ("uav1", "pile:red for B1/pick, its turn before B2/pick") in air.blockers("ugv1")
    air.release_use("B1/pick", "uav1")
    assert air.request("ugv1", far, 20.0, use="B2/pick")
    # a joint use waits for both users of the earlier ones; a vehicle out releases its own
    air.retire("ugv1")
    assert air.turns.done("B2/pick") and "ugv1" not in air.held
    assert air.turns.before("B3/pick") == []


def test_a_use_request_ranks_by_its_planned_pu_or_pd_start():
    air = Airspace(1.5)
    air.turns = _turns_plan()
    air.request("ugv1", (L("ugv1", disc((0, 0), 0.2), (0, 1)),), 5.0, use="B2/pick")
    assert air.pending["ugv1"].priority == 20.0     # the use's PU start, not the GP's


def test_a_vehicle_out_stays_an_obstacle_its_partner_may_leave():
    """Where a vehicle went out is kept clear (its failsafe holds or lands it there); a
    vehicle already too close to it (its partner) is let out; a leg past it goes round."""
    from executive.uav import detour

    air = Airspace(1.5)
    air.hold_initial(L("uav1", disc((1.0, 0), 0.2), (3.9, 4.1), "partner's hold"))
    air.retire("uav2", (0.0, 0.0, 4.0))
    assert air.held["uav2"][0].band == (0.0, pytest.approx(4.1))
    assert not air.request("uav3", (L("uav3", disc((0.5, 1.0), 0.2), (0, 8)),), 1.0)
    assert ("uav2", "where it went out (0.0, 0.0)") in air.blockers("uav3")
    assert air.request("uav1", (L("uav1", disc((1.0, 0), 0.2), (3.9, 8.0), "climb"),), 1.0)
    # a leg from (5, 0) to (-5, 0) passes through it: flown via a point beside it
    via = detour((5.0, 0.0), (-5.0, 0.0), [(0.0, 0.0)], 2.2)
    assert via is not None and abs(via[1]) >= 2.2
    assert detour((5.0, 3.0), (-5.0, 3.0), [(0.0, 0.0)], 2.2) is None     # clear already
