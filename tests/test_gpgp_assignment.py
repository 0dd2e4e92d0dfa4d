"""The complex-redundancy branch and bound equals brute force and scipy's assignment solver."""

from __future__ import annotations

import itertools
import random

import pytest

from planner.gpgp.assignment import solve_assignment

scipy_optimize = pytest.importorskip("scipy.optimize")


def brute_force(values):
    """Best Σ over every injective map of tasks (columns) to agents (rows)."""
    m, n = len(values), len(values[0])
    best = None
    for rows in itertools.permutations(range(m), n):
        if any(values[r][j] is None for j, r in enumerate(rows)):
            continue
        total = sum(values[r][j] for j, r in enumerate(rows))
        best = total if best is None or total > best else best
    return best


def check(values):
    result = solve_assignment(values)
    m, n = len(values), len(values[0])
    cols = [c for c in result.columns if c is not None]
    assert sorted(cols) == list(range(n))                   # every task exactly once
    assert len(result.columns) == m                         # at most one task per agent
    assert all(values[i][c] is not None for i, c in enumerate(result.columns) if c is not None)
    achieved = sum(values[i][c] for i, c in enumerate(result.columns) if c is not None)
    assert achieved == pytest.approx(result.value, abs=1e-9)
    assert result.value == pytest.approx(brute_force(values), abs=1e-9)
    return result


def matrices(seed: int, count: int):
    rng = random.Random(seed)
    for _ in range(count):
        n = rng.randint(1, 5)
        m = rng.randint(n, 6)
        kind = rng.choice(("real", "ties", "equal"))
        if kind == "real":
            yield [[rng.uniform(0, 1) for _ in range(n)] for _ in range(m)]
        elif kind == "ties":
            yield [[rng.choice((0.0, 0.5, 1.0)) for _ in range(n)] for _ in range(m)]
        else:
            v = rng.choice((0.0, 0.7, 1.0))
            yield [[v] * n for _ in range(m)]


@pytest.mark.parametrize("seed", range(6))
def test_equals_brute_force_and_scipy(seed):
    import numpy as np

    for values in matrices(seed, 60):
        result = check(values)
        rows, cols = scipy_optimize.linear_sum_assignment(np.array(values), maximize=True)
        assert result.value == pytest.approx(float(np.array(values)[rows, cols].sum()), abs=1e-9)


def test_more_agents_than_tasks_leaves_the_worst_idle():
    r = check([[0.1, 0.2], [0.9, 0.1], [0.3, 0.8], [0.0, 0.0]])
    assert r.columns == (None, 0, 1, None)
    assert r.value == pytest.approx(1.7)


def test_all_equal_is_deterministic():
    values = [[1.0, 1.0] for _ in range(3)]
    a, b = solve_assignment(values), solve_assignment(values)
    assert a == b
    assert a.value == 2.0


def test_the_diagonal_incumbent_is_beaten_when_it_should_be():
    r = check([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    assert r.columns == (1, 0, 2)


def test_forbidden_cells():
    with_none = [[None, 0.4], [0.9, 0.8], [0.2, None]]
    r = check(with_none)
    assert r.columns == (None, 1, 0) or r.columns == (1, 0, None)
    with pytest.raises(ValueError, match="no feasible assignment"):
        solve_assignment([[None, 1.0], [None, 1.0]])


def test_fewer_agents_than_tasks_is_refused():
    with pytest.raises(ValueError, match="at least as many agents"):
        solve_assignment([[1.0, 2.0, 3.0], [1.0, 2.0, 3.0]])


def test_random_forbidden_cells_against_brute_force():
    rng = random.Random(11)
    for _ in range(120):
        n = rng.randint(1, 4)
        m = rng.randint(n, 5)
        values = [[None if rng.random() < 0.25 else rng.choice((0.0, 0.3, 0.6, 1.0))
                   for _ in range(n)] for _ in range(m)]
        if brute_force(values) is None:
            with pytest.raises(ValueError):
                solve_assignment(values)
        else:
            check(values)
