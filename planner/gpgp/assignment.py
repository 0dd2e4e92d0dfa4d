"""Branch and bound for the assignment inside complex redundancy (Little et al. 1963 style).

Maximise Σ value[i][j] with every task j (column) given to one agent i (row) and every
agent doing at most one task, m ≥ n.  The matrix is padded to square with zero-value
dummy tasks; `None` marks an agent that cannot do a task.  The incumbent is the better of
a greedy assignment and the two diagonals; nodes assign rows in order (so no partial
assignment is visited twice), depth first, best column first; the bound of a node is
the value assigned so far plus each free row's best value among the free columns.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

NEG = float("-inf")


@dataclass(frozen=True)
class Assignment:
    columns: tuple[int | None, ...]   # per row: the task it does (None: a dummy, idle)
    value: float
    nodes: int                        # nodes expanded (for the stats)


def _pad(values: Sequence[Sequence[float | None]]) -> list[list[float]]:
    m = len(values)
    n = max((len(r) for r in values), default=0)
    if n > m:
        raise ValueError(f"assignment needs at least as many agents ({m}) as tasks ({n})")
    return [[NEG if v is None else float(v) for v in row] + [0.0] * (m - len(row))
            for row in values]


def _total(square: list[list[float]], cols: Sequence[int]) -> float:
    return sum(square[i][c] for i, c in enumerate(cols))


def _greedy(square: list[list[float]]) -> list[int]:
    m = len(square)
    cells = sorted(((-square[i][j], i, j) for i in range(m) for j in range(m)))
    row_of: dict[int, int] = {}
    col_of: dict[int, int] = {}
    for _v, i, j in cells:
        if i not in row_of and j not in col_of:
            row_of[i], col_of[j] = j, i
    return [row_of[i] for i in range(m)]


def solve_assignment(values: Sequence[Sequence[float | None]], eps: float = 1e-12) -> Assignment:
    """The optimal assignment (ties: the first found in the deterministic search order)."""
    m = len(values)
    n = max((len(r) for r in values), default=0)
    if m == 0:
        return Assignment((), 0.0, 0)
    square = _pad(values)
    candidates = [_greedy(square), list(range(m)), [m - 1 - i for i in range(m)]]
    best_cols = max(candidates, key=lambda c: _total(square, c))
    best_value = _total(square, best_cols)
    order = [sorted(range(m), key=lambda j, i=i: (-square[i][j], j)) for i in range(m)]
    nodes = 0
    used = [False] * m
    cols = [0] * m

    def bound(row: int) -> float:
        # per row the best free column: the first free one in the row's order (best first)
        total = 0.0
        for i in range(row, m):
            for j in order[i]:
                if not used[j]:
                    total += square[i][j]
                    break
            else:
                total += NEG
        return total

    def dfs(row: int, value: float) -> None:
        nonlocal best_value, best_cols, nodes
        nodes += 1
        if row == m:
            if value > best_value + eps:
                best_value, best_cols = value, list(cols)
            return
        for j in order[row]:
            if used[j] or square[row][j] == NEG:
                continue
            used[j] = True
            cols[row] = j
            v = value + square[row][j]
            if v + bound(row + 1) > best_value + eps:
                dfs(row + 1, v)
            used[j] = False

    dfs(0, 0.0)
    if best_value == NEG:
        raise ValueError("no feasible assignment: some task has no able agent")
    return Assignment(tuple(c if c < n else None for c in best_cols), best_value, nodes)
