"""Classic TÆMS text (S-expressions): `dumps(structure)` and `loads(text)`.

Writing uses one layout (one element a line, `spec_task_group` for the root, floats by
`repr` so that `loads(dumps(s)) == s`).  Reading is lenient: any line layout, comments from
`;` or `%` to the end of a line, commas or blanks between values, unknown fields ignored,
`spec_task` and `spec_task_group` alike, subtasks/supertasks given on either side.  Every
problem is reported as `InputError([Problem("line N", ...)])`.

Conflict zones (the zone model) are written as `spec_non_consumable_resource`s (state 1,
overloaded at 1: one holder) and the PU/PD methods that hold them as `spec_uses` links
with `(hold_before s)` and `(hold_after s)`, mortar's extension of the classic format.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from planner.fields import InputError, Problem
from planner.taems.model import (QAFS, RELATION_KINDS, RESOURCE_KINDS, RESOURCE_LINK_KINDS,
                                 Distribution, Method, Outcome, Relation, Resource, ResourceLink,
                                 Structure, Task, expected)

_ATOM = re.compile(r"[^\s(),;%]+")
_TOKEN = re.compile(r"[()]|[^\s(),;%]+")
_TASK_HEADS = ("spec_task", "spec_task_group")
_RESOURCE_HEADS = {f"spec_{k}_resource": k for k in RESOURCE_KINDS}
_SKIPPED_HEADS = ("spec_agent", "spec_excludes", "spec_commitment")  # classic, not modelled
_DISTRIBUTIONS = (("quality", "quality_distribution"), ("duration", "duration_distribution"),
                  ("cost", "cost_distribution"))


# ---------------------------------------------------------------------------- writing

def dumps(structure: Structure) -> str:
    """The structure as classic TÆMS text; raises ValueError on labels it cannot write."""
    s = structure
    lines = ["; TÆMS task structure (classic text format), written by mortar",
             f"; {len(s.tasks)} tasks, {len(s.methods)} methods, {len(s.relations)} relations, "
             f"{len(s.resources)} resources, {len(s.resource_links)} resource links", ""]
    for t in s.tasks.values():
        head = "spec_task_group" if t.label == s.root else "spec_task"
        parts = [_field("label", _label(t.label))]
        if t.agents:
            parts.append(_field("agent", _labels(t.agents)))
        if t.supertask is not None:
            parts.append(_field("supertasks", _label(t.supertask)))
        if t.subtasks:
            parts.append(_field("subtasks", _labels(t.subtasks)))
        parts.append(_field("qaf", _label(t.qaf)))
        if t.qaf_local is not None:
            parts.append(_field("qaf_local", _label(t.qaf_local)))
        lines.append(_element(head, parts))
    lines.append("")
    for m in s.methods.values():
        o = m.outcome
        outcome = " ".join(_field(name, _dist(getattr(o, attr))) for attr, name in _DISTRIBUTIONS)
        lines.append(_element("spec_method", [
            _field("label", _label(m.label)), _field("agent", _label(m.agent)),
            _field("supertasks", _label(m.supertask)), f"(outcome {outcome})"]))
    if s.relations:
        lines.append("")
    for r in s.relations:
        parts = _common(r.label, r.agents) + [_field("from", _label(r.frm)),
                                               _field("to", _label(r.to)),
                                               _field("delay", _num(r.delay))]
        if r.kind in ("facilitates", "hinders") or r.quality_power or r.duration_power:
            parts += [_field("quality_power", _dist(((r.quality_power, 1.0),))),
                      _field("duration_power", _dist(((r.duration_power, 1.0),)))]
        lines.append(_element(f"spec_{_kind(r.kind, RELATION_KINDS)}", parts))
    if s.resources:
        lines.append("")
    for res in s.resources.values():
        parts = _common(res.label, res.agents) + [
            _field("state", _num(res.state)), _field("depleted_at", _num(res.depleted_at)),
            _field("overloaded_at", _num(res.overloaded_at))]
        lines.append(_element(f"spec_{_kind(res.kind, RESOURCE_KINDS)}_resource", parts))
    if s.resource_links:
        lines.append("")
    for k in s.resource_links:
        kind = _kind(k.kind, RESOURCE_LINK_KINDS)
        parts = _common(k.label, k.agents) + [_field("from", _label(k.frm)),
                                               _field("to", _label(k.to)),
                                               _field(kind, _num(k.amount))]
        if kind == "uses" or k.before or k.after:
            parts += [_field("hold_before", _num(k.before)), _field("hold_after", _num(k.after))]
        lines.append(_element(f"spec_{kind}", parts))
    return "\n".join(lines) + "\n"


def _element(head: str, parts: list[str]) -> str:
    return f"({head} {' '.join(parts)})"


def _field(name: str, value: str) -> str:
    return f"({name} {value})"


def _common(label: str, agents: tuple[str, ...]) -> list[str]:
    parts = [_field("label", _label(label))]
    if agents:
        parts.append(_field("agent", _labels(agents)))
    return parts


def _label(label: str) -> str:
    if not isinstance(label, str) or not _ATOM.fullmatch(label):
        raise ValueError(f"cannot write label {label!r} in TÆMS text (no blanks, parentheses, "
                         "commas, ';' or '%')")
    return label


def _labels(labels: tuple[str, ...]) -> str:
    return ", ".join(_label(x) for x in labels)


def _kind(kind: str, kinds: tuple[str, ...]) -> str:
    if kind not in kinds:
        raise ValueError(f"unknown kind {kind!r} (expected one of: {', '.join(kinds)})")
    return kind


def _num(value: float) -> str:
    return repr(float(value))


def _dist(dist: Distribution) -> str:
    return " ".join(f"{_num(v)} {_num(p)}" for v, p in dist)


# ---------------------------------------------------------------------------- reading

@dataclass
class _List:
    """A parenthesised list of atoms (str) and lists, with the line of its '('."""

    line: int
    items: list


class _Fail(Exception):
    def __init__(self, line: int, message: str):
        super().__init__(message)
        self.line = line
        self.message = message


def loads(text: str, *, subjective: bool = False) -> Structure:
    """Parse classic TÆMS text; raises InputError naming the line of every problem.

    `subjective`: the text is one agent's view (`Structure.subjective`), whose relations may
    name other agents' nodes; otherwise every relation end must be defined.
    """
    try:
        elements = _parse(text)
    except _Fail as exc:
        raise InputError([Problem(f"line {exc.line}", exc.message)]) from None
    return _Builder(subjective).build(elements)


def _parse(text: str) -> list[_List]:
    top: list[_List] = []
    stack: list[_List] = []
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw
        for mark in ";%":
            line = line.split(mark, 1)[0]
        for match in _TOKEN.finditer(line):
            token = match.group()
            if token == "(":
                stack.append(_List(number, []))
            elif token == ")":
                if not stack:
                    raise _Fail(number, "unexpected ')' with no '(' open")
                done = stack.pop()
                (stack[-1].items if stack else top).append(done)
            elif stack:
                stack[-1].items.append(token)
            else:
                raise _Fail(number, f"unexpected '{token}' outside any element")
    if stack:
        raise _Fail(stack[-1].line, "'(' is never closed")
    return top


class _Fields:
    """The fields of one element, by name (unknown ones are kept but never asked for)."""

    def __init__(self, element: _List, owner: str | None = None):
        self.line = element.line
        self.head = element.items[0] if element.items else ""
        self.label = ""
        self.owner = owner
        if not isinstance(self.head, str):
            raise _Fail(element.line, "an element must start with its kind (e.g. spec_method)")
        self.fields: dict[str, _List] = {}
        self.twice: set[str] = set()  # an error only if the field is asked for
        for item in element.items[1:]:
            if isinstance(item, str):
                raise _Fail(element.line, f"{self.head}: unexpected '{item}' (expected a "
                                          "field such as (label ...))")
            if not item.items or not isinstance(item.items[0], str):
                raise _Fail(item.line, f"{self.head}: a field must start with its name")
            name = item.items[0]
            if name in self.fields:
                self.twice.add(name)
            self.fields.setdefault(name, item)
        self.label = self.one("label") if owner is None else owner

    def where(self) -> str:
        if self.owner is not None:
            return f"{self.owner}: ({self.head} ...)"
        return f"{self.head} {self.label}" if self.label else self.head

    def has(self, name: str) -> bool:
        return name in self.fields

    def line_of(self, name: str) -> int:
        return self.fields[name].line if name in self.fields else self.line

    def _values(self, name: str) -> list:
        if name not in self.fields:
            raise _Fail(self.line, f"{self.where()}: missing ({name} ...)")
        if name in self.twice:
            raise _Fail(self.line_of(name), f"{self.where()}: ({name} ...) given twice")
        return self.fields[name].items[1:]

    def atoms(self, name: str, default: tuple[str, ...] | None = None) -> tuple[str, ...]:
        if default is not None and name not in self.fields:
            return default
        values = self._values(name)
        if not all(isinstance(v, str) for v in values):
            raise _Fail(self.line_of(name), f"{self.where()}: ({name} ...) takes plain values")
        return tuple(values)

    def one(self, name: str) -> str:
        values = self.atoms(name)
        if len(values) != 1:
            raise _Fail(self.line_of(name), f"{self.where()}: ({name} ...) takes exactly one "
                                            f"value, got {len(values)}")
        return values[0]

    def optional(self, name: str) -> str | None:
        return self.one(name) if name in self.fields else None

    def distribution(self, name: str) -> Distribution:
        values = self.atoms(name)
        line = self.line_of(name)
        numbers = [_number(v, line, f"{self.where()}: ({name} ...)") for v in values]
        if len(numbers) == 1:
            return ((numbers[0], 1.0),)
        if not numbers or len(numbers) % 2:
            raise _Fail(line, f"{self.where()}: ({name} ...) needs value probability pairs "
                              f"or one number, got {len(numbers)} numbers")
        return tuple(zip(numbers[::2], numbers[1::2]))

    def number(self, name: str, default: float | None = None) -> float:
        """One number, or the expected value of value/probability pairs."""
        if default is not None and name not in self.fields:
            return default
        return expected(self.distribution(name))


def _number(token: str, line: int, where: str) -> float:
    try:
        value = float(token)
    except ValueError:
        raise _Fail(line, f"{where}: '{token}' is not a number") from None
    if math.isnan(value):
        raise _Fail(line, f"{where}: 'nan' is not a usable number")
    return value


@dataclass
class _Node:
    label: str
    line: int
    supertask: str | None
    subtasks: tuple[str, ...] | None  # None: not given, derived from the children
    fields: _Fields
    outcome: Outcome | None = None    # methods only


class _Builder:
    def __init__(self, subjective: bool) -> None:
        self.subjective = subjective
        self.nodes: list[_Node] = []  # tasks and methods in file order
        self.tasks: dict[str, _Node] = {}
        self.methods: dict[str, _Node] = {}
        self.relations: list[tuple[Relation, int]] = []
        self.resources: dict[str, tuple[Resource, int]] = {}
        self.links: list[tuple[ResourceLink, int]] = []
        self.lines: dict[str, int] = {}      # tasks, methods, resources: what from/to name
        self.rel_lines: dict[str, int] = {}  # relations and resource links
        self.problems: list[Problem] = []

    def fail(self, line: int, message: str) -> None:
        self.problems.append(Problem(f"line {line}", message))

    def build(self, elements: list[_List]) -> Structure:
        for element in elements:
            try:
                self.element(element)
            except _Fail as exc:
                self.fail(exc.line, exc.message)
        structure = None
        if not self.problems:
            try:
                structure = self.assemble()
            except _Fail as exc:
                self.fail(exc.line, exc.message)
        if not self.problems and structure is not None:
            for label, message in structure_problems(structure, subjective=self.subjective):
                self.fail(self.lines.get(label, self.rel_lines.get(label, 1)), message)
        if self.problems:
            raise InputError(self.problems)
        assert structure is not None
        return structure

    def claim(self, label: str, line: int, relation: bool = False) -> None:
        lines = self.rel_lines if relation else self.lines
        if label in lines:
            raise _Fail(line, f"label '{label}' already used on line {lines[label]}")
        lines[label] = line

    def element(self, element: _List) -> None:
        if element.items and element.items[0] in _SKIPPED_HEADS:
            return
        f = _Fields(element)
        head = f.head
        if head in _TASK_HEADS or head == "spec_method":
            supers = f.atoms("supertasks", ())
            if len(supers) > 1:
                raise _Fail(f.line_of("supertasks"), f"{f.where()}: several supertasks are "
                                                     "not supported (a tree is needed)")
            node = _Node(f.label, f.line, supers[0] if supers else None,
                         f.atoms("subtasks") if f.has("subtasks") else None, f)
            if head == "spec_method":
                if node.subtasks:
                    raise _Fail(f.line_of("subtasks"), f"{f.where()}: a method has no subtasks")
                node.outcome = self.outcome(f)
                self.claim(f.label, f.line)
                self.methods[f.label] = node
            else:
                for name in ("qaf", "qaf_local"):
                    value = f.optional(name) if name == "qaf_local" else f.one(name)
                    if value is not None and value not in QAFS:
                        raise _Fail(f.line_of(name), f"{f.where()}: unknown {name} '{value}' "
                                                     f"(expected one of: {', '.join(QAFS)})")
                self.claim(f.label, f.line)
                self.tasks[f.label] = node
            self.nodes.append(node)
        elif head.startswith("spec_") and head[5:] in RELATION_KINDS:
            r = Relation(head[5:], f.label, f.one("from"), f.one("to"), f.number("delay", 0.0),
                         f.atoms("agent", ()), f.number("quality_power", 0.0),
                         f.number("duration_power", 0.0))
            self.claim(f.label, f.line, relation=True)
            self.relations.append((r, f.line))
        elif head in _RESOURCE_HEADS:
            res = Resource(f.label, _RESOURCE_HEADS[head], f.number("state"),
                           f.number("depleted_at"), f.number("overloaded_at"),
                           f.atoms("agent", ()))
            self.claim(f.label, f.line)
            self.resources[f.label] = (res, f.line)
        elif head.startswith("spec_") and head[5:] in RESOURCE_LINK_KINDS:
            kind = head[5:]
            given = [n for n in ("amount",) + RESOURCE_LINK_KINDS if f.has(n)]
            if len(given) > 1:
                raise _Fail(f.line, f"{f.where()}: give the amount once, got "
                                    f"{', '.join(given)}")
            amount = f.number(given[0]) if given else 1.0
            link = ResourceLink(kind, f.label, f.one("from"), f.one("to"), amount,
                                f.atoms("agent", ()), f.number("hold_before", 0.0),
                                f.number("hold_after", 0.0))
            self.claim(f.label, f.line, relation=True)
            self.links.append((link, f.line))
        else:
            raise _Fail(f.line, f"unknown element '{head}'")

    @staticmethod
    def outcome(f: _Fields) -> Outcome:
        """The method's (outcome ...); missing distributions keep the model's defaults."""
        if not f.has("outcome"):
            return Outcome()
        inner = _Fields(f.fields["outcome"], owner=f"spec_method {f.label}")
        return Outcome(**{attr: inner.distribution(name) for attr, name in _DISTRIBUTIONS
                          if inner.has(name)})

    def assemble(self) -> Structure | None:
        """Join the elements into a tree: a parent's (subtasks ...) gives the order, a
        child's (supertasks ...) alone is enough (children then keep their file order)."""
        parent: dict[str, str] = {}
        for node in self.nodes:
            if node.supertask is None:
                continue
            if node.supertask not in self.tasks:
                self.fail(node.line, f"'{node.label}': supertask '{node.supertask}' is not a "
                                     "task")
            else:
                parent[node.label] = node.supertask
        subtasks: dict[str, tuple[str, ...]] = {}
        for node in self.tasks.values():
            if node.subtasks is None:
                continue
            for sub in node.subtasks:
                if sub not in self.tasks and sub not in self.methods:
                    self.fail(node.line, f"task '{node.label}': subtask '{sub}' is not defined")
                elif parent.setdefault(sub, node.label) != node.label:
                    self.fail(node.line, f"task '{node.label}' lists '{sub}', whose supertask "
                                         f"is '{parent[sub]}'")
            if len(set(node.subtasks)) != len(node.subtasks):
                self.fail(node.line, f"task '{node.label}' lists a subtask twice")
            subtasks[node.label] = node.subtasks
        derived: dict[str, tuple[str, ...]] = {}
        for node in self.nodes:
            up = parent.get(node.label)
            if up is None:
                continue
            if self.tasks[up].subtasks is None:
                derived[up] = derived.get(up, ()) + (node.label,)
            elif node.label not in subtasks[up]:
                self.fail(node.line, f"'{node.label}' names supertask '{up}', which does not "
                                     "list it in its subtasks")
        for node in self.methods.values():
            if node.label not in parent:
                self.fail(node.line, f"method '{node.label}' belongs to no task")
            agents = node.fields.atoms("agent")
            if len(agents) != 1:
                self.fail(node.fields.line_of("agent"), f"method '{node.label}': needs exactly "
                                                        f"one agent, got {len(agents)}")
        roots = [n for n in self.tasks.values() if n.label not in parent]
        if len(roots) != 1:
            names = ", ".join(f"'{n.label}'" for n in roots) or "none"
            self.fail(roots[1].line if roots else 1,
                      f"expected exactly one root task (a task with no supertask), got {names}")
        if self.problems:
            return None
        tasks = {n.label: Task(n.label, n.fields.one("qaf"),
                               subtasks.get(n.label, derived.get(n.label, ())),
                               n.fields.atoms("agent", ()), parent.get(n.label),
                               n.fields.optional("qaf_local"))
                 for n in self.tasks.values()}
        methods = {n.label: Method(n.label, n.fields.one("agent"), parent[n.label],
                                   n.outcome or Outcome())
                   for n in self.methods.values()}
        return Structure(roots[0].label, tasks, methods,
                         tuple(r for r, _ in self.relations),
                         {k: v for k, (v, _) in self.resources.items()},
                         tuple(k for k, _ in self.links))


