"""QAF semantics, enables/disables and the carry-slot resource on small hand-built
structures and on the wall domain."""

import pytest

from planner.domain import build_structure, slot_resource
from planner.taems import qaf, resources
from planner.taems.model import (Method, Outcome, Relation, Resource, ResourceLink, Structure,
                                 Task, point, sequence_relations, with_sequences)


def method(label, parent, q, d=1.0, c=1.0, agent="a"):
    return Method(label, agent, parent, Outcome(point(q), point(d), point(c)))


def tree(qaf_name, qualities, **task):
    """root(qaf) over methods m0..mn with the given qualities."""
    labels = tuple(f"m{i}" for i in range(len(qualities)))
    methods = {m: method(m, "root", q, d=i + 1, c=10 * (i + 1))
               for i, (m, q) in enumerate(zip(labels, qualities))}
    return Structure("root", {"root": Task("root", qaf_name, labels, **task)}, methods)


@pytest.mark.parametrize("qaf_name, executed, expected", [
    ("q_sum_all", ["m0", "m1", "m2"], 6.0),
    ("q_sum_all", ["m0", "m2"], 0.0),          # AND: one child missing
    ("q_sum", ["m0", "m2"], 4.0),
    ("q_sum", [], 0.0),
    ("q_max", ["m0", "m1"], 2.0),
    ("q_max", ["m2"], 3.0),
    ("q_min", ["m0", "m1", "m2"], 1.0),
    ("q_min", ["m1", "m2"], 0.0),              # an unexecuted child has quality 0
    ("q_seq_sum_all", ["m0", "m1", "m2"], 6.0),
    ("q_seq_sum_all", ["m0", "m1"], 0.0),
    ("q_seq_sum", ["m0", "m1"], 3.0),
    ("q_seq_sum", ["m1", "m2"], 0.0),          # skipped the first: out of order
])
def test_quality_accumulation(qaf_name, executed, expected):
    s = tree(qaf_name, [1.0, 2.0, 3.0])
    assert qaf.quality(s, executed) == pytest.approx(expected)


def test_sequence_qafs_check_times():
    s = tree("q_seq_sum_all", [1.0, 2.0, 3.0])
    good = {"m0": (0, 1), "m1": (1, 3), "m2": (3, 6)}
    bad = {"m0": (0, 1), "m1": (2, 4), "m2": (3.5, 6)}   # m2 starts before m1 ended
    assert qaf.quality(s, good, good) == pytest.approx(6.0)
    assert qaf.quality(s, bad, bad) == 0.0
    # q_sum_all does not care about order
    s2 = tree("q_sum_all", [1.0, 2.0, 3.0])
    assert qaf.quality(s2, bad, bad) == pytest.approx(6.0)


def test_duration_and_cost_accumulation():
    s = tree("q_max", [1.0, 5.0, 3.0])
    a = qaf.assess(s, ["m0", "m1"])["root"]
    assert a.quality == 5.0
    assert a.duration == 2.0           # the chosen (best) child's duration
    assert a.cost == 30.0              # every executed method costs
    seq = tree("q_seq_sum_all", [1.0, 1.0, 1.0])
    assert qaf.assess(seq, ["m0", "m1", "m2"])["root"].duration == 6.0
    timed = qaf.assess(seq, ["m0", "m1", "m2"], {"m0": (2, 3), "m1": (3, 5), "m2": (7, 8)})
    assert timed["root"].duration == 6.0 and timed["root"].start == 2 and timed["root"].end == 8


def test_assess_rejects_unknown_methods_and_missing_times():
    s = tree("q_sum", [1.0, 1.0])
    with pytest.raises(ValueError, match="not methods"):
        qaf.assess(s, ["nope"])
    with pytest.raises(ValueError, match="no \\(start, end\\)"):
        qaf.assess(s, ["m0"], {})


def test_sequence_chain_is_deterministic_and_linear():
    s = tree("q_seq_sum_all", [1.0] * 5)
    rel = sequence_relations(s)
    assert [(r.frm, r.to) for r in rel] == [("m0", "m1"), ("m1", "m2"), ("m2", "m3"), ("m3", "m4")]
    assert [r.label for r in rel] == [r.label for r in sequence_relations(s)]
    twice = with_sequences(with_sequences(s))
    assert len(twice.relations) == 4


