"""GPGP messages are plain data: every type survives JSON, and the trace logs every message."""

from __future__ import annotations

import json

import pytest

from planner.gpgp.messages import (MESSAGE_TYPES, Assessment, Commitment, Commitments,
                                   Decision, Decisions, Hello, Message, Move, OptionAssessment,
                                   Proposal, Rating, Ready, Relation, ScheduledTask, Schedules,
                                   TaskAssessment, TradeProposals)
from planner.gpgp.trace import format_line, write_log
from planner.gpgp.transport import InProcessTransport, TransportError
from planner.problem import derive_problem
from planner.solvers import SolveOptions, solve

OPTION = OptionAssessment(("uav1", "uav2"), (12.5, 10.0, 12.5, 10.0), 10.0, 135.25,
                          ((12.5, 10.0, 12.5, 10.0), (12.0, 10.0, 12.0, 10.0)), (67.0, 68.25))
TASK = TaskAssessment("B1.3", 2, "orange", (OPTION,),
                      (Relation("B1.2", "PU", "B1.3", "GP", 0.0, "offset"),
                       Relation("B1.2", "PD", "B1.3", "GP", 1.5, "isolate")))

SAMPLES: list[Message] = [
    Hello("uav1", "uav", 1),
    Assessment("uav2", (TASK, TaskAssessment("B1.1", 0, "red", (), ()))),
    Decisions("uav1", "complex", (Decision("B1.3", ("uav1", "uav2"),
                                           (Rating(("uav1",), 0, 1.0, 1.0, 0.0, 0.7),
                                            Rating(("uav2",), 1, 0.5, 0.25, 1.0, 0.475))),)),
    Decisions("uav1", "simple", (Decision("B1.1", ("ugv1",)),)),
    TradeProposals("ugv1", 3, (Proposal("swap", (Move("B1.1", ("uav1",)),
                                                 Move("B1.2", ("uav2",))), 0.0125),
                               Proposal("market", (), 1e-7)), 12345),
    Commitments("uav2", 4, True, (Commitment("B1.2", "PU", 61.25),),
                (Ready("B1.3", "uav2", 80.0),)),
    Commitments("uav2", 5, False),
    Schedules("uav1", "final", (ScheduledTask("B1.3", ("uav1", "uav2"), (80.0, 92.5, 102.5, 115.0)),)),
]


def test_samples_cover_every_message_type():
    assert {type(m).__name__ for m in SAMPLES} == set(MESSAGE_TYPES)


@pytest.mark.parametrize("message", SAMPLES, ids=lambda m: type(m).__name__)
def test_json_round_trip(message):
    wire = json.dumps(message.to_dict())
    back = Message.from_dict(json.loads(wire))
    assert back == message
    assert type(back) is type(message)
    assert back.to_dict() == message.to_dict()


def test_unknown_message_type_is_refused():
    with pytest.raises(ValueError, match="unknown message type"):
        Message.from_dict({"type": "Gossip", "sender": "uav1"})


def test_transport_refuses_unknown_recipient():
    t = InProcessTransport()
    t.register("uav1", lambda m: None)
    with pytest.raises(TransportError, match="unknown agent ghost"):
        t.send(Hello("uav1", "uav", 1), "ghost")


def test_trace_records_every_message(mission1):
    p = derive_problem(mission1)
    result = solve(p, "gpgp", SolveOptions(trace=True))
    trace = result.trace
    assert trace is not None
    assert len(trace) == result.info["messages"] > 0
    assert [e["seq"] for e in trace] == list(range(1, len(trace) + 1))
    team = sorted(a.id for a in p.agents)
    for e in trace:
        # every logged message is the whole message: it rebuilds exactly
        msg = Message.from_dict({"type": e["type"], "sender": e["sender"], **e["payload"]})
        assert msg.phase == e["phase"]
        assert sorted(e["recipients"] + [e["sender"]]) == team      # broadcasts to the team
        assert format_line(e)
    kinds = {e["type"] for e in trace}
    assert kinds == set(MESSAGE_TYPES)                              # mortar: every phase ran
    hellos = [e for e in trace if e["type"] == "Hello"]
    assert len(hellos) == len(team) and trace[:len(team)] == hellos  # discovery comes first
    assert trace[-1]["type"] == "Schedules"


def test_wire_mode_gives_the_same_plan(mission1):
    """Messages pushed through JSON on every hop: the same conversation and the same plan."""
    p = derive_problem(mission1)
    plain = solve(p, "gpgp", SolveOptions(trace=True))
    wired = solve(p, "gpgp", SolveOptions(trace=True, params={"wire": True}))
    assert wired.schedule == plain.schedule
    assert wired.trace == plain.trace


def test_no_trace_unless_asked(mission1):
    assert solve(derive_problem(mission1), "gpgp", SolveOptions()).trace is None


def test_cli_trace_lines_and_file(tmp_path, capsys):
    from conftest import MISSIONS
    from mortar.cli import main

    mission = str(MISSIONS / "paper_mission1.yaml")
    assert main(["plan", mission, "--solver", "gpgp", "--trace"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert any("Hello" in line and "discovery" in line for line in out)
    assert any("Commitments" in line and "settled" in line for line in out)
    log = tmp_path / "log.jsonl"
    assert main(["plan", "--trace", mission, "--trace-file", str(log)]) == 0
    assert "Hello" in capsys.readouterr().out
    lines = log.read_text().splitlines()
    assert lines and all(json.loads(x)["type"] in MESSAGE_TYPES for x in lines)
    write_log([json.loads(x) for x in lines], tmp_path / "log.json")
    assert len(json.loads((tmp_path / "log.json").read_text())) == len(lines)
