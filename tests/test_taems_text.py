"""TÆMS structure I/O: classic text and YAML round trips, lenient parsing, located errors."""

from __future__ import annotations

import pytest

from planner.domain import build_structure
from planner.fields import InputError
from planner.taems import text, yaml_io
from planner.taems.model import (Method, Outcome, Relation, Resource, ResourceLink, Structure,
                                 Task, point)

FORMATS = [pytest.param(text, id="text"), pytest.param(yaml_io, id="yaml")]


@pytest.fixture
def wall(mission1) -> Structure:
    return build_structure(mission1)


def every_kind() -> Structure:
    """A small structure using every element kind, every QAF and awkward floats."""
    tasks = {
        "job": Task("job", "q_sum_all", ("T1", "T2", "T3", "idle"), ("a", "b")),
        "T1": Task("T1", "q_seq_sum", ("m1", "m2"), ("a",), "job", qaf_local="q_max"),
        "T2": Task("T2", "q_min", ("T2x", "m3"), (), "job"),
        "T2x": Task("T2x", "q_seq_sum_all", ("m4",), ("b",), "T2"),
        "T3": Task("T3", "q_max", ("m5",), ("a", "b"), "job"),
        "idle": Task("idle", "q_sum", (), (), "job"),
    }
    odd = Outcome(((0.1 + 0.2, 0.25), (1 / 3, 0.75)), ((1e-300, 0.5), (1e22, 0.5)),
                  ((-2.5, 1.0),))
    methods = {
        "m1": Method("m1", "a", "T1", odd),
        "m2": Method("m2", "a", "T1", Outcome(point(2), point(12.5), point(3))),
        "m3": Method("m3", "b", "T2"),
        "m4": Method("m4", "b", "T2x", Outcome(point(1), point(0.123456789012345678), point(0))),
        "m5": Method("m5", "b", "T3", Outcome(point(7), point(5), point(1))),
    }
    relations = (
        Relation("enables", "e1", "m1", "m2", 1.5, ("a",)),
        Relation("disables", "d1", "m3", "m5", 0.0, ("a", "b")),
        Relation("facilitates", "f1", "T1", "T2", 0.0, (), 0.25, -0.1),
        Relation("hinders", "h1", "m5", "m4", 2.0, ("b",), 0.5, 0.75),
        Relation("enables", "e2", "T2x", "m3", 0.0, (), 0.125, 0.0),  # power on an enables
    )
    resources = {
        "slot@a": Resource("slot@a", "consumable", 1.0, 0.0, 1.1, ("a",)),
        "tool": Resource("tool", "non_consumable", 3.0, -1.0, 4.5),
    }
    links = (
        ResourceLink("consumes", "take", "m1", "slot@a", 1.0, ("a",)),
        ResourceLink("produces", "free", "m2", "slot@a", 0.5, ("a",)),
        ResourceLink("limits", "full", "slot@a", "m1", 2.0),
        ResourceLink("limits", "busy", "tool", "T3"),
    )
    return Structure("job", tasks, methods, relations, resources, links)


# ---------------------------------------------------------------------------- round trips

@pytest.mark.parametrize("fmt", FORMATS)
def test_wall_round_trip_is_exact(fmt, wall):
    body = fmt.dumps(wall)
    back = fmt.loads(body)
    assert back == wall
    assert list(back.tasks) == list(wall.tasks)          # order kept, not only contents
    assert list(back.methods) == list(wall.methods)
    assert fmt.dumps(back) == body


@pytest.mark.parametrize("fmt", FORMATS)
def test_every_kind_round_trip_is_exact(fmt):
    s = every_kind()
    back = fmt.loads(fmt.dumps(s))
    assert back == s
    assert back.methods["m1"].outcome.quality[0][0] == 0.1 + 0.2  # repr-exact floats
    assert back.tasks["T1"].qaf_local == "q_max"
    assert back.tasks["idle"].subtasks == ()
    assert [r.kind for r in back.relations] == ["enables", "disables", "facilitates",
                                                "hinders", "enables"]