# ---------------------------------------------------------------------------- checking

def structure_problems(structure: Structure, *,
                       subjective: bool = False) -> list[tuple[str, str]]:
    """Inconsistencies of a structure as (label, message) pairs; empty when it is sound.

    Checks the QAF names, the tree (one root, parents and children agreeing, every node
    reachable from the root), and that relations and resource links join existing nodes
    and resources (in a `subjective` view one end may be another agent's node).
    """
    s = structure
    out: list[tuple[str, str]] = []
    if s.root not in s.tasks:
        return [(s.root, f"root '{s.root}' is not a task")]
    for label in sorted(set(s.tasks) & set(s.methods)):
        out.append((label, f"'{label}' is both a task and a method"))
    for label in sorted((set(s.tasks) | set(s.methods)) & set(s.resources)):
        out.append((label, f"'{label}' is both a resource and a task or method"))
    seen_labels: set[str] = set()
    for r in [*s.relations, *s.resource_links]:
        if r.label in seen_labels:
            out.append((r.label, f"relation label '{r.label}' is used twice"))
        seen_labels.add(r.label)
    for t in s.tasks.values():
        if t.qaf not in QAFS:
            out.append((t.label, f"task '{t.label}': unknown qaf '{t.qaf}'"))
        if t.qaf_local is not None and t.qaf_local not in QAFS:
            out.append((t.label, f"task '{t.label}': unknown qaf_local '{t.qaf_local}'"))
        if (t.supertask is None) != (t.label == s.root):
            out.append((t.label, f"task '{t.label}': only the root '{s.root}' has no supertask"))
        for sub in t.subtasks:
            if sub not in s.tasks and sub not in s.methods:
                out.append((t.label, f"task '{t.label}': subtask '{sub}' is not defined"))
            elif s.node(sub).supertask != t.label:
                out.append((t.label, f"task '{t.label}' lists '{sub}', whose supertask is "
                                     f"'{s.node(sub).supertask}'"))
    for n in [*s.tasks.values(), *s.methods.values()]:
        up = n.supertask
        if up is not None and (up not in s.tasks or n.label not in s.tasks[up].subtasks):
            out.append((n.label, f"'{n.label}': supertask '{up}' does not list it"))
    if out:
        return out
    seen: set[str] = set()
    todo = [s.root]
    while todo:
        label = todo.pop()
        if label not in seen:
            seen.add(label)
            todo.extend(s.children(label))
    for label in [*s.tasks, *s.methods]:
        if label not in seen:
            out.append((label, f"'{label}' is not reachable from the root '{s.root}'"))
    nodes = set(s.tasks) | set(s.methods)
    for r in s.relations:
        if r.kind not in RELATION_KINDS:
            out.append((r.label, f"relation '{r.label}': unknown kind '{r.kind}'"))
        ends = [e for e in (r.frm, r.to) if e not in nodes]
        if len(ends) == 2 or (ends and not subjective):
            out.extend((r.label, f"{r.kind} '{r.label}': '{e}' is not a task or method")
                       for e in ends)
    for res in s.resources.values():
        if res.kind not in RESOURCE_KINDS:
            out.append((res.label, f"resource '{res.label}': unknown kind '{res.kind}'"))
    for k in s.resource_links:
        if k.kind not in RESOURCE_LINK_KINDS:
            out.append((k.label, f"resource link '{k.label}': unknown kind '{k.kind}'"))
            continue
        node, res = (k.to, k.frm) if k.kind == "limits" else (k.frm, k.to)
        if node not in nodes and not subjective:
            out.append((k.label, f"{k.kind} '{k.label}': '{node}' is not a task or method"))
        if res not in s.resources:
            out.append((k.label, f"{k.kind} '{k.label}': '{res}' is not a resource"))
    return out
