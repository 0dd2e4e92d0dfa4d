"""Virtual resources over time: levels of each resource as executed methods consume and
produce it, and the starts a `limits` link forbids.

Semantics (the carry slot is the case that matters: state 1, depleted at 0, overloaded at
1.1; GP consumes 1, PD produces 1, the slot limits every GP):
  - a method consumes at its start and produces at its end; at one instant ends are
    applied before starts, so a brick put down frees the slot for the next pick-up;
  - a method limited by a resource may not start while the resource is insufficient, i.e.
    its level is at or below `depleted_at`;
  - a level below `depleted_at` or above `overloaded_at` is a violation in itself.
"""

from __future__ import annotations

from collections.abc import Mapping

from planner.taems.model import Structure

EPS = 1e-9
Times = Mapping[str, tuple[float, float]]  # method label -> (start, end)


def levels(structure: Structure, times: Times) -> dict[str, list[tuple[float, float]]]:
    """Each resource's level after every change: resource -> [(time, level), ...]."""
    current = {label: r.state for label, r in structure.resources.items()}
    out = {label: [(float("-inf"), r.state)] for label, r in structure.resources.items()}
    for t, _phase, label, resource, delta in _changes(structure, times):
        current[resource] += delta
        out[resource].append((t, current[resource]))
    return out


def _changes(structure: Structure, times: Times) -> list[tuple[float, int, str, str, float]]:
    """(time, phase, method, resource, delta) sorted: phase 0 = end (produce), 1 = start."""
    changes = []
    for link in structure.resource_links:
        if link.kind == "consumes" and link.frm in times:
            changes.append((times[link.frm][0], 1, link.frm, link.to, -link.amount))
        elif link.kind == "produces" and link.frm in times:
            changes.append((times[link.frm][1], 0, link.frm, link.to, link.amount))
    changes.sort(key=lambda c: (c[0], c[1], c[2]))
    return changes


def violations(structure: Structure, times: Times) -> list[str]:
    """Readable messages for every limited start while insufficient and every level out of
    its bounds, in time order."""
    limited: dict[str, list[str]] = {}
    for link in structure.resource_links:
        if link.kind == "limits":
            limited.setdefault(link.to, []).append(link.frm)
    changes = _changes(structure, times)
    by_start: dict[str, list[tuple[str, float]]] = {}
    for _t, phase, who, resource, delta in changes:
        if phase == 1:
            by_start.setdefault(who, []).append((resource, delta))
    events = [c for c in changes if c[1] == 0]
    events += [(times[m][0], 1, m, "", 0.0) for m in times if m in limited or m in by_start]
    events.sort(key=lambda e: (e[0], e[1], e[2]))
    current = {label: r.state for label, r in structure.resources.items()}
    out: list[str] = []

    def apply(t: float, who: str, resource: str, delta: float) -> None:
        current[resource] += delta
        r = structure.resources[resource]
        if current[resource] < r.depleted_at - EPS:
            out.append(f"{resource} depleted ({current[resource]:g}) by {who} at {t:g}")
        elif current[resource] > r.overloaded_at + EPS:
            out.append(f"{resource} overloaded ({current[resource]:g}) by {who} at {t:g}")

    for t, phase, who, resource, delta in events:
        if phase == 0:
            apply(t, who, resource, delta)
            continue
        for res in limited.get(who, ()):
            if current[res] <= structure.resources[res].depleted_at + EPS:
                out.append(f"{who} started at {t:g} while {res} was insufficient "
                           f"({current[res]:g})")
        for res, d in by_start.get(who, ()):
            apply(t, who, res, d)
    return out