def test_enables_disables_and_dropped_alternatives():
    tasks = {"root": Task("root", "q_sum", ("A", "B", "C"))}
    methods = {"A": method("A", "root", 1), "B": method("B", "root", 1), "C": method("C", "root", 1)}
    s = Structure("root", tasks, methods,
                  (Relation("enables", "e", "A", "B"), Relation("disables", "x", "C", "B")))
    assert not qaf.enabled(s, "B", [])
    assert qaf.enabled(s, "B", ["A"])
    assert qaf.enabled(s, "B", [], planned=["B"])   # A not planned: constrains nothing
    assert qaf.disabled(s, "B", ["C"]) and not qaf.disabled(s, "B", ["A"])
    ok = {"A": (0, 1), "B": (1, 2)}
    late = {"A": (0, 2), "B": (1, 3)}
    assert qaf.violations(s, ok) == []
    assert any("before A enabled it" in v for v in qaf.violations(s, late))
    assert any("after C disabled it" in v for v in qaf.violations(s, {"C": (0, 1), "B": (2, 3)}))


def slot_structure():
    tasks = {"root": Task("root", "q_sum", ("G1", "P1", "G2", "P2"))}
    methods = {m: method(m, "root", 1) for m in ("G1", "P1", "G2", "P2")}
    links = []
    for g, p in (("G1", "P1"), ("G2", "P2")):
        links += [ResourceLink("consumes", f"t{g}", g, "slot"),
                  ResourceLink("limits", f"l{g}", "slot", g),
                  ResourceLink("produces", f"f{p}", p, "slot")]
    return Structure("root", tasks, methods, (),
                     {"slot": Resource("slot", "consumable", 1.0, 0.0, 1.1)}, tuple(links))


def test_carry_slot_allows_one_brick_at_a_time():
    s = slot_structure()
    serial = {"G1": (0, 1), "P1": (1, 2), "G2": (2, 3), "P2": (3, 4)}
    assert resources.violations(s, serial) == []
    assert [lv for _, lv in resources.levels(s, serial)["slot"]] == [1, 0, 1, 0, 1]
    both = {"G1": (0, 1), "G2": (0.5, 1.5), "P1": (1, 2), "P2": (2, 3)}
    msgs = resources.violations(s, both)
    assert any("G2 started at 0.5 while slot was insufficient" in m for m in msgs)
    assert any("depleted" in m for m in msgs)


def test_carry_slot_frees_at_the_instant_of_release():
    s = slot_structure()
    back_to_back = {"G1": (0, 1), "P1": (1, 2), "G2": (2, 3), "P2": (3, 4)}
    assert resources.violations(s, back_to_back) == []


def test_overloaded_slot_is_reported():
    s = slot_structure()
    # P2 puts down a brick nobody picked up: level goes to 2 > 1.1
    msgs = resources.violations(s, {"P2": (0, 1)})
    assert any("overloaded" in m for m in msgs)


def test_domain_structure_scores_a_brick_only_when_its_alternative_is_complete(mission1):
    s = build_structure(mission1)
    task = s.tasks["TB-B1.1"]
    alternative = task.subtasks[0]
    labels = [m.label for m in s.methods_under(alternative)]
    q_full = qaf.assess(s, labels)[task.label].quality
    assert q_full > 0
    assert qaf.assess(s, labels[:-1])[task.label].quality == 0.0     # PD missing
    times = {m: (i, i + 1) for i, m in enumerate(labels)}
    assert qaf.assess(s, labels, times)[task.label].quality == q_full
    swapped = dict(times)
    swapped[labels[1]], swapped[labels[2]] = times[labels[2]], times[labels[1]]
    assert qaf.assess(s, labels, swapped)[task.label].quality == 0.0  # GW before PU


def test_domain_carry_slot_catches_two_bricks_in_hand(mission1):
    s = build_structure(mission1)
    agent = mission1.agents[0].id
    gps = [m for m in s.methods.values()
           if m.agent == agent and m.label.startswith("GP-") and "/e" not in m.label]
    assert len(gps) >= 2
    first, second = gps[0].label, gps[1].label
    pd_first = first.replace("GP-", "PD-", 1)
    assert pd_first in s.methods
    assert slot_resource(agent) in s.resources
    clean = {first: (0, 1), pd_first: (3, 4), second: (4, 5)}
    assert resources.violations(s, clean) == []
    assert resources.violations(s, {first: (0, 1), second: (2, 3), pd_first: (3, 4)})