@pytest.mark.parametrize("fmt", FORMATS)
def test_subjective_view_round_trip(fmt, wall):
    view = wall.subjective("uav1")
    body = fmt.dumps(view)
    assert fmt.loads(body, subjective=True) == view
    with pytest.raises(InputError, match="is not a task or method"):
        fmt.loads(body)  # relations naming other agents' methods are dangling in a full read


def test_text_uses_task_group_for_the_root_only(wall):
    body = text.dumps(wall)
    groups = [line for line in body.splitlines() if line.startswith("(spec_task_group")]
    assert groups == [line for line in body.splitlines() if "(label wall)" in line]
    assert "(spec_method (label GP-B1.3/e1@uav2) (agent uav2) (supertasks TB-B1.3/e1@uav2)" in body
    assert body.count("(spec_enables ") == len(wall.relations)
    assert body.count("(spec_consumable_resource ") == len(wall.resources)


def test_dumps_rejects_labels_the_text_cannot_hold():
    s = every_kind()
    bad = Structure("job", {**s.tasks, "job": Task("job", "q_sum", ("m x",))},
                    {"m x": Method("m x", "a", "job")})
    with pytest.raises(ValueError, match="cannot write label 'm x'"):
        text.dumps(bad)


# ---------------------------------------------------------------------------- lenient reading

CLASSIC = """\
; a hand-written structure: odd layout, comments, unknown fields
% percent comments too
(spec_task_group (label wall) (agent uav1,uav2)   ; trailing comment
     (subtasks TB-B1.2,
               TB-B1.1)
  (qaf q_sum_all) (type homogeneous))
(spec_task_group (label TB-B1.1) (supertasks wall) (subtasks PD-B1.1@uav1)
  (qaf q_max) (qaf_local q_max))
(spec_task (label TB-B1.2) (supertasks wall) (qaf q_seq_sum) (earliest_start_time 0))
(spec_method (label GP-B1.3/e1@uav2) (agent uav2) (supertasks TB-B1.2)
  (outcome (label o1) (density 1.0)
    (quality_distribution 2 0.5
                          4 0.5)     % two outcomes
    (duration_distribution 12.5 1.0)))
(spec_method (label PD-B1.1@uav1) (agent uav1)
 (outcome (quality_distribution 1 1.0) (cost_distribution 3 1.0)))  (spec_method
 (label PU-B1.3/e1@uav2) (agent uav2) (supertasks TB-B1.2))
(spec_enables (label offset:GP-B1.3/e1@uav2>PU-B1.3/e1@uav2) (agent uav2)
  (from GP-B1.3/e1@uav2) (to PU-B1.3/e1@uav2) (delay 2))
(spec_facilitates (label f1) (from TB-B1.2) (to TB-B1.1)
  (quality_power 0.5 0.5 1.5 0.5) (duration_power 0.2))
(spec_consumable_resource (label slot@uav1) (agent uav1) (state 1) (depleted_at 0)
  (overloaded_at 1.1))
(spec_consumes (label take) (from GP-B1.3/e1@uav2) (to slot@uav1) (consumes 1))
(spec_produces (label free) (from PD-B1.1@uav1) (to slot@uav1) (amount 2))
(spec_limits (label full) (from slot@uav1) (to GP-B1.3/e1@uav2) (model per_time_click))
(spec_agent (label uav1))
"""


