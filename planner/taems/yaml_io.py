"""The TÆMS structure as a plain YAML mapping: `dumps(structure)` and `loads(text)`.

    root: wall
    tasks:          {label: {qaf, subtasks, agents, supertask, qaf_local}}
    methods:        {label: {agent, supertask, quality, duration, cost}}  # [[value, prob], ...]
    relations:      [{kind, label, from, to, delay, agents, quality_power, duration_power}]
    resources:      {label: {kind, state, depleted_at, overloaded_at, agents}}
    resource_links: [{kind, label, from, to, amount, agents, hold_before, hold_after}]

Every field is written, so `loads(dumps(s)) == s`; reading reports every problem with its
path (`tasks.TB-B1.1.qaf`) in one `InputError`.
"""

from __future__ import annotations

import yaml

from planner.fields import InputError, Problem, Reader, join, read_vector, type_name
from planner.taems.model import (QAFS, RELATION_KINDS, RESOURCE_KINDS, RESOURCE_LINK_KINDS,
                                 Distribution, Method, Outcome, Relation, Resource, ResourceLink,
                                 Structure, Task)
from planner.taems.text import structure_problems


def dumps(structure: Structure) -> str:
    """The structure as YAML text (every field written, in the structure's order)."""
    s = structure
    data = {
        "root": s.root,
        "tasks": {t.label: {"qaf": t.qaf, "subtasks": list(t.subtasks), "agents": list(t.agents),
                            "supertask": t.supertask, "qaf_local": t.qaf_local}
                  for t in s.tasks.values()},
        "methods": {m.label: {"agent": m.agent, "supertask": m.supertask,
                              "quality": _dist(m.outcome.quality),
                              "duration": _dist(m.outcome.duration),
                              "cost": _dist(m.outcome.cost)}
                    for m in s.methods.values()},
        "relations": [{"kind": r.kind, "label": r.label, "from": r.frm, "to": r.to,
                       "delay": float(r.delay), "agents": list(r.agents),
                       "quality_power": float(r.quality_power),
                       "duration_power": float(r.duration_power)} for r in s.relations],
        "resources": {r.label: {"kind": r.kind, "state": float(r.state),
                                "depleted_at": float(r.depleted_at),
                                "overloaded_at": float(r.overloaded_at), "agents": list(r.agents)}
                      for r in s.resources.values()},
        "resource_links": [{"kind": k.kind, "label": k.label, "from": k.frm, "to": k.to,
                            "amount": float(k.amount), "agents": list(k.agents),
                            **({"hold_before": float(k.before), "hold_after": float(k.after)}
                               if k.kind == "uses" or k.before or k.after else {})}
                           for k in s.resource_links],
    }
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=None, allow_unicode=True,
                          width=100)


def _dist(dist: Distribution) -> list[list[float]]:
    return [[float(v), float(p)] for v, p in dist]


def loads(text: str, *, subjective: bool = False) -> Structure:
    """Read the YAML form; `subjective` as in `planner.taems.text.loads`."""
    problems: list[Problem] = []
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        what = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        raise InputError([Problem("", f"YAML syntax error: {where}{what}")]) from None
    top = Reader(data, "", problems)
    root = top.string("root", required=True)
    tasks = {label: _task(label, r) for label, r in _entries(top, "tasks", problems)}
    methods = {label: _method(label, r, problems) for label, r in _entries(top, "methods",
                                                                          problems)}
    relations = tuple(_relation(r) for r in _records(top, "relations", problems))
    resources = {label: _resource(label, r) for label, r in _entries(top, "resources", problems)}
    links = tuple(_link(r) for r in _records(top, "resource_links", problems))
    top.finish()
    if problems:
        raise InputError(problems)
    structure = Structure(root, tasks, methods, relations, resources, links)
    paths = {**{k: f"resources.{k}" for k in resources}, **{k: f"methods.{k}" for k in methods},
             **{k: f"tasks.{k}" for k in tasks}}
    for i, r in enumerate(relations):
        paths.setdefault(r.label, f"relations[{i}]")
    for i, k in enumerate(links):
        paths.setdefault(k.label, f"resource_links[{i}]")
    problems = [Problem(paths.get(label, ""), message)
                for label, message in structure_problems(structure, subjective=subjective)]
    if problems:
        raise InputError(problems)
    return structure


def _entries(top: Reader, key: str, problems: list[Problem]) -> list[tuple[str, Reader]]:
    """The (label, reader) pairs of a mapping keyed by label."""
    value = top.raw(key, {})
    if value is None:
        return []
    if not isinstance(value, dict):
        top.error(key, f"expected a mapping of labels, got {type_name(value)}")
        return []
    out = []
    for label, body in value.items():
        if not isinstance(label, str):
            top.error(key, f"label {label!r} is not a string")
            continue
        out.append((label, Reader(body, join(key, label), problems)))
    return out


def _records(top: Reader, key: str, problems: list[Problem]) -> list[Reader]:
    return [Reader(item, join(key, i), problems) for i, item in enumerate(top.items(key))]


def _strings(r: Reader, key: str) -> tuple[str, ...]:
    values = r.items(key)
    if not all(isinstance(v, str) for v in values):
        r.error(key, "expected a list of labels")
        return ()
    return tuple(values)


def _optional(r: Reader, key: str, choices: tuple[str, ...] | None = None) -> str | None:
    if r.raw(key) is None:
        return None
    return r.string(key, choices=choices)


def _task(label: str, r: Reader) -> Task:
    task = Task(label, r.string("qaf", required=True, choices=QAFS), _strings(r, "subtasks"),
                _strings(r, "agents"), _optional(r, "supertask"),
                _optional(r, "qaf_local", QAFS))
    r.finish()
    return task


def _distribution(r: Reader, key: str, problems: list[Problem]) -> Distribution:
    pairs = []
    for i, item in enumerate(r.items(key, required=True)):
        pair = read_vector(item, 2, join(join(r.path, key), i), problems)
        if pair:
            pairs.append(pair)
    return tuple(pairs)


def _method(label: str, r: Reader, problems: list[Problem]) -> Method:
    method = Method(label, r.string("agent", required=True), r.string("supertask", required=True),
                    Outcome(_distribution(r, "quality", problems),
                            _distribution(r, "duration", problems),
                            _distribution(r, "cost", problems)))
    r.finish()
    return method


def _relation(r: Reader) -> Relation:
    rel = Relation(r.string("kind", required=True, choices=RELATION_KINDS),
                   r.string("label", required=True), r.string("from", required=True),
                   r.string("to", required=True), r.number("delay", 0.0), _strings(r, "agents"),
                   r.number("quality_power", 0.0), r.number("duration_power", 0.0))
    r.finish()
    return rel


def _resource(label: str, r: Reader) -> Resource:
    res = Resource(label, r.string("kind", required=True, choices=RESOURCE_KINDS),
                   r.number("state", required=True), r.number("depleted_at", required=True),
                   r.number("overloaded_at", required=True), _strings(r, "agents"))
    r.finish()
    return res


def _link(r: Reader) -> ResourceLink:
    link = ResourceLink(r.string("kind", required=True, choices=RESOURCE_LINK_KINDS),
                        r.string("label", required=True), r.string("from", required=True),
                        r.string("to", required=True), r.number("amount", 1.0),
                        _strings(r, "agents"), r.number("hold_before", 0.0),
                        r.number("hold_after", 0.0))
    r.finish()
    return link
