"""The TÆMS task structure: tasks, methods, interrelationships and virtual resources.

Values only; reading and writing files lives in `planner.taems.text` (classic TÆMS
S-expressions) and `planner.taems.yaml_io`; quality accumulation in `planner.taems.qaf`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

QAFS = ("q_sum_all", "q_max", "q_seq_sum_all", "q_sum", "q_min", "q_seq_sum")
SEQUENTIAL_QAFS = ("q_seq_sum_all", "q_seq_sum")
RELATION_KINDS = ("enables", "disables", "facilitates", "hinders")
RESOURCE_KINDS = ("consumable", "non_consumable")
RESOURCE_LINK_KINDS = ("consumes", "produces", "limits", "uses")

Distribution = tuple[tuple[float, float], ...]  # (value, probability) pairs


def point(value: float) -> Distribution:
    """A distribution with a single certain value."""
    return ((float(value), 1.0),)


def expected(dist: Distribution) -> float:
    return sum(v * p for v, p in dist)


@dataclass(frozen=True)
class Outcome:
    quality: Distribution = point(0.0)
    duration: Distribution = point(0.0)
    cost: Distribution = point(0.0)

    @property
    def q(self) -> float:
        return expected(self.quality)

    @property
    def d(self) -> float:
        return expected(self.duration)

    @property
    def c(self) -> float:
        return expected(self.cost)


@dataclass(frozen=True)
class Method:
    """An executable leaf: one agent's action with its outcome."""

    label: str
    agent: str
    supertask: str
    outcome: Outcome = Outcome()


@dataclass(frozen=True)
class Task:
    """An inner node whose quality accumulates from its subtasks by `qaf`.

    `qaf_local`, when set, marks complex redundancy: globally the task needs its subtasks
    by `qaf`, locally each agent schedules them by `qaf_local` (q_max: only one of them).
    """

    label: str
    qaf: str
    subtasks: tuple[str, ...]
    agents: tuple[str, ...] = ()
    supertask: str | None = None
    qaf_local: str | None = None


@dataclass(frozen=True)
class Relation:
    """A non-local effect between two nodes: `to` may start only after `frm` (enables) etc."""

    kind: str
    label: str
    frm: str
    to: str
    delay: float = 0.0
    agents: tuple[str, ...] = ()
    quality_power: float = 0.0    # facilitates / hinders
    duration_power: float = 0.0


@dataclass(frozen=True)
class Resource:
    label: str
    kind: str
    state: float
    depleted_at: float
    overloaded_at: float
    agents: tuple[str, ...] = ()


@dataclass(frozen=True)
class ResourceLink:
    """consumes/produces: a method changes a resource; limits: a resource limits methods;
    uses: a method holds `amount` of a non-consumable resource from `before` s before it
    starts until `after` s after it ends (a conflict zone: one holder at a time)."""

    kind: str
    label: str
    frm: str
    to: str
    amount: float = 1.0
    agents: tuple[str, ...] = ()
    before: float = 0.0
    after: float = 0.0


@dataclass(frozen=True)
class Structure:
    root: str
    tasks: dict[str, Task]
    methods: dict[str, Method]
    relations: tuple[Relation, ...] = ()
    resources: dict[str, Resource] = field(default_factory=dict)
    resource_links: tuple[ResourceLink, ...] = ()

    def node(self, label: str) -> Task | Method:
        return self.tasks.get(label) or self.methods[label]

    def children(self, label: str) -> tuple[str, ...]:
        task = self.tasks.get(label)
        return task.subtasks if task else ()

    def methods_under(self, label: str) -> list[Method]:
        """Methods of the subtree rooted at `label`, left to right."""
        if label in self.methods:
            return [self.methods[label]]
        out: list[Method] = []
        for child in self.tasks[label].subtasks:
            out.extend(self.methods_under(child))
        return out

    def agents_of(self, label: str) -> set[str]:
        return {m.agent for m in self.methods_under(label)}

    def subjective(self, agent: str) -> "Structure":
        """The part of the structure an agent holds: what it can do and what touches that."""
        methods = {k: m for k, m in self.methods.items() if m.agent == agent}
        keep: set[str] = set()
        for m in methods.values():
            parent = m.supertask
            while parent:
                keep.add(parent)
                parent = self.tasks[parent].supertask
        tasks = {}
        for label in keep:
            t = self.tasks[label]
            tasks[label] = replace(t, subtasks=tuple(s for s in t.subtasks
                                                     if s in keep or s in methods))
        mine = set(methods) | keep
        relations = tuple(r for r in self.relations if r.frm in mine or r.to in mine)
        links = tuple(r for r in self.resource_links if r.frm in mine or r.to in mine)
        used = {r.to for r in links} | {r.frm for r in links}
        resources = {k: v for k, v in self.resources.items() if k in used}
        return Structure(self.root, tasks, methods, relations, resources, links)


def sequence_relations(structure: Structure) -> list[Relation]:
    """The enables chain i → i+1 implied by every sequential QAF, with deterministic labels."""
    out = []
    for task in structure.tasks.values():
        if task.qaf in SEQUENTIAL_QAFS:
            for i, (a, b) in enumerate(zip(task.subtasks, task.subtasks[1:])):
                out.append(Relation("enables", f"seq:{task.label}:{i + 1}", a, b))
    return out


def with_sequences(structure: Structure) -> Structure:
    """The structure with its sequence QAFs expanded into explicit enables (idempotent)."""
    existing = {r.label for r in structure.relations}
    extra = tuple(r for r in sequence_relations(structure) if r.label not in existing)
    return replace(structure, relations=structure.relations + extra)