def test_classic_text_with_odd_layout():
    s = text.loads(CLASSIC)
    assert s.root == "wall"
    wall = s.tasks["wall"]
    assert wall.subtasks == ("TB-B1.2", "TB-B1.1")          # listed order, not file order
    assert wall.agents == ("uav1", "uav2")
    assert s.tasks["TB-B1.1"] == Task("TB-B1.1", "q_max", ("PD-B1.1@uav1",), (), "wall",
                                      "q_max")
    # no (subtasks ...): the children naming it, in file order (two on one line)
    assert s.tasks["TB-B1.2"].subtasks == ("GP-B1.3/e1@uav2", "PU-B1.3/e1@uav2")
    gp = s.methods["GP-B1.3/e1@uav2"]
    assert gp.outcome.quality == ((2.0, 0.5), (4.0, 0.5))
    assert gp.outcome.duration == ((12.5, 1.0),)
    assert gp.outcome.cost == point(0.0)                     # missing: the model's default
    pd = s.methods["PD-B1.1@uav1"]
    assert pd.supertask == "TB-B1.1"                         # from the parent's subtasks
    assert pd.outcome.cost == ((3.0, 1.0),)
    assert s.methods["PU-B1.3/e1@uav2"].outcome == Outcome()
    assert s.relations == (
        Relation("enables", "offset:GP-B1.3/e1@uav2>PU-B1.3/e1@uav2", "GP-B1.3/e1@uav2",
                 "PU-B1.3/e1@uav2", 2.0, ("uav2",)),
        Relation("facilitates", "f1", "TB-B1.2", "TB-B1.1", 0.0, (), 1.0, 0.2))
    assert s.resources == {"slot@uav1": Resource("slot@uav1", "consumable", 1.0, 0.0, 1.1,
                                                  ("uav1",))}
    assert [(k.kind, k.amount) for k in s.resource_links] == [
        ("consumes", 1.0), ("produces", 2.0), ("limits", 1.0)]


def test_classic_text_reads_back_through_dumps():
    s = text.loads(CLASSIC)
    assert text.loads(text.dumps(s)) == s
    assert yaml_io.loads(yaml_io.dumps(s)) == s


# ---------------------------------------------------------------------------- errors

GOOD_ROOT = "(spec_task_group (label w) (subtasks m) (qaf q_sum_all))\n"
GOOD_METHOD = "(spec_method (label m) (agent a) (supertasks w))\n"


@pytest.mark.parametrize("body, line, fragment", [
    ("(spec_task_group (label w)\n  (qaf q_sum_all)\n", 1, "never closed"),
    (GOOD_ROOT + GOOD_METHOD + "\n(label x))\n", 4, "unexpected ')'"),
    (GOOD_ROOT + GOOD_METHOD + "spec_method\n", 3, "outside any element"),
    (GOOD_ROOT + "(spec_method (label m) (agent a) (supertasks w)\n"
     "  (outcome (duration_distribution 1O 1.0)))\n", 3, "'1O' is not a number"),
    (GOOD_ROOT + "(spec_method (label m) (agent a)\n (supertasks w) (outcome\n"
     "  (quality_distribution 1 0.5 2)))\n", 4, "value probability pairs"),
    ("; header\n(spec_task_group (label w) (subtasks m) (qaf q_and))\n" + GOOD_METHOD, 2,
     "unknown qaf 'q_and'"),
    (GOOD_ROOT + "(spec_method (agent a) (supertasks w))\n", 2, "missing (label ...)"),
    ("(spec_task_group (label w) (subtasks m, n) (qaf q_sum_all))\n" + GOOD_METHOD, 1,
     "subtask 'n' is not defined"),
    (GOOD_ROOT + GOOD_METHOD + "(spec_frobnicates (label x))\n", 3, "unknown element"),
    (GOOD_ROOT + GOOD_METHOD + "(spec_task (label v) (qaf q_max))\n", 3, "exactly one root"),
    (GOOD_ROOT + GOOD_METHOD + "(spec_method (label m) (agent a) (supertasks w))\n", 3,
     "already used on line 2"),
    (GOOD_ROOT + GOOD_METHOD + "\n\n(spec_enables (label e) (from m) (to ghost))\n", 5,
     "'ghost' is not a task or method"),
    (GOOD_ROOT + "(spec_method (label m) (agent a, b) (supertasks w))\n", 2,
     "exactly one agent"),
    (GOOD_ROOT + "(spec_method (label m) (agent a) (supertasks w) (agent b))\n", 2,
     "given twice"),
    (GOOD_ROOT + GOOD_METHOD + "(spec_method (label k) (agent a) (supertasks m))\n", 3,
     "supertask 'm' is not a task"),
])
def test_broken_text_names_the_line(body, line, fragment):
    with pytest.raises(InputError) as info:
        text.loads(body)
    problems = info.value.problems
    assert any(p.path == f"line {line}" and fragment in p.message for p in problems), problems


