"""Quality accumulation: what a chosen set of executed methods is worth to each node.

QAFs (children's qualities q1..qn, in subtask order):
  q_sum_all      sum, but 0 unless every child has quality > 0 (AND)
  q_seq_sum_all  as q_sum_all, and 0 if the children ran out of order
  q_seq_sum      sum, 0 if the children ran out of order
  q_sum          sum (any subset counts)
  q_min          the smallest
  q_max          the best (XOR: one alternative is enough)
"In order" is what the enables chain of `model.sequence_relations` demands: a child runs
only after the previous one finished with quality > 0 (no skipping), and, when times are
given, starts no earlier than the previous one ended.  A task with `qaf_local` (complex
redundancy) is assessed by its global `qaf`.

Duration: with times, last end − first start of the executed subtree; without, the sum of
the children's durations, except q_max which takes its chosen (best) child's.  Cost: the
sum over every executed method below, chosen or not.  Methods are worth their expected
outcome.  `assess` ignores relations; `enabled`, `disabled` and `violations` read the
enables/disables ones.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from planner.taems.model import SEQUENTIAL_QAFS, Structure

EPS = 1e-9  # tolerance when comparing times

Times = Mapping[str, tuple[float, float]]  # method label -> (start, end)


@dataclass(frozen=True)
class Assessment:
    quality: float = 0.0
    duration: float = 0.0
    cost: float = 0.0
    start: float | None = None  # with times, for a node whose subtree ran
    end: float | None = None
    ran: bool = False           # some method of the subtree was executed


NOTHING = Assessment()


def accumulate(qaf: str, qualities: list[float]) -> float:
    """A QAF applied to the children's qualities (order is checked by `assess`)."""
    if qaf in ("q_sum_all", "q_seq_sum_all"):
        return sum(qualities) if all(q > 0 for q in qualities) else 0.0
    if qaf in ("q_sum", "q_seq_sum"):
        return sum(qualities, 0.0)
    if qaf == "q_max":
        return max(qualities, default=0.0)
    if qaf == "q_min":
        return min(qualities, default=0.0)
    raise ValueError(f"unknown qaf {qaf!r}")


def in_order(children: list[Assessment], timed: bool) -> bool:
    """Did the children that ran run one after the other, in their listed order?"""
    previous: Assessment | None = None
    for child in children:
        if child.ran:
            if previous is not None and not (previous.ran and previous.quality > 0):
                return False
            if timed and previous is not None and child.start < previous.end - EPS:
                return False
        previous = child
    return True


def assess(structure: Structure, executed: Iterable[str],
           times: Times | None = None) -> dict[str, Assessment]:
    """The assessment of every task and method when exactly `executed` methods were done.

    `times`, when given, must hold (start, end) for every executed method.
    """
    done = set(executed)
    unknown = sorted(done - set(structure.methods))
    if unknown:
        raise ValueError(f"not methods of the structure: {', '.join(unknown)}")
    if times is not None:
        missing = sorted(m for m in done if m not in times)
        if missing:
            raise ValueError(f"no (start, end) for executed methods: {', '.join(missing)}")
        backwards = sorted(m for m in done if times[m][1] < times[m][0])
        if backwards:
            raise ValueError(f"methods ending before they start: {', '.join(backwards)}")
    out: dict[str, Assessment] = {}
    for m in structure.methods.values():
        if m.label not in done:
            out[m.label] = NOTHING
        elif times is None:
            out[m.label] = Assessment(m.outcome.q, m.outcome.d, m.outcome.c, ran=True)
        else:
            start, end = times[m.label]
            out[m.label] = Assessment(m.outcome.q, end - start, m.outcome.c, start, end, True)

    def visit(label: str) -> Assessment:
        if label in out:
            return out[label]
        task = structure.tasks[label]
        children = [visit(c) for c in task.subtasks]
        quality = accumulate(task.qaf, [c.quality for c in children])
        if task.qaf in SEQUENTIAL_QAFS and not in_order(children, times is not None):
            quality = 0.0
        ran = [c for c in children if c.ran]
        cost = sum((c.cost for c in children), 0.0)
        if times is not None and ran:
            start = min(c.start for c in ran)
            end = max(c.end for c in ran)
            result = Assessment(quality, end - start, cost, start, end, True)
        elif task.qaf == "q_max":
            chosen = max(ran, key=lambda c: c.quality, default=NOTHING)  # first of the best
            result = Assessment(quality, chosen.duration, cost, ran=bool(ran))
        else:
            result = Assessment(quality, sum((c.duration for c in children), 0.0), cost,
                                ran=bool(ran))
        out[label] = result
        return result

    for label in structure.tasks:
        visit(label)
    return out


def quality(structure: Structure, executed: Iterable[str], times: Times | None = None) -> float:
    """The root's quality."""
    return assess(structure, executed, times)[structure.root].quality


def _self_and_ancestors(structure: Structure, label: str) -> set[str]:
    out = set()
    node: str | None = label
    while node is not None:
        out.add(node)
        node = structure.node(node).supertask
    return out


def _planned(structure: Structure, planned: Iterable[str] | None) -> set[str] | None:
    """The nodes with a planned method below them (None: every node counts)."""
    if planned is None:
        return None
    return {n for m in planned for n in _self_and_ancestors(structure, m)}


def enabled(structure: Structure, label: str, finished: Iterable[str],
            planned: Iterable[str] | None = None) -> bool:
    """May `label` start once `finished` methods are done?  Every enables relation into it
    or into one of its ancestors needs a source with quality > 0.  With `planned` (the
    methods of a plan), a source with nothing planned below it (a dropped alternative)
    constrains nothing.  Pass `with_sequences(structure)` to include the order of the
    sequential QAFs."""
    q = assess(structure, finished)
    targets = _self_and_ancestors(structure, label)
    live = _planned(structure, planned)
    return all(q[r.frm].quality > 0 for r in structure.relations
               if r.kind == "enables" and r.to in targets and (live is None or r.frm in live))


def disabled(structure: Structure, label: str, finished: Iterable[str]) -> bool:
    """Would `label` fail if started now?  Yes when a disables relation into it or into one
    of its ancestors has a source that already has quality > 0."""
    q = assess(structure, finished)
    targets = _self_and_ancestors(structure, label)
    return any(q[r.frm].quality > 0 for r in structure.relations
               if r.kind == "disables" and r.to in targets)


def violations(structure: Structure, times: Times) -> list[str]:
    """Executed methods (the keys of `times`) that started while not enabled (a source had
    no quality `delay` seconds before) or while disabled, as readable messages.  Sources
    with no executed method below them (dropped alternatives) constrain nothing."""
    live = _planned(structure, times)
    out = []
    for label, (start, _) in sorted(times.items(), key=lambda kv: (kv[1][0], kv[0])):
        targets = _self_and_ancestors(structure, label)
        for r in structure.relations:
            if r.to not in targets or r.frm not in live or r.kind not in ("enables", "disables"):
                continue
            cutoff = start - r.delay if r.kind == "enables" else start
            before = [m for m, (_, end) in times.items() if end <= cutoff + EPS and m != label]
            has = assess(structure, before)[r.frm].quality > 0
            if r.kind == "enables" and not has:
                out.append(f"{label} started at {start:g} before {r.frm} enabled it ({r.label})")
            elif r.kind == "disables" and has:
                out.append(f"{label} started at {start:g} after {r.frm} disabled it ({r.label})")
    return out