def test_every_broken_element_is_reported():
    body = (GOOD_ROOT + GOOD_METHOD + "(spec_enables (label e) (from m))\n"
            "(spec_consumable_resource (label r) (state x) (depleted_at 0) (overloaded_at 1))\n")
    with pytest.raises(InputError) as info:
        text.loads(body)
    assert [p.path for p in info.value.problems] == ["line 3", "line 4"]
    assert "missing (to ...)" in info.value.problems[0].message


def test_unknown_fields_and_duplicated_unknown_fields_are_ignored():
    body = ("(spec_task_group (label w) (subtasks m) (qaf q_sum_all) (colour red) (colour blue))\n"
            "(spec_method (label m) (agent a) (supertasks w) (mystery (nested 1 2) x))\n")
    s = text.loads(body)
    assert s.tasks["w"].subtasks == ("m",) and s.methods["m"].agent == "a"


def test_yaml_errors_name_the_path(wall):
    import yaml

    data = yaml.safe_load(yaml_io.dumps(wall))
    data["tasks"]["TB-B1.1"]["qaf"] = "q_or"
    data["tasks"]["TB-B1.1"]["colour"] = "red"
    del data["methods"]["GP-B1.1@uav1"]["agent"]
    data["relations"][0]["to"] = "nowhere"
    with pytest.raises(InputError) as info:
        yaml_io.loads(yaml.safe_dump(data, sort_keys=False))
    paths = {p.path: p.message for p in info.value.problems}
    assert "unknown value 'q_or'" in paths["tasks.TB-B1.1.qaf"]
    assert paths["tasks.TB-B1.1.colour"] == "unknown key"
    assert paths["methods.GP-B1.1@uav1.agent"] == "missing required field"
    # reference problems are checked once the fields are sound
    data["tasks"]["TB-B1.1"]["qaf"] = "q_max"
    del data["tasks"]["TB-B1.1"]["colour"]
    data["methods"]["GP-B1.1@uav1"]["agent"] = "uav1"
    with pytest.raises(InputError) as info:
        yaml_io.loads(yaml.safe_dump(data, sort_keys=False))
    assert [(p.path, "'nowhere'" in p.message) for p in info.value.problems] == [
        ("relations[0]", True)]


def test_yaml_syntax_error_names_the_line():
    with pytest.raises(InputError, match="YAML syntax error: line 2"):
        yaml_io.loads("root: w\n  tasks: {}\n")


# ---------------------------------------------------------------------------- CLI

@pytest.mark.parametrize("suffix, fmt", [(".taems", text), (".yaml", yaml_io)])
def test_cli_writes_a_readable_structure(tmp_path, wall, suffix, fmt, capsys):
    from mortar.cli import main
    from tests.conftest import MISSIONS

    from planner.domain import build_structure
    from planner.mission import load_mission

    out = tmp_path / f"x{suffix}"
    path = str(MISSIONS / "paper_mission1.yaml")
    assert main(["taems", path, "--model", "chain", "-o", str(out)]) == 0
    assert fmt.loads(out.read_text(encoding="utf-8")) == wall
    assert f"{len(wall.methods)} methods" in capsys.readouterr().err
    assert main(["taems", path, "-o", str(out)]) == 0          # default: the zone model
    assert fmt.loads(out.read_text(encoding="utf-8")) == build_structure(load_mission(path),
                                                                         "zones")
